//! Measuring one scene: renderer, warm-up and clock choice, timed loop, statistics, final frame.

use sha2::{Digest, Sha256};

use glperf_shared::{ImageInfo, SceneResult, SceneStatus, TimingSource};

use super::{stats, timed_loop, warm_up, FrameSource, FrameTimer, MeasureOptions, ProgressSink};
use crate::gl::context::GlContext;
use crate::gl::timer::{TimerRing, DEFAULT_RING};
use crate::scene::{Overrides, SceneDesc, SceneError, SceneRenderer, TargetFormat};

impl FrameSource for SceneRenderer<'_> {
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
            },
            warmup_frames: 0,
            warmup_s: 0.0,
            gpu_cpu_ratio: f64::NAN,
            wall_s: 0.0,
            inside_gl_s: 0.0,
            reached_target: false,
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

/// Measures one scene at `width`×`height`. Never fails: a scene that cannot be built or
/// measured is reported with status `compile_failed` or `failed` and the reason, so the other
/// scenes still run.
pub fn measure_scene(
    ctx: &GlContext,
    desc: &'static SceneDesc,
    width: u32,
    height: u32,
    opts: &MeasureOptions,
    progress: &dyn ProgressSink,
) -> SceneMeasurement {
    measure_scene_with(
        ctx,
        desc,
        width,
        height,
        opts,
        &Overrides::default(),
        progress,
    )
}

/// [`measure_scene`] with the scene changed by `overrides` (tests use
/// `force_compile_error` to walk the compile-failure path on any driver).
pub fn measure_scene_with(
    ctx: &GlContext,
    desc: &'static SceneDesc,
    width: u32,
    height: u32,
    opts: &MeasureOptions,
    overrides: &Overrides,
    progress: &dyn ProgressSink,
) -> SceneMeasurement {
    let id = desc.id;
    let mut renderer =
        match SceneRenderer::new(ctx, desc, width, height, TargetFormat::Rgba8, overrides) {
            Ok(r) => r,
            Err(e) => {
                let (status, error) = classify(&e);
                tracing::warn!(scene = id, "scene not built: {error}");
                return SceneMeasurement::without_frames(id, status, error, 0.0);
            }
        };
    let compile_ms = renderer.compile_ms();

    let mut ring = match TimerRing::new(ctx.gl(), DEFAULT_RING) {
        Ok(r) => Some(r),
        Err(e) => {
            tracing::info!(
                scene = id,
                "no GPU timer queries ({e}); timing with glFinish"
            );
            None
        }
    };
    let warm = warm_up(
        &mut renderer,
        ring.as_mut().map(|r| r as &mut dyn FrameTimer),
        opts,
    );
    tracing::debug!(
        scene = id,
        frames = warm.frames,
        seconds = warm.wall_s,
        gpu_cpu_ratio = warm.gpu_cpu_ratio,
        "warm-up done, timing with {}",
        warm.timing_source.as_str()
    );
    let timer = match warm.timing_source {
        TimingSource::GpuTimer => ring.as_mut().map(|r| r as &mut dyn FrameTimer),
        TimingSource::CpuFinish => None,
    };
    let expected_fps = warm.frames as f64 / warm.wall_s.max(1e-9);
    let run = timed_loop(
        &mut renderer,
        timer,
        warm.next_frame,
        expected_fps,
        opts,
        progress,
    );
    drop(ring);

    let mut m = SceneMeasurement {
        warmup_frames: warm.frames,
        warmup_s: warm.wall_s,
        gpu_cpu_ratio: warm.gpu_cpu_ratio,
        wall_s: run.wall_s,
        inside_gl_s: run.inside_gl_s,
        reached_target: run.reached_target,
        ..SceneMeasurement::without_frames(id, SceneStatus::Ok, String::new(), compile_ms)
    };
    let Some(summary) = stats::summarize(&run.samples_ms) else {
        m.result.status = SceneStatus::Failed;
        m.result.error = Some(format!(
            "only {} frames in {:.1} s: too few for statistics",
            run.frames, run.wall_s
        ));
        return m;
    };

    // The final frame: the RGBA8 target still holds it after the loop's last finish.
    let pixels = renderer.read_rgba8();
    let sha256 = hex::encode(Sha256::digest(&pixels));
    drop(renderer);
    let nonfinite = match count_nonfinite(ctx, desc, width, height, overrides, run.last_frame) {
        Ok(n) => n,
        Err(e) => {
            m.result.status = SceneStatus::Failed;
            m.result.error = Some(format!("rendering the float check frame failed: {e}"));
            return m;
        }
    };

    let r = &mut m.result;
    r.error = None;
    if nonfinite > 0 {
        // Measured, but the image is broken: the numbers stay, the scene counts as failed.
        r.status = SceneStatus::Failed;
        r.error = Some(format!(
            "{nonfinite} pixels of the final frame (index {}) are NaN or infinite",
            run.last_frame
        ));
    }
    r.frames = run.frames;
    r.measured_s = run.wall_s;
    r.fps = run.frames as f64 / run.wall_s;
    r.timing_source = warm.timing_source;
    r.frame_ms = Some(summary.frame_ms);
    r.ci95_ms = summary.ci.half_width;
    r.rel_ci95 = summary.ci.rel;
    r.effective_samples = summary.ci.effective_samples;
    r.fps_1pct_low = summary.fps_1pct_low;
    r.error_vs_time = run.error_vs_time;
    r.image = Some(ImageInfo {
        sha256,
        nonfinite_pixels: nonfinite,
    });
    m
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
}
