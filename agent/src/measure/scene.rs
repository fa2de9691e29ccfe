//! Measuring the scenes of a run: renderers, warm-up and clock choice per scene, the
//! interleaved rounds, statistics, the image at a fixed frame.

use glperf_shared::{
    ClockTotals, ImageInfo, SceneDiagnostics, SceneResult, SceneStatus, TimingSource,
};

use super::load;
use super::rounds::{measure_rounds, SceneTiming, Slot};
use super::{stats, warm_up, FrameSource, FrameTimer, Normalized, ProgressSink, WallClock, WarmUp};
use crate::frame::Frame;
use crate::gl::context::GlContext;
use crate::gl::timer::{TimerRing, DEFAULT_RING};
use crate::scene::{Overrides, SceneDesc, SceneError, SceneRenderer, TargetFormat};

impl FrameSource for SceneRenderer<'_> {
    fn bind(&mut self) {
        SceneRenderer::bind_state(self);
    }
    fn draw(&mut self, frame: u64) {
        SceneRenderer::draw(self, frame);
    }
    fn finish(&mut self) {
        SceneRenderer::finish(self);
    }
}

/// A scene's result plus what the harness benchmark wants to know about the loop itself.
#[derive(Debug, Clone)]
pub struct SceneMeasurement {
    pub result: SceneResult,
    /// Frames and seconds of the warm-up (not part of the result).
    pub warmup_frames: u64,
    pub warmup_s: f64,
    /// Σ GPU timer / Σ CPU clock over the warm-up (NaN without timer queries).
    pub gpu_cpu_ratio: f64,
    /// Wall time of the timed part and the part of it spent inside GL calls.
    pub wall_s: f64,
    pub inside_gl_s: f64,
    pub reached_target: bool,
    /// Rounds the scene was measured in.
    pub rounds: usize,
    /// The headline clock's totals of each round, for benchmarks that study the spread between
    /// rounds (not part of the result).
    pub round_totals: Vec<super::estimate::RoundTotal>,
    /// Relative half-width of the within-run batch means alone (the estimator before rounds),
    /// for the reproducibility benchmark's comparison.
    pub within_rel: f64,
    /// The frame `result.image.sha256` names, for the server's picture of it (`None` when the
    /// job did not check its image or the scene failed before drawing it).
    pub frame: Option<Frame>,
}

impl SceneMeasurement {
    fn without_frames(scene: u8, status: SceneStatus, error: String, compile_ms: f64) -> Self {
        Self {
            result: SceneResult {
                scene,
                status,
                error: Some(error),
                frames: 0,
                measured_s: 0.0,
                fps: 0.0,
                timing_source: TimingSource::CpuFinish,
                frame_ms: None,
                ci95_ms: 0.0,
                rel_ci95: 0.0,
                effective_samples: 0.0,
                fps_1pct_low: 0.0,
                compile_ms,
                error_vs_time: Vec::new(),
                image: None,
                diagnostics: Default::default(),
            },
            warmup_frames: 0,
            warmup_s: 0.0,
            gpu_cpu_ratio: f64::NAN,
            wall_s: 0.0,
            inside_gl_s: 0.0,
            reached_target: false,
            rounds: 0,
            round_totals: Vec::new(),
            within_rel: f64::NAN,
            frame: None,
        }
    }

    /// Frame-loop bookkeeping as a fraction of the timed wall time: everything that is not
    /// a GL call (sample push, clock reads, stopping-rule checks, progress values).
    pub fn harness_fraction(&self) -> f64 {
        if self.wall_s > 0.0 {
            ((self.wall_s - self.inside_gl_s) / self.wall_s).max(0.0)
        } else {
            f64::NAN
        }
    }
}

/// The error text of a scene that could not be built: compile and link failures carry the
/// driver's info log.
fn classify(e: &SceneError) -> (SceneStatus, String) {
    let status = if e.is_compile_failure() {
        SceneStatus::CompileFailed
    } else {
        SceneStatus::Failed
    };
    (status, truncate_log(e.to_string()))
}

/// Keeps a driver log within what the server stores
/// ([`glperf_shared::validate::MAX_ERROR_LOG_BYTES`]), cut at a character boundary.
fn truncate_log(mut log: String) -> String {
    const NOTE: &str = "\n[log truncated]";
    let max = glperf_shared::validate::MAX_ERROR_LOG_BYTES - NOTE.len();
    if log.len() > max {
        let mut cut = max;
        while !log.is_char_boundary(cut) {
            cut -= 1;
        }
        log.truncate(cut);
        log.push_str(NOTE);
    }
    log
}

/// The frame whose image is hashed and checked for NaN/Inf: a fixed index, so that two runs on
/// the same driver give the same `image.sha256` however long each scene ran. The server compares
/// the frames of one suite version as frames of the same index: changing this constant must
/// change [`crate::scene::suite_version`] as well.
pub const IMAGE_FRAME: u64 = 0;

/// A scene to measure: its declaration and the changes tests make to it.
pub struct SceneJob {
    pub desc: &'static SceneDesc,
    pub overrides: Overrides,
    /// Hash the frame at [`IMAGE_FRAME`] and count its NaN/Inf pixels (the benchmark does; the
    /// quality sweep, which compares its own float frames, need not).
    pub image: bool,
}

impl SceneJob {
    /// The scene as declared, with its image checked.
    pub fn new(desc: &'static SceneDesc) -> Self {
        Self {
            desc,
            overrides: Overrides::default(),
            image: true,
        }
    }
}

/// Measures `jobs` at `width`×`height` in interleaved rounds (see [`super::rounds`]). Never
/// fails: a scene that cannot be built or measured is reported with status `compile_failed`
/// or `failed` and the reason, and the other scenes still run.
pub fn measure_scenes(
    ctx: &GlContext,
    jobs: &[SceneJob],
    width: u32,
    height: u32,
    opts: &Normalized,
    progress: &dyn ProgressSink,
) -> Vec<SceneMeasurement> {
    let clock = WallClock::new();
    let (mut out, mut built) = build_renderers(ctx, jobs, width, height);
    let timer = tries_gpu_timer(&ctx.info().renderer);
    let mut rings: Vec<Option<TimerRing<'_>>> = Vec::with_capacity(built.len());
    let mut warms = Vec::with_capacity(built.len());
    for (k, renderer) in &mut built {
        let (ring, warm) = warm_up_scene(ctx, jobs[*k].desc.id, renderer, &clock, opts, timer);
        rings.push(ring);
        warms.push(warm);
    }

    let timings = {
        let mut slots: Vec<Slot<'_>> = built
            .iter_mut()
            .zip(rings.iter_mut())
            .zip(&warms)
            .map(|(((k, renderer), ring), warm)| Slot {
                scene: jobs[*k].desc.id,
                source: renderer as &mut dyn FrameSource,
                timer: match warm.timing_source {
                    TimingSource::GpuTimer => ring.as_mut().map(|r| r as &mut dyn FrameTimer),
                    TimingSource::CpuFinish => None,
                },
                first_frame: warm.next_frame,
                expected_fps: warm.frames as f64 / warm.wall_s.max(1e-9),
            })
            .collect();
        measure_rounds(
            &mut slots,
            &clock,
            &mut *load::system_probe(),
            opts,
            progress,
        )
    };
    drop(rings);

    for (((k, mut renderer), warm), timing) in built.into_iter().zip(warms).zip(timings) {
        let size = (width, height);
        out[k] = Some(finish_scene(
            ctx,
            &jobs[k],
            &mut renderer,
            size,
            &warm,
            timing,
        ));
    }
    out.into_iter().flatten().collect()
}

/// A renderer per job; a job that cannot be built gets its failed result in its place of the
/// first list, the built ones (with their job index) are the second.
#[allow(clippy::type_complexity)]
fn build_renderers<'c>(
    ctx: &'c GlContext,
    jobs: &[SceneJob],
    width: u32,
    height: u32,
) -> (
    Vec<Option<SceneMeasurement>>,
    Vec<(usize, SceneRenderer<'c>)>,
) {
    let mut out = Vec::with_capacity(jobs.len());
    let mut built = Vec::with_capacity(jobs.len());
    for (k, job) in jobs.iter().enumerate() {
        let id = job.desc.id;
        let format = TargetFormat::Rgba8;
        match SceneRenderer::new(ctx, job.desc, width, height, format, &job.overrides) {
            Ok(r) => {
                out.push(None);
                built.push((k, r));
            }
            Err(e) => {
                let (status, error) = classify(&e);
                tracing::warn!(scene = id, "scene not built: {error}");
                out.push(Some(SceneMeasurement::without_frames(
                    id, status, error, 0.0,
                )));
            }
        }
    }
    (out, built)
}

/// Whether the GPU timer is worth trying on the renderer named `renderer` (GL_RENDERER): not on
/// a software rasterizer. It has no GPU clock of its own: its `GL_TIME_ELAPSED` covers part of
/// the tile work (llvmpipe's reads 2–50× below the wall time, depending on the target size),
/// and where the warm-up's timer / wall ratio happens to land near [`super::MIN_TRUSTED_RATIO`]
/// (0.43–0.54 at 128×128 on llvmpipe) the choice flipped from rerun to rerun between finished
/// frames, pipelined ones and a dropped timer's restart, so the reruns of one scene were
/// measured by different methods (docs/measurements.md). There every frame is finished and
/// timed by the CPU clock, in every run.
pub fn tries_gpu_timer(renderer: &str) -> bool {
    !super::history::is_software_renderer(renderer)
}

/// The scene's timer ring (when `try_timer` and the context has timer queries) and its warm-up.
fn warm_up_scene<'c>(
    ctx: &'c GlContext,
    id: u8,
    renderer: &mut SceneRenderer<'_>,
    clock: &WallClock,
    opts: &Normalized,
    try_timer: bool,
) -> (Option<TimerRing<'c>>, WarmUp) {
    let ring = try_timer.then(|| TimerRing::new(ctx.gl(), DEFAULT_RING));
    let mut ring = match ring {
        None => {
            tracing::info!(scene = id, "software rasterizer: timing with glFinish");
            None
        }
        Some(Ok(r)) => Some(r),
        Some(Err(e)) => {
            tracing::info!(
                scene = id,
                "no GPU timer queries ({e}); timing with glFinish"
            );
            None
        }
    };
    let warm = warm_up(
        renderer,
        ring.as_mut().map(|r| r as &mut dyn FrameTimer),
        clock,
        opts,
    );
    tracing::debug!(
        scene = id,
        frames = warm.frames,
        seconds = warm.wall_s,
        gpu_cpu_ratio = warm.gpu_cpu_ratio,
        "warm-up done, trying {}",
        warm.timing_source.as_str()
    );
    (ring, warm)
}

/// Turns a scene's timing into its result: statistics, the clocks, the image at
/// [`IMAGE_FRAME`] and its NaN/Inf count.
fn finish_scene(
    ctx: &GlContext,
    job: &SceneJob,
    renderer: &mut SceneRenderer<'_>,
    (width, height): (u32, u32),
    warm: &WarmUp,
    t: SceneTiming,
) -> SceneMeasurement {
    let id = job.desc.id;
    let mut m = SceneMeasurement {
        warmup_frames: warm.frames,
        warmup_s: warm.wall_s,
        gpu_cpu_ratio: warm.gpu_cpu_ratio,
        wall_s: t.wall_s,
        inside_gl_s: t.inside_gl_s,
        reached_target: t.reached_target,
        rounds: t.rounds.len(),
        round_totals: t.rounds.clone(),
        ..SceneMeasurement::without_frames(
            id,
            SceneStatus::Ok,
            String::new(),
            renderer.compile_ms(),
        )
    };
    let summary = stats::summarize(&t.samples_ms);
    let (Some(summary), true) = (summary, t.wall_s > 0.0) else {
        // What was drawn is still reported (the quality sweep falls back on it).
        m.result.frames = t.frames;
        m.result.measured_s = t.wall_s;
        m.result.status = SceneStatus::Failed;
        m.result.error = Some(format!(
            "only {} frames in {:.1} s: too few for statistics",
            t.frames, t.wall_s
        ));
        return m;
    };
    let image = if job.image {
        match check_image(ctx, job, renderer, width, height) {
            Ok(image) => Some(image),
            Err(e) => {
                m.result.status = SceneStatus::Failed;
                m.result.error = Some(e);
                return m;
            }
        }
    } else {
        None
    };
    m.within_rel = t.estimate.map_or(summary.ci.rel, |e| e.within_rel);
    let shape = stats::summarize(&t.frame_times_ms).unwrap_or(summary);
    fill_result(&mut m.result, t, &summary, &shape, image.as_ref());
    m.frame = image.map(|(frame, _)| frame);
    m
}

/// The frame at [`IMAGE_FRAME`] and how many of its pixels are NaN or infinite.
fn check_image(
    ctx: &GlContext,
    job: &SceneJob,
    renderer: &mut SceneRenderer<'_>,
    width: u32,
    height: u32,
) -> Result<(Frame, u64), String> {
    let id = job.desc.id;
    renderer.bind_state();
    renderer.draw(IMAGE_FRAME);
    renderer.finish();
    let frame = Frame::new(id, width, height, renderer.read_rgba8());
    let n = count_nonfinite(ctx, job.desc, width, height, &job.overrides, IMAGE_FRAME)
        .map_err(|e| format!("rendering the float check frame failed: {e}"))?;
    Ok((frame, n))
}

/// The measured part of a result. `fps`, `frame_ms.mean` and `ci95_ms` all come from the
/// same wall-clock frames: `frame_ms.mean` = Σ samples / frames = wall time / frames. The
/// percentiles (`frame_ms` but its mean, `fps_1pct_low`) come from `shape`, the summary of the
/// frames' own times ([`SceneTiming::frame_times_ms`]: on GPU-bound pipelined frames the
/// wall-clock samples are the CPU's waits, not the frames).
fn fill_result(
    r: &mut SceneResult,
    t: SceneTiming,
    summary: &stats::Summary,
    shape: &stats::Summary,
    image: Option<&(Frame, u64)>,
) {
    r.error = None;
    let nonfinite = image.map_or(0, |(_, n)| *n);
    if nonfinite > 0 {
        // Measured, but the image is broken: the numbers stay, the scene counts as failed.
        r.status = SceneStatus::Failed;
        r.error = Some(format!(
            "{nonfinite} pixels of frame {IMAGE_FRAME} are NaN or infinite"
        ));
    }
    // One round only (a frame longer than --max-time): the batch means are all there is.
    let (half, rel, eff) = match &t.estimate {
        Some(e) => (e.half_width, e.rel, e.effective_samples),
        None => (
            summary.ci.half_width,
            summary.ci.rel,
            summary.ci.effective_samples,
        ),
    };
    r.frames = t.frames;
    r.measured_s = t.wall_s;
    r.fps = t.frames as f64 / t.wall_s;
    r.timing_source = t.verdict.timing_source;
    r.frame_ms = Some(glperf_shared::FrameStats {
        mean: summary.frame_ms.mean,
        ..shape.frame_ms
    });
    r.ci95_ms = half;
    r.rel_ci95 = rel;
    r.effective_samples = eff;
    r.fps_1pct_low = shape.fps_1pct_low;
    r.error_vs_time = t.error_vs_time;
    r.image = image.map(|(frame, nonfinite_pixels)| ImageInfo {
        sha256: frame.sha256.clone(),
        nonfinite_pixels: *nonfinite_pixels,
    });
    r.diagnostics = SceneDiagnostics {
        bound: t.verdict.bound,
        rounds: Some(t.rounds.len() as u32),
        drift_rel: t.estimate.map(|e| e.drift_rel),
        stationary: t.estimate.map(|e| e.stationary),
        clocks: Some(ClockTotals {
            wall_s: t.wall_s,
            gpu_s: t.gpu_s,
            submit_s: t.submit_s,
            note: t.verdict.note,
        }),
        load: t.load,
        // Added by `history::apply`, which knows the earlier runs.
        reruns: None,
    };
}

/// Renders frame `frame` into an RGBA32F target and counts pixels with a NaN or infinite
/// channel (an RGBA8 target would clamp them away).
fn count_nonfinite(
    ctx: &GlContext,
    desc: &'static SceneDesc,
    width: u32,
    height: u32,
    overrides: &Overrides,
    frame: u64,
) -> Result<u64, SceneError> {
    let mut float = SceneRenderer::new(ctx, desc, width, height, TargetFormat::Rgba32f, overrides)?;
    float.draw(frame);
    float.finish();
    let px = float.read_rgba32f();
    Ok(px
        .chunks_exact(4)
        .filter(|p| p.iter().any(|c| !c.is_finite()))
        .count() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_logs_are_cut_to_what_the_server_takes() {
        let cut = truncate_log("é".repeat(20_000));
        assert!(cut.len() <= glperf_shared::validate::MAX_ERROR_LOG_BYTES);
        assert!(cut.ends_with("[log truncated]"));
        assert_eq!(truncate_log("short".into()), "short");
    }

    #[test]
    fn only_a_hardware_renderer_tries_the_gpu_timer() {
        assert!(!tries_gpu_timer("llvmpipe (LLVM 15.0.6, 256 bits)"));
        assert!(!tries_gpu_timer("softpipe"));
        assert!(tries_gpu_timer("NVIDIA H100 80GB HBM3/PCIe/SSE2"));
        assert!(tries_gpu_timer(
            "AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 15.0.7)"
        ));
    }
}
