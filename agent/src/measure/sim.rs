//! A simulated GPU in simulated time, for tests of the measurement that must run hundreds of
//! seeds in a second and know the true answer.
//!
//! The model is the one the frame loop is written against: `draw` costs the CPU its
//! submission time and queues the frame's GPU work; the GPU runs frames one after another;
//! `finish` and a timer read of a frame still in flight wait for the GPU. The GPU cost of a
//! frame is a function of the simulated time and the frame index, so a test can give it a
//! drift, a step or correlated noise. Nothing here sleeps or spins.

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
    /// (completion time, GPU ms) of the frames submitted since the timer last looked.
    last_frame: Option<(f64, f64)>,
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
    /// Frames drawn, in order (tests check the frame indices).
    pub drawn: Vec<u64>,
    pub binds: u64,
}

impl SimScene {
    pub fn new(gpu: &SimGpu, cpu_ms: CostFn, gpu_ms: CostFn) -> Self {
        Self {
            state: Rc::clone(&gpu.state),
            cpu_ms,
            gpu_ms,
            drawn: Vec::new(),
            binds: 0,
        }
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
        let mut st = self.state.borrow_mut();
        let t = st.now_s;
        st.now_s += (self.cpu_ms)(t, frame).max(0.0) / 1e3;
        let g = (self.gpu_ms)(t, frame).max(0.0);
        let start = st.gpu_free_at_s.max(st.now_s);
        st.gpu_free_at_s = start + g / 1e3;
        st.last_frame = Some((st.gpu_free_at_s, g));
    }

    fn finish(&mut self) {
        let mut st = self.state.borrow_mut();
        st.now_s = st.now_s.max(st.gpu_free_at_s);
    }
}

/// `GL_TIME_ELAPSED` queries on the simulated GPU: a ring read `ring` frames late, a read of a
/// frame not yet done waits for it.
pub struct SimTimer {
    state: Rc<RefCell<State>>,
    scale: Box<dyn Fn(f64) -> f64>,
    in_flight: VecDeque<(f64, f64)>,
    ring: usize,
    active: bool,
}

impl SimTimer {
    fn read_oldest(&mut self) -> Option<f64> {
        let (done_at, ms) = self.in_flight.pop_front()?;
        let mut st = self.state.borrow_mut();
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
