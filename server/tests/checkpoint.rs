//! SQLite's WAL is copied into the database file by a background task after group commits,
//! not inside them (`glperf_server::db::checkpoint`); SQLite's own checkpoint, inside the
//! commit that passes 1,000 pages, is what `Checkpoints::Inline` keeps.

mod api_support;

use api_support::*;
use glperf_server::db::checkpoint::{Checkpoints, SAFETY_NET_PAGES};
use glperf_server::db::ingest::insert_run;
use glperf_server::db::sqlite;
use std::path::Path;
use std::time::{Duration, Instant};

fn size(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

/// Opens a fresh database with `checkpoints`, stores a few runs (far fewer than 1,000 WAL
/// pages) and returns the database file's size before them and, up to `wait` later, after.
async fn main_file_growth(checkpoints: Checkpoints, wait: Duration) -> (u64, u64, i64) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("glperf.db");
    let db = sqlite::open_with(&format!("sqlite://{}", path.display()), checkpoints)
        .await
        .expect("open");
    let autocheckpoint: i64 = sqlx::query_scalar("PRAGMA wal_autocheckpoint")
        .fetch_one(db.as_sqlite().expect("SQLite"))
        .await
        .expect("pragma");
    let before = size(&path);
    for fps in [25.0, 24.0, 26.0, 27.0] {
        insert_run(
            &db,
            &run_fps(GTX480, SUITE_A, [fps, 2800.0, 1900.0, 1800.0, 280.0]),
        )
        .await
        .expect("insert");
    }
    let start = Instant::now();
    while size(&path) <= before && start.elapsed() < wait {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let after = size(&path);
    db.close().await;
    (before, after, autocheckpoint)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commits_are_checkpointed_in_the_background_by_default() {
    let (before, after, autocheckpoint) =
        main_file_growth(Checkpoints::default(), Duration::from_secs(10)).await;
    assert_eq!(autocheckpoint, i64::from(SAFETY_NET_PAGES));
    assert!(
        after > before,
        "the background checkpoint copied the runs into the database file ({before} -> {after} bytes)"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inline_checkpoints_leave_a_small_wal_alone() {
    let (before, after, autocheckpoint) =
        main_file_growth(Checkpoints::Inline, Duration::from_secs(1)).await;
    assert_eq!(autocheckpoint, 1000);
    assert_eq!(
        before, after,
        "SQLite checkpoints by itself only past 1,000 pages"
    );
}

/// The WAL never stays as large as it once grew: every connection has a `journal_size_limit`
/// (SQLite truncates the WAL to it whenever the writer starts it over), and closing the store
/// truncates it to nothing even while another process (here a second pool, as a backup would
/// be) keeps the file open, when SQLite's own delete-on-last-close does not happen.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_wal_is_truncated_at_close_even_with_another_reader_open() {
    use glperf_server::db::checkpoint::WAL_SIZE_LIMIT;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("glperf.db");
    let url = format!("sqlite://{}", path.display());
    let db = sqlite::open_with(&url, Checkpoints::default())
        .await
        .expect("open");
    let limit: i64 = sqlx::query_scalar("PRAGMA journal_size_limit")
        .fetch_one(db.sqlite_writer().expect("SQLite"))
        .await
        .expect("pragma");
    assert_eq!(u64::try_from(limit).expect("positive"), WAL_SIZE_LIMIT);
    for fps in [25.0, 24.0, 26.0, 27.0] {
        insert_run(
            &db,
            &run_fps(GTX480, SUITE_A, [fps, 2800.0, 1900.0, 1800.0, 280.0]),
        )
        .await
        .expect("insert");
    }
    let other = sqlx::sqlite::SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(
            sqlx::sqlite::SqliteConnectOptions::new()
                .filename(&path)
                .read_only(true),
        )
        .await
        .expect("another reader");
    let runs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM runs")
        .fetch_one(&other)
        .await
        .expect("read");
    assert_eq!(runs, 4);
    let wal = dir.path().join("glperf.db-wal");
    assert!(size(&wal) > 0, "the runs went through the WAL");
    db.close().await;
    assert_eq!(size(&wal), 0, "closing truncated the WAL");
    other.close().await;
}
