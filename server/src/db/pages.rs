//! Read queries behind the HTML pages.
//!
//! The overview pages (`/`, `/scenes/{n}`, `/compare`) read only the summary tables
//! (`gpu_scene_summary`, `gpus`, `suites`) through their indexes, so their cost grows with the
//! number of GPUs, not with the number of runs. Per-GPU and per-run pages read the rows of that
//! one GPU or run (`runs_gpu_seq`, `scene_results_group`, `runs.id`).

use super::api::{SceneSummary, GPU_COLUMNS};
use super::Store;
use crate::with_pool;

/// One suite version (hash of shaders and scene parameters) and how many runs it has.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Suite {
    pub suite_version: String,
    pub first_seen: String,
    pub last_seen: String,
    pub runs: i64,
}

/// Every suite version, newest first (the order of the suite selector; the first is the default).
pub async fn suites(db: &Store) -> sqlx::Result<Vec<Suite>> {
    with_pool!(db, pool => sqlx::query_as(
        "SELECT suite_version, first_seen, last_seen, runs FROM suites
         ORDER BY first_run_seq DESC",
    )
    .fetch_all(pool)
    .await)
}

/// A GPU as the server identified it: the same row as the API reads.
pub use super::api::{gpu_by_slug, run_by_id, GpuRow as Gpu, StoredRun};
use super::api::{StoredRunRow, STORED_RUN_COLUMNS};

/// Every GPU, by name (for the compare page's chooser).
pub async fn gpus(db: &Store) -> sqlx::Result<Vec<Gpu>> {
    with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {GPU_COLUMNS} FROM gpus ORDER BY name, slug"
    ))
    .fetch_all(pool)
    .await)
}

/// Distinct vendors (for the vendor filter).
pub async fn vendors(db: &Store) -> sqlx::Result<Vec<String>> {
    with_pool!(db, pool => sqlx::query_scalar("SELECT DISTINCT vendor FROM gpus ORDER BY vendor")
        .fetch_all(pool)
        .await)
}

/// One (GPU, scene) cell of the results table, from `gpu_scene_summary`, with its GPU.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SummaryRow {
    pub gpu_id: i64,
    pub slug: String,
    pub name: String,
    pub vendor: String,
    pub software: bool,
    pub suite_version: String,
    /// The cell's aggregate, as the API serves it.
    #[sqlx(flatten)]
    pub summary: SceneSummary,
}

const SUMMARY_COLUMNS: &str = concat!(
    "g.id AS gpu_id, g.slug, g.name, g.vendor, g.software, s.suite_version, ",
    crate::summary_columns!("s.")
);

/// Every summary cell of one suite version (index `gpu_scene_summary_scene`): the data of `/`.
pub async fn suite_summary(db: &Store, suite: &str) -> sqlx::Result<Vec<SummaryRow>> {
    summary_cells(db, suite, None).await
}

/// The summary cells of one scene in one suite version, fastest first (unmeasured last).
pub async fn scene_summary(db: &Store, suite: &str, scene: u8) -> sqlx::Result<Vec<SummaryRow>> {
    let mut rows = summary_cells(db, suite, Some(i64::from(scene))).await?;
    rows.sort_by(|a, b| match (a.summary.median_fps, b.summary.median_fps) {
        (Some(x), Some(y)) => y.total_cmp(&x),
        (x, y) => y.is_some().cmp(&x.is_some()),
    });
    Ok(rows)
}

/// The summary cells of a suite version, of one scene or of all.
///
/// These are the queries whose size grows with the number of GPUs (1,000 rows a scene, 5,000
/// for `/` at 1,000 GPUs), and sqlx's SQLite driver costs a few microseconds per row and
/// column. So SQLite packs the rows into one JSON array and serde unpacks it: about three times
/// faster at that size.
async fn summary_cells(
    db: &Store,
    suite: &str,
    scene: Option<i64>,
) -> sqlx::Result<Vec<SummaryRow>> {
    let filter = if scene.is_some() {
        "s.suite_version = $1 AND s.scene = $2"
    } else {
        "s.suite_version = $1"
    };
    let pool = match db {
        Store::Sqlite(s) => &s.pool,
        // PostgreSQL's driver decodes rows cheaply enough: the plain rows.
        Store::Postgres(crate::db::postgres::PostgresStore { pool, .. }) => {
            let sql = format!(
                "SELECT {SUMMARY_COLUMNS} FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
                 WHERE {filter}"
            );
            let q = sqlx::query_as(&sql).bind(suite);
            return match scene {
                Some(n) => q.bind(n).fetch_all(pool).await,
                None => q.fetch_all(pool).await,
            };
        }
    };
    let sql = format!(
        "SELECT json_group_array(json_array(g.id, g.slug, g.name, g.vendor, g.software,
                    s.suite_version, {}))
         FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
         WHERE {filter}",
        packed_columns()
    );
    let q = sqlx::query_scalar(&sql).bind(suite);
    let json: String = match scene {
        Some(n) => q.bind(n).fetch_one(pool).await?,
        None => q.fetch_one(pool).await?,
    };
    unpack(&json)
}

/// [`SceneSummary`]'s columns for SQLite's packed rows, each REAL one as exact text.
fn packed_columns() -> String {
    let cells: Vec<String> = crate::summary_columns!("s.")
        .split(", ")
        .map(|c| match c {
            "s.median_fps" | "s.q1_fps" | "s.q3_fps" | "s.best_fps" | "s.median_frame_ms" => {
                exact_real(c)
            }
            _ => c.to_owned(),
        })
        .collect();
    cells.join(", ")
}

/// The rows of [`summary_cells`]' packed JSON: the GPU's columns, the suite, then
/// [`packed_columns`].
fn unpack(json: &str) -> sqlx::Result<Vec<SummaryRow>> {
    type Packed = (
        i64,
        String,
        String,
        String,
        i64,
        String,
        i64,
        i64,
        i64,
        Option<String>,
        Option<String>,
        Option<String>,
        Option<String>,
        Option<String>,
        Option<String>,
    );
    let packed: Vec<Packed> = serde_json::from_str(json).map_err(decode_error)?;
    packed
        .into_iter()
        .map(|p| {
            Ok(SummaryRow {
                gpu_id: p.0,
                slug: p.1,
                name: p.2,
                vendor: p.3,
                software: p.4 != 0,
                suite_version: p.5,
                summary: SceneSummary {
                    scene: p.6,
                    runs: p.7,
                    failed_runs: p.8,
                    median_fps: exact_value(p.9)?,
                    q1_fps: exact_value(p.10)?,
                    q3_fps: exact_value(p.11)?,
                    best_fps: exact_value(p.12)?,
                    best_run_id: p.13,
                    median_frame_ms: exact_value(p.14)?,
                },
            })
        })
        .collect()
}

/// A REAL column as text that reads back as the same double, for rows SQLite packs as JSON:
/// JSON numbers from SQLite carry 15 significant digits, `%!.17g` all 17 (SQLite caps `%g` at
/// 16 digits without the `!`), so the packed rows equal the plain ones exactly.
pub(crate) fn exact_real(col: &str) -> String {
    format!("CASE WHEN {col} IS NULL THEN NULL ELSE printf('%!.17g', {col}) END")
}

/// The double an [`exact_real`] column wrote.
pub(crate) fn exact_value(v: Option<String>) -> sqlx::Result<Option<f64>> {
    v.map(|t| t.parse::<f64>().map_err(decode_error))
        .transpose()
}

/// A packed row that does not decode: the error sqlx gives for a column that does not.
pub(crate) fn decode_error(e: impl std::error::Error + Send + Sync + 'static) -> sqlx::Error {
    sqlx::Error::Decode(Box::new(e))
}

/// Every summary cell of the given GPUs, all suite versions (primary-key prefix lookups).
pub async fn gpus_summary(db: &Store, gpu_ids: &[i64]) -> sqlx::Result<Vec<SummaryRow>> {
    let ids = serde_json::to_string(gpu_ids).unwrap_or_else(|_| "[]".to_owned());
    let sql = format!(
        "SELECT {SUMMARY_COLUMNS} FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
         WHERE s.gpu_id {}",
        db.in_ids("$1")
    );
    with_pool!(db, pool => sqlx::query_as(&sql)
    .bind(ids)
    .fetch_all(pool)
    .await)
}

/// One combination of raw GL strings seen for a GPU.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RendererSeen {
    pub gl_vendor: String,
    pub gl_renderer: String,
    pub gl_version: String,
    pub driver_version: Option<String>,
    pub runs: i64,
    pub first: String,
    pub last: String,
}

pub async fn renderers_seen(db: &Store, gpu_id: i64) -> sqlx::Result<Vec<RendererSeen>> {
    with_pool!(db, pool => sqlx::query_as(
        "SELECT gl_vendor, gl_renderer, gl_version, driver_version, COUNT(*) AS runs,
                MIN(started_at) AS first, MAX(started_at) AS last
         FROM runs WHERE gpu_id = $1
         GROUP BY gl_vendor, gl_renderer, gl_version, driver_version
         ORDER BY last DESC",
    )
    .bind(gpu_id)
    .fetch_all(pool)
    .await)
}

/// One scene result of one run, with the run's identity (GPU page history, percentiles,
/// failures).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct ResultRow {
    pub run_id: String,
    pub run_seq: i64,
    pub started_at: String,
    pub suite_version: String,
    pub driver_version: Option<String>,
    pub scene: i64,
    pub status: String,
    pub error: Option<String>,
    pub frames: i64,
    pub fps: f64,
    pub median_ms: Option<f64>,
    pub p1_ms: Option<f64>,
    pub p99_ms: Option<f64>,
    pub rel_ci95: f64,
    pub timing_source: String,
}

const RESULT_COLUMNS: &str = "r.id AS run_id, r.seq AS run_seq, r.started_at, sr.suite_version,
    r.driver_version, sr.scene, sr.status, sr.error, sr.frames, sr.fps, sr.median_ms, sr.p1_ms,
    sr.p99_ms, sr.rel_ci95, sr.timing_source";

/// The newest `limit` scene results of a GPU in one suite version (index `scene_results_group`).
pub async fn gpu_results(
    db: &Store,
    gpu_id: i64,
    suite: &str,
    limit: i64,
) -> sqlx::Result<Vec<ResultRow>> {
    with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {RESULT_COLUMNS} FROM scene_results sr JOIN runs r ON r.seq = sr.run_seq
         WHERE sr.gpu_id = $1 AND sr.suite_version = $2
         ORDER BY sr.run_seq DESC, sr.scene LIMIT $3"
    ))
    .bind(gpu_id)
    .bind(suite)
    .bind(limit)
    .fetch_all(pool)
    .await)
}

/// The newest `limit` scene results of a GPU that were not `ok`, any suite version.
pub async fn gpu_failures(db: &Store, gpu_id: i64, limit: i64) -> sqlx::Result<Vec<ResultRow>> {
    with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {RESULT_COLUMNS} FROM scene_results sr JOIN runs r ON r.seq = sr.run_seq
         WHERE sr.gpu_id = $1 AND sr.status <> 'ok'
         ORDER BY sr.run_seq DESC, sr.scene LIMIT $2"
    ))
    .bind(gpu_id)
    .bind(limit)
    .fetch_all(pool)
    .await)
}

/// The newest run of a GPU that carries a `check` report.
pub async fn latest_checked_run(db: &Store, gpu_id: i64) -> sqlx::Result<Option<StoredRun>> {
    newest_run_where(db, gpu_id, "r.check_passed IS NOT NULL").await
}

/// The newest run of a GPU that carries a `quality` report. There is no column for it, so this
/// looks into the bodies of that GPU's runs (newest first, stopping at the first hit). The
/// canonical body has the key `"quality":` only when a report is present (an escaped string can
/// never contain the unescaped quotes), so a substring test rules out most runs before the JSON
/// parse that confirms it.
pub async fn latest_quality_run(db: &Store, gpu_id: i64) -> sqlx::Result<Option<StoredRun>> {
    let condition = match db {
        Store::Sqlite(_) => {
            "instr(r.body, '\"quality\":') > 0 AND json_type(r.body, '$.quality') = 'object'"
        }
        Store::Postgres(_) => {
            "strpos(r.body, '\"quality\":') > 0
             AND json_typeof(r.body::json -> 'quality') = 'object'"
        }
    };
    newest_run_where(db, gpu_id, condition).await
}

/// The newest run of GPU `gpu_id` (index `runs_gpu_seq`, newest first) for which the SQL
/// `condition` over `runs r` holds.
async fn newest_run_where(
    db: &Store,
    gpu_id: i64,
    condition: &str,
) -> sqlx::Result<Option<StoredRun>> {
    let row: Option<StoredRunRow> = with_pool!(db, pool => sqlx::query_as(&format!(
        "SELECT {STORED_RUN_COLUMNS} FROM runs r JOIN gpus g ON g.id = r.gpu_id
         WHERE r.gpu_id = $1 AND {condition} ORDER BY r.seq DESC LIMIT 1"
    ))
    .bind(gpu_id)
    .fetch_optional(pool)
    .await)?;
    row.map(StoredRunRow::parse).transpose()
}

/// For each of the given GPUs, its newest run in which `scene` of `suite` was measured.
pub async fn latest_ok_runs(
    db: &Store,
    gpu_ids: &[i64],
    suite: &str,
    scene: u8,
) -> sqlx::Result<Vec<StoredRun>> {
    let ids = serde_json::to_string(gpu_ids).unwrap_or_else(|_| "[]".to_owned());
    let sql = format!(
        "SELECT {STORED_RUN_COLUMNS} FROM runs r JOIN gpus g ON g.id = r.gpu_id
         WHERE r.seq IN (
            SELECT MAX(sr.run_seq) FROM scene_results sr
            WHERE sr.gpu_id {}
              AND sr.suite_version = $2 AND sr.scene = $3 AND sr.status = 'ok'
            GROUP BY sr.gpu_id)",
        db.in_ids("$1")
    );
    let rows: Vec<StoredRunRow> = with_pool!(db, pool => sqlx::query_as(&sql)
    .bind(ids)
    .bind(suite)
    .bind(i64::from(scene))
    .fetch_all(pool)
    .await)?;
    rows.into_iter().map(StoredRunRow::parse).collect()
}

/// Number of stored runs (to tell an empty server from a filter that matched nothing).
pub async fn run_count(db: &Store) -> sqlx::Result<i64> {
    // `suites.runs` is kept up to date on ingest; summing it avoids counting `runs`.
    with_pool!(db, pool => sqlx::query_scalar("SELECT CAST(COALESCE(SUM(runs), 0) AS BIGINT) FROM suites")
        .fetch_one(pool)
        .await)
}
