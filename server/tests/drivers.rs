//! Results per driver version, changes between driver versions, the error-bar audit, busy runs,
//! software renderers keyed by CPU (and the migration that regroups stored runs), and the scene
//! catalogue as the one list of scenes — on both engines, through the real router.

mod engines;
#[path = "fixtures/mod.rs"]
mod fixtures;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use chrono::{Duration, Utc};
use glperf_server::auth::Tokens;
use glperf_server::db::ingest::insert_run;
use glperf_server::db::Store;
use glperf_server::{app, app_with, with_pool, AppState, Options};
use glperf_shared::scenes::{self, CATALOGUE, LAST_SCENE};
use glperf_shared::{LoadInfo, Machine, Run, SceneResult};
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

const SUITE: &str = "suite-drivers-0123456789ab";
const RX6800: &str = "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)";

async fn get(db: &Store, uri: &str) -> (StatusCode, String) {
    let res = app(AppState { db: db.clone() })
        .oneshot(Request::get(uri).body(Body::empty()).expect("request"))
        .await
        .expect("response");
    let status = res.status();
    let body = res.into_body().collect().await.expect("body").to_bytes();
    (status, String::from_utf8(body.to_vec()).expect("UTF-8"))
}

async fn json(db: &Store, uri: &str) -> Value {
    let (status, body) = get(db, uri).await;
    assert_eq!(status, StatusCode::OK, "{uri}: {body}");
    serde_json::from_str(&body).expect("JSON")
}

fn machine(renderer: &str, vendor: &str, mesa: &str) -> Machine {
    Machine {
        gl_version: format!("4.6 (Core Profile) Mesa {mesa}"),
        ..fixtures::machine(renderer, vendor)
    }
}

/// A run of every catalogue scene at `fps[scene - 1]`.
fn run_at(m: &Machine, fps: &[f64], at: chrono::DateTime<Utc>) -> Run {
    let scenes = CATALOGUE
        .iter()
        .map(|s| fixtures::measured_scene(s.id, fps[usize::from(s.id) - 1], Vec::new()))
        .collect();
    fixtures::run(m.clone(), SUITE, scenes, at)
}

/// Stores `run`, then brings the derived figures up to date at once (the server's background
/// task would, a moment later) so that the reads after it are deterministic.
async fn insert(db: &Store, run: &Run) {
    glperf_shared::validate::validate(run).expect("valid run");
    insert_run(db, run).await.expect("insert");
    db.refresh_derived().await.expect("refresh derived figures");
}

async fn slug(db: &Store, renderer: &str) -> String {
    with_pool!(db, p => sqlx::query_scalar(
        "SELECT g.slug FROM gpus g JOIN runs r ON r.gpu_id = g.id WHERE r.gl_renderer = $1 LIMIT 1",
    )
    .bind(renderer)
    .fetch_one(p)
    .await)
    .expect("slug")
}

/// Four runs of the RX 6800 on Mesa 22.3.6 and four on 24.0.9: 10% faster in scene 2, the same
/// in every other scene (run-to-run spread ±0.3%).
async fn seed_two_drivers(db: &Store) {
    let t0 = Utc::now() - Duration::days(5);
    let mut k = 0;
    for (mesa, gain) in [("22.3.6", 1.0), ("24.0.9", 1.1)] {
        let m = machine(RX6800, "AMD", mesa);
        for f in [0.997, 0.999, 1.001, 1.003] {
            k += 1;
            let fps: Vec<f64> = CATALOGUE
                .iter()
                .map(|s| {
                    let base = 100.0 * f64::from(s.id);
                    if s.id == 2 {
                        base * gain * f
                    } else {
                        base * f
                    }
                })
                .collect();
            insert(db, &run_at(&m, &fps, t0 + Duration::hours(k))).await;
        }
    }
}

both_engines!(per_driver_results_in_the_api_and_on_the_gpu_page);
async fn per_driver_results_in_the_api_and_on_the_gpu_page(db: Store) {
    seed_two_drivers(&db).await;
    let rx = slug(&db, RX6800).await;
    let all = json(&db, &format!("/api/v1/gpus/{rx}/scenes")).await;
    assert_eq!(all["runs"], 8);
    assert_eq!(all["drivers"], serde_json::json!(["22.3.6", "24.0.9"]));
    let new = json(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=24.0.9")).await;
    assert_eq!(new["runs"], 4);
    assert_eq!(new["driver"], "24.0.9");
    let scene = |v: &Value, n: i64| -> Value {
        v["suites"][0]["scenes"]
            .as_array()
            .expect("scenes")
            .iter()
            .find(|s| s["scene"] == n)
            .cloned()
            .expect("scene")
    };
    // Scene 2: 220 FPS on the new driver, the median of 200 and 220 overall.
    let s2 = scene(&new, 2);
    assert!((s2["median_fps"].as_f64().expect("median") - 220.0).abs() < 1e-9);
    assert_eq!(s2["runs"], 4);
    let old = json(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=22.3.6")).await;
    assert!((scene(&old, 2)["median_fps"].as_f64().expect("median") - 200.0).abs() < 1e-9);
    // Same shape with and without the filter.
    let keys = |v: &Value| -> Vec<String> {
        let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&all), keys(&new));
    assert_eq!(keys(&scene(&all, 2)), keys(&s2));

    // Bad input: an unknown driver of this GPU is a 404 naming the known ones; garbage a 422.
    let (status, body) = get(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=23.1.9")).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    assert!(body.contains("22.3.6, 24.0.9"), "{body}");
    let (status, body) = get(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=latest")).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(body.contains("\"field\":\"driver\""), "{body}");
    let (status, _) = get(&db, "/api/v1/gpus/no-such-gpu/scenes?driver=24.0.9").await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // The GPU page draws one bar per scene × driver.
    let (status, html) = get(&db, &format!("/gpus/{rx}")).await;
    assert_eq!(status, StatusCode::OK);
    let chart_at = html.find("id=\"chart-drivers\"").expect("driver chart");
    let chart = &html[chart_at..chart_at + html[chart_at..].find("</svg>").expect("end")];
    assert_eq!(
        chart.matches("<rect class=\"bar").count(),
        2 * scenes::SCENE_COUNT
    );
    let needle = "data-gpu=\"s2-24.0.9\" data-fps=\"";
    let at = chart.find(needle).expect("bar of scene 2 on 24.0.9") + needle.len();
    let fps: f64 = chart[at..]
        .split('"')
        .next()
        .expect("fps")
        .parse()
        .expect("number");
    assert!((fps - 220.0).abs() < 1e-9, "{fps}");
}

both_engines!(a_driver_step_is_listed_and_no_step_is_not);
async fn a_driver_step_is_listed_and_no_step_is_not(db: Store) {
    seed_two_drivers(&db).await;
    let rx = slug(&db, RX6800).await;
    let v = json(&db, "/api/v1/changes").await;
    let changes = v["changes"].as_array().expect("changes");
    // Only scene 2 changed; every other scene is the same on both drivers.
    assert_eq!(changes.len(), 1, "{v}");
    let c = &changes[0];
    assert_eq!(c["gpu"]["slug"], rx.as_str());
    assert_eq!(c["scene"], 2);
    assert_eq!(
        (c["from_driver"].as_str(), c["to_driver"].as_str()),
        (Some("22.3.6"), Some("24.0.9"))
    );
    let ratio = c["ratio"].as_f64().expect("ratio");
    assert!((ratio - 1.1).abs() < 1e-6, "{ratio}");
    let (lo, hi) = (
        c["ci_low"].as_f64().expect("lo"),
        c["ci_high"].as_f64().expect("hi"),
    );
    assert!(lo > 1.0 && lo < ratio && hi > ratio, "{lo} {hi}");
    // Filters: by GPU and vendor; an unknown GPU is a 404.
    assert_eq!(
        json(&db, "/api/v1/changes?vendor=NVIDIA").await["changes"],
        serde_json::json!([])
    );
    assert_eq!(
        json(&db, &format!("/api/v1/changes?gpu={rx}")).await["changes"]
            .as_array()
            .map(Vec::len),
        Some(1)
    );
    assert_eq!(
        get(&db, "/api/v1/changes?gpu=nope").await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        get(&db, "/api/v1/changes?limit=0").await.0,
        StatusCode::UNPROCESSABLE_ENTITY
    );

    // The page lists it, and so does the GPU page.
    let (status, html) = get(&db, "/changes").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(html.matches("<tr data-gpu=").count(), 1);
    assert!(html.contains("+10.0%") && html.contains("24.0.9"), "{html}");
    let (_, html) = get(&db, "/changes?vendor=Intel").await;
    assert_eq!(html.matches("<tr data-gpu=").count(), 0);
    assert_eq!(get(&db, "/changes?gpu=nope").await.0, StatusCode::NOT_FOUND);
    let (_, html) = get(&db, &format!("/gpus/{rx}")).await;
    let section = &html[html.find("id=\"changes\"").expect("changes section")..];
    assert!(
        section.contains("data-scene=\"2\" data-ratio="),
        "{section}"
    );

    // A new run that arrives later is seen by the next read (the cache follows the run count).
    let m = machine(RX6800, "AMD", "25.0.0");
    for k in 0..3 {
        let fps: Vec<f64> = CATALOGUE
            .iter()
            .map(|s| 100.0 * f64::from(s.id) * (1.0 + 0.001 * f64::from(k)))
            .collect();
        insert(&db, &run_at(&m, &fps, Utc::now() - Duration::hours(1))).await;
    }
    let v = json(&db, "/api/v1/changes").await;
    let changes = v["changes"].as_array().expect("changes");
    // 24.0.9 → 25.0.0 in scene 2 is a 10% drop; newest first.
    assert_eq!(changes.len(), 2, "{v}");
    assert_eq!(changes[0]["to_driver"], "25.0.0");
    assert!(changes[0]["ratio"].as_f64().expect("ratio") < 0.95);
    // A limit keeps the newest (the walk along the newest-first index stops there), with a GPU
    // filter too.
    for uri in [
        "/api/v1/changes?limit=1".to_owned(),
        format!("/api/v1/changes?limit=1&gpu={rx}"),
    ] {
        let v = json(&db, &uri).await;
        let changes = v["changes"].as_array().expect("changes");
        assert_eq!(changes.len(), 1, "{uri}: {v}");
        assert_eq!(changes[0]["to_driver"], "25.0.0", "{uri}");
    }
}

/// Ten runs of one driver around 10 ms in scene 1; in two of them the interval is too narrow to
/// reach the median.
async fn seed_audit(db: &Store) -> Vec<Run> {
    let m = machine(RX6800, "AMD", "23.1.9");
    let t0 = Utc::now() - Duration::days(1);
    let mut runs = Vec::new();
    for i in 0..10 {
        let fps = 100.0 * (1.0 + 0.001 * (f64::from(i) - 4.5));
        let mut r = run_at(
            &m,
            &[fps, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0],
            t0 + Duration::minutes(i.into()),
        );
        let s = &mut r.scenes[0];
        if i == 0 || i == 9 {
            // Far from the median, with a bar of ±0.01 ms.
            let ms = if i == 0 { 11.0 } else { 9.0 };
            s.fps = 1000.0 / ms;
            if let Some(f) = s.frame_ms.as_mut() {
                *f = glperf_shared::FrameStats {
                    mean: ms,
                    median: ms,
                    p1: ms * 0.9,
                    p99: ms * 1.3,
                    min: ms * 0.8,
                    max: ms * 1.5,
                    stddev: ms * 0.05,
                };
            }
            s.fps_1pct_low = 1000.0 / (ms * 1.3);
            s.ci95_ms = 0.01;
            s.rel_ci95 = 0.01 / ms;
        } else {
            // ±0.2 ms around 10 ms: holds the median.
            s.ci95_ms = 0.2;
            s.rel_ci95 = 0.2 / s.frame_ms.map_or(10.0, |f| f.mean);
        }
        insert(db, &r).await;
        runs.push(r);
    }
    runs
}

both_engines!(error_bars_audit_themselves_on_the_pages_and_in_the_api);
async fn error_bars_audit_themselves_on_the_pages_and_in_the_api(db: Store) {
    seed_audit(&db).await;
    let rx = slug(&db, RX6800).await;
    let v = json(&db, &format!("/api/v1/gpus/{rx}/scenes")).await;
    let audits = v["suites"][0]["ci_audits"].as_array().expect("audits");
    let s1 = audits
        .iter()
        .find(|a| a["scene"] == 1)
        .expect("scene 1 audited");
    assert_eq!(
        (s1["runs"].as_u64(), s1["holding"].as_u64()),
        (Some(10), Some(8))
    );
    assert_eq!(s1["driver_version"], "23.1.9");
    // 8 of 10 is what honest intervals reach in 95% of groups of 10 (the others' median is
    // uncertain too): not flagged.
    assert_eq!(s1["verdict"], "holds");
    assert_eq!(s1["busy_runs"], 0);
    assert_eq!(s1["sentence"], "error bars hold for 8 of 10 runs");
    // Scene 2's bars (±1% of 5 ms) all hold its identical runs: wider than their spread of 0.
    let s2 = audits
        .iter()
        .find(|a| a["scene"] == 2)
        .expect("scene 2 audited");
    assert_eq!(s2["holding"], 10);
    assert_eq!(s2["verdict"], "too_wide");
    let v = json(&db, "/api/v1/scenes/1/results").await;
    let a = &v["results"][0]["ci_audits"][0];
    assert_eq!(
        (a["runs"].as_u64(), a["holding"].as_u64()),
        (Some(10), Some(8))
    );
    assert_eq!(a["verdict"], "holds");
    let (_, html) = get(&db, &format!("/gpus/{rx}")).await;
    assert!(html.contains("error bars hold for 8 of 10 runs"));
    assert!(!html.contains("audit audit-low"), "8 of 10 is not flagged");
    assert!(html.contains("error bars hold for 10 of 10 runs: too wide"));
    let (_, html) = get(&db, "/scenes/1").await;
    assert!(
        html.contains("error bars hold for 8 of 10 runs"),
        "scene page"
    );
    let (_, html) = get(&db, "/scenes/2").await;
    assert!(html.contains("error bars hold for 10 of 10 runs: too wide"));
}

/// Scene `scene` measured at a mean of `ms` with a 95% half-width of `ci` ms.
fn bar(scene: u8, ms: f64, ci: f64) -> SceneResult {
    SceneResult {
        ci95_ms: ci,
        rel_ci95: ci / ms,
        ..fixtures::measured_scene(scene, 1000.0 / ms, Vec::new())
    }
}

/// The audit of `driver` in `scene` from both endpoints (which must agree), without `sentence`.
async fn audit_of(db: &Store, rx: &str, scene: u8, driver: &str) -> Value {
    let v = json(db, &format!("/api/v1/gpus/{rx}/scenes")).await;
    let mut a = v["suites"][0]["ci_audits"]
        .as_array()
        .expect("audits")
        .iter()
        .find(|a| a["scene"] == scene && a["driver_version"] == driver)
        .unwrap_or_else(|| panic!("scene {scene}, driver {driver}: {v}"))
        .clone();
    let v = json(db, &format!("/api/v1/scenes/{scene}/results")).await;
    let b = v["results"][0]["ci_audits"]
        .as_array()
        .expect("audits")
        .iter()
        .find(|a| a["driver_version"] == driver)
        .unwrap_or_else(|| panic!("scene {scene}, driver {driver}: {v}"))
        .clone();
    let obj = a.as_object_mut().expect("object");
    obj.remove("scene");
    assert_eq!(a, b, "both endpoints, scene {scene}");
    a.as_object_mut().expect("object").remove("sentence");
    a
}

/// Five quiet runs of Mesa 23.1.9 at means 9.8 … 10.2 ms (SD 0.16 ms, honest half-width about
/// 0.31 ms), per scene: 1 with ±0.31 ms (holds), 2 with ±0.05 ms (too narrow: only the middle
/// run holds), 3 with ±1 ms (too wide: over 3 × 1.96 × 0.16), 4 the leave-one-out case (all five
/// hold a median that includes the run itself, four the others' median). Two more runs of it
/// whose scenes 1 to 4 were measured on a busy machine, far off (20 ms, ±0.01), quiet in scene
/// 5; three runs of Mesa 24.0.9 (too few).
async fn seed_verdicts(db: &Store) {
    let t0 = Utc::now() - Duration::days(1);
    let m = machine(RX6800, "AMD", "23.1.9");
    let loo = [
        (10.0, 0.4),
        (10.1, 0.3),
        (10.2, 0.01),
        (10.5, 0.4),
        (10.6, 0.5),
    ];
    let mut k = 0;
    let mut at = || {
        k += 1;
        t0 + Duration::minutes(k)
    };
    for (i, &ms) in [9.8, 9.9, 10.0, 10.1, 10.2].iter().enumerate() {
        let mut r = run_at(&m, &[100.0; 7], at());
        r.scenes[0] = bar(1, ms, 0.31);
        r.scenes[1] = bar(2, ms, 0.05);
        r.scenes[2] = bar(3, ms, 1.0);
        r.scenes[3] = bar(4, loo[i].0, loo[i].1);
        r.scenes[4] = bar(5, ms, 0.31);
        insert(db, &r).await;
    }
    for _ in 0..2 {
        let mut r = run_at(&m, &[100.0; 7], at());
        for s in 0..4u8 {
            r.scenes[usize::from(s)] = bar(s + 1, 20.0, 0.01);
            r.scenes[usize::from(s)].diagnostics.load = Some(LoadInfo {
                steal_frac: Some(0.0),
                other_busy_frac: Some(0.6),
                loadavg_1m: Some(4.0),
                cpu_mhz_min: None,
                cpu_mhz_max: None,
                busy: true,
            });
        }
        r.scenes[4] = bar(5, 10.0, 0.31);
        insert(db, &r).await;
    }
    let m = machine(RX6800, "AMD", "24.0.9");
    for ms in [9.0, 9.1, 9.2] {
        let mut r = run_at(&m, &[100.0; 7], at());
        r.scenes[0] = bar(1, ms, 0.2);
        insert(db, &r).await;
    }
}

both_engines!(audits_cached_before_verdicts_are_left_out_until_recomputed);
/// Rows cached by the old audit (no verdict) after migration `0009_audit_verdicts` (SQLite) or
/// `0008` (PostgreSQL), which also made every GPU stale: the scene-wide audits leave them out
/// rather than show a count of the old rule, and the next refresh recomputes them.
async fn audits_cached_before_verdicts_are_left_out_until_recomputed(db: Store) {
    seed_verdicts(&db).await;
    let rx = slug(&db, RX6800).await;
    let before = audit_of(&db, &rx, 2, "23.1.9").await;
    // The background refresher's pass after the seed's last commit (200 ms later) must be over
    // before the rows are made old, or it recomputes them before this test looks.
    db.refresh_derived().await.expect("refresh");
    tokio::time::sleep(std::time::Duration::from_millis(600)).await;
    for sql in [
        "UPDATE driver_summary SET audit_busy = NULL, audit_verdict = NULL",
        "UPDATE derived_state SET generation = NULL",
    ] {
        glperf_server::with_writer!(&db, p => sqlx::query(sql).execute(p).await.map(|_| ()))
            .expect(sql);
    }
    let v = json(&db, "/api/v1/scenes/2/results").await;
    assert_eq!(v["results"][0]["ci_audits"], serde_json::json!([]), "{v}");
    let (_, html) = get(&db, "/scenes/2").await;
    assert!(!html.contains("error bars hold"), "scene page");
    assert!(db.refresh_derived().await.expect("refresh") >= 1);
    assert_eq!(audit_of(&db, &rx, 2, "23.1.9").await, before);
}

both_engines!(every_verdict_through_the_api_with_busy_runs_left_out);
async fn every_verdict_through_the_api_with_busy_runs_left_out(db: Store) {
    seed_verdicts(&db).await;
    let rx = slug(&db, RX6800).await;
    let audit = |runs: u32, holding: u32, busy_runs: u32, verdict: &str| {
        serde_json::json!({
            "driver_version": "23.1.9",
            "runs": runs,
            "holding": holding,
            "busy_runs": busy_runs,
            "verdict": verdict,
        })
    };
    // The busy runs (far off, with narrow bars) are left out and counted: in, they would make
    // seven runs.
    assert_eq!(
        audit_of(&db, &rx, 1, "23.1.9").await,
        audit(5, 5, 2, "holds")
    );
    assert_eq!(
        audit_of(&db, &rx, 2, "23.1.9").await,
        audit(5, 1, 2, "too_narrow")
    );
    assert_eq!(
        audit_of(&db, &rx, 3, "23.1.9").await,
        audit(5, 5, 2, "too_wide")
    );
    // Leave-one-out: the middle run's ±0.01 ms holds the median of all five (its own mean) but
    // not the median of the other four (0.1 ms away).
    assert_eq!(
        audit_of(&db, &rx, 4, "23.1.9").await,
        audit(5, 4, 2, "holds")
    );
    // Busy is per scene: in scene 5 the two runs were quiet, so they are audited.
    let s5 = audit_of(&db, &rx, 5, "23.1.9").await;
    assert_eq!(
        (s5["runs"].as_u64(), s5["busy_runs"].as_u64()),
        (Some(7), Some(0))
    );
    let few = audit_of(&db, &rx, 1, "24.0.9").await;
    assert_eq!(
        (
            few["runs"].as_u64(),
            few["holding"].as_u64(),
            few["verdict"].as_str()
        ),
        (Some(3), Some(3), Some("too_few"))
    );
    let v = json(&db, &format!("/api/v1/gpus/{rx}/scenes")).await;
    let narrow = v["suites"][0]["ci_audits"]
        .as_array()
        .expect("audits")
        .iter()
        .find(|a| a["scene"] == 2 && a["driver_version"] == "23.1.9")
        .expect("scene 2")
        .clone();
    assert_eq!(
        narrow["sentence"],
        "error bars hold for 1 of 5 runs: too narrow; 2 busy runs left out"
    );
    // ?driver= audits that driver's runs alone, the same way.
    let v = json(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=24.0.9")).await;
    assert!(v["suites"][0]["ci_audits"]
        .as_array()
        .expect("audits")
        .iter()
        .all(|a| a["verdict"] == "too_few" && a["driver_version"] == "24.0.9"));
    // The pages show the verdicts.
    let (_, html) = get(&db, &format!("/gpus/{rx}")).await;
    assert!(html.contains("error bars hold for 1 of 5 runs: too narrow; 2 busy runs left out"));
    assert!(html.contains("data-verdict=\"too_narrow\""));
    assert!(html.contains("data-verdict=\"too_wide\""));
    assert!(html.contains("data-verdict=\"too_few\""));
    assert!(html.contains("too few runs to audit the error bars (3, at least 5 needed)"));
    let (_, html) = get(&db, "/scenes/2").await;
    assert!(
        html.contains("class=\"audit audit-low\""),
        "scene page flags it"
    );
    assert!(html.contains("error bars hold for 1 of 5 runs: too narrow"));
    let (_, html) = get(&db, "/scenes/1").await;
    assert!(html.contains("error bars hold for 5 of 5 runs; 2 busy runs left out"));
    assert!(!html.contains("audit audit-low"));
    // The OpenAPI document names the fields and the verdicts.
    let (_, doc) = get(&db, "/api/openapi.json").await;
    let doc: Value = serde_json::from_str(&doc).expect("JSON");
    let schemas = &doc["components"]["schemas"];
    for schema in ["DriverAudit", "SceneAudit"] {
        for field in ["runs", "holding", "busy_runs", "verdict"] {
            assert!(
                schemas[schema]["properties"][field].is_object(),
                "{schema}.{field}: {}",
                schemas[schema]
            );
        }
    }
    let verdicts: Vec<&str> = schemas["Verdict"]["enum"]
        .as_array()
        .unwrap_or_else(|| panic!("Verdict: {}", schemas["Verdict"]))
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(verdicts, ["holds", "too_narrow", "too_wide", "too_few"]);
}

both_engines!(a_busy_run_is_flagged_on_its_page_and_in_the_api);
async fn a_busy_run_is_flagged_on_its_page_and_in_the_api(db: Store) {
    let m = machine(RX6800, "AMD", "23.1.9");
    let quiet = run_at(&m, &[100.0; 7], Utc::now() - Duration::hours(2));
    let mut busy = run_at(&m, &[100.0; 7], Utc::now() - Duration::hours(1));
    let load = |busy: bool| LoadInfo {
        steal_frac: Some(0.12),
        other_busy_frac: Some(if busy { 0.45 } else { 0.01 }),
        loadavg_1m: Some(3.5),
        cpu_mhz_min: Some(1800.0),
        cpu_mhz_max: Some(3400.0),
        busy,
    };
    let mark = |s: &mut SceneResult, b: bool| s.diagnostics.load = Some(load(b));
    mark(&mut busy.scenes[1], true);
    mark(&mut busy.scenes[3], true);
    mark(&mut busy.scenes[0], false);
    insert(&db, &quiet).await;
    insert(&db, &busy).await;
    let (_, html) = get(&db, &format!("/runs/{}", busy.id)).await;
    assert!(html.contains("The machine was busy"), "{html}");
    assert!(html.contains("scenes 2, 4 were measured"), "{html}");
    assert!(html.contains("other processes 45.0% of the CPUs"), "{html}");
    let (_, html) = get(&db, &format!("/runs/{}", quiet.id)).await;
    assert!(!html.contains("The machine was busy"));
    let list = json(&db, "/api/v1/runs").await;
    let flag = |id: &uuid::Uuid| {
        list["runs"]
            .as_array()
            .expect("runs")
            .iter()
            .find(|r| r["id"] == id.to_string())
            .map(|r| r["busy"].clone())
    };
    assert_eq!(flag(&busy.id), Some(Value::Bool(true)));
    assert_eq!(flag(&quiet.id), Some(Value::Bool(false)));
    assert_eq!(
        json(&db, &format!("/api/v1/runs/{}", busy.id)).await["busy"],
        true
    );
    assert_eq!(
        json(&db, &format!("/api/v1/runs/{}", quiet.id)).await["busy"],
        false
    );
}

both_engines!(a_gpus_results_read_packed_equal_the_plain_rows);
/// `derived::gpu_results` (the GPU page, the per-driver API, the background refresh) reads a
/// GPU's rows packed as one JSON value on SQLite: they must equal the rows as sqlx decodes them,
/// to the last bit of every double, in the same order, busy and failed scenes included.
async fn a_gpus_results_read_packed_equal_the_plain_rows(db: Store) {
    use glperf_server::db::derived::{gpu_results, GpuResult};
    let m = machine(RX6800, "AMD", "23.1.9");
    let mut busy = run_at(
        &m,
        &[
            1.0 / 3.0,
            f64::from_bits(0.07_f64.to_bits() + 1), // 17 significant digits
            123_456.789_012_345,
            0.1,
            7.0,
            8.0,
            9.0,
        ],
        Utc::now(),
    );
    busy.scenes[1].diagnostics.load = Some(LoadInfo {
        steal_frac: None,
        other_busy_frac: Some(0.5),
        loadavg_1m: None,
        cpu_mhz_min: None,
        cpu_mhz_max: None,
        busy: true,
    });
    insert(&db, &busy).await;
    for r in &glperf_shared::fixture::realistic_runs(60, 5) {
        insert(&db, r).await;
    }
    let gpus: Vec<i64> = with_pool!(&db, p => sqlx::query_scalar("SELECT id FROM gpus ORDER BY id")
        .fetch_all(p)
        .await)
    .expect("gpus");
    let (mut busy_rows, mut failed_rows, mut rows) = (0, 0, 0);
    for id in gpus {
        let packed = gpu_results(&db, id).await.expect("packed");
        let plain: Vec<GpuResult> = with_pool!(&db, p => sqlx::query_as(
            "SELECT r.id AS run_id, r.seq AS run_seq, r.received_at,
                    COALESCE(r.driver_version, '') AS driver_version, sr.suite_version, sr.scene,
                    sr.status, sr.fps, sr.mean_ms, sr.median_ms, sr.ci95_ms, sr.busy
             FROM scene_results sr JOIN runs r ON r.seq = sr.run_seq
             WHERE sr.gpu_id = $1 ORDER BY sr.run_seq, sr.scene",
        )
        .bind(id)
        .fetch_all(p)
        .await)
        .expect("plain");
        assert_eq!(packed, plain, "GPU {id}");
        rows += plain.len();
        busy_rows += plain.iter().filter(|r| r.busy).count();
        failed_rows += plain.iter().filter(|r| r.mean_ms.is_none()).count();
    }
    // What the comparison covered: many rows, a busy one, failed scenes without a mean.
    assert!(rows > 300, "{rows} rows");
    assert_eq!(busy_rows, 1);
    assert!(failed_rows > 0);
}

both_engines!(a_scenes_audits_read_packed_equal_the_plain_rows);
/// `derived::scene_audits` (`/api/v1/scenes/{n}/results`) reads a scene's cached audits packed
/// as one JSON value on SQLite: they must equal the rows as sqlx decodes them, in the same
/// order (GPU slug, then driver version), busy runs and every verdict included.
async fn a_scenes_audits_read_packed_equal_the_plain_rows(db: Store) {
    use glperf_server::db::derived::{scene_audits, AuditRow};
    seed_verdicts(&db).await;
    for r in &glperf_shared::fixture::realistic_runs(60, 5) {
        insert(&db, r).await;
    }
    let groups: Vec<(String, i64)> = with_pool!(&db, p => sqlx::query_as(
        "SELECT DISTINCT suite_version, scene FROM driver_summary ORDER BY 1, 2",
    )
    .fetch_all(p)
    .await)
    .expect("groups");
    let (mut rows, mut busy, mut slugs, mut verdicts) = (0, 0, Vec::new(), Vec::new());
    for (suite, scene) in &groups {
        let packed = scene_audits(&db, suite, *scene).await.expect("packed");
        let plain: Vec<AuditRow> = with_pool!(&db, p => sqlx::query_as(
            "SELECT g.slug, d.driver_version, d.audit_runs, d.audit_holding,
                    COALESCE(d.audit_busy, 0) AS audit_busy, d.audit_verdict
             FROM driver_summary d JOIN gpus g ON g.id = d.gpu_id
             WHERE d.suite_version = $1 AND d.scene = $2
             ORDER BY g.slug, d.driver_version",
        )
        .bind(suite)
        .bind(scene)
        .fetch_all(p)
        .await)
        .expect("plain");
        assert_eq!(packed, plain, "suite {suite}, scene {scene}");
        rows += plain.len();
        busy += plain.iter().filter(|a| a.audit_busy > 0).count();
        slugs.extend(plain.iter().map(|a| a.slug.clone()));
        verdicts.extend(plain.iter().map(|a| a.audit_verdict.clone()));
    }
    // What the comparison covered: several GPUs, groups with busy runs left out, more than
    // one verdict.
    slugs.sort();
    slugs.dedup();
    verdicts.sort();
    verdicts.dedup();
    assert!(rows > 20, "{rows} rows");
    assert!(slugs.len() > 2, "{slugs:?}");
    assert!(busy > 0);
    assert!(verdicts.len() > 1, "{verdicts:?}");
}

both_engines!(the_busy_migration_fills_stored_results_from_their_bodies);
/// Migration `0011_scene_results_busy` (both engines): results stored before it have no `busy`
/// column; its UPDATE sets the flag from each run body's scene `load.busy`, scene by scene, and
/// the flags then equal those ingest writes.
async fn the_busy_migration_fills_stored_results_from_their_bodies(db: Store) {
    seed_verdicts(&db).await;
    let read = |db: Store| async move {
        with_pool!(&db, p => sqlx::query_as::<_, (i64, i64, bool)>(
            "SELECT run_seq, scene, busy FROM scene_results ORDER BY run_seq, scene",
        )
        .fetch_all(p)
        .await)
        .expect("flags")
    };
    let written = read(db.clone()).await;
    let busy: Vec<(i64, i64)> = written.iter().filter(|r| r.2).map(|r| (r.0, r.1)).collect();
    assert_eq!(busy.len(), 8, "two runs, scenes 1 to 4: {written:?}");
    let file = match db.engine() {
        glperf_server::db::Engine::Sqlite => "sqlite",
        glperf_server::db::Engine::Postgres => "postgres",
    };
    let sql = std::fs::read_to_string(format!(
        "{}/../migrations/{file}/0011_scene_results_busy.sql",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("migration");
    let update = &sql[sql.find("UPDATE").expect("the backfill")..];
    glperf_server::with_writer!(&db, p => {
        sqlx::query("UPDATE scene_results SET busy = false").execute(p).await.expect("as before");
        sqlx::query(update).execute(p).await.expect("backfill");
    });
    assert_eq!(read(db.clone()).await, written);
}

fn llvmpipe(cpu: &str, threads: u32) -> Machine {
    Machine {
        cpu: cpu.to_owned(),
        cpu_cores: threads,
        ..machine(fixtures::LLVMPIPE, "Mesa", "24.0.9")
    }
}

both_engines!(software_renderers_are_one_gpu_per_cpu);
async fn software_renderers_are_one_gpu_per_cpu(db: Store) {
    let t = Utc::now() - Duration::hours(3);
    insert(&db, &run_at(&llvmpipe("AMD EPYC 7B13", 2), &[1.0; 7], t)).await;
    insert(&db, &run_at(&llvmpipe("AMD EPYC 7B13", 96), &[40.0; 7], t)).await;
    insert(&db, &run_at(&llvmpipe("AMD EPYC 7B13", 2), &[1.2; 7], t)).await;
    let gpus = json(&db, "/api/v1/gpus").await;
    let names: Vec<&str> = gpus["gpus"]
        .as_array()
        .expect("gpus")
        .iter()
        .filter_map(|g| g["name"].as_str())
        .collect();
    assert_eq!(
        names,
        [
            "llvmpipe · AMD EPYC 7B13 · 2 threads",
            "llvmpipe · AMD EPYC 7B13 · 96 threads"
        ]
    );
    let small = &gpus["gpus"][0];
    assert_eq!(small["runs"], 2);
    assert!((small["scenes"][0]["median_fps"].as_f64().expect("median") - 1.1).abs() < 1e-9);
}

both_engines!(the_migration_regroups_stored_software_runs_by_cpu);
async fn the_migration_regroups_stored_software_runs_by_cpu(db: Store) {
    let t = Utc::now() - Duration::hours(3);
    let gtx = run_at(
        &machine(fixtures::GTX480, "NVIDIA Corporation", "23.1.9"),
        &[50.0; 7],
        t,
    );
    insert(&db, &gtx).await;
    for (cpu, threads, fps) in [
        ("AMD EPYC 7B13", 2, 1.0),
        ("AMD EPYC 7B13", 96, 40.0),
        ("AMD EPYC 7B13", 2, 1.2),
    ] {
        insert(&db, &run_at(&llvmpipe(cpu, threads), &[fps; 7], t)).await;
    }
    // As a database written before the migration holds them: every llvmpipe run under one
    // `llvmpipe` GPU row, with its summaries; and the task the migration queues.
    glperf_server::with_writer!(&db, p => {
        let old: i64 = sqlx::query_scalar(
            "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
             VALUES ('llvmpipe', 'llvmpipe', 'Mesa', $1, '2026-01-01T00:00:00Z', 3) RETURNING id",
        )
        .bind(true)
        .fetch_one(p)
        .await
        .expect("old GPU row");
        for sql in [
            "UPDATE runs SET gpu_id = $1 WHERE gpu_id IN (SELECT id FROM gpus WHERE software AND slug <> 'llvmpipe')",
            "UPDATE scene_results SET gpu_id = $1 WHERE gpu_id IN (SELECT id FROM gpus WHERE software AND slug <> 'llvmpipe')",
        ] {
            sqlx::query(sql).bind(old).execute(p).await.expect("move to the old row");
        }
        sqlx::query("DELETE FROM gpu_scene_summary WHERE gpu_id IN (SELECT id FROM gpus WHERE software AND slug <> 'llvmpipe')")
            .execute(p).await.expect("old summaries");
        sqlx::query("DELETE FROM gpus WHERE software AND slug <> 'llvmpipe'").execute(p).await.expect("old rows");
        sqlx::query("INSERT INTO maintenance (task) VALUES ('regroup_software_by_cpu')").execute(p).await.expect("task");
    });
    glperf_server::db::ingest::rebuild_summaries(&db)
        .await
        .expect("old summaries");
    let before = json(&db, "/api/v1/gpus").await;
    assert_eq!(before["gpus"].as_array().map(Vec::len), Some(2), "{before}");

    glperf_server::db::regroup::run_pending(&db)
        .await
        .expect("regroup");
    let after = json(&db, "/api/v1/gpus").await;
    let gpus = after["gpus"].as_array().expect("gpus");
    let slugs: Vec<&str> = gpus.iter().filter_map(|g| g["slug"].as_str()).collect();
    assert_eq!(
        slugs,
        [
            "llvmpipe-amd-epyc-7b13-2-threads",
            "llvmpipe-amd-epyc-7b13-96-threads",
            "nvidia-geforce-gtx-480"
        ]
    );
    assert_eq!(gpus[0]["runs"], 2);
    assert!((gpus[0]["scenes"][0]["median_fps"].as_f64().expect("median") - 1.1).abs() < 1e-9);
    assert!((gpus[1]["scenes"][0]["median_fps"].as_f64().expect("median") - 40.0).abs() < 1e-9);
    assert_eq!(get(&db, "/gpus/llvmpipe").await.0, StatusCode::NOT_FOUND);
    // The task is done once: running again changes nothing.
    glperf_server::db::regroup::run_pending(&db)
        .await
        .expect("nothing pending");
    assert_eq!(json(&db, "/api/v1/gpus").await, after);
}

both_engines!(every_scene_of_the_catalogue_has_its_pages_and_nothing_else_does);
async fn every_scene_of_the_catalogue_has_its_pages_and_nothing_else_does(db: Store) {
    let m = machine(RX6800, "AMD", "23.1.9");
    let fps: Vec<f64> = CATALOGUE.iter().map(|s| 10.0 * f64::from(s.id)).collect();
    insert(&db, &run_at(&m, &fps, Utc::now() - Duration::hours(1))).await;
    let (_, index) = get(&db, "/").await;
    for s in CATALOGUE {
        let (status, html) = get(&db, &format!("/scenes/{}", s.id)).await;
        assert_eq!(status, StatusCode::OK, "scene {}", s.id);
        assert!(html.contains(&s.title()), "scene {}", s.id);
        assert!(index.contains(&format!("href=\"/scenes/{}\"", s.id)));
        assert!(index.contains(&format!("id=\"chart-scene-{}\"", s.id)));
        let v = json(&db, &format!("/api/v1/scenes/{}/results", s.id)).await;
        assert_eq!(v["results"].as_array().map(Vec::len), Some(1));
    }
    let beyond = LAST_SCENE + 1;
    assert_eq!(
        get(&db, &format!("/scenes/{beyond}")).await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        get(&db, &format!("/api/v1/scenes/{beyond}/results"))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    assert!(!index.contains(&format!("href=\"/scenes/{beyond}\"")));
    let mut bad = run_at(&m, &fps, Utc::now());
    bad.scenes
        .push(fixtures::measured_scene(beyond, 10.0, Vec::new()));
    let problems = glperf_shared::validate::validate(&bad).expect_err("an unknown scene");
    assert!(problems
        .errors()
        .iter()
        .any(|p| p.field == format!("scenes[{}].scene", CATALOGUE.len())));
}

const ADMIN: &str = "admin-token-for-the-drivers-tests";

/// Six runs of the RX 6800 at `mesa`, scene 4 at `scene4` × its usual speed.
async fn six_runs(db: &Store, mesa: &str, scene4: f64, hours_ago: i64) -> Vec<Run> {
    let m = machine(RX6800, "AMD", mesa);
    let mut runs = Vec::new();
    for k in 0..6i32 {
        let fps: Vec<f64> = CATALOGUE
            .iter()
            .map(|s| {
                let gain = if s.id == 4 { scene4 } else { 1.0 };
                100.0 * f64::from(s.id) * gain * (1.0 + 0.001 * f64::from(k))
            })
            .collect();
        let run = run_at(
            &m,
            &fps,
            Utc::now() - Duration::hours(hours_ago) + Duration::minutes(i64::from(k)),
        );
        insert(db, &run).await;
        runs.push(run);
    }
    runs
}

// A GPU's derived rows were fresh while its run count matched: deleting runs lowered the count,
// as many new runs raised it back, and the deleted driver's change stayed listed. A generation
// raised by every insert and delete cannot be fooled that way.
both_engines!(a_deleted_driver_leaves_every_derived_figure);
async fn a_deleted_driver_leaves_every_derived_figure(db: Store) {
    six_runs(&db, "23.0.4", 1.0, 30).await;
    let newer = six_runs(&db, "23.1.9", 0.9, 20).await;
    let rx = slug(&db, RX6800).await;
    let v = json(&db, "/api/v1/changes").await;
    assert_eq!(v["changes"].as_array().map(Vec::len), Some(1), "{v}");
    assert_eq!(v["changes"][0]["to_driver"], "23.1.9");

    let admin = app_with(
        AppState { db: db.clone() },
        &Options {
            tokens: Tokens {
                submit: Vec::new(),
                admin: Some(ADMIN.parse().expect("token")),
            },
            ..Options::default()
        },
    );
    for run in &newer {
        let res = admin
            .clone()
            .oneshot(
                Request::delete(format!("/api/v1/runs/{}", run.id))
                    .header("authorization", format!("Bearer {ADMIN}"))
                    .body(Body::empty())
                    .expect("request"),
            )
            .await
            .expect("response");
        assert!(res.status().is_success(), "delete: {}", res.status());
    }
    // Right after the deletes, before any other write: the change is gone.
    let v = json(&db, "/api/v1/changes").await;
    assert_eq!(v["changes"], serde_json::json!([]), "{v}");
    // As many runs as were deleted arrive again: the run count is back where it was.
    six_runs(&db, "23.0.4", 1.0, 10).await;

    let v = json(&db, "/api/v1/changes").await;
    assert_eq!(v["changes"], serde_json::json!([]), "{v}");
    let (status, html) = get(&db, "/changes").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(html.matches("<tr data-gpu=").count(), 0, "{html}");
    assert!(!html.contains("23.1.9"), "{html}");
    let (status, html) = get(&db, &format!("/gpus/{rx}")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        !html.contains("23.1.9"),
        "the GPU page still names the deleted driver"
    );
    let (status, body) = get(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=23.1.9")).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    let v = json(&db, &format!("/api/v1/gpus/{rx}/scenes?driver=23.0.4")).await;
    assert!(v.to_string().contains("\"runs\":12"), "{v}");
}

/// Every cached per-driver row (all of one GPU here) and change, in key order.
async fn derived_snapshot(db: &Store) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
    type DriverRow = (
        String,
        i64,
        String,
        i64,
        Option<f64>,
        Option<f64>,
        Option<f64>,
        i64,
        Option<i64>,
        Option<i64>,
        Option<i64>,
        Option<String>,
    );
    type ChangeRow = (
        i64,
        String,
        i64,
        String,
        String,
        i64,
        i64,
        f64,
        f64,
        f64,
        i64,
        String,
    );
    let drivers: Vec<DriverRow> = with_pool!(db, p => sqlx::query_as(
        "SELECT suite_version, scene, driver_version, runs, median_fps, q1_fps, q3_fps,
                first_seq, audit_runs, audit_holding, audit_busy, audit_verdict
         FROM driver_summary ORDER BY gpu_id, suite_version, scene, driver_version",
    )
    .fetch_all(p)
    .await)
    .expect("driver rows");
    let changes: Vec<ChangeRow> = with_pool!(db, p => sqlx::query_as(
        "SELECT gpu_id, suite_version, scene, from_driver, to_driver, from_runs, to_runs, ratio,
                ci_low, ci_high, to_first_seq, to_first_seen
         FROM driver_changes ORDER BY gpu_id, suite_version, scene, to_driver",
    )
    .fetch_all(p)
    .await)
    .expect("change rows");
    (
        drivers.iter().map(|r| vec![format!("{r:?}")]).collect(),
        changes.iter().map(|r| vec![format!("{r:?}")]).collect(),
    )
}

// The refresh writes only the rows whose figures moved: after inserts, a new driver, deletes
// and more inserts, each followed by a refresh, the cache equals one computed from nothing.
both_engines!(an_incremental_refresh_equals_a_fresh_computation);
async fn an_incremental_refresh_equals_a_fresh_computation(db: Store) {
    seed_verdicts(&db).await;
    db.refresh_derived().await.expect("refresh");
    six_runs(&db, "23.0.4", 1.0, 30).await;
    db.refresh_derived().await.expect("refresh");
    let newer = six_runs(&db, "23.1.9", 0.9, 20).await;
    db.refresh_derived().await.expect("refresh");
    for run in &newer[..4] {
        glperf_server::db::ingest::delete_run(&db, &run.id.to_string())
            .await
            .expect("delete")
            .expect("stored");
    }
    db.refresh_derived().await.expect("refresh");
    six_runs(&db, "24.0.9", 1.2, 10).await;
    db.refresh_derived().await.expect("refresh");
    let incremental = derived_snapshot(&db).await;
    assert!(
        !incremental.1.is_empty(),
        "a change is cached: {incremental:?}"
    );

    // The background refresher's pass after the last commit (200 ms later) must be over before
    // the cache is emptied, or it refills it before the refresh below can.
    tokio::time::sleep(std::time::Duration::from_millis(600)).await;
    glperf_server::with_writer!(&db, p => {
        for table in ["driver_summary", "driver_changes", "derived_state"] {
            sqlx::query(&format!("DELETE FROM {table}")).execute(p).await.expect(table);
        }
    });
    assert!(db.refresh_derived().await.expect("refresh") >= 1);
    assert_eq!(derived_snapshot(&db).await, incremental);
}

// Nobody calls for a refresh here: the server's own background task brings the cached changes
// up to date after the writes, and no read computes or waits for them.
both_engines!(the_background_task_refreshes_the_changes);
async fn the_background_task_refreshes_the_changes(db: Store) {
    for (mesa, gain) in [("23.0.4", 1.0), ("23.1.9", 0.9)] {
        let m = machine(RX6800, "AMD", mesa);
        for k in 0..6i32 {
            let fps: Vec<f64> = CATALOGUE
                .iter()
                .map(|s| {
                    let g = if s.id == 4 { gain } else { 1.0 };
                    100.0 * f64::from(s.id) * g * (1.0 + 0.001 * f64::from(k))
                })
                .collect();
            insert_run(
                &db,
                &run_at(&m, &fps, Utc::now() - Duration::minutes(60 - i64::from(k))),
            )
            .await
            .expect("insert");
        }
    }
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        let v = json(&db, "/api/v1/changes").await;
        if v["changes"].as_array().map(Vec::len) == Some(1) {
            assert_eq!(v["changes"][0]["to_driver"], "23.1.9");
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the change never appeared: {v}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

// The freshness rule itself, without the refresh a delete runs: two GPUs swap one run each (as a
// regroup moves runs), so both keep their run counts, yet both sets of runs changed.
both_engines!(runs_that_move_make_both_gpus_stale_whatever_their_counts);
async fn runs_that_move_make_both_gpus_stale_whatever_their_counts(db: Store) {
    let a = machine(RX6800, "AMD", "23.0.4");
    let b = machine(
        "AMD Radeon RX 7900 XTX (radeonsi, gfx1100, LLVM 15.0.7, DRM 3.49, 6.1.0)",
        "AMD",
        "23.0.4",
    );
    let (ra, rb) = (
        run_at(&a, &[100.0; 7], Utc::now()),
        run_at(&b, &[200.0; 7], Utc::now()),
    );
    insert(&db, &ra).await;
    insert(&db, &rb).await;
    assert_eq!(
        glperf_server::db::derived::stale(&db).await.expect("stale"),
        Vec::<i64>::new()
    );
    glperf_server::with_writer!(&db, p => async {
        let ga: i64 = sqlx::query_scalar("SELECT gpu_id FROM runs WHERE id = $1")
            .bind(ra.id.to_string()).fetch_one(p).await?;
        let gb: i64 = sqlx::query_scalar("SELECT gpu_id FROM runs WHERE id = $1")
            .bind(rb.id.to_string()).fetch_one(p).await?;
        for (id, to) in [(ra.id, gb), (rb.id, ga)] {
            sqlx::query("UPDATE runs SET gpu_id = $1 WHERE id = $2")
                .bind(to).bind(id.to_string()).execute(p).await?;
        }
        let mut stale = glperf_server::db::derived::stale(&db).await?;
        stale.sort_unstable();
        let mut both = vec![ga, gb];
        both.sort_unstable();
        assert_eq!(stale, both, "both GPUs' runs changed; their counts did not");
        Ok::<(), sqlx::Error>(())
    }.await)
    .expect("swap");
}
