//! Where a run is stored: [`insert_run`] writes the run, its scene results and the summaries
//! they change in one transaction, so a run lands whole or not at all, and the pages read only
//! the summary tables however many runs there are.
//!
//! Summaries are exact (median and quartiles of the runs' FPS, type-7 interpolation) and kept up
//! to date at a cost that does not grow with the group: each quantile remembers which result sat
//! at its rank, and one new value moves it by at most one place, found by an index seek
//! ([`quantile`](engine)). [`rebuild_summaries`] recomputes everything from scratch for repairs;
//! [`delete_run`] removes a run and recomputes the groups it was in.
//!
//! The statements are the same on both engines; how writers are kept apart differs:
//! - SQLite has one writer at a time. Submitted runs queue for a single writer task that
//!   commits whatever has queued in one transaction (group commit, [`CommitQueue`]) with a
//!   fixed handful of set-based statements per batch ([`batch`]), and answers each run only
//!   once that commit is on disk.
//! - PostgreSQL runs each submission in its own transaction, so several server processes can
//!   share one database. The upserts of `gpus` and `suites` lock those rows until commit, and
//!   each summary group is updated under a transaction-scoped advisory lock on the group
//!   (`pg_advisory_xact_lock`), taken in scene order, so two processes never update one summary
//!   from the same old row.

use crate::db::checkpoint::Checkpointer;
use crate::db::summary_cache::{Added, GroupKey, GroupValues, StoredRow, SummaryCache};

/// The summary row's INSERT up to its values, shared by the per-run path (both engines) and the
/// batch path (SQLite): one column list, one place to add a column.
macro_rules! summary_insert {
    () => {
        "INSERT INTO gpu_scene_summary (gpu_id, suite_version, scene, runs, failed_runs,
                                        median_fps, q1_fps, q3_fps, best_fps, best_run_id,
                                        median_frame_ms, frame_ms_runs, q1_seq, median_seq,
                                        q3_seq, frame_ms_seq)"
    };
}

/// What follows the values of [`summary_insert`]: an existing row is replaced.
macro_rules! summary_upsert {
    () => {
        " ON CONFLICT (gpu_id, suite_version, scene) DO UPDATE SET
             runs = excluded.runs, failed_runs = excluded.failed_runs,
             median_fps = excluded.median_fps, q1_fps = excluded.q1_fps,
             q3_fps = excluded.q3_fps, best_fps = excluded.best_fps,
             best_run_id = excluded.best_run_id,
             median_frame_ms = excluded.median_frame_ms,
             frame_ms_runs = excluded.frame_ms_runs, q1_seq = excluded.q1_seq,
             median_seq = excluded.median_seq, q3_seq = excluded.q3_seq,
             frame_ms_seq = excluded.frame_ms_seq"
    };
}

/// The scene results' INSERT up to its values, shared like [`summary_insert`].
macro_rules! scene_results_insert {
    () => {
        "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, error,
                                    frames, fps, mean_ms, median_ms, p1_ms, p99_ms, ci95_ms,
                                    rel_ci95, timing_source) "
    };
}

/// Binds one row of [`scene_results_insert`]: `$b` a `push_values` separator, `$scene` a
/// `&SceneResult` of the run stored as `$seq` for GPU `$gpu_id` in comparison set `$suite`.
macro_rules! push_scene_row {
    ($b:expr, $seq:expr, $gpu_id:expr, $suite:expr, $scene:expr) => {{
        let scene: &glperf_shared::SceneResult = $scene;
        let stats = scene.frame_ms.as_ref();
        $b.push_bind($seq)
            .push_bind($gpu_id)
            .push_bind($suite)
            .push_bind(i64::from(scene.scene))
            .push_bind(scene.status.as_str())
            .push_bind(scene.error.as_deref())
            .push_bind(i64::try_from(scene.frames).unwrap_or(i64::MAX))
            .push_bind(scene.fps)
            .push_bind(stats.map(|s| s.mean))
            .push_bind(stats.map(|s| s.median))
            .push_bind(stats.map(|s| s.p1))
            .push_bind(stats.map(|s| s.p99))
            .push_bind(scene.ci95_ms)
            .push_bind(scene.rel_ci95)
            .push_bind(scene.timing_source.as_str());
    }};
}

mod batch;
mod postgres_batch;
use crate::db::{gpu_identity, Store};
use crate::error::Error;
use glperf_shared::{Run, REFERENCE_SIZE};
use sqlx::Acquire;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Where a newly stored run's rows went.
struct StoredRun {
    gpu_id: i64,
    suite: String,
    seq: i64,
    /// The run's `received_at`, which its suite's `first_seen`/`last_seen` take.
    received_at: String,
}

/// Every summary row, in key order, as text, so that two snapshots compare exactly: what tests
/// and benchmarks hold against [`rebuild_summaries`].
pub async fn summary_snapshot(store: &Store) -> Result<Vec<String>, sqlx::Error> {
    type Row = (
        i64,
        String,
        i64,
        i64,
        i64,
        Option<f64>,
        Option<f64>,
        Option<f64>,
        Option<f64>,
        Option<String>,
        Option<f64>,
    );
    let rows: Vec<Row> = crate::with_pool!(store, p => sqlx::query_as(
        "SELECT gpu_id, suite_version, scene, runs, failed_runs, median_fps, q1_fps, q3_fps,
                best_fps, best_run_id, median_frame_ms
         FROM gpu_scene_summary ORDER BY gpu_id, suite_version, scene",
    )
    .fetch_all(p)
    .await)?;
    Ok(rows.into_iter().map(|r| format!("{r:?}")).collect())
}

/// What [`insert_run`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inserted {
    /// A new run was stored.
    Created,
    /// A run with the same id and the same canonical body was already stored; nothing changed.
    Unchanged,
}

/// A run [`delete_run`] removed, for the audit log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Deleted {
    pub seq: i64,
    pub gpu_slug: String,
    /// The comparison set it was in (see [`comparison_set`]).
    pub suite: String,
    /// Summary groups recomputed.
    pub groups: usize,
}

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

/// Stores `run` (already validated) with its scene results, and updates the summary rows of
/// every (GPU, suite version, scene) group it touches, in one transaction. Returns once that
/// transaction is committed (durable).
///
/// Idempotent: the same id with the same canonical body gives [`Inserted::Unchanged`] and writes
/// nothing; the same id with another body is [`Error::Conflict`].
pub async fn insert_run(store: &Store, run: &Run) -> Result<Inserted, Error> {
    match store {
        Store::Sqlite(s) => s.commits.submit(run.clone()).await,
        Store::Postgres(p) => match &p.commits {
            Some(commits) => commits.submit(run.clone()).await,
            None => {
                let inserted = insert_postgres(&p.pool, run).await?;
                if inserted == Inserted::Created {
                    p.refresher.wake();
                }
                Ok(inserted)
            }
        },
    }
}

/// How many times a PostgreSQL transaction is tried again after losing a race that the
/// database resolved by aborting it (the same id inserted by another process at once, a
/// deadlock, a serialisation failure).
const PG_ATTEMPTS: usize = 5;

/// SQLSTATEs after which the whole transaction can simply run again.
fn pg_retryable(e: &Error) -> bool {
    match e {
        Error::Sqlx(sqlx::Error::Database(d)) => {
            matches!(d.code().as_deref(), Some("23505" | "40001" | "40P01"))
        }
        _ => false,
    }
}

async fn insert_postgres(pool: &sqlx::PgPool, run: &Run) -> Result<Inserted, Error> {
    let mut attempt = 0;
    loop {
        attempt += 1;
        let mut tx = pool.begin().await?;
        match postgres::insert_in(&mut tx, run).await {
            Ok(Inserted::Created) => match tx.commit().await {
                Ok(()) => return Ok(Inserted::Created),
                Err(e) => {
                    let e = Error::from(e);
                    if attempt >= PG_ATTEMPTS || !pg_retryable(&e) {
                        return Err(e);
                    }
                }
            },
            // Nothing was written; dropping `tx` rolls back.
            Ok(Inserted::Unchanged) => return Ok(Inserted::Unchanged),
            Err(e) if attempt < PG_ATTEMPTS && pg_retryable(&e) => {}
            Err(e) => return Err(e),
        }
    }
}

/// Removes run `id` (hyphenated lower-case UUID) and everything derived from it: its scene
/// results, its place in every summary (the groups it was in are recomputed from the remaining
/// results, as [`rebuild_summaries`] would), the run counts of its GPU and suite, and the GPU or
/// suite row when it was their only run. `None` when no such run is stored.
///
/// The deleted run leaves the cached per-driver figures before this returns: a reader after
/// the answer never sees it (see [`crate::db::refresher`]).
pub async fn delete_run(store: &Store, id: &str) -> Result<Option<Deleted>, Error> {
    let deleted = match store {
        Store::Sqlite(s) => {
            let mut cache = s.write_lock.lock().await;
            cache.clear();
            let mut tx = s.writer.begin_with("BEGIN IMMEDIATE").await?;
            let deleted = sqlite::delete_in(&mut tx, id).await?;
            tx.commit().await?;
            deleted
        }
        Store::Postgres(p) => {
            // The writer's groups are dropped, and it waits, while the delete runs.
            let mut cache = p.cache.lock().await;
            cache.clear();
            let mut attempt = 0;
            loop {
                attempt += 1;
                let mut tx = p.pool.begin().await?;
                let result = postgres::delete_in(&mut tx, id).await;
                let result = match result {
                    Ok(d) => tx.commit().await.map(|()| d).map_err(Error::from),
                    Err(e) => Err(e),
                };
                match result {
                    Err(e) if attempt < PG_ATTEMPTS && pg_retryable(&e) => {}
                    other => break other?,
                }
            }
        }
    };
    if deleted.is_some() {
        crate::db::derived::refresh_stale(store).await?;
    }
    Ok(deleted)
}

/// Recomputes every summary row from `scene_results` by OFFSET walks, O(group size) each: for
/// repairs after rows were changed by hand (or bulk-loaded), and to check the incremental
/// summaries; never on the ingest path. Returns the number of groups.
pub async fn rebuild_summaries(store: &Store) -> Result<usize, Error> {
    match store {
        Store::Sqlite(s) => {
            let mut cache = s.write_lock.lock().await;
            cache.clear();
            let mut tx = s.writer.begin_with("BEGIN IMMEDIATE").await?;
            let n = sqlite::rebuild_all(&mut tx).await?;
            tx.commit().await?;
            Ok(n)
        }
        Store::Postgres(p) => {
            let mut cache = p.cache.lock().await;
            cache.clear();
            let mut tx = p.pool.begin().await?;
            let n = postgres::rebuild_all(&mut tx).await?;
            tx.commit().await?;
            Ok(n)
        }
    }
}

/// Runs one submission waits for, at most, in one SQLite group commit. Large enough that 32
/// clients go in one commit, small enough that one batch never holds the write lock for long.
pub const MAX_BATCH: usize = 64;

/// A run waiting for the group commit, and where its outcome goes.
struct Job {
    prep: batch::Prepared,
    answer: tokio::sync::oneshot::Sender<Result<Inserted, Error>>,
}

/// The queue of SQLite's group commit. Every submission is sent to one writer task, which
/// takes whatever has queued (up to [`MAX_BATCH`]) into one `BEGIN IMMEDIATE` transaction,
/// stores the whole batch with a handful of set-based statements ([`batch`]), commits once,
/// and only then answers every run of the batch: a 2xx still means the run is on disk, while
/// 32 waiting clients cost one fsync instead of 32. When the set-based statements fail, the
/// batch is rolled back and stored again run by run, each run in its own savepoint (a run
/// that fails, e.g. a constraint, is rolled back alone and answered with its error). After a
/// commit the writer asks [`crate::db::checkpoint`] for a WAL checkpoint, which runs beside the
/// next batch instead of inside its commit.
#[derive(Clone)]
pub struct CommitQueue {
    tx: tokio::sync::mpsc::Sender<Job>,
}

impl CommitQueue {
    /// Starts the writer task on the current Tokio runtime. It ends when every clone of the
    /// queue is dropped.
    pub(crate) fn start(
        pool: sqlx::SqlitePool,
        write_lock: Arc<tokio::sync::Mutex<SummaryCache>>,
        checkpointer: Checkpointer,
        refresher: crate::db::refresher::Refresher,
    ) -> CommitQueue {
        // Bounded: under overload, submitters wait here (and time out at the request timeout)
        // instead of growing memory without limit.
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Job>(4 * MAX_BATCH);
        tokio::spawn(async move {
            let mut batch = Vec::with_capacity(MAX_BATCH);
            while rx.recv_many(&mut batch, MAX_BATCH).await > 0 {
                let mut cache = write_lock.lock().await;
                commit_batch(&pool, &mut cache, std::mem::take(&mut batch), &checkpointer).await;
                // After the batch's answers, and outside the lock: the refresh of the derived
                // figures takes the lock only to store them.
                drop(cache);
                refresher.wake();
            }
        });
        CommitQueue { tx }
    }

    /// Starts PostgreSQL's writer task for this process ([`postgres_batch`]) on the current
    /// Tokio runtime: like SQLite's, it commits whatever has queued in one transaction; a batch
    /// whose set-based statements fail is stored again run by run, each run in a transaction of
    /// its own ([`insert_postgres`], which retries the races the database resolves by aborting).
    pub(crate) fn start_postgres(
        pool: sqlx::PgPool,
        cache: Arc<tokio::sync::Mutex<SummaryCache>>,
        refresher: crate::db::refresher::Refresher,
    ) -> CommitQueue {
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Job>(4 * MAX_BATCH);
        tokio::spawn(async move {
            let mut batch = Vec::with_capacity(MAX_BATCH);
            while rx.recv_many(&mut batch, MAX_BATCH).await > 0 {
                let mut groups = cache.lock().await;
                commit_batch_postgres(&pool, &mut groups, std::mem::take(&mut batch)).await;
                drop(groups);
                refresher.wake();
            }
        });
        CommitQueue { tx }
    }

    /// Queues `run` for the next group commit; what the writer needs of it (canonical body,
    /// hash, GPU identity) is computed here, in the submitting task.
    async fn submit(&self, run: Run) -> Result<Inserted, Error> {
        let prep = batch::Prepared::new(run);
        let (answer, outcome) = tokio::sync::oneshot::channel();
        self.tx
            .send(Job { prep, answer })
            .await
            .map_err(|_| Error::Unavailable("the database writer has stopped".to_owned()))?;
        outcome
            .await
            .map_err(|_| Error::Unavailable("the database writer has stopped".to_owned()))?
    }
}

/// One group commit; see [`CommitQueue`].
async fn commit_batch(
    pool: &sqlx::SqlitePool,
    cache: &mut SummaryCache,
    batch: Vec<Job>,
    checkpointer: &Checkpointer,
) {
    let mut tx = match pool.begin_with("BEGIN IMMEDIATE").await {
        Ok(tx) => tx,
        Err(e) => return fail_all(batch, &e),
    };
    let now = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    let t0 = std::time::Instant::now();
    let outcomes = match batch::insert_set(&mut tx, cache, &batch, &now).await {
        Ok(outcomes) => outcomes,
        Err(e) => {
            cache.clear();
            tracing::warn!(error = %e, runs = batch.len(),
                           "set-based group commit failed; storing the batch run by run");
            if let Err(e) = tx.rollback().await {
                return fail_all(batch, &e);
            }
            tx = match pool.begin_with("BEGIN IMMEDIATE").await {
                Ok(tx) => tx,
                Err(e) => return fail_all(batch, &e),
            };
            match run_by_run(&mut tx, cache, &batch).await {
                Ok(outcomes) => outcomes,
                Err(e) => {
                    // Dropping `tx` rolls the whole batch back: no run is stored without its
                    // summaries.
                    cache.clear();
                    tracing::error!(error = %e, runs = batch.len(),
                                    "summary update of a group commit failed");
                    for job in batch {
                        let answer = match &e {
                            Error::Sqlx(se) => Error::batch_failed(se),
                            other => Error::Anyhow(anyhow::anyhow!("group commit failed: {other}")),
                        };
                        let _ = job.answer.send(Err(answer));
                    }
                    return;
                }
            }
        }
    };
    let t1 = std::time::Instant::now();
    if let Err(e) = tx.commit().await {
        cache.clear();
        return fail_all(batch, &e);
    }
    checkpointer.after_commit();
    tracing::debug!(
        runs = batch.len(),
        statements_ms = (t1 - t0).as_secs_f64() * 1e3,
        commit_ms = t1.elapsed().as_secs_f64() * 1e3,
        "group commit"
    );
    for (job, outcome) in batch.into_iter().zip(outcomes) {
        // A submitter that gave up (its request timed out) no longer listens; its run is
        // stored all the same, and a retry will be answered 200.
        let _ = job.answer.send(outcome);
    }
}

/// One PostgreSQL group commit; see [`CommitQueue::start_postgres`].
async fn commit_batch_postgres(pool: &sqlx::PgPool, cache: &mut SummaryCache, batch: Vec<Job>) {
    let now = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    let t0 = std::time::Instant::now();
    let set = async {
        let mut tx = pool.begin().await?;
        let outcomes = postgres_batch::insert_set(&mut tx, cache, &batch, &now).await?;
        tx.commit().await?;
        Ok::<_, Error>(outcomes)
    }
    .await;
    match set {
        Ok(outcomes) => {
            tracing::debug!(
                runs = batch.len(),
                ms = t0.elapsed().as_secs_f64() * 1e3,
                "group commit"
            );
            for (job, outcome) in batch.into_iter().zip(outcomes) {
                let _ = job.answer.send(outcome);
            }
        }
        Err(e) => {
            cache.clear();
            if !pg_retryable(&e) {
                tracing::warn!(error = %e, runs = batch.len(),
                               "set-based group commit failed; storing the batch run by run");
            }
            for job in batch {
                let outcome = insert_postgres(pool, &job.prep.run).await;
                let _ = job.answer.send(outcome);
            }
        }
    }
}

/// The fallback of [`commit_batch`]: each run's rows in its own savepoint (a run that fails is
/// rolled back alone and answered with its error), then every summary group the batch touched
/// updated once. `Err` when the summaries could not be written (the batch must not commit).
async fn run_by_run(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    cache: &mut SummaryCache,
    batch: &[Job],
) -> Result<Vec<Result<Inserted, Error>>, Error> {
    let mut outcomes = Vec::with_capacity(batch.len());
    let mut touched: BTreeMap<GroupKey, Vec<Added>> = BTreeMap::new();
    for job in batch {
        let run = &job.prep.run;
        let outcome = async {
            let mut savepoint = tx.begin().await?;
            let stored = match sqlite::insert_rows(&mut savepoint, run).await {
                Ok(Some(stored)) => sqlite::count_in_suite(&mut savepoint, &stored)
                    .await
                    .map(|()| Some(stored)),
                other => other,
            };
            match stored {
                Ok(stored) => {
                    savepoint.commit().await?;
                    Ok(stored)
                }
                Err(e) => {
                    savepoint.rollback().await?;
                    Err(e)
                }
            }
        }
        .await;
        outcomes.push(match outcome {
            Ok(Some(stored)) => {
                for scene in &run.scenes {
                    let key = (stored.gpu_id, stored.suite.clone(), i64::from(scene.scene));
                    touched.entry(key).or_default().push(Added {
                        seq: stored.seq,
                        run_id: run.id.to_string(),
                        ok: scene.status == glperf_shared::SceneStatus::Ok,
                        fps: scene.fps,
                        median_ms: scene.frame_ms.as_ref().map(|f| f.median),
                    });
                }
                Ok(Inserted::Created)
            }
            Ok(None) => Ok(Inserted::Unchanged),
            Err(e) => Err(e),
        });
    }
    batch::update_batch_summaries(tx, cache, touched).await?;
    Ok(outcomes)
}

/// A group's values read from `scene_results`, and the id of its best run.
///
/// Each read is answered by one of the group's two indexes alone (`scene_results_group` holds
/// status, fps and run_seq; `scene_results_frame_ms` median_ms and run_seq), and comes back as
/// one packed text value ([`pairs`]) rather than a row per result: for a GPU with 100,000 runs
/// reading the rows took 0.45 s per scene, and the writer, with every submission behind it,
/// waits for it after each restart, delete or rebuild.
async fn load_group(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    key: &GroupKey,
) -> Result<GroupValues, Error> {
    let pairs_of = |index: &str, value: &str, extra: &str| {
        format!(
            "SELECT group_concat(printf('%!.17g %d', {value}, run_seq), ' ')
             FROM scene_results INDEXED BY {index}
             WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok' {extra}"
        )
    };
    let fps: Option<String> = sqlx::query_scalar(&pairs_of("scene_results_group", "fps", ""))
        .bind(key.0)
        .bind(&key.1)
        .bind(key.2)
        .fetch_one(&mut **tx)
        .await?;
    let frame_ms: Option<String> = sqlx::query_scalar(&pairs_of(
        "scene_results_frame_ms",
        "median_ms",
        "AND median_ms IS NOT NULL",
    ))
    .bind(key.0)
    .bind(&key.1)
    .bind(key.2)
    .fetch_one(&mut **tx)
    .await?;
    let failed: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM scene_results INDEXED BY scene_results_group
         WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status <> 'ok'",
    )
    .bind(key.0)
    .bind(&key.1)
    .bind(key.2)
    .fetch_one(&mut **tx)
    .await?;
    let mut g = GroupValues::from_columns(pairs(fps)?, pairs(frame_ms)?, failed);
    if let Some(seq) = g.best_seq() {
        g.best_run_id = sqlx::query_scalar("SELECT id FROM runs WHERE seq = $1")
            .bind(seq)
            .fetch_optional(&mut **tx)
            .await?;
    }
    Ok(g)
}

/// The (value, run_seq) pairs of a `printf('%!.17g %d', value, run_seq)` list: 17 significant
/// digits read back as the same double, so the cache equals what a rebuild reads.
fn pairs(packed: Option<String>) -> Result<Vec<(f64, i64)>, Error> {
    let packed = packed.unwrap_or_default();
    let mut words = packed.split_ascii_whitespace();
    let mut out = Vec::new();
    while let Some(value) = words.next() {
        let seq = words.next().unwrap_or_default();
        let pair = value.parse::<f64>().ok().zip(seq.parse::<i64>().ok());
        out.push(pair.ok_or_else(|| {
            Error::Sqlx(crate::db::pages::decode_error(std::io::Error::other(
                format!("a packed summary value does not parse: {value:?} {seq:?}"),
            )))
        })?);
    }
    Ok(out)
}

/// Answers every run of a batch whose transaction could not be opened or committed: nothing of
/// it was stored.
fn fail_all(batch: Vec<Job>, e: &sqlx::Error) {
    tracing::error!(error = %e, runs = batch.len(), "group commit failed");
    for job in batch {
        let _ = job.answer.send(Err(Error::batch_failed(e)));
    }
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
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                 ORDER BY fps, run_seq LIMIT 1 OFFSET $4"
            }
            Col::FrameMs => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                   AND median_ms IS NOT NULL
                 ORDER BY median_ms, run_seq LIMIT 1 OFFSET $4"
            }
        }
    }

    /// The next result after (or before) a key: one index seek, O(log n).
    fn neighbour_sql(self, after: bool) -> &'static str {
        match (self, after) {
            (Col::Fps, true) => {
                "SELECT fps, run_seq FROM scene_results
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                   AND (fps, run_seq) > ($4, $5)
                 ORDER BY fps, run_seq LIMIT 1"
            }
            (Col::Fps, false) => {
                "SELECT fps, run_seq FROM scene_results
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                   AND (fps, run_seq) < ($4, $5)
                 ORDER BY fps DESC, run_seq DESC LIMIT 1"
            }
            (Col::FrameMs, true) => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                   AND median_ms IS NOT NULL AND (median_ms, run_seq) > ($4, $5)
                 ORDER BY median_ms, run_seq LIMIT 1"
            }
            (Col::FrameMs, false) => {
                "SELECT median_ms, run_seq FROM scene_results
                 WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3 AND status = 'ok'
                   AND median_ms IS NOT NULL AND (median_ms, run_seq) < ($4, $5)
                 ORDER BY median_ms DESC, run_seq DESC LIMIT 1"
            }
        }
    }

    /// The value of the result of run `seq` in the group's scene.
    fn value_sql(self) -> &'static str {
        match self {
            Col::Fps => {
                "SELECT fps FROM scene_results
                 WHERE run_seq = $1 AND scene = $2 AND status = 'ok'"
            }
            Col::FrameMs => {
                "SELECT median_ms FROM scene_results
                 WHERE run_seq = $1 AND scene = $2 AND status = 'ok' AND median_ms IS NOT NULL"
            }
        }
    }
}

/// Below this many values a quantile is found by OFFSET (cheap, and it re-anchors from scratch);
/// from here on it is moved from its previous position, at O(log n) whatever the group size.
const INCREMENTAL_FROM: i64 = 64;

/// Linear-interpolation quantile (Hyndman–Fan type 7, numpy's default) position of `p` among `n`
/// sorted values: the rank `lo` below it and the fraction of the way to `lo + 1`.
pub(super) fn quantile_position(n: i64, p: f64) -> (i64, f64) {
    let (lo, frac) = glperf_shared::stats::quantile_position(usize::try_from(n).unwrap_or(0), p);
    (i64::try_from(lo).unwrap_or(i64::MAX), frac)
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

/// The ingest, delete and rebuild code of one engine, written once: `$db` is the sqlx database
/// type, `$advisory` whether writers of other processes must be kept out of a summary group by
/// an advisory lock (PostgreSQL) or are already kept out by the engine's single writer (SQLite).
macro_rules! engine {
    ($db:ty, $advisory:expr) => {
        use super::*;
        use chrono::{SecondsFormat, Utc};
        use glperf_shared::{SceneResult, SceneStatus};

        type Tx<'t> = sqlx::Transaction<'t, $db>;

        /// Keeps other processes' writers out of group `g` until this transaction ends.
        async fn lock_group(tx: &mut Tx<'_>, g: &Group<'_>) -> Result<(), Error> {
            if $advisory {
                sqlx::query(
                    "SELECT pg_advisory_xact_lock(
                         hashtextextended($1::text || ':' || $2 || ':' || $3::text, 0))",
                )
                .bind(g.gpu_id)
                .bind(g.suite)
                .bind(g.scene)
                .execute(&mut **tx)
                .await?;
            }
            Ok(())
        }

        /// Keeps a whole-table rebuild and the group updates of ingest and delete apart: they
        /// take the table's ROW EXCLUSIVE lock, the rebuild SHARE ROW EXCLUSIVE, which conflict.
        async fn lock_summaries(tx: &mut Tx<'_>, whole_table: bool) -> Result<(), Error> {
            if $advisory {
                let sql = if whole_table {
                    "LOCK TABLE gpu_scene_summary IN SHARE ROW EXCLUSIVE MODE"
                } else {
                    "LOCK TABLE gpu_scene_summary IN ROW EXCLUSIVE MODE"
                };
                sqlx::query(sql).execute(&mut **tx).await?;
            }
            Ok(())
        }

        /// [`insert_run`] inside an open transaction: writes nothing when the run is already
        /// stored.
        pub(super) async fn insert_in(tx: &mut Tx<'_>, run: &Run) -> Result<Inserted, Error> {
            let Some(stored) = insert_rows(tx, run).await? else {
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
        pub(super) async fn insert_rows(tx: &mut Tx<'_>, run: &Run) -> Result<Option<StoredRun>, Error> {
            let body = run.canonical_json();
            let sha = run.body_sha256();
            let id = run.id.to_string();

            let existing: Option<String> =
                sqlx::query_scalar("SELECT body_sha256 FROM runs WHERE id = $1")
                    .bind(&id)
                    .fetch_optional(&mut **tx)
                    .await?;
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

            let gpu_id: i64 = sqlx::query_scalar(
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
            .fetch_one(&mut **tx)
            .await?;

            let seq: i64 = sqlx::query_scalar(
                "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at,
                                   received_at, gl_vendor, gl_renderer, gl_version,
                                   driver_version, check_passed, body_sha256, body)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)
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
            .fetch_one(&mut **tx)
            .await?;

            // All scene rows in one statement (one round trip to the database).
            if !run.scenes.is_empty() {
                let mut q = sqlx::QueryBuilder::<$db>::new(scene_results_insert!());
                q.push_values(&run.scenes, |mut b, scene| {
                    push_scene_row!(b, seq, gpu_id, suite.to_string(), scene);
                });
                q.build().execute(&mut **tx).await?;
            }
            Ok(Some(StoredRun {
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
        pub(super) async fn count_in_suite(tx: &mut Tx<'_>, stored: &StoredRun) -> Result<(), Error> {
            sqlx::query(
                "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq)
                 VALUES ($1, $2, $2, 1, $3)
                 ON CONFLICT (suite_version) DO UPDATE
                 SET last_seen = excluded.last_seen, runs = suites.runs + 1",
            )
            .bind(&stored.suite)
            .bind(&stored.received_at)
            .bind(stored.seq)
            .execute(&mut **tx)
            .await?;
            Ok(())
        }

        async fn nth(tx: &mut Tx<'_>, col: Col, g: &Group<'_>, rank: i64) -> Result<Option<Key>, Error> {
            Ok(sqlx::query_as(col.nth_sql())
                .bind(g.gpu_id)
                .bind(g.suite)
                .bind(g.scene)
                .bind(rank)
                .fetch_optional(&mut **tx)
                .await?)
        }

        async fn neighbour(
            tx: &mut Tx<'_>,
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

        async fn value_of(
            tx: &mut Tx<'_>,
            col: Col,
            g: &Group<'_>,
            seq: i64,
        ) -> Result<Option<f64>, Error> {
            Ok(sqlx::query_scalar(col.value_sql())
                .bind(seq)
                .bind(g.scene)
                .fetch_optional(&mut **tx)
                .await?)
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
            tx: &mut Tx<'_>,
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
        async fn rebuild_group(tx: &mut Tx<'_>, g: &Group<'_>) -> Result<(), Error> {
            let (runs, failed_runs, frame_ms_runs): (i64, i64, i64) = sqlx::query_as(
                "SELECT COUNT(CASE WHEN status = 'ok' THEN 1 END),
                        COUNT(CASE WHEN status <> 'ok' THEN 1 END),
                        COUNT(CASE WHEN status = 'ok' AND median_ms IS NOT NULL THEN 1 END)
                 FROM scene_results WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3",
            )
            .bind(g.gpu_id)
            .bind(g.suite)
            .bind(g.scene)
            .fetch_one(&mut **tx)
            .await?;
            if runs + failed_runs == 0 {
                sqlx::query(
                    "DELETE FROM gpu_scene_summary
                     WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3",
                )
                .bind(g.gpu_id)
                .bind(g.suite)
                .bind(g.scene)
                .execute(&mut **tx)
                .await?;
                return Ok(());
            }
            // No anchors: every quantile is found by OFFSET. `added` is irrelevant then.
            let none = (0.0, 0);
            let q1 = quantile(tx, Col::Fps, g, runs, 0.25, None, none).await?;
            let median = quantile(tx, Col::Fps, g, runs, 0.5, None, none).await?;
            let q3 = quantile(tx, Col::Fps, g, runs, 0.75, None, none).await?;
            let frame_ms = quantile(tx, Col::FrameMs, g, frame_ms_runs, 0.5, None, none).await?;
            let row = Summary {
                runs,
                failed_runs,
                frame_ms_runs,
                q1,
                median,
                q3,
                frame_ms,
            };
            write_summary(tx, g, &row).await
        }

        /// [`rebuild_summaries`] inside an open transaction.
        pub(super) async fn rebuild_all(tx: &mut Tx<'_>) -> Result<usize, Error> {
            lock_summaries(tx, true).await?;
            sqlx::query("DELETE FROM gpu_scene_summary")
                .execute(&mut **tx)
                .await?;
            let groups: Vec<(i64, String, i64)> = sqlx::query_as(
                "SELECT DISTINCT gpu_id, suite_version, scene FROM scene_results
                 ORDER BY gpu_id, suite_version, scene",
            )
            .fetch_all(&mut **tx)
            .await?;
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
        pub(super) async fn delete_in(tx: &mut Tx<'_>, id: &str) -> Result<Option<Deleted>, Error> {
            let found: Option<(i64, i64, String, String)> = sqlx::query_as(
                "SELECT r.seq, r.gpu_id, r.suite_version, g.slug
                 FROM runs r JOIN gpus g ON g.id = r.gpu_id WHERE r.id = $1",
            )
            .bind(id)
            .fetch_optional(&mut **tx)
            .await?;
            let Some((seq, gpu_id, suite, gpu_slug)) = found else {
                return Ok(None);
            };
            sqlx::query("UPDATE gpus SET runs = runs - 1 WHERE id = $1")
                .bind(gpu_id)
                .execute(&mut **tx)
                .await?;
            let scenes: Vec<i64> = sqlx::query_scalar(
                "SELECT scene FROM scene_results WHERE run_seq = $1 ORDER BY scene",
            )
            .bind(seq)
            .fetch_all(&mut **tx)
            .await?;
            sqlx::query("DELETE FROM scene_results WHERE run_seq = $1")
                .bind(seq)
                .execute(&mut **tx)
                .await?;
            sqlx::query("DELETE FROM runs WHERE seq = $1")
                .bind(seq)
                .execute(&mut **tx)
                .await?;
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
            sqlx::query("UPDATE suites SET runs = runs - 1 WHERE suite_version = $1")
                .bind(&suite)
                .execute(&mut **tx)
                .await?;
            sqlx::query("DELETE FROM suites WHERE suite_version = $1 AND runs <= 0")
                .bind(&suite)
                .execute(&mut **tx)
                .await?;
            sqlx::query(
                "UPDATE suites SET
                     first_run_seq = (SELECT MIN(seq) FROM runs WHERE suite_version = $1),
                     first_seen = (SELECT received_at FROM runs WHERE seq =
                                   (SELECT MIN(seq) FROM runs WHERE suite_version = $1)),
                     last_seen = (SELECT received_at FROM runs WHERE seq =
                                  (SELECT MAX(seq) FROM runs WHERE suite_version = $1))
                 WHERE suite_version = $1",
            )
            .bind(&suite)
            .execute(&mut **tx)
            .await?;
            sqlx::query("DELETE FROM gpus WHERE id = $1 AND runs <= 0")
                .bind(gpu_id)
                .execute(&mut **tx)
                .await?;
            sqlx::query(
                "UPDATE gpus SET first_seen = (SELECT received_at FROM runs WHERE seq =
                                               (SELECT MIN(seq) FROM runs WHERE gpu_id = $1))
                 WHERE id = $1",
            )
            .bind(gpu_id)
            .execute(&mut **tx)
            .await?;
            Ok(Some(Deleted {
                seq,
                gpu_slug,
                suite,
                groups: scenes.len(),
            }))
        }

        /// Writes a group's summary row; the best run is read here, one seek at the top of
        /// `scene_results_group`.
        async fn write_summary(tx: &mut Tx<'_>, g: &Group<'_>, row: &Summary) -> Result<(), Error> {
            // Ties on FPS go to the newest run (the index is ordered by fps, then run_seq).
            let best: Option<(f64, String)> = sqlx::query_as(
                "SELECT s.fps, r.id FROM scene_results s JOIN runs r ON r.seq = s.run_seq
                 WHERE s.gpu_id = $1 AND s.suite_version = $2 AND s.scene = $3
                   AND s.status = 'ok'
                 ORDER BY s.fps DESC, s.run_seq DESC LIMIT 1",
            )
            .bind(g.gpu_id)
            .bind(g.suite)
            .bind(g.scene)
            .fetch_optional(&mut **tx)
            .await?;
            write_summary_row(tx, g, row, best).await
        }

        /// Upserts group `g`'s summary row, with `best` its best (FPS, run id).
        pub(super) async fn write_summary_row(
            tx: &mut Tx<'_>,
            g: &Group<'_>,
            row: &Summary,
            best: Option<(f64, String)>,
        ) -> Result<(), Error> {
            let (best_fps, best_run_id) =
                best.map_or((None, None), |(f, id)| (Some(f), Some(id)));
            let value = |q: Option<(f64, i64)>| q.map(|q| q.0);
            let anchor = |q: Option<(f64, i64)>| q.map(|q| q.1);
            sqlx::query(concat!(
                summary_insert!(),
                " VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16)",
                summary_upsert!()
            ))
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

        /// Brings the summary row of one (GPU, suite version, scene) group up to date with the
        /// scene result of run `seq` (already inserted). Counts are carried forward; quantiles
        /// move from their previous anchors with a handful of index seeks (see [`quantile`]),
        /// so the cost does not grow with the group; the best run is one seek at the end of
        /// `scene_results_group`.
        async fn update_summary(
            tx: &mut Tx<'_>,
            g: &Group<'_>,
            seq: i64,
            scene: &SceneResult,
        ) -> Result<(), Error> {
            let prev: Previous = sqlx::query_as(
                "SELECT runs, failed_runs, frame_ms_runs, q1_seq, median_seq, q3_seq,
                        frame_ms_seq, median_fps, q1_fps, q3_fps, median_frame_ms
                 FROM gpu_scene_summary WHERE gpu_id = $1 AND suite_version = $2 AND scene = $3",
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
    };
}

/// The SQLite instance of [`engine`]. Its writer updates summaries from its cache
/// ([`update_batch_summaries`]); the per-run summary path is PostgreSQL's, kept generic so the
/// two engines' statements stay one text.
mod sqlite {
    #![allow(dead_code)]
    engine!(sqlx::Sqlite, false);
}

/// The PostgreSQL instance of [`engine`].
mod postgres {
    engine!(sqlx::Postgres, true);
}

#[cfg(test)]
mod tests {
    use super::quantile_position;
    use super::*;

    /// The packed values the writer reads a group with are the stored doubles, bit for bit.
    #[tokio::test]
    async fn packed_group_values_read_back_exactly() {
        let pool = sqlx::SqlitePool::connect("sqlite::memory:")
            .await
            .expect("memory");
        let values: [f64; 5] = [
            0.1 + 0.2,
            1e-300,
            123_456.789_012_345_67,
            59.999_999_999_999_99,
            2.0,
        ];
        for (seq, v) in values.iter().enumerate() {
            let packed: Option<String> = sqlx::query_scalar("SELECT printf('%!.17g %d', $1, $2)")
                .bind(v)
                .bind(seq as i64)
                .fetch_one(&pool)
                .await
                .expect("printf");
            let read = pairs(packed).expect("parses");
            assert_eq!(read.len(), 1);
            assert_eq!(
                read[0].0.to_bits(),
                v.to_bits(),
                "{v} read back as {}",
                read[0].0
            );
            assert_eq!(read[0].1, seq as i64);
        }
        assert!(pairs(None).expect("empty group").is_empty());
        assert!(pairs(Some("1.5 x".to_owned())).is_err());
        assert!(pairs(Some("1.5".to_owned())).is_err());
    }

    /// Runs of one GPU, one after the other: the first reads its five groups, the others use
    /// the cache; a delete clears it; the summaries always equal a rebuild.
    #[tokio::test]
    async fn sqlite_reads_a_group_once_and_keeps_it_while_its_row_is_unchanged() {
        let dir = tempfile::tempdir().expect("tempdir");
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        let store = crate::open_database(&url).await.expect("open");
        let Store::Sqlite(s) = &store else {
            panic!("sqlite")
        };
        let first = glperf_shared::fixture::realistic_runs(1, 1).remove(0);
        // Four runs of one GPU, FPS scattered so that the quantiles and the best run move.
        let same: Vec<Run> = [1.0, 1.3, 0.8, 1.1]
            .iter()
            .enumerate()
            .map(|(i, &f)| {
                let mut r = first.clone();
                r.id = uuid::Uuid::from_u128(0x1000 + i as u128);
                for s in &mut r.scenes {
                    s.fps *= f;
                }
                r
            })
            .collect();
        for run in &same {
            assert_eq!(
                insert_run(&store, run).await.expect("insert"),
                Inserted::Created
            );
        }
        let groups = same[0].scenes.len() as u64;
        assert_eq!(s.write_lock.lock().await.reads, groups);
        let before = summary_rows(&store).await;
        rebuild_summaries(&store).await.expect("rebuild");
        assert_eq!(
            summary_rows(&store).await,
            before,
            "incremental equals a rebuild"
        );
        assert!(
            s.write_lock.lock().await.is_empty(),
            "a rebuild clears the cache"
        );
        // After the rebuild the groups are read once more, then kept again.
        for (i, f) in [(10u128, 0.9), (11, 1.2)] {
            let mut r = first.clone();
            r.id = uuid::Uuid::from_u128(0x1000 + i);
            for sc in &mut r.scenes {
                sc.fps *= f;
            }
            insert_run(&store, &r).await.expect("insert");
        }
        assert_eq!(s.write_lock.lock().await.reads, 2 * groups);
        let before = summary_rows(&store).await;
        rebuild_summaries(&store).await.expect("rebuild");
        assert_eq!(
            summary_rows(&store).await,
            before,
            "incremental equals a rebuild"
        );
    }

    async fn summary_rows(store: &Store) -> Vec<String> {
        summary_snapshot(store).await.expect("rows")
    }

    #[test]
    fn quantile_positions_match_type_7() {
        // n = 4, p = 0.25: h = 0.75 -> between rank 0 and 1, 3/4 of the way.
        assert_eq!(quantile_position(4, 0.25), (0, 0.75));
        assert_eq!(quantile_position(4, 0.5), (1, 0.5));
        assert_eq!(quantile_position(5, 0.5), (2, 0.0));
        assert_eq!(quantile_position(1, 0.75), (0, 0.0));
    }
}
