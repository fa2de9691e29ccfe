//! Runs survive a restart: serve on a database file, submit, shut down gracefully, open the same
//! file again in a new server, and everything is there.

mod api_support;

use api_support::*;
use glperf_server::open_database;
use glperf_shared::Run;

#[tokio::test]
async fn runs_survive_a_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("nested").join("glperf.db");
    std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
    assert!(!path.exists());
    let url = format!("sqlite://{}", path.display());
    let client = reqwest::Client::new();

    let runs: Vec<Run> = vec![
        run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]),
        run_fps(GTX480, SUITE_A, [24.0, 2700.0, 1850.0, 1750.0, 270.0]),
        run_fps(LLVMPIPE, SUITE_A, [0.5, 30.0, 20.0, 19.0, 2.0]),
    ];

    let db = open_database(&url).await.expect("open database");
    let server = TcpServer::start(&db).await;
    assert!(path.exists(), "the database file is created");
    for run in &runs {
        assert_eq!(server.post_run(&client, run).await.status(), 201);
    }
    let before = server.get_json(&client, "/api/v1/gpus").await;
    server.stop().await;
    db.close().await;

    // A new server on the same file.
    let db = open_database(&url).await.expect("open database");
    let server = TcpServer::start(&db).await;
    let list = server.get_json(&client, "/api/v1/runs").await;
    let ids: Vec<&str> = list["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| r["id"].as_str().expect("id"))
        .collect();
    let expected: Vec<String> = runs.iter().rev().map(|r| r.id.to_string()).collect();
    assert_eq!(ids, expected);
    for run in &runs {
        let detail = server
            .get_json(&client, &format!("/api/v1/runs/{}", run.id))
            .await;
        let back: Run = serde_json::from_value(detail["run"].clone()).expect("run");
        assert_eq!(&back, run);
        // A retry after the restart is still recognised.
        assert_eq!(server.post_run(&client, run).await.status(), 200);
    }
    let after = server.get_json(&client, "/api/v1/gpus").await;
    assert_eq!(after, before, "summaries are unchanged by the restart");
    assert_eq!(counts(&db).await, [3, 15, 10, 2, 1]);
    server.stop().await;
    db.close().await;
}
