//! The pages in a real browser: headless Chromium (Debian's package) loads `/`, `/scenes/1`,
//! `/compare?...` (linear and log axis, ratios with their intervals), `/changes`, a GPU's page
//! and the 2012 reference from the real server on a seeded SQLite file, with JavaScript on. The test
//! asserts that the DOM after scripts ran has the SVG charts with the expected number of bars,
//! that the browser logged no console message (a CSP violation or a script error is logged
//! there), that every request the page made succeeded, and saves a screenshot of each page in
//! `ci-artifacts/` for people to look at.
//!
//! Without Chromium the test is skipped with a message, unless `CI` is set: then it fails.

mod common_web;

use axum::extract::Request;
use axum::middleware::{self, Next};
use axum::response::Response;
use common_web::*;
use glperf_server::{app, open_database, AppState};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const CHROMIUM: &str = "/usr/bin/chromium";

/// A chart's element id and the number of bars it must have.
type ChartBars = (String, usize);

/// Flags that keep Chromium from talking to anything but our server.
const QUIET: &[&str] = &[
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--disable-breakpad",
    "--disable-features=Translate,OptimizationHints,MediaRouter,AutofillServerCommunication",
    "--metrics-recording-only",
    "--no-default-browser-check",
    "--no-first-run",
    "--hide-scrollbars",
    "--enable-logging=stderr",
    "--v=0",
];

struct Output {
    stdout: String,
    stderr: String,
}

/// Runs Chromium with `args` on `url`, killing it after a minute.
fn chromium(profile: &Path, args: &[String], url: &str) -> Output {
    let dir = tempfile::tempdir().expect("temp dir");
    let out_path = dir.path().join("stdout");
    let err_path = dir.path().join("stderr");
    let mut child = Command::new(CHROMIUM)
        .args(QUIET)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).expect("stdout file"))
        .stderr(std::fs::File::create(&err_path).expect("stderr file"))
        .spawn()
        .expect("start chromium");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait for chromium") {
            let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
            assert!(
                status.success(),
                "chromium failed on {url}: {status}\n{stderr}"
            );
            break;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("chromium did not finish {url} within 60 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Output {
        stdout: std::fs::read_to_string(&out_path).expect("read stdout"),
        stderr: std::fs::read_to_string(&err_path).expect("read stderr"),
    }
}

/// Console messages Chromium logged (`INFO:CONSOLE:...] "message", source: ...`).
fn console_messages(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.contains(":CONSOLE")).collect()
}

fn svg_bars(dom: &str, id: &str) -> usize {
    let needle = format!("id=\"{id}\"");
    let Some(at) = dom.find(&needle) else {
        panic!("chart {id} missing from the DOM");
    };
    let end = at + dom[at..].find("</svg>").expect("svg closed");
    dom[at..end].matches("<rect class=\"bar").count()
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_render_in_headless_chromium() {
    if !Path::new(CHROMIUM).exists() {
        if std::env::var_os("CI").is_some() {
            panic!("{CHROMIUM} is missing: CI must install Debian's chromium package");
        }
        eprintln!(
            "SKIPPED: {CHROMIUM} not found; install it (apt-get install chromium) to run the \
             browser test"
        );
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let url = format!("sqlite://{}", dir.path().join("glperf.db").display());
    let db = open_database(&url).await.expect("open database");
    seed_many(&db).await;
    seed_driver_step(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let rx = slug_of(&db, RX6800).await;
    let llvm = slug_of(&db, LLVMPIPE).await;
    let run_id: String = sqlx::query_scalar("SELECT id FROM runs ORDER BY seq DESC LIMIT 1")
        .fetch_one(db.as_sqlite().expect("SQLite"))
        .await
        .expect("a run");

    // Every request the browser makes, with its status.
    let seen: Arc<Mutex<Vec<(String, u16)>>> = Arc::default();
    let log = seen.clone();
    let router = app(AppState { db: db.clone() }).layer(middleware::from_fn(
        move |req: Request, next: Next| {
            let log = log.clone();
            async move {
                let path = req.uri().path().to_owned();
                let res: Response = next.run(req).await;
                log.lock().expect("log").push((path, res.status().as_u16()));
                res
            }
        },
    ));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("address");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(async move {
        axum::serve(listener, router)
            .with_graceful_shutdown(async {
                let _ = stopped.await;
            })
            .await
    });

    let artifacts = workspace_root().join("ci-artifacts");
    std::fs::create_dir_all(&artifacts).expect("ci-artifacts");
    let compare = format!("/compare?gpu={gtx}&gpu={rx}&gpu={llvm}");
    let pages: Vec<(&str, String, Vec<ChartBars>)> = vec![
        (
            "index",
            "/".to_owned(),
            expected_bars(&db, |n| format!("chart-scene-{n}")).await,
        ),
        (
            "scene-1",
            "/scenes/1".to_owned(),
            vec![("chart-scene-1".to_owned(), measured_gpus(&db, 1).await)],
        ),
        (
            "scene-4",
            "/scenes/4".to_owned(),
            vec![("chart-scene-4".to_owned(), measured_gpus(&db, 4).await)],
        ),
        (
            "compare",
            compare,
            glperf_shared::scenes::ids()
                .map(|n| (format!("chart-scene-{n}"), if n == 3 { 2 } else { 3 }))
                .collect(),
        ),
        (
            "compare-log",
            format!("/compare?gpu={gtx}&gpu={rx}&gpu={llvm}&scale=log"),
            Vec::new(),
        ),
        ("changes", "/changes".to_owned(), Vec::new()),
        ("gpu-rx6800", format!("/gpus/{rx}"), Vec::new()),
        ("run", format!("/runs/{run_id}"), Vec::new()),
        (
            "thesis-2012",
            "/reference/thesis-2012".to_owned(),
            (1..=5).map(|n| (format!("chart-thesis-{n}"), 12)).collect(),
        ),
    ];
    for (name, path, charts) in pages {
        let url = format!("http://{addr}{path}");
        let profile = tempfile::tempdir().expect("profile dir");
        let p = profile.path().to_path_buf();
        let u = url.clone();
        let dom = tokio::task::spawn_blocking(move || chromium(&p, &["--dump-dom".to_owned()], &u))
            .await
            .expect("chromium thread");
        assert!(
            console_messages(&dom.stderr).is_empty(),
            "{name}: console messages: {:?}",
            console_messages(&dom.stderr)
        );
        // app.js ran: it marks the document.
        assert!(
            dom.stdout.contains("<html lang=\"en\" class=\"js\">"),
            "{name}: app.js did not run"
        );
        for (id, expected) in &charts {
            assert_eq!(svg_bars(&dom.stdout, id), *expected, "{name}: bars in {id}");
        }
        if name.starts_with("compare") {
            assert!(
                dom.stdout.contains("95% CI"),
                "{name}: ratios with intervals"
            );
        }
        if name == "compare-log" {
            assert!(dom.stdout.contains("data-scale=\"log\""), "log axis shown");
        }
        if name == "changes" {
            assert!(
                dom.stdout.matches("<tr data-gpu=").count() >= 1,
                "the seeded driver step is listed"
            );
        }
        if name == "gpu-rx6800" {
            assert!(
                dom.stdout.contains("id=\"chart-drivers\""),
                "per-driver chart"
            );
            assert!(
                dom.stdout.contains("id=\"chart-quality-4\""),
                "quality chart"
            );
            assert!(dom.stdout.contains("id=\"chart-history\""), "history chart");
        }
        let shot = artifacts.join(format!("{name}.png"));
        let _ = std::fs::remove_file(&shot);
        let p = profile.path().to_path_buf();
        // The GPU page is long; the others fit the standard 1280×2000.
        let height = if name.starts_with("gpu") { 3400 } else { 2000 };
        let args = vec![
            format!("--screenshot={}", shot.display()),
            format!("--window-size=1280,{height}"),
        ];
        let out = tokio::task::spawn_blocking(move || chromium(&p, &args, &url))
            .await
            .expect("chromium thread");
        assert!(
            console_messages(&out.stderr).is_empty(),
            "{name}: console messages: {:?}",
            console_messages(&out.stderr)
        );
        let png = std::fs::read(&shot).expect("screenshot written");
        assert!(png.starts_with(b"\x89PNG"), "{name}: not a PNG");
        assert!(png.len() > 10_000, "{name}: screenshot suspiciously small");
    }

    let seen = seen.lock().expect("log").clone();
    for asset in ["/static/app.css", "/static/app.js"] {
        assert!(
            seen.iter().any(|(p, _)| p == asset),
            "{asset} never requested"
        );
    }
    let failed: Vec<_> = seen.iter().filter(|(_, s)| *s >= 400).collect();
    assert!(failed.is_empty(), "requests that failed: {failed:?}");

    let _ = stop.send(());
    server.await.expect("server task").expect("server");
}

/// Six more runs of the RX 6800 in the new suite: three on Mesa 24.0.9 and three on 24.1.0,
/// 15% faster, both with a tight spread, so `/changes` has a step to show.
async fn seed_driver_step(db: &glperf_server::db::Store) {
    let t0 = chrono::Utc::now() - chrono::Duration::days(1);
    let mut k = 0;
    for (mesa, gain) in [("24.0.9", 1.0), ("24.1.0", 1.15)] {
        for f in [0.995, 1.0, 1.005] {
            k += 1;
            let scenes = glperf_shared::scenes::ids()
                .map(|n| ok_scene(n, RX6800_FPS[usize::from(n) - 1] * gain * f))
                .collect();
            let mut r = run(
                RX6800,
                "AMD",
                SUITE_NEW,
                scenes,
                t0 + chrono::Duration::hours(k),
            );
            r.machine.gl_version = format!("4.6 (Core Profile) Mesa {mesa}");
            insert(db, &r).await;
        }
    }
}

/// Expected bars of each scene chart on `/`: every GPU with a median in that scene.
async fn expected_bars(
    db: &glperf_server::db::Store,
    id: impl Fn(i64) -> String,
) -> Vec<ChartBars> {
    let mut v = Vec::new();
    for n in glperf_shared::scenes::ids().map(i64::from) {
        v.push((id(n), measured_gpus(db, n).await));
    }
    v
}
