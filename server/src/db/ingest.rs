//! Where a run is stored: [`insert_run`] writes the run, its scene results and the summaries
//! they change in one SQLite transaction, so a run lands whole or not at all, and the pages read
//! only the summary tables however many runs there are.
//!
//! Summaries are exact (median and quartiles of the runs' FPS, type-7 interpolation) and kept up
//! to date at a cost that does not grow with the group: each quantile remembers which result sat
//! at its rank, and one new value moves it by at most one place, found by an index seek
//! ([`quantile`]). [`rebuild_summaries`] recomputes everything from scratch for repairs.

use crate::db::gpu_identity;
use crate::error::Error;
use chrono::{SecondsFormat, Utc};
use glperf_shared::{Run, SceneResult, SceneStatus, REFERENCE_SIZE};
use sqlx::{Sqlite, SqlitePool, Transaction};
use std::borrow::Cow;

/// What [`insert_run`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inserted {
    /// A new run was stored.
    Created,
    /// A run with the same id and the same canonical body was already stored; nothing changed.
    Unchanged,
}

/// Serialises writers inside this process. SQLite allows one writer at a time anyway; queueing
/// on an async mutex is fair and costs nothing, where contending writers would each sleep in
/// SQLite's busy handler (1, 2, 5, 10 ... 100 ms steps) and inflate tail latency.
/// `BEGIN IMMEDIATE` and the busy timeout still cover another process on the same file.
static WRITE_LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Stores `run` (already validated) with its scene results, and updates the summary rows of
/// every (GPU, suite version, scene) group it touches, in one transaction.
///
/// Idempotent: the same id with the same canonical body gives [`Inserted::Unchanged`] and writes
/// nothing; the same id with another body is [`Error::Conflict`].
/// The set of runs a run is compared with: its suite version, plus `@WxH` when it was rendered
/// at a size other than [`REFERENCE_SIZE`]. Frame rates at different render sizes must never
/// meet in one median, so the server stores and aggregates runs under this name (the run body
/// keeps the agent's own `suite_version`).
pub fn comparison_set(run: &Run) -> Cow<'_, str> {
    let size = (run.settings.width, run.settings.height);
    if size == REFERENCE_SIZE {
        Cow::Borrowed(&run.suite_version)
    } else {
        Cow::Owned(format!("{}@{}x{}", run.suite_version, size.0, size.1))
    }
}

pub async fn insert_run(pool: &SqlitePool, run: &Run) -> Result<Inserted, Error> {
    let body = run.canonical_json();
    let sha = run.body_sha256();
    let id = run.id.to_string();

    let _guard = WRITE_LOCK.lock().await;
    // IMMEDIATE takes the write lock up front: a deferred transaction that reads and then
    // writes can fail with SQLITE_BUSY_SNAPSHOT instead of waiting.
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;

    let existing: Option<String> = sqlx::query_scalar("SELECT body_sha256 FROM runs WHERE id = ?1")
        .bind(&id)
        .fetch_optional(&mut *tx)
        .await?;
    if let Some(existing) = existing {
        // Dropping `tx` rolls back the (empty) transaction.
        return if existing == sha {
            Ok(Inserted::Unchanged)
        } else {
            Err(Error::Conflict(format!(
                "run {id} is already stored with a different body"
            )))
        };
    }

    let now = Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true);
    let gpu = gpu_identity(&run.machine);
    let suite = comparison_set(run);

    let gpu_id: i64 = sqlx::query_scalar(
        "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
         VALUES (?1, ?2, ?3, ?4, ?5, 1)
         ON CONFLICT (slug) DO UPDATE SET runs = runs + 1
         RETURNING id",
    )
    .bind(&gpu.slug)
    .bind(&gpu.name)
    .bind(&gpu.vendor)
    .bind(gpu.software)
    .bind(&now)
    .fetch_one(&mut *tx)
    .await?;

    let seq: i64 = sqlx::query_scalar(
        "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at, received_at,
                           gl_vendor, gl_renderer, gl_version, driver_version, check_passed,
                           body_sha256, body)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)
         RETURNING seq",
    )
    .bind(&id)
    .bind(gpu_id)
    .bind(suite.as_ref())
    .bind(&run.agent_version)
    .bind(run.started_at.to_rfc3339_opts(SecondsFormat::AutoSi, true))
    .bind(&now)
    .bind(&run.machine.gl_vendor)
    .bind(&run.machine.gl_renderer)
    .bind(&run.machine.gl_version)
    .bind(gpu.driver_version.as_deref())
    .bind(run.check.as_ref().map(|c| c.passed))
    .bind(&sha)
    .bind(&body)
    .fetch_one(&mut *tx)
    .await?;

    sqlx::query(
        "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq)
         VALUES (?1, ?2, ?2, 1, ?3)
         ON CONFLICT (suite_version) DO UPDATE SET last_seen = excluded.last_seen, runs = runs + 1",
    )
    .bind(suite.as_ref())
    .bind(&now)
    .bind(seq)
    .execute(&mut *tx)
    .await?;

    for scene in &run.scenes {
        let stats = scene.frame_ms.as_ref();
        sqlx::query(
            "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, error,
                                        frames, fps, mean_ms, median_ms, p1_ms, p99_ms,
                                        ci95_ms, rel_ci95, timing_source)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)",
        )
        .bind(seq)
        .bind(gpu_id)
        .bind(suite.as_ref())
        .bind(i64::from(scene.scene))
        .bind(scene.status.as_str())
        .bind(scene.error.as_deref())
        .bind(i64::try_from(scene.frames).unwrap_or(i64::MAX))
        .bind(scene.fps)
        .bind(stats.map(|s| s.mean))
        .bind(stats.map(|s| s.median))
        .bind(stats.map(|s| s.p1))
        .bind(stats.map(|s| s.p99))
        .bind(scene.ci95_ms)
        .bind(scene.rel_ci95)
        .bind(scene.timing_source.as_str())
        .execute(&mut *tx)
        .await?;
    }

    // Each scene appears at most once (validation, and the primary key of scene_results).
    for scene in &run.scenes {
        let group = Group {
            gpu_id,
            suite: suite.as_ref(),
            scene: i64::from(scene.scene),
        };
        update_summary(&mut tx, &group, seq, scene).await?;
    }

    tx.commit().await?;
    Ok(Inserted::Created)
}

/// One summary group: a GPU's results of one scene in one suite version.
struct Group<'a> {
    gpu_id: i64,
    suite: &'a str,
    scene: i64,
}

/// The ordered statistic a quantile is taken of. Both are ordered by (value, run_seq) in an
/// index, a total order even when values tie.
#[derive(Clone, Copy)]
enum Col {
    Fps,
    FrameMs,
}

/// A position in a group's order: (value, run_seq).
type Key = (f64, i64);

fn key_less(a: Key, b: Key) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

impl Col {
    /// The result at rank `rank` (0-based), by OFFSET: O(rank).
    fn nth_sql(self) -> &'static str {
        match self {
            Col::Fps => {
                "SELECT fps, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                 ORDER BY fps, run_seq LIMIT 1 OFFSET ?4"
            }
            Col::FrameMs => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                   AND median_ms IS NOT NULL
                 ORDER BY median_ms, run_seq LIMIT 1 OFFSET ?4"
            }
        }
    }

    /// The next result after (or before) a key: one index seek, O(log n).
    fn neighbour_sql(self, after: bool) -> &'static str {
        match (self, after) {
            (Col::Fps, true) => {
                "SELECT fps, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                   AND (fps, run_seq) > (?4, ?5)
                 ORDER BY fps, run_seq LIMIT 1"
            }
            (Col::Fps, false) => {
                "SELECT fps, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                   AND (fps, run_seq) < (?4, ?5)
                 ORDER BY fps DESC, run_seq DESC LIMIT 1"
            }
            (Col::FrameMs, true) => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                   AND median_ms IS NOT NULL AND (median_ms, run_seq) > (?4, ?5)
                 ORDER BY median_ms, run_seq LIMIT 1"
            }
            (Col::FrameMs, false) => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
                   AND median_ms IS NOT NULL AND (median_ms, run_seq) < (?4, ?5)
                 ORDER BY median_ms DESC, run_seq DESC LIMIT 1"
            }
        }
    }

    /// The value of the result of run `seq` in the group's scene.
    fn value_sql(self) -> &'static str {
        match self {
            Col::Fps => {
                "SELECT fps FROM scene_results
                 WHERE run_seq = ?1 AND scene = ?2 AND status = 'ok'"
            }
            Col::FrameMs => {
                "SELECT median_ms FROM scene_results
                 WHERE run_seq = ?1 AND scene = ?2 AND status = 'ok' AND median_ms IS NOT NULL"
            }
        }
    }
}

type Tx = Transaction<'static, Sqlite>;

async fn nth(tx: &mut Tx, col: Col, g: &Group<'_>, rank: i64) -> Result<Option<Key>, Error> {
    Ok(sqlx::query_as(col.nth_sql())
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .bind(rank)
        .fetch_optional(&mut **tx)
        .await?)
}

async fn neighbour(
    tx: &mut Tx,
    col: Col,
    g: &Group<'_>,
    key: Key,
    after: bool,
) -> Result<Option<Key>, Error> {
    Ok(sqlx::query_as(col.neighbour_sql(after))
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .bind(key.0)
        .bind(key.1)
        .fetch_optional(&mut **tx)
        .await?)
}

async fn value_of(tx: &mut Tx, col: Col, g: &Group<'_>, seq: i64) -> Result<Option<f64>, Error> {
    Ok(sqlx::query_scalar(col.value_sql())
        .bind(seq)
        .bind(g.scene)
        .fetch_optional(&mut **tx)
        .await?)
}

/// Below this many values a quantile is found by OFFSET (cheap, and it re-anchors from scratch);
/// from here on it is moved from its previous position, at O(log n) whatever the group size.
const INCREMENTAL_FROM: i64 = 64;

/// Linear-interpolation quantile (Hyndman–Fan type 7, numpy's default) position of `p` among `n`
/// sorted values: the rank `lo` below it and the fraction of the way to `lo + 1`.
fn quantile_position(n: i64, p: f64) -> (i64, f64) {
    let h = (n - 1) as f64 * p;
    let lo = h.floor();
    (lo as i64, h - lo)
}

/// Quantile `p` of the group's `n` values (the new one included), and the key at its lower
/// rank to anchor the next update. `previous` is the anchor for the `n - 1` values before this
/// ingest and `added` the key just added; without them the rank is found by OFFSET.
///
/// Moving the anchor: adding one value below the anchor shifts the anchor up one rank, so the
/// value now at the old rank is the anchor's predecessor; a value above leaves it in place. The
/// rank itself, floor((n - 1) p), grows by 0 or 1 with n: then step to the successor.
async fn quantile(
    tx: &mut Tx,
    col: Col,
    g: &Group<'_>,
    n: i64,
    p: f64,
    previous: Option<i64>,
    added: Key,
) -> Result<Option<(f64, i64)>, Error> {
    if n == 0 {
        return Ok(None);
    }
    let (lo, frac) = quantile_position(n, p);
    let mut at = None;
    // Incremental once the previous n - 1 values reach INCREMENTAL_FROM.
    if let Some(anchor_seq) = previous.filter(|_| n > INCREMENTAL_FROM) {
        if let Some(anchor_value) = value_of(tx, col, g, anchor_seq).await? {
            let anchor = (anchor_value, anchor_seq);
            let (old_lo, _) = quantile_position(n - 1, p);
            let mut cur = if key_less(added, anchor) {
                neighbour(tx, col, g, anchor, false).await?
            } else {
                Some(anchor)
            };
            if lo == old_lo + 1 {
                if let Some(c) = cur {
                    cur = neighbour(tx, col, g, c, true).await?;
                }
            }
            at = cur;
        }
    }
    let at = match at {
        Some(at) => Some(at),
        None => nth(tx, col, g, lo).await?,
    };
    let Some(at) = at else {
        return Ok(None);
    };
    let value = if frac > 0.0 {
        match neighbour(tx, col, g, at, true).await? {
            Some(next) => at.0 + frac * (next.0 - at.0),
            None => at.0,
        }
    } else {
        at.0
    };
    Ok(Some((value, at.1)))
}

/// Recomputes every summary row from `scene_results` by OFFSET walks, O(group size) each: for
/// repairs after rows were changed by hand (or bulk-loaded), never on the ingest path. Returns
/// the number of groups.
pub async fn rebuild_summaries(pool: &SqlitePool) -> Result<usize, Error> {
    let _guard = WRITE_LOCK.lock().await;
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    sqlx::query("DELETE FROM gpu_scene_summary")
        .execute(&mut *tx)
        .await?;
    let groups: Vec<(i64, String, i64)> =
        sqlx::query_as("SELECT DISTINCT gpu_id, suite_version, scene FROM scene_results")
            .fetch_all(&mut *tx)
            .await?;
    for (gpu_id, suite, scene) in &groups {
        let g = Group {
            gpu_id: *gpu_id,
            suite,
            scene: *scene,
        };
        let (runs, failed_runs, frame_ms_runs): (i64, i64, i64) = sqlx::query_as(
            "SELECT COALESCE(SUM(status = 'ok'), 0), COALESCE(SUM(status <> 'ok'), 0),
                    COALESCE(SUM(status = 'ok' AND median_ms IS NOT NULL), 0)
             FROM scene_results WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3",
        )
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .fetch_one(&mut *tx)
        .await?;
        // No anchors: every quantile is found by OFFSET. `added` is irrelevant then.
        let none = (0.0, 0);
        let q1 = quantile(&mut tx, Col::Fps, &g, runs, 0.25, None, none).await?;
        let med = quantile(&mut tx, Col::Fps, &g, runs, 0.5, None, none).await?;
        let q3 = quantile(&mut tx, Col::Fps, &g, runs, 0.75, None, none).await?;
        let ms = quantile(&mut tx, Col::FrameMs, &g, frame_ms_runs, 0.5, None, none).await?;
        let row = Summary {
            runs,
            failed_runs,
            frame_ms_runs,
            q1,
            median: med,
            q3,
            frame_ms: ms,
        };
        write_summary(&mut tx, &g, &row).await?;
    }
    tx.commit().await?;
    Ok(groups.len())
}

/// A summary row to write: quantiles as (value, anchor run_seq).
struct Summary {
    runs: i64,
    failed_runs: i64,
    frame_ms_runs: i64,
    q1: Option<(f64, i64)>,
    median: Option<(f64, i64)>,
    q3: Option<(f64, i64)>,
    frame_ms: Option<(f64, i64)>,
}

/// Writes a group's summary row; the best run is read here, one seek at the top of
/// `scene_results_group`.
async fn write_summary(tx: &mut Tx, g: &Group<'_>, row: &Summary) -> Result<(), Error> {
    // Ties on FPS go to the newest run (the index is ordered by fps, then run_seq).
    let best: Option<(f64, String)> = sqlx::query_as(
        "SELECT s.fps, r.id FROM scene_results s JOIN runs r ON r.seq = s.run_seq
         WHERE s.gpu_id = ?1 AND s.suite_version = ?2 AND s.scene = ?3 AND s.status = 'ok'
         ORDER BY s.fps DESC, s.run_seq DESC LIMIT 1",
    )
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .fetch_optional(&mut **tx)
    .await?;
    let (best_fps, best_run_id) = best.map_or((None, None), |(f, id)| (Some(f), Some(id)));
    let value = |q: Option<(f64, i64)>| q.map(|q| q.0);
    let anchor = |q: Option<(f64, i64)>| q.map(|q| q.1);
    sqlx::query(
        "INSERT INTO gpu_scene_summary (gpu_id, suite_version, scene, runs, failed_runs,
                                        median_fps, q1_fps, q3_fps, best_fps, best_run_id,
                                        median_frame_ms, frame_ms_runs, q1_seq, median_seq,
                                        q3_seq, frame_ms_seq)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)
         ON CONFLICT (gpu_id, suite_version, scene) DO UPDATE SET
             runs = excluded.runs, failed_runs = excluded.failed_runs,
             median_fps = excluded.median_fps, q1_fps = excluded.q1_fps,
             q3_fps = excluded.q3_fps, best_fps = excluded.best_fps,
             best_run_id = excluded.best_run_id, median_frame_ms = excluded.median_frame_ms,
             frame_ms_runs = excluded.frame_ms_runs, q1_seq = excluded.q1_seq,
             median_seq = excluded.median_seq, q3_seq = excluded.q3_seq,
             frame_ms_seq = excluded.frame_ms_seq",
    )
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .bind(row.runs)
    .bind(row.failed_runs)
    .bind(value(row.median))
    .bind(value(row.q1))
    .bind(value(row.q3))
    .bind(best_fps)
    .bind(best_run_id)
    .bind(value(row.frame_ms))
    .bind(row.frame_ms_runs)
    .bind(anchor(row.q1))
    .bind(anchor(row.median))
    .bind(anchor(row.q3))
    .bind(anchor(row.frame_ms))
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// The summary row as it was before this ingest.
#[derive(Debug, Default, sqlx::FromRow)]
struct Previous {
    runs: i64,
    failed_runs: i64,
    frame_ms_runs: i64,
    q1_seq: Option<i64>,
    median_seq: Option<i64>,
    q3_seq: Option<i64>,
    frame_ms_seq: Option<i64>,
    median_fps: Option<f64>,
    q1_fps: Option<f64>,
    q3_fps: Option<f64>,
    median_frame_ms: Option<f64>,
}

/// Brings the summary row of one (GPU, suite version, scene) group up to date with the scene
/// result of run `seq` (already inserted). Counts are carried forward; quantiles move from their
/// previous anchors with a handful of index seeks (see [`quantile`]), so the cost does not grow
/// with the group; the best run is one seek at the end of `scene_results_group`.
async fn update_summary(
    tx: &mut Tx,
    g: &Group<'_>,
    seq: i64,
    scene: &SceneResult,
) -> Result<(), Error> {
    let prev: Previous = sqlx::query_as(
        "SELECT runs, failed_runs, frame_ms_runs, q1_seq, median_seq, q3_seq, frame_ms_seq,
                median_fps, q1_fps, q3_fps, median_frame_ms
         FROM gpu_scene_summary WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3",
    )
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .fetch_optional(&mut **tx)
    .await?
    .unwrap_or_default();

    let ok = scene.status == SceneStatus::Ok;
    let runs = prev.runs + i64::from(ok);
    let failed_runs = prev.failed_runs + i64::from(!ok);

    // A failed scene leaves the quantiles where they were.
    let kept = |value: Option<f64>, seq: Option<i64>| value.zip(seq);
    let mut row = Summary {
        runs,
        failed_runs,
        frame_ms_runs: prev.frame_ms_runs,
        q1: kept(prev.q1_fps, prev.q1_seq),
        median: kept(prev.median_fps, prev.median_seq),
        q3: kept(prev.q3_fps, prev.q3_seq),
        frame_ms: kept(prev.median_frame_ms, prev.frame_ms_seq),
    };
    if ok {
        let added = (scene.fps, seq);
        row.q1 = quantile(tx, Col::Fps, g, runs, 0.25, prev.q1_seq, added).await?;
        row.median = quantile(tx, Col::Fps, g, runs, 0.5, prev.median_seq, added).await?;
        row.q3 = quantile(tx, Col::Fps, g, runs, 0.75, prev.q3_seq, added).await?;
        if let Some(stats) = &scene.frame_ms {
            row.frame_ms_runs += 1;
            let added = (stats.median, seq);
            row.frame_ms = quantile(
                tx,
                Col::FrameMs,
                g,
                row.frame_ms_runs,
                0.5,
                prev.frame_ms_seq,
                added,
            )
            .await?;
        }
    }
    write_summary(tx, g, &row).await
}

#[cfg(test)]
mod tests {
    use super::quantile_position;

    #[test]
    fn quantile_positions_match_type_7() {
        // n = 4, p = 0.25: h = 0.75 -> between rank 0 and 1, 3/4 of the way.
        assert_eq!(quantile_position(4, 0.25), (0, 0.75));
        assert_eq!(quantile_position(4, 0.5), (1, 0.5));
        assert_eq!(quantile_position(5, 0.5), (2, 0.0));
        assert_eq!(quantile_position(1, 0.75), (0, 0.0));
    }
}
