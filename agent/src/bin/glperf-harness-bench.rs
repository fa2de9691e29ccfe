//! The harness's own cost: how much of each frame the measuring loop spends outside GL calls
//! (sample push, clock reads, stopping-rule checks, progress values), peak memory of a full
//! run, and how long a default run of the five scenes takes and whether each reached ±1%.
//!
//! `cargo run --release -p glperf-agent --bin glperf-harness-bench [-- WxH]` (default 700x700).

use std::time::Instant;

use glperf_agent::gl::context::GlContext;
use glperf_agent::measure::load::NoLoad;
use glperf_agent::measure::{
    self, measure_rounds, FrameSource, MeasureOptions, NoProgress, SceneJob, SceneMeasurement,
    Slot, WallClock,
};
use glperf_agent::report::RunProgressBar;
use glperf_agent::scene;

/// A frame source that does nothing: the loop's cost per frame with no GL work at all.
struct Nothing;

impl FrameSource for Nothing {
    fn draw(&mut self, _: u64) {}
    fn finish(&mut self) {}
}

fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?;
    let kb: f64 = line.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb / 1024.0)
}

fn main() -> anyhow::Result<()> {
    let size = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "700x700".to_owned());
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("size must be WxH, got {size}"))?;
    bare_loop();
    default_run(w, h)?;
    match peak_rss_mb() {
        Some(mb) => println!("peak RSS (VmHWM): {mb:.1} MiB"),
        None => println!("peak RSS: unavailable"),
    }
    Ok(())
}

/// 1. The bare loop: bookkeeping per frame when a frame costs nothing.
fn bare_loop() {
    let opts = MeasureOptions {
        target_rel_error: 1e-12,
        min_time_s: 1.0,
        max_time_s: 1.0,
        ..MeasureOptions::default()
    }
    .normalized();
    let mut nothing = Nothing;
    let mut slots = [Slot {
        scene: 1,
        source: &mut nothing,
        timer: None,
        first_frame: 0,
        expected_fps: 1e7,
    }];
    let bare = measure_rounds(
        &mut slots,
        &WallClock::new(),
        &mut NoLoad,
        &opts,
        &NoProgress,
    );
    let bare = &bare[0];
    let per_frame_ns = (bare.wall_s - bare.inside_gl_s) / bare.frames as f64 * 1e9;
    println!(
        "bare loop: {} frames in {:.2} s over {} rounds, {:.0} ns of bookkeeping per frame",
        bare.frames,
        bare.wall_s,
        bare.rounds.len(),
        per_frame_ns
    );
}

/// 2. A default run of every scene, interleaved, one line per scene.
fn default_run(w: u32, h: u32) -> anyhow::Result<()> {
    let ctx = GlContext::headless(None)?;
    let info = ctx.info();
    println!("renderer: {} | {}", info.renderer, info.version);
    println!("size {w}x{h}, defaults: {:?}", MeasureOptions::default());
    println!(
        "{:>5} {:>9} {:>9} {:>8} {:>8} {:>7} {:>7} {:>11} {:>10} {:>11}",
        "scene",
        "fps",
        "±%",
        "reached",
        "frames",
        "rounds",
        "timed_s",
        "harness_%",
        "harness_us",
        "source"
    );
    let suite_start = Instant::now();
    let jobs: Vec<SceneJob> = scene::REGISTRY.iter().map(SceneJob::new).collect();
    // The agent's own progress sink, its bar hidden (no terminal): its updates are part of
    // the measured bookkeeping.
    let progress = RunProgressBar::start(true);
    let opts = MeasureOptions::default().normalized();
    let ms = measure::measure_scenes(&ctx, &jobs, w, h, &opts, &progress);
    let mut all_reached = true;
    for m in &ms {
        all_reached &= m.reached_target;
        print_scene(m);
    }
    println!(
        "default five-scene run: {:.1} s (measurement only, no check), target reached in all: {}",
        suite_start.elapsed().as_secs_f64(),
        all_reached
    );
    Ok(())
}

/// One scene's line of [`default_run`], and its error if it did not run.
fn print_scene(m: &SceneMeasurement) {
    let r = &m.result;
    let per_frame_us = if r.frames > 0 {
        (m.wall_s - m.inside_gl_s) / r.frames as f64 * 1e6
    } else {
        f64::NAN
    };
    println!(
        "{:>5} {:>9.2} {:>9.3} {:>8} {:>8} {:>7} {:>7.2} {:>11.4} {:>10.2} {:>11}",
        r.scene,
        r.fps,
        r.rel_ci95 * 100.0,
        m.reached_target,
        r.frames,
        m.rounds,
        r.measured_s,
        m.harness_fraction() * 100.0,
        per_frame_us,
        r.timing_source.as_str()
    );
    if let Some(e) = &r.error {
        println!("      {}: {e}", r.status.as_str());
    }
}
