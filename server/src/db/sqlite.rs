//! SQLite, the embedded default: one file, WAL, every commit fsynced, and one writer at a time,
//! which [`crate::db::ingest`] turns into group commits.

use crate::db::checkpoint::{Checkpointer, Checkpoints};
use anyhow::Context;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Schema migrations of SQLite databases, applied at start-up. The versions and file contents
/// are those of every database created so far: sqlx refuses a database whose applied
/// migrations changed.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");

/// How many connections read at once (pages and API answers).
const READERS: u32 = 8;

/// A SQLite database: its readers' pool, its writer's own connection and what the writer keeps.
///
/// Readers and the writer never share a connection: a page never waits for a connection the
/// group commit holds, and the readers' connections are opened read-only, so no read path can
/// take SQLite's write lock by mistake (WAL lets them read while the writer commits).
#[derive(Clone)]
pub struct SqliteStore {
    /// The readers' pool, read-only.
    pub(crate) pool: sqlx::SqlitePool,
    /// The writer's pool of one connection: the group commit, deletes, rebuilds, the derived
    /// figures' refresh and frame uploads, one at a time under [`Self::write_lock`].
    pub(crate) writer: sqlx::SqlitePool,
    /// The background WAL checkpointer's own connection.
    pub(crate) checkpoints: sqlx::SqlitePool,
    /// The derived figures' refresh reads through this read-only connection of its own, opened
    /// on the background lane ([`crate::lane`]): its reads run at the lane's priority, and
    /// never take a connection from the readers.
    pub(crate) lane_readers: sqlx::SqlitePool,
    /// Keeps the cached per-driver figures fresh after writes.
    pub(crate) refresher: crate::db::refresher::Refresher,
    /// Submitted runs wait here for the next group commit.
    pub(crate) commits: crate::db::ingest::CommitQueue,
    /// Held by whoever writes: the group-commit writer for a batch, or a delete or rebuild; it
    /// guards the writer's summary cache, which a delete or rebuild clears.
    /// SQLite allows one writer at a time anyway; queueing on an async mutex is fair and costs
    /// nothing, where contending writers would each sleep in SQLite's busy handler.
    /// `BEGIN IMMEDIATE` and the busy timeout still cover another process on the same file.
    pub(crate) write_lock: Arc<tokio::sync::Mutex<crate::db::summary_cache::SummaryCache>>,
    /// How many times this store's connections on the lane have offered their core to other
    /// threads ([`yield_on_the_lane`]); what its test reads.
    #[cfg_attr(not(test), allow(dead_code))]
    pub(crate) lane_yields: Arc<AtomicU64>,
}

/// Opens (creating if missing) and migrates the SQLite database at `url`, and starts its
/// group-commit writer, checkpointer and refresher on the background lane ([`crate::lane`]),
/// where the writer's and checkpointer's connections are opened too (so that their threads
/// run at the lane's priority).
///
/// WAL lets pages read while runs are written; `synchronous = FULL` makes every commit reach
/// the disk before it returns, so a 2xx answer to a POST means the run survives a power cut.
pub async fn open(url: &str) -> anyhow::Result<crate::db::Store> {
    open_with(url, Checkpoints::default()).await
}

/// [`open`], choosing who checkpoints the WAL (see [`crate::db::checkpoint`]).
pub async fn open_with(url: &str, checkpoints: Checkpoints) -> anyhow::Result<crate::db::Store> {
    crate::db::sqlite_library::configure();
    let options = SqliteConnectOptions::from_str(url)
        .with_context(|| format!("bad database URL {url:?}"))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10))
        .pragma(
            "wal_autocheckpoint",
            checkpoints.autocheckpoint_pages().to_string(),
        )
        .pragma(
            "journal_size_limit",
            crate::db::checkpoint::WAL_SIZE_LIMIT.to_string(),
        );
    let lane_yields = Arc::new(AtomicU64::new(0));
    let connect = |options: SqliteConnectOptions, connections: u32| {
        let url = url.to_owned();
        let yields = lane_yields.clone();
        async move {
            SqlitePoolOptions::new()
                .after_connect(move |conn, _| Box::pin(yield_on_the_lane(conn, yields.clone())))
                .max_connections(connections)
                .acquire_timeout(Duration::from_secs(10))
                // A connection to a local file cannot go stale the way a socket does; sqlx's
                // liveness ping before each acquire would cost every read a round trip to the
                // connection's thread.
                .test_before_acquire(false)
                .connect_with(options)
                .await
                .with_context(|| format!("cannot open database {url}"))
        }
    };
    // The writer first: it creates a missing file and migrates it before anyone reads.
    let writer = crate::lane::run(connect(options.clone(), 1)).await?;
    MIGRATOR
        .run(&writer)
        .await
        .with_context(|| format!("cannot migrate database {url}"))?;
    let readers = options.clone().create_if_missing(false).read_only(true);
    let pool = connect(readers.clone(), READERS).await?;
    let lane_readers = crate::lane::run(connect(readers, 1)).await?;
    let checkpoint_pool = crate::lane::run(connect(options.create_if_missing(false), 1)).await?;
    let write_lock = Arc::new(tokio::sync::Mutex::new(
        crate::db::summary_cache::SummaryCache::new(),
    ));
    let refresher = crate::db::refresher::Refresher::default();
    let checkpointer = Checkpointer::start(checkpoint_pool.clone(), checkpoints);
    let commits = crate::db::ingest::CommitQueue::start(
        writer.clone(),
        write_lock.clone(),
        checkpointer,
        refresher.clone(),
    );
    let sqlite = SqliteStore {
        pool,
        writer,
        checkpoints: checkpoint_pool,
        lane_readers,
        refresher,
        commits,
        write_lock,
        lane_yields,
    };
    let store = crate::db::Store::Sqlite(sqlite.clone());
    crate::db::regroup::run_pending(&store)
        .await
        .with_context(|| format!("cannot finish migrating database {url}"))?;
    // The refresher reads through the lane's own connection.
    let background = crate::db::Store::Sqlite(SqliteStore {
        pool: sqlite.lane_readers.clone(),
        ..sqlite
    });
    store.refresher().start(background);
    Ok(store)
}

/// How many SQLite virtual-machine instructions a lane connection runs between two offers of
/// its core ([`yield_on_the_lane`]): about 30 µs of a scan on this project's development machine
/// (1,000 instructions took 7 µs), against about 0.5 µs per offer.
const OPS_BETWEEN_YIELDS: i32 = 4_000;

/// On a connection whose thread runs at the lane's priority (it was opened on the lane), makes
/// SQLite offer the core to other threads every [`OPS_BETWEEN_YIELDS`] instructions
/// (`sched_yield(2)`); elsewhere does nothing.
///
/// Why: the idle scheduling class decides who runs next, but some kernels only act on a wake-up
/// when the running thread enters the kernel or at the next timer tick (a lazy preemption
/// model: 4 ms at 250 Hz). A lane thread inside one long statement enters the kernel rarely,
/// so a reader woken on its core waited up to a tick behind it (docs/measurements.md, "What a
/// millisecond of /healthz waits for" and "The lane's SQLite threads offer their core"). The
/// yield is such an entry; with nothing else to run it returns at once.
async fn yield_on_the_lane(
    conn: &mut sqlx::SqliteConnection,
    yields: Arc<AtomicU64>,
) -> Result<(), sqlx::Error> {
    if !crate::lane::on_a_lane_thread() {
        return Ok(());
    }
    conn.lock_handle()
        .await?
        .set_progress_handler(OPS_BETWEEN_YIELDS, move || {
            yields.fetch_add(1, Ordering::Relaxed);
            std::thread::yield_now();
            true
        });
    Ok(())
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    /// This process's threads: (name, nice value, in the idle class), from `/proc/self/task`.
    fn threads() -> Vec<(String, i32, bool)> {
        let mut out = Vec::new();
        for task in std::fs::read_dir("/proc/self/task").expect("tasks") {
            let dir = task.expect("task").path();
            let (Ok(comm), Ok(stat)) = (
                std::fs::read_to_string(dir.join("comm")),
                std::fs::read_to_string(dir.join("stat")),
            ) else {
                continue; // the thread ended meanwhile
            };
            let (nice, idle) = crate::lane::parse_thread_stat(&stat).expect("stat");
            out.push((comm.trim().to_owned(), nice, idle));
        }
        out
    }

    #[tokio::test]
    async fn the_writers_connections_run_at_the_lanes_priority_and_the_readers_do_not() {
        if crate::lane::priority() == crate::lane::Priority::Nice(0) {
            return; // the lane asked to run at the readers' priority
        }
        let dir = tempfile::tempdir().expect("tempdir");
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        let store = super::open(&url).await.expect("open");
        let base = crate::lane::current_nice().expect("nice");
        let idle_class = crate::lane::priority() == crate::lane::Priority::Idle;
        let sqlite: Vec<(i32, bool)> = threads()
            .into_iter()
            .filter(|(name, _, _)| name.starts_with("sqlx-sqlite"))
            .map(|(_, nice, idle)| (nice, idle))
            .collect();
        // Writer, checkpointer and the refresher's reader: at least three threads lowered (and
        // in the idle class where the lane is); the readers' first connection at least one not
        // (other tests' stores add to both).
        let lowered = sqlite
            .iter()
            .filter(|&&(n, idle)| n > base && idle == idle_class)
            .count();
        let normal = sqlite
            .iter()
            .filter(|&&(n, idle)| n == base && !idle)
            .count();
        assert!(lowered >= 3, "lowered {lowered} of {sqlite:?}, base {base}");
        assert!(
            normal >= 1,
            "readers' threads {normal} of {sqlite:?}, base {base}"
        );
        store.close().await;
    }

    #[tokio::test]
    async fn lane_connections_offer_their_core_during_a_long_statement_and_readers_do_not() {
        let dir = tempfile::tempdir().expect("tempdir");
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        let store = super::open(&url).await.expect("open");
        let crate::db::Store::Sqlite(sqlite) = &store else {
            panic!("a SQLite store")
        };
        // About 100,000 × 10 virtual-machine instructions in one statement.
        let long =
            "WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c WHERE x < 100000) \
                    SELECT sum(x) FROM c";
        let yields = || {
            sqlite
                .lane_yields
                .load(std::sync::atomic::Ordering::Relaxed)
        };
        let sum_on = |pool: &sqlx::SqlitePool| {
            let pool = pool.clone();
            async move {
                let sum: i64 = sqlx::query_scalar(long)
                    .fetch_one(&pool)
                    .await
                    .expect("query");
                assert_eq!(sum, 100_000 * 100_001 / 2);
            }
        };
        let before = yields();
        sum_on(&sqlite.pool).await;
        assert_eq!(
            yields(),
            before,
            "a reader's connection runs at full priority"
        );
        sum_on(&sqlite.lane_readers).await;
        let offered = yields() - before;
        // One offer per OPS_BETWEEN_YIELDS instructions: at least 100,000 / 4,000.
        assert!(
            offered >= 100_000 / super::OPS_BETWEEN_YIELDS as u64,
            "the lane's connection offered its core {offered} times"
        );
        store.close().await;
    }
}
