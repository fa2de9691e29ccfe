//! Which clock a scene's headline frame times come from, and what bounds the scene.
//!
//! Never trust a clock because it looked right once. The warm-up only picks the clock the timed
//! part *tries*; during the timed part every stretch keeps three totals: the wall time, the Σ
//! of the GPU timer's results, and the CPU time spent inside the draw calls (submission).
//!
//! - GPU timer total within [`AGREE`] of the wall time: the GPU took the frame time (the timer
//!   is verified) and its per-frame times are the headline; `bound: gpu`.
//! - submission took at least [`CPU_BOUND`] of the wall time: the CPU is the limit, the GPU sat
//!   idle part of each frame, so its timer legitimately reads less; the headline is the wall
//!   clock; `bound: cpu`.
//! - otherwise the timer disagrees with the wall clock for no reason the loop can see (llvmpipe
//!   times only part of its tile work): it is dropped for the rest of the scene, the remaining
//!   stretches are timed by the CPU clock around `glFinish`, and the run says why.
//!
//! Either way the headline mean is the wall clock's within 5%: `frame_ms.mean` and `fps`
//! describe the same frames.

use glperf_shared::{Bound, TimingSource};

/// Largest relative difference between the GPU timer total and the wall time for the timer to
/// be the headline clock.
pub const AGREE: f64 = 0.05;
/// Fraction of the wall time spent submitting from which a scene counts as CPU-bound.
pub const CPU_BOUND: f64 = 0.8;
/// Without a verified timer: the CPU is the limit when submitting takes at least this share of
/// the wall time. Frames finished one by one run submission and GPU work back to back, so the
/// larger of the two halves is what a pipelined application would wait for.
pub const CPU_SHARE: f64 = 0.5;
/// Wall time of timed stretches before a disagreeing timer is dropped: the first stretch can
/// include a pipeline fill that a longer total averages out.
pub const MIN_CHECK_S: f64 = 0.2;

/// The three clocks' totals over some stretches, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClockSums {
    pub wall_s: f64,
    pub gpu_s: f64,
    pub submit_s: f64,
    /// Stretches summed.
    pub stretches: u32,
}

impl ClockSums {
    pub fn add(&mut self, wall_s: f64, gpu_s: f64, submit_s: f64) {
        self.wall_s += wall_s;
        self.gpu_s += gpu_s;
        self.submit_s += submit_s;
        self.stretches += 1;
    }

    pub fn gpu_wall_ratio(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.gpu_s / self.wall_s
        } else {
            f64::NAN
        }
    }

    pub fn submit_fraction(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.submit_s / self.wall_s
        } else {
            f64::NAN
        }
    }

    /// The timer agrees with the wall clock.
    pub fn timer_agrees(&self) -> bool {
        (self.gpu_wall_ratio() - 1.0).abs() <= AGREE
    }

    pub fn cpu_bound(&self) -> bool {
        self.submit_fraction() >= CPU_BOUND
    }

    /// True when the timer should be dropped now: it disagrees, the scene is not CPU-bound, and
    /// enough time was compared.
    pub fn timer_fails(&self) -> bool {
        self.wall_s >= MIN_CHECK_S && !self.timer_agrees() && !self.cpu_bound()
    }

    /// Why the timer was dropped, for the run.
    pub fn disagreement(&self) -> String {
        format!(
            "GPU timer dropped: its total ({:.1} ms) disagreed with the wall clock ({:.1} ms, \
             ratio {:.2}) while submission took only {:.0}% of the time; timed by the CPU \
             clock around glFinish instead",
            self.gpu_s * 1e3,
            self.wall_s * 1e3,
            self.gpu_wall_ratio(),
            self.submit_fraction() * 100.0
        )
    }
}

/// The headline clock and the bound of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub timing_source: TimingSource,
    pub bound: Option<Bound>,
    /// Why the GPU timer is not the headline although it was tried.
    pub note: Option<String>,
}

/// Decides from the totals of the stretches timed with the GPU timer (`timed`, all stretches
/// when the timer was never dropped), all stretches (`all`), whether the timer was tried, and
/// the reason it was dropped, if it was.
pub fn decide(
    timed: &ClockSums,
    all: &ClockSums,
    timer_tried: bool,
    dropped: Option<&str>,
) -> Verdict {
    if timer_tried && dropped.is_none() && timed.stretches == all.stretches {
        if timed.timer_agrees() {
            return Verdict {
                timing_source: TimingSource::GpuTimer,
                bound: Some(Bound::Gpu),
                note: None,
            };
        }
        if timed.cpu_bound() {
            return Verdict {
                timing_source: TimingSource::CpuFinish,
                bound: Some(Bound::Cpu),
                note: Some(format!(
                    "CPU-bound: submission took {:.0}% of the wall time and the GPU timer \
                     {:.0}%, so frame times come from the wall clock",
                    timed.submit_fraction() * 100.0,
                    timed.gpu_wall_ratio() * 100.0
                )),
            };
        }
    }
    let f = all.submit_fraction();
    let bound = if !f.is_finite() {
        None
    } else if f >= CPU_SHARE {
        Some(Bound::Cpu)
    } else {
        Some(Bound::Gpu)
    };
    let note = match (timer_tried, dropped) {
        (_, Some(why)) => Some(why.to_owned()),
        (true, None) => Some(timed.disagreement()),
        (false, None) => None,
    };
    Verdict {
        timing_source: TimingSource::CpuFinish,
        bound,
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sums(wall: f64, gpu: f64, submit: f64) -> ClockSums {
        let mut s = ClockSums::default();
        s.add(wall, gpu, submit);
        s
    }

    #[test]
    fn an_agreeing_timer_is_the_headline() {
        let s = sums(1.0, 0.97, 0.05);
        let v = decide(&s, &s, true, None);
        assert_eq!(v.timing_source, TimingSource::GpuTimer);
        assert_eq!(v.bound, Some(Bound::Gpu));
    }

    #[test]
    fn a_cpu_bound_scene_reports_the_wall_clock() {
        let s = sums(1.0, 0.3, 0.95);
        assert!(!s.timer_fails());
        let v = decide(&s, &s, true, None);
        assert_eq!(v.timing_source, TimingSource::CpuFinish);
        assert_eq!(v.bound, Some(Bound::Cpu));
        assert!(v.note.expect("note").contains("CPU-bound"));
    }

    #[test]
    fn a_disagreeing_timer_fails_and_says_why() {
        let s = sums(1.0, 0.6, 0.1);
        assert!(s.timer_fails());
        let v = decide(&s, &s, true, Some(&s.disagreement()));
        assert_eq!(v.timing_source, TimingSource::CpuFinish);
        assert!(v.note.expect("note").contains("ratio 0.60"));
        assert!(!sums(0.1, 0.6, 0.0).timer_fails(), "too short to judge");
    }

    #[test]
    fn without_a_timer_the_bound_comes_from_submission() {
        let s = sums(1.0, 0.0, 0.1);
        let v = decide(&ClockSums::default(), &s, false, None);
        assert_eq!(v.bound, Some(Bound::Gpu));
        assert_eq!(v.note, None);
        let s = sums(1.0, 0.0, 0.65);
        assert_eq!(
            decide(&ClockSums::default(), &s, false, None).bound,
            Some(Bound::Cpu)
        );
        let none = decide(&ClockSums::default(), &ClockSums::default(), false, None);
        assert_eq!(none.bound, None);
    }
}
