//! PostgreSQL's group commit: concurrent submissions to one server process go into shared
//! transactions, each stored with a fixed handful of multi-row statements (`UNNEST` of one
//! array per column), as SQLite's group commit does ([`super::batch`]).
//!
//! Per batch, in one transaction:
//! 1. one `SELECT` of the batch's ids already stored, and the batch checked against itself;
//! 2. one upsert of the batch's GPUs (in slug order), one insert of its runs, one of its scene
//!    results;
//! 3. the summary groups the batch touches locked — the table in ROW EXCLUSIVE mode, then one
//!    advisory transaction lock per group, in (GPU, suite, scene) order: the keys and the order
//!    of the per-run path, so that several server processes on one database, whichever path
//!    each takes, never update a summary from the same old row and never deadlock on each
//!    other's groups;
//! 4. one `SELECT` of the groups' summary rows, one of the values of the groups this process
//!    does not hold (or holds from before another writer changed them), one multi-row upsert
//!    of the rows;
//! 5. one upsert of the batch's suites, last (every run of a suite updates its row, which
//!    stays locked until commit).
//!
//! The group values a process holds are trusted only while the summary row it wrote is still
//! the row in the table ([`SummaryCache::take_valid`]): a write by another process changes
//! the row (its run count, at least), and the group is read again.

use super::batch::{
    classify, gpu_counts, remember, scene_rows, suite_counts, summarise, with_seqs, Prepared,
    SceneRow, StoredBatchRun, Written,
};
use super::{Added, Error, GroupKey, GroupValues, Inserted, Job, StoredSummary, SummaryCache};
use std::collections::{BTreeMap, HashMap};

type Tx<'t> = sqlx::Transaction<'t, sqlx::Postgres>;

/// Stores the runs of `batch` (inside the open transaction) with the summaries they change, and
/// returns each run's outcome in batch order. An `Err` leaves the transaction (and `cache`) in
/// an unknown state: the caller rolls back and clears the cache.
pub(super) async fn insert_set(
    tx: &mut Tx<'_>,
    cache: &mut SummaryCache,
    batch: &[Job],
    now: &str,
) -> Result<Vec<Result<Inserted, Error>>, Error> {
    // 1. Which runs are new.
    let ids: Vec<&str> = batch.iter().map(|j| j.prep.id.as_str()).collect();
    let stored: HashMap<String, String> =
        sqlx::query_as("SELECT id, body_sha256 FROM runs WHERE id = ANY($1)")
            .bind(&ids)
            .fetch_all(&mut **tx)
            .await?
            .into_iter()
            .collect();
    let (outcomes, fresh) = classify(batch, &stored);
    if fresh.is_empty() {
        return Ok(outcomes);
    }
    // 2. GPUs, runs, scene results.
    let rows = upsert_gpus(tx, &fresh, now).await?;
    let stored_runs = insert_runs(tx, rows, now).await?;
    let (scenes, touched) = scene_rows(&stored_runs);
    insert_scene_results(tx, &scenes).await?;
    // 3 and 4. The summaries.
    update_summaries(tx, cache, touched).await?;
    // 5. The suites, last.
    upsert_suites(tx, &stored_runs, now).await?;
    Ok(outcomes)
}

/// Upserts the batch's GPUs in slug order (two batches of two processes lock their rows in one
/// order) and pairs each new run with its GPU's id.
async fn upsert_gpus<'a>(
    tx: &mut Tx<'_>,
    fresh: &[&'a Prepared],
    now: &str,
) -> Result<Vec<(&'a Prepared, i64)>, Error> {
    let mut gpus = gpu_counts(fresh);
    gpus.sort_by(|a, b| a.0.slug.cmp(&b.0.slug));
    let gpu_ids: HashMap<String, i64> = sqlx::query_as(
        "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
         SELECT slug, name, vendor, software, $5, runs
         FROM UNNEST($1::text[], $2::text[], $3::text[], $4::bool[], $6::bigint[])
              WITH ORDINALITY AS g(slug, name, vendor, software, runs, k)
         ORDER BY k
         ON CONFLICT (slug) DO UPDATE SET runs = gpus.runs + excluded.runs
         RETURNING slug, id",
    )
    .bind(gpus.iter().map(|g| g.0.slug.as_str()).collect::<Vec<_>>())
    .bind(gpus.iter().map(|g| g.0.name.as_str()).collect::<Vec<_>>())
    .bind(gpus.iter().map(|g| g.0.vendor.as_str()).collect::<Vec<_>>())
    .bind(gpus.iter().map(|g| g.0.software).collect::<Vec<_>>())
    .bind(now)
    .bind(gpus.iter().map(|g| g.1).collect::<Vec<_>>())
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .collect();
    let mut rows = Vec::with_capacity(fresh.len());
    for p in fresh {
        let id = gpu_ids
            .get(&p.gpu.slug)
            .copied()
            .ok_or_else(|| Error::Anyhow(anyhow::anyhow!("no id for GPU {}", p.gpu.slug)))?;
        rows.push((*p, id));
    }
    Ok(rows)
}

/// Inserts the runs in batch order (so their seqs follow it); each run with its GPU id and seq.
async fn insert_runs<'a>(
    tx: &mut Tx<'_>,
    rows: Vec<(&'a Prepared, i64)>,
    now: &str,
) -> Result<Vec<StoredBatchRun<'a>>, Error> {
    let seqs: HashMap<String, i64> = sqlx::query_as(
        "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at, received_at,
                           gl_vendor, gl_renderer, gl_version, driver_version, check_passed,
                           body_sha256, body, submitted_by)
         SELECT id, gpu_id, suite_version, agent_version, started_at, $6, gl_vendor,
                gl_renderer, gl_version, driver_version, check_passed, body_sha256, body,
                submitted_by
         FROM UNNEST($1::text[], $2::bigint[], $3::text[], $4::text[], $5::text[], $7::text[],
                     $8::text[], $9::text[], $10::text[], $11::bool[], $12::text[], $13::text[],
                     $14::text[])
              WITH ORDINALITY AS r(id, gpu_id, suite_version, agent_version, started_at,
                                   gl_vendor, gl_renderer, gl_version, driver_version,
                                   check_passed, body_sha256, body, submitted_by, k)
         ORDER BY k
         RETURNING id, seq",
    )
    .bind(rows.iter().map(|r| r.0.id.as_str()).collect::<Vec<_>>())
    .bind(rows.iter().map(|r| r.1).collect::<Vec<_>>())
    .bind(rows.iter().map(|r| r.0.suite.as_str()).collect::<Vec<_>>())
    .bind(
        rows.iter()
            .map(|r| r.0.run.agent_version.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        rows.iter()
            .map(|r| r.0.started_at.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(now)
    .bind(
        rows.iter()
            .map(|r| r.0.run.machine.gl_vendor.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        rows.iter()
            .map(|r| r.0.run.machine.gl_renderer.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        rows.iter()
            .map(|r| r.0.run.machine.gl_version.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        rows.iter()
            .map(|r| r.0.gpu.driver_version.as_deref())
            .collect::<Vec<_>>(),
    )
    .bind(
        rows.iter()
            .map(|r| r.0.run.check.as_ref().map(|c| c.passed))
            .collect::<Vec<_>>(),
    )
    .bind(rows.iter().map(|r| r.0.sha.as_str()).collect::<Vec<_>>())
    .bind(rows.iter().map(|r| r.0.body.as_str()).collect::<Vec<_>>())
    .bind(
        rows.iter()
            .map(|r| r.0.submitted_by.as_deref())
            .collect::<Vec<_>>(),
    )
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .collect();
    with_seqs(rows, &seqs)
}

/// Inserts every scene result of the batch, one statement.
async fn insert_scene_results(tx: &mut Tx<'_>, scenes: &[SceneRow<'_>]) -> Result<(), Error> {
    let stats = |f: fn(&glperf_shared::FrameStats) -> f64| {
        scenes
            .iter()
            .map(|s| s.3.frame_ms.as_ref().map(f))
            .collect::<Vec<_>>()
    };
    sqlx::query(
        "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, error,
                                    frames, fps, mean_ms, median_ms, p1_ms, p99_ms, ci95_ms,
                                    rel_ci95, timing_source, busy)
         SELECT * FROM UNNEST($1::bigint[], $2::bigint[], $3::text[], $4::bigint[], $5::text[],
                              $6::text[], $7::bigint[], $8::float8[], $9::float8[],
                              $10::float8[], $11::float8[], $12::float8[], $13::float8[],
                              $14::float8[], $15::text[], $16::boolean[])",
    )
    .bind(scenes.iter().map(|s| s.2).collect::<Vec<_>>())
    .bind(scenes.iter().map(|s| s.1).collect::<Vec<_>>())
    .bind(
        scenes
            .iter()
            .map(|s| s.0.suite.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        scenes
            .iter()
            .map(|s| i64::from(s.3.scene))
            .collect::<Vec<_>>(),
    )
    .bind(
        scenes
            .iter()
            .map(|s| s.3.status.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        scenes
            .iter()
            .map(|s| s.3.error.as_deref())
            .collect::<Vec<_>>(),
    )
    .bind(
        scenes
            .iter()
            .map(|s| i64::try_from(s.3.frames).unwrap_or(i64::MAX))
            .collect::<Vec<_>>(),
    )
    .bind(scenes.iter().map(|s| s.3.fps).collect::<Vec<_>>())
    .bind(stats(|f| f.mean))
    .bind(stats(|f| f.median))
    .bind(stats(|f| f.p1))
    .bind(stats(|f| f.p99))
    .bind(scenes.iter().map(|s| s.3.ci95_ms).collect::<Vec<_>>())
    .bind(scenes.iter().map(|s| s.3.rel_ci95).collect::<Vec<_>>())
    .bind(
        scenes
            .iter()
            .map(|s| s.3.timing_source.as_str())
            .collect::<Vec<_>>(),
    )
    .bind(
        scenes
            .iter()
            .map(|s| s.3.diagnostics.load.as_ref().is_some_and(|l| l.busy))
            .collect::<Vec<_>>(),
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// Locks the touched groups, reads their rows, takes each group's values from the cache or
/// (one statement for all the others) from `scene_results`, and writes every summary row.
async fn update_summaries(
    tx: &mut Tx<'_>,
    cache: &mut SummaryCache,
    touched: BTreeMap<GroupKey, Vec<Added>>,
) -> Result<(), Error> {
    let keys: Vec<&GroupKey> = touched.keys().collect();
    lock_groups(tx, &keys).await?;
    let mut stored = summary_rows(tx, &keys).await?;
    let mut written: Vec<Written> = Vec::with_capacity(touched.len());
    let mut missing: Vec<GroupKey> = Vec::new();
    let mut pending: Vec<(GroupKey, Option<GroupValues>)> = Vec::with_capacity(touched.len());
    for (key, added) in touched {
        let row = stored.remove(&key);
        match cache.take_valid(&key, row.as_ref()) {
            Some(mut g) => {
                for a in &added {
                    g.add(a);
                }
                pending.push((key, Some(g)));
            }
            None => {
                cache.reads += 1;
                missing.push(key.clone());
                pending.push((key, None));
            }
        }
    }
    let mut loaded = load_groups(tx, &missing).await?;
    for (key, values) in pending {
        let values = match values {
            Some(v) => v,
            None => loaded.remove(&key).unwrap_or_default(),
        };
        written.push(summarise(key, values));
    }
    write_summaries(tx, &written).await?;
    remember(cache, written);
    Ok(())
}

/// Counts the runs in their suites' rows, in suite order: last in the transaction, since every
/// run of a suite updates its row and holds it until commit.
async fn upsert_suites(
    tx: &mut Tx<'_>,
    stored_runs: &[StoredBatchRun<'_>],
    now: &str,
) -> Result<(), Error> {
    let mut suites = suite_counts(stored_runs);
    suites.sort_by(|a, b| a.0.cmp(b.0));
    sqlx::query(
        "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq)
         SELECT suite_version, $2, $2, runs, first_run_seq
         FROM UNNEST($1::text[], $3::bigint[], $4::bigint[]) WITH ORDINALITY
              AS s(suite_version, runs, first_run_seq, k)
         ORDER BY k
         ON CONFLICT (suite_version) DO UPDATE
         SET last_seen = excluded.last_seen, runs = suites.runs + excluded.runs",
    )
    .bind(suites.iter().map(|s| s.0).collect::<Vec<_>>())
    .bind(now)
    .bind(suites.iter().map(|s| s.1).collect::<Vec<_>>())
    .bind(suites.iter().map(|s| s.2).collect::<Vec<_>>())
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// Column arrays of group keys, in the keys' order.
fn key_arrays(keys: &[&GroupKey]) -> (Vec<i64>, Vec<String>, Vec<i64>) {
    (
        keys.iter().map(|k| k.0).collect(),
        keys.iter().map(|k| k.1.clone()).collect(),
        keys.iter().map(|k| k.2).collect(),
    )
}

/// Locks the summary table for row updates and each group with the per-run path's advisory
/// key, in the keys' (sorted) order.
async fn lock_groups(tx: &mut Tx<'_>, keys: &[&GroupKey]) -> Result<(), Error> {
    sqlx::query("LOCK TABLE gpu_scene_summary IN ROW EXCLUSIVE MODE")
        .execute(&mut **tx)
        .await?;
    let (gpu, suite, scene) = key_arrays(keys);
    // PostgreSQL computes a volatile output column after the sort, so the locks are taken in
    // the ORDER BY's order.
    sqlx::query(
        "SELECT pg_advisory_xact_lock(hashtextextended(g::text || ':' || s || ':' || n::text, 0))
         FROM UNNEST($1::bigint[], $2::text[], $3::bigint[]) WITH ORDINALITY AS k(g, s, n, i)
         ORDER BY i",
    )
    .bind(gpu)
    .bind(suite)
    .bind(scene)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// A stored summary row with its key.
#[derive(sqlx::FromRow)]
struct KeyedRow {
    gpu_id: i64,
    suite_version: String,
    /// Its scene is the key's third part.
    #[sqlx(flatten)]
    row: StoredSummary,
}

/// The stored summary rows of the groups `keys`.
async fn summary_rows(
    tx: &mut Tx<'_>,
    keys: &[&GroupKey],
) -> Result<HashMap<GroupKey, StoredSummary>, Error> {
    let (gpu, suite, scene) = key_arrays(keys);
    Ok(sqlx::query_as::<_, KeyedRow>(concat!(
        "SELECT s.gpu_id, s.suite_version, ",
        crate::summary_columns!("s."),
        ", ",
        crate::anchor_columns!("s."),
        " FROM UNNEST($1::bigint[], $2::text[], $3::bigint[])
                 AS k(gpu_id, suite_version, scene)
             JOIN gpu_scene_summary s ON s.gpu_id = k.gpu_id
                  AND s.suite_version = k.suite_version AND s.scene = k.scene"
    ))
    .bind(gpu)
    .bind(suite)
    .bind(scene)
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .map(|k| ((k.gpu_id, k.suite_version, k.row.shown.scene), k.row))
    .collect())
}

/// One group's values as one row of arrays.
#[derive(sqlx::FromRow)]
struct LoadedGroup {
    gpu_id: i64,
    suite_version: String,
    scene: i64,
    fps: Vec<f64>,
    fps_seq: Vec<i64>,
    frame_ms: Vec<f64>,
    frame_ms_seq: Vec<i64>,
    failed: i64,
    best_run_id: Option<String>,
}

/// The values of the groups `keys` read from `scene_results` (which already hold the batch's
/// results), one statement for all: each group's values come back as arrays, in the order of
/// the group's indexes (value, then run).
async fn load_groups(
    tx: &mut Tx<'_>,
    keys: &[GroupKey],
) -> Result<HashMap<GroupKey, GroupValues>, Error> {
    if keys.is_empty() {
        return Ok(HashMap::new());
    }
    let refs: Vec<&GroupKey> = keys.iter().collect();
    let (gpu, suite, scene) = key_arrays(&refs);
    let rows: Vec<LoadedGroup> = sqlx::query_as(
        "SELECT k.gpu_id, k.suite_version, k.scene,
                COALESCE(array_agg(r.fps ORDER BY r.fps, r.run_seq)
                         FILTER (WHERE r.status = 'ok'), '{}') AS fps,
                COALESCE(array_agg(r.run_seq ORDER BY r.fps, r.run_seq)
                         FILTER (WHERE r.status = 'ok'), '{}') AS fps_seq,
                COALESCE(array_agg(r.median_ms ORDER BY r.median_ms, r.run_seq)
                         FILTER (WHERE r.status = 'ok' AND r.median_ms IS NOT NULL), '{}')
                    AS frame_ms,
                COALESCE(array_agg(r.run_seq ORDER BY r.median_ms, r.run_seq)
                         FILTER (WHERE r.status = 'ok' AND r.median_ms IS NOT NULL), '{}')
                    AS frame_ms_seq,
                COUNT(*) FILTER (WHERE r.status <> 'ok') AS failed,
                (SELECT runs.id FROM runs WHERE runs.seq =
                    (array_agg(r.run_seq ORDER BY r.fps DESC, r.run_seq DESC)
                     FILTER (WHERE r.status = 'ok'))[1]) AS best_run_id
         FROM UNNEST($1::bigint[], $2::text[], $3::bigint[]) AS k(gpu_id, suite_version, scene)
         JOIN scene_results r ON r.gpu_id = k.gpu_id AND r.suite_version = k.suite_version
              AND r.scene = k.scene
         GROUP BY k.gpu_id, k.suite_version, k.scene",
    )
    .bind(gpu)
    .bind(suite)
    .bind(scene)
    .fetch_all(&mut **tx)
    .await?;
    Ok(rows
        .into_iter()
        .map(|g| {
            let mut values = GroupValues::from_columns(
                g.fps.into_iter().zip(g.fps_seq).collect(),
                g.frame_ms.into_iter().zip(g.frame_ms_seq).collect(),
                g.failed,
            );
            values.best_run_id = g.best_run_id;
            ((g.gpu_id, g.suite_version, g.scene), values)
        })
        .collect())
}

/// The summary rows of `written`, one multi-row upsert.
async fn write_summaries(tx: &mut Tx<'_>, written: &[Written]) -> Result<(), Error> {
    fn column<T>(written: &[Written], f: impl Fn(&StoredSummary) -> T) -> Vec<T> {
        written.iter().map(|w| f(&w.2)).collect()
    }
    let keys: Vec<&GroupKey> = written.iter().map(|w| &w.0).collect();
    let (gpu, suite, _) = key_arrays(&keys);
    sqlx::query(concat!(
        crate::summary_insert!(),
        " SELECT * FROM UNNEST($1::bigint[], $2::text[], $3::bigint[], $4::bigint[],
                               $5::bigint[], $6::float8[], $7::float8[], $8::float8[],
                               $9::float8[], $10::text[], $11::float8[], $12::bigint[],
                               $13::bigint[], $14::bigint[], $15::bigint[], $16::bigint[])",
        crate::summary_upsert!()
    ))
    .bind(gpu)
    .bind(suite)
    .bind(column(written, |r| r.shown.scene))
    .bind(column(written, |r| r.shown.runs))
    .bind(column(written, |r| r.shown.failed_runs))
    .bind(column(written, |r| r.shown.median_fps))
    .bind(column(written, |r| r.shown.q1_fps))
    .bind(column(written, |r| r.shown.q3_fps))
    .bind(column(written, |r| r.shown.best_fps))
    .bind(column(written, |r| r.shown.best_run_id.clone()))
    .bind(column(written, |r| r.shown.median_frame_ms))
    .bind(column(written, |r| r.frame_ms_runs))
    .bind(column(written, |r| r.q1_seq))
    .bind(column(written, |r| r.median_seq))
    .bind(column(written, |r| r.q3_seq))
    .bind(column(written, |r| r.frame_ms_seq))
    .execute(&mut **tx)
    .await?;
    Ok(())
}
