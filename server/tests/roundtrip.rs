//! A real server on `127.0.0.1:0` ([`TcpServer`]), driven over TCP with reqwest.

mod api_support;
mod engines;

use api_support::*;
use glperf_server::db::Store;
use glperf_shared::{Run, PROTOCOL_HEADER, PROTOCOL_VERSION};
use serde_json::Value;

both_engines!(submit_and_read_back_over_http);
async fn submit_and_read_back_over_http(pool: Store) {
    let server = TcpServer::start(&pool).await;
    let base = &server.base;

    let client = reqwest::Client::new();
    let run = sample_run();
    let r = server.post_run(&client, &run).await;
    assert_eq!(r.status(), 201);
    assert_eq!(
        r.headers()[PROTOCOL_HEADER],
        PROTOCOL_VERSION.to_string().as_str()
    );
    let created: Value = r.json().await.expect("json");
    assert_eq!(created["created"], true);
    assert_eq!(created["url"], format!("/runs/{}", run.id));

    // A retry over the wire is idempotent.
    assert_eq!(server.post_run(&client, &run).await.status(), 200);

    let r = client
        .get(format!("{base}/api/v1/runs/{}", run.id))
        .send()
        .await
        .expect("GET");
    assert_eq!(r.status(), 200);
    let detail: Value = r.json().await.expect("json");
    let back: Run = serde_json::from_value(detail["run"].clone()).expect("a run");
    assert_eq!(back, run, "what comes back is exactly what was sent");

    let list = server.get_json(&client, "/api/v1/runs").await;
    assert_eq!(list["runs"].as_array().expect("runs").len(), 1);

    let health = client
        .get(format!("{base}/healthz"))
        .send()
        .await
        .expect("GET");
    assert_eq!(health.status(), 200);

    // Malformed JSON over a real socket: 400 with a JSON body, and the server keeps serving.
    let r = client
        .post(format!("{base}/api/v1/runs"))
        .header("content-type", "application/json")
        .body("{\"id\": ")
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status(), 400);
    let body: Value = r.json().await.expect("json error body");
    assert_eq!(body["error"]["code"], "malformed_json");
    assert_eq!(counts(&pool).await[0], 1);

    server.stop().await;
}
