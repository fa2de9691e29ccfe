//! Page and API latency at scale: 100,000 runs across 1,000 GPUs (two suite versions, five
//! scenes each, some compile failures), then each page and API endpoint requested through the
//! real router (`oneshot`), printing median and p99 latency and the response size.
//!
//! `cargo bench -p glperf-server --bench pages`. `GLPERF_BENCH_GPUS` and
//! `GLPERF_BENCH_RUNS_PER_GPU` change the scale (defaults 1000 and 100), `GLPERF_BENCH_REQUESTS`
//! the requests per endpoint (default 100), `GLPERF_BENCH_DB` keeps the database at that path.
//!
//! Every endpoint is timed idle, then again idle and while new runs arrive through
//! `POST /api/v1/runs` at a steady `GLPERF_BENCH_INGEST_RATE` runs per second (default 100; 0
//! skips it), alternating blocks of each (at least 20 rounds; a block is 10 requests or 100 ms,
//! whichever is longer, each request after a random pause of mean 2 ms, so that requests arrive
//! at random moments and a fast answer's p99 rests on hundreds of them) so that both meet the
//! same machine, and the bench prints both p99 columns, their ratio and the requests under each:
//! reads must not wait for the writer, nor for the cores the writer's work holds.
//! `GLPERF_BENCH_GAP_US` sets that mean pause (0: back to back).
//! `GLPERF_BENCH_REUSE=1` with `GLPERF_BENCH_DB` times an already seeded database again (no
//! seeding or checks: minutes saved while working on one page) and `GLPERF_BENCH_ONLY=TEXT`
//! times only the endpoints whose label contains TEXT.
//!
//! Seeding goes straight into the tables in one transaction (100,000 fsynced `insert_run` calls
//! would take many minutes): runs get their real canonical JSON bodies, scene results the
//! columns ingest writes, and ingest's `rebuild_summaries` then computes the summary rows. The
//! bench checks every summary row against its own computation from the generated results
//! (type-7 quantiles, best = highest FPS then newest run), then sends one more run of GPU 0
//! through the real `insert_run` (the incremental path) and checks those rows again.
//!
//! Frames: every GPU draws 2 distinct frames per scene (alternate runs), so the image store
//! holds `gpus × 5 × 2` PNGs however many runs there are; the bench prints its size and the mean
//! run body (which carries only each frame's sha256). The PNG payload is a real frame per scene
//! when `GLPERF_BENCH_FRAMES` names a folder of `glperf-agent --frames` output
//! (`scene-N-*.png`), else a synthetic 700×700 stand-in.
// Without `harness = false` for this bench in Cargo.toml, it is built as a test and `main` is
// never called; keep that build warning-free.
#![cfg_attr(test, allow(dead_code, unused_imports))]

#[path = "../tests/fixtures/mod.rs"]
mod fixtures;

use anyhow::{ensure, Context};
use axum::body::Body;
use axum::http::{Request, StatusCode};
use chrono::{DateTime, Duration as TimeDelta, SecondsFormat, TimeZone, Utc};
use glperf_server::db::api::SceneSummary;
use glperf_server::db::ingest::{insert_run, rebuild_summaries};
use glperf_server::db::Store;
use glperf_server::db::{derived, gpu_identity};
use glperf_server::{app, open_database, AppState};
use glperf_shared::{
    ErrorPoint, FrameStats, ImageInfo, Machine, Run, SceneResult, SceneStatus, TimingSource,
};
use http_body_util::BodyExt;
use sqlx::SqlitePool;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use tower::ServiceExt;

const SUITE_OLD: &str = "bench-suite-old-0000000000000000";
const SUITE_NEW: &str = "bench-suite-new-1111111111111111";
const BASE_FPS: [f64; 5] = [25.0, 2800.0, 1900.0, 1800.0, 280.0];

/// A small deterministic generator (xorshift64*): the same database every time, no extra crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The GL strings of bench GPU `g`: a mix of vendors, every tenth a software renderer.
fn machine(g: usize) -> Machine {
    let (vendor, renderer) = match g % 10 {
        9 => (
            "Mesa",
            format!("llvmpipe bench {g} (LLVM 15.0.6, 256 bits)"),
        ),
        0..=3 => (
            "NVIDIA Corporation",
            format!("NVIDIA GeForce Bench {g}/PCIe/SSE2"),
        ),
        4..=6 => (
            "AMD",
            format!("AMD Radeon Bench {g} (radeonsi, navi21, LLVM 15.0.7)"),
        ),
        _ => (
            "Intel",
            format!("Mesa Intel(R) Bench {g} Graphics (ADL GT2)"),
        ),
    };
    Machine {
        cpu: "AMD EPYC 7B13".to_owned(),
        memory_mb: 65536,
        ..fixtures::machine(&renderer, vendor)
    }
}

/// The sha256 of bench GPU `g`'s frame `variant` (0 or 1) of scene `n`.
fn frame_sha(g: usize, n: u8, variant: usize) -> String {
    glperf_shared::image::pixels_sha256(format!("bench frame {g} {n} {variant}").as_bytes())
}

fn scene(n: u8, fps: f64, status: SceneStatus, image: String) -> SceneResult {
    if status != SceneStatus::Ok {
        return SceneResult {
            compile_ms: 2.0,
            ..fixtures::failed_scene(n, status, "0:41(12): error: `height' undeclared")
        };
    }
    let ms = 1000.0 / fps;
    SceneResult {
        scene: n,
        status,
        error: None,
        frames: (fps * 3.0).ceil() as u64,
        measured_s: 3.0,
        fps,
        timing_source: TimingSource::GpuTimer,
        frame_ms: Some(FrameStats {
            mean: ms,
            median: ms,
            p1: ms * 0.9,
            p99: ms * 1.3,
            min: ms * 0.85,
            max: ms * 1.6,
            stddev: ms * 0.05,
        }),
        ci95_ms: ms * 0.008,
        rel_ci95: 0.008,
        effective_samples: 200.0,
        fps_1pct_low: fps / 1.3,
        compile_ms: 15.0,
        error_vs_time: [0.25, 0.5, 1.0, 2.0, 3.0]
            .iter()
            .map(|&t| ErrorPoint {
                t_s: t,
                frames: (fps * t) as u64,
                mean_ms: ms,
                rel_ci95: 0.014 / f64::sqrt(t),
            })
            .collect(),
        image: Some(ImageInfo {
            sha256: image,
            nonfinite_pixels: 0,
        }),
        diagnostics: Default::default(),
    }
}

/// One scene result as the summary computation needs it.
#[derive(Clone)]
struct Cell {
    seq: i64,
    run_id: String,
    ok: bool,
    fps: f64,
    median_ms: Option<f64>,
}

/// Type-7 quantile of sorted values (as ingest computes it).
fn quantile(sorted: &[f64], p: f64) -> Option<f64> {
    glperf_server::web::charts::quantile(sorted, p)
}

/// Scene `scene`'s aggregate over `cells`, computed here rather than by ingest.
fn summarise(scene: i64, cells: &[Cell]) -> SceneSummary {
    let ok: Vec<&Cell> = cells.iter().filter(|c| c.ok).collect();
    let mut fps: Vec<f64> = ok.iter().map(|c| c.fps).collect();
    fps.sort_by(f64::total_cmp);
    let mut ms: Vec<f64> = ok.iter().filter_map(|c| c.median_ms).collect();
    ms.sort_by(f64::total_cmp);
    let best = ok
        .iter()
        .max_by(|a, b| a.fps.total_cmp(&b.fps).then(a.seq.cmp(&b.seq)));
    SceneSummary {
        scene,
        runs: ok.len() as i64,
        failed_runs: (cells.len() - ok.len()) as i64,
        median_fps: quantile(&fps, 0.5),
        q1_fps: quantile(&fps, 0.25),
        q3_fps: quantile(&fps, 0.75),
        best_fps: best.map(|c| c.fps),
        best_run_id: best.map(|c| c.run_id.clone()),
        median_frame_ms: quantile(&ms, 0.5),
    }
}

fn rfc3339(t: DateTime<Utc>) -> String {
    t.to_rfc3339_opts(SecondsFormat::AutoSi, true)
}

/// The run `r` of GPU `g`, deterministic but for its id.
fn make_run(
    g: usize,
    r: usize,
    runs_per_gpu: usize,
    scale: f64,
    rng: &mut Rng,
    t: DateTime<Utc>,
) -> Run {
    let suite = if r < runs_per_gpu / 5 {
        SUITE_OLD
    } else {
        SUITE_NEW
    };
    let scenes = (1..=5u8)
        .map(|n| {
            // Every 50th GPU never compiles scene 3; every 97th fails scene 5 in one run of ten.
            let (g50, g97, r10) = (g % 50, g % 97, r % 10);
            let status = if g50 == 7 && n == 3 {
                SceneStatus::CompileFailed
            } else if g97 == 0 && n == 5 && r10 == 0 {
                SceneStatus::Failed
            } else {
                SceneStatus::Ok
            };
            let noise = 0.99 + 0.02 * rng.next();
            let fps =
                BASE_FPS[usize::from(n) - 1] * scale * noise * driver_gain(g, r, runs_per_gpu);
            scene(n, fps, status, frame_sha(g, n, r % 2))
        })
        .collect();
    let mut m = machine(g);
    m.gl_version = format!("4.6 (Core Profile) Mesa {}", driver_of(r, runs_per_gpu));
    fixtures::run(m, suite, scenes, t)
}

/// Drivers per GPU: each GPU's runs move through this many Mesa releases in order, so every GPU
/// page shows ten drivers and `/changes` has real steps to find.
const DRIVERS: usize = 10;

/// The Mesa version of run `r` of `runs_per_gpu`.
fn driver_of(r: usize, runs_per_gpu: usize) -> String {
    let d = (r.saturating_mul(DRIVERS) / runs_per_gpu.max(1)).min(DRIVERS - 1);
    format!("24.{d}.0")
}

/// Every tenth GPU (g % 10 == 3) got 6% faster in every scene with the seventh driver.
fn driver_gain(g: usize, r: usize, runs_per_gpu: usize) -> f64 {
    if g % 10 == 3 && r.saturating_mul(DRIVERS) / runs_per_gpu.max(1) >= 6 {
        1.06
    } else {
        1.0
    }
}

type Groups = BTreeMap<(i64, String, i64), Vec<Cell>>;

/// One PNG per scene: `GLPERF_BENCH_FRAMES/scene-N-*.png` (real frames), else synthetic:
/// smooth shading plus ±6 levels of texture-like noise, which compresses about as badly as a
/// rendered, textured frame.
fn frame_payloads() -> anyhow::Result<Vec<Vec<u8>>> {
    if let Ok(dir) = std::env::var("GLPERF_BENCH_FRAMES") {
        let mut out = Vec::new();
        for n in 1..=5 {
            let prefix = format!("scene-{n}-");
            let path = std::fs::read_dir(&dir)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .find(|p| {
                    p.file_name()
                        .and_then(|f| f.to_str())
                        .is_some_and(|f| f.starts_with(&prefix) && f.ends_with(".png"))
                })
                .with_context(|| format!("no {prefix}*.png in {dir}"))?;
            out.push(std::fs::read(path)?);
        }
        return Ok(out);
    }
    let mut rng = Rng(7);
    (1..=5u32)
        .map(|n| {
            let img = image::RgbaImage::from_fn(700, 700, |x, y| {
                let base = ((x * n + y * 2) % 200) as f64 + 30.0;
                let mut c = |k: f64| (base * k + (rng.next() - 0.5) * 12.0).clamp(0.0, 255.0) as u8;
                image::Rgba([c(1.0), c(0.8), c(0.6), 255])
            });
            Ok(glperf_server::images::png::encode(&img)?)
        })
        .collect()
}

/// Stores every GPU's two frames of every scene (as the agents' uploads would).
async fn seed_images(db: &SqlitePool, gpus: usize) -> anyhow::Result<()> {
    let payloads = frame_payloads()?;
    let mut tx = db.begin().await?;
    for g in 0..gpus {
        for n in 1..=5u8 {
            for variant in 0..2 {
                let png = &payloads[usize::from(n) - 1];
                sqlx::query(
                    "INSERT INTO images (sha256, width, height, png, bytes, created)
                     VALUES (?, 700, 700, ?, ?, '2026-01-01T00:00:00Z')",
                )
                .bind(frame_sha(g, n, variant))
                .bind(png)
                .bind(png.len() as i64)
                .execute(&mut *tx)
                .await?;
            }
        }
    }
    tx.commit().await?;
    Ok(())
}

async fn seed(store: &Store, gpus: usize, runs_per_gpu: usize) -> anyhow::Result<Groups> {
    let db = store
        .sqlite_writer()
        .context("the page bench seeds SQLite")?;
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let t0 = Utc
        .with_ymd_and_hms(2026, 1, 1, 0, 0, 0)
        .single()
        .context("date")?;
    let mut tx = db.begin().await?;
    let mut groups: Groups = BTreeMap::new();
    let gpu_ids = insert_gpus(&mut tx, gpus, runs_per_gpu, &mut rng, t0).await?;
    let mut seq: i64 = 0;
    let mut suites: BTreeMap<&str, (String, String, i64, i64)> = BTreeMap::new();
    // Runs interleave GPUs in time, as submissions from many machines do.
    for r in 0..runs_per_gpu {
        for (g, &(gpu_id, scale)) in gpu_ids.iter().enumerate() {
            seq += 1;
            let t = t0 + TimeDelta::minutes(seq);
            let run = make_run(g, r, runs_per_gpu, scale, &mut rng, t);
            let at = rfc3339(t);
            insert_run_row(&mut tx, seq, gpu_id, &run, &at).await?;
            let suite = suites
                .entry(if run.suite_version == SUITE_OLD {
                    SUITE_OLD
                } else {
                    SUITE_NEW
                })
                .or_insert_with(|| (at.clone(), at.clone(), 0, seq));
            suite.1 = at.clone();
            suite.2 += 1;
            insert_scene_rows(&mut tx, seq, gpu_id, &run, &mut groups).await?;
        }
    }
    insert_suites(&mut tx, &suites).await?;
    tx.commit().await?;
    // Summary rows (with ingest's quantile bookkeeping) come from ingest's own rebuild.
    let rebuilt = rebuild_summaries(store)
        .await
        .context("rebuild_summaries")?;
    ensure!(
        rebuilt == groups.len(),
        "rebuilt {rebuilt} groups of {}",
        groups.len()
    );
    Ok(groups)
}

/// The GPU rows of [`seed`], each with its speed factor.
async fn insert_gpus(
    tx: &mut sqlx::SqliteConnection,
    gpus: usize,
    runs_per_gpu: usize,
    rng: &mut Rng,
    t0: DateTime<Utc>,
) -> anyhow::Result<Vec<(i64, f64)>> {
    let mut gpu_ids = Vec::with_capacity(gpus);
    for g in 0..gpus {
        let id = gpu_identity(&machine(g));
        let gpu_id: i64 = sqlx::query_scalar(
            "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
             VALUES (?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(&id.slug)
        .bind(&id.name)
        .bind(&id.vendor)
        .bind(id.software)
        .bind(rfc3339(t0))
        .bind(runs_per_gpu as i64)
        .fetch_one(&mut *tx)
        .await?;
        // Speeds spread log-uniformly over two orders of magnitude, as real GPUs do.
        gpu_ids.push((gpu_id, 10f64.powf(rng.next() * 2.2 - 1.3)));
    }
    Ok(gpu_ids)
}

/// One run's row of [`seed`].
async fn insert_run_row(
    tx: &mut sqlx::SqliteConnection,
    seq: i64,
    gpu_id: i64,
    run: &Run,
    at: &str,
) -> anyhow::Result<()> {
    let id = gpu_identity(&run.machine);
    sqlx::query(
        "INSERT INTO runs (seq, id, gpu_id, suite_version, agent_version, started_at,
                           received_at, gl_vendor, gl_renderer, gl_version,
                           driver_version, check_passed, body_sha256, body)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, NULL, ?, ?)",
    )
    .bind(seq)
    .bind(run.id.to_string())
    .bind(gpu_id)
    .bind(&run.suite_version)
    .bind(&run.agent_version)
    .bind(at)
    .bind(at)
    .bind(&run.machine.gl_vendor)
    .bind(&run.machine.gl_renderer)
    .bind(&run.machine.gl_version)
    .bind(id.driver_version.as_deref())
    .bind(run.body_sha256())
    .bind(run.canonical_json())
    .execute(&mut *tx)
    .await?;
    Ok(())
}

/// One run's scene rows of [`seed`], each also added to its group in `groups`.
async fn insert_scene_rows(
    tx: &mut sqlx::SqliteConnection,
    seq: i64,
    gpu_id: i64,
    run: &Run,
    groups: &mut Groups,
) -> anyhow::Result<()> {
    for s in &run.scenes {
        let median_ms = s.frame_ms.map(|f| f.median);
        sqlx::query(
            "INSERT INTO scene_results (run_seq, gpu_id, suite_version, scene, status,
                 error, frames, fps, mean_ms, median_ms, p1_ms, p99_ms, ci95_ms,
                 rel_ci95, timing_source)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(seq)
        .bind(gpu_id)
        .bind(&run.suite_version)
        .bind(i64::from(s.scene))
        .bind(s.status.as_str())
        .bind(s.error.as_deref())
        .bind(s.frames as i64)
        .bind(s.fps)
        .bind(s.frame_ms.map(|f| f.mean))
        .bind(median_ms)
        .bind(s.frame_ms.map(|f| f.p1))
        .bind(s.frame_ms.map(|f| f.p99))
        .bind(s.ci95_ms)
        .bind(s.rel_ci95)
        .bind(s.timing_source.as_str())
        .execute(&mut *tx)
        .await?;
        groups
            .entry((gpu_id, run.suite_version.clone(), i64::from(s.scene)))
            .or_default()
            .push(Cell {
                seq,
                run_id: run.id.to_string(),
                ok: s.status == SceneStatus::Ok,
                fps: s.fps,
                median_ms,
            });
    }
    Ok(())
}

/// The suite rows of [`seed`]: first and last run, runs, first run's seq.
async fn insert_suites(
    tx: &mut sqlx::SqliteConnection,
    suites: &BTreeMap<&str, (String, String, i64, i64)>,
) -> anyhow::Result<()> {
    for (suite, (first, last, runs, first_seq)) in suites {
        sqlx::query(
            "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq)
             VALUES (?, ?, ?, ?, ?)",
        )
        .bind(suite)
        .bind(first)
        .bind(last)
        .bind(runs)
        .bind(first_seq)
        .execute(&mut *tx)
        .await?;
    }
    Ok(())
}

async fn stored_summary(
    db: &SqlitePool,
    gpu_id: i64,
    suite: &str,
    scene: i64,
) -> anyhow::Result<SceneSummary> {
    Ok(sqlx::query_as(
        "SELECT scene, runs, failed_runs, median_fps, q1_fps, q3_fps, best_fps, best_run_id,
                median_frame_ms
         FROM gpu_scene_summary WHERE gpu_id = ? AND suite_version = ? AND scene = ?",
    )
    .bind(gpu_id)
    .bind(suite)
    .bind(scene)
    .fetch_one(db)
    .await?)
}

fn close(a: &SceneSummary, b: &SceneSummary) -> bool {
    let f = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * x.abs().max(1.0),
        (None, None) => true,
        _ => false,
    };
    a.scene == b.scene
        && a.runs == b.runs
        && a.failed_runs == b.failed_runs
        && f(a.median_fps, b.median_fps)
        && f(a.q1_fps, b.q1_fps)
        && f(a.q3_fps, b.q3_fps)
        && f(a.best_fps, b.best_fps)
        && a.best_run_id == b.best_run_id
        && f(a.median_frame_ms, b.median_frame_ms)
}

/// Sends one more run of GPU 0 through the real `insert_run` and checks that the summaries it
/// updates equal this file's computation over the same results.
async fn check_against_ingest(store: &Store, mut groups: Groups) -> anyhow::Result<()> {
    let db = store.as_sqlite().context("the page bench reads SQLite")?;
    let mut rng = Rng(42);
    let run = make_run(
        0,
        usize::MAX / 2,
        100,
        1.0,
        &mut rng,
        Utc::now() - TimeDelta::hours(1),
    );
    insert_run(store, &run).await.context("insert_run")?;
    let (gpu_id, seq): (i64, i64) = sqlx::query_as("SELECT gpu_id, seq FROM runs WHERE id = ?")
        .bind(run.id.to_string())
        .fetch_one(db)
        .await?;
    for s in &run.scenes {
        let key = (gpu_id, run.suite_version.clone(), i64::from(s.scene));
        let cells = groups.entry(key).or_default();
        cells.push(Cell {
            seq,
            run_id: run.id.to_string(),
            ok: s.status == SceneStatus::Ok,
            fps: s.fps,
            median_ms: s.frame_ms.map(|f| f.median),
        });
        let ours = summarise(i64::from(s.scene), cells);
        let theirs = stored_summary(db, gpu_id, &run.suite_version, i64::from(s.scene)).await?;
        ensure!(
            close(&ours, &theirs),
            "scene {}: bench summary {ours:?} differs from ingest's {theirs:?}",
            s.scene
        );
    }
    Ok(())
}

struct Timing {
    label: String,
    median: Duration,
    p99: Duration,
    bytes: usize,
    /// Requests timed.
    requests: usize,
}

async fn time(state: &AppState, label: &str, uri: &str, requests: usize) -> anyhow::Result<Timing> {
    let router = app(state.clone());
    let mut times = Vec::with_capacity(requests);
    // The first three warm the statement cache and the page cache.
    request_block(&router, uri, 3, &mut Vec::new()).await?;
    let bytes = request_block(&router, uri, requests, &mut times).await?;
    Ok(Timing {
        bytes,
        ..timing(label, times)
    })
}

/// `n` requests of `uri` one after the other, each one's time pushed onto `times`; the size
/// of the last answer.
async fn request_block(
    router: &axum::Router,
    uri: &str,
    n: usize,
    times: &mut Vec<Duration>,
) -> anyhow::Result<usize> {
    let mut bytes = 0;
    for _ in 0..n {
        let start = Instant::now();
        let res = router
            .clone()
            .oneshot(Request::get(uri).body(Body::empty())?)
            .await?;
        let status = res.status();
        let body = res.into_body().collect().await?.to_bytes();
        let elapsed = start.elapsed();
        ensure!(status == StatusCode::OK, "{uri}: {status}");
        bytes = body.len();
        times.push(elapsed);
    }
    Ok(bytes)
}

/// One block of the alternating table: requests until there are at least [`BLOCK`] and
/// [`BLOCK_TIME`] has passed, each after a random pause of mean `mean` (none when it is zero).
async fn timed_block(
    router: &axum::Router,
    uri: &str,
    mean: Duration,
    rng: &mut Rng,
    times: &mut Vec<Duration>,
) -> anyhow::Result<usize> {
    let start = Instant::now();
    let mut bytes = 0;
    for n in 0.. {
        if n >= BLOCK && start.elapsed() >= BLOCK_TIME {
            break;
        }
        if !mean.is_zero() {
            let gap = -mean.as_secs_f64() * (1.0 - rng.next()).ln();
            tokio::time::sleep(Duration::from_secs_f64(gap)).await;
        }
        bytes = request_block(router, uri, 1, times).await?;
    }
    Ok(bytes)
}

fn timing(label: &str, mut times: Vec<Duration>) -> Timing {
    times.sort_unstable();
    let rank = |p: f64| times[((p * times.len() as f64).ceil() as usize).clamp(1, times.len()) - 1];
    Timing {
        label: label.to_owned(),
        median: rank(0.5),
        p99: rank(0.99),
        bytes: 0,
        requests: times.len(),
    }
}

/// Fewest requests in a block when idle and loaded requests alternate.
const BLOCK: usize = 10;

/// Shortest block: a block goes on past [`BLOCK`] requests until this much time has passed.
/// A p99 is only as good as the requests under it: of 100, it is the second slowest, and for a
/// sub-millisecond answer one scheduling hiccup decides it (measured: `/healthz` 2.08× with 100
/// idle and 100 loaded requests, 1.21× with 1,000 each, minutes apart). A block of 100 ms
/// gives such an answer dozens of requests for the time the switch between modes costs anyway,
/// and leaves a 30 ms answer at [`BLOCK`].
const BLOCK_TIME: Duration = Duration::from_millis(100);

/// Mean pause before each request of a block (exponentially distributed: requests arrive at
/// random moments, as users' do). Back to back, a fast answer's requests find the caches and
/// cores warm from the one before, which no user's request does on an idle server, and they
/// meet the load only where it lets them run: measured on `/api/v1/runs/{id}`, back-to-back
/// blocks of 100 ms gave an idle p99 of 0.25–0.31 ms, blocks of 10 (mostly the first requests
/// after a switch) 0.62 ms, against a loaded p99 of about 0.6 ms in both.
/// `GLPERF_BENCH_GAP_US` sets another mean in microseconds; 0 sends each block's requests back
/// to back (the stricter view of a warm server).
const MEAN_GAP: Duration = Duration::from_millis(2);

/// [`MEAN_GAP`], or what `GLPERF_BENCH_GAP_US` says.
fn mean_gap() -> Duration {
    std::env::var("GLPERF_BENCH_GAP_US")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(MEAN_GAP, Duration::from_micros)
}

/// Fewest rounds of one idle and one loaded block.
const MIN_ROUNDS: usize = 20;

/// At least `requests` idle and `requests` loaded requests of one endpoint, alternating in at
/// least [`MIN_ROUNDS`] rounds of a block each (idle first in even rounds, loaded first in odd
/// ones), so that the two columns meet the same machine: a shared VM drifts by 10 % in
/// minutes, which a column timed after the other would take for the load's effect. Each block
/// is [`BLOCK`] requests or [`BLOCK_TIME`], whichever is longer, each request after a random
/// pause ([`MEAN_GAP`]).
async fn time_alternating(
    state: &AppState,
    label: &str,
    uri: &str,
    requests: usize,
    ingest: &SteadyIngest,
) -> anyhow::Result<(Timing, Timing)> {
    let router = app(state.clone());
    request_block(&router, uri, 3, &mut Vec::new()).await?;
    let (mut idle, mut loaded) = (Vec::new(), Vec::new());
    let mut bytes = 0;
    let rounds = requests.div_ceil(BLOCK).max(MIN_ROUNDS);
    let mut rng = Rng(0xB10C_0000 ^ uri.len() as u64);
    let mean = mean_gap();
    for round in 0..rounds {
        for loaded_now in [round % 2 == 1, round % 2 == 0] {
            if loaded_now {
                ingest.resume();
                tokio::time::sleep(SETTLE).await;
                bytes = timed_block(&router, uri, mean, &mut rng, &mut loaded).await?;
            } else {
                ingest.pause().await;
                bytes = timed_block(&router, uri, mean, &mut rng, &mut idle).await?;
            }
        }
    }
    ingest.pause().await;
    let (mut idle, mut loaded) = (timing(label, idle), timing(label, loaded));
    idle.bytes = bytes;
    loaded.bytes = bytes;
    Ok((idle, loaded))
}

/// Times every endpoint, printing a line each: the timings, the endpoints that failed and the
/// pages over their median budget.
async fn time_all(
    state: &AppState,
    endpoints: &[(&str, String)],
    requests: usize,
) -> (Vec<Timing>, Vec<String>, Vec<String>) {
    println!(
        "{:<44} {:>10} {:>10} {:>12}",
        "endpoint", "median ms", "p99 ms", "bytes"
    );
    let mut timings = Vec::new();
    let mut failures = Vec::new();
    let mut over = Vec::new();
    for (label, uri) in endpoints {
        match time(state, label, uri, requests).await {
            Ok(t) => {
                let ms = t.median.as_secs_f64() * 1000.0;
                // The budgets of issue 11: `/` under 100 ms, every page under 200 ms (median).
                let budget = if *label == "page  /" { 100.0 } else { 200.0 };
                let verdict = if ms < budget { "" } else { "  OVER BUDGET" };
                if ms >= budget && label.starts_with("page") {
                    over.push(format!("{label}: {ms:.1} ms"));
                }
                println!(
                    "{:<44} {:>10.2} {:>10.2} {:>12}{verdict}",
                    t.label,
                    ms,
                    t.p99.as_secs_f64() * 1000.0,
                    t.bytes
                );
                timings.push(t);
            }
            Err(e) => {
                println!("{label:<44} FAILED: {e:#}");
                failures.push(label.to_string());
            }
        }
    }
    (timings, failures, over)
}

/// Runs submitted at a steady rate while the pages are timed, through the router's
/// `POST /api/v1/runs` as a client's would be (decoding and checks included); paused and
/// resumed around each block of idle requests.
struct SteadyIngest {
    on: tokio::sync::watch::Sender<bool>,
    in_flight: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<(usize, usize)>,
}

impl SteadyIngest {
    /// Submissions start (again) at the steady rate.
    fn resume(&self) {
        self.on.send_replace(true);
    }

    /// No new submissions; returns once those under way are answered and the work they left
    /// behind (the refresh they woke, a checkpoint) is done, so that what follows is idle.
    async fn pause(&self) {
        self.on.send_replace(false);
        while self.in_flight.load(std::sync::atomic::Ordering::Acquire) > 0 {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        wait_until_quiet().await;
    }

    /// Stops the ticker and waits for the submissions under way: (stored, failed).
    async fn stop(self) -> (usize, usize) {
        let _ = self.stop.send(());
        self.task.await.unwrap_or((0, usize::MAX))
    }
}

/// After a resume, how long the bench waits before loaded requests: the rate and the commits
/// behind it reach their steady state.
const SETTLE: Duration = Duration::from_millis(400);

/// CPU time this process has used, all threads (the server's, SQLite's connection threads and
/// the bench's own).
fn process_cpu() -> Duration {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ProcessCPUTime);
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Waits until the process has used under 2 % of one core over 100 ms (at most 10 s): after a
/// pause the refresh of the derived figures passes 200 ms after the last commit and may take
/// a while, and a WAL checkpoint may follow. An idle request timed beside them would not be
/// idle, and the ratio would flatter the load.
async fn wait_until_quiet() {
    const WINDOW: Duration = Duration::from_millis(100);
    let deadline = Instant::now() + Duration::from_secs(10);
    // The refresh gathers writes for 200 ms before it starts.
    tokio::time::sleep(Duration::from_millis(250)).await;
    loop {
        let before = process_cpu();
        tokio::time::sleep(WINDOW).await;
        let used = process_cpu().saturating_sub(before);
        if used < WINDOW / 50 || Instant::now() > deadline {
            return;
        }
    }
}

/// Submits new runs of the seeded GPUs at `rate` runs per second while switched on, each in a
/// task of its own so that a slow commit never slows the rate. The bench stands in for clients
/// on other machines: it builds and encodes each run on the server's background lane, so that
/// its own work is never charged to the readers being timed.
fn steady_ingest(state: &AppState, gpus: usize, runs_per_gpu: usize, rate: usize) -> SteadyIngest {
    use std::sync::atomic::Ordering;
    let (on, mut switched) = tokio::sync::watch::channel(false);
    let (stop, mut stopped) = tokio::sync::oneshot::channel::<()>();
    let in_flight = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    // The bench stands for clients on many addresses: one client's write rate and in-flight
    // budget (all its requests come from one, unnamed) would refuse what they would not.
    let options = glperf_server::Options {
        limits: glperf_server::limits::Limits {
            post_rate: 0.0,
            max_in_flight_per_client: 512,
            ..Default::default()
        },
        ..Default::default()
    };
    let router = glperf_server::app_with(state.clone(), &options);
    let counter = in_flight.clone();
    let task = tokio::spawn(async move {
        let rng = std::sync::Arc::new(std::sync::Mutex::new(Rng(0x005E_ED0F_10AD)));
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate as f64));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut pending = tokio::task::JoinSet::new();
        let mut k = 0usize;
        let (mut ok, mut failed) = (0, 0);
        loop {
            if !*switched.borrow_and_update() {
                tokio::select! {
                    _ = &mut stopped => break,
                    _ = switched.changed() => continue,
                }
            }
            tokio::select! {
                _ = &mut stopped => break,
                _ = tick.tick() => {
                    if !*switched.borrow() {
                        continue;
                    }
                    let g = k * 7919 % gpus;
                    let router = router.clone();
                    let rng = rng.clone();
                    counter.fetch_add(1, Ordering::AcqRel);
                    let counter = counter.clone();
                    pending.spawn(async move {
                        let body = glperf_server::lane::compute(move || {
                            let mut rng = rng.lock().unwrap_or_else(|e| e.into_inner());
                            let run = make_run(g, runs_per_gpu - 1, runs_per_gpu, 1.0, &mut rng, Utc::now());
                            serde_json::to_vec(&run)
                        })
                        .await;
                        let stored = match body {
                            Ok(body) => post_run(router, body).await,
                            Err(e) => {
                                eprintln!("encoding a run failed: {e}");
                                false
                            }
                        };
                        counter.fetch_sub(1, Ordering::AcqRel);
                        stored
                    });
                    k += 1;
                }
            }
            while let Some(r) = pending.try_join_next() {
                if matches!(r, Ok(true)) {
                    ok += 1
                } else {
                    failed += 1
                }
            }
        }
        while let Some(r) = pending.join_next().await {
            if matches!(r, Ok(true)) {
                ok += 1
            } else {
                failed += 1
            }
        }
        (ok, failed)
    });
    SteadyIngest {
        on,
        in_flight,
        stop,
        task,
    }
}

/// One `POST /api/v1/runs` through the router: true when it was stored (201); what else it
/// got is printed.
async fn post_run(router: axum::Router, body: Vec<u8>) -> bool {
    let Ok(req) = Request::post("/api/v1/runs")
        .header("content-type", "application/json")
        .body(Body::from(body))
    else {
        return false;
    };
    match router.oneshot(req).await {
        Ok(res) if res.status() == StatusCode::CREATED => true,
        Ok(res) => {
            let status = res.status();
            let body = res.into_body().collect().await.map(|b| b.to_bytes());
            let text = body
                .as_deref()
                .map(String::from_utf8_lossy)
                .unwrap_or_default();
            eprintln!("a submission was answered {status}: {text}");
            false
        }
        Err(e) => {
            eprintln!("a submission failed: {e}");
            false
        }
    }
}

/// Compares every distinct frame with its scene's reference before the pages are timed, as a
/// live site has long done by the time it holds 100,000 runs: scene 3 through the server's own
/// path (a request, then the background comparer, timed), the other scenes by storing the result
/// that comparison gives for these synthetic frames (one picture per scene, so identical).
async fn compare_frames(store: &Store, db: &SqlitePool) -> anyhow::Result<()> {
    use glperf_server::images::view::{scene_images, ReferenceChoice, Window};
    let suite: String =
        sqlx::query_scalar("SELECT suite_version FROM runs ORDER BY seq DESC LIMIT 1")
            .fetch_one(db)
            .await?;
    let one = Window {
        offset: 0,
        limit: 1,
    };
    let state = |n: u8| {
        let suite = suite.clone();
        async move {
            let v = scene_images(store, Some(&suite), n, &ReferenceChoice::default(), one).await?;
            let g = v.sizes.first().context("no frames seeded")?;
            anyhow::Ok((g.reference.sha256.clone(), g.uncompared, g.distinct_images))
        }
    };
    let start = Instant::now();
    let (_, first_left, distinct) = state(3).await?;
    let first_visit = start.elapsed();
    loop {
        let (_, left, _) = state(3).await?;
        if left == 0 {
            break;
        }
        ensure!(
            start.elapsed() < Duration::from_secs(600),
            "scene 3 not compared after 10 min"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let took = start.elapsed().as_secs_f64();
    println!(
        "scene 3: {distinct} distinct frames; a first visit took {:.0} ms and left {first_left} \
         to the background comparer, which compared them in {took:.1} s ({:.1} ms a frame)",
        first_visit.as_secs_f64() * 1e3,
        took * 1e3 / first_left.max(1) as f64
    );
    for n in [1u8, 2, 4, 5] {
        let (reference, _, _) = state(n).await?;
        sqlx::query(
            "INSERT OR IGNORE INTO image_comparisons (sha256, reference, psnr_db, max_diff,
                                                     diff_pixels, pixels)
             SELECT DISTINCT sha256, ?1, NULL, 0, 0, width * height FROM image_usage
             WHERE scene = ?2 AND sha256 != ?1",
        )
        .bind(&reference)
        .bind(i64::from(n))
        .execute(db)
        .await?;
    }
    Ok(())
}

/// Seeds the database, checks every summary row against the generated results, fills the
/// per-driver cache and compares the frames: the state a live site is in before it is timed.
async fn prepare(
    store: &Store,
    db: &SqlitePool,
    gpus: usize,
    runs_per_gpu: usize,
) -> anyhow::Result<()> {
    let start = Instant::now();
    let groups = seed(store, gpus, runs_per_gpu).await?;
    println!(
        "seeded {} runs across {gpus} GPUs ({} summary rows) in {:.1} s",
        gpus * runs_per_gpu,
        groups.len(),
        start.elapsed().as_secs_f64()
    );
    let start = Instant::now();
    seed_images(db, gpus).await?;
    let size = glperf_server::images::store::size(store).await?;
    let body: f64 = sqlx::query_scalar("SELECT AVG(length(body)) FROM runs")
        .fetch_one(db)
        .await?;
    println!(
        "image store: {} distinct frames (2 per scene per GPU), {:.1} MB of PNG          ({:.0} kB each), seeded in {:.1} s; mean run body {:.1} kB (frames are not in it)",
        size.images,
        size.bytes as f64 / 1e6,
        size.bytes as f64 / size.images.max(1) as f64 / 1e3,
        start.elapsed().as_secs_f64(),
        body / 1e3
    );
    sqlx::query("ANALYZE").execute(db).await?;
    for ((gpu_id, suite, scene), cells) in &groups {
        let theirs = stored_summary(db, *gpu_id, suite, *scene).await?;
        let ours = summarise(*scene, cells);
        ensure!(
            close(&ours, &theirs),
            "GPU {gpu_id} scene {scene}: expected {ours:?}, stored {theirs:?}"
        );
    }
    check_against_ingest(store, groups).await?;
    println!("every summary row matches the generated results, before and after one insert_run");
    let start = Instant::now();
    let refreshed = derived::refresh_stale(store).await?;
    let changes: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM driver_changes")
        .fetch_one(db)
        .await?;
    println!(
        "per-driver cache of {refreshed} GPUs filled in {:.1} s ({changes} driver changes found)",
        start.elapsed().as_secs_f64()
    );

    compare_frames(store, db).await?;

    Ok(())
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let gpus = env_usize("GLPERF_BENCH_GPUS", 1000);
    let runs_per_gpu = env_usize("GLPERF_BENCH_RUNS_PER_GPU", 100);
    // At least 100 requests each: a p99 of fewer is the slowest request, not a percentile.
    let requests = env_usize("GLPERF_BENCH_REQUESTS", 100);
    let dir = tempfile::tempdir()?;
    // GLPERF_BENCH_DB keeps the seeded database for a look at query plans afterwards.
    let path = std::env::var("GLPERF_BENCH_DB")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| dir.path().join("bench.db"));
    let reuse = std::env::var_os("GLPERF_BENCH_REUSE").is_some() && path.exists();
    if !reuse {
        let _ = std::fs::remove_file(&path);
    }
    let url = format!("sqlite://{}", path.display());
    let store = open_database(&url).await?;
    let db = store.sqlite_writer().context("a SQLite store")?.clone();
    if reuse {
        println!("timing the database already seeded at {}", path.display());
    } else {
        prepare(&store, &db, gpus, runs_per_gpu).await?;
    }
    let endpoints = endpoints(&db, runs_per_gpu).await?;
    let state = AppState { db: store.clone() };
    let under_load = env_usize("GLPERF_BENCH_INGEST_RATE", 100);
    println!();
    println!("idle:");
    let (_, failures, over) = time_all(&state, &endpoints, requests).await;
    ensure!(failures.is_empty(), "endpoints failed: {failures:?}");
    if under_load > 0 {
        println!();
        println!(
            "idle and while {under_load} runs/s arrive through POST /api/v1/runs, alternating \
             in at least {MIN_ROUNDS} rounds of blocks of {BLOCK} requests or {} ms, whichever \
             is longer, each request after a random pause of mean {} ms:",
            BLOCK_TIME.as_millis(),
            mean_gap().as_secs_f64() * 1e3
        );
        println!(
            "{:<44} {:>9} {:>9} {:>11} {:>11} {:>7} {:>7} {:>7}",
            "endpoint",
            "idle med",
            "idle p99",
            "ingest med",
            "ingest p99",
            "ratio",
            "n idle",
            "n load"
        );
        let ingest = steady_ingest(&state, gpus, runs_per_gpu, under_load);
        let mut pairs = Vec::new();
        let mut failures = Vec::new();
        for (label, uri) in &endpoints {
            match time_alternating(&state, label, uri, requests, &ingest).await {
                Ok(pair) => {
                    print_pair(&pair);
                    pairs.push(pair);
                }
                Err(e) => {
                    println!("{label:<44} FAILED: {e:#}");
                    failures.push(label.to_string());
                }
            }
        }
        let (sent, errors) = ingest.stop().await;
        println!("ingest beside the requests: {sent} runs stored, {errors} errors");
        ensure!(
            failures.is_empty(),
            "endpoints failed under ingest: {failures:?}"
        );
        ensure!(
            errors == 0,
            "{errors} submissions failed under the page load"
        );
        print_loaded(&pairs);
    }
    let size = glperf_server::images::store::size(&store).await?;
    println!(
        "\nimage store after the requests: {} frames, {:.1} MB; thumbnail cache {} \
         thumbnails, {:.2} MB",
        size.images,
        size.bytes as f64 / 1e6,
        size.thumbnails,
        size.thumbnail_bytes as f64 / 1e6
    );
    // A loaded machine can say so: GLPERF_BENCH_NO_BUDGET=1 reports without failing.
    if std::env::var_os("GLPERF_BENCH_NO_BUDGET").is_none() {
        ensure!(over.is_empty(), "pages over their latency budget: {over:?}");
    }
    Ok(())
}

/// The newest run's GPU slug and id, and a compare path of that GPU and three others.
async fn newest_run(db: &SqlitePool) -> anyhow::Result<(String, String, String)> {
    let (slug, run_id): (String, String) = sqlx::query_as(
        "SELECT g.slug, r.id FROM runs r JOIN gpus g ON g.id = r.gpu_id ORDER BY r.seq DESC LIMIT 1",
    )
    .fetch_one(db)
    .await?;
    let others: Vec<String> =
        sqlx::query_scalar("SELECT slug FROM gpus ORDER BY id LIMIT 3 OFFSET 10")
            .fetch_all(db)
            .await?;
    let compare = format!(
        "/compare?gpu={slug}{}",
        others
            .iter()
            .map(|s| format!("&gpu={s}"))
            .collect::<String>()
    );
    Ok((slug, run_id, compare))
}

/// Every endpoint timed, labelled, on the newest run's GPU and three others
/// (`GLPERF_BENCH_ONLY` keeps those whose label contains it).
async fn endpoints(
    db: &SqlitePool,
    runs_per_gpu: usize,
) -> anyhow::Result<Vec<(&'static str, String)>> {
    let (slug, run_id, compare) = newest_run(db).await?;
    let endpoints: Vec<(&'static str, String)> = vec![
        ("page  /", "/".to_owned()),
        (
            "page  /?renderer=hardware&vendor=AMD",
            "/?renderer=hardware&vendor=AMD".to_owned(),
        ),
        ("page  /?suite=<old>", format!("/?suite={SUITE_OLD}")),
        ("page  /?format=csv", "/?format=csv".to_owned()),
        ("page  /?format=json", "/?format=json".to_owned()),
        ("page  /scenes/1", "/scenes/1".to_owned()),
        ("page  /scenes/5", "/scenes/5".to_owned()),
        ("page  /gpus/{slug} (10 drivers)", format!("/gpus/{slug}")),
        ("page  /changes", "/changes".to_owned()),
        (
            "page  /changes?vendor=AMD",
            "/changes?vendor=AMD".to_owned(),
        ),
        (
            "page  /images/{sha}/thumb",
            format!("/images/{}/thumb", frame_sha(0, 3, 0)),
        ),
        ("page  /runs/{id}", format!("/runs/{run_id}")),
        ("page  /compare (4 GPUs)", compare),
        (
            "page  /reference/thesis-2012",
            "/reference/thesis-2012".to_owned(),
        ),
        ("api   /api/v1/gpus", "/api/v1/gpus".to_owned()),
        (
            "api   /api/v1/gpus/{slug}/scenes",
            format!("/api/v1/gpus/{slug}/scenes"),
        ),
        (
            "api   /api/v1/gpus/{slug}/scenes?driver=",
            format!(
                "/api/v1/gpus/{slug}/scenes?driver={}",
                driver_of(runs_per_gpu - 1, runs_per_gpu)
            ),
        ),
        ("api   /api/v1/changes", "/api/v1/changes".to_owned()),
        (
            "api   /api/v1/scenes/1/results",
            "/api/v1/scenes/1/results".to_owned(),
        ),
        (
            "api   /api/v1/scenes/3/images",
            "/api/v1/scenes/3/images".to_owned(),
        ),
        ("api   /api/v1/runs/{id}", format!("/api/v1/runs/{run_id}")),
        (
            "api   /api/v1/runs?gpu={slug}&limit=50",
            format!("/api/v1/runs?gpu={slug}&limit=50"),
        ),
        ("api   /api/openapi.json", "/api/openapi.json".to_owned()),
        ("api   /healthz", "/healthz".to_owned()),
    ];
    let only = std::env::var("GLPERF_BENCH_ONLY").unwrap_or_default();
    Ok(endpoints
        .into_iter()
        .filter(|(l, _)| l.contains(only.as_str()))
        .collect())
}

/// One endpoint's line of the alternating table.
fn print_pair((idle, loaded): &(Timing, Timing)) {
    let ratio = loaded.p99.as_secs_f64() / idle.p99.as_secs_f64().max(1e-9);
    println!(
        "{:<44} {:>9.2} {:>9.2} {:>11.2} {:>11.2} {:>7.2} {:>7} {:>7}",
        idle.label,
        idle.median.as_secs_f64() * 1e3,
        idle.p99.as_secs_f64() * 1e3,
        loaded.median.as_secs_f64() * 1e3,
        loaded.p99.as_secs_f64() * 1e3,
        ratio,
        idle.requests,
        loaded.requests
    );
}

/// The alternating table's verdict: which endpoints got over twice slower at p99.
fn print_loaded(pairs: &[(Timing, Timing)]) {
    println!(
        "(columns: idle median and p99 ms, under ingest median and p99 ms, p99 ratio, requests \
         timed idle and under ingest)"
    );
    let slower: Vec<String> = pairs
        .iter()
        .filter_map(|(i, l)| {
            let ratio = l.p99.as_secs_f64() / i.p99.as_secs_f64().max(1e-9);
            (ratio > 2.0).then(|| format!("{}: {ratio:.2}x", i.label))
        })
        .collect();
    if slower.is_empty() {
        println!(
            "every p99 under ingest is within 2x its idle p99 ({} endpoints)",
            pairs.len()
        );
    } else {
        println!(
            "{} of {} within 2x; over 2x its idle p99 under ingest: {slower:?}",
            pairs.len() - slower.len(),
            pairs.len()
        );
    }
}
