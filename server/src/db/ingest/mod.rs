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
use crate::db::summary_cache::{Added, GroupKey, GroupValues, SummaryCache};
use crate::db::summary_row::{Quantiles, StoredSummary};

/// The scene results' INSERT up to its values, shared by the per-run path and SQLite's batch.
macro_rules! scene_results_insert {
    () => {
        "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, error,
                                    frames, fps, mean_ms, median_ms, p1_ms, p99_ms, ci95_ms,
                                    rel_ci95, timing_source, busy) "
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
            .push_bind(scene.timing_source.as_str())
            .push_bind(scene.diagnostics.load.as_ref().is_some_and(|l| l.busy));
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

/// Where a newly stored run's rows went (the GPU row, comparison set and seq it was given).
struct PlacedRun {
    gpu_id: i64,
    suite: String,
    seq: i64,
    /// The run's `received_at`, which its suite's `first_seen`/`last_seen` take.
    received_at: String,
}

/// Every summary row, in key order, as text, so that two snapshots compare exactly: what tests
/// and benchmarks hold against [`rebuild_summaries`].
pub async fn summary_snapshot(store: &Store) -> Result<Vec<String>, sqlx::Error> {
    /// A row with its GPU and suite.
    #[derive(Debug, sqlx::FromRow)]
    struct Keyed {
        gpu_id: i64,
        suite_version: String,
        #[sqlx(flatten)]
        row: StoredSummary,
    }
    let rows: Vec<Keyed> = crate::with_pool!(store, p => sqlx::query_as(concat!(
        "SELECT gpu_id, suite_version, ",
        crate::summary_columns!(""),
        ", ",
        crate::anchor_columns!(""),
        " FROM gpu_scene_summary ORDER BY gpu_id, suite_version, scene"
    ))
    .fetch_all(p)
    .await)?;
    Ok(rows
        .into_iter()
        .map(|r| format!("{} {} {:?}", r.gpu_id, r.suite_version, r.row))
        .collect())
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
    /// The moderation trail's entry that keeps the run (see [`crate::db::moderation`]).
    pub moderation_entry: Option<i64>,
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
    insert_run_by(store, run, None).await
}

/// [`insert_run`], recording the label of the token that submitted the run
/// (`runs.submitted_by`, for the moderation trail).
pub async fn insert_run_by(
    store: &Store,
    run: &Run,
    submitted_by: Option<&str>,
) -> Result<Inserted, Error> {
    let by = submitted_by.map(str::to_owned);
    match store {
        Store::Sqlite(s) => s.commits.submit(run.clone(), by).await,
        Store::Postgres(p) => match &p.commits {
            Some(commits) => commits.submit(run.clone(), by).await,
            None => {
                let inserted = insert_postgres(&p.pool, run, submitted_by).await?;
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

async fn insert_postgres(
    pool: &sqlx::PgPool,
    run: &Run,
    submitted_by: Option<&str>,
) -> Result<Inserted, Error> {
    let mut attempt = 0;
    loop {
        attempt += 1;
        let mut tx = pool.begin().await?;
        match per_run::insert_in(&mut Tx::Postgres(&mut tx), run, submitted_by).await {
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
    delete_run_by(store, id, &crate::db::moderation::Actor::internal()).await
}

/// [`delete_run`] by a moderator: in the same transaction the run's body goes into the
/// moderation trail ([`crate::db::moderation`]) with who deleted it, and the frames no other
/// run names leave the image store for the trail too.
pub async fn delete_run_by(
    store: &Store,
    id: &str,
    actor: &crate::db::moderation::Actor,
) -> Result<Option<Deleted>, Error> {
    use crate::db::moderation::{after_run_delete, before_run_delete};
    let deleted = match store {
        Store::Sqlite(s) => {
            let mut cache = s.write_lock.lock().await;
            cache.clear();
            let mut tx = s.writer.begin_with("BEGIN IMMEDIATE").await?;
            let trail = before_run_delete(&mut Tx::Sqlite(&mut tx), id, actor).await?;
            let mut deleted = per_run::delete_in(&mut Tx::Sqlite(&mut tx), id).await?;
            if let (Some(trail), Some(d)) = (&trail, &mut deleted) {
                d.moderation_entry = Some(after_run_delete(&mut Tx::Sqlite(&mut tx), trail).await?);
            }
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
                let result = async {
                    let trail = before_run_delete(&mut Tx::Postgres(&mut tx), id, actor).await?;
                    let mut deleted = per_run::delete_in(&mut Tx::Postgres(&mut tx), id).await?;
                    if let (Some(trail), Some(d)) = (&trail, &mut deleted) {
                        d.moderation_entry =
                            Some(after_run_delete(&mut Tx::Postgres(&mut tx), trail).await?);
                    }
                    Ok::<_, Error>(deleted)
                }
                .await;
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
            let n = per_run::rebuild_all(&mut Tx::Sqlite(&mut tx)).await?;
            tx.commit().await?;
            Ok(n)
        }
        Store::Postgres(p) => {
            let mut cache = p.cache.lock().await;
            cache.clear();
            let mut tx = p.pool.begin().await?;
            let n = per_run::rebuild_all(&mut Tx::Postgres(&mut tx)).await?;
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
    /// Starts the writer task on the background lane ([`crate::lane`]). It ends when every
    /// clone of the queue is dropped.
    pub(crate) fn start(
        pool: sqlx::SqlitePool,
        write_lock: Arc<tokio::sync::Mutex<SummaryCache>>,
        checkpointer: Checkpointer,
        refresher: crate::db::refresher::Refresher,
    ) -> CommitQueue {
        // Bounded: under overload, submitters wait here (and time out at the request timeout)
        // instead of growing memory without limit.
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Job>(4 * MAX_BATCH);
        crate::lane::spawn(async move {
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

    /// Starts PostgreSQL's writer task for this process ([`postgres_batch`]) on the background
    /// lane ([`crate::lane`]): like SQLite's, it commits whatever has queued in one transaction; a batch
    /// whose set-based statements fail is stored again run by run, each run in a transaction of
    /// its own ([`insert_postgres`], which retries the races the database resolves by aborting).
    pub(crate) fn start_postgres(
        pool: sqlx::PgPool,
        cache: Arc<tokio::sync::Mutex<SummaryCache>>,
        refresher: crate::db::refresher::Refresher,
    ) -> CommitQueue {
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Job>(4 * MAX_BATCH);
        crate::lane::spawn(async move {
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

    /// True once the writer task has ended (it panicked, or its runtime is gone): nothing
    /// submitted can be stored any more.
    pub(crate) fn is_closed(&self) -> bool {
        self.tx.is_closed()
    }

    /// A queue whose writer has already stopped, for tests of what depends on it.
    #[cfg(test)]
    pub(crate) fn stopped() -> CommitQueue {
        let (tx, _) = tokio::sync::mpsc::channel(1);
        CommitQueue { tx }
    }

    /// Queues `run` for the next group commit; what the writer needs of it (canonical body,
    /// hash, GPU identity) is computed first, on the background lane.
    async fn submit(&self, run: Run, submitted_by: Option<String>) -> Result<Inserted, Error> {
        let prep = crate::lane::compute(move || batch::Prepared {
            submitted_by,
            ..batch::Prepared::new(run)
        })
        .await;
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
                let outcome =
                    insert_postgres(pool, &job.prep.run, job.prep.submitted_by.as_deref()).await;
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
            let by = job.prep.submitted_by.as_deref();
            let stored = match per_run::insert_rows(&mut Tx::Sqlite(&mut savepoint), run, by).await
            {
                Ok(Some(stored)) => {
                    per_run::count_in_suite(&mut Tx::Sqlite(&mut savepoint), &stored)
                        .await
                        .map(|()| Some(stored))
                }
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

mod per_run;
pub(crate) use per_run::Tx;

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
