//! Read queries behind the REST API. List queries are keyset-paginated (`seq < cursor`,
//! `slug > cursor`) so a page costs the same however deep it is, and aggregates come from
//! `gpu_scene_summary` only, never from scanning runs.

use super::Store;
use crate::with_pool;
use glperf_shared::Run;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A GPU as the server identified it from `gl_renderer`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, sqlx::FromRow, ToSchema)]
pub struct GpuRef {
    /// URL slug, e.g. `nvidia-geforce-gtx-480`.
    pub slug: String,
    /// Canonical name, e.g. `NVIDIA GeForce GTX 480`.
    pub name: String,
    pub vendor: String,
    /// True for software renderers (llvmpipe, softpipe, swrast).
    pub software: bool,
}

/// A GPU with its database id and run count.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct GpuRow {
    pub id: i64,
    pub slug: String,
    pub name: String,
    pub vendor: String,
    pub software: bool,
    pub first_seen: String,
    pub runs: i64,
}

/// The columns of [`GpuRow`] in `gpus`.
pub(crate) const GPU_COLUMNS: &str = "id, slug, name, vendor, software, first_seen, runs";

impl GpuRow {
    pub fn as_ref(&self) -> GpuRef {
        GpuRef {
            slug: self.slug.clone(),
            name: self.name.clone(),
            vendor: self.vendor.clone(),
            software: self.software,
        }
    }
}

pub use super::summary_row::SceneSummary;

/// [`SceneSummary`]'s columns, unqualified.
const SUMMARY_COLUMNS: &str = crate::summary_columns!("");

/// The newest suite version: the one whose first run arrived last.
pub async fn newest_suite(db: &Store) -> sqlx::Result<Option<String>> {
    with_pool!(db, pool => sqlx::query_scalar("SELECT suite_version FROM suites ORDER BY first_run_seq DESC LIMIT 1")
        .fetch_optional(pool)
        .await)
}

pub async fn suite_exists(db: &Store, suite: &str) -> sqlx::Result<bool> {
    let n: i64 = with_pool!(db, pool => sqlx::query_scalar("SELECT COUNT(*) FROM suites WHERE suite_version = $1")
        .bind(suite)
        .fetch_one(pool)
        .await)?;
    Ok(n > 0)
}

pub async fn gpu_by_slug(db: &Store, slug: &str) -> sqlx::Result<Option<GpuRow>> {
    with_pool!(db, pool => sqlx::query_as(&format!("SELECT {GPU_COLUMNS} FROM gpus WHERE slug = $1"))
        .bind(slug)
        .fetch_optional(pool)
        .await)
}

/// A run as stored, with its GPU.
#[derive(Debug, Clone)]
pub struct StoredRun {
    pub run: Run,
    pub received_at: String,
    pub driver_version: Option<String>,
    pub gpu: GpuRow,
}

#[derive(sqlx::FromRow)]
pub(super) struct StoredRunRow {
    body: String,
    received_at: String,
    driver_version: Option<String>,
    #[sqlx(flatten)]
    gpu: GpuRow,
}

impl StoredRunRow {
    pub(super) fn parse(self) -> sqlx::Result<StoredRun> {
        let run = serde_json::from_str(&self.body).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
        Ok(StoredRun {
            run,
            received_at: self.received_at,
            driver_version: self.driver_version,
            gpu: self.gpu,
        })
    }
}

pub(super) const STORED_RUN_COLUMNS: &str =
    "r.body, r.received_at, r.driver_version, g.id, g.slug, g.name,
    g.vendor, g.software, g.first_seen, g.runs";

/// The run stored under `id` (hyphenated lower-case UUID), parsed, with its GPU: the one
/// lookup of a run by id, for the API and the pages alike.
pub async fn run_by_id(db: &Store, id: &str) -> sqlx::Result<Option<StoredRun>> {
    let row: Option<StoredRunRow> = with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {STORED_RUN_COLUMNS} FROM runs r JOIN gpus g ON g.id = r.gpu_id WHERE r.id = $1"
    ))
    .bind(id)
    .fetch_optional(pool)
    .await)?;
    row.map(StoredRunRow::parse).transpose()
}

/// A run in a list, without its body.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RunListRow {
    pub seq: i64,
    pub id: String,
    pub suite_version: String,
    pub agent_version: String,
    pub started_at: String,
    pub received_at: String,
    pub slug: String,
    pub name: String,
    pub vendor: String,
    pub software: bool,
    /// Some scene was measured on a busy machine.
    pub busy: bool,
}

/// One scene of a listed run.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RunSceneRow {
    pub run_seq: i64,
    pub scene: i64,
    pub status: String,
    pub fps: f64,
}

/// Up to `limit` runs older than `before` (newest first), of one GPU or all.
pub async fn list_runs(
    db: &Store,
    gpu_id: Option<i64>,
    before: i64,
    limit: i64,
) -> sqlx::Result<Vec<RunListRow>> {
    // Ingest's per-scene `busy` flag (primary key `(run_seq, scene)`): no run body is read.
    let columns = "SELECT r.seq, r.id, r.suite_version, r.agent_version, r.started_at,
                r.received_at, g.slug, g.name, g.vendor, g.software,
                EXISTS (SELECT 1 FROM scene_results sr WHERE sr.run_seq = r.seq AND sr.busy)
                    AS busy
         FROM runs r JOIN gpus g ON g.id = r.gpu_id";
    // Two statements rather than `($1 IS NULL OR r.gpu_id = $1)`, which would keep SQLite from
    // using `runs_gpu_seq`.
    match gpu_id {
        Some(gpu_id) => {
            with_pool!(db, pool => sqlx::query_as(&format!(
                "{columns} WHERE r.gpu_id = $1 AND r.seq < $2 ORDER BY r.seq DESC LIMIT $3"
            ))
            .bind(gpu_id)
            .bind(before)
            .bind(limit)
            .fetch_all(pool)
            .await)
        }
        None => {
            with_pool!(db, pool => sqlx::query_as(&format!(
                "{columns} WHERE r.seq < $1 ORDER BY r.seq DESC LIMIT $2"
            ))
            .bind(before)
            .bind(limit)
            .fetch_all(pool)
            .await)
        }
    }
}

/// Scene results of the runs with the given sequence numbers.
pub async fn scenes_of_runs(db: &Store, seqs: &[i64]) -> sqlx::Result<Vec<RunSceneRow>> {
    let ids = serde_json::Value::from(seqs.to_vec()).to_string();
    let sql = format!(
        "SELECT run_seq, scene, status, fps FROM scene_results
         WHERE run_seq {} ORDER BY run_seq, scene",
        db.in_ids("$1")
    );
    with_pool!(db, pool => sqlx::query_as(&sql)
    .bind(ids)
    .fetch_all(pool)
    .await)
}

/// Up to `limit` GPUs whose slug sorts after `after`.
pub async fn list_gpus(db: &Store, after: &str, limit: i64) -> sqlx::Result<Vec<GpuRow>> {
    with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {GPU_COLUMNS} FROM gpus WHERE slug > $1 ORDER BY slug LIMIT $2"
    ))
    .bind(after)
    .bind(limit)
    .fetch_all(pool)
    .await)
}

/// A summary row with the GPU it belongs to.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct GpuSummaryRow {
    pub gpu_id: i64,
    #[sqlx(flatten)]
    pub summary: SceneSummary,
}

/// Summaries of one suite for the given GPUs.
pub async fn summaries_for_gpus(
    db: &Store,
    suite: &str,
    gpu_ids: &[i64],
) -> sqlx::Result<Vec<GpuSummaryRow>> {
    let ids = serde_json::Value::from(gpu_ids.to_vec()).to_string();
    let sql = format!(
        "SELECT gpu_id, {SUMMARY_COLUMNS} FROM gpu_scene_summary
         WHERE suite_version = $1 AND gpu_id {}
         ORDER BY gpu_id, scene",
        db.in_ids("$2")
    );
    with_pool!(db, pool => sqlx::query_as(&sql)
    .bind(suite)
    .bind(ids)
    .fetch_all(pool)
    .await)
}

/// A summary row with its suite version.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SuiteSummaryRow {
    pub suite_version: String,
    pub first_run_seq: i64,
    #[sqlx(flatten)]
    pub summary: SceneSummary,
}

/// Every summary of one GPU, newest suite first.
pub async fn summaries_of_gpu(
    db: &Store,
    gpu_id: i64,
    suite: Option<&str>,
) -> sqlx::Result<Vec<SuiteSummaryRow>> {
    with_pool!(db, pool => sqlx::query_as(
        concat!("SELECT s.suite_version, u.first_run_seq, ", crate::summary_columns!("s."), "
         FROM gpu_scene_summary s JOIN suites u ON u.suite_version = s.suite_version
         WHERE s.gpu_id = $1 AND ($2 IS NULL OR s.suite_version = $2)
         ORDER BY u.first_run_seq DESC, s.scene"),
    )
    .bind(gpu_id)
    .bind(suite)
    .fetch_all(pool)
    .await)
}

/// A summary row with the GPU's identity, for a scene across GPUs.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SceneGpuRow {
    #[sqlx(flatten)]
    pub gpu: GpuRef,
    #[sqlx(flatten)]
    pub summary: SceneSummary,
}

/// One row per GPU for scene `scene` of suite `suite`, fastest (median FPS) first; GPUs where
/// the scene never ran go last.
pub async fn scene_results(db: &Store, suite: &str, scene: i64) -> sqlx::Result<Vec<SceneGpuRow>> {
    with_pool!(db, pool => sqlx::query_as(
        concat!("SELECT g.slug, g.name, g.vendor, g.software, ", crate::summary_columns!("s."), "
         FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
         WHERE s.suite_version = $1 AND s.scene = $2
         ORDER BY s.median_fps IS NULL, s.median_fps DESC, g.slug"),
    )
    .bind(suite)
    .bind(scene)
    .fetch_all(pool)
    .await)
}

/// Row counts of the tables a run writes to, for tests that check nothing changed.
pub async fn row_counts(db: &Store) -> sqlx::Result<[i64; 5]> {
    let (a, b, c, d, e): (i64, i64, i64, i64, i64) = with_pool!(db, pool => sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM runs), (SELECT COUNT(*) FROM scene_results),
                (SELECT COUNT(*) FROM gpu_scene_summary), (SELECT COUNT(*) FROM gpus),
                (SELECT COUNT(*) FROM suites)",
    )
    .fetch_one(pool)
    .await)?;
    Ok([a, b, c, d, e])
}
