//! The clock the frame loop reads: the wall clock in the agent, simulated time in tests.

use std::time::Instant;

/// Seconds since some fixed start.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// The monotonic wall clock (`Instant`).
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    pub fn new() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    #[inline]
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
