//! SQLite, the embedded default: one file, WAL, every commit fsynced, and one writer at a time,
//! which [`crate::db::ingest`] turns into group commits.

use crate::db::checkpoint::{Checkpointer, Checkpoints};
use anyhow::Context;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// Schema migrations of SQLite databases, applied at start-up. The versions and file contents
/// are those of every database created so far: sqlx refuses a database whose applied
/// migrations changed.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");

/// A SQLite pool and its writer.
#[derive(Clone)]
pub struct SqliteStore {
    pub pool: sqlx::SqlitePool,
    /// Submitted runs wait here for the next group commit.
    pub(crate) commits: crate::db::ingest::CommitQueue,
    /// Held by whoever writes: the group-commit writer for a batch, or a delete or rebuild; it
    /// guards the writer's summary cache, which a delete or rebuild clears.
    /// SQLite allows one writer at a time anyway; queueing on an async mutex is fair and costs
    /// nothing, where contending writers would each sleep in SQLite's busy handler.
    /// `BEGIN IMMEDIATE` and the busy timeout still cover another process on the same file.
    pub(crate) write_lock: Arc<tokio::sync::Mutex<crate::db::summary_cache::SummaryCache>>,
}

/// Opens (creating if missing) and migrates the SQLite database at `url`, and starts its
/// group-commit writer on the current Tokio runtime.
///
/// WAL lets pages read while runs are written; `synchronous = FULL` makes every commit reach
/// the disk before it returns, so a 2xx answer to a POST means the run survives a power cut.
pub async fn open(url: &str) -> anyhow::Result<SqliteStore> {
    open_with(url, Checkpoints::default()).await
}

/// [`open`], choosing who checkpoints the WAL (see [`crate::db::checkpoint`]).
pub async fn open_with(url: &str, checkpoints: Checkpoints) -> anyhow::Result<SqliteStore> {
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
        );
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .acquire_timeout(Duration::from_secs(10))
        .connect_with(options)
        .await
        .with_context(|| format!("cannot open database {url}"))?;
    MIGRATOR
        .run(&pool)
        .await
        .with_context(|| format!("cannot migrate database {url}"))?;
    let write_lock = Arc::new(tokio::sync::Mutex::new(
        crate::db::summary_cache::SummaryCache::new(),
    ));
    let checkpointer = Checkpointer::start(pool.clone(), checkpoints);
    let commits =
        crate::db::ingest::CommitQueue::start(pool.clone(), write_lock.clone(), checkpointer);
    let store = SqliteStore {
        pool,
        commits,
        write_lock,
    };
    crate::db::regroup::run_pending(&crate::db::Store::Sqlite(store.clone()))
        .await
        .with_context(|| format!("cannot finish migrating database {url}"))?;
    Ok(store)
}
