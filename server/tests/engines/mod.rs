//! Every server test runs once per engine: [`both_engines!`] turns `async fn name(db: Store)`
//! into the tests `name::sqlite` and `name::postgres`.
//!
//! SQLite tests get a fresh file in a temporary directory. PostgreSQL tests connect to the
//! server named by `GLPERF_TEST_POSTGRES` (e.g. `postgres://postgres@127.0.0.1:5432/postgres`;
//! `.ci/run` starts a throw-away cluster and sets it) and each get a schema of their own, so
//! they run in parallel; the schema is dropped when the test passes. Without the variable the
//! PostgreSQL half fails when `CI` is set (CI must never skip it silently) and is skipped with a
//! notice on stderr otherwise (a developer machine without PostgreSQL).
#![allow(dead_code)]

use glperf_server::db::{postgres, Store};
use sqlx::postgres::PgConnectOptions;
use std::str::FromStr;

/// The variable naming the PostgreSQL server tests use.
pub const POSTGRES_VAR: &str = "GLPERF_TEST_POSTGRES";

/// A test database and what to clean up after it.
pub struct TestDb {
    pub store: Store,
    /// Where the SQLite file lives (removed on drop).
    dir: Option<tempfile::TempDir>,
    /// The PostgreSQL schema and a pool outside it to drop it with.
    schema: Option<(String, sqlx::PgPool)>,
}

impl TestDb {
    /// A database URL other processes can open this test database with: on PostgreSQL the
    /// server's URL with the test schema as search path.
    pub fn url(&self) -> String {
        match (&self.schema, &self.dir) {
            (Some((schema, _)), _) => {
                let url = postgres_url().expect("PostgreSQL URL");
                let sep = if url.contains('?') { '&' } else { '?' };
                format!("{url}{sep}options[search_path]={schema}")
            }
            (None, Some(dir)) => format!("sqlite://{}", dir.path().join("test.db").display()),
            (None, None) => unreachable!("a test database is SQLite or PostgreSQL"),
        }
    }

    /// Closes the store and drops what the test created.
    pub async fn finish(self) {
        self.store.close().await;
        if let Some((schema, admin)) = self.schema {
            sqlx::query(&format!("DROP SCHEMA \"{schema}\" CASCADE"))
                .execute(&admin)
                .await
                .expect("drop test schema");
            admin.close().await;
        }
        drop(self.dir);
    }
}

pub async fn sqlite() -> TestDb {
    let dir = tempfile::tempdir().expect("tempdir");
    let url = format!("sqlite://{}", dir.path().join("test.db").display());
    let store = glperf_server::open_database(&url)
        .await
        .expect("open SQLite");
    TestDb {
        store,
        dir: Some(dir),
        schema: None,
    }
}

/// The PostgreSQL URL tests use, or `None` (with a notice) where they may be skipped.
pub fn postgres_url() -> Option<String> {
    match std::env::var(POSTGRES_VAR) {
        Ok(url) if !url.is_empty() => Some(url),
        _ if std::env::var_os("CI").is_some() => {
            panic!("{POSTGRES_VAR} is not set: CI must run the PostgreSQL tests (see .ci/run)")
        }
        _ => {
            eprintln!(
                "notice: {POSTGRES_VAR} is not set; skipping the PostgreSQL half of this test"
            );
            None
        }
    }
}

/// A fresh schema on the test server, migrated; `None` where PostgreSQL tests are skipped.
pub async fn postgres() -> Option<TestDb> {
    let url = postgres_url()?;
    let schema = format!("test_{}", uuid::Uuid::new_v4().simple());
    let admin = sqlx::postgres::PgPoolOptions::new()
        .max_connections(1)
        .connect(&url)
        .await
        .unwrap_or_else(|e| panic!("cannot connect to {POSTGRES_VAR}: {e}"));
    sqlx::query(&format!("CREATE SCHEMA \"{schema}\""))
        .execute(&admin)
        .await
        .expect("create test schema");
    let options = PgConnectOptions::from_str(&url)
        .expect("URL")
        .options([("search_path", schema.as_str())]);
    let store = postgres::open_with(options, &url)
        .await
        .expect("open PostgreSQL");
    Some(TestDb {
        store,
        dir: None,
        schema: Some((schema, admin)),
    })
}

/// `both_engines!(a, b, ...)`: for each `async fn a(db: Store)`, the tests `a::sqlite` and
/// `a::postgres`.
#[macro_export]
macro_rules! both_engines {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                let db = $crate::engines::sqlite().await;
                super::$name(db.store.clone()).await;
                db.finish().await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                let Some(db) = $crate::engines::postgres().await else {
                    return;
                };
                super::$name(db.store.clone()).await;
                db.finish().await;
            }
        }
    )*};
}
