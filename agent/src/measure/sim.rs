//! A simulated GPU in simulated time, for tests of the measurement that must run hundreds of
//! seeds in a second and know the true answer.
//!
//! The model is the one the frame loop is written against: `draw` costs the CPU its
//! submission time and queues the frame's GPU work; the GPU runs frames one after another;
//! `finish` and a timer read of a frame still in flight wait for the GPU. The GPU cost of a
//! frame is a function of the simulated time and the frame index, so a test can give it a
//! drift, a step or correlated noise. Nothing here sleeps or spins.
//!
//! CPU and GPU overlap: the GPU starts a frame as soon as its commands arrive and it is free,
//! while the CPU goes on submitting the next one, and it sits idle when the CPU is the slower
//! of the two. A driver sends a frame's commands in several flushes while the CPU is still
//! submitting ([`SimScene::with_flushes`]); a `GL_TIME_ELAPSED` query then spans from the
//! GPU's start on the first flush to its end on the last, *including* the time it waited for
//! the later flushes. So a timer on a CPU-bound scene can read close to the wall clock
//! although the GPU was busy for a fraction of it: agreement between timer and wall clock alone
//! does not show that the GPU was the limit.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use super::{Clock, FrameSource, FrameTimer};

/// GPU (or CPU) cost in ms of frame `frame` drawn at simulated time `t_s`.
pub type CostFn = Box<dyn FnMut(f64, u64) -> f64>;

#[derive(Default)]
struct State {
    now_s: f64,
    gpu_free_at_s: f64,
    /// (completion time, ms the timer spans) of the last frame submitted since the timer
    /// last looked.
    last_frame: Option<(f64, f64)>,
    /// GPU seconds spent busy (not idle), for tests that compare a timer with the truth.
    gpu_busy_s: f64,
}

/// One simulated GPU and its clock, shared by every [`SimScene`] and [`SimTimer`] made from it.
#[derive(Clone, Default)]
pub struct SimGpu {
    state: Rc<RefCell<State>>,
}

impl SimGpu {
    pub fn new() -> Self {
        Self::default()
    }

    /// A clock that reads the simulated time.
    pub fn clock(&self) -> SimClock {
        SimClock {
            state: Rc::clone(&self.state),
        }
    }

    /// A timer-query ring of 6 that reports `scale` × the true GPU time of each frame.
    pub fn timer(&self, scale: f64) -> SimTimer {
        SimTimer {
            state: Rc::clone(&self.state),
            scale: Box::new(move |_| scale),
            in_flight: VecDeque::new(),
            ring: 6,
            active: false,
            waits_for_all: false,
        }
    }

    /// A timer whose scale depends on the simulated time (e.g. right at first, then wrong).
    pub fn timer_with(&self, scale: impl Fn(f64) -> f64 + 'static) -> SimTimer {
        SimTimer {
            state: Rc::clone(&self.state),
            scale: Box::new(scale),
            in_flight: VecDeque::new(),
            ring: 6,
            active: false,
            waits_for_all: false,
        }
    }

    /// Lets simulated time pass (another process, a pause between runs).
    pub fn advance(&self, s: f64) {
        let mut st = self.state.borrow_mut();
        st.now_s += s;
    }

    pub fn now_s(&self) -> f64 {
        self.state.borrow().now_s
    }

    /// Seconds the GPU has been busy so far (its idle time excluded).
    pub fn busy_s(&self) -> f64 {
        self.state.borrow().gpu_busy_s
    }
}

/// Simulated time.
pub struct SimClock {
    state: Rc<RefCell<State>>,
}

impl Clock for SimClock {
    fn now_s(&self) -> f64 {
        self.state.borrow().now_s
    }
}

/// A scene on the simulated GPU: a CPU cost per draw and a GPU cost per frame, both in ms.
pub struct SimScene {
    state: Rc<RefCell<State>>,
    cpu_ms: CostFn,
    gpu_ms: CostFn,
    /// Flushes a frame's commands reach the GPU in, evenly spread over its submission.
    flushes: u32,
    /// Frames drawn, in order (tests check the frame indices).
    pub drawn: Vec<u64>,
    pub binds: u64,
    /// Frames finished one by one (`finish` right after a `draw`).
    pub finishes: u64,
    finished_since_draw: bool,
}

impl SimScene {
    pub fn new(gpu: &SimGpu, cpu_ms: CostFn, gpu_ms: CostFn) -> Self {
        Self {
            state: Rc::clone(&gpu.state),
            cpu_ms,
            gpu_ms,
            flushes: 1,
            drawn: Vec::new(),
            binds: 0,
            finishes: 0,
            finished_since_draw: true,
        }
    }

    /// The scene with each frame's commands sent in `flushes` (≥ 1) flushes spread over its
    /// submission, the last at its end (1, the default: the whole frame at the end of `draw`).
    pub fn with_flushes(mut self, flushes: u32) -> Self {
        self.flushes = flushes.max(1);
        self
    }

    pub fn constant(gpu: &SimGpu, cpu_ms: f64, gpu_ms: f64) -> Self {
        Self::new(
            gpu,
            Box::new(move |_, _| cpu_ms),
            Box::new(move |_, _| gpu_ms),
        )
    }
}

impl FrameSource for SimScene {
    fn bind(&mut self) {
        self.binds += 1;
    }

    fn draw(&mut self, frame: u64) {
        self.drawn.push(frame);
        self.finished_since_draw = false;
        let mut st = self.state.borrow_mut();
        let t = st.now_s;
        let cpu_s = (self.cpu_ms)(t, frame).max(0.0) / 1e3;
        let g_s = (self.gpu_ms)(t, frame).max(0.0) / 1e3;
        let k = f64::from(self.flushes);
        let mut first_start = None;
        for i in 1..=self.flushes {
            let arrives = t + cpu_s * f64::from(i) / k;
            let start = st.gpu_free_at_s.max(arrives);
            first_start.get_or_insert(start);
            st.gpu_free_at_s = start + g_s / k;
        }
        st.now_s = t + cpu_s;
        st.gpu_busy_s += g_s;
        let first = first_start.unwrap_or(st.gpu_free_at_s);
        st.last_frame = Some((st.gpu_free_at_s, (st.gpu_free_at_s - first) * 1e3));
    }

    fn finish(&mut self) {
        if !std::mem::replace(&mut self.finished_since_draw, true) {
            self.finishes += 1;
        }
        let mut st = self.state.borrow_mut();
        st.now_s = st.now_s.max(st.gpu_free_at_s);
    }
}

/// `GL_TIME_ELAPSED` queries on the simulated GPU: a ring read `ring` frames late, a read of a
/// frame not yet done waits for it. Each result is the time the query spans on the GPU (idle
/// waits for later flushes included, see the module documentation) times the timer's scale.
pub struct SimTimer {
    state: Rc<RefCell<State>>,
    scale: Box<dyn Fn(f64) -> f64>,
    in_flight: VecDeque<(f64, f64)>,
    ring: usize,
    active: bool,
    waits_for_all: bool,
}

impl SimTimer {
    /// The timer of a driver whose read of a result not yet available waits for *all* the work
    /// submitted so far (it flushes and waits on one fence for the whole batch, as llvmpipe
    /// does), not only for the frame read. The next reads then find their frames done and
    /// return at once, so the gaps between frame starts come as one long wait and several
    /// submissions, however steady the GPU is.
    pub fn waiting_for_all(mut self) -> Self {
        self.waits_for_all = true;
        self
    }

    fn read_oldest(&mut self) -> Option<f64> {
        let (done_at, ms) = self.in_flight.pop_front()?;
        let mut st = self.state.borrow_mut();
        if self.waits_for_all && done_at > st.now_s {
            st.now_s = st.now_s.max(st.gpu_free_at_s);
        }
        st.now_s = st.now_s.max(done_at);
        Some(ms * (self.scale)(done_at))
    }
}

impl FrameTimer for SimTimer {
    fn begin(&mut self) -> Option<f64> {
        let out = if self.in_flight.len() >= self.ring {
            self.read_oldest()
        } else {
            None
        };
        self.state.borrow_mut().last_frame = None;
        self.active = true;
        out
    }

    fn end(&mut self) {
        if !std::mem::take(&mut self.active) {
            return;
        }
        let frame = self.state.borrow_mut().last_frame.take();
        self.in_flight.push_back(frame.unwrap_or_else(|| {
            let st = self.state.borrow();
            (st.now_s.max(st.gpu_free_at_s), 0.0)
        }));
    }

    fn drain(&mut self, out: &mut dyn FnMut(f64)) {
        self.end();
        while let Some(ms) = self.read_oldest() {
            out(ms);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gaps between frame starts of `frames` frames (0.1 ms to submit, 2 ms on the GPU) with
    /// the timer read of the frame loop.
    fn gaps(waiting_for_all: bool, frames: usize) -> Vec<f64> {
        let gpu = SimGpu::new();
        let mut scene = SimScene::constant(&gpu, 0.1, 2.0);
        let mut timer = gpu.timer(1.0);
        if waiting_for_all {
            timer = timer.waiting_for_all();
        }
        let clock = gpu.clock();
        let mut starts = Vec::new();
        let mut results = 0;
        for f in 0..frames {
            starts.push(clock.now_s());
            results += usize::from(timer.begin().is_some());
            scene.draw(f as u64);
            timer.end();
        }
        timer.drain(&mut |_| results += 1);
        assert_eq!(results, frames);
        starts.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect()
    }

    #[test]
    fn a_timer_read_that_waits_for_all_queued_work_makes_the_gaps_bursty() {
        // Steady state of the plain ring: every gap is a GPU frame.
        let plain = gaps(false, 60);
        assert!(
            plain[20..].iter().all(|g| (g - 2.0).abs() < 1e-9),
            "{plain:?}"
        );
        // Waiting for everything queued: one long gap per six frames (11.6 ms: six GPU frames,
        // less the five submissions that follow, plus the 0.1 ms the GPU idles while the first
        // of them is submitted), then five bare submissions (0.1 ms); about the same total.
        let bursty = gaps(true, 60);
        let long = bursty[20..]
            .iter()
            .filter(|g| (*g - 11.6).abs() < 0.2)
            .count();
        let short = bursty[20..]
            .iter()
            .filter(|g| (*g - 0.1).abs() < 1e-9)
            .count();
        assert!(long >= 5 && short >= 25, "{long} {short} {bursty:?}");
        let total = |v: &[f64]| v.iter().sum::<f64>();
        assert!((total(&bursty) / total(&plain) - 1.0).abs() < 0.1);
    }
}
