//! Helpers shared by the API, round-trip and restart tests: hand-made runs whose numbers the
//! tests control exactly, and a one-call way to send a request through the router.
#![allow(dead_code)]

use axum::body::Body;
use axum::http::{header, HeaderMap, Method, Request, StatusCode};
use axum::Router;
use chrono::{TimeZone, Utc};
use glperf_server::{app, AppState};
use glperf_shared::{ErrorPoint, TimingSource};
use glperf_shared::{FrameStats, ImageInfo, Machine, Run, SceneResult, SceneStatus, Settings};
use http_body_util::BodyExt;
use sqlx::SqlitePool;
use tower::ServiceExt;
use uuid::Uuid;

pub const GTX480: &str = "NVIDIA GeForce GTX 480/PCIe/SSE2";
pub const LLVMPIPE: &str = "llvmpipe (LLVM 15.0.6, 256 bits)";
pub const SUITE_A: &str = "suite-a-0123456789abcdef";
pub const SUITE_B: &str = "suite-b-fedcba9876543210";

/// A measured scene at `fps`, with frame statistics consistent with it.
pub fn ok_scene(scene: u8, fps: f64) -> SceneResult {
    let ms = 1000.0 / fps;
    SceneResult {
        scene,
        status: SceneStatus::Ok,
        error: None,
        frames: (fps * 2.0).ceil() as u64,
        measured_s: 2.0,
        fps,
        timing_source: TimingSource::GpuTimer,
        frame_ms: Some(FrameStats {
            mean: ms,
            median: ms,
            p1: ms * 0.9,
            p99: ms * 1.2,
            min: ms * 0.8,
            max: ms * 1.5,
            stddev: ms * 0.05,
        }),
        ci95_ms: ms * 0.01,
        rel_ci95: 0.01,
        effective_samples: 100.0,
        fps_1pct_low: 1000.0 / (ms * 1.2),
        compile_ms: 12.5,
        error_vs_time: vec![ErrorPoint {
            t_s: 1.0,
            frames: fps as u64,
            mean_ms: ms,
            rel_ci95: 0.02,
        }],
        image: Some(ImageInfo {
            sha256: "ab".repeat(32),
            nonfinite_pixels: 0,
        }),
    }
}

/// A scene whose program did not compile.
pub fn failed_scene(scene: u8) -> SceneResult {
    SceneResult {
        scene,
        status: SceneStatus::CompileFailed,
        error: Some("0:12(3): error: syntax error".to_owned()),
        frames: 0,
        measured_s: 0.0,
        fps: 0.0,
        timing_source: TimingSource::GpuTimer,
        frame_ms: None,
        ci95_ms: 0.0,
        rel_ci95: 0.0,
        effective_samples: 0.0,
        fps_1pct_low: 0.0,
        compile_ms: 3.0,
        error_vs_time: Vec::new(),
        image: None,
    }
}

/// A run on `renderer` of `suite` with the given scenes.
pub fn run_with(renderer: &str, suite: &str, scenes: Vec<SceneResult>) -> Run {
    Run {
        schema_version: glperf_shared::SCHEMA_VERSION,
        id: Uuid::new_v4(),
        agent_version: "0.1.0".to_owned(),
        suite_version: suite.to_owned(),
        started_at: Utc
            .with_ymd_and_hms(2026, 1, 2, 3, 4, 5)
            .single()
            .expect("valid date"),
        machine: Machine {
            gl_vendor: if renderer.starts_with("llvmpipe") {
                "Mesa".to_owned()
            } else {
                "NVIDIA Corporation".to_owned()
            },
            gl_renderer: renderer.to_owned(),
            gl_version: "4.6.0 NVIDIA 535.183.01".to_owned(),
            glsl_version: "4.60 NVIDIA".to_owned(),
            context: "egl-device surfaceless, GL 3.3 core".to_owned(),
            os: "Debian GNU/Linux 12".to_owned(),
            kernel: "6.1.0-18-amd64".to_owned(),
            cpu: "AMD Ryzen 7 5800X".to_owned(),
            cpu_cores: 16,
            memory_mb: 32_768,
        },
        settings: Settings {
            width: 700,
            height: 700,
            target_rel_error: 0.01,
            min_time_s: 2.0,
            max_time_s: 30.0,
        },
        scenes,
        check: None,
        quality: None,
    }
}

/// A run with all five scenes, scene `n` at `fps[n - 1]`.
pub fn run_fps(renderer: &str, suite: &str, fps: [f64; 5]) -> Run {
    run_with(
        renderer,
        suite,
        (1..=5)
            .map(|n| ok_scene(n, fps[usize::from(n) - 1]))
            .collect(),
    )
}

pub fn sample_run() -> Run {
    run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0])
}

/// A response, its body parsed as JSON (`Null` when it is not JSON).
pub struct Reply {
    pub status: StatusCode,
    pub headers: HeaderMap,
    pub json: serde_json::Value,
    pub text: String,
}

pub async fn send(router: &Router, request: Request<Body>) -> Reply {
    let response = router
        .clone()
        .oneshot(request)
        .await
        .expect("the router is infallible");
    let status = response.status();
    let headers = response.headers().clone();
    let bytes = response
        .into_body()
        .collect()
        .await
        .expect("body")
        .to_bytes();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let json = serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null);
    Reply {
        status,
        headers,
        json,
        text,
    }
}

pub fn router(pool: &SqlitePool) -> Router {
    app(AppState { db: pool.clone() })
}

pub async fn get(router: &Router, uri: &str) -> Reply {
    send(
        router,
        Request::builder()
            .uri(uri)
            .body(Body::empty())
            .expect("request"),
    )
    .await
}

pub async fn post_raw(router: &Router, content_type: Option<&str>, body: Vec<u8>) -> Reply {
    let mut request = Request::builder().method(Method::POST).uri("/api/v1/runs");
    if let Some(ct) = content_type {
        request = request.header(header::CONTENT_TYPE, ct);
    }
    send(router, request.body(Body::from(body)).expect("request")).await
}

pub async fn post_run(router: &Router, run: &Run) -> Reply {
    post_raw(
        router,
        Some("application/json"),
        serde_json::to_vec(run).expect("serialises"),
    )
    .await
}

/// Rows in runs, scene_results, gpu_scene_summary, gpus, suites.
pub async fn counts(pool: &SqlitePool) -> [i64; 5] {
    glperf_server::db::api::row_counts(pool)
        .await
        .expect("counts")
}
