//! `glperf_server::db::sqlite_library` when SQLite was initialized before the first store
//! opened (a connection of sqlx's own first): the settings are refused, the store says so and
//! works all the same. One test in its own binary (its own process), so that the order holds.

use glperf_server::db::sqlite;
use glperf_server::db::sqlite_library::{self, Configured};
use sqlx::ConnectOptions;
use std::sync::{Arc, Mutex};

/// What the store logs, kept for the test to read.
#[derive(Clone, Default)]
struct Logged(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Logged {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("log").extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[tokio::test]
async fn a_store_opened_after_sqlite_started_keeps_the_statistics_and_works() {
    let logged = Logged::default();
    let writer = logged.clone();
    tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .init();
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
    let log = String::from_utf8(logged.0.lock().expect("log").clone()).expect("UTF-8");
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
