//! HTTP tests of the REST API against the real router, a fresh SQLite database per test.
//! Every bad-input case checks the status, the JSON error body and that no table changed.

mod api_support;
mod engines;

use api_support::*;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use glperf_server::db::ingest::{insert_run, Inserted};
use glperf_server::db::{Engine, Store};
use glperf_shared::{PROTOCOL_HEADER, PROTOCOL_VERSION};
use serde_json::{json, Value};
use std::collections::HashSet;

fn assert_error(reply: &Reply, status: StatusCode, code: &str) {
    assert_eq!(reply.status, status, "body: {}", reply.text);
    assert_eq!(reply.json["error"]["code"], code, "body: {}", reply.text);
    assert!(
        reply.json["error"]["message"]
            .as_str()
            .is_some_and(|m| !m.is_empty()),
        "error without a message: {}",
        reply.text
    );
    assert_eq!(
        reply.headers[PROTOCOL_HEADER],
        PROTOCOL_VERSION.to_string().as_str()
    );
}

both_engines!(create_retry_and_conflict);
async fn create_retry_and_conflict(pool: Store) {
    let app = router(&pool);
    let run = sample_run();

    let r = post_run(&app, &run).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    assert_eq!(r.json["id"], run.id.to_string());
    assert_eq!(r.json["url"], format!("/runs/{}", run.id));
    assert_eq!(r.json["created"], true);
    assert_eq!(r.json["gpu"]["name"], "NVIDIA GeForce GTX 480");
    let slug = r.json["gpu"]["slug"].as_str().expect("slug").to_owned();
    assert!(!slug.is_empty() && !slug.contains(' '), "{slug}");
    let after_create = counts(&pool).await;
    assert_eq!(after_create, [1, 5, 5, 1, 1]);

    // The same run again, re-serialised with another key order and whitespace: an idempotent
    // retry, answered 200, nothing duplicated.
    let mut value = serde_json::to_value(&run).expect("json");
    let reordered: serde_json::Map<String, Value> = value
        .as_object_mut()
        .expect("object")
        .clone()
        .into_iter()
        .rev()
        .collect();
    let body = serde_json::to_vec_pretty(&reordered).expect("json");
    let r = post_raw(&app, Some("application/json"), body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.json["created"], false);
    assert_eq!(r.json["gpu"]["slug"], slug);
    assert_eq!(counts(&pool).await, after_create);

    // Same id, different body: 409, nothing changes.
    let mut changed = run.clone();
    changed.scenes[0].fps = 26.0;
    let r = post_run(&app, &changed).await;
    assert_error(&r, StatusCode::CONFLICT, "conflict");
    assert_eq!(counts(&pool).await, after_create);

    // What is stored is the first body.
    let r = get(&app, &format!("/api/v1/runs/{}", run.id)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    let stored: glperf_shared::Run = serde_json::from_value(r.json["run"].clone()).expect("a run");
    assert_eq!(stored, run);
    assert_eq!(r.json["gpu"]["slug"], slug);
    assert_eq!(r.json["gpu"]["vendor"], "NVIDIA");
    assert_eq!(r.json["gpu"]["software"], false);
}

both_engines!(unknown_fields_are_ignored_and_retry_still_matches);
async fn unknown_fields_are_ignored_and_retry_still_matches(pool: Store) {
    let app = router(&pool);
    let run = sample_run();
    let mut value = serde_json::to_value(&run).expect("json");
    value["from_a_newer_agent"] = json!({"x": 1});
    let r = post_value(&app, &value).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    // The canonical body drops what the server does not know, so the plain run is a retry.
    let r = post_run(&app, &run).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(counts(&pool).await[0], 1);
}

both_engines!(malformed_json_is_400);
async fn malformed_json_is_400(pool: Store) {
    let app = router(&pool);
    post_run(&app, &sample_run()).await;
    let before = counts(&pool).await;
    let whole = serde_json::to_string(&sample_run()).expect("json");
    for body in [
        "{".to_owned(),
        "not json at all".to_owned(),
        String::new(),
        whole[..whole.len() / 2].to_owned(),
        format!("{whole} trailing"),
    ] {
        let r = post_raw(&app, Some("application/json"), body.clone().into_bytes()).await;
        assert_error(&r, StatusCode::BAD_REQUEST, "malformed_json");
        assert_eq!(counts(&pool).await, before, "body {body:?}");
    }
}

both_engines!(too_large_is_413);
async fn too_large_is_413(pool: Store) {
    let app = router(&pool);
    let before = counts(&pool).await;
    // A 2 MiB body that is valid JSON from start to end.
    let mut run = sample_run();
    run.agent_version = "x".repeat(2 * 1024 * 1024);
    let r = post_run(&app, &run).await;
    assert_error(&r, StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
    assert_eq!(counts(&pool).await, before);
    // The server keeps serving.
    let r = post_run(&app, &sample_run()).await;
    assert_eq!(r.status, StatusCode::CREATED);
}

both_engines!(wrong_content_type_is_415);
async fn wrong_content_type_is_415(pool: Store) {
    let app = router(&pool);
    let before = counts(&pool).await;
    let body = serde_json::to_vec(&sample_run()).expect("json");
    for ct in [
        None,
        Some("text/plain"),
        Some("application/x-www-form-urlencoded"),
    ] {
        let r = post_raw(&app, ct, body.clone()).await;
        assert_error(
            &r,
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
        );
    }
    assert_eq!(counts(&pool).await, before);
}

both_engines!(invalid_values_are_422_listing_every_field);
async fn invalid_values_are_422_listing_every_field(pool: Store) {
    let app = router(&pool);
    post_run(&app, &sample_run()).await;
    let before = counts(&pool).await;

    // Values serde accepts but validation does not: a scene id out of range and a repeated one.
    let mut run = sample_run();
    run.scenes[1].scene = 9;
    run.scenes[3].scene = 3;
    run.scenes[4].fps = -1.0;
    let r = post_run(&app, &run).await;
    assert_error(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid");
    let fields: HashSet<&str> = r.json["error"]["fields"]
        .as_array()
        .expect("fields array")
        .iter()
        .map(|f| f["field"].as_str().expect("field name"))
        .collect();
    for expected in ["scenes[1].scene", "scenes[3].scene", "scenes[4].fps"] {
        assert!(fields.contains(expected), "{expected} not in {fields:?}");
    }
    assert!(fields.len() >= 3);
    assert_eq!(
        r.json["error"]["field"], r.json["error"]["fields"][0]["field"],
        "`field` is the first of `fields`"
    );
    assert_eq!(counts(&pool).await, before);

    // Shape errors serde finds: 422 naming the path.
    let field = |edit: fn(&mut Value)| {
        let mut value = serde_json::to_value(sample_run()).expect("json");
        edit(&mut value);
        let app = app.clone();
        async move {
            let r = post_value(&app, &value).await;
            assert_error(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid");
            r.json["error"]["field"].clone()
        }
    };
    assert_eq!(
        field(|v| v["scenes"][2]["fps"] = json!("fast")).await,
        "scenes[2].fps"
    );
    assert_eq!(
        field(|v| {
            v["machine"]
                .as_object_mut()
                .expect("object")
                .remove("gl_renderer");
        })
        .await,
        "machine.gl_renderer"
    );
    assert_eq!(field(|v| v["id"] = json!("not-a-uuid")).await, "id");

    let r = post_raw(&app, Some("application/json"), b"[1, 2, 3]".to_vec()).await;
    assert_error(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid");

    assert_eq!(counts(&pool).await, before);
}

both_engines!(unknown_things_are_404);
async fn unknown_things_are_404(pool: Store) {
    let app = router(&pool);
    let r = post_run(&app, &sample_run()).await;
    let slug = r.json["gpu"]["slug"].as_str().expect("slug").to_owned();
    let before = counts(&pool).await;
    for uri in [
        format!("/api/v1/runs/{}", uuid::Uuid::new_v4()),
        "/api/v1/runs/not-a-uuid".to_owned(),
        "/api/v1/runs?gpu=no-such-gpu".to_owned(),
        "/api/v1/gpus/no-such-gpu/scenes".to_owned(),
        format!("/api/v1/gpus/{slug}/scenes?suite=no-such-suite"),
        "/api/v1/gpus?suite=no-such-suite".to_owned(),
        "/api/v1/scenes/0/results".to_owned(),
        "/api/v1/scenes/6/results".to_owned(),
        "/api/v1/scenes/one/results".to_owned(),
        "/api/v1/scenes/1/results?suite=no-such-suite".to_owned(),
        "/api/v1/nothing-here".to_owned(),
        "/api/v2/runs".to_owned(),
    ] {
        let r = get(&app, &uri).await;
        assert_error(&r, StatusCode::NOT_FOUND, "not_found");
        assert!(r.headers["content-type"]
            .to_str()
            .expect("ascii")
            .starts_with("application/json"));
        println!("{uri}: {}", r.json["error"]["message"]);
    }
    assert_eq!(counts(&pool).await, before);
}

both_engines!(wrong_method_is_json_405);
async fn wrong_method_is_json_405(pool: Store) {
    let app = router(&pool);
    let r = send(
        &app,
        Request::builder()
            .method(Method::DELETE)
            .uri("/api/v1/runs")
            .body(Body::empty())
            .expect("request"),
    )
    .await;
    assert_error(&r, StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
}

/// Seeds `n` runs directly (one transaction each, as the API does), alternating two GPUs.
async fn seed(pool: &Store, n: usize) -> Vec<glperf_shared::Run> {
    let mut runs = Vec::new();
    for i in 0..n {
        let renderer = if i % 3 == 0 { LLVMPIPE } else { GTX480 };
        let run = run_fps(
            renderer,
            SUITE_A,
            [10.0 + i as f64, 100.0, 90.0, 80.0, 20.0],
        );
        assert_eq!(
            insert_run(pool, &run).await.expect("insert"),
            Inserted::Created
        );
        runs.push(run);
    }
    runs
}

/// Follows `next` cursors from `first` to the end; returns the ids in order.
async fn walk(app: &axum::Router, first: &str) -> (Vec<String>, usize) {
    let mut ids = Vec::new();
    let mut pages = 0;
    let mut uri = first.to_owned();
    loop {
        let r = get(app, &uri).await;
        assert_eq!(r.status, StatusCode::OK, "{uri}: {}", r.text);
        pages += 1;
        for run in r.json["runs"].as_array().expect("runs") {
            ids.push(run["id"].as_str().expect("id").to_owned());
        }
        match &r.json["next"] {
            Value::Null => break,
            Value::String(next) => {
                let sep = if first.contains('?') { '&' } else { '?' };
                uri = format!("{first}{sep}before={next}");
            }
            other => panic!("next is {other}"),
        }
        assert!(pages < 100, "runaway pagination");
    }
    (ids, pages)
}

both_engines!(runs_paginate_without_gaps_or_duplicates);
async fn runs_paginate_without_gaps_or_duplicates(pool: Store) {
    let runs = seed(&pool, 120).await;
    let app = router(&pool);

    let (ids, pages) = walk(&app, "/api/v1/runs?limit=50").await;
    assert_eq!(pages, 3);
    let newest_first: Vec<String> = runs.iter().rev().map(|r| r.id.to_string()).collect();
    assert_eq!(ids, newest_first, "every run once, newest first");

    // Default limit is 50.
    let r = get(&app, "/api/v1/runs").await;
    assert_eq!(r.json["runs"].as_array().expect("runs").len(), 50);
    let first = &r.json["runs"][0];
    assert_eq!(first["id"], runs[119].id.to_string());
    assert_eq!(first["scenes"].as_array().expect("scenes").len(), 5);
    assert_eq!(first["scenes"][0]["fps"], 129.0);
    assert_eq!(first["url"], format!("/runs/{}", runs[119].id));

    // Exactly a page's worth: the last page says there is no next one.
    let (ids, pages) = walk(&app, "/api/v1/runs?limit=40").await;
    assert_eq!((ids.len(), pages), (120, 3));

    // One GPU only.
    let llvmpipe: Vec<String> = runs
        .iter()
        .rev()
        .filter(|r| r.machine.gl_renderer == LLVMPIPE)
        .map(|r| r.id.to_string())
        .collect();
    let slug = get(&app, &format!("/api/v1/runs/{}", llvmpipe[0]))
        .await
        .json["gpu"]["slug"]
        .as_str()
        .expect("slug")
        .to_owned();
    let (ids, _) = walk(&app, &format!("/api/v1/runs?gpu={slug}&limit=7")).await;
    assert_eq!(ids, llvmpipe);
}

both_engines!(bad_limits_and_cursors_are_422);
async fn bad_limits_and_cursors_are_422(pool: Store) {
    seed(&pool, 3).await;
    let app = router(&pool);
    let before = counts(&pool).await;
    for (uri, field) in [
        ("/api/v1/runs?limit=0", "limit"),
        ("/api/v1/runs?limit=501", "limit"),
        ("/api/v1/runs?limit=-3", "limit"),
        ("/api/v1/runs?limit=lots", "limit"),
        ("/api/v1/runs?before=xyz", "before"),
        ("/api/v1/runs?before=-1", "before"),
        ("/api/v1/gpus?limit=0", "limit"),
        ("/api/v1/gpus?limit=100000", "limit"),
    ] {
        let r = get(&app, uri).await;
        assert_error(&r, StatusCode::UNPROCESSABLE_ENTITY, "invalid");
        assert_eq!(r.json["error"]["field"], field, "{uri}");
    }
    // Both wrong: both listed.
    let r = get(&app, "/api/v1/runs?limit=0&before=x").await;
    assert_eq!(
        r.json["error"]["fields"].as_array().expect("fields").len(),
        2,
        "{}",
        r.text
    );
    let r = get(&app, "/api/v1/runs?limit=500").await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(counts(&pool).await, before);
}

both_engines!(gpus_list_paginates_and_summarises);
async fn gpus_list_paginates_and_summarises(pool: Store) {
    let renderers = [
        "NVIDIA GeForce GTX 480/PCIe/SSE2",
        "AMD Radeon HD 6750",
        "llvmpipe (LLVM 15.0.6, 256 bits)",
        "Mesa Intel(R) UHD Graphics 620 (KBL GT2)",
        "NVIDIA GeForce RTX 3080/PCIe/SSE2",
    ];
    for r in renderers {
        insert_run(&pool, &run_fps(r, SUITE_A, [1.0, 2.0, 3.0, 4.0, 5.0]))
            .await
            .expect("insert");
    }
    let app = router(&pool);
    let mut slugs = Vec::new();
    let mut uri = "/api/v1/gpus?limit=2".to_owned();
    loop {
        let r = get(&app, &uri).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
        assert_eq!(r.json["suite_version"], SUITE_A);
        for g in r.json["gpus"].as_array().expect("gpus") {
            slugs.push(g["slug"].as_str().expect("slug").to_owned());
            assert_eq!(g["runs"], 1);
            assert_eq!(g["scenes"].as_array().expect("scenes").len(), 5);
            assert_eq!(g["scenes"][4]["median_fps"], 5.0);
        }
        match r.json["next"].as_str() {
            Some(next) => uri = format!("/api/v1/gpus?limit=2&after={next}"),
            None => break,
        }
    }
    let mut sorted = slugs.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(slugs, sorted, "ordered by slug, no duplicates");
    assert_eq!(slugs.len(), 5);
    let r = get(&app, "/api/v1/gpus").await;
    let sw: Vec<bool> = r.json["gpus"]
        .as_array()
        .expect("gpus")
        .iter()
        .map(|g| g["software"].as_bool().expect("bool"))
        .collect();
    assert_eq!(
        sw.iter().filter(|s| **s).count(),
        1,
        "only llvmpipe is software"
    );
}

both_engines!(empty_database_answers_empty_lists);
async fn empty_database_answers_empty_lists(pool: Store) {
    let app = router(&pool);
    let r = get(&app, "/api/v1/runs").await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.json, json!({"runs": [], "next": null}));
    let r = get(&app, "/api/v1/gpus").await;
    assert_eq!(
        r.json,
        json!({"suite_version": null, "gpus": [], "next": null})
    );
    let r = get(&app, "/api/v1/scenes/3/results").await;
    assert_eq!(
        r.json,
        json!({"scene": 3, "suite_version": null, "results": []})
    );
}

/// Finds scene `n` of suite `suite` in a `/gpus/{slug}/scenes` answer.
fn scene_of<'a>(reply: &'a Value, suite: &str, n: i64) -> &'a Value {
    reply["suites"]
        .as_array()
        .expect("suites")
        .iter()
        .find(|s| s["suite_version"] == suite)
        .and_then(|s| {
            s["scenes"]
                .as_array()
                .expect("scenes")
                .iter()
                .find(|x| x["scene"] == n)
        })
        .unwrap_or_else(|| panic!("no scene {n} of {suite} in {reply}"))
}

fn approx(v: &Value, expected: f64) {
    let got = v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"));
    assert!(
        (got - expected).abs() < 1e-9,
        "got {got}, expected {expected}"
    );
}

both_engines!(aggregates_match_hand_computed_quantiles);
async fn aggregates_match_hand_computed_quantiles(pool: Store) {
    // Scene 1 FPS over five runs, inserted out of order: 30, 100, 10, 40, 20.
    // Sorted 10 20 30 40 100: median 30; type-7 quartiles at ranks 1 and 3: q1 20, q3 40.
    // Scene 2 over four of them: 4, 1, 3, 2 -> sorted 1 2 3 4: median 2.5,
    // q1 at h = 0.75: 1.75, q3 at h = 2.25: 3.25. The fifth run's scene 2 failed to compile.
    let scene1 = [30.0, 100.0, 10.0, 40.0, 20.0];
    let scene2 = [Some(4.0), Some(1.0), None, Some(3.0), Some(2.0)];
    let mut ids = Vec::new();
    for (f1, f2) in scene1.iter().zip(scene2) {
        let s2 = match f2 {
            Some(f) => ok_scene(2, f),
            None => failed_scene(2),
        };
        let run = run_with(GTX480, SUITE_A, vec![ok_scene(1, *f1), s2]);
        ids.push(run.id.to_string());
        let app = router(&pool);
        assert_eq!(post_run(&app, &run).await.status, StatusCode::CREATED);
    }
    let app = router(&pool);
    let slug = get(&app, &format!("/api/v1/runs/{}", ids[0])).await.json["gpu"]["slug"]
        .as_str()
        .expect("slug")
        .to_owned();
    let r = get(&app, &format!("/api/v1/gpus/{slug}/scenes")).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    assert_eq!(r.json["runs"], 5);

    let s1 = scene_of(&r.json, SUITE_A, 1);
    assert_eq!(s1["runs"], 5);
    assert_eq!(s1["failed_runs"], 0);
    approx(&s1["median_fps"], 30.0);
    approx(&s1["q1_fps"], 20.0);
    approx(&s1["q3_fps"], 40.0);
    approx(&s1["best_fps"], 100.0);
    assert_eq!(s1["best_run_id"], ids[1]);
    approx(&s1["median_frame_ms"], 1000.0 / 30.0);

    let s2 = scene_of(&r.json, SUITE_A, 2);
    assert_eq!(s2["runs"], 4);
    assert_eq!(s2["failed_runs"], 1);
    approx(&s2["median_fps"], 2.5);
    approx(&s2["q1_fps"], 1.75);
    approx(&s2["q3_fps"], 3.25);
    approx(&s2["best_fps"], 4.0);
    assert_eq!(s2["best_run_id"], ids[0]);
    // Median of 1000/1, 1000/2, 1000/3, 1000/4 ms: (500 + 333.33) / 2.
    approx(&s2["median_frame_ms"], (500.0 + 1000.0 / 3.0) / 2.0);

    // The same numbers across GPUs.
    let r = get(&app, "/api/v1/scenes/2/results").await;
    assert_eq!(r.json["suite_version"], SUITE_A);
    let rows = r.json["results"].as_array().expect("results");
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["gpu"]["slug"], slug);
    approx(&rows[0]["median_fps"], 2.5);
    approx(&rows[0]["q3_fps"], 3.25);

    // And in the GPU list.
    let r = get(&app, "/api/v1/gpus").await;
    approx(&r.json["gpus"][0]["scenes"][0]["median_fps"], 30.0);
}

both_engines!(suite_versions_are_never_mixed);
async fn suite_versions_are_never_mixed(pool: Store) {
    let app = router(&pool);
    for fps in [10.0, 12.0] {
        let r = post_run(&app, &run_fps(GTX480, SUITE_A, [fps; 5])).await;
        assert_eq!(r.status, StatusCode::CREATED);
    }
    let r = post_run(&app, &run_fps(GTX480, SUITE_B, [1000.0; 5])).await;
    let slug = r.json["gpu"]["slug"].as_str().expect("slug").to_owned();
    post_run(&app, &run_fps(LLVMPIPE, SUITE_A, [1.0; 5])).await;

    let r = get(&app, &format!("/api/v1/gpus/{slug}/scenes")).await;
    let suites = r.json["suites"].as_array().expect("suites");
    assert_eq!(suites.len(), 2);
    // Newest suite first: B's first run arrived after A's.
    assert_eq!(suites[0]["suite_version"], SUITE_B);
    let a = scene_of(&r.json, SUITE_A, 3);
    assert_eq!(a["runs"], 2);
    approx(&a["median_fps"], 11.0);
    approx(&a["best_fps"], 12.0);
    let b = scene_of(&r.json, SUITE_B, 3);
    assert_eq!(b["runs"], 1);
    approx(&b["median_fps"], 1000.0);

    let r = get(&app, &format!("/api/v1/gpus/{slug}/scenes?suite={SUITE_A}")).await;
    assert_eq!(r.json["suites"].as_array().expect("suites").len(), 1);

    // The newest suite is the one whose first run came last (B), even though A got a run later.
    let r = get(&app, "/api/v1/scenes/3/results").await;
    assert_eq!(r.json["suite_version"], SUITE_B);
    let rows = r.json["results"].as_array().expect("rows");
    assert_eq!(rows.len(), 1, "llvmpipe has no run of suite B");
    approx(&rows[0]["median_fps"], 1000.0);

    let r = get(&app, &format!("/api/v1/scenes/3/results?suite={SUITE_A}")).await;
    let rows = r.json["results"].as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    approx(&rows[0]["median_fps"], 11.0);
    approx(&rows[1]["median_fps"], 1.0);

    let r = get(&app, &format!("/api/v1/gpus?suite={SUITE_A}")).await;
    assert_eq!(r.json["suite_version"], SUITE_A);
    for g in r.json["gpus"].as_array().expect("gpus") {
        for s in g["scenes"].as_array().expect("scenes") {
            assert!(s["median_fps"].as_f64().expect("fps") < 100.0, "{s}");
        }
    }
    let r = get(&app, "/api/v1/gpus").await;
    assert_eq!(r.json["suite_version"], SUITE_B);
    let llvm = r.json["gpus"]
        .as_array()
        .expect("gpus")
        .iter()
        .find(|g| g["software"] == true)
        .expect("llvmpipe listed");
    assert_eq!(
        llvm["scenes"],
        json!([]),
        "no summary of a suite it did not run"
    );
}

both_engines!(every_response_carries_the_protocol_header);
async fn every_response_carries_the_protocol_header(pool: Store) {
    let app = router(&pool);
    let run = sample_run();
    let mut requests = vec![
        (
            Method::POST,
            "/api/v1/runs".to_owned(),
            Some(serde_json::to_vec(&run).expect("json")),
        ),
        (
            Method::POST,
            "/api/v1/runs".to_owned(),
            Some(serde_json::to_vec(&run).expect("json")),
        ),
        (Method::POST, "/api/v1/runs".to_owned(), Some(b"{".to_vec())),
        (Method::DELETE, "/api/v1/runs".to_owned(), None),
    ];
    for uri in [
        "/api/v1/runs".to_owned(),
        format!("/api/v1/runs/{}", run.id),
        "/api/v1/runs/nope".to_owned(),
        "/api/v1/gpus".to_owned(),
        "/api/v1/scenes/1/results".to_owned(),
        "/api/v1/scenes/9/results".to_owned(),
        "/api/openapi.json".to_owned(),
        "/healthz".to_owned(),
        "/".to_owned(),
        "/scenes/1".to_owned(),
        format!("/runs/{}", run.id),
        "/no/such/page".to_owned(),
    ] {
        requests.push((Method::GET, uri, None));
    }
    for (method, uri, body) in requests {
        let mut req = Request::builder().method(method.clone()).uri(&uri);
        if body.is_some() {
            req = req.header("content-type", "application/json");
        }
        let r = send(
            &app,
            req.body(body.map_or_else(Body::empty, Body::from))
                .expect("request"),
        )
        .await;
        assert_eq!(
            r.headers.get(PROTOCOL_HEADER).map(|v| v.as_bytes()),
            Some(PROTOCOL_VERSION.to_string().as_bytes()),
            "{method} {uri} -> {}",
            r.status
        );
    }
}

both_engines!(openapi_document_lists_every_endpoint);
async fn openapi_document_lists_every_endpoint(pool: Store) {
    let app = router(&pool);
    let r = get(&app, "/api/openapi.json").await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.json["openapi"]
        .as_str()
        .expect("version")
        .starts_with("3."));
    let paths = r.json["paths"].as_object().expect("paths");
    for p in [
        "/api/v1/runs",
        "/api/v1/runs/{id}",
        "/api/v1/gpus",
        "/api/v1/gpus/{slug}/scenes",
        "/api/v1/scenes/{n}/results",
        "/api/v1/changes",
        "/healthz",
    ] {
        assert!(paths.contains_key(p), "{p} missing from {:?}", paths.keys());
    }
    // The additive fields of issue 11 and issue 8 are documented.
    let props = |schema: &str| r.json["components"]["schemas"][schema]["properties"].clone();
    assert!(props("RunSummary")["busy"].is_object());
    assert!(props("RunDetail")["busy"].is_object());
    assert!(props("SuiteScenes")["ci_audits"].is_object());
    assert!(
        props("SceneGpuResult")["ci_audits"].is_object()
            || r.json["components"]["schemas"]["SceneGpuResult"]
                .to_string()
                .contains("ci_audits")
    );
    assert!(props("GpuScenes")["drivers"].is_object());
    let driver_param = paths["/api/v1/gpus/{slug}/scenes"]["get"]["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .any(|p| p["name"] == "driver");
    assert!(driver_param, "?driver= is documented");
    assert!(paths["/api/v1/runs"]["post"].is_object());
    assert!(paths["/api/v1/runs"]["get"].is_object());
    let schemas = r.json["components"]["schemas"]
        .as_object()
        .expect("schemas");
    for s in [
        "Run",
        "SceneResult",
        "Submitted",
        "ErrorBody",
        "SceneSummary",
    ] {
        assert!(schemas.contains_key(s), "schema {s} missing");
    }
}

both_engines!(healthz_checks_the_database);
async fn healthz_checks_the_database(pool: Store) {
    let app = router(&pool);
    let r = get(&app, "/healthz").await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.json["status"], "ok");
    pool.close().await;
    let r = get(&app, "/healthz").await;
    assert_error(&r, StatusCode::SERVICE_UNAVAILABLE, "unavailable");
}

both_engines!(a_failure_mid_ingest_leaves_nothing);
async fn a_failure_mid_ingest_leaves_nothing(pool: Store) {
    // Make the summary of scene 5 fail after the run, the GPU, the suite and the scene results
    // (and four summaries) have been written in the transaction.
    let (create, drop): (&[&str], &[&str]) = match pool.engine() {
        Engine::Sqlite => (
            &[
                "CREATE TRIGGER fail_scene_5 BEFORE INSERT ON gpu_scene_summary WHEN NEW.scene = 5
               BEGIN SELECT RAISE(ABORT, 'injected failure'); END",
            ],
            &["DROP TRIGGER fail_scene_5"],
        ),
        Engine::Postgres => (
            &[
                "CREATE FUNCTION fail_scene_5() RETURNS trigger LANGUAGE plpgsql AS
                 $$ BEGIN RAISE EXCEPTION 'injected failure'; END $$",
                "CREATE TRIGGER fail_scene_5 BEFORE INSERT ON gpu_scene_summary
                 FOR EACH ROW WHEN (NEW.scene = 5) EXECUTE FUNCTION fail_scene_5()",
            ],
            &["DROP TRIGGER fail_scene_5 ON gpu_scene_summary"],
        ),
    };
    for sql in create {
        glperf_server::with_writer!(&pool, p => sqlx::query(sql).execute(p).await.map(|_| ()))
            .expect("trigger");
    }
    let run = sample_run();
    let err = insert_run(&pool, &run)
        .await
        .expect_err("the trigger aborts");
    assert!(err.to_string().contains("injected failure"), "{err}");
    assert_eq!(counts(&pool).await, [0, 0, 0, 0, 0]);

    // Through the API: a generic 500 (a server fault, not the client's), nothing stored.
    let app = router(&pool);
    let r = post_run(&app, &run).await;
    assert_error(&r, StatusCode::INTERNAL_SERVER_ERROR, "internal");
    assert!(
        !r.text.contains("injected"),
        "internal detail leaked: {}",
        r.text
    );
    assert_eq!(counts(&pool).await, [0, 0, 0, 0, 0]);

    for sql in drop {
        glperf_server::with_writer!(&pool, p => sqlx::query(sql).execute(p).await.map(|_| ()))
            .expect("drop");
    }
    let r = post_run(&app, &run).await;
    assert_eq!(
        r.status,
        StatusCode::CREATED,
        "the retry succeeds: {}",
        r.text
    );
    assert_eq!(counts(&pool).await, [1, 5, 5, 1, 1]);
}

both_engines!(concurrent_retries_store_one_run);
async fn concurrent_retries_store_one_run(pool: Store) {
    let app = router(&pool);
    let run = sample_run();
    let mut tasks = Vec::new();
    for _ in 0..16 {
        let (app, run) = (app.clone(), run.clone());
        tasks.push(tokio::spawn(
            async move { post_run(&app, &run).await.status },
        ));
    }
    let mut statuses = Vec::new();
    for t in tasks {
        statuses.push(t.await.expect("task"));
    }
    let created = statuses
        .iter()
        .filter(|s| **s == StatusCode::CREATED)
        .count();
    let retried = statuses.iter().filter(|s| **s == StatusCode::OK).count();
    assert_eq!((created, retried), (1, 15), "{statuses:?}");
    assert_eq!(counts(&pool).await, [1, 5, 5, 1, 1]);
}

both_engines!(concurrent_submissions_all_land_in_the_summary);
async fn concurrent_submissions_all_land_in_the_summary(pool: Store) {
    let app = router(&pool);
    let mut tasks = Vec::new();
    for i in 0..24 {
        let app = app.clone();
        let run = run_fps(GTX480, SUITE_A, [f64::from(i + 1); 5]);
        tasks.push(tokio::spawn(
            async move { post_run(&app, &run).await.status },
        ));
    }
    for t in tasks {
        assert_eq!(t.await.expect("task"), StatusCode::CREATED);
    }
    assert_eq!(counts(&pool).await, [24, 120, 5, 1, 1]);
    let r = get(&app, "/api/v1/scenes/4/results").await;
    let row = &r.json["results"][0];
    assert_eq!(row["runs"], 24);
    // FPS 1..=24: median 12.5, q1 at h = 5.75: 6.75, q3 at h = 17.25: 18.25.
    approx(&row["median_fps"], 12.5);
    approx(&row["q1_fps"], 6.75);
    approx(&row["q3_fps"], 18.25);
    approx(&row["best_fps"], 24.0);
}

both_engines!(render_sizes_are_never_mixed);
async fn render_sizes_are_never_mixed(pool: Store) {
    let app = router(&pool);
    let r = post_run(&app, &run_fps(GTX480, SUITE_A, [10.0; 5])).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let slug = r.json["gpu"]["slug"].as_str().expect("slug").to_owned();
    let mut small = run_fps(GTX480, SUITE_A, [400.0; 5]);
    (small.settings.width, small.settings.height) = (200, 200);
    let small_id = small.id;
    assert_eq!(post_run(&app, &small).await.status, StatusCode::CREATED);

    // The 700×700 run alone makes the suite's aggregate; the 200×200 run forms its own set.
    let small_set = format!("{SUITE_A}@200x200");
    let r = get(&app, &format!("/api/v1/gpus/{slug}/scenes")).await;
    assert_eq!(r.json["suites"].as_array().expect("suites").len(), 2);
    let full = scene_of(&r.json, SUITE_A, 2);
    assert_eq!(full["runs"], 1);
    approx(&full["median_fps"], 10.0);
    let reduced = scene_of(&r.json, &small_set, 2);
    assert_eq!(reduced["runs"], 1);
    approx(&reduced["median_fps"], 400.0);

    // The stored body keeps the agent's own suite version.
    let r = get(&app, &format!("/api/v1/runs/{small_id}")).await;
    assert_eq!(r.json["run"]["suite_version"], SUITE_A);
}

// A NUL character names nothing the server stores (run strings are checked for control
// characters; PostgreSQL cannot even compare one): a suite or GPU slug with one is not found on
// both engines, never a database error (schemathesis found the 500 on PostgreSQL).
both_engines!(a_nul_character_names_nothing);
async fn a_nul_character_names_nothing(db: Store) {
    let app = router(&db);
    assert_eq!(
        post_run(&app, &sample_run()).await.status,
        StatusCode::CREATED
    );
    for uri in [
        "/api/v1/changes?suite=a%00b",
        "/api/v1/gpus?suite=%00%C3%B5i",
        "/api/v1/gpus/a%00b/scenes",
    ] {
        assert_error(&get(&app, uri).await, StatusCode::NOT_FOUND, "not_found");
    }
}
