//! What each GPU is (`machine.gpu`), on both engines through the real router: a run's facts
//! are kept per GPU (the newest run that had any wins; a run without facts changes nothing; a
//! delete or a move of the run that supplied them falls back to the newest remaining one),
//! served by `/api/v1/gpus`, `/api/v1/gpus/{slug}/scenes`, the pages and their exports, named
//! from the PCI ID database, and shown as "—" where unknown.

mod engines;
#[path = "fixtures/mod.rs"]
mod fixtures;

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use chrono::{Duration, Utc};
use glperf_server::db::Store;
use glperf_server::{app, AppState};
use glperf_shared::gpu::identify_machine;
use glperf_shared::{GpuFacts, Machine, Run};
use http_body_util::BodyExt;
use serde_json::Value;
use std::sync::Once;
use tower::ServiceExt;

const SUITE: &str = "suite-facts-0123456789abcdef";
const GTX480: &str = "NVIDIA GeForce GTX 480/PCIe/SSE2";
const RX6800: &str = "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)";

/// A small `pci.ids` for this test binary (the server reads the real one at start-up).
fn pci_ids() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("pci.ids");
        std::fs::write(
            &path,
            "# test\n10de  NVIDIA Corporation\n\t06c0  GF100 [GeForce GTX 480]\n\
             1002  Advanced Micro Devices, Inc. [AMD/ATI]\n",
        )
        .expect("write pci.ids");
        let ids = glperf_server::pci_ids::install(&path);
        assert_eq!(ids.device(0x10de, 0x06c0), Some("GF100 [GeForce GTX 480]"));
    });
}

async fn send(db: &Store, request: Request<Body>) -> (StatusCode, String) {
    let res = app(AppState { db: db.clone() })
        .oneshot(request)
        .await
        .expect("response");
    let status = res.status();
    let body = res.into_body().collect().await.expect("body").to_bytes();
    (status, String::from_utf8(body.to_vec()).expect("UTF-8"))
}

async fn get(db: &Store, uri: &str) -> String {
    let (status, body) = send(db, Request::get(uri).body(Body::empty()).expect("req")).await;
    assert_eq!(status, StatusCode::OK, "{uri}: {body}");
    body
}

async fn json(db: &Store, uri: &str) -> Value {
    serde_json::from_str(&get(db, uri).await).expect("JSON")
}

async fn post(db: &Store, body: String) -> (StatusCode, Value) {
    let (status, body) = send(
        db,
        Request::post("/api/v1/runs")
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body))
            .expect("req"),
    )
    .await;
    (status, serde_json::from_str(&body).expect("JSON answer"))
}

async fn submit(db: &Store, run: &Run) {
    let (status, body) = post(db, serde_json::to_string(run).expect("JSON")).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
}

fn machine(renderer: &str, vendor: &str, gl_version: &str, gpu: Option<GpuFacts>) -> Machine {
    Machine {
        gl_version: gl_version.to_owned(),
        gpu,
        ..fixtures::machine(renderer, vendor)
    }
}

fn gtx480(driver: &str, facts: Option<GpuFacts>) -> Machine {
    machine(
        GTX480,
        "NVIDIA Corporation",
        &format!("4.6.0 NVIDIA {driver}"),
        facts,
    )
}

fn thesis_facts() -> GpuFacts {
    GpuFacts {
        pci_vendor_id: Some(0x10de),
        pci_device_id: Some(0x06c0),
        pci_revision: Some(0xa3),
        vram_mb: Some(1536),
        max_core_clock_mhz: Some(700),
        max_gl_version: Some("4.6".into()),
        max_glsl_version: Some("4.60".into()),
    }
}

fn run(m: &Machine, fps: f64, minutes_ago: i64) -> Run {
    let scenes = glperf_shared::scenes::CATALOGUE
        .iter()
        .map(|s| fixtures::measured_scene(s.id, fps, Vec::new()))
        .collect();
    fixtures::run(
        m.clone(),
        SUITE,
        scenes,
        Utc::now() - Duration::minutes(minutes_ago),
    )
}

/// The `/api/v1/gpus` entry of `slug`.
async fn entry(db: &Store, slug: &str) -> Value {
    let list = json(db, "/api/v1/gpus").await;
    list["gpus"]
        .as_array()
        .expect("gpus")
        .iter()
        .find(|g| g["slug"] == slug)
        .cloned()
        .unwrap_or_else(|| panic!("{slug} not in {list}"))
}

both_engines!(facts_are_kept_per_gpu_and_shown_everywhere);
async fn facts_are_kept_per_gpu_and_shown_everywhere(db: Store) {
    pci_ids();
    let old = gtx480("390.157", Some(thesis_facts()));
    let nvidia = identify_machine(&old);
    let first = run(&old, 300.0, 50);
    submit(&db, &first).await;
    // A later run of an older agent, without facts: the facts stay those of the first.
    let without = run(&gtx480("390.157", None), 310.0, 40);
    submit(&db, &without).await;
    // A GPU no run of which said anything.
    let amd_machine = machine(RX6800, "AMD", "4.6 (Core Profile) Mesa 23.2.1", None);
    let amd = identify_machine(&amd_machine);
    submit(&db, &run(&amd_machine, 200.0, 30)).await;

    let e = entry(&db, &nvidia.slug).await;
    let f = &e["facts"];
    assert_eq!(f["pci_vendor_id"], 0x10de, "{e}");
    assert_eq!(f["pci_device_id"], 0x06c0);
    assert_eq!(f["pci_revision"], 0xa3);
    assert_eq!(f["vram_mb"], 1536);
    assert_eq!(f["max_core_clock_mhz"], 700);
    assert_eq!(f["max_gl_version"], "4.6");
    assert_eq!(f["max_glsl_version"], "4.60");
    assert_eq!(f["driver_version"], "390.157");
    assert_eq!(f["pci_vendor_name"], "NVIDIA Corporation");
    assert_eq!(f["pci_device_name"], "GF100 [GeForce GTX 480]");
    assert!(f["reported_at"]
        .as_str()
        .is_some_and(|t| t.starts_with("20")));
    assert_eq!(entry(&db, &amd.slug).await["facts"], Value::Null);
    let scenes = json(&db, &format!("/api/v1/gpus/{}/scenes", nvidia.slug)).await;
    assert_eq!(scenes["facts"], *f);
    let scenes = json(&db, &format!("/api/v1/gpus/{}/scenes", amd.slug)).await;
    assert_eq!(scenes["facts"], Value::Null);

    // Pages: thesis-style facts where known, "—" where not, never guessed.
    let page = get(&db, &format!("/gpus/{}", nvidia.slug)).await;
    for want in [
        "700 MHz",
        "1.5 GB",
        "4.6 core (GLSL 4.60)",
        "GF100 [GeForce GTX 480]",
        "10de:06c0 rev a3",
        "driver 390.157",
    ] {
        assert!(page.contains(want), "{want} missing from the GPU page");
    }
    let page = get(&db, &format!("/gpus/{}", amd.slug)).await;
    assert!(
        page.contains(r#"<dd class="fact-clock">—</dd>"#)
            && page.contains(r#"<dd class="fact-vram">—</dd>"#)
            && page.contains(r#"<dd class="fact-pci">—</dd>"#),
        "the AMD page must show unknown facts as —"
    );
    assert!(page.contains("No run of this GPU reported what it is"));
    let index = get(&db, "/").await;
    let row = |slug: &str| {
        let start = index.find(&format!(r#"data-gpu="{slug}""#)).expect("row");
        let end = index[start..].find("</tr>").expect("row end") + start;
        index[start..end].to_owned()
    };
    let nv_row = row(&nvidia.slug);
    assert!(
        nv_row.contains("700 MHz") && nv_row.contains("1.5 GB"),
        "{nv_row}"
    );
    assert!(nv_row.contains("10de:06c0"), "{nv_row}");
    let amd_row = row(&amd.slug);
    assert_eq!(amd_row.matches('—').count(), 4, "{amd_row}");
    assert!(index.contains(">Clock<") && index.contains(">First seen<"));
    let scene_page = get(&db, "/scenes/1").await;
    assert!(scene_page.contains("700 MHz") && scene_page.contains("FPS against"));
    // Sorted by clock, fastest first: the GPU with a clock before the one without.
    let by_clock = get(&db, "/?sort=clock&dir=desc").await;
    assert!(
        by_clock.find(&format!(r#"data-gpu="{}""#, nvidia.slug))
            < by_clock.find(&format!(r#"data-gpu="{}""#, amd.slug)),
        "sorted by clock"
    );

    // Exports: one column per fact, same names.
    let csv = get(&db, "/?format=csv").await;
    let rows = glperf_server::web::table::parse_csv(&csv);
    let col = |name: &str| {
        rows[0]
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name}: {:?}", rows[0]))
    };
    let nv = rows
        .iter()
        .find(|r| r.contains(&nvidia.slug))
        .expect("NVIDIA row");
    assert_eq!(nv[col("pci_device_id")], "1728");
    assert_eq!(nv[col("vram_mb")], "1536");
    assert_eq!(nv[col("max_core_clock_mhz")], "700");
    assert_eq!(nv[col("max_gl_version")], "4.6");
    assert_eq!(nv[col("driver_version")], "390.157");
    let am = rows
        .iter()
        .find(|r| r.contains(&amd.slug))
        .expect("AMD row");
    assert_eq!(am[col("vram_mb")], "");
    let exported = json(&db, &format!("/gpus/{}?format=json", nvidia.slug)).await;
    assert_eq!(exported[0]["max_glsl_version"], "4.60", "{exported}");
    assert_eq!(exported[0]["pci_vendor_id"], 0x10de);
    let exported = json(&db, "/scenes/1?format=json").await;
    let amd_export = exported
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["slug"] == amd.slug)
        .expect("AMD");
    assert_eq!(amd_export["vram_mb"], Value::Null);

    // The chart of FPS against VRAM plots the one GPU that said, and counts the other.
    let chart = get(&db, "/scenes/1?fact=vram").await;
    assert!(chart.contains(r#"id="chart-fact-vram""#), "no chart");
    assert!(
        chart.contains("1 GPU plotted; 1 measured GPU left out"),
        "left-out count"
    );
    let chart = get(&db, "/scenes/1?fact=clock").await;
    assert!(chart.contains(r#"id="chart-fact-clock""#));

    // A newer run with facts wins whole (a newer driver that gives a higher clock).
    let newer_facts = GpuFacts {
        max_core_clock_mhz: Some(1401),
        ..thesis_facts()
    };
    let newer = run(&gtx480("550.54.14", Some(newer_facts)), 320.0, 20);
    submit(&db, &newer).await;
    let f = entry(&db, &nvidia.slug).await["facts"].clone();
    assert_eq!(
        (f["max_core_clock_mhz"].clone(), f["driver_version"].clone()),
        (Value::from(1401), Value::from("550.54.14"))
    );

    // Deleting the run that supplied them falls back to the newest remaining run with facts;
    // deleting that one too leaves none (the run in between has none).
    let deleted = glperf_server::db::ingest::delete_run(&db, &newer.id.to_string())
        .await
        .expect("delete");
    assert!(deleted.is_some());
    let f = entry(&db, &nvidia.slug).await["facts"].clone();
    assert_eq!(
        (f["max_core_clock_mhz"].clone(), f["driver_version"].clone()),
        (Value::from(700), Value::from("390.157"))
    );
    glperf_server::db::ingest::delete_run(&db, &first.id.to_string())
        .await
        .expect("delete");
    assert_eq!(entry(&db, &nvidia.slug).await["facts"], Value::Null);
    let page = get(&db, &format!("/gpus/{}", nvidia.slug)).await;
    assert!(page.contains(r#"<dd class="fact-clock">—</dd>"#));

    // A run moved to another GPU row (as a regroup does) takes its facts along.
    let moved = run(&gtx480("550.54.14", Some(thesis_facts())), 330.0, 10);
    submit(&db, &moved).await;
    assert_eq!(entry(&db, &nvidia.slug).await["facts"]["vram_mb"], 1536);
    let amd_id: i64 = glperf_server::with_pool!(&db, p => sqlx::query_scalar(
        "SELECT id FROM gpus WHERE slug = $1"
    )
    .bind(&amd.slug)
    .fetch_one(p)
    .await)
    .expect("AMD id");
    glperf_server::with_writer!(&db, p => sqlx::query("UPDATE runs SET gpu_id = $1 WHERE id = $2")
        .bind(amd_id)
        .bind(moved.id.to_string())
        .execute(p)
        .await
        .map(|_| ()))
    .expect("move the run");
    assert_eq!(entry(&db, &nvidia.slug).await["facts"], Value::Null);
    assert_eq!(entry(&db, &amd.slug).await["facts"]["vram_mb"], 1536);
    let sources = glperf_server::db::facts::sources(&db)
        .await
        .expect("sources");
    assert_eq!(sources.len(), 1, "{sources:?}");
    assert_eq!(sources[0].0, amd_id);
}

both_engines!(facts_out_of_bounds_are_refused_with_their_field);
async fn facts_out_of_bounds_are_refused_with_their_field(db: Store) {
    let bad = GpuFacts {
        vram_mb: Some(0),
        pci_device_id: Some(0x1_0000),
        max_gl_version: Some("4.6.0".into()),
        ..thesis_facts()
    };
    let (status, body) = post(
        &db,
        serde_json::to_string(&run(&gtx480("390.157", Some(bad)), 300.0, 5)).expect("JSON"),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let fields: Vec<&str> = body["error"]["fields"]
        .as_array()
        .expect("fields")
        .iter()
        .filter_map(|f| f["field"].as_str())
        .collect();
    assert_eq!(
        fields,
        [
            "machine.gpu.pci_device_id",
            "machine.gpu.vram_mb",
            "machine.gpu.max_gl_version"
        ],
        "{body}"
    );
    // An old agent's body (no machine.gpu at all) is still taken, and a partial one too.
    submit(&db, &run(&gtx480("390.157", None), 300.0, 4)).await;
    let mut value = serde_json::to_value(run(&gtx480("390.157", None), 301.0, 3)).expect("JSON");
    value["machine"]["gpu"] = serde_json::json!({"max_gl_version": "4.6"});
    let (status, body) = post(&db, value.to_string()).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let slug = identify_machine(&gtx480("390.157", None)).slug;
    let f = entry(&db, &slug).await["facts"].clone();
    assert_eq!(f["max_gl_version"], "4.6");
    assert_eq!(f["vram_mb"], Value::Null);
}

/// The OpenAPI document names the facts as served and as submitted, with the bounds.
#[tokio::test]
async fn the_openapi_document_describes_the_facts() {
    let doc = serde_json::to_value(glperf_server::api::openapi()).expect("JSON");
    let schemas = &doc["components"]["schemas"];
    let stored = &schemas["StoredGpuFacts"]["properties"];
    let submitted = &schemas["GpuFacts"]["properties"];
    for field in [
        "pci_vendor_id",
        "pci_device_id",
        "pci_revision",
        "vram_mb",
        "max_core_clock_mhz",
        "max_gl_version",
        "max_glsl_version",
    ] {
        assert!(stored.get(field).is_some(), "StoredGpuFacts.{field}");
        assert!(submitted.get(field).is_some(), "GpuFacts.{field}");
    }
    assert!(stored.get("driver_version").is_some());
    assert_eq!(submitted["vram_mb"]["maximum"], 1_048_576);
    assert_eq!(submitted["max_core_clock_mhz"]["maximum"], 10_000);
    let text = doc.to_string();
    assert!(
        text.contains("#/components/schemas/StoredGpuFacts"),
        "not referenced"
    );
    assert!(
        text.contains("#/components/schemas/GpuFacts"),
        "not referenced"
    );
}
