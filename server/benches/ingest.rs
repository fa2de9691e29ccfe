//! Ingest benchmark, in one run: the raw rate of SQLite itself (one transaction per run, the
//! run row and its five scene rows, the same canonical body, synchronous=FULL: the ceiling a
//! server can approach when every run is its own fsynced commit), `insert_run` called directly,
//! and the real server over HTTP driven by 1 and 32 concurrent clients on SQLite (group commit)
//! and, when a PostgreSQL server is named, on PostgreSQL. Then SQLite at 32 clients with the
//! WAL checkpointed inside commits (SQLite's default) and in the background (glperf's), two
//! fresh files each, alternated.
//!
//! `cargo bench -p glperf-server --bench ingest` (`GLPERF_BENCH_RUNS` runs per level, default
//! 2000; `GLPERF_BENCH_POSTGRES=postgres://...`, else `GLPERF_TEST_POSTGRES`, for the
//! PostgreSQL rows: a database is created for the bench and dropped after). Fails (exit 1) on
//! any error answer, or if the stored row count differs from what was acknowledged, or if the
//! summaries differ from a rebuild from scratch. `RUST_LOG=glperf_server=debug` prints each
//! group commit's statement and commit times.

use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context};
use glperf_server::db::checkpoint::Checkpoints;
use glperf_server::db::ingest::{insert_run, rebuild_summaries, Inserted};
use glperf_server::db::postgres::{self, Ingest};
use glperf_server::db::sqlite;
use glperf_server::db::Store;
use glperf_server::limits::Limits;
use glperf_server::{open_database, serve_with, with_pool, AppState, Options};
use glperf_shared::fixture::realistic_runs;
use glperf_shared::Run;
use sqlx::postgres::PgConnectOptions;
use std::str::FromStr;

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

async fn stored_runs(db: &Store) -> anyhow::Result<i64> {
    Ok(with_pool!(db, p => sqlx::query_scalar("SELECT COUNT(*) FROM runs").fetch_one(p).await)?)
}

async fn summaries(db: &Store) -> anyhow::Result<Vec<String>> {
    Ok(glperf_server::db::ingest::summary_snapshot(db).await?)
}

/// The incremental summaries must equal a rebuild from scratch.
async fn check_summaries(db: &Store) -> anyhow::Result<()> {
    let incremental = summaries(db).await?;
    rebuild_summaries(db).await?;
    let rebuilt = summaries(db).await?;
    ensure!(
        incremental == rebuilt,
        "incremental summaries differ from a rebuild"
    );
    Ok(())
}

/// POSTs `runs` to `base` from `clients` concurrent tasks, each with its own connection pool.
///
/// The bodies are encoded before the clock starts: the clients stand for other machines, and
/// encoding 24 KB of JSON per request on this machine's cores would be counted against the
/// server it shares them with.
async fn drive(base: &str, clients: usize, runs: Vec<Run>) -> anyhow::Result<Level> {
    let n = runs.len();
    let mut shares: Vec<Vec<(uuid::Uuid, Vec<u8>)>> = (0..clients).map(|_| Vec::new()).collect();
    for (i, run) in runs.into_iter().enumerate() {
        shares[i % clients].push((run.id, serde_json::to_vec(&run)?));
    }
    let start = Instant::now();
    let mut tasks = Vec::new();
    for share in shares {
        let url = format!("{base}/api/v1/runs");
        tasks.push(tokio::spawn(async move {
            let client = reqwest::Client::new();
            let mut latencies = Vec::with_capacity(share.len());
            for (id, body) in share {
                let t = Instant::now();
                let response = client
                    .post(&url)
                    .header(reqwest::header::CONTENT_TYPE, "application/json")
                    .body(body)
                    .send()
                    .await?;
                let status = response.status();
                let body = response.bytes().await?;
                latencies.push(t.elapsed());
                if status != reqwest::StatusCode::CREATED {
                    bail!(
                        "run {id} answered {status}: {}",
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
    let mut tx = db.sqlite_writer().context("SQLite")?.begin().await?;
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
            .fetch_one(db.as_sqlite().context("SQLite")?)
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

/// The raw rate: one transaction per run with the run row and its five scene rows (no
/// summaries, no HTTP), straight through sqlx on a fresh SQLite file with glperf's settings.
async fn raw_sqlite(url: &str, runs: &[Run]) -> anyhow::Result<Level> {
    let db = open_database(url).await?;
    let pool = db.sqlite_writer().context("SQLite")?.clone();
    let gpu_id: i64 = sqlx::query_scalar(
        "INSERT INTO gpus (slug, name, vendor, software, first_seen) VALUES ('raw', 'raw', 'raw', 0, '')
         RETURNING id",
    )
    .fetch_one(&pool)
    .await?;
    let start = Instant::now();
    for run in runs {
        let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
        let seq: i64 = sqlx::query_scalar(
            "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at, received_at,
                               gl_vendor, gl_renderer, gl_version, body_sha256, body)
             VALUES ($1, $2, $3, $4, $5, $5, $6, $7, $8, $9, $10) RETURNING seq",
        )
        .bind(run.id.to_string())
        .bind(gpu_id)
        .bind(&run.suite_version)
        .bind(&run.agent_version)
        .bind(run.started_at.to_rfc3339())
        .bind(&run.machine.gl_vendor)
        .bind(&run.machine.gl_renderer)
        .bind(&run.machine.gl_version)
        .bind(run.body_sha256())
        .bind(run.canonical_json())
        .fetch_one(&mut *tx)
        .await?;
        for scene in &run.scenes {
            sqlx::query(
                "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status, frames,
                                            fps, ci95_ms, rel_ci95, timing_source)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
            )
            .bind(seq)
            .bind(gpu_id)
            .bind(&run.suite_version)
            .bind(i64::from(scene.scene))
            .bind(scene.status.as_str())
            .bind(scene.frames as i64)
            .bind(scene.fps)
            .bind(scene.ci95_ms)
            .bind(scene.rel_ci95)
            .bind(scene.timing_source.as_str())
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
    }
    let elapsed = start.elapsed();
    ensure!(
        stored_runs(&db).await? == runs.len() as i64,
        "raw insert lost runs"
    );
    db.close().await;
    Ok(Level {
        label: "raw SQLite, 1 tx per run, sequential".to_owned(),
        runs: runs.len(),
        elapsed,
        latencies: Vec::new(),
    })
}

/// `insert_run` called directly, one run after another (on SQLite: batches of one).
async fn direct(db: &Store, engine: &str, runs: &[Run]) -> anyhow::Result<Level> {
    let start = Instant::now();
    for run in runs {
        ensure!(
            insert_run(db, run).await? == Inserted::Created,
            "duplicate id in fixtures"
        );
    }
    Ok(Level {
        label: format!("{engine}: insert_run, direct, sequential"),
        runs: runs.len(),
        elapsed: start.elapsed(),
        latencies: Vec::new(),
    })
}

/// The server over HTTP on `db`, at each client count; checks every acknowledged run is stored
/// and the summaries equal a rebuild.
async fn over_http(
    db: &Store,
    engine: &str,
    levels: &[usize],
    runs: &mut impl Iterator<Item = Run>,
    per_level: usize,
) -> anyhow::Result<Vec<Level>> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    // The bench's clients all come from 127.0.0.1: no per-client rate limit.
    let options = Options {
        limits: Limits {
            post_rate: 0.0,
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = tokio::spawn(serve_with(
        listener,
        AppState { db: db.clone() },
        options,
        async move {
            let _ = stopped.await;
        },
    ));
    let mut results = Vec::new();
    let mut acknowledged = stored_runs(db).await?;
    for &clients in levels {
        let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
        let mut level = drive(&base, clients, batch).await?;
        level.label = format!("{engine}: {}", level.label);
        acknowledged += level.runs as i64;
        let stored = stored_runs(db).await?;
        ensure!(
            stored == acknowledged,
            "{stored} runs stored, {acknowledged} acknowledged"
        );
        level.print();
        results.push(level);
    }
    stop.send(()).ok();
    server.await??;
    check_summaries(db).await?;
    Ok(results)
}

/// A database of its own on the PostgreSQL server at `url`, and how to drop it.
async fn postgres_database(
    url: &str,
    suffix: &str,
) -> anyhow::Result<(String, sqlx::PgPool, String)> {
    let admin = sqlx::PgPool::connect(url).await?;
    let name = format!("glperf_bench_{}_{suffix}", std::process::id());
    sqlx::query(&format!("DROP DATABASE IF EXISTS {name}"))
        .execute(&admin)
        .await?;
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await?;
    let base = url.rsplit_once('/').map_or(url, |(b, _)| b);
    Ok((format!("{base}/{name}"), admin, name))
}

/// The goals as ratios of this run's own rows: PostgreSQL against SQLite, SQLite against raw
/// SQLite, at each client count.
fn ratios(table: &[Level], raw_rate: f64) {
    let rate = |label: &str| {
        table
            .iter()
            .find(|l| l.label == label)
            .map(|l| (l.runs as f64 / l.elapsed.as_secs_f64(), l))
    };
    for clients in [1, 32] {
        let http = |engine: &str| rate(&format!("{engine}: HTTP POST, {clients} client(s)"));
        if let Some((sqlite, _)) = http("SQLite") {
            println!(
                "{clients:>2} clients: SQLite / raw SQLite = {:.2}",
                sqlite / raw_rate
            );
            for engine in ["PostgreSQL", "PostgreSQL, per-run"] {
                if let Some((pg, level)) = http(engine) {
                    println!(
                        "{clients:>2} clients: {engine} / SQLite = {:.2} (p99 {:.1} ms)",
                        pg / sqlite,
                        ms(percentile(&level.latencies, 0.99))
                    );
                }
            }
        }
    }
}

/// A whole number from the environment variable `name`, else `default`.
fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Silent unless asked: `RUST_LOG=glperf_server=debug` shows every group commit's timings,
/// `RUST_LOG=sqlx=debug` every statement's.
fn init_tracing() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                // The bench's own bulk seed is a slow statement by design.
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,sqlx::query=error")),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// Who checkpoints SQLite's WAL, compared at 32 clients on fresh files, alternated.
async fn checkpoint_levels(
    dir: &std::path::Path,
    rounds: usize,
    runs: &mut impl Iterator<Item = Run>,
    per_level: usize,
) -> anyhow::Result<Vec<Level>> {
    let mut table = Vec::new();
    for round in 1..=rounds {
        for (mode, name) in [
            (Checkpoints::Inline, "inline"),
            (Checkpoints::Background, "background"),
        ] {
            let path = dir.join(format!("checkpoints-{name}-{round}.db"));
            let url = format!("sqlite://{}", path.display());
            let db = sqlite::open_with(&url, mode).await?;
            let label = format!("SQLite, {name} checkpoints (round {round})");
            table.extend(over_http(&db, &label, &[32], runs, per_level).await?);
            db.close().await;
        }
    }
    Ok(table)
}

/// The per-run path (each run its own transaction, what the group commit replaced) beside the
/// group commit, each on a fresh database of the PostgreSQL server at `url`.
async fn postgres_levels(
    url: &str,
    levels: &[usize],
    runs: &mut impl Iterator<Item = Run>,
    per_level: usize,
) -> anyhow::Result<Vec<Level>> {
    let mut table = Vec::new();
    for (ingest, engine, suffix) in [
        (Ingest::PerRun, "PostgreSQL, per-run", "per_run"),
        (Ingest::GroupCommit, "PostgreSQL", "group"),
    ] {
        let (db_url, admin, name) = postgres_database(url, suffix).await?;
        let options = PgConnectOptions::from_str(&db_url)?;
        let db = postgres::open_with_ingest(options, &db_url, ingest).await?;
        let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
        let level = direct(&db, engine, &batch).await?;
        level.print();
        table.push(level);
        table.extend(over_http(&db, engine, levels, runs, per_level).await?);
        db.close().await;
        sqlx::query(&format!("DROP DATABASE {name} WITH (FORCE)"))
            .execute(&admin)
            .await?;
    }
    Ok(table)
}

/// The table of every level as Markdown: rate, rate against the raw inserts, latencies.
fn print_table(table: &[Level], raw_rate: f64) {
    println!();
    println!("| what | runs | runs/s | × raw | p50 ms | p99 ms |");
    println!("|---|---:|---:|---:|---:|---:|");
    for l in table {
        let rate = l.runs as f64 / l.elapsed.as_secs_f64();
        let (p50, p99) = if l.latencies.is_empty() {
            ("–".to_owned(), "–".to_owned())
        } else {
            (
                format!("{:.2}", ms(percentile(&l.latencies, 0.50))),
                format!("{:.2}", ms(percentile(&l.latencies, 0.99))),
            )
        };
        println!(
            "| {} | {} | {:.0} | {:.2} | {p50} | {p99} |",
            l.label,
            l.runs,
            rate,
            rate / raw_rate
        );
    }
    println!();
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    init_tracing();
    let per_level = env_usize("GLPERF_BENCH_RUNS", 2000);
    let postgres = std::env::var("GLPERF_BENCH_POSTGRES")
        .or_else(|_| std::env::var("GLPERF_TEST_POSTGRES"))
        .ok()
        .filter(|u| !u.is_empty());
    let levels = [1usize, 32];
    // SQLite, and on PostgreSQL the per-run path beside the group commit.
    let engines = if postgres.is_some() { 3 } else { 1 };
    let checkpoint_rounds = env_usize("GLPERF_BENCH_CHECKPOINT_ROUNDS", 2);
    let total = per_level * (engines * (levels.len() + 1) + 1 + 2 * checkpoint_rounds);
    let mut runs = realistic_runs(total, 2012).into_iter();

    let dir = tempfile::tempdir()?;
    println!(
        "ingest benchmark: {per_level} runs per level; SQLite WAL, synchronous=FULL, files in {}{}",
        dir.path().display(),
        if postgres.is_some() {
            "; PostgreSQL as named"
        } else {
            "; no PostgreSQL named (GLPERF_BENCH_POSTGRES)"
        }
    );
    let mut table = Vec::new();

    let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
    let raw_url = format!("sqlite://{}", dir.path().join("raw.db").display());
    let raw = raw_sqlite(&raw_url, &batch).await?;
    raw.print();
    let raw_rate = raw.runs as f64 / raw.elapsed.as_secs_f64();
    table.push(raw);

    let url = format!("sqlite://{}", dir.path().join("ingest.db").display());
    let db = open_database(&url).await?;
    let batch: Vec<Run> = runs.by_ref().take(per_level).collect();
    let level = direct(&db, "SQLite", &batch).await?;
    level.print();
    table.push(level);
    table.extend(over_http(&db, "SQLite", &levels, &mut runs, per_level).await?);
    db.close().await;

    table.extend(checkpoint_levels(dir.path(), checkpoint_rounds, &mut runs, per_level).await?);
    if let Some(url) = &postgres {
        table.extend(postgres_levels(url, &levels, &mut runs, per_level).await?);
    }

    print_table(&table, raw_rate);
    ratios(&table, raw_rate);

    let group = env_usize("GLPERF_BENCH_GROUP", 100_000);
    if group > 0 {
        let url = format!("sqlite://{}", dir.path().join("group.db").display());
        big_group(&url, group, &batch).await?.print();
    }

    println!("ok: 0 errors; every acknowledged run stored; summaries equal a rebuild");
    Ok(())
}
