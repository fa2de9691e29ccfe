//! Tokens and moderation: submit tokens gate POST, the admin token deletes runs, and after a
//! deletion every aggregate, list and page is what a server that never saw the run shows.

mod api_support;
mod engines;

use api_support::*;
use axum::body::Body;
use axum::http::{header, Method, Request, StatusCode};
use glperf_server::auth::Tokens;
use glperf_server::db::ingest::rebuild_summaries;
use glperf_server::db::Store;
use glperf_server::Options;
use glperf_shared::Run;

const SUBMIT: &str = "submit-token-0123456789";
const ADMIN: &str = "admin-token-9876543210";

fn options() -> Options {
    Options {
        tokens: Tokens {
            submit: vec![SUBMIT.parse().expect("token")],
            admin: Some(ADMIN.parse().expect("token")),
        },
        ..Options::default()
    }
}

async fn post_as(app: &axum::Router, run: &Run, token: Option<&str>) -> Reply {
    let mut request = Request::builder()
        .method(Method::POST)
        .uri("/api/v1/runs")
        .header(header::CONTENT_TYPE, "application/json");
    if let Some(t) = token {
        request = request.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    let body = serde_json::to_vec(run).expect("serialises");
    send(app, request.body(Body::from(body)).expect("request")).await
}

async fn delete_as(app: &axum::Router, id: &str, token: Option<&str>) -> Reply {
    let mut request = Request::builder()
        .method(Method::DELETE)
        .uri(format!("/api/v1/runs/{id}"));
    if let Some(t) = token {
        request = request.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    send(app, request.body(Body::empty()).expect("request")).await
}

both_engines!(submit_tokens_gate_posts);
async fn submit_tokens_gate_posts(db: Store) {
    let app = router_with(&db, &options());
    let run = sample_run();
    let r = post_as(&app, &run, None).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
    assert_eq!(r.json["error"]["code"], "unauthorized");
    let r = post_as(&app, &run, Some("not-a-token-of-this-server")).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
    assert_eq!(counts(&db).await, [0, 0, 0, 0, 0], "nothing stored");
    let r = post_as(&app, &run, Some(SUBMIT)).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    // The admin token may submit too.
    let other = run_fps(LLVMPIPE, SUITE_A, [1.0, 2.0, 3.0, 4.0, 5.0]);
    let r = post_as(&app, &other, Some(ADMIN)).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    // Reading needs no token.
    assert_eq!(get(&app, "/api/v1/runs").await.status, StatusCode::OK);
}

/// What a client can see of the server's aggregates and lists.
async fn visible(app: &axum::Router, slugs: &[&str]) -> Vec<String> {
    // The GPU list without the time the first run arrived, which differs between two servers.
    let mut gpus = get(app, "/api/v1/gpus").await.json;
    for gpu in gpus["gpus"].as_array_mut().expect("gpus") {
        gpu.as_object_mut().expect("gpu").remove("first_seen");
    }
    let mut seen = vec![
        gpus.to_string(),
        get(app, "/api/v1/scenes/1/results").await.text,
    ];
    for slug in slugs {
        let r = get(app, &format!("/api/v1/gpus/{slug}/scenes")).await;
        seen.push(format!("{} {}", r.status, r.text));
    }
    // The run list without its times of arrival, which differ between two servers.
    let mut list = get(app, "/api/v1/runs").await.json;
    for run in list["runs"].as_array_mut().expect("runs") {
        run.as_object_mut().expect("run").remove("received_at");
    }
    seen.push(list.to_string());
    seen
}

both_engines!(deleting_a_run_leaves_what_a_server_without_it_shows);
async fn deleting_a_run_leaves_what_a_server_without_it_shows(db: Store) {
    let app = router_with(&db, &options());
    let runs: Vec<Run> = vec![
        run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]),
        // The best run of its GPU in every scene: deleting it moves best, median and quartiles.
        run_fps(GTX480, SUITE_A, [99.0, 9000.0, 5000.0, 4000.0, 900.0]),
        run_fps(GTX480, SUITE_A, [24.0, 2700.0, 1850.0, 1750.0, 270.0]),
        // The only run of its GPU and of its suite.
        run_fps(LLVMPIPE, SUITE_B, [0.5, 30.0, 20.0, 19.0, 2.0]),
    ];
    for run in &runs {
        let r = post_as(&app, run, Some(SUBMIT)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
    let slug = |run: &Run| glperf_server::db::gpu_identity(&run.machine).slug;
    let (gtx, llvm) = (slug(&runs[0]), slug(&runs[3]));
    let victim = runs[1].id.to_string();

    // Who may delete.
    let r = delete_as(&app, &victim, None).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
    let r = delete_as(&app, &victim, Some("some-other-token-1234")).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
    let r = delete_as(&app, &victim, Some(SUBMIT)).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.text);
    assert_eq!(r.json["error"]["code"], "forbidden");
    assert_eq!(counts(&db).await[0], 4, "refused deletes change nothing");

    let r = delete_as(&app, &victim, Some(ADMIN)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.json["gpu"], gtx.as_str());
    assert_eq!(r.json["groups_recomputed"], 5);
    let r = delete_as(&app, &victim, Some(ADMIN)).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.text);
    assert_eq!(
        get(&app, &format!("/api/v1/runs/{victim}")).await.status,
        StatusCode::NOT_FOUND
    );
    assert!(
        !get(&app, &format!("/gpus/{gtx}"))
            .await
            .text
            .contains(&victim),
        "the GPU page no longer links the run"
    );

    // The only run of a GPU and a suite: both disappear.
    let lonely = runs[3].id.to_string();
    let r = delete_as(&app, &lonely, Some(ADMIN)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(
        get(&app, &format!("/gpus/{llvm}")).await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(counts(&db).await, [2, 10, 5, 1, 1]);

    // The same as a server that only ever got the other runs, on the same engine.
    let fresh = match db.engine() {
        glperf_server::db::Engine::Sqlite => engines::sqlite().await,
        glperf_server::db::Engine::Postgres => engines::postgres().await.expect("PostgreSQL"),
    };
    let fresh_app = router_with(&fresh.store, &options());
    for run in [&runs[0], &runs[2]] {
        let r = post_as(&fresh_app, run, Some(SUBMIT)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
    // The fresh server's derived figures follow its runs in the background; bring them up to
    // date before comparing (the delete above refreshed the other server's before answering).
    fresh.store.refresh_derived().await.expect("refresh");
    assert_eq!(
        visible(&app, &[&gtx, &llvm]).await,
        visible(&fresh_app, &[&gtx, &llvm]).await
    );
    assert_eq!(counts(&fresh.store).await, counts(&db).await);
    fresh.finish().await;

    // And what ingest and delete maintained equals a rebuild from scratch.
    let before = visible(&app, &[&gtx]).await;
    rebuild_summaries(&db).await.expect("rebuild");
    assert_eq!(visible(&app, &[&gtx]).await, before);

    // A deleted run can be submitted again (it is new to the server).
    let r = post_as(&app, &runs[1], Some(SUBMIT)).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
}

both_engines!(without_an_admin_token_nobody_deletes);
async fn without_an_admin_token_nobody_deletes(db: Store) {
    let app = router(&db);
    let run = sample_run();
    assert_eq!(post_run(&app, &run).await.status, StatusCode::CREATED);
    let r = delete_as(&app, &run.id.to_string(), Some(ADMIN)).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.text);
    // No credentials: 401 (authenticate), as on a server with an admin token.
    let r = delete_as(&app, &run.id.to_string(), None).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
    assert_eq!(r.json["error"]["code"], "unauthorized");
    assert_eq!(counts(&db).await[0], 1);
}
