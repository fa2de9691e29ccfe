//! PostgreSQL, for a site that several server processes share. Writers of different processes
//! are kept apart by the database's own locks (row locks of the upserts, advisory transaction
//! locks per summary group; see [`crate::db::ingest`]), never by anything in one process.

use anyhow::Context;
use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// Schema migrations of PostgreSQL databases, applied at start-up (sqlx serialises concurrent
/// migrators with an advisory lock, so several servers may start at once).
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

/// How long a request waits for a connection before it is answered 503: when the database is
/// down, a client learns it in seconds instead of hanging.
pub const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(3);

/// A PostgreSQL database: its pool, this process's group-commit writer and the task that
/// keeps its derived figures fresh.
#[derive(Clone)]
pub struct PostgresStore {
    pub(crate) pool: sqlx::PgPool,
    /// Connections opened on the background lane ([`crate::lane`]) for this process's group
    /// commit and the derived figures' refresh: their socket events are handled on the lane,
    /// the readers' on the request threads.
    pub(crate) lane_pool: sqlx::PgPool,
    /// Submitted runs wait here for the next group commit; `None` when each run is stored in
    /// a transaction of its own ([`Ingest::PerRun`]).
    pub(crate) commits: Option<crate::db::ingest::CommitQueue>,
    /// The summary groups the writer holds; a delete or rebuild clears it (holding it).
    pub(crate) cache: Arc<tokio::sync::Mutex<crate::db::summary_cache::SummaryCache>>,
    pub(crate) refresher: crate::db::refresher::Refresher,
}

/// How submitted runs are written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Ingest {
    /// Concurrent submissions share transactions of multi-row statements (the server's way).
    #[default]
    GroupCommit,
    /// Each run in a transaction of its own, about 80 statements: what the group commit
    /// replaced, kept as its fallback and for the ingest bench's comparison.
    PerRun,
}

/// Limits every session of the server's pool gets from PostgreSQL itself (`SET` at connect,
/// as startup options). A request that timed out on our side leaves its statement running in
/// its backend otherwise, holding a connection and its locks; a stalled database (a lock held
/// by another session, a backend that stopped answering) must be answered 503 like one that is
/// down, not hang the request until the client gives up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionTimeouts {
    /// `statement_timeout`: one statement, any statement.
    pub statement: Duration,
    /// `lock_timeout`: one wait for a lock (row, table or advisory).
    pub lock: Duration,
    /// `idle_in_transaction_session_timeout`: a session idle inside an open transaction is
    /// ended (a task that stopped between statements must not keep its locks).
    pub idle_in_transaction: Duration,
}

impl Default for SessionTimeouts {
    /// Below the 30 s request timeout, so the database gives up before the client does; the
    /// lock wait well below, since a group commit holds its locks for milliseconds.
    fn default() -> Self {
        SessionTimeouts {
            statement: Duration::from_secs(20),
            lock: Duration::from_secs(5),
            idle_in_transaction: Duration::from_secs(30),
        }
    }
}

impl SessionTimeouts {
    /// The settings as `(name, value)` startup options, in milliseconds.
    fn settings(&self) -> [(&'static str, String); 3] {
        let ms = |d: Duration| format!("{}", d.as_millis().max(1));
        [
            ("statement_timeout", ms(self.statement)),
            ("lock_timeout", ms(self.lock)),
            (
                "idle_in_transaction_session_timeout",
                ms(self.idle_in_transaction),
            ),
        ]
    }
}

/// Connects to and migrates the PostgreSQL database at `url`.
pub async fn open(url: &str) -> anyhow::Result<crate::db::Store> {
    open_with_timeouts(url, SessionTimeouts::default()).await
}

/// [`open`] with the session timeouts given.
pub async fn open_with_timeouts(
    url: &str,
    timeouts: SessionTimeouts,
) -> anyhow::Result<crate::db::Store> {
    let options = PgConnectOptions::from_str(url)
        .with_context(|| format!("bad database URL {}", redact(url)))?;
    open_configured(options, url, Ingest::default(), timeouts).await
}

/// [`open`] with options already parsed (tests put each test in its own schema this way).
pub async fn open_with(options: PgConnectOptions, what: &str) -> anyhow::Result<crate::db::Store> {
    open_with_ingest(options, what, Ingest::default()).await
}

/// [`open_with`], choosing how runs are written.
pub async fn open_with_ingest(
    options: PgConnectOptions,
    what: &str,
    ingest: Ingest,
) -> anyhow::Result<crate::db::Store> {
    open_configured(options, what, ingest, SessionTimeouts::default()).await
}

/// [`open_with_ingest`], with the session timeouts given.
///
/// The migrations (and the one-off data migrations after them) run on connections of their
/// own without the timeouts: an index built over a large table may take minutes, and the
/// migrator waits on its advisory lock while another server migrates.
pub async fn open_configured(
    options: PgConnectOptions,
    what: &str,
    ingest: Ingest,
    timeouts: SessionTimeouts,
) -> anyhow::Result<crate::db::Store> {
    let connect = |options: PgConnectOptions, connections: u32| {
        let what = redact(what);
        async move {
            PgPoolOptions::new()
                .max_connections(connections)
                .acquire_timeout(ACQUIRE_TIMEOUT)
                .connect_with(options)
                .await
                .with_context(|| format!("cannot connect to database {what}"))
        }
    };
    let maintenance = connect(options.clone(), 2).await?;
    MIGRATOR
        .run(&maintenance)
        .await
        .with_context(|| format!("cannot migrate database {}", redact(what)))?;
    let migrating = crate::db::Store::Postgres(PostgresStore {
        pool: maintenance.clone(),
        lane_pool: maintenance.clone(),
        commits: None,
        cache: Arc::new(tokio::sync::Mutex::new(
            crate::db::summary_cache::SummaryCache::new(),
        )),
        refresher: crate::db::refresher::Refresher::default(),
    });
    crate::db::regroup::run_pending(&migrating)
        .await
        .with_context(|| format!("cannot finish migrating database {}", redact(what)))?;
    maintenance.close().await;

    let options = options.options(timeouts.settings());
    let pool = connect(options.clone(), 16).await?;
    // One for the group commit, one for the refresh.
    let lane_pool = crate::lane::run(connect(options, 2)).await?;
    let refresher = crate::db::refresher::Refresher::default();
    let cache = Arc::new(tokio::sync::Mutex::new(
        crate::db::summary_cache::SummaryCache::new(),
    ));
    let commits = (ingest == Ingest::GroupCommit).then(|| {
        crate::db::ingest::CommitQueue::start_postgres(
            lane_pool.clone(),
            cache.clone(),
            refresher.clone(),
        )
    });
    let postgres = PostgresStore {
        pool,
        lane_pool,
        commits,
        cache,
        refresher,
    };
    let store = crate::db::Store::Postgres(postgres.clone());
    // The refresher reads and writes through the lane's connections.
    let background = crate::db::Store::Postgres(PostgresStore {
        pool: postgres.lane_pool.clone(),
        ..postgres
    });
    store.refresher().start(background);
    Ok(store)
}

/// A database URL without its password, for logs and errors: neither a `password=` query
/// parameter nor the one in the user information (`user:PASSWORD@`). Where the URL is
/// ambiguous (an `@` or `?` inside a password) more is hidden, never less.
pub fn redact(url: &str) -> String {
    // Every `password=` value, up to the next `&` (ASCII lower-casing keeps byte offsets).
    let lower = url.to_ascii_lowercase();
    let mut out = String::with_capacity(url.len());
    let mut copied = 0;
    let mut from = 0;
    while let Some(found) = lower[from..].find("password=") {
        let value = from + found + "password=".len();
        let end = url[value..].find('&').map_or(url.len(), |i| value + i);
        out.push_str(&url[copied..value]);
        out.push_str("***");
        copied = end;
        from = end;
    }
    out.push_str(&url[copied..]);
    // Then the user information's password: everything between its first `:` and the last `@`.
    match (out.find("://"), out.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let userinfo = &out[scheme + 3..at];
            match userinfo.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &out[..scheme + 3], &out[at..]),
                None => out,
            }
        }
        _ => out,
    }
}

#[cfg(test)]
mod tests {
    use super::redact;

    #[test]
    fn passwords_are_never_shown() {
        assert_eq!(
            redact("postgres://glperf:s3cret@db:5432/glperf"),
            "postgres://glperf:***@db:5432/glperf"
        );
        assert_eq!(
            redact("postgres://glperf@db/glperf"),
            "postgres://glperf@db/glperf"
        );
        assert_eq!(redact("sqlite://glperf.db"), "sqlite://glperf.db");
    }

    #[test]
    fn password_query_parameters_are_hidden_too() {
        assert_eq!(
            redact("postgres://glperf@db/glperf?password=s3cret&sslmode=require"),
            "postgres://glperf@db/glperf?password=***&sslmode=require"
        );
        assert_eq!(
            redact("postgres:///glperf?host=/run/pg&PASSWORD=s3cret"),
            "postgres:///glperf?host=/run/pg&PASSWORD=***"
        );
        assert_eq!(
            redact("postgres://glperf:one@db/glperf?password=two"),
            "postgres://glperf:***@db/glperf?password=***"
        );
        // A password with `?` or `@` in it: never shown in part.
        for url in [
            "postgres://glperf:pa?ss@db/glperf",
            "postgres://glperf:p@ss@db:99999/glperf",
            "postgres://glperf@db/glperf?password=a@b?c",
        ] {
            let shown = redact(url);
            assert!(!shown.contains("ss@") && !shown.contains("a@b"), "{shown}");
        }
        assert_eq!(
            redact("postgres://db/glperf?sslmode=require"),
            "postgres://db/glperf?sslmode=require"
        );
    }
}
