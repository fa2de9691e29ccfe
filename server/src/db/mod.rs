//! Database access: ingest of runs ([`ingest`]), the read queries behind the API ([`api`]) and
//! behind the pages ([`pages`]), all through one [`Store`] whatever the engine.
//!
//! Two engines: SQLite, embedded, the default ([`sqlite`]), and PostgreSQL for sites that
//! several server processes share ([`postgres`]). Each has its own pool type, migrations
//! (`migrations/sqlite`, `migrations/postgres`) and, where their SQL differs, its own statement;
//! most statements are written once in the dialect both accept (`$1` placeholders, standard
//! functions) and run by [`with_pool!`] on whichever pool the store holds.
//!
//! Per-driver figures, changes between driver versions and error-bar audits ([`derived`]) are
//! computed from a GPU's stored runs, never by ingest: on read for one GPU, and into cache
//! tables refreshed per GPU for the pages across GPUs.

pub mod api;
pub mod backup;
pub mod checkpoint;
pub mod derived;
pub mod facts;
pub mod frames;
pub mod ingest;
pub mod moderation;
pub mod pages;
pub mod postgres;
mod refresher;
pub mod regroup;
pub mod sqlite;
pub mod sqlite_library;
pub mod summary_cache;
pub mod summary_row;
mod tx;

use glperf_shared::Machine;

pub use glperf_shared::gpu::GpuIdentity;

/// Canonical GPU identity of a run's machine: the grouping key of runs and summaries (a
/// software renderer's includes the CPU, see [`glperf_shared::gpu::identify_machine`]). The raw
/// GL strings are stored with each run as well.
pub fn gpu_identity(machine: &Machine) -> GpuIdentity {
    glperf_shared::gpu::identify_machine(machine)
}

/// Which database engine a [`Store`] talks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

impl Engine {
    /// The engine a database URL names: `postgres://` or `postgresql://` is PostgreSQL,
    /// anything else (`sqlite://FILE`, `sqlite::memory:`) SQLite.
    pub fn of_url(url: &str) -> Engine {
        if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Engine::Postgres
        } else {
            Engine::Sqlite
        }
    }
}

/// The database the server stores runs in: a connection pool of one engine, plus what that
/// engine needs beside it (SQLite's group-commit writer). Cheap to clone.
#[derive(Clone)]
pub enum Store {
    Sqlite(sqlite::SqliteStore),
    Postgres(postgres::PostgresStore),
}

/// A borrowed pool of either engine: what [`with_pool!`] and [`with_writer!`] match on. The
/// pools themselves are private to `db/`; this view is how code written once for both engines
/// (and the test crates' checks) reaches them.
pub enum PoolRef<'a> {
    Sqlite(&'a sqlx::SqlitePool),
    Postgres(&'a sqlx::PgPool),
}

/// Runs the same sqlx code on whichever pool `store` holds, binding the pool (a `&Pool<DB>`) to
/// `$pool`. For reads both engines accept as written; where they differ, match on the store
/// instead. On SQLite this is the readers' pool, which is opened read-only: a write here fails.
#[macro_export]
macro_rules! with_pool {
    ($store:expr, $pool:ident => $body:expr) => {
        match $crate::db::Store::readers(&$store) {
            $crate::db::PoolRef::Sqlite($pool) => $body,
            $crate::db::PoolRef::Postgres($pool) => $body,
        }
    };
}

/// [`with_pool!`] for writes: on SQLite the writer's own connection (hold
/// `SqliteStore::write_lock` around it), on PostgreSQL the one pool.
#[macro_export]
macro_rules! with_writer {
    ($store:expr, $pool:ident => $body:expr) => {
        match $crate::db::Store::writers(&$store) {
            $crate::db::PoolRef::Sqlite($pool) => $body,
            $crate::db::PoolRef::Postgres($pool) => $body,
        }
    };
}

impl Store {
    /// The pool reads go to: SQLite's readers (read-only), PostgreSQL's pool.
    pub fn readers(&self) -> PoolRef<'_> {
        match self {
            Store::Sqlite(s) => PoolRef::Sqlite(&s.pool),
            Store::Postgres(p) => PoolRef::Postgres(&p.pool),
        }
    }

    /// The pool writes go to: SQLite's writer connection, PostgreSQL's pool.
    pub fn writers(&self) -> PoolRef<'_> {
        match self {
            Store::Sqlite(s) => PoolRef::Sqlite(&s.writer),
            Store::Postgres(p) => PoolRef::Postgres(&p.pool),
        }
    }

    pub fn engine(&self) -> Engine {
        match self {
            Store::Sqlite(_) => Engine::Sqlite,
            Store::Postgres(_) => Engine::Postgres,
        }
    }

    /// Closes the pools: waits for connections in use to come back, then closes them all (on
    /// SQLite the writer's pool last, after a checkpoint that copies the whole WAL into the main
    /// file and truncates it, even when another process keeps the file open).
    pub async fn close(&self) {
        self.refresher().stop().await;
        with_pool!(self, pool => pool.close().await);
        if let Store::Postgres(p) = self {
            p.lane_pool.close().await;
        }
        if let Store::Sqlite(s) = self {
            s.lane_readers.close().await;
            s.checkpoints.close().await;
            if let Err(e) = checkpoint::truncate(&s.writer).await {
                tracing::warn!(error = %e, "final WAL checkpoint failed");
            }
            s.writer.close().await;
        }
    }

    /// The task that keeps the cached per-driver figures fresh ([`refresher`]).
    pub(crate) fn refresher(&self) -> &refresher::Refresher {
        match self {
            Store::Sqlite(s) => &s.refresher,
            Store::Postgres(p) => &p.refresher,
        }
    }

    /// Brings the cached per-driver figures up to date now, instead of waiting for the
    /// background task: for tests and benches that read them right after a write.
    pub async fn refresh_derived(&self) -> sqlx::Result<usize> {
        derived::refresh_stale(self).await
    }

    /// One round trip to the database, for `/healthz`; an error too when this process's
    /// group-commit writer has stopped (submissions would all fail, so the server is not
    /// healthy even though the database answers).
    pub async fn ping(&self) -> sqlx::Result<()> {
        let commits = match self {
            Store::Sqlite(s) => Some(&s.commits),
            Store::Postgres(p) => p.commits.as_ref(),
        };
        if commits.is_some_and(ingest::CommitQueue::is_closed) {
            return Err(sqlx::Error::WorkerCrashed);
        }
        with_pool!(self, pool => sqlx::query_scalar::<_, i32>("SELECT 1").fetch_one(pool).await)
            .map(|_| ())
    }

    /// SQL for "`col` is one of the ids of the JSON array of integers bound at `param`", as
    /// `col {in_ids}`: one bound value however many ids, so the statement text is the same for
    /// every list length.
    pub(crate) fn in_ids(&self, param: &str) -> String {
        match self {
            Store::Sqlite(_) => format!("IN (SELECT value FROM json_each({param}))"),
            Store::Postgres(_) => {
                format!("IN (SELECT jsonb_array_elements_text({param}::jsonb)::bigint)")
            }
        }
    }

    /// The SQLite readers' pool (read-only), when this store is SQLite.
    pub fn as_sqlite(&self) -> Option<&sqlx::SqlitePool> {
        match self {
            Store::Sqlite(s) => Some(&s.pool),
            Store::Postgres(_) => None,
        }
    }

    /// The SQLite writer's connection, when this store is SQLite: for benches and tools that
    /// load rows in bulk while nothing else writes (it bypasses the writer's lock and the
    /// derived figures' refresh; call [`Store::refresh_derived`] after).
    pub fn sqlite_writer(&self) -> Option<&sqlx::SqlitePool> {
        match self {
            Store::Sqlite(s) => Some(&s.writer),
            Store::Postgres(_) => None,
        }
    }

    /// The PostgreSQL pool, when this store is PostgreSQL.
    pub fn as_postgres(&self) -> Option<&sqlx::PgPool> {
        match self {
            Store::Sqlite(_) => None,
            Store::Postgres(p) => Some(&p.pool),
        }
    }
}

/// Opens (creating a missing SQLite file) and migrates the database at `url`: PostgreSQL for
/// `postgres://…`, SQLite otherwise.
pub async fn open_database(url: &str) -> anyhow::Result<Store> {
    open_database_with(url, postgres::SessionTimeouts::default()).await
}

/// [`open_database`], with the session timeouts a PostgreSQL database gets (SQLite has none:
/// its readers never wait for the writer, and its writer waits in one process's queue).
pub async fn open_database_with(
    url: &str,
    pg_timeouts: postgres::SessionTimeouts,
) -> anyhow::Result<Store> {
    match Engine::of_url(url) {
        Engine::Sqlite => sqlite::open(url).await,
        Engine::Postgres => postgres::open_with_timeouts(url, pg_timeouts).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_stopped_writer_fails_the_health_check() {
        let dir = tempfile::tempdir().expect("tempdir");
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        let mut store = open_database(&url).await.expect("open");
        store.ping().await.expect("healthy");
        if let Store::Sqlite(s) = &mut store {
            s.commits = ingest::CommitQueue::stopped();
        }
        assert!(matches!(
            store.ping().await,
            Err(sqlx::Error::WorkerCrashed)
        ));
        store.close().await;
    }
}
