//! The frame loop and the stopping rule.
//!
//! Per scene ([`scene::measure_scene`]): build the renderer (compile time recorded), warm up
//! (frames excluded) while comparing the GPU timer with the CPU clock to choose the timing
//! source, then run the timed loop of this module until the 95% CI of the mean frame time is
//! within `target_rel_error` (after `min_time_s`) or `max_time_s` has passed.
//!
//! The timed loop ([`timed_loop`]) does no I/O and no allocation per frame: the sample buffer is
//! preallocated for `max_time_s` at twice the frame rate seen in the warm-up, and it only grows
//! at a check, never inside a frame. Checks (the O(N) batch-means estimate, `error_vs_time`
//! checkpoints, the progress value) run between frames every 0.1 s or 2% of the elapsed time,
//! whichever is longer, so their cost stays a fixed small fraction of the run.

pub mod scene;
pub mod stats;

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use glperf_shared::{ErrorPoint, TimingSource};

pub use scene::{measure_scene, measure_scene_with, SceneMeasurement};

/// How long and how precisely each scene is measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    /// Stop once `rel_ci95` is at or below this (after `min_time_s`).
    pub target_rel_error: f64,
    pub min_time_s: f64,
    /// Hard cap of the timed part; the scene then reports the error it reached.
    pub max_time_s: f64,
    /// Warm-up lasts at least this long ...
    pub warmup_min_s: f64,
    /// ... and at least this many frames ...
    pub warmup_min_frames: u64,
    /// ... but never longer than this, so that a scene drawing a few frames per second on a
    /// software renderer does not spend most of its time budget warming up.
    pub warmup_max_s: f64,
    /// First `error_vs_time` checkpoint; the next ones double it.
    pub first_checkpoint_s: f64,
    /// Shortest interval between stopping-rule checks.
    pub check_interval_s: f64,
    /// Fewest frames before the target may stop a scene early. With few batches the variance
    /// of the batch means is itself very uncertain (2 batches: one degree of freedom), so a
    /// lucky low estimate would end the scene; 100 frames give 10 batches.
    pub min_stop_frames: u64,
}

/// Default `--min-time`, seconds per scene.
pub const DEFAULT_MIN_TIME_S: f64 = 2.0;
/// Default `--max-time`, seconds per scene.
pub const DEFAULT_MAX_TIME_S: f64 = 15.0;
/// Default `--target-error`.
pub const DEFAULT_TARGET_REL_ERROR: f64 = 0.01;

impl Default for MeasureOptions {
    fn default() -> Self {
        Self {
            target_rel_error: DEFAULT_TARGET_REL_ERROR,
            min_time_s: DEFAULT_MIN_TIME_S,
            max_time_s: DEFAULT_MAX_TIME_S,
            warmup_min_s: 1.0,
            warmup_min_frames: 60,
            warmup_max_s: 3.0,
            first_checkpoint_s: 0.25,
            check_interval_s: 0.1,
            min_stop_frames: 100,
        }
    }
}

/// What the frame loop drives: a scene renderer, or a synthetic source in tests.
pub trait FrameSource {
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

/// Receives the state of the timed loop at each check. Implementations must not block or
/// allocate: the progress bar stores these in atomics and draws from its own thread.
pub trait ProgressSink {
    fn update(&self, elapsed_s: f64, frames: u64, rel_ci95: f64);
}

/// A sink that ignores everything (`--quiet`, tests, benchmarks).
pub struct NoProgress;

impl ProgressSink for NoProgress {
    fn update(&self, _: f64, _: u64, _: f64) {}
}

/// Lock-free latest values of a running scene, for a progress display on another thread.
#[derive(Debug, Default)]
pub struct ProgressState {
    elapsed_s: AtomicU64,
    frames: AtomicU64,
    rel_ci95: AtomicU64,
}

impl ProgressState {
    pub fn new() -> Self {
        let s = Self::default();
        s.rel_ci95.store(f64::INFINITY.to_bits(), Ordering::Relaxed);
        s
    }
    pub fn elapsed_s(&self) -> f64 {
        f64::from_bits(self.elapsed_s.load(Ordering::Relaxed))
    }
    pub fn frames(&self) -> u64 {
        self.frames.load(Ordering::Relaxed)
    }
    pub fn rel_ci95(&self) -> f64 {
        f64::from_bits(self.rel_ci95.load(Ordering::Relaxed))
    }
}

impl ProgressSink for ProgressState {
    fn update(&self, elapsed_s: f64, frames: u64, rel_ci95: f64) {
        self.elapsed_s.store(elapsed_s.to_bits(), Ordering::Relaxed);
        self.frames.store(frames, Ordering::Relaxed);
        self.rel_ci95.store(rel_ci95.to_bits(), Ordering::Relaxed);
    }
}

/// Outcome of [`timed_loop`].
#[derive(Debug, Clone)]
pub struct LoopResult {
    /// Per-frame times, ms, in frame order (GPU timer or CPU clock around `glFinish`).
    pub samples_ms: Vec<f64>,
    /// Frames drawn in the timed part.
    pub frames: u64,
    /// Wall time of the timed part, from before the first frame to after the last finished.
    pub wall_s: f64,
    /// Wall time spent inside the frame source and timer calls (GL work and waiting on it);
    /// `wall_s - inside_gl_s` is the harness's own cost.
    pub inside_gl_s: f64,
    pub error_vs_time: Vec<ErrorPoint>,
    /// Index of the last frame drawn.
    pub last_frame: u64,
    /// True when the loop stopped because the target error was reached.
    pub reached_target: bool,
    /// Stopping-rule checks made.
    pub checks: u64,
}

/// Most `error_vs_time` points per scene (checkpoints plus the final point).
pub const MAX_ERROR_POINTS: usize = 64;

/// Samples the preallocated buffer holds at least, whatever the warm-up rate said.
const MIN_CAPACITY: usize = 4096;

/// Runs frames from `first_frame` on until the stopping rule says stop.
///
/// With a `timer`, the frame time is the GPU's (`GL_TIME_ELAPSED`, read back a few frames
/// later) and frames are not finished one by one, so CPU and GPU overlap as in an
/// application; without one it is the CPU clock around `draw` + `finish`. Either way `fps`
/// comes from `frames / wall_s`.
pub fn timed_loop<S: FrameSource + ?Sized>(
    source: &mut S,
    mut timer: Option<&mut dyn FrameTimer>,
    first_frame: u64,
    expected_fps: f64,
    opts: &MeasureOptions,
    progress: &dyn ProgressSink,
) -> LoopResult {
    let expected = if expected_fps.is_finite() && expected_fps > 0.0 {
        (opts.max_time_s * expected_fps * 2.0).ceil()
    } else {
        0.0
    };
    // Bounded at 2^26 samples (512 MiB would be absurd; 64 Mi frames at 20 s is 3 MHz).
    let capacity = (expected as usize).clamp(MIN_CAPACITY, 1 << 26);
    let mut samples: Vec<f64> = Vec::with_capacity(capacity);
    let mut error_vs_time = Vec::with_capacity(MAX_ERROR_POINTS);

    let mut frame = first_frame;
    let mut frames = 0u64;
    let mut inside_gl = 0.0f64;
    let mut next_checkpoint = opts.first_checkpoint_s;
    let mut next_check = opts.check_interval_s;
    let mut checks = 0u64;
    let mut reached_target = false;

    let start = Instant::now();
    loop {
        let t0 = Instant::now();
        match timer.as_deref_mut() {
            Some(t) => {
                if let Some(ms) = t.begin() {
                    samples.push(ms);
                }
                source.draw(frame);
                t.end();
            }
            None => {
                source.draw(frame);
                source.finish();
            }
        }
        let t1 = Instant::now();
        let gl_s = (t1 - t0).as_secs_f64();
        inside_gl += gl_s;
        if timer.is_none() {
            samples.push(gl_s * 1e3);
        }
        frame += 1;
        frames += 1;

        let elapsed = (t1 - start).as_secs_f64();
        let full = samples.len() == samples.capacity();
        if elapsed < next_check && !full && elapsed < opts.max_time_s {
            continue;
        }

        // A check, between frames.
        checks += 1;
        next_check = elapsed + opts.check_interval_s.max(0.02 * elapsed);
        if samples.capacity() - samples.len() < samples.len() / 4 + 1 {
            samples.reserve(samples.len().max(MIN_CAPACITY));
        }
        let ci = stats::batch_means_ci(&samples);
        let rel = ci.map_or(f64::INFINITY, |c| c.rel);
        if elapsed >= next_checkpoint {
            // One point per check, even when a slow frame stepped over several checkpoints:
            // the points are then at strictly increasing times, as the server requires.
            if let (Some(c), true) = (ci, error_vs_time.len() < MAX_ERROR_POINTS - 1) {
                error_vs_time.push(ErrorPoint {
                    t_s: elapsed,
                    frames: samples.len() as u64,
                    mean_ms: c.mean,
                    rel_ci95: c.rel,
                });
            }
            while next_checkpoint <= elapsed {
                next_checkpoint *= 2.0;
            }
        }
        progress.update(elapsed, frames, rel);
        let enough = samples.len() as u64 >= opts.min_stop_frames;
        if elapsed >= opts.min_time_s && enough && rel <= opts.target_rel_error {
            reached_target = true;
            break;
        }
        if elapsed >= opts.max_time_s {
            break;
        }
    }

    // Wait for the last frames and collect the timer results still in flight.
    let t0 = Instant::now();
    source.finish();
    if let Some(t) = timer {
        t.drain(&mut |ms| samples.push(ms));
    }
    let end = Instant::now();
    inside_gl += (end - t0).as_secs_f64();
    let wall_s = (end - start).as_secs_f64();

    if let Some(c) = stats::batch_means_ci(&samples) {
        // With the GPU timer the drained results can change the estimate, so the stopping
        // decision is re-read from the final samples.
        reached_target = reached_target && c.rel <= opts.target_rel_error;
        let final_point = ErrorPoint {
            t_s: wall_s,
            frames: samples.len() as u64,
            mean_ms: c.mean,
            rel_ci95: c.rel,
        };
        // The final point is the reported estimate, at the reported time; it replaces a
        // checkpoint made on the same samples.
        if error_vs_time
            .last()
            .is_some_and(|p| p.frames == final_point.frames)
        {
            error_vs_time.pop();
        }
        error_vs_time.push(final_point);
    }

    LoopResult {
        samples_ms: samples,
        frames,
        wall_s,
        inside_gl_s: inside_gl,
        error_vs_time,
        last_frame: frame - 1,
        reached_target,
        checks,
    }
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

/// GPU timer totals below this fraction of the CPU clock's are not trusted (llvmpipe reports
/// about 2% of the real frame time).
pub const MIN_TRUSTED_RATIO: f64 = 0.5;
/// ... nor above this: the GPU cannot take longer than the CPU waited for it.
pub const MAX_TRUSTED_RATIO: f64 = 1.1;

/// Draws frames until the warm-up is over (both `warmup_min_s` and `warmup_min_frames`, capped
/// at `warmup_max_s`). Every warm-up frame is finished and timed by the CPU clock and, with a
/// `timer`, by the GPU timer too; over the second half of the frames (the first ones may
/// include lazy shader compilation on the CPU) the two totals are compared to decide which
/// clock the timed loop uses.
pub fn warm_up<S: FrameSource + ?Sized>(
    source: &mut S,
    mut timer: Option<&mut dyn FrameTimer>,
    opts: &MeasureOptions,
) -> WarmUp {
    let mut cpu_ms: Vec<f64> = Vec::with_capacity(1024);
    let mut gpu_ms: Vec<f64> = Vec::with_capacity(1024);
    let start = Instant::now();
    let mut frame = 0u64;
    loop {
        let t0 = Instant::now();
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
        cpu_ms.push((Instant::now() - t0).as_secs_f64() * 1e3);
        frame += 1;
        let elapsed = start.elapsed().as_secs_f64();
        let done = elapsed >= opts.warmup_min_s && frame >= opts.warmup_min_frames;
        if done || elapsed >= opts.warmup_max_s {
            break;
        }
    }
    if let Some(t) = &mut timer {
        t.drain(&mut |ms| gpu_ms.push(ms));
    }
    let wall_s = start.elapsed().as_secs_f64();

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
    use super::*;
    use std::cell::Cell;
    use std::collections::VecDeque;
    use std::rc::Rc;
    use std::time::Duration;

    /// Spins for a fixed time per frame (plus a deterministic wobble) inside `draw`, like a
    /// synchronous driver, and records how long each frame really took in `last_ms`, which
    /// the fake GPU timer reads: under CPU contention (tests run in parallel) both clocks
    /// then still agree.
    struct Spin {
        base: Duration,
        wobble: Duration,
        drawn: Vec<u64>,
        last_ms: Rc<Cell<f64>>,
    }

    impl Spin {
        fn new(base_us: u64, wobble_us: u64) -> Self {
            Self {
                base: Duration::from_micros(base_us),
                wobble: Duration::from_micros(wobble_us),
                drawn: Vec::new(),
                last_ms: Rc::new(Cell::new(0.0)),
            }
        }
    }

    impl FrameSource for Spin {
        fn draw(&mut self, frame: u64) {
            self.drawn.push(frame);
            let d = self.base + self.wobble * ((frame % 7) as u32);
            let t = Instant::now();
            while t.elapsed() < d {
                std::hint::spin_loop();
            }
            self.last_ms.set(t.elapsed().as_secs_f64() * 1e3);
        }
        fn finish(&mut self) {}
    }

    /// A timer that reports `scale` × the real frame time (or a constant), three frames late.
    struct FakeTimer {
        scale: f64,
        constant: Option<f64>,
        source: Rc<Cell<f64>>,
        in_flight: VecDeque<f64>,
        started: bool,
    }

    impl FakeTimer {
        fn scaled(src: &Spin, scale: f64) -> Self {
            Self {
                scale,
                constant: None,
                source: Rc::clone(&src.last_ms),
                in_flight: VecDeque::new(),
                started: false,
            }
        }
        fn constant(ms: f64) -> Self {
            Self {
                scale: 0.0,
                constant: Some(ms),
                source: Rc::new(Cell::new(0.0)),
                in_flight: VecDeque::new(),
                started: false,
            }
        }
    }

    impl FrameTimer for FakeTimer {
        fn begin(&mut self) -> Option<f64> {
            self.started = true;
            if self.in_flight.len() == 3 {
                self.in_flight.pop_front()
            } else {
                None
            }
        }
        fn end(&mut self) {
            if std::mem::take(&mut self.started) {
                let ms = self.constant.unwrap_or(self.source.get() * self.scale);
                self.in_flight.push_back(ms);
            }
        }
        fn drain(&mut self, out: &mut dyn FnMut(f64)) {
            self.end();
            while let Some(ms) = self.in_flight.pop_front() {
                out(ms);
            }
        }
    }

    fn quick() -> MeasureOptions {
        MeasureOptions {
            target_rel_error: 0.01,
            min_time_s: 0.2,
            max_time_s: 0.6,
            warmup_min_s: 0.05,
            warmup_min_frames: 10,
            warmup_max_s: 0.3,
            first_checkpoint_s: 0.025,
            check_interval_s: 0.01,
            min_stop_frames: 100,
        }
    }

    #[test]
    fn steady_frames_stop_once_the_target_is_reached_after_min_time() {
        let mut src = Spin::new(500, 20);
        // Generous cap and target: the tests share two cores with each other, and a
        // preempted spin is a slow frame.
        let opts = MeasureOptions {
            target_rel_error: 0.05,
            max_time_s: 3.0,
            ..quick()
        };
        let r = timed_loop(&mut src, None, 100, 2000.0, &opts, &NoProgress);
        let last = *r.error_vs_time.last().expect("a final point");
        assert!(r.wall_s >= opts.min_time_s, "{}", r.wall_s);
        if r.reached_target {
            assert!(r.wall_s < opts.max_time_s, "{}", r.wall_s);
            assert!(last.rel_ci95 <= opts.target_rel_error);
        } else {
            // Only a scheduler storm keeps 0.5 ms spins from ±5% in 3 s; then it ran to the cap.
            assert!(r.wall_s >= opts.max_time_s);
            assert!(last.rel_ci95 > opts.target_rel_error);
        }
        assert_eq!(r.samples_ms.len() as u64, r.frames);
        assert_eq!(src.drawn.first(), Some(&100));
        assert_eq!(r.last_frame, 100 + r.frames - 1);
        // Frame times are what the source spent, give or take the scheduler.
        let mean = stats::Welford::of(&r.samples_ms).mean();
        assert!(mean > 0.5 && mean < 5.0, "mean {mean} ms");
        // Checkpoints double from 25 ms; the last point is the final estimate.
        let t: Vec<f64> = r.error_vs_time.iter().map(|p| p.t_s).collect();
        assert!(t.len() >= 4, "{t:?}");
        for pair in t.windows(2) {
            assert!(pair[1] > pair[0]);
        }
        assert_eq!(last.frames, r.frames);
        assert_eq!(last.t_s, r.wall_s);
        assert!(r.inside_gl_s <= r.wall_s);
    }

    #[test]
    fn slow_frames_that_step_over_checkpoints_give_increasing_points() {
        // 120 ms frames with checkpoints from 25 ms: each frame crosses one or more.
        let mut src = Spin::new(120_000, 0);
        let opts = MeasureOptions {
            target_rel_error: 1e-9,
            min_time_s: 0.0,
            max_time_s: 1.0,
            ..quick()
        };
        let r = timed_loop(&mut src, None, 0, 8.0, &opts, &NoProgress);
        assert!(r.error_vs_time.len() >= 2, "{:?}", r.error_vs_time);
        for pair in r.error_vs_time.windows(2) {
            assert!(pair[1].t_s > pair[0].t_s, "{:?}", r.error_vs_time);
            assert!(pair[1].frames > pair[0].frames, "{:?}", r.error_vs_time);
        }
    }

    #[test]
    fn a_few_identical_frames_do_not_stop_a_scene_early() {
        // Constant GPU times give a zero-width interval at once; with fewer frames than
        // min_stop_frames in max_time the scene still runs to the cap.
        let mut src = Spin::new(20_000, 0);
        let mut timer = FakeTimer::constant(20.0);
        let opts = MeasureOptions {
            min_time_s: 0.0,
            max_time_s: 0.5,
            ..quick()
        };
        let r = timed_loop(&mut src, Some(&mut timer), 0, 50.0, &opts, &NoProgress);
        assert!(r.frames < opts.min_stop_frames);
        assert!(!r.reached_target);
        assert!(r.wall_s >= opts.max_time_s);
    }

    #[test]
    fn an_unreachable_target_stops_at_max_time() {
        let mut src = Spin::new(300, 300);
        let opts = MeasureOptions {
            target_rel_error: 1e-9,
            ..quick()
        };
        let r = timed_loop(&mut src, None, 0, 1000.0, &opts, &NoProgress);
        assert!(!r.reached_target);
        assert!(r.wall_s >= opts.max_time_s && r.wall_s < opts.max_time_s + 0.5);
        let last = r.error_vs_time.last().expect("a final point");
        assert!(last.rel_ci95 > 1e-9 && last.rel_ci95.is_finite());
    }

    #[test]
    fn the_buffer_grows_at_checks_when_the_warm_up_rate_was_wrong() {
        let mut src = Spin::new(0, 0);
        let opts = MeasureOptions {
            target_rel_error: 1e-12,
            max_time_s: 0.3,
            ..quick()
        };
        // Claims 1 fps: the buffer starts at the minimum capacity and must grow.
        let r = timed_loop(&mut src, None, 0, 1.0, &opts, &NoProgress);
        assert!(r.frames as usize > MIN_CAPACITY, "{} frames", r.frames);
        assert_eq!(r.samples_ms.len() as u64, r.frames);
    }

    #[test]
    fn gpu_timer_results_are_collected_including_the_ones_in_flight() {
        let mut src = Spin::new(200, 0);
        let mut timer = FakeTimer::constant(0.25);
        let opts = quick();
        let r = timed_loop(&mut src, Some(&mut timer), 0, 5000.0, &opts, &NoProgress);
        assert_eq!(r.samples_ms.len() as u64, r.frames);
        assert!(r.samples_ms.iter().all(|&ms| ms == 0.25));
        assert!(r.reached_target);
    }

    #[test]
    fn progress_sees_the_last_check() {
        let mut src = Spin::new(200, 50);
        let state = ProgressState::new();
        let r = timed_loop(&mut src, None, 0, 5000.0, &quick(), &state);
        assert!(state.frames() > 0 && state.frames() <= r.frames);
        assert!(state.elapsed_s() > 0.0 && state.elapsed_s() <= r.wall_s);
        assert!(state.rel_ci95().is_finite());
    }

    #[test]
    fn warm_up_distrusts_a_timer_that_reports_a_fraction_of_the_frame() {
        let opts = quick();
        let mut src = Spin::new(1000, 0);
        // llvmpipe-like: the timer claims 2% of the real 1 ms.
        let mut low = FakeTimer::scaled(&src, 0.02);
        let w = warm_up(&mut src, Some(&mut low), &opts);
        assert_eq!(w.timing_source, TimingSource::CpuFinish);
        assert!(w.gpu_cpu_ratio < 0.05, "{}", w.gpu_cpu_ratio);
        assert!(w.frames >= opts.warmup_min_frames && w.wall_s >= opts.warmup_min_s);

        let mut good = FakeTimer::scaled(&src, 0.95);
        let w = warm_up(&mut src, Some(&mut good), &opts);
        assert_eq!(w.timing_source, TimingSource::GpuTimer);

        let w = warm_up(&mut src, None, &opts);
        assert_eq!(w.timing_source, TimingSource::CpuFinish);
        assert!(w.gpu_cpu_ratio.is_nan());
    }

    #[test]
    fn warm_up_is_capped_for_slow_scenes() {
        let opts = MeasureOptions {
            warmup_min_frames: 1000,
            ..quick()
        };
        let mut src = Spin::new(5000, 0);
        let w = warm_up(&mut src, None, &opts);
        assert!(w.frames < 1000);
        assert!(w.wall_s >= opts.warmup_max_s && w.wall_s < opts.warmup_max_s + 0.5);
    }
}
