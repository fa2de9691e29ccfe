//! Helpers shared by the API, round-trip and restart tests: hand-made runs whose numbers the
//! tests control exactly, a one-call way to send a request through the router, and a real
//! server on a TCP port.
#![allow(dead_code)]

#[path = "../fixtures/mod.rs"]
mod fixtures;

use axum::body::Body;
use axum::http::{header, HeaderMap, Method, Request, StatusCode};
use axum::Router;
use chrono::{TimeZone, Utc};
// Not every test that includes this module names both.
#[allow(unused_imports)]
pub use fixtures::{GTX480, LLVMPIPE};
use glperf_server::db::Store;
use glperf_server::{app, app_with, serve_with, AppState, Options};
use glperf_shared::scenes::SCENE_COUNT;
use glperf_shared::{ErrorPoint, Run, SceneResult, SceneStatus};
use http_body_util::BodyExt;
use serde_json::Value;
use std::sync::{Arc, Mutex};
use tower::ServiceExt;

pub const SUITE_A: &str = "suite-a-0123456789abcdef";
pub const SUITE_B: &str = "suite-b-fedcba9876543210";

/// A measured scene at `fps`, with frame statistics consistent with it and one error point.
pub fn ok_scene(scene: u8, fps: f64) -> SceneResult {
    let error = ErrorPoint {
        t_s: 1.0,
        frames: fps as u64,
        mean_ms: 1000.0 / fps,
        rel_ci95: 0.02,
    };
    fixtures::measured_scene(scene, fps, vec![error])
}

/// A scene whose program did not compile.
pub fn failed_scene(scene: u8) -> SceneResult {
    fixtures::failed_scene(
        scene,
        SceneStatus::CompileFailed,
        "0:12(3): error: syntax error",
    )
}

/// A run on `renderer` of `suite` with the given scenes.
pub fn run_with(renderer: &str, suite: &str, scenes: Vec<SceneResult>) -> Run {
    let vendor = if renderer.starts_with("llvmpipe") {
        "Mesa"
    } else {
        "NVIDIA Corporation"
    };
    let started_at = Utc
        .with_ymd_and_hms(2026, 1, 2, 3, 4, 5)
        .single()
        .expect("valid date");
    fixtures::run(
        fixtures::machine(renderer, vendor),
        suite,
        scenes,
        started_at,
    )
}

/// A run with every scene of the catalogue, scene `n` at `fps[n - 1]`.
pub fn run_fps(renderer: &str, suite: &str, fps: [f64; SCENE_COUNT]) -> Run {
    run_with(
        renderer,
        suite,
        glperf_shared::scenes::ids()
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

pub fn router(pool: &Store) -> Router {
    app(AppState { db: pool.clone() })
}

/// The router with the given tokens and limits.
pub fn router_with(pool: &Store, options: &Options) -> Router {
    app_with(AppState { db: pool.clone() }, options)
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

/// POSTs `value` as a JSON run, whatever shape it has.
pub async fn post_value(router: &Router, value: &Value) -> Reply {
    post_raw(
        router,
        Some("application/json"),
        value.to_string().into_bytes(),
    )
    .await
}

pub async fn post_run(router: &Router, run: &Run) -> Reply {
    post_raw(
        router,
        Some("application/json"),
        serde_json::to_vec(run).expect("serialises"),
    )
    .await
}

/// A server on `127.0.0.1:0` over `db`, bound before it is spawned, so it accepts from the
/// first request (no sleeps).
pub struct TcpServer {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl TcpServer {
    pub async fn start(db: &Store) -> TcpServer {
        TcpServer::start_with(db, Options::default()).await
    }

    /// A server with the given tokens and limits.
    pub async fn start_with(db: &Store, options: Options) -> TcpServer {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let base = format!("http://{}", listener.local_addr().expect("addr"));
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(serve_with(
            listener,
            AppState { db: db.clone() },
            options,
            async move {
                let _ = stopped.await;
            },
        ));
        TcpServer { base, stop, task }
    }

    /// `host:port` of the server.
    pub fn addr(&self) -> &str {
        self.base.trim_start_matches("http://")
    }

    /// Shuts the server down gracefully and waits until it has.
    pub async fn stop(self) {
        self.stop.send(()).expect("server still running");
        self.task.await.expect("join").expect("clean shutdown");
    }

    /// POSTs `run` as JSON to `/api/v1/runs`.
    pub async fn post_run(&self, client: &reqwest::Client, run: &Run) -> reqwest::Response {
        client
            .post(format!("{}/api/v1/runs", self.base))
            .json(run)
            .send()
            .await
            .expect("POST")
    }

    /// GETs `path` and parses the body as JSON.
    pub async fn get_json(&self, client: &reqwest::Client, path: &str) -> Value {
        client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .expect("GET")
            .json()
            .await
            .expect("json")
    }
}

/// Rows in runs, scene_results, gpu_scene_summary, gpus, suites.
pub async fn counts(pool: &Store) -> [i64; 5] {
    glperf_server::db::api::row_counts(pool)
        .await
        .expect("counts")
}

/// A log writer that keeps what it is given, for [`capture_logs`].
struct Logs(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Logs {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("log").extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Keeps what this thread logs (INFO and above) while the guard lives; read it with
/// [`logged`].
pub fn capture_logs() -> (tracing::subscriber::DefaultGuard, Arc<Mutex<Vec<u8>>>) {
    let buf = Arc::new(Mutex::new(Vec::new()));
    let writer = buf.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || Logs(writer.clone()))
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .finish();
    (tracing::subscriber::set_default(subscriber), buf)
}

/// What [`capture_logs`] has kept so far.
pub fn logged(buf: &Arc<Mutex<Vec<u8>>>) -> String {
    String::from_utf8_lossy(&buf.lock().expect("log")).into_owned()
}
