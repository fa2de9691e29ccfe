//! `glperf_server::db::sqlite_library` when SQLite was initialized before the first store
//! opened (a connection of sqlx's own first): the settings are refused, the store says so and
//! works all the same. One test in its own binary (its own process), so that the order holds.

mod api_support;

use api_support::{capture_logs, logged};
use glperf_server::db::sqlite;
use glperf_server::db::sqlite_library::{self, Configured};
use sqlx::ConnectOptions;

#[tokio::test]
async fn a_store_opened_after_sqlite_started_keeps_the_statistics_and_works() {
    let (_guard, logs) = capture_logs();
    let mut early = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(":memory:")
        .connect()
        .await
        .expect("an early connection");
    let one: i64 = sqlx::query_scalar("SELECT 1")
        .fetch_one(&mut early)
        .await
        .expect("select");
    assert_eq!(one, 1);
    // SQLite's defaults: the statistics count the early connection's memory.
    assert!(sqlite_library::memory_statistics_on());
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("glperf.db");
    let db = sqlite::open(&format!("sqlite://{}", path.display()))
        .await
        .expect("open");
    assert_eq!(sqlite_library::configure(), Configured::TooLate);
    let log = logged(&logs);
    assert!(
        log.contains("WARN") && log.contains("memory statistics stay on"),
        "{log}"
    );
    assert!(sqlite_library::memory_statistics_on());
    let runs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM runs")
        .fetch_one(db.as_sqlite().expect("SQLite"))
        .await
        .expect("count");
    assert_eq!(runs, 0);
}
