//! The process-wide SQLite settings of `glperf_server::db::sqlite_library`: made by the first
//! store opened, before any connection exists. One test in its own binary (its own process), so
//! that nothing else opens SQLite first.

mod api_support;

use api_support::*;
use glperf_server::db::ingest::insert_run;
use glperf_server::db::sqlite;
use glperf_server::db::sqlite_library::{self, Configured};

#[tokio::test]
async fn the_first_store_turns_sqlites_memory_statistics_off() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("glperf.db");
    let db = sqlite::open(&format!("sqlite://{}", path.display()))
        .await
        .expect("open");
    insert_run(
        &db,
        &run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]),
    )
    .await
    .expect("insert");
    let runs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM runs")
        .fetch_one(db.as_sqlite().expect("SQLite"))
        .await
        .expect("count");
    assert_eq!(runs, 1);
    // Connections are open and have allocated: with the statistics on, SQLite counts bytes.
    assert!(
        !sqlite_library::memory_statistics_on(),
        "SQLite still counts its allocations behind its global mutex"
    );
    // A second call changes nothing and says what the first found.
    assert_eq!(sqlite_library::configure(), Configured::Done);
}
