//! Two `glperf-server` processes on one PostgreSQL database take submissions from 16 clients at
//! once: every acknowledged run is stored once, and every summary equals what
//! `rebuild_summaries` computes from scratch afterwards (no update lost between processes).

mod api_support;
mod engines;

use api_support::*;
use glperf_server::db::ingest::rebuild_summaries;
use glperf_server::with_pool;
use glperf_shared::Run;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(url: &str) -> (Server, String) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let child = Command::new(env!("CARGO_BIN_EXE_glperf-server"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--database", url])
        .args(["--post-rate", "0"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("start glperf-server");
    (Server(child), format!("http://127.0.0.1:{port}"))
}

async fn wait_healthy(client: &reqwest::Client, base: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(r) = client.get(format!("{base}/healthz")).send().await {
            if r.status().is_success() {
                return;
            }
        }
        assert!(Instant::now() < deadline, "{base} did not come up");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn summaries(db: &glperf_server::db::Store) -> Vec<String> {
    glperf_server::db::ingest::summary_snapshot(db)
        .await
        .expect("summaries")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_servers_one_postgres_lose_no_update() {
    let Some(db) = engines::postgres().await else {
        return;
    };
    let url = db.url();
    let (_a, base_a) = start(&url);
    let (_b, base_b) = start(&url);
    let client = reqwest::Client::new();
    wait_healthy(&client, &base_a).await;
    wait_healthy(&client, &base_b).await;

    // Three GPUs only, so both processes update the same summary groups all the time, and
    // groups grow past the size where quantiles move incrementally.
    let renderers = [
        GTX480,
        LLVMPIPE,
        "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7)",
    ];
    let per_client = 15;
    let mut tasks = Vec::new();
    for c in 0..16 {
        let base = if c % 2 == 0 {
            base_a.clone()
        } else {
            base_b.clone()
        };
        let client = client.clone();
        tasks.push(tokio::spawn(async move {
            let mut ids = Vec::new();
            for i in 0..per_client {
                let k = (c * per_client + i) as f64;
                let renderer = renderers[(c + i) % renderers.len()];
                let fps = [
                    10.0 + k % 17.0,
                    100.0 + k % 31.0,
                    50.0 + k % 7.0,
                    40.0 + k % 13.0,
                    5.0 + k % 3.0,
                ];
                let run: Run = run_fps(renderer, SUITE_A, fps);
                let r = client
                    .post(format!("{base}/api/v1/runs"))
                    .json(&run)
                    .send()
                    .await
                    .expect("POST");
                assert_eq!(r.status(), 201, "{}", r.text().await.unwrap_or_default());
                ids.push(run.id);
            }
            ids
        }));
    }
    let mut acknowledged = 0;
    for t in tasks {
        acknowledged += t.await.expect("client").len();
    }
    assert_eq!(acknowledged, 16 * per_client);
    assert_eq!(counts(&db.store).await[0], acknowledged as i64);

    let incremental = summaries(&db.store).await;
    assert_eq!(incremental.len(), renderers.len() * 5);
    rebuild_summaries(&db.store).await.expect("rebuild");
    assert_eq!(summaries(&db.store).await, incremental);
    let runs_in_summaries: i64 = with_pool!(&db.store, p => sqlx::query_scalar(
        "SELECT CAST(SUM(runs) AS BIGINT) FROM gpu_scene_summary WHERE scene = 1"
    )
    .fetch_one(p)
    .await)
    .expect("sum");
    assert_eq!(runs_in_summaries, acknowledged as i64);
    drop((_a, _b));
    db.finish().await;
}
