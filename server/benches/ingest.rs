//! Ingest benchmark: the real server on a temporary SQLite file, driven over HTTP by 1 and 32
//! concurrent clients, next to the raw rate of single-run `insert_run` transactions called in
//! the same process (the ceiling the server can approach: every run is one fsynced commit).
//!
//! `cargo bench -p glperf-server --bench ingest` (`GLPERF_BENCH_RUNS` runs per level, default
//! 2000). Fails (exit 1) on any error answer or if the stored row count differs from what was
//! acknowledged.

use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context};
use glperf_server::db::ingest::{insert_run, rebuild_summaries, Inserted};
use glperf_server::{open_database, serve, AppState};
use glperf_shared::fixture::realistic_runs;
use glperf_shared::Run;

struct Level {
    label: String,
    runs: usize,
    elapsed: Duration,
    latencies: Vec<Duration>,
}

impl Level {
    fn print(&self) {
        let rate = self.runs as f64 / self.elapsed.as_secs_f64();
        if self.latencies.is_empty() {
            println!(
                "{:<34} {:>6} runs {:>8.2} s {:>9.1} runs/s",
                self.label,
                self.runs,
                self.elapsed.as_secs_f64(),
                rate
            );
        } else {
            println!(
                "{:<34} {:>6} runs {:>8.2} s {:>9.1} runs/s   p50 {:>7.2} ms   p99 {:>7.2} ms",
                self.label,
                self.runs,
                self.elapsed.as_secs_f64(),
                rate,
                ms(percentile(&self.latencies, 0.50)),
                ms(percentile(&self.latencies, 0.99)),
            );
        }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

/// Nearest-rank percentile of unsorted durations.
fn percentile(values: &[Duration], p: f64) -> Duration {
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

async fn stored_runs(db: &sqlx::SqlitePool) -> anyhow::Result<i64> {
    Ok(sqlx::query_scalar("SELECT COUNT(*) FROM runs")
        .fetch_one(db)
        .await?)
}

/// POSTs `runs` to `base` from `clients` concurrent tasks, each with its own connection pool.
async fn drive(base: &str, clients: usize, runs: Vec<Run>) -> anyhow::Result<Level> {
    let n = runs.len();
    let mut shares: Vec<Vec<Run>> = (0..clients).map(|_| Vec::new()).collect();
    for (i, run) in runs.into_iter().enumerate() {
        shares[i % clients].push(run);
    }
    let start = Instant::now();
    let mut tasks = Vec::new();
    for share in shares {
        let url = format!("{base}/api/v1/runs");
        tasks.push(tokio::spawn(async move {
            let client = reqwest::Client::new();
            let mut latencies = Vec::with_capacity(share.len());
            for run in share {
                let t = Instant::now();
                let response = client.post(&url).json(&run).send().await?;
                let status = response.status();
                let body = response.bytes().await?;
                latencies.push(t.elapsed());
                if status != reqwest::StatusCode::CREATED {
                    bail!(
                        "run {} answered {status}: {}",
                        run.id,
                        String::from_utf8_lossy(&body)
                    );
                }
            }
            anyhow::Ok(latencies)
        }));
    }
    let mut latencies = Vec::with_capacity(n);
    for task in tasks {
        latencies.extend(task.await.context("client task panicked")??);
    }
    Ok(Level {
        label: format!("HTTP POST, {clients} client(s)"),
        runs: n,
        elapsed: start.elapsed(),
        latencies,
    })
}

/// Ingest into a (GPU, suite) group that already holds `group` runs. Each ingest recomputes the
/// group's summary by walking its index (median and quartiles by `LIMIT/OFFSET`), so this is the
/// cost a very popular GPU adds. The group is seeded with SQL copies of one real run (FPS
/// scattered), which takes seconds where ingesting them one by one would take minutes.
async fn big_group(url: &str, group: usize, runs: &[Run]) -> anyhow::Result<Level> {
    let db = open_database(url).await?;
    let first = runs.first().context("no runs")?;
    insert_run(&db, first).await?;
    let start = Instant::now();
    let mut tx = db.begin().await?;
    sqlx::query(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < ?1)
         INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at, received_at,
                           gl_vendor, gl_renderer, gl_version, driver_version, check_passed,
                           body_sha256, body)
         SELECT 'seed-' || i, gpu_id, suite_version, agent_version, started_at, received_at,
                gl_vendor, gl_renderer, gl_version, driver_version, check_passed, body_sha256, '{}'
         FROM n, (SELECT * FROM runs WHERE seq = 1)",
    )
    .bind(group as i64)
    .execute(&mut *tx)
    .await?;
    sqlx::query(
        "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, error, frames,
                                    fps, mean_ms, median_ms, p1_ms, p99_ms, ci95_ms, rel_ci95,
                                    timing_source)
         SELECT r.seq, s.gpu_id, s.suite_version, s.scene, s.status, s.error, s.frames,
                s.fps * (0.5 + (abs(random()) % 1000) / 1000.0), s.mean_ms,
                s.median_ms * (0.5 + (abs(random()) % 1000) / 1000.0), s.p1_ms, s.p99_ms,
                s.ci95_ms, s.rel_ci95, s.timing_source
         FROM runs r JOIN scene_results s ON s.run_seq = 1 WHERE r.seq > 1",
    )
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    // The bulk load bypassed ingest: bring the summary (and its quantile anchors) up to date.
    rebuild_summaries(&db).await?;
    let seeded = start.elapsed();

    let same: Vec<&Run> = runs[1..]
        .iter()
        .filter(|r| {
            r.machine.gl_renderer == first.machine.gl_renderer
                && r.suite_version == first.suite_version
        })
        .take(200)
        .collect();
    let start = Instant::now();
    for run in &same {
        ensure!(
            insert_run(&db, run).await? == Inserted::Created,
            "duplicate id"
        );
    }
    let elapsed = start.elapsed();
    let in_summary: i64 =
        sqlx::query_scalar("SELECT MAX(runs) FROM gpu_scene_summary WHERE suite_version = ?1")
            .bind(&first.suite_version)
            .fetch_one(&db)
            .await?;
    ensure!(
        in_summary >= (group + same.len()) as i64 * 9 / 10,
        "summary counts {in_summary} runs"
    );
    db.close().await;
    println!(
        "  (group of {group} seeded by SQL in {:.2} s; summary now counts {in_summary} runs)",
        seeded.as_secs_f64()
    );
    Ok(Level {
        label: format!("insert_run into a {group}-run group"),
        runs: same.len(),
        elapsed,
        latencies: Vec::new(),
    })
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let per_level: usize = std::env::var("GLPERF_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let levels = [1usize, 32];
    let total = per_level * (levels.len() + 1);
    let mut runs = realistic_runs(total, 2012).into_iter();

    let dir = tempfile::tempdir()?;
    let url = format!("sqlite://{}", dir.path().join("ingest.db").display());
    let db = open_database(&url).await?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, AppState { db: db.clone() }, async move {
        let _ = stopped.await;
    }));

    println!(
        "ingest benchmark: {per_level} runs per level, SQLite WAL, synchronous=FULL, file {}",
        dir.path().display()
    );
    let mut results = Vec::new();
    let mut acknowledged = 0i64;
    for clients in levels {
        let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
        let level = drive(&base, clients, batch).await?;
        acknowledged += level.runs as i64;
        let stored = stored_runs(&db).await?;
        ensure!(
            stored == acknowledged,
            "{stored} runs stored, {acknowledged} acknowledged"
        );
        level.print();
        results.push(level);
    }
    stop.send(()).ok();
    server.await??;
    db.close().await;

    // The raw rate: one insert_run transaction after another, no HTTP, on a fresh file.
    let url = format!("sqlite://{}", dir.path().join("raw.db").display());
    let db = open_database(&url).await?;
    let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
    let start = Instant::now();
    for run in &batch {
        ensure!(
            insert_run(&db, run).await? == Inserted::Created,
            "duplicate id in fixtures"
        );
    }
    let raw = Level {
        label: "insert_run, direct, sequential".to_owned(),
        runs: batch.len(),
        elapsed: start.elapsed(),
        latencies: Vec::new(),
    };
    ensure!(
        stored_runs(&db).await? == batch.len() as i64,
        "raw insert lost runs"
    );
    raw.print();
    db.close().await;

    let group: usize = std::env::var("GLPERF_BENCH_GROUP")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let url = format!("sqlite://{}", dir.path().join("group.db").display());
    big_group(&url, group, &batch).await?.print();

    println!(
        "ok: no errors; every acknowledged run stored ({} over HTTP, {} direct)",
        acknowledged,
        batch.len()
    );
    Ok(())
}
