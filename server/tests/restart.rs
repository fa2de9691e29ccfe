//! Runs survive a restart: serve on a database file, submit, shut down gracefully, open the same
//! file again in a new server, and everything is there.

mod api_support;

use api_support::*;
use glperf_server::{open_database, serve, AppState};
use glperf_shared::Run;
use serde_json::Value;

/// Starts a server on `url`; returns its base URL, the stop trigger and its task.
async fn start(
    url: &str,
) -> (
    String,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<std::io::Result<()>>,
    sqlx::SqlitePool,
) {
    let db = open_database(url).await.expect("open database");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", listener.local_addr().expect("addr"));
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(serve(listener, AppState { db: db.clone() }, async move {
        let _ = stopped.await;
    }));
    (base, stop, task, db)
}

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

    let (base, stop, task, db) = start(&url).await;
    assert!(path.exists(), "the database file is created");
    for run in &runs {
        let r = client
            .post(format!("{base}/api/v1/runs"))
            .json(run)
            .send()
            .await
            .expect("POST");
        assert_eq!(r.status(), 201);
    }
    let before: Value = client
        .get(format!("{base}/api/v1/gpus"))
        .send()
        .await
        .expect("GET")
        .json()
        .await
        .expect("json");
    stop.send(()).expect("running");
    task.await.expect("join").expect("clean shutdown");
    db.close().await;

    // A new server on the same file.
    let (base, stop, task, db) = start(&url).await;
    let list: Value = client
        .get(format!("{base}/api/v1/runs"))
        .send()
        .await
        .expect("GET")
        .json()
        .await
        .expect("json");
    let ids: Vec<&str> = list["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| r["id"].as_str().expect("id"))
        .collect();
    let expected: Vec<String> = runs.iter().rev().map(|r| r.id.to_string()).collect();
    assert_eq!(ids, expected);
    for run in &runs {
        let detail: Value = client
            .get(format!("{base}/api/v1/runs/{}", run.id))
            .send()
            .await
            .expect("GET")
            .json()
            .await
            .expect("json");
        let back: Run = serde_json::from_value(detail["run"].clone()).expect("run");
        assert_eq!(&back, run);
        // A retry after the restart is still recognised.
        let r = client
            .post(format!("{base}/api/v1/runs"))
            .json(run)
            .send()
            .await
            .expect("POST");
        assert_eq!(r.status(), 200);
    }
    let after: Value = client
        .get(format!("{base}/api/v1/gpus"))
        .send()
        .await
        .expect("GET")
        .json()
        .await
        .expect("json");
    assert_eq!(after, before, "summaries are unchanged by the restart");
    assert_eq!(counts(&db).await, [3, 15, 10, 2, 1]);
    stop.send(()).expect("running");
    task.await.expect("join").expect("clean shutdown");
    db.close().await;
}
