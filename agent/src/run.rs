//! The main run (`glperf-agent` without a subcommand) as a library function: the context, the
//! interleaved measurement of the scenes, the history of results, the quick stability check,
//! the optional quality sweep, and the run assembled and validated against the wire rules.
//!
//! The command line parses its flags into [`SuiteOptions`] and calls [`run_suite`]; printing
//! the table, writing `--output` and `--frames` and submitting are its part.

use std::path::PathBuf;

use anyhow::Context as _;
use glperf_shared::{Machine, Run, Settings, SCHEMA_VERSION};

use crate::frame::Frame;
use crate::gl::context::{GlContext, GlInfo};
use crate::measure::history::{self, History};
use crate::measure::{self, MeasureOptions, SceneJob, SceneMeasurement};
use crate::report::RunProgressBar;
use crate::scene::{self, Overrides};
use crate::{quality, stability, sysinfo};

/// Which history of results a run reads and extends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HistoryChoice {
    /// Neither read nor write one (`--no-history`).
    Off,
    /// [`History::default_path`].
    Default,
    /// `--history FILE`.
    File(PathBuf),
}

/// What [`run_suite`] runs: the flags of the main run that decide the measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct SuiteOptions {
    /// Scene ids, in any order, repeats allowed (each is measured once, in id order).
    pub scenes: Vec<u8>,
    pub width: u32,
    pub height: u32,
    /// EGL device (`--device`); `None`: the first hardware device, else the software one.
    pub device: Option<usize>,
    pub target_rel_error: f64,
    pub min_time_s: f64,
    pub max_time_s: f64,
    pub history: HistoryChoice,
    /// Run the quick stability check (`--no-check` clears it).
    pub check: bool,
    /// Run the quality sweep (`--quality`).
    pub quality: bool,
    /// No progress bars or status lines.
    pub quiet: bool,
    /// Testing aid: these scenes' shaders fail to compile.
    pub force_compile_error: Vec<u8>,
    /// Testing aid: every scene's height scale multiplied by this.
    pub height_scale_factor: Option<f32>,
}

/// A finished run: the wire run, its JSON body (exactly what is POSTed) and its frames.
#[derive(Debug, Clone)]
pub struct SuiteRun {
    pub run: Run,
    pub body: Vec<u8>,
    pub frames: Vec<Frame>,
}

/// Measures the scenes of `opts`, then the check and the quality sweep if asked for, and
/// returns the validated run. Fails only where no run can be made (no context, a scene id not
/// in the suite, a quality sweep that cannot run, a run that fails its own validation); a scene
/// that cannot be built or measured is reported in the run instead.
pub fn run_suite(opts: &SuiteOptions) -> anyhow::Result<SuiteRun> {
    let started_at = chrono::Utc::now();
    let ctx = GlContext::headless(opts.device)?;
    let gl = ctx.info();
    let sys = sysinfo::collect();
    let gpu_facts = crate::gpu_facts::collect(&ctx);
    if !opts.quiet {
        eprintln!(
            "glperf-agent {}: {} ({}), {}x{}",
            env!("CARGO_PKG_VERSION"),
            gl.renderer,
            gl.version,
            opts.width,
            opts.height
        );
    }

    let measure_opts = MeasureOptions {
        target_rel_error: opts.target_rel_error,
        min_time_s: opts.min_time_s,
        max_time_s: opts.max_time_s,
        ..MeasureOptions::default()
    }
    .normalized();
    let jobs = scene_jobs(opts)?;
    let progress = RunProgressBar::start(opts.quiet);
    let mut measured = measure::measure_scenes(
        &ctx,
        &jobs,
        opts.width,
        opts.height,
        &measure_opts,
        &progress,
    );
    progress.finish();
    let suite_version = scene::suite_version();
    apply_history(opts, &gl, &suite_version, &mut measured, started_at);
    let (results, frames): (Vec<_>, Vec<_>) =
        measured.into_iter().map(|m| (m.result, m.frame)).unzip();
    let frames: Vec<Frame> = frames.into_iter().flatten().collect();

    let check = if opts.check {
        quick_check(&ctx, opts.quiet)
    } else {
        None
    };
    let quality = if opts.quality {
        Some(quality_sweep(&ctx, opts.quiet)?)
    } else {
        None
    };

    let run = Run {
        schema_version: SCHEMA_VERSION,
        id: uuid::Uuid::new_v4(),
        agent_version: env!("CARGO_PKG_VERSION").to_owned(),
        suite_version,
        started_at,
        machine: machine(gl, sys, gpu_facts),
        settings: Settings {
            width: opts.width,
            height: opts.height,
            target_rel_error: opts.target_rel_error,
            min_time_s: measure_opts.min_time_s,
            max_time_s: measure_opts.max_time_s,
        },
        scenes: results,
        check,
        quality,
    };
    glperf_shared::validate::validate(&run)
        .map_err(|e| anyhow::anyhow!("the run failed its own validation: {e}"))?;
    let body = serde_json::to_vec(&run).context("serialising the run")?;
    Ok(SuiteRun { run, body, frames })
}

/// One job per scene, in id order without repeats, with the testing aids applied.
fn scene_jobs(opts: &SuiteOptions) -> anyhow::Result<Vec<SceneJob>> {
    let mut scenes = opts.scenes.clone();
    scenes.sort_unstable();
    scenes.dedup();
    let mut jobs = Vec::with_capacity(scenes.len());
    for &id in &scenes {
        let desc = scene::scene(id).with_context(|| format!("scene {id} is not in the suite"))?;
        let overrides = Overrides {
            force_compile_error: opts.force_compile_error.contains(&id),
            height_scale: opts
                .height_scale_factor
                .map(|f| f * scene::params::HEIGHT_SCALE),
            ..Overrides::default()
        };
        jobs.push(SceneJob {
            overrides,
            ..SceneJob::new(desc)
        });
    }
    Ok(jobs)
}

/// Widens each scene's ± by the spread between reruns that the history knows for this GL
/// driver, size and suite, and appends the new results to it (a history that cannot be
/// written is a warning, never a failed run).
fn apply_history(
    opts: &SuiteOptions,
    gl: &GlInfo,
    suite_version: &str,
    measured: &mut [SceneMeasurement],
    started_at: chrono::DateTime<chrono::Utc>,
) {
    let mut history = match &opts.history {
        HistoryChoice::Off => History::in_memory(),
        HistoryChoice::File(path) => History::open(path),
        HistoryChoice::Default => History::open(&History::default_path()),
    };
    let new = history::apply(
        measured,
        &history,
        history::Prior::for_renderer(&gl.renderer),
        |scene| {
            history::key(
                &gl.renderer,
                &gl.version,
                opts.width,
                opts.height,
                suite_version,
                scene,
            )
        },
        started_at,
    );
    if let Err(e) = history.append(new) {
        tracing::warn!("cannot write the history of results: {e}");
    }
}

/// The quick stability check, or `None` (with a warning) when it could not run: the
/// measurement stands on its own, and the run then simply carries no check.
fn quick_check(ctx: &GlContext, quiet: bool) -> Option<glperf_shared::CheckReport> {
    if !quiet {
        eprintln!("stability check (quick, small size) ...");
    }
    match stability::run_check(ctx, &stability::CheckOptions::quick()) {
        Ok(report) => Some(report),
        Err(e) => {
            tracing::warn!("the stability check could not run: {e:#}");
            None
        }
    }
}

/// The default quality sweep.
fn quality_sweep(ctx: &GlContext, quiet: bool) -> anyhow::Result<glperf_shared::QualityReport> {
    if !quiet {
        eprintln!("quality sweep ...");
    }
    quality::run_quality(ctx, &quality::QualityOptions::default())
}

/// The run's `machine`: the GL strings, the system and the GPU facts.
fn machine(gl: GlInfo, sys: sysinfo::SystemInfo, gpu: Option<glperf_shared::GpuFacts>) -> Machine {
    Machine {
        gl_vendor: gl.vendor,
        gl_renderer: gl.renderer,
        gl_version: gl.version,
        glsl_version: gl.glsl_version,
        context: gl.context,
        os: sys.os,
        kernel: sys.kernel,
        cpu: sys.cpu,
        cpu_cores: sys.cpu_cores,
        memory_mb: sys.memory_mb,
        gpu,
    }
}
