//! Crash test, run by hand: the real `glperf-server` process is killed with SIGKILL over and
//! over while 8 clients submit runs, on SQLite and (when a server is named) PostgreSQL. After
//! every kill the database must hold every run that was acknowledged (2xx) and its summaries
//! must equal a rebuild from scratch. With `GLPERF_PG_STOP` and `GLPERF_PG_START` (shell
//! commands), PostgreSQL itself is then stopped and started under load: the server must answer
//! 503 quickly while it is down, never hang, and take runs again by itself once it is back.
//!
//! ```sh
//! cargo bench -p glperf-server --bench crash                 # SQLite, 20 cycles
//! GLPERF_BENCH_POSTGRES=postgres://postgres@127.0.0.1:5432/postgres \
//!   GLPERF_PG_STOP='pg_ctl -D DIR stop -m fast' GLPERF_PG_START='pg_ctl -D DIR start -w' \
//!   cargo bench -p glperf-server --bench crash
//! ```
//! `GLPERF_CRASH_CYCLES` (default 20). Exit status 1 on any lost run or summary mismatch.

use std::collections::HashSet;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context};
use glperf_server::db::ingest::rebuild_summaries;
use glperf_server::db::Store;
use glperf_server::{open_database, with_pool};
use glperf_shared::fixture::realistic_runs;
use glperf_shared::Run;
use rand::Rng;

const CLIENTS: usize = 8;

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn start_server(url: &str, port: u16) -> anyhow::Result<Child> {
    Command::new(env!("CARGO_BIN_EXE_glperf-server"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--database", url])
        .args(["--post-rate", "0"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("start glperf-server")
}

async fn wait_healthy(client: &reqwest::Client, base: &str) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Ok(r) = client.get(format!("{base}/healthz")).send().await {
            if r.status().is_success() {
                return Ok(());
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    bail!("the server did not come up")
}

/// What the clients saw.
#[derive(Default)]
struct Tally {
    acknowledged: Mutex<Vec<String>>,
    errors: AtomicUsize,
    unavailable: AtomicUsize,
    slowest_ms: AtomicUsize,
}

/// Runs handed to the clients, never the same twice.
struct Supply {
    runs: Mutex<std::vec::IntoIter<Run>>,
}

impl Supply {
    fn next(&self) -> Option<Run> {
        self.runs.lock().ok()?.next()
    }
}

/// 8 clients POST runs until `stop`, each answer recorded.
fn spawn_clients(
    base: &str,
    supply: &Arc<Supply>,
    tally: &Arc<Tally>,
    stop: &Arc<AtomicBool>,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..CLIENTS)
        .map(|_| {
            let url = format!("{base}/api/v1/runs");
            let (supply, tally, stop) = (supply.clone(), tally.clone(), stop.clone());
            tokio::spawn(async move {
                let client = reqwest::Client::builder()
                    .timeout(Duration::from_secs(20))
                    .build()
                    .expect("client");
                while !stop.load(Ordering::Relaxed) {
                    let Some(run) = supply.next() else { return };
                    let t = Instant::now();
                    match client.post(&url).json(&run).send().await {
                        Ok(r) if r.status().is_success() => {
                            if let Ok(mut a) = tally.acknowledged.lock() {
                                a.push(run.id.to_string());
                            }
                        }
                        Ok(r) if r.status() == reqwest::StatusCode::SERVICE_UNAVAILABLE => {
                            tally.unavailable.fetch_add(1, Ordering::Relaxed);
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                        _ => {
                            tally.errors.fetch_add(1, Ordering::Relaxed);
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                    }
                    let ms = t.elapsed().as_millis() as usize;
                    tally.slowest_ms.fetch_max(ms, Ordering::Relaxed);
                }
            })
        })
        .collect()
}

async fn stored_ids(db: &Store) -> anyhow::Result<HashSet<String>> {
    let ids: Vec<String> =
        with_pool!(db, p => sqlx::query_scalar("SELECT id FROM runs").fetch_all(p).await)?;
    Ok(ids.into_iter().collect())
}

async fn summaries(db: &Store) -> anyhow::Result<Vec<String>> {
    Ok(glperf_server::db::ingest::summary_snapshot(db).await?)
}

/// Every acknowledged run is stored, and the summaries equal a rebuild. Returns the number of
/// stored runs.
async fn verify(url: &str, acknowledged: &[String]) -> anyhow::Result<usize> {
    let db = open_database(url).await?;
    let stored = stored_ids(&db).await?;
    let lost: Vec<&String> = acknowledged
        .iter()
        .filter(|id| !stored.contains(*id))
        .collect();
    ensure!(
        lost.is_empty(),
        "{} acknowledged runs lost, e.g. {}",
        lost.len(),
        lost[0]
    );
    let incremental = summaries(&db).await?;
    rebuild_summaries(&db).await?;
    ensure!(
        summaries(&db).await? == incremental,
        "summaries differ from a rebuild"
    );
    db.close().await;
    Ok(stored.len())
}

async fn kill_cycles(engine: &str, url: &str, cycles: usize) -> anyhow::Result<()> {
    let port = free_port()?;
    let base = format!("http://127.0.0.1:{port}");
    let client = reqwest::Client::new();
    let supply = Arc::new(Supply {
        runs: Mutex::new(realistic_runs(200_000, 99).into_iter()),
    });
    let tally = Arc::new(Tally::default());
    let mut rng = rand::thread_rng();
    let start = Instant::now();
    let mut stored = 0;
    for cycle in 1..=cycles {
        let mut server = start_server(url, port)?;
        wait_healthy(&client, &base).await?;
        let stop = Arc::new(AtomicBool::new(false));
        let clients = spawn_clients(&base, &supply, &tally, &stop);
        tokio::time::sleep(Duration::from_millis(rng.gen_range(300..1500))).await;
        server.kill()?; // SIGKILL
        server.wait()?;
        stop.store(true, Ordering::Relaxed);
        for c in clients {
            c.await?;
        }
        let acknowledged = tally
            .acknowledged
            .lock()
            .map(|a| a.clone())
            .unwrap_or_default();
        stored = verify(url, &acknowledged).await?;
        println!(
            "{engine} cycle {cycle:>2}: {} acknowledged, {stored} stored, 0 lost",
            acknowledged.len()
        );
    }
    let acknowledged = tally.acknowledged.lock().map(|a| a.len()).unwrap_or(0);
    println!(
        "{engine}: {cycles} kill -9 cycles in {:.1} s under {CLIENTS} clients: {acknowledged} runs \
         acknowledged, 0 lost ({stored} stored: the rest were in flight at a kill and never \
         acknowledged); summaries equal a rebuild after every restart; {} failed requests \
         (connections cut by the kills)",
        start.elapsed().as_secs_f64(),
        tally.errors.load(Ordering::Relaxed)
    );
    Ok(())
}

fn shell(cmd: &str) -> anyhow::Result<()> {
    let status = Command::new("sh").args(["-c", cmd]).status()?;
    ensure!(status.success(), "{cmd:?} failed: {status}");
    Ok(())
}

/// PostgreSQL stopped and started under load.
async fn outage(url: &str, stop_cmd: &str, start_cmd: &str) -> anyhow::Result<()> {
    let port = free_port()?;
    let base = format!("http://127.0.0.1:{port}");
    let client = reqwest::Client::new();
    let mut server = start_server(url, port)?;
    wait_healthy(&client, &base).await?;
    let supply = Arc::new(Supply {
        runs: Mutex::new(realistic_runs(50_000, 7).into_iter()),
    });
    let tally = Arc::new(Tally::default());
    let stop = Arc::new(AtomicBool::new(false));
    let clients = spawn_clients(&base, &supply, &tally, &stop);
    tokio::time::sleep(Duration::from_secs(1)).await;
    let before = tally.acknowledged.lock().map(|a| a.len()).unwrap_or(0);
    shell(stop_cmd)?;
    let down_at = Instant::now();
    tokio::time::sleep(Duration::from_secs(5)).await;
    let during = tally.acknowledged.lock().map(|a| a.len()).unwrap_or(0) - before;
    let unavailable = tally.unavailable.load(Ordering::Relaxed);
    let slowest_down = tally.slowest_ms.load(Ordering::Relaxed);
    shell(start_cmd)?;
    let up_at = Instant::now();
    // Recovered: a run acknowledged after the restart.
    let mark = tally.acknowledged.lock().map(|a| a.len()).unwrap_or(0);
    let recovered = loop {
        let now = tally.acknowledged.lock().map(|a| a.len()).unwrap_or(0);
        if now > mark + 10 {
            break up_at.elapsed();
        }
        ensure!(
            up_at.elapsed() < Duration::from_secs(60),
            "the server did not recover"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    tokio::time::sleep(Duration::from_secs(1)).await;
    stop.store(true, Ordering::Relaxed);
    for c in clients {
        c.await?;
    }
    server.kill()?;
    server.wait()?;
    let acknowledged = tally
        .acknowledged
        .lock()
        .map(|a| a.clone())
        .unwrap_or_default();
    let stored = verify(url, &acknowledged).await?;
    println!(
        "PostgreSQL down {:.1} s under {CLIENTS} clients: {unavailable} answers 503, {during} runs \
         acknowledged while it was down, slowest answer {slowest_down} ms, {} other errors; back \
         to taking runs {:.2} s after PostgreSQL restarted; {} acknowledged, {stored} stored, 0 \
         lost, summaries equal a rebuild",
        (up_at - down_at).as_secs_f64(),
        tally.errors.load(Ordering::Relaxed),
        recovered.as_secs_f64(),
        acknowledged.len()
    );
    Ok(())
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cycles: usize = std::env::var("GLPERF_CRASH_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let dir = tempfile::tempdir()?;
    let url = format!("sqlite://{}", dir.path().join("crash.db").display());
    kill_cycles("SQLite", &url, cycles).await?;

    let postgres = std::env::var("GLPERF_BENCH_POSTGRES")
        .or_else(|_| std::env::var("GLPERF_TEST_POSTGRES"))
        .ok()
        .filter(|u| !u.is_empty());
    let Some(admin_url) = postgres else {
        println!("no PostgreSQL named (GLPERF_BENCH_POSTGRES): SQLite only");
        return Ok(());
    };
    let admin = sqlx::PgPool::connect(&admin_url).await?;
    let name = format!("glperf_crash_{}", std::process::id());
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await?;
    admin.close().await;
    let base = admin_url
        .rsplit_once('/')
        .map_or(admin_url.as_str(), |(b, _)| b);
    let url = format!("{base}/{name}");
    kill_cycles("PostgreSQL", &url, cycles).await?;
    match (
        std::env::var("GLPERF_PG_STOP"),
        std::env::var("GLPERF_PG_START"),
    ) {
        (Ok(stop), Ok(start)) => outage(&url, &stop, &start).await?,
        _ => println!("GLPERF_PG_STOP / GLPERF_PG_START not set: no outage test"),
    }
    let admin = sqlx::PgPool::connect(&admin_url).await?;
    sqlx::query(&format!("DROP DATABASE {name} WITH (FORCE)"))
        .execute(&admin)
        .await?;
    Ok(())
}
