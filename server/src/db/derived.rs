//! What the server derives from a GPU's stored runs beyond ingest's summaries: results per
//! driver version, changes between consecutive driver versions, and the error-bar audit of each
//! GPU × driver × scene.
//!
//! One computation, two places it runs:
//! - **On read, for one GPU** ([`gpu_results`] then the pure [`per_driver`], [`changes`],
//!   [`summaries`]): the GPU page and `/api/v1/gpus/{slug}/scenes?driver=` read that GPU's
//!   scene results (a GPU has few runs) and are never stale.
//! - **Cached, for pages across GPUs** (`/changes`, `/api/v1/changes`, the audits of a scene):
//!   `driver_summary` and `driver_changes` hold the same figures for every GPU. [`refresh_stale`]
//!   recomputes the GPUs whose generation moved since their rows were written (`derived_state`;
//!   every insert, delete and regroup raises a GPU's generation in its own transaction). It runs
//!   in the background after writes ([`super::refresher`]), never in a reader: pages and API
//!   answers read the cache as it stands and never wait for the writer. Ingest never writes
//!   these tables, so its write path and its cost stay as they are.

use super::api::SceneSummary;
use super::pages::{decode_error, exact_real, exact_value};
use super::tx::{on_tx, Tx};
use super::{PoolRef, Store};
use crate::stats::{self, RatioCi};
use crate::with_pool;
use glperf_shared::audit::{audit, CiAudit, Verdict};
use glperf_shared::gpu::cmp_versions;
use std::collections::BTreeMap;

/// One scene result of one run of a GPU, with the run's driver version.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct GpuResult {
    pub run_id: String,
    pub run_seq: i64,
    pub received_at: String,
    /// As parsed from `GL_VERSION`; empty when it names none.
    pub driver_version: String,
    pub suite_version: String,
    pub scene: i64,
    pub status: String,
    pub fps: f64,
    pub mean_ms: Option<f64>,
    pub median_ms: Option<f64>,
    pub ci95_ms: f64,
    /// The machine was busy while this scene of the run was measured (its `load.busy`): left
    /// out of the error-bar audit.
    pub busy: bool,
}

impl GpuResult {
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// [`GpuResult`]s of GPU `$1`, oldest run first (index `scene_results_group`). `busy` is the
/// column ingest writes from the scene's `load.busy`: no run body is read.
const RESULT_SQL: &str = "SELECT r.id AS run_id, r.seq AS run_seq, r.received_at,
        COALESCE(r.driver_version, '') AS driver_version, sr.suite_version, sr.scene,
        sr.status, sr.fps, sr.mean_ms, sr.median_ms, sr.ci95_ms, sr.busy
    FROM scene_results sr JOIN runs r ON r.seq = sr.run_seq
    WHERE sr.gpu_id = $1 ORDER BY sr.run_seq, sr.scene";

/// Every scene result of GPU `gpu_id`, oldest run first (index `scene_results_group`).
pub async fn gpu_results(db: &Store, gpu_id: i64) -> sqlx::Result<Vec<GpuResult>> {
    match db.readers() {
        PoolRef::Sqlite(pool) => {
            let json: String = sqlx::query_scalar(&packed_results("$1"))
                .bind(gpu_id)
                .fetch_one(pool)
                .await?;
            unpack_results(&json)
        }
        PoolRef::Postgres(pool) => {
            sqlx::query_as(RESULT_SQL)
                .bind(gpu_id)
                .fetch_all(pool)
                .await
        }
    }
}

/// SQLite: [`RESULT_SQL`]'s rows for GPU `gpu` (an SQL expression) as one JSON array, in the
/// same order, each REAL column as exact text ([`exact_real`]). A GPU of 100 runs has about 500
/// rows of 12 columns; sqlx's SQLite driver copies every value on its connection's thread and
/// frees it on the caller's, under SQLite's allocator mutex. Measured with the page bench
/// under 100 runs/s (perf, 2-core VM; docs/measurements.md, "Where the ingest's CPU goes"):
/// the refresh was two thirds of the background lane's CPU, mostly these copies; one value of
/// about 100 kB instead costs one copy and a JSON parse, and the CPU per stored run fell by
/// 30–40 %.
fn packed_results(gpu: &str) -> String {
    format!(
        "SELECT json_group_array(json_array(r.id, r.seq, r.received_at,
                    COALESCE(r.driver_version, ''), sr.suite_version, sr.scene, sr.status,
                    {}, {}, {}, {}, sr.busy) ORDER BY sr.run_seq, sr.scene)
         FROM scene_results sr JOIN runs r ON r.seq = sr.run_seq WHERE sr.gpu_id = {gpu}",
        exact_real("sr.fps"),
        exact_real("sr.mean_ms"),
        exact_real("sr.median_ms"),
        exact_real("sr.ci95_ms"),
    )
}

/// One row of [`packed_results`]' JSON, its cells in order (serde reads a struct from an
/// array field by field); the doubles as exact text.
#[derive(serde::Deserialize)]
struct PackedResult {
    run_id: String,
    run_seq: i64,
    received_at: String,
    driver_version: String,
    suite_version: String,
    scene: i64,
    status: String,
    fps: String,
    mean_ms: Option<String>,
    median_ms: Option<String>,
    ci95_ms: String,
    busy: i64,
}

/// The rows of [`packed_results`]' JSON.
fn unpack_results(json: &str) -> sqlx::Result<Vec<GpuResult>> {
    let packed: Vec<PackedResult> = serde_json::from_str(json).map_err(decode_error)?;
    let real = |t: String| t.parse::<f64>().map_err(decode_error);
    packed
        .into_iter()
        .map(|p| {
            Ok(GpuResult {
                run_id: p.run_id,
                run_seq: p.run_seq,
                received_at: p.received_at,
                driver_version: p.driver_version,
                suite_version: p.suite_version,
                scene: p.scene,
                status: p.status,
                fps: real(p.fps)?,
                mean_ms: exact_value(p.mean_ms)?,
                median_ms: exact_value(p.median_ms)?,
                ci95_ms: real(p.ci95_ms)?,
                busy: p.busy != 0,
            })
        })
        .collect()
}

/// One GPU × suite × scene × driver version.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverSummary {
    pub suite_version: String,
    pub scene: i64,
    /// Empty when the runs' `GL_VERSION` names no driver version.
    pub driver_version: String,
    /// Runs that measured the scene (status `ok`).
    pub runs: i64,
    pub median_fps: Option<f64>,
    pub q1_fps: Option<f64>,
    pub q3_fps: Option<f64>,
    /// The first run with this driver (arrival order).
    pub first_seq: i64,
    /// The error-bar audit of the group's non-busy runs ([`glperf_shared::audit`]): how many
    /// intervals hold the others' median, the busy runs left out, the verdict (`too_few` below
    /// [`glperf_shared::audit::MIN_AUDIT_RUNS`] non-busy runs). `Some` for every group.
    pub ci_audit: Option<CiAudit>,
}

/// Key of a group: suite, scene, driver.
type Key = (String, i64, String);

/// A suite × scene's driver versions, each with its ok results.
type DriverRuns<'a> = Vec<(String, Vec<&'a GpuResult>)>;

fn by_driver(rows: &[GpuResult]) -> BTreeMap<Key, Vec<&GpuResult>> {
    let mut groups: BTreeMap<Key, Vec<&GpuResult>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.ok()) {
        groups
            .entry((r.suite_version.clone(), r.scene, r.driver_version.clone()))
            .or_default()
            .push(r);
    }
    groups
}

/// Median and quartiles of the runs' FPS per suite × scene × driver, with the error-bar audit;
/// ordered by suite, scene and driver version (oldest release first).
pub fn per_driver(rows: &[GpuResult]) -> Vec<DriverSummary> {
    let mut out: Vec<DriverSummary> = by_driver(rows)
        .into_iter()
        .map(|((suite_version, scene, driver_version), rs)| {
            let mut fps: Vec<f64> = rs.iter().map(|r| r.fps).collect();
            fps.sort_by(f64::total_cmp);
            let bars: Vec<(f64, f64)> = rs
                .iter()
                .filter(|r| !r.busy)
                .filter_map(|r| r.mean_ms.map(|m| (m, r.ci95_ms)))
                .collect();
            let busy = rs.iter().filter(|r| r.busy).count();
            DriverSummary {
                runs: rs.len() as i64,
                median_fps: stats::quantile(&fps, 0.5),
                q1_fps: stats::quantile(&fps, 0.25),
                q3_fps: stats::quantile(&fps, 0.75),
                first_seq: rs.iter().map(|r| r.run_seq).min().unwrap_or(0),
                ci_audit: Some(audit(&bars, u32::try_from(busy).unwrap_or(u32::MAX))),
                suite_version,
                scene,
                driver_version,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        (&a.suite_version, a.scene)
            .cmp(&(&b.suite_version, b.scene))
            .then_with(|| cmp_versions(&a.driver_version, &b.driver_version))
    });
    out
}

/// A significant change between two consecutive driver versions of one GPU in one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    pub suite_version: String,
    pub scene: i64,
    pub from_driver: String,
    pub to_driver: String,
    pub from_runs: i64,
    pub to_runs: i64,
    /// New over old: ratio of the geometric means of the runs' FPS, with its 95% interval.
    pub ratio: RatioCi,
    /// When the newer driver's first run arrived: changes are listed newest first by it.
    pub to_first_seq: i64,
    pub to_first_seen: String,
}

/// The significant changes between consecutive driver versions (ordered as releases, among the
/// versions with at least [`stats::MIN_CHANGE_RUNS`] runs) of each suite × scene; see
/// [`stats::change`] for the rule.
pub fn changes(rows: &[GpuResult]) -> Vec<Change> {
    let mut by_scene: BTreeMap<(String, i64), DriverRuns<'_>> = BTreeMap::new();
    for ((suite, scene, driver), rs) in by_driver(rows) {
        if driver.is_empty() || rs.len() < stats::MIN_CHANGE_RUNS {
            continue;
        }
        by_scene
            .entry((suite, scene))
            .or_default()
            .push((driver, rs));
    }
    let mut out = Vec::new();
    for ((suite, scene), mut drivers) in by_scene {
        drivers.sort_by(|a, b| cmp_versions(&a.0, &b.0));
        for pair in drivers.windows(2) {
            let ((from, a), (to, b)) = (&pair[0], &pair[1]);
            let fa: Vec<f64> = a.iter().map(|r| r.fps).collect();
            let fb: Vec<f64> = b.iter().map(|r| r.fps).collect();
            if let Some(ratio) = stats::change(&fa, &fb) {
                let first = b.iter().min_by_key(|r| r.run_seq);
                out.push(Change {
                    suite_version: suite.clone(),
                    scene,
                    from_driver: from.clone(),
                    to_driver: to.clone(),
                    from_runs: a.len() as i64,
                    to_runs: b.len() as i64,
                    ratio,
                    to_first_seq: first.map_or(0, |r| r.run_seq),
                    to_first_seen: first.map(|r| r.received_at.clone()).unwrap_or_default(),
                });
            }
        }
    }
    out.sort_by(|a, b| {
        b.to_first_seq
            .cmp(&a.to_first_seq)
            .then(a.scene.cmp(&b.scene))
    });
    out
}

/// The per-scene summaries of `rows` as ingest's `gpu_scene_summary` would hold them, per suite
/// (newest run's suite first): for the API's `?driver=` view, computed on read.
pub fn summaries(rows: &[&GpuResult]) -> Vec<(String, Vec<SceneSummary>)> {
    let mut groups: BTreeMap<(String, i64), Vec<&GpuResult>> = BTreeMap::new();
    let mut newest: BTreeMap<String, i64> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.suite_version.clone(), r.scene))
            .or_default()
            .push(r);
        let n = newest.entry(r.suite_version.clone()).or_insert(r.run_seq);
        *n = (*n).max(r.run_seq);
    }
    let mut suites: BTreeMap<String, Vec<SceneSummary>> = BTreeMap::new();
    for ((suite, scene), rs) in groups {
        let ok: Vec<&&GpuResult> = rs.iter().filter(|r| r.ok()).collect();
        let mut fps: Vec<f64> = ok.iter().map(|r| r.fps).collect();
        fps.sort_by(f64::total_cmp);
        let best = ok
            .iter()
            .max_by(|a, b| a.fps.total_cmp(&b.fps).then(a.run_seq.cmp(&b.run_seq)));
        suites.entry(suite).or_default().push(SceneSummary {
            scene,
            runs: ok.len() as i64,
            failed_runs: (rs.len() - ok.len()) as i64,
            median_fps: stats::quantile(&fps, 0.5),
            q1_fps: stats::quantile(&fps, 0.25),
            q3_fps: stats::quantile(&fps, 0.75),
            best_fps: best.map(|r| r.fps),
            best_run_id: best.map(|r| r.run_id.clone()),
            median_frame_ms: stats::quantile_of(ok.iter().filter_map(|r| r.median_ms), 0.5),
        });
    }
    let mut out: Vec<(String, Vec<SceneSummary>)> = suites.into_iter().collect();
    out.sort_by_key(|(suite, _)| std::cmp::Reverse(newest.get(suite).copied().unwrap_or(0)));
    out
}

/// GPUs whose cached rows are missing or older than their runs (their generation moved since),
/// and cached GPUs that are gone.
pub async fn stale(db: &Store) -> sqlx::Result<Vec<i64>> {
    with_pool!(db, pool => sqlx::query_scalar(
        "SELECT g.id FROM gpus g LEFT JOIN derived_state d ON d.gpu_id = g.id
         WHERE d.generation IS NULL OR d.generation <> g.generation
         UNION
         SELECT d.gpu_id FROM derived_state d LEFT JOIN gpus g ON g.id = d.gpu_id
         WHERE g.id IS NULL
         ORDER BY 1",
    )
    .fetch_all(pool)
    .await)
}

/// How many GPUs one write transaction of [`refresh`] stores: one commit (one fsync on
/// SQLite) for many GPUs, yet a short hold of the writer.
const REFRESH_CHUNK: usize = 64;

/// Brings the cache tables up to date with the stored runs; returns the GPUs recomputed. Cheap
/// when nothing changed (one indexed anti-join over `gpus`). Run by the background task of
/// [`super::refresher`] after writes, never by a reader.
pub async fn refresh_stale(db: &Store) -> sqlx::Result<usize> {
    let ids = stale(db).await?;
    if ids.is_empty() {
        return Ok(0);
    }
    refresh(db, &ids).await?;
    Ok(ids.len())
}

/// One GPU's figures as computed from its runs, with the generation they were read at.
struct Computed {
    gpu_id: i64,
    /// `None` when the GPU is gone.
    state: Option<(i64, i64)>,
    drivers: Vec<DriverSummary>,
    changes: Vec<Change>,
}

/// Reads GPU `gpu_id`'s runs and computes its figures, on the readers' connections: the
/// generation first, then the runs (on SQLite both in one statement, one snapshot), so the
/// runs read are at least those of that generation (a newer run read as well only makes the
/// rows stale again, never wrong and fresh).
async fn compute(db: &Store, gpu_id: i64) -> sqlx::Result<Computed> {
    let (state, rows): (Option<(i64, i64)>, Vec<GpuResult>) = match db.readers() {
        // One statement reads one snapshot: the generation and the rows together.
        PoolRef::Sqlite(pool) => {
            let sql = format!(
                "SELECT g.runs, g.generation, ({}) FROM gpus g WHERE g.id = $1",
                packed_results("g.id")
            );
            let found: Option<(i64, i64, String)> = sqlx::query_as(&sql)
                .bind(gpu_id)
                .fetch_optional(pool)
                .await?;
            match found {
                Some((runs, generation, json)) => {
                    (Some((runs, generation)), unpack_results(&json)?)
                }
                None => (None, Vec::new()),
            }
        }
        PoolRef::Postgres(pool) => {
            let mut tx = pool.begin().await?;
            let state = sqlx::query_as("SELECT runs, generation FROM gpus WHERE id = $1")
                .bind(gpu_id)
                .fetch_optional(&mut *tx)
                .await?;
            let rows = match state {
                Some(_) => {
                    sqlx::query_as(RESULT_SQL)
                        .bind(gpu_id)
                        .fetch_all(&mut *tx)
                        .await?
                }
                None => Vec::new(),
            };
            tx.commit().await?;
            (state, rows)
        }
    };
    Ok(Computed {
        gpu_id,
        state,
        drivers: per_driver(&rows),
        changes: changes(&rows),
    })
}

/// Recomputes the cached rows of the given GPUs (sorted ids). The runs are read and the figures
/// computed outside the writer ([`compute`]); only storing them takes it, one transaction per
/// [`REFRESH_CHUNK`] GPUs. A GPU's rows are replaced only by rows of a newer generation than
/// those stored, under SQLite's write lock or, on PostgreSQL, an advisory lock per GPU taken in
/// id order: two refreshes that overlap (two server processes, a delete's refresh beside the
/// background task) can never put older figures back over newer ones.
pub async fn refresh(db: &Store, ids: &[i64]) -> sqlx::Result<()> {
    for chunk in ids.chunks(REFRESH_CHUNK) {
        let mut computed = Vec::with_capacity(chunk.len());
        for &gpu_id in chunk {
            computed.push(compute(db, gpu_id).await?);
        }
        store_computed(db, &computed).await?;
    }
    Ok(())
}

/// Stores [`compute`]'s figures in one transaction; see [`refresh`]. Only what changed is
/// written: a new run moves the figures of its own driver (and the changes next to it), so the
/// GPU's other rows are compared with the stored ones and left alone. That keeps the refresh
/// after each commit to a few statements per GPU instead of a rewrite of all its rows, which
/// is what readers beside a steady ingest competed with for the two cores.
async fn store_computed(db: &Store, computed: &[Computed]) -> sqlx::Result<()> {
    match db {
        Store::Sqlite(s) => {
            let _writer = s.write_lock.lock().await;
            let mut tx = s.writer.begin().await?;
            for c in computed {
                store_one(&mut Tx::Sqlite(&mut tx), c).await?;
            }
            tx.commit().await
        }
        Store::Postgres(p) => {
            let mut tx = p.pool.begin().await?;
            for c in computed {
                store_one(&mut Tx::Postgres(&mut tx), c).await?;
            }
            tx.commit().await
        }
    }
}

/// Stores one GPU's figures unless newer ones are stored already; a GPU that is gone loses
/// its rows.
async fn store_one(tx: &mut Tx<'_, '_>, c: &Computed) -> sqlx::Result<()> {
    let gpu_id = c.gpu_id;
    if tx.is_postgres() {
        on_tx!(tx, t => sqlx::query(
            "SELECT pg_advisory_xact_lock(hashtextextended('glperf:derived:' || $1::text, 0))",
        )
        .bind(gpu_id)
        .execute(&mut *t)
        .await
        .map(|_| ()))?;
    }
    let Some((runs, generation)) = c.state else {
        for table in ["driver_summary", "driver_changes", "derived_state"] {
            let sql = format!("DELETE FROM {table} WHERE gpu_id = $1");
            on_tx!(tx, t => sqlx::query(&sql).bind(gpu_id).execute(&mut *t).await.map(|_| ()))?;
        }
        return Ok(());
    };
    let stored: Option<Option<i64>> = on_tx!(tx, t => sqlx::query_scalar(
        "SELECT generation FROM derived_state WHERE gpu_id = $1",
    )
    .bind(gpu_id)
    .fetch_optional(&mut *t)
    .await)?;
    if matches!(stored, Some(Some(g)) if g >= generation) {
        return Ok(());
    }
    store_drivers(tx, gpu_id, &c.drivers).await?;
    store_changes(tx, gpu_id, &c.changes).await?;
    on_tx!(tx, t => sqlx::query(
        "INSERT INTO derived_state (gpu_id, runs, generation) VALUES ($1, $2, $3)
         ON CONFLICT (gpu_id) DO UPDATE SET runs = excluded.runs,
             generation = excluded.generation",
    )
    .bind(gpu_id)
    .bind(runs)
    .bind(generation)
    .execute(&mut *t)
    .await
    .map(|_| ()))?;
    Ok(())
}

/// Turns GPU `gpu_id`'s stored `driver_summary` rows into `drivers`, writing only the difference.
async fn store_drivers(
    tx: &mut Tx<'_, '_>,
    gpu_id: i64,
    drivers: &[DriverSummary],
) -> sqlx::Result<()> {
    let old: Vec<DriverRow> = on_tx!(tx, t => sqlx::query_as(DRIVER_ROW_SELECT)
        .bind(gpu_id)
        .fetch_all(&mut *t)
        .await)?;
    for step in diff(&old, drivers.iter().map(DriverRow::from), DriverRow::key) {
        match step {
            Step::Put(d) => {
                on_tx!(tx, t => DriverRow::upsert(gpu_id, &d).execute(&mut *t).await.map(|_| ()))?
            }
            Step::Remove(k) => on_tx!(tx, t => sqlx::query(
                "DELETE FROM driver_summary WHERE gpu_id = $1 AND suite_version = $2
                   AND scene = $3 AND driver_version = $4",
            )
            .bind(gpu_id)
            .bind(&k.0)
            .bind(k.1)
            .bind(&k.2)
            .execute(&mut *t)
            .await
            .map(|_| ()))?,
        };
    }
    Ok(())
}

/// Turns GPU `gpu_id`'s stored `driver_changes` rows into `changes`, writing only the
/// difference.
async fn store_changes(tx: &mut Tx<'_, '_>, gpu_id: i64, changes: &[Change]) -> sqlx::Result<()> {
    let old: Vec<ChangeRecord> = on_tx!(tx, t => sqlx::query_as(CHANGE_RECORD_SELECT)
        .bind(gpu_id)
        .fetch_all(&mut *t)
        .await)?;
    for step in diff(
        &old,
        changes.iter().map(ChangeRecord::from),
        ChangeRecord::key,
    ) {
        match step {
            Step::Put(c) => {
                on_tx!(tx, t => ChangeRecord::upsert(gpu_id, &c).execute(&mut *t).await.map(|_| ()))?
            }
            Step::Remove(k) => on_tx!(tx, t => sqlx::query(
                "DELETE FROM driver_changes WHERE gpu_id = $1 AND suite_version = $2
                   AND scene = $3 AND to_driver = $4",
            )
            .bind(gpu_id)
            .bind(&k.0)
            .bind(k.1)
            .bind(&k.2)
            .execute(&mut *t)
            .await
            .map(|_| ()))?,
        };
    }
    Ok(())
}

/// What [`diff`] asks the store to do with one cached row.
#[derive(Debug, PartialEq)]
enum Step<R, K> {
    /// Insert the row, or replace the stored row of its key.
    Put(R),
    /// Delete the stored row of this key: the figures no longer have it.
    Remove(K),
}

/// The writes that turn the `old` rows into the `new` ones: rows equal to the stored row of
/// their key are left out, and stored keys that the new figures lack are removed.
fn diff<R: PartialEq, K: Ord>(
    old: &[R],
    new: impl IntoIterator<Item = R>,
    key: fn(&R) -> K,
) -> Vec<Step<R, K>> {
    let mut stored: BTreeMap<K, &R> = old.iter().map(|r| (key(r), r)).collect();
    let mut steps = Vec::new();
    for row in new {
        match stored.remove(&key(&row)) {
            Some(was) if *was == row => {}
            _ => steps.push(Step::Put(row)),
        }
    }
    steps.extend(stored.into_keys().map(Step::Remove));
    steps
}

/// A `driver_summary` row as stored: [`DriverSummary`] in the table's columns.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
struct DriverRow {
    suite_version: String,
    scene: i64,
    driver_version: String,
    runs: i64,
    median_fps: Option<f64>,
    q1_fps: Option<f64>,
    q3_fps: Option<f64>,
    first_seq: i64,
    audit_runs: Option<i64>,
    audit_holding: Option<i64>,
    audit_busy: Option<i64>,
    audit_verdict: Option<String>,
}

const DRIVER_ROW_SELECT: &str = "SELECT suite_version, scene, driver_version, runs, median_fps,
        q1_fps, q3_fps, first_seq, audit_runs, audit_holding, audit_busy, audit_verdict
    FROM driver_summary WHERE gpu_id = $1";

impl From<&DriverSummary> for DriverRow {
    fn from(d: &DriverSummary) -> DriverRow {
        DriverRow {
            suite_version: d.suite_version.clone(),
            scene: d.scene,
            driver_version: d.driver_version.clone(),
            runs: d.runs,
            median_fps: d.median_fps,
            q1_fps: d.q1_fps,
            q3_fps: d.q3_fps,
            first_seq: d.first_seq,
            audit_runs: d.ci_audit.map(|a| i64::from(a.runs)),
            audit_holding: d.ci_audit.map(|a| i64::from(a.holding)),
            audit_busy: d.ci_audit.map(|a| i64::from(a.busy_runs)),
            audit_verdict: d.ci_audit.map(|a| a.verdict.as_str().to_owned()),
        }
    }
}

/// One sqlx query of either engine, with its arguments bound.
type Bound<'q, DB> = sqlx::query::Query<'q, DB, <DB as sqlx::Database>::Arguments<'q>>;

impl DriverRow {
    fn key(&self) -> (String, i64, String) {
        (
            self.suite_version.clone(),
            self.scene,
            self.driver_version.clone(),
        )
    }

    fn upsert<'q, DB: sqlx::Database>(gpu_id: i64, d: &'q DriverRow) -> Bound<'q, DB>
    where
        i64: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        f64: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        &'q str: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<i64>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<f64>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<&'q str>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
    {
        sqlx::query(
            "INSERT INTO driver_summary (gpu_id, suite_version, scene, driver_version, runs,
                 median_fps, q1_fps, q3_fps, first_seq, audit_runs, audit_holding, audit_busy,
                 audit_verdict)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)
             ON CONFLICT (gpu_id, suite_version, scene, driver_version) DO UPDATE SET
                 runs = excluded.runs, median_fps = excluded.median_fps,
                 q1_fps = excluded.q1_fps, q3_fps = excluded.q3_fps,
                 first_seq = excluded.first_seq, audit_runs = excluded.audit_runs,
                 audit_holding = excluded.audit_holding, audit_busy = excluded.audit_busy,
                 audit_verdict = excluded.audit_verdict",
        )
        .bind(gpu_id)
        .bind(d.suite_version.as_str())
        .bind(d.scene)
        .bind(d.driver_version.as_str())
        .bind(d.runs)
        .bind(d.median_fps)
        .bind(d.q1_fps)
        .bind(d.q3_fps)
        .bind(d.first_seq)
        .bind(d.audit_runs)
        .bind(d.audit_holding)
        .bind(d.audit_busy)
        .bind(d.audit_verdict.as_deref())
    }
}

/// A `driver_changes` row as stored: [`Change`] in the table's columns.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
struct ChangeRecord {
    suite_version: String,
    scene: i64,
    from_driver: String,
    to_driver: String,
    from_runs: i64,
    to_runs: i64,
    ratio: f64,
    ci_low: f64,
    ci_high: f64,
    to_first_seq: i64,
    to_first_seen: String,
}

const CHANGE_RECORD_SELECT: &str = "SELECT suite_version, scene, from_driver, to_driver,
        from_runs, to_runs, ratio, ci_low, ci_high, to_first_seq, to_first_seen
    FROM driver_changes WHERE gpu_id = $1";

impl From<&Change> for ChangeRecord {
    fn from(c: &Change) -> ChangeRecord {
        ChangeRecord {
            suite_version: c.suite_version.clone(),
            scene: c.scene,
            from_driver: c.from_driver.clone(),
            to_driver: c.to_driver.clone(),
            from_runs: c.from_runs,
            to_runs: c.to_runs,
            ratio: c.ratio.ratio,
            ci_low: c.ratio.low,
            ci_high: c.ratio.high,
            to_first_seq: c.to_first_seq,
            to_first_seen: c.to_first_seen.clone(),
        }
    }
}

impl ChangeRecord {
    /// The table's key: a scene's change is named by the newer driver.
    fn key(&self) -> (String, i64, String) {
        (
            self.suite_version.clone(),
            self.scene,
            self.to_driver.clone(),
        )
    }

    fn upsert<'q, DB: sqlx::Database>(gpu_id: i64, c: &'q ChangeRecord) -> Bound<'q, DB>
    where
        i64: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        f64: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        &'q str: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<i64>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<f64>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
        Option<&'q str>: sqlx::Encode<'q, DB> + sqlx::Type<DB>,
    {
        sqlx::query(
            "INSERT INTO driver_changes (gpu_id, suite_version, scene, from_driver, to_driver,
                 from_runs, to_runs, ratio, ci_low, ci_high, to_first_seq, to_first_seen)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12)
             ON CONFLICT (gpu_id, suite_version, scene, to_driver) DO UPDATE SET
                 from_driver = excluded.from_driver, from_runs = excluded.from_runs,
                 to_runs = excluded.to_runs, ratio = excluded.ratio, ci_low = excluded.ci_low,
                 ci_high = excluded.ci_high, to_first_seq = excluded.to_first_seq,
                 to_first_seen = excluded.to_first_seen",
        )
        .bind(gpu_id)
        .bind(c.suite_version.as_str())
        .bind(c.scene)
        .bind(c.from_driver.as_str())
        .bind(c.to_driver.as_str())
        .bind(c.from_runs)
        .bind(c.to_runs)
        .bind(c.ratio)
        .bind(c.ci_low)
        .bind(c.ci_high)
        .bind(c.to_first_seq)
        .bind(c.to_first_seen.as_str())
    }
}

/// A cached change with its GPU.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct ChangeRow {
    #[sqlx(flatten)]
    pub gpu: super::api::GpuRef,
    pub suite_version: String,
    pub scene: i64,
    pub from_driver: String,
    pub to_driver: String,
    pub from_runs: i64,
    pub to_runs: i64,
    pub ratio: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub to_first_seen: String,
}

/// Which changes to list.
#[derive(Debug, Clone, Copy, Default)]
pub struct ChangeFilter<'a> {
    pub vendor: Option<&'a str>,
    pub gpu_id: Option<i64>,
    pub suite: Option<&'a str>,
}

/// Cached changes, newest first (by the arrival of the newer driver's first run).
///
/// Without a GPU, the changes are walked newest first along `driver_changes_newest` and the
/// walk stops once `limit` rows are found: SQLite's planner, which cannot see through the
/// optional filters, otherwise joins every GPU's changes and sorts them all (at 1,000 GPUs,
/// 5,454 changes: 6–7 ms for the default 100, against 0.1 ms newest first; the gap widened
/// under ingest, when every commit sends the readers back to the file for the pages they
/// read). `CROSS JOIN` is how SQLite is told which table leads; PostgreSQL reads it as the
/// same inner join and plans it freely. With a GPU, that GPU's changes come by its key.
pub async fn list_changes(
    db: &Store,
    filter: ChangeFilter<'_>,
    limit: i64,
) -> sqlx::Result<Vec<ChangeRow>> {
    macro_rules! changes_query {
        ($from:literal) => {
            concat!(
                "SELECT g.slug, g.name, g.vendor, g.software, c.suite_version, c.scene,
                        c.from_driver, c.to_driver, c.from_runs, c.to_runs, c.ratio, c.ci_low,
                        c.ci_high, c.to_first_seen ",
                $from,
                " AND ($1 IS NULL OR g.vendor = $1) AND ($2 IS NULL OR c.gpu_id = $2)
                   AND ($3 IS NULL OR c.suite_version = $3)
                 ORDER BY c.to_first_seq DESC, g.slug, c.scene
                 LIMIT $4"
            )
        };
    }
    let sql = if filter.gpu_id.is_some() {
        changes_query!("FROM driver_changes c JOIN gpus g ON g.id = c.gpu_id WHERE TRUE")
    } else {
        changes_query!("FROM driver_changes c CROSS JOIN gpus g WHERE g.id = c.gpu_id")
    };
    with_pool!(db, pool => sqlx::query_as(sql)
    .bind(filter.vendor)
    .bind(filter.gpu_id)
    .bind(filter.suite)
    .bind(limit)
    .fetch_all(pool)
    .await)
}

/// A stored count as a `u32` (never negative; saturating past `u32`).
fn count32(n: i64) -> u32 {
    u32::try_from(n.max(0)).unwrap_or(u32::MAX)
}

/// One cached audit of a scene: GPU, driver, how many bars hold, the busy runs left out and the
/// verdict. Its fields in this order are also a row of [`scene_audits`]' packed JSON.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Deserialize)]
pub struct AuditRow {
    pub slug: String,
    pub driver_version: String,
    pub audit_runs: i64,
    pub audit_holding: i64,
    pub audit_busy: i64,
    /// `holds`, `too_narrow`, `too_wide` or `too_few`.
    pub audit_verdict: String,
}

impl AuditRow {
    pub fn audit(&self) -> CiAudit {
        CiAudit {
            runs: count32(self.audit_runs),
            holding: count32(self.audit_holding),
            busy_runs: count32(self.audit_busy),
            verdict: Verdict::parse(&self.audit_verdict).unwrap_or(Verdict::TooFew),
        }
    }
}

/// A GPU's audits of one scene summed over its audited driver versions (verdict other than
/// `too_few`; each group against its own medians): what a scene page of a thousand GPUs shows
/// per row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct AuditTotal {
    pub gpu_id: i64,
    /// Driver versions audited.
    pub drivers: i64,
    pub audit_runs: i64,
    pub audit_holding: i64,
    /// Busy runs left out of those drivers' audits.
    pub audit_busy: i64,
    /// Driver versions whose verdict is `too_narrow`.
    pub too_narrow: i64,
    /// Driver versions whose verdict is `too_wide`.
    pub too_wide: i64,
}

impl AuditTotal {
    /// The sums, with the worst verdict of the drivers: `too_narrow` if any is, else `too_wide`
    /// if any is, else `holds`.
    pub fn audit(&self) -> CiAudit {
        CiAudit {
            runs: count32(self.audit_runs),
            holding: count32(self.audit_holding),
            busy_runs: count32(self.audit_busy),
            verdict: if self.too_narrow > 0 {
                Verdict::TooNarrow
            } else if self.too_wide > 0 {
                Verdict::TooWide
            } else {
                Verdict::Holds
            },
        }
    }
}

/// [`AuditTotal`] of every GPU of scene `scene` in suite `suite`, summed in the database
/// (index `driver_summary_scene`). A thousand GPUs give a thousand
/// rows, so SQLite packs them as JSON, as [`super::pages::suite_summary`] does. Rows cached
/// before verdicts (null `audit_verdict`, until the refresh after migration
/// `0009_audit_verdicts`) are left out.
pub async fn scene_audit_totals(
    db: &Store,
    suite: &str,
    scene: i64,
) -> sqlx::Result<Vec<AuditTotal>> {
    const GROUPED: &str = "SELECT gpu_id, COUNT(*) AS drivers,
                CAST(SUM(audit_runs) AS BIGINT) AS audit_runs,
                CAST(SUM(audit_holding) AS BIGINT) AS audit_holding,
                CAST(SUM(audit_busy) AS BIGINT) AS audit_busy,
                CAST(SUM(CASE WHEN audit_verdict = 'too_narrow' THEN 1 ELSE 0 END) AS BIGINT)
                    AS too_narrow,
                CAST(SUM(CASE WHEN audit_verdict = 'too_wide' THEN 1 ELSE 0 END) AS BIGINT)
                    AS too_wide
         FROM driver_summary
         WHERE suite_version = $1 AND scene = $2
           AND audit_verdict IN ('holds', 'too_narrow', 'too_wide')
         GROUP BY gpu_id";
    match db {
        Store::Sqlite(s) => {
            let json: String = sqlx::query_scalar(&format!(
                "SELECT json_group_array(json_array(gpu_id, drivers, audit_runs, audit_holding,
                        audit_busy, too_narrow, too_wide))
                 FROM ({GROUPED}) AS t"
            ))
            .bind(suite)
            .bind(scene)
            .fetch_one(&s.pool)
            .await?;
            type Packed = (i64, i64, i64, i64, i64, i64, i64);
            let packed: Vec<Packed> =
                serde_json::from_str(&json).map_err(super::pages::decode_error)?;
            Ok(packed
                .into_iter()
                .map(
                    |(
                        gpu_id,
                        drivers,
                        audit_runs,
                        audit_holding,
                        audit_busy,
                        too_narrow,
                        too_wide,
                    )| {
                        AuditTotal {
                            gpu_id,
                            drivers,
                            audit_runs,
                            audit_holding,
                            audit_busy,
                            too_narrow,
                            too_wide,
                        }
                    },
                )
                .collect())
        }
        Store::Postgres(crate::db::postgres::PostgresStore { pool, .. }) => {
            sqlx::query_as(GROUPED)
                .bind(suite)
                .bind(scene)
                .fetch_all(pool)
                .await
        }
    }
}

/// [`scene_audits`]' rows, from `$1` the suite and `$2` the scene.
const SCENE_AUDITS_FROM: &str = "FROM driver_summary d JOIN gpus g ON g.id = d.gpu_id
    WHERE d.suite_version = $1 AND d.scene = $2
      AND d.audit_verdict IS NOT NULL AND d.audit_runs IS NOT NULL
      AND d.audit_holding IS NOT NULL";

/// Every cached group of scene `scene` in suite `suite` with its audit, every GPU, `too_few`
/// ones included (index `driver_summary_scene`), ordered by GPU slug and driver version. Rows
/// cached before verdicts are left out.
///
/// A thousand GPUs of ten drivers each are 10,000 rows of 6 columns, so SQLite packs them as
/// one JSON value (as [`scene_audit_totals`] does): measured with `perf` on the page bench's
/// `/api/v1/scenes/1/results` (2-core VM, docs/measurements.md, "The scene results' audits
/// packed"), the allocator took 41 % of that answer's CPU, sqlx copying each value on the
/// connection's thread and freeing it on the reader's.
pub async fn scene_audits(db: &Store, suite: &str, scene: i64) -> sqlx::Result<Vec<AuditRow>> {
    match db.readers() {
        PoolRef::Sqlite(pool) => {
            let json: String = sqlx::query_scalar(&format!(
                "SELECT json_group_array(json_array(g.slug, d.driver_version, d.audit_runs,
                        d.audit_holding, COALESCE(d.audit_busy, 0), d.audit_verdict)
                        ORDER BY g.slug, d.driver_version)
                 {SCENE_AUDITS_FROM}"
            ))
            .bind(suite)
            .bind(scene)
            .fetch_one(pool)
            .await?;
            serde_json::from_str(&json).map_err(decode_error)
        }
        PoolRef::Postgres(pool) => {
            sqlx::query_as(&format!(
                "SELECT g.slug, d.driver_version, d.audit_runs, d.audit_holding,
                        COALESCE(d.audit_busy, 0) AS audit_busy, d.audit_verdict
                 {SCENE_AUDITS_FROM}
                 ORDER BY g.slug, d.driver_version"
            ))
            .bind(suite)
            .bind(scene)
            .fetch_all(pool)
            .await
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The refresh writes only what changed: equal rows are left, changed and new rows put,
    /// rows the figures lost removed.
    #[test]
    fn diff_writes_only_what_changed() {
        let key = |r: &(u8, f64)| r.0;
        let old = [(1, 1.0), (2, 2.0), (3, 3.0)];
        let steps = diff(&old, [(1, 1.0), (2, 2.5), (4, 4.0)], key);
        assert_eq!(
            steps,
            [Step::Put((2, 2.5)), Step::Put((4, 4.0)), Step::Remove(3)]
        );
        assert!(diff(&old, old, key).is_empty());
        assert_eq!(
            diff(&old, [], key),
            [Step::Remove(1), Step::Remove(2), Step::Remove(3)]
        );
        assert_eq!(diff(&[], old, key).len(), 3);
    }

    fn row(seq: i64, driver: &str, scene: i64, fps: f64, mean_ms: f64, ci: f64) -> GpuResult {
        GpuResult {
            run_id: format!("run-{seq}"),
            run_seq: seq,
            received_at: format!("2026-01-01T00:00:{:02}Z", seq % 60),
            driver_version: driver.to_owned(),
            suite_version: "s".to_owned(),
            scene,
            status: "ok".to_owned(),
            fps,
            mean_ms: Some(mean_ms),
            median_ms: Some(mean_ms),
            ci95_ms: ci,
            busy: false,
        }
    }

    /// Six runs of 23.0.4 at about 100 FPS and six of 23.1.9 at about 80 in scene 4, and scene
    /// 2 unchanged: one change.
    fn two_drivers() -> Vec<GpuResult> {
        let mut rows = Vec::new();
        for k in 0..12 {
            let (driver, fps) = if k < 6 {
                ("23.0.4", 100.0)
            } else {
                ("23.1.9", 80.0)
            };
            let fps = fps + k as f64 * 0.1;
            rows.push(row(k, driver, 4, fps, 1000.0 / fps, 0.2));
            rows.push(row(k, driver, 2, 50.0 + k as f64 * 0.1, 20.0, 0.2));
        }
        rows
    }

    /// A new run of one driver moves that driver's row of its scene and the change it is part
    /// of, and nothing else: what the refresh writes after it.
    #[test]
    fn a_new_run_rewrites_only_its_drivers_rows() {
        let mut rows = two_drivers();
        let drivers = |rows: &[GpuResult]| -> Vec<DriverRow> {
            per_driver(rows).iter().map(DriverRow::from).collect()
        };
        let records = |rows: &[GpuResult]| -> Vec<ChangeRecord> {
            changes(rows).iter().map(ChangeRecord::from).collect()
        };
        let (d0, c0) = (drivers(&rows), records(&rows));
        assert_eq!((d0.len(), c0.len()), (4, 1), "{c0:?}");
        rows.push(row(12, "23.1.9", 4, 80.5, 12.4, 0.2));
        let steps = diff(&d0, drivers(&rows), DriverRow::key);
        let [Step::Put(put)] = steps.as_slice() else {
            panic!("one row moved: {steps:?}")
        };
        assert_eq!(
            (put.driver_version.as_str(), put.scene, put.runs),
            ("23.1.9", 4, 7)
        );
        let steps = diff(&c0, records(&rows), ChangeRecord::key);
        let [Step::Put(put)] = steps.as_slice() else {
            panic!("the change moved: {steps:?}")
        };
        assert_eq!(
            (
                put.from_driver.as_str(),
                put.to_driver.as_str(),
                put.to_runs
            ),
            ("23.0.4", "23.1.9", 7)
        );
        // A driver whose runs are all gone takes its rows and its change with it.
        rows.retain(|r| r.driver_version != "23.1.9");
        let steps = diff(&d0, drivers(&rows), DriverRow::key);
        let removed: Vec<_> = steps
            .iter()
            .filter_map(|s| match s {
                Step::Remove(k) => Some(k.clone()),
                Step::Put(_) => None,
            })
            .collect();
        assert_eq!(
            removed,
            [
                ("s".to_owned(), 2, "23.1.9".to_owned()),
                ("s".to_owned(), 4, "23.1.9".to_owned())
            ]
        );
        assert_eq!(
            diff(&c0, records(&rows), ChangeRecord::key),
            [Step::Remove(("s".to_owned(), 4, "23.1.9".to_owned()))]
        );
    }

    /// The stored forms carry every figure, so a row read back equals the one computed.
    #[test]
    fn stored_rows_carry_every_figure() {
        let rows = two_drivers();
        let d = &per_driver(&rows)[1];
        let r = DriverRow::from(d);
        let audit = d.ci_audit.expect("audited");
        assert_eq!(
            (
                r.suite_version.as_str(),
                r.scene,
                r.driver_version.as_str(),
                r.runs
            ),
            ("s", d.scene, d.driver_version.as_str(), d.runs)
        );
        assert_eq!(
            (r.median_fps, r.q1_fps, r.q3_fps, r.first_seq),
            (d.median_fps, d.q1_fps, d.q3_fps, d.first_seq)
        );
        assert_eq!(
            (
                r.audit_runs,
                r.audit_holding,
                r.audit_busy,
                r.audit_verdict.as_deref()
            ),
            (
                Some(i64::from(audit.runs)),
                Some(i64::from(audit.holding)),
                Some(i64::from(audit.busy_runs)),
                Some(audit.verdict.as_str())
            )
        );
        assert_eq!(r.key(), ("s".to_owned(), d.scene, d.driver_version.clone()));
        let c = &changes(&rows)[0];
        let k = ChangeRecord::from(c);
        assert_eq!(
            (k.scene, k.from_driver.as_str(), k.to_driver.as_str()),
            (4, "23.0.4", "23.1.9")
        );
        assert_eq!(
            (k.from_runs, k.to_runs, k.ratio, k.ci_low, k.ci_high),
            (6, 6, c.ratio.ratio, c.ratio.low, c.ratio.high)
        );
        assert_eq!(
            (k.to_first_seq, k.to_first_seen.as_str()),
            (6, c.to_first_seen.as_str())
        );
        assert_eq!(k.key(), ("s".to_owned(), 4, "23.1.9".to_owned()));
        assert!(k.ratio < 0.85, "the step is the change: {k:?}");
    }

    #[test]
    fn drivers_are_ordered_as_releases_and_a_clear_step_is_a_change() {
        let mut rows = Vec::new();
        let mut seq = 0;
        // 9.0 (old), 22.3.6, 24.0.9 (10% faster), 100.0.0 with two runs (too few to compare).
        for (driver, fps) in [("22.3.6", 100.0), ("24.0.9", 110.0), ("9.0", 100.0)] {
            for k in 0..4 {
                seq += 1;
                let f = fps * (1.0 + 0.002 * f64::from(k));
                rows.push(row(seq, driver, 2, f, 1000.0 / f, 0.01));
            }
        }
        for _ in 0..2 {
            seq += 1;
            rows.push(row(seq, "100.0.0", 2, 50.0, 20.0, 0.01));
        }
        let drivers: Vec<String> = per_driver(&rows)
            .into_iter()
            .map(|d| d.driver_version)
            .collect();
        assert_eq!(drivers, ["9.0", "22.3.6", "24.0.9", "100.0.0"]);
        let c = changes(&rows);
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(
            (c[0].from_driver.as_str(), c[0].to_driver.as_str()),
            ("22.3.6", "24.0.9")
        );
        assert!((c[0].ratio.ratio - 1.1).abs() < 1e-9);
        assert_eq!((c[0].from_runs, c[0].to_runs), (4, 4));
    }

    #[test]
    fn audits_count_the_bars_that_hold_the_median_and_leave_busy_runs_out() {
        // Ten runs around 10 ms; two have bars too narrow to reach the others' median. 8 of 10
        // is what honest intervals reach in 95% of groups of 10: holds.
        let mut rows: Vec<GpuResult> = (0..10)
            .map(|i| row(i, "23.1.9", 1, 100.0, 10.0 + 0.01 * (i as f64 - 4.5), 0.1))
            .collect();
        rows[0].mean_ms = Some(11.0);
        rows[9].mean_ms = Some(9.0);
        let d = per_driver(&rows);
        assert_eq!(d.len(), 1);
        assert_eq!(
            d[0].ci_audit,
            Some(CiAudit {
                runs: 10,
                holding: 8,
                busy_runs: 0,
                verdict: Verdict::Holds,
            })
        );
        // Three busy runs (one of them a far one) are left out and counted.
        for r in &mut rows[..3] {
            r.busy = true;
        }
        assert_eq!(
            per_driver(&rows)[0].ci_audit,
            Some(CiAudit {
                runs: 7,
                holding: 6,
                busy_runs: 3,
                verdict: Verdict::Holds,
            })
        );
        let few = per_driver(&rows[..6])[0].ci_audit.expect("audited");
        assert_eq!(
            (few.runs, few.busy_runs, few.verdict),
            (3, 3, Verdict::TooFew),
            "below five non-busy runs"
        );
    }

    #[test]
    fn summaries_match_ingest_rules() {
        let mut rows: Vec<GpuResult> = (1..=4)
            .map(|i| row(i, "1.0", 3, i as f64 * 10.0, 1.0, 0.1))
            .collect();
        rows.push(GpuResult {
            status: "compile_failed".to_owned(),
            ..row(5, "1.0", 3, 0.0, 0.0, 0.0)
        });
        let refs: Vec<&GpuResult> = rows.iter().collect();
        let s = summaries(&refs);
        assert_eq!(s.len(), 1);
        let sc = &s[0].1[0];
        assert_eq!((sc.runs, sc.failed_runs), (4, 1));
        assert_eq!(sc.median_fps, Some(25.0));
        assert_eq!(sc.q1_fps, Some(17.5));
        assert_eq!(sc.best_run_id.as_deref(), Some("run-4"));
    }
}
