//! The per-run path of both engines, written once: a run's rows and its summaries updated
//! statement by statement (PostgreSQL's fallback when a group commit's set-based statements
//! fail, and SQLite's run-by-run fallback for the rows), a run's delete, and the rebuild of
//! every summary from its results.
//!
//! Each function takes a [`Tx`] (`db/tx.rs`), an open transaction of either engine; [`on_tx!`]
//! runs one statement on it, written once for both (their SQL is the same text). Where the engines
//! differ (PostgreSQL's advisory locks between server processes), the function matches on it.

use super::*;
use chrono::{SecondsFormat, Utc};
use glperf_shared::{SceneResult, SceneStatus};

pub(crate) use crate::db::tx::{on_tx, Tx};

/// Keeps other processes' writers out of group `g` until this transaction ends.
async fn lock_group(tx: &mut Tx<'_, '_>, g: &Group<'_>) -> Result<(), Error> {
    if matches!(tx, Tx::Postgres(_)) {
        on_tx!(tx, c => sqlx::query(
            "SELECT pg_advisory_xact_lock(
                 hashtextextended($1::text || ':' || $2 || ':' || $3::text, 0))",
        )
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    }
    Ok(())
}

/// Keeps a whole-table rebuild and the group updates of ingest and delete apart: they
/// take the table's ROW EXCLUSIVE lock, the rebuild SHARE ROW EXCLUSIVE, which conflict.
async fn lock_summaries(tx: &mut Tx<'_, '_>, whole_table: bool) -> Result<(), Error> {
    if matches!(tx, Tx::Postgres(_)) {
        let sql = if whole_table {
            "LOCK TABLE gpu_scene_summary IN SHARE ROW EXCLUSIVE MODE"
        } else {
            "LOCK TABLE gpu_scene_summary IN ROW EXCLUSIVE MODE"
        };
        on_tx!(tx, c => sqlx::query(sql).execute(&mut *c).await.map(|_| ()))?;
    }
    Ok(())
}

/// [`insert_run`] inside an open transaction: writes nothing when the run is already
/// stored.
pub(super) async fn insert_in(
    tx: &mut Tx<'_, '_>,
    run: &Run,
    submitted_by: Option<&str>,
) -> Result<Inserted, Error> {
    let Some(stored) = insert_rows(tx, run, submitted_by).await? else {
        return Ok(Inserted::Unchanged);
    };
    // Each scene appears at most once (validation, and the primary key of
    // scene_results); groups are locked in scene order, the same order everywhere.
    let mut scenes: Vec<&SceneResult> = run.scenes.iter().collect();
    scenes.sort_by_key(|s| s.scene);
    lock_summaries(tx, false).await?;
    for scene in scenes {
        let group = Group {
            gpu_id: stored.gpu_id,
            suite: &stored.suite,
            scene: i64::from(scene.scene),
        };
        lock_group(tx, &group).await?;
        update_summary(tx, &group, stored.seq, scene).await?;
    }
    count_in_suite(tx, &stored).await?;
    Ok(Inserted::Created)
}

/// The rows of a run (GPU and suite counts, the run, its scene results) without its
/// summaries: `None` when the same run is already stored, a conflict when another body
/// is stored under its id.
pub(super) async fn insert_rows(
    tx: &mut Tx<'_, '_>,
    run: &Run,
    submitted_by: Option<&str>,
) -> Result<Option<PlacedRun>, Error> {
    let body = run.canonical_json();
    let sha = run.body_sha256();
    let id = run.id.to_string();

    let existing: Option<String> = on_tx!(tx, c => sqlx::query_scalar("SELECT body_sha256 FROM runs WHERE id = $1")
            .bind(&id)
            .fetch_optional(&mut *c)
            .await)?;
    if let Some(existing) = existing {
        return if existing == sha {
            Ok(None)
        } else {
            Err(Error::Conflict(format!(
                "run {id} is already stored with a different body"
            )))
        };
    }

    let now = Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true);
    let gpu = gpu_identity(&run.machine);
    let suite = comparison_set(run);

    let gpu_id: i64 = on_tx!(tx, c => sqlx::query_scalar(
        "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
         VALUES ($1, $2, $3, $4, $5, 1)
         ON CONFLICT (slug) DO UPDATE SET runs = gpus.runs + 1
         RETURNING id",
    )
    .bind(&gpu.slug)
    .bind(&gpu.name)
    .bind(&gpu.vendor)
    .bind(gpu.software)
    .bind(&now)
    .fetch_one(&mut *c)
    .await)?;

    let seq: i64 = on_tx!(tx, c => sqlx::query_scalar(
        "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at,
                           received_at, gl_vendor, gl_renderer, gl_version,
                           driver_version, check_passed, body_sha256, body, submitted_by)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14)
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
    .bind(submitted_by)
    .fetch_one(&mut *c)
    .await)?;

    // All scene rows in one statement (one round trip to the database).
    if !run.scenes.is_empty() {
        on_tx!(tx, c => {
            let mut q = sqlx::QueryBuilder::new(scene_results_insert!());
                q.push_values(&run.scenes, |mut b, scene| {
                    push_scene_row!(b, seq, gpu_id, suite.to_string(), scene);
                });
                q.build().execute(&mut *c).await.map(|_| ())
        })?;
    }
    Ok(Some(PlacedRun {
        gpu_id,
        suite: suite.into_owned(),
        seq,
        received_at: now,
    }))
}

/// Counts a stored run in its suite's row. Every run of a suite version updates this
/// one row, and the row stays locked until the transaction ends: ingest and delete
/// take it last, after the summary groups, so that runs of different GPUs overlap
/// until their commits instead of queueing on it from their first statements.
pub(super) async fn count_in_suite(tx: &mut Tx<'_, '_>, stored: &PlacedRun) -> Result<(), Error> {
    on_tx!(tx, c => sqlx::query(
        "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq)
         VALUES ($1, $2, $2, 1, $3)
         ON CONFLICT (suite_version) DO UPDATE
         SET last_seen = excluded.last_seen, runs = suites.runs + 1",
    )
    .bind(&stored.suite)
    .bind(&stored.received_at)
    .bind(stored.seq)
    .execute(&mut *c)
    .await.map(|_| ()))?;
    Ok(())
}

async fn nth(
    tx: &mut Tx<'_, '_>,
    col: Col,
    g: &Group<'_>,
    rank: i64,
) -> Result<Option<Key>, Error> {
    Ok(on_tx!(tx, c => sqlx::query_as(col.nth_sql())
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .bind(rank)
        .fetch_optional(&mut *c)
        .await)?)
}

async fn neighbour(
    tx: &mut Tx<'_, '_>,
    col: Col,
    g: &Group<'_>,
    key: Key,
    after: bool,
) -> Result<Option<Key>, Error> {
    Ok(on_tx!(tx, c => sqlx::query_as(col.neighbour_sql(after))
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .bind(key.0)
        .bind(key.1)
        .fetch_optional(&mut *c)
        .await)?)
}

async fn value_of(
    tx: &mut Tx<'_, '_>,
    col: Col,
    g: &Group<'_>,
    seq: i64,
) -> Result<Option<f64>, Error> {
    Ok(on_tx!(tx, c => sqlx::query_scalar(col.value_sql())
        .bind(seq)
        .bind(g.scene)
        .fetch_optional(&mut *c)
        .await)?)
}

/// Quantile `p` of the group's `n` values (the new one included), and the key at its
/// lower rank to anchor the next update. `previous` is the anchor for the `n - 1` values
/// before this ingest and `added` the key just added; without them the rank is found by
/// OFFSET.
///
/// Moving the anchor: adding one value below the anchor shifts the anchor up one rank,
/// so the value now at the old rank is the anchor's predecessor; a value above leaves it
/// in place. The rank itself, floor((n - 1) p), grows by 0 or 1 with n: then step to
/// the successor.
#[allow(clippy::too_many_arguments)]
async fn quantile(
    tx: &mut Tx<'_, '_>,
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

/// Recomputes group `g`'s summary row from its results by OFFSET walks, or deletes the
/// row when the group has no results left.
async fn rebuild_group(tx: &mut Tx<'_, '_>, g: &Group<'_>) -> Result<(), Error> {
    let (runs, failed_runs, frame_ms_runs): (i64, i64, i64) = on_tx!(tx, c => sqlx::query_as(
        "SELECT COUNT(CASE WHEN status = 'ok' THEN 1 END),
                COUNT(CASE WHEN status <> 'ok' THEN 1 END),
                COUNT(CASE WHEN status = 'ok' AND median_ms IS NOT NULL THEN 1 END)
         FROM scene_results WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3",
    )
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .fetch_one(&mut *c)
    .await)?;
    if runs + failed_runs == 0 {
        on_tx!(tx, c => sqlx::query(
            "DELETE FROM gpu_scene_summary
             WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3",
        )
        .bind(g.gpu_id)
        .bind(g.suite)
        .bind(g.scene)
        .execute(&mut *c)
        .await.map(|_| ()))?;
        return Ok(());
    }
    // No anchors: every quantile is found by OFFSET. `added` is irrelevant then.
    let none = (0.0, 0);
    let q1 = quantile(tx, Col::Fps, g, runs, 0.25, None, none).await?;
    let median = quantile(tx, Col::Fps, g, runs, 0.5, None, none).await?;
    let q3 = quantile(tx, Col::Fps, g, runs, 0.75, None, none).await?;
    let frame_ms = quantile(tx, Col::FrameMs, g, frame_ms_runs, 0.5, None, none).await?;
    let q = Quantiles {
        q1,
        median,
        q3,
        frame_ms,
    };
    write_summary(tx, g, (runs, failed_runs, frame_ms_runs), q).await
}

/// [`rebuild_summaries`] inside an open transaction.
pub(super) async fn rebuild_all(tx: &mut Tx<'_, '_>) -> Result<usize, Error> {
    lock_summaries(tx, true).await?;
    on_tx!(tx, c => sqlx::query("DELETE FROM gpu_scene_summary")
        .execute(&mut *c)
        .await.map(|_| ()))?;
    let groups: Vec<(i64, String, i64)> = on_tx!(tx, c => sqlx::query_as(
        "SELECT DISTINCT gpu_id, suite_version, scene FROM scene_results
         ORDER BY gpu_id, suite_version, scene",
    )
    .fetch_all(&mut *c)
    .await)?;
    for (gpu_id, suite, scene) in &groups {
        let g = Group {
            gpu_id: *gpu_id,
            suite,
            scene: *scene,
        };
        rebuild_group(tx, &g).await?;
    }
    Ok(groups.len())
}

/// [`delete_run`] inside an open transaction. Row locks are taken in the order ingest
/// takes them (GPU, summary groups by scene, suite), so the two never deadlock.
pub(super) async fn delete_in(tx: &mut Tx<'_, '_>, id: &str) -> Result<Option<Deleted>, Error> {
    let found: Option<(i64, i64, String, String)> = on_tx!(tx, c => sqlx::query_as(
        "SELECT r.seq, r.gpu_id, r.suite_version, g.slug
         FROM runs r JOIN gpus g ON g.id = r.gpu_id WHERE r.id = $1",
    )
    .bind(id)
    .fetch_optional(&mut *c)
    .await)?;
    let Some((seq, gpu_id, suite, gpu_slug)) = found else {
        return Ok(None);
    };
    on_tx!(tx, c => sqlx::query("UPDATE gpus SET runs = runs - 1 WHERE id = $1")
        .bind(gpu_id)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    let scenes: Vec<i64> = on_tx!(tx, c => sqlx::query_scalar(
        "SELECT scene FROM scene_results WHERE run_seq = $1 ORDER BY scene",
    )
    .bind(seq)
    .fetch_all(&mut *c)
    .await)?;
    on_tx!(tx, c => sqlx::query("DELETE FROM scene_results WHERE run_seq = $1")
        .bind(seq)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    on_tx!(tx, c => sqlx::query("DELETE FROM runs WHERE seq = $1")
        .bind(seq)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    lock_summaries(tx, false).await?;
    for scene in &scenes {
        let g = Group {
            gpu_id,
            suite: &suite,
            scene: *scene,
        };
        lock_group(tx, &g).await?;
        rebuild_group(tx, &g).await?;
    }

    // The suite and GPU rows as if the run had never arrived: gone when it was their
    // only run, else first and last seen from the runs that remain. The suite row is
    // taken last, as ingest takes it.
    on_tx!(tx, c => sqlx::query("UPDATE suites SET runs = runs - 1 WHERE suite_version = $1")
        .bind(&suite)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    on_tx!(tx, c => sqlx::query("DELETE FROM suites WHERE suite_version = $1 AND runs <= 0")
        .bind(&suite)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    on_tx!(tx, c => sqlx::query(
        "UPDATE suites SET
             first_run_seq = (SELECT MIN(seq) FROM runs WHERE suite_version = $1),
             first_seen = (SELECT received_at FROM runs WHERE seq =
                           (SELECT MIN(seq) FROM runs WHERE suite_version = $1)),
             last_seen = (SELECT received_at FROM runs WHERE seq =
                          (SELECT MAX(seq) FROM runs WHERE suite_version = $1))
         WHERE suite_version = $1",
    )
    .bind(&suite)
    .execute(&mut *c)
    .await.map(|_| ()))?;
    on_tx!(tx, c => sqlx::query("DELETE FROM gpus WHERE id = $1 AND runs <= 0")
        .bind(gpu_id)
        .execute(&mut *c)
        .await.map(|_| ()))?;
    on_tx!(tx, c => sqlx::query(
        "UPDATE gpus SET first_seen = (SELECT received_at FROM runs WHERE seq =
                                       (SELECT MIN(seq) FROM runs WHERE gpu_id = $1))
         WHERE id = $1",
    )
    .bind(gpu_id)
    .execute(&mut *c)
    .await.map(|_| ()))?;
    Ok(Some(Deleted {
        seq,
        gpu_slug,
        suite,
        groups: scenes.len(),
        moderation_entry: None,
    }))
}

/// Writes a group's summary row with these counts (ok, failed, with frame times) and
/// quantiles; the best run is read here, one seek at the top of `scene_results_group`.
async fn write_summary(
    tx: &mut Tx<'_, '_>,
    g: &Group<'_>,
    counts: (i64, i64, i64),
    q: Quantiles,
) -> Result<(), Error> {
    // Ties on FPS go to the newest run (the index is ordered by fps, then run_seq).
    let best: Option<(f64, String)> = on_tx!(tx, c => sqlx::query_as(
        "SELECT s.fps, r.id FROM scene_results s JOIN runs r ON r.seq = s.run_seq
         WHERE s.gpu_id = $1 AND s.suite_version = $2 AND s.scene = $3
           AND s.status = 'ok'
         ORDER BY s.fps DESC, s.run_seq DESC LIMIT 1",
    )
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .fetch_optional(&mut *c)
    .await)?;
    let row = StoredSummary::new(g.scene, counts, q, best);
    on_tx!(tx, c => sqlx::query(concat!(
        crate::summary_insert!(),
        " VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16)",
        crate::summary_upsert!()
    ))
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(row.shown.scene)
    .bind(row.shown.runs)
    .bind(row.shown.failed_runs)
    .bind(row.shown.median_fps)
    .bind(row.shown.q1_fps)
    .bind(row.shown.q3_fps)
    .bind(row.shown.best_fps)
    .bind(row.shown.best_run_id.as_deref())
    .bind(row.shown.median_frame_ms)
    .bind(row.frame_ms_runs)
    .bind(row.q1_seq)
    .bind(row.median_seq)
    .bind(row.q3_seq)
    .bind(row.frame_ms_seq)
    .execute(&mut *c)
    .await.map(|_| ()))?;
    Ok(())
}

/// Brings the summary row of one (GPU, suite version, scene) group up to date with the
/// scene result of run `seq` (already inserted). Counts are carried forward; quantiles
/// move from their previous anchors with a handful of index seeks (see [`quantile`]),
/// so the cost does not grow with the group; the best run is one seek at the end of
/// `scene_results_group`.
async fn update_summary(
    tx: &mut Tx<'_, '_>,
    g: &Group<'_>,
    seq: i64,
    scene: &SceneResult,
) -> Result<(), Error> {
    let prev: StoredSummary = on_tx!(tx, c => sqlx::query_as(concat!(
        "SELECT ",
        crate::summary_columns!(""),
        ", ",
        crate::anchor_columns!(""),
        " FROM gpu_scene_summary WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3"
    ))
    .bind(g.gpu_id)
    .bind(g.suite)
    .bind(g.scene)
    .fetch_optional(&mut *c)
    .await)?
    .unwrap_or_else(|| StoredSummary::empty(g.scene));

    let ok = scene.status == SceneStatus::Ok;
    let runs = prev.shown.runs + i64::from(ok);
    let failed_runs = prev.shown.failed_runs + i64::from(!ok);
    let mut frame_ms_runs = prev.frame_ms_runs;

    // A failed scene leaves the quantiles where they were.
    let mut q = prev.quantiles();
    if ok {
        let added = (scene.fps, seq);
        q.q1 = quantile(tx, Col::Fps, g, runs, 0.25, prev.q1_seq, added).await?;
        q.median = quantile(tx, Col::Fps, g, runs, 0.5, prev.median_seq, added).await?;
        q.q3 = quantile(tx, Col::Fps, g, runs, 0.75, prev.q3_seq, added).await?;
        if let Some(stats) = &scene.frame_ms {
            frame_ms_runs += 1;
            let added = (stats.median, seq);
            q.frame_ms = quantile(
                tx,
                Col::FrameMs,
                g,
                frame_ms_runs,
                0.5,
                prev.frame_ms_seq,
                added,
            )
            .await?;
        }
    }
    write_summary(tx, g, (runs, failed_runs, frame_ms_runs), q).await
}
