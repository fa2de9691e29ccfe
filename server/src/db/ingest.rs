//! Where a run is stored: [`insert_run`] writes the run, its scene results and the summaries
//! they change in one SQLite transaction, so a run lands whole or not at all, and the pages read
//! only the summary tables however many runs there are.

use crate::db::gpu_identity;
use crate::error::Error;
use chrono::{SecondsFormat, Utc};
use glperf_shared::{Run, SceneStatus};
use sqlx::{Sqlite, SqlitePool, Transaction};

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

/// Stores `run` (already validated) with its scene results, and recomputes the summary rows of
/// every (GPU, suite version, scene) group it touches, in one transaction.
///
/// Idempotent: the same id with the same canonical body gives [`Inserted::Unchanged`] and writes
/// nothing; the same id with another body is [`Error::Conflict`].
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
    .bind(&run.suite_version)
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
    .bind(&run.suite_version)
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
        .bind(&run.suite_version)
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

    let mut scenes: Vec<u8> = run.scenes.iter().map(|s| s.scene).collect();
    scenes.sort_unstable();
    scenes.dedup();
    for scene in scenes {
        recompute_summary(&mut tx, gpu_id, &run.suite_version, i64::from(scene)).await?;
    }

    tx.commit().await?;
    Ok(Inserted::Created)
}

/// Linear-interpolation quantile (Hyndman–Fan type 7, numpy's default) of a sorted sequence of
/// `n` values, given where its two neighbours sit: position `h = (n - 1) * p`.
fn quantile_position(n: i64, p: f64) -> (i64, f64) {
    let h = (n - 1) as f64 * p;
    let lo = h.floor();
    (lo as i64, h - lo)
}

/// Reads the value at rank `rank` and the one after it from an ordered, index-backed query
/// (`LIMIT 2 OFFSET ?4`), and interpolates between them.
async fn interpolated(
    tx: &mut Transaction<'static, Sqlite>,
    sql: &'static str,
    (gpu_id, suite, scene): (i64, &str, i64),
    n: i64,
    p: f64,
) -> Result<Option<f64>, Error> {
    if n == 0 {
        return Ok(None);
    }
    let (rank, frac) = quantile_position(n, p);
    let values: Vec<f64> = sqlx::query_scalar(sql)
        .bind(gpu_id)
        .bind(suite)
        .bind(scene)
        .bind(rank)
        .fetch_all(&mut **tx)
        .await?;
    Ok(match values.as_slice() {
        [] => None,
        [a] => Some(*a),
        [a, b, ..] => Some(a + frac * (b - a)),
    })
}

/// Recomputes the summary row of one (GPU, suite version, scene) group from its scene results.
/// Every statistic is read through `scene_results_group` / `scene_results_frame_ms`, so the cost
/// is a walk along one index range, never a load of the group's rows.
async fn recompute_summary(
    tx: &mut Transaction<'static, Sqlite>,
    gpu_id: i64,
    suite: &str,
    scene: i64,
) -> Result<(), Error> {
    let ok = SceneStatus::Ok.as_str();
    let (runs, failed_runs): (i64, i64) = sqlx::query_as(
        "SELECT COALESCE(SUM(status = ?4), 0), COALESCE(SUM(status <> ?4), 0)
         FROM scene_results WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3",
    )
    .bind(gpu_id)
    .bind(suite)
    .bind(scene)
    .bind(ok)
    .fetch_one(&mut **tx)
    .await?;

    const FPS_AT: &str = "SELECT fps FROM scene_results
         WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
         ORDER BY fps LIMIT 2 OFFSET ?4";
    const FRAME_MS_AT: &str = "SELECT median_ms FROM scene_results
         WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
           AND median_ms IS NOT NULL
         ORDER BY median_ms LIMIT 2 OFFSET ?4";
    let group = (gpu_id, suite, scene);

    let median_fps = interpolated(tx, FPS_AT, group, runs, 0.5).await?;
    let q1_fps = interpolated(tx, FPS_AT, group, runs, 0.25).await?;
    let q3_fps = interpolated(tx, FPS_AT, group, runs, 0.75).await?;

    let with_ms: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM scene_results
         WHERE gpu_id = ?1 AND suite_version = ?2 AND scene = ?3 AND status = 'ok'
           AND median_ms IS NOT NULL",
    )
    .bind(gpu_id)
    .bind(suite)
    .bind(scene)
    .fetch_one(&mut **tx)
    .await?;
    let median_frame_ms = interpolated(tx, FRAME_MS_AT, group, with_ms, 0.5).await?;

    // Ties on FPS go to the newest run (the index is ordered by fps, then run_seq).
    let best: Option<(f64, String)> = sqlx::query_as(
        "SELECT s.fps, r.id FROM scene_results s JOIN runs r ON r.seq = s.run_seq
         WHERE s.gpu_id = ?1 AND s.suite_version = ?2 AND s.scene = ?3 AND s.status = 'ok'
         ORDER BY s.fps DESC, s.run_seq DESC LIMIT 1",
    )
    .bind(gpu_id)
    .bind(suite)
    .bind(scene)
    .fetch_optional(&mut **tx)
    .await?;
    let (best_fps, best_run_id) = best.map_or((None, None), |(f, id)| (Some(f), Some(id)));

    sqlx::query(
        "INSERT INTO gpu_scene_summary (gpu_id, suite_version, scene, runs, failed_runs,
                                        median_fps, q1_fps, q3_fps, best_fps, best_run_id,
                                        median_frame_ms)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)
         ON CONFLICT (gpu_id, suite_version, scene) DO UPDATE SET
             runs = excluded.runs, failed_runs = excluded.failed_runs,
             median_fps = excluded.median_fps, q1_fps = excluded.q1_fps,
             q3_fps = excluded.q3_fps, best_fps = excluded.best_fps,
             best_run_id = excluded.best_run_id, median_frame_ms = excluded.median_frame_ms",
    )
    .bind(gpu_id)
    .bind(suite)
    .bind(scene)
    .bind(runs)
    .bind(failed_runs)
    .bind(median_fps)
    .bind(q1_fps)
    .bind(q3_fps)
    .bind(best_fps)
    .bind(best_run_id)
    .bind(median_frame_ms)
    .execute(&mut **tx)
    .await?;
    Ok(())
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
