//! `glperf-server backup FILE`: a copy of a live SQLite database that opens as a glperf
//! database with everything in it; the source is opened read-only and never created (a
//! mistyped path is an error and no file appears anywhere); never over an existing file; no
//! partial file after a failure; refused on PostgreSQL.

mod api_support;
mod engines;

use api_support::*;
use glperf_server::db::backup::backup;
use glperf_server::db::ingest::insert_run;
use std::path::Path;
use std::process::Command;

/// The names in `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backup_of_a_live_database_opens_with_every_run() {
    let db = engines::sqlite().await;
    for fps in [25.0, 24.0, 26.0] {
        insert_run(
            &db.store,
            &run_fps(GTX480, SUITE_A, [fps, 2800.0, 1900.0, 1800.0, 280.0]),
        )
        .await
        .expect("insert");
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("copy.db");
    // Writers carry on while the copy is taken.
    let writer = {
        let store = db.store.clone();
        tokio::spawn(async move {
            for _ in 0..20 {
                insert_run(
                    &store,
                    &run_fps(LLVMPIPE, SUITE_A, [1.0, 2.0, 3.0, 4.0, 5.0]),
                )
                .await
                .expect("insert");
            }
        })
    };
    backup(&db.url(), &file).await.expect("backup");
    writer.await.expect("writer");
    assert_eq!(entries(dir.path()), ["copy.db"], "no temporary file left");
    let copy = glperf_server::open_database(&format!("sqlite://{}", file.display()))
        .await
        .expect("the copy opens as a glperf database");
    let [runs, scenes, summaries, gpus, suites] = counts(&copy).await;
    assert!((3..=23).contains(&runs), "{runs}");
    assert_eq!(scenes, runs * 5, "whole runs only");
    assert!(summaries >= 5 && gpus >= 1 && suites == 1);
    copy.close().await;
    db.finish().await;

    if let Some(pg) = engines::postgres().await {
        let err = backup(&pg.url(), &dir.path().join("pg.db"))
            .await
            .expect_err("PostgreSQL");
        assert!(err.to_string().contains("pg_dump"), "{err}");
        pg.finish().await;
    }
}

#[tokio::test]
async fn a_mistyped_source_is_refused_and_no_file_appears() {
    let source_dir = tempfile::tempdir().expect("tempdir");
    let target_dir = tempfile::tempdir().expect("tempdir");
    let target = target_dir.path().join("copy.db");
    for typo in ["glperf.bd", "no-such-dir/glperf.db"] {
        let source = source_dir.path().join(typo);
        let err = backup(&format!("sqlite://{}", source.display()), &target)
            .await
            .expect_err("no source");
        assert_eq!(
            err.to_string(),
            format!("no database at {}", source.display())
        );
    }
    let err = backup("sqlite::memory:", &target)
        .await
        .expect_err("in memory");
    assert!(err.to_string().contains("no database at"), "{err}");
    assert!(entries(source_dir.path()).is_empty(), "nothing created");
    assert!(entries(target_dir.path()).is_empty(), "nothing written");

    // The command itself: an error naming the path, exit status non-zero, no file anywhere
    // (before, it created and migrated an empty database and backed that up).
    let source = source_dir.path().join("glperf.bd");
    let out = Command::new(env!("CARGO_BIN_EXE_glperf-server"))
        .arg("backup")
        .arg(&target)
        .arg("--database")
        .arg(format!("sqlite://{}", source.display()))
        .env("RUST_LOG", "error")
        .output()
        .expect("run glperf-server backup");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("no database at {}", source.display())),
        "{stderr}"
    );
    assert!(entries(source_dir.path()).is_empty(), "nothing created");
    assert!(entries(target_dir.path()).is_empty(), "nothing written");
}

#[tokio::test]
async fn the_source_is_read_only_and_the_copy_holds_its_runs() {
    let db = engines::sqlite().await;
    let mut ids = Vec::new();
    for fps in [25.0, 24.0] {
        let run = run_fps(GTX480, SUITE_A, [fps, 2800.0, 1900.0, 1800.0, 280.0]);
        ids.push(run.id.to_string());
        insert_run(&db.store, &run).await.expect("insert");
    }
    let url = db.url();
    // Closed: the main file holds everything, and a read-only backup must leave it as it is.
    db.store.close().await;
    let source = url.trim_start_matches("sqlite://").to_owned();
    let before = std::fs::read(&source).expect("source bytes");
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("copy.db");
    backup(&url, &file).await.expect("backup");
    assert_eq!(std::fs::read(&source).expect("source bytes"), before);

    let copy = glperf_server::open_database(&format!("sqlite://{}", file.display()))
        .await
        .expect("the copy opens");
    let [runs, scenes, ..] = counts(&copy).await;
    assert_eq!((runs, scenes), (2, 10));
    let pool = copy.as_sqlite().expect("SQLite");
    let mut stored: Vec<String> = sqlx::query_scalar("SELECT id FROM runs")
        .fetch_all(pool)
        .await
        .expect("ids");
    stored.sort();
    ids.sort();
    assert_eq!(stored, ids);
    copy.close().await;
    db.finish().await;
}

#[tokio::test]
async fn an_existing_target_is_refused_and_left_as_it_was() {
    let db = engines::sqlite().await;
    insert_run(
        &db.store,
        &run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]),
    )
    .await
    .expect("insert");
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("copy.db");
    std::fs::write(&file, b"yesterday's backup").expect("write");
    let err = backup(&db.url(), &file).await.expect_err("exists");
    assert!(err.to_string().contains("exists"), "{err}");
    assert_eq!(std::fs::read(&file).expect("read"), b"yesterday's backup");
    assert_eq!(entries(dir.path()), ["copy.db"], "no temporary file left");

    // A source that is not a glperf database fails after the checks, and leaves nothing.
    let plain = dir.path().join("plain.db");
    let url = format!("sqlite://{}?mode=rwc", plain.display());
    let mut conn = <sqlx::SqliteConnection as sqlx::Connection>::connect(&url)
        .await
        .expect("plain SQLite");
    sqlx::query("CREATE TABLE t (x)")
        .execute(&mut conn)
        .await
        .expect("table");
    sqlx::Connection::close(conn).await.expect("close");
    let err = backup(
        &format!("sqlite://{}", plain.display()),
        &dir.path().join("other.db"),
    )
    .await
    .expect_err("not glperf");
    assert!(err.to_string().contains("not a glperf database"), "{err}");
    assert_eq!(entries(dir.path()), ["copy.db", "plain.db"]);
    db.finish().await;
}
