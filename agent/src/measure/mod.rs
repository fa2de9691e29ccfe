//! The frame loop, the stopping rule and the statistics.
//!
//! A run measures its scenes in **interleaved rounds** ([`rounds::measure_rounds`]): after a
//! warm-up per scene ([`warm_up`], frames excluded, which also picks the clock), every round
//! gives each scene still running one stretch of frames, in an order that changes from round
//! to round. A shared machine (or a GPU that boosts and throttles) drifts on the time scale of
//! the whole run, so each scene's frames are spread over all of it, and its confidence
//! interval rests on the spread between rounds as well as within them ([`estimate`]). A scene
//! that has that interval within `target_rel_error`, after `min_rounds` rounds and `min_time_s`
//! seconds, runs as many rounds again and reports the widest interval since (see
//! [`rounds::CONFIRM_FACTOR`]); one that never does stops when measured for `max_time_s`.
//!
//! Every result is the wall clock's (`fps` = frames / wall time, and the mean and interval of
//! the same frames). The GPU timer is checked all run long ([`verdict`]): with timer queries
//! the frames are pipelined and the loop also keeps the timer's total and the CPU time spent
//! submitting; `bound` is judged per stretch; the result is labelled `gpu_timer` only where the
//! timer agrees with the wall clock within the run's own interval; a timer that cannot be right
//! is dropped, and the scene restarts its samples finished frame by frame (one method per
//! result).
//!
//! Inside a stretch nothing is allocated and nothing is read from disk: the sample buffers are
//! reserved before it for several times the frames it should draw, and it ends early rather
//! than grow them. The estimate, the progress display and the `/proc` reads of the machine's
//! load run between stretches.

pub mod binomial;
pub mod clock;
pub mod estimate;
pub mod history;
pub mod load;
pub mod rounds;
pub mod scene;
pub mod sim;
pub mod stats;
pub mod verdict;

use glperf_shared::TimingSource;

pub use clock::{Clock, WallClock};
pub use rounds::{measure_rounds, SceneTiming, Slot};
pub use scene::{measure_scenes, SceneJob, SceneMeasurement, IMAGE_FRAME};

/// How long and how precisely each scene is measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    /// A scene whose own `rel_ci95` is at or below this (after `min_rounds` and `min_time_s`)
    /// runs as many rounds again, then stops.
    pub target_rel_error: f64,
    /// Measured seconds per scene before the target may stop it.
    pub min_time_s: f64,
    /// Cap of a scene's measured seconds; the scene then reports the error it reached.
    pub max_time_s: f64,
    /// Fewest rounds before the target may stop a scene: with few rounds the spread between
    /// them is itself very uncertain, and a lucky low estimate would end the scene.
    pub min_rounds: usize,
    /// Rounds the stretch length is planned for when a scene runs to `max_time_s`.
    pub planned_rounds: usize,
    /// Warm-up lasts at least this long ...
    pub warmup_min_s: f64,
    /// ... and at least this many frames ...
    pub warmup_min_frames: u64,
    /// ... but never longer than this, so that a scene drawing a few frames per second on a
    /// software renderer does not spend most of its time budget warming up.
    pub warmup_max_s: f64,
}

/// Default `--min-time`, seconds per scene.
pub const DEFAULT_MIN_TIME_S: f64 = 2.0;
/// Default `--max-time`, seconds per scene: five scenes at 700×700 on a two-core software
/// renderer then finish in about two minutes; a GPU reaches the target long before.
pub const DEFAULT_MAX_TIME_S: f64 = 20.0;
/// Default `--target-error`.
pub const DEFAULT_TARGET_REL_ERROR: f64 = 0.01;
/// Default fewest rounds per scene: enough for the long-memory part of the interval
/// ([`estimate::MIN_ROUNDS_FOR_MEMORY`]), so no scene stops on an interval that cannot yet see
/// slow wander.
pub const DEFAULT_MIN_ROUNDS: usize = estimate::MIN_ROUNDS_FOR_MEMORY;

impl Default for MeasureOptions {
    fn default() -> Self {
        Self {
            target_rel_error: DEFAULT_TARGET_REL_ERROR,
            min_time_s: DEFAULT_MIN_TIME_S,
            max_time_s: DEFAULT_MAX_TIME_S,
            min_rounds: DEFAULT_MIN_ROUNDS,
            planned_rounds: 50,
            warmup_min_s: 1.0,
            warmup_min_frames: 60,
            warmup_max_s: 3.0,
        }
    }
}

/// [`MeasureOptions`] after [`MeasureOptions::normalized`], the only form the frame loop
/// ([`measure_scenes`], [`measure_rounds`]) takes: whoever builds the options normalizes them
/// once, and reads the normalized values (e.g. for the run's settings) from the same value.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalized(MeasureOptions);

impl std::ops::Deref for Normalized {
    type Target = MeasureOptions;
    fn deref(&self) -> &MeasureOptions {
        &self.0
    }
}

impl MeasureOptions {
    /// The options with `min_time_s` lowered to `max_time_s` where it exceeded it (a user
    /// asking for `--max-time 1` wants a short run, not an error about the default minimum).
    pub fn normalized(mut self) -> Normalized {
        self.min_time_s = self.min_time_s.min(self.max_time_s);
        self.min_rounds = self.min_rounds.max(estimate::MIN_ROUNDS_FOR_CI);
        self.planned_rounds = self.planned_rounds.max(self.min_rounds);
        Normalized(self)
    }

    /// Length of one stretch: short enough that `min_rounds` rounds fit in `min_time_s`, long
    /// enough that a scene running to `max_time_s` needs no more than `planned_rounds`.
    pub fn stretch_s(&self) -> f64 {
        let by_min = self.min_time_s / self.min_rounds.max(1) as f64;
        let by_max = self.max_time_s / self.planned_rounds.max(1) as f64;
        by_min.max(by_max).max(1e-3)
    }
}

/// What the frame loop drives: a scene renderer, or a simulated GPU in tests.
pub trait FrameSource {
    /// Makes the source's GL state current again; called once before each stretch, because
    /// the other scenes drew on the same context in between.
    fn bind(&mut self) {}
    /// Issues the commands of frame `frame` (lights and camera depend on the index only).
    fn draw(&mut self, frame: u64);
    /// Waits until the GPU has finished everything issued (`glFinish`).
    fn finish(&mut self);
}

/// A GPU clock whose results arrive some frames after the frame they time.
pub trait FrameTimer {
    /// Before a frame's commands; may return the time (ms) of an earlier frame.
    fn begin(&mut self) -> Option<f64>;
    /// After a frame's commands.
    fn end(&mut self);
    /// After `finish`: every result still in flight, oldest first.
    fn drain(&mut self, out: &mut dyn FnMut(f64));
}

impl FrameTimer for crate::gl::timer::TimerRing<'_> {
    fn begin(&mut self) -> Option<f64> {
        crate::gl::timer::TimerRing::begin(self)
    }
    fn end(&mut self) {
        crate::gl::timer::TimerRing::end(self)
    }
    fn drain(&mut self, out: &mut dyn FnMut(f64)) {
        crate::gl::timer::TimerRing::drain(self, out)
    }
}

/// One scene's line of the progress display.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneProgressLine {
    pub scene: u8,
    pub measured_s: f64,
    pub frames: u64,
    /// Current relative half-width (infinite before two rounds).
    pub rel_ci95: f64,
    pub done: bool,
}

/// The state of a run after each round.
#[derive(Debug, Clone, PartialEq)]
pub struct RunProgress {
    pub round: usize,
    /// Σ measured seconds so far over all scenes, and the most the run can still take.
    pub measured_s: f64,
    pub budget_s: f64,
    pub scenes: Vec<SceneProgressLine>,
}

/// Receives the run's state after each round (between stretches: may allocate, must not block).
pub trait ProgressSink {
    fn update(&self, progress: &RunProgress);
}

/// A sink that ignores everything (`--quiet`, tests, benchmarks).
pub struct NoProgress;

impl ProgressSink for NoProgress {
    fn update(&self, _: &RunProgress) {}
}

/// Outcome of [`warm_up`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmUp {
    pub frames: u64,
    pub wall_s: f64,
    pub timing_source: TimingSource,
    /// Σ GPU timer / Σ CPU time over the compared frames (NaN without a timer).
    pub gpu_cpu_ratio: f64,
    /// Index of the next frame to draw.
    pub next_frame: u64,
}

/// A warm-up GPU timer total below this fraction of the CPU clock's is not tried in the timed
/// part (llvmpipe reports about 2% of the real frame time at 700×700). The warm-up finishes
/// every frame, so CPU submission and GPU work add up there and a sound timer can read well
/// below 1; the timed part drops a timer that leaves this range unexplained and labels a result
/// `gpu_timer` only where the timer agrees with the wall clock within the run's interval.
pub const MIN_TRUSTED_RATIO: f64 = 0.5;
/// ... nor above this: the GPU cannot take longer than the CPU waited for it.
pub const MAX_TRUSTED_RATIO: f64 = 1.1;

/// Draws frames until the warm-up is over (both `warmup_min_s` and `warmup_min_frames`, capped
/// at `warmup_max_s`). Every warm-up frame is finished and timed by the CPU clock and, with a
/// `timer`, by the GPU timer too; over the second half of the frames (the first ones may
/// include lazy shader compilation on the CPU) the two totals are compared to decide which
/// clock the timed part tries first.
pub fn warm_up(
    source: &mut dyn FrameSource,
    mut timer: Option<&mut dyn FrameTimer>,
    clock: &dyn Clock,
    opts: &MeasureOptions,
) -> WarmUp {
    let mut cpu_ms: Vec<f64> = Vec::with_capacity(1024);
    let mut gpu_ms: Vec<f64> = Vec::with_capacity(1024);
    source.bind();
    let start = clock.now_s();
    let mut frame = 0u64;
    loop {
        let t0 = clock.now_s();
        if let Some(t) = timer.as_deref_mut() {
            if let Some(ms) = t.begin() {
                gpu_ms.push(ms);
            }
        }
        source.draw(frame);
        if let Some(t) = timer.as_deref_mut() {
            t.end();
        }
        source.finish();
        cpu_ms.push((clock.now_s() - t0) * 1e3);
        frame += 1;
        let elapsed = clock.now_s() - start;
        let done = elapsed >= opts.warmup_min_s && frame >= opts.warmup_min_frames;
        if done || elapsed >= opts.warmup_max_s {
            break;
        }
    }
    if let Some(t) = &mut timer {
        t.drain(&mut |ms| gpu_ms.push(ms));
    }
    let wall_s = clock.now_s() - start;

    let ratio = if timer.is_some() && gpu_ms.len() == cpu_ms.len() {
        let half = cpu_ms.len() / 2;
        let cpu: f64 = cpu_ms[half..].iter().sum();
        let gpu: f64 = gpu_ms[half..].iter().sum();
        if cpu > 0.0 {
            gpu / cpu
        } else {
            f64::NAN
        }
    } else {
        f64::NAN
    };
    let timing_source = if (MIN_TRUSTED_RATIO..=MAX_TRUSTED_RATIO).contains(&ratio) {
        TimingSource::GpuTimer
    } else {
        TimingSource::CpuFinish
    };
    WarmUp {
        frames: frame,
        wall_s,
        timing_source,
        gpu_cpu_ratio: ratio,
        next_frame: frame,
    }
}

#[cfg(test)]
mod tests {
    use super::sim::{SimGpu, SimScene};
    use super::*;

    fn quick() -> MeasureOptions {
        MeasureOptions {
            warmup_min_s: 0.05,
            warmup_min_frames: 10,
            warmup_max_s: 0.3,
            ..MeasureOptions::default()
        }
    }

    #[test]
    fn max_time_below_min_time_lowers_the_minimum() {
        let o = MeasureOptions {
            max_time_s: 1.0,
            ..MeasureOptions::default()
        }
        .normalized();
        assert_eq!(o.min_time_s, 1.0);
        assert!(o.stretch_s() * o.min_rounds as f64 <= 1.0 + 1e-9);
        let d = MeasureOptions::default().normalized();
        assert!((d.stretch_s() - 0.4).abs() < 1e-9, "{}", d.stretch_s());
    }

    #[test]
    fn warm_up_distrusts_a_timer_that_reports_a_fraction_of_the_frame() {
        let gpu = SimGpu::new();
        // GPU-bound: 0.05 ms to submit, 2 ms on the GPU.
        let mut scene = SimScene::constant(&gpu, 0.05, 2.0);
        // llvmpipe-like: the timer claims 2% of the real time.
        let mut low = gpu.timer(0.02);
        let w = warm_up(&mut scene, Some(&mut low), &gpu.clock(), &quick());
        assert_eq!(w.timing_source, TimingSource::CpuFinish);
        assert!(w.gpu_cpu_ratio < 0.05, "{}", w.gpu_cpu_ratio);
        assert!(w.frames >= 10 && w.wall_s >= 0.05);

        let mut sixty = gpu.timer(0.6);
        let w = warm_up(&mut scene, Some(&mut sixty), &gpu.clock(), &quick());
        assert_eq!(w.timing_source, TimingSource::GpuTimer);

        let mut good = gpu.timer(1.0);
        let w = warm_up(&mut scene, Some(&mut good), &gpu.clock(), &quick());
        assert_eq!(w.timing_source, TimingSource::GpuTimer);
        assert!(w.gpu_cpu_ratio > 0.95, "{}", w.gpu_cpu_ratio);

        let w = warm_up(&mut scene, None, &gpu.clock(), &quick());
        assert_eq!(w.timing_source, TimingSource::CpuFinish);
        assert!(w.gpu_cpu_ratio.is_nan());
    }

    #[test]
    fn warm_up_is_capped_for_slow_scenes() {
        let opts = MeasureOptions {
            warmup_min_frames: 1000,
            ..quick()
        };
        let gpu = SimGpu::new();
        let mut scene = SimScene::constant(&gpu, 0.1, 5.0);
        let w = warm_up(&mut scene, None, &gpu.clock(), &opts);
        assert!(w.frames < 1000);
        assert!(w.wall_s >= opts.warmup_max_s && w.wall_s < opts.warmup_max_s + 0.01);
    }
}
