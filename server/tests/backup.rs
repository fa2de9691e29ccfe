//! `glperf-server backup FILE`: a copy of a live SQLite database that opens as a glperf
//! database with everything in it; never over an existing file; refused on PostgreSQL.

mod api_support;
mod engines;

use api_support::*;
use glperf_server::db::backup::backup;
use glperf_server::db::ingest::insert_run;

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
    backup(&db.store, &file).await.expect("backup");
    writer.await.expect("writer");
    let copy = glperf_server::open_database(&format!("sqlite://{}", file.display()))
        .await
        .expect("the copy opens as a glperf database");
    let [runs, scenes, summaries, gpus, suites] = counts(&copy).await;
    assert!((3..=23).contains(&runs), "{runs}");
    assert_eq!(scenes, runs * 5, "whole runs only");
    assert!(summaries >= 5 && gpus >= 1 && suites == 1);
    let err = backup(&db.store, &file).await.expect_err("exists");
    assert!(err.to_string().contains("exists"), "{err}");
    copy.close().await;
    db.finish().await;

    if let Some(pg) = engines::postgres().await {
        let err = backup(&pg.store, &dir.path().join("pg.db"))
            .await
            .expect_err("PostgreSQL");
        assert!(err.to_string().contains("pg_dump"), "{err}");
        pg.finish().await;
    }
}
