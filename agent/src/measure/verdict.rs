//! Which clock a scene's result is labelled with, what bounds the scene, and when the GPU
//! timer is given up.
//!
//! The headline of every scene is the **wall clock**: `fps` is frames / wall time, and
//! `frame_ms.mean` and `ci95_ms` are the mean and interval of the same wall-clock frame times,
//! so the three describe one estimate. What the loop does with the GPU timer:
//!
//! - With a timer the frames are **pipelined** (never finished one by one, as in an
//!   application), and every stretch keeps three totals: wall time, Σ timer results, and the
//!   CPU time inside the draw calls (submission). The wall-clock frame time is then the gap
//!   between frame starts.
//! - **`bound` is judged per stretch** ([`stretch_bound`]) and the scene's bound is the one most
//!   of its stretches had: a scene can be CPU-bound for part of a run (another process took the
//!   GPU, or the driver's submission got slower), and sums over the whole scene would let a few
//!   long stretches decide for the rest.
//! - The result says `timing_source: gpu_timer` only where the timer **agrees with the wall
//!   clock within the run's own interval** (relative difference of the totals ≤ `rel_ci95`) on a
//!   GPU-bound scene: then the GPU's own clock confirms the frame time. Otherwise the label is
//!   `cpu_finish` and the note says why (CPU-bound, or how far the timer was off).
//! - A timer that cannot be describing this scene's frames — it loses results, or its total is
//!   outside the range the warm-up accepts ([`super::MIN_TRUSTED_RATIO`]–
//!   [`super::MAX_TRUSTED_RATIO`] of the wall time) while submission leaves the gap unexplained —
//!   is **dropped**: the scene's samples so far are thrown away and it restarts on the CPU clock
//!   around `glFinish` (see [`super::rounds`]), so no result pools two methods.

use glperf_shared::{Bound, TimingSource};

use super::{MAX_TRUSTED_RATIO, MIN_TRUSTED_RATIO};

/// Pipelined frames: the CPU is the limit when it spent longer submitting than the GPU timer
/// says the GPU worked, *and* submission took at least this share of the wall time. (A timer
/// spans idle waits for later flushes, so on a CPU-bound scene it can read close to the wall
/// time; submission is then at least as long.)
pub const CPU_BOUND: f64 = 0.8;
/// Frames finished one by one: the CPU is the limit when submitting takes at least this share
/// of the wall time. Submission and GPU work then run back to back, so the larger of the two
/// halves is what a pipelined application would wait for.
pub const CPU_SHARE: f64 = 0.5;
/// Wall time of timed stretches before a timer is dropped: the first stretch can include a
/// pipeline fill that a longer total averages out.
pub const MIN_CHECK_S: f64 = 0.2;

/// The three clocks of one stretch, seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StretchClocks {
    pub wall_s: f64,
    /// Σ timer results: `Some` for a pipelined stretch whose timer returned a result for every
    /// frame, `None` for a finished stretch or one whose timer lost results.
    pub gpu_s: Option<f64>,
    pub submit_s: f64,
    /// The first frame's submission: the wall clock holds it, the GPU could not start before
    /// it ended, so no timer can see it (0 for finished stretches).
    pub fill_s: f64,
    /// Frames were pipelined (timer on) rather than finished one by one.
    pub pipelined: bool,
}

/// What limited one stretch (see the constants for the two loops' rules).
pub fn stretch_bound(s: &StretchClocks) -> Bound {
    let share = if s.wall_s > 0.0 {
        s.submit_s / s.wall_s
    } else {
        0.0
    };
    let cpu = match (s.pipelined, s.gpu_s) {
        (true, Some(gpu)) => s.submit_s > gpu && share >= CPU_BOUND,
        (true, None) => share >= CPU_BOUND,
        (false, _) => share >= CPU_SHARE,
    };
    if cpu {
        Bound::Cpu
    } else {
        Bound::Gpu
    }
}

/// Totals over some stretches.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    wall_s: f64,
    gpu_s: f64,
    submit_s: f64,
    fill_s: f64,
}

fn sums(stretches: &[StretchClocks]) -> Sums {
    stretches.iter().fold(Sums::default(), |a, s| Sums {
        wall_s: a.wall_s + s.wall_s,
        gpu_s: a.gpu_s + s.gpu_s.unwrap_or(0.0),
        submit_s: a.submit_s + s.submit_s,
        fill_s: a.fill_s + s.fill_s,
    })
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        f64::NAN
    }
}

/// Why the timer must be dropped now, or `None` while it may stay (see the module
/// documentation). `stretches` are the pipelined stretches measured so far; the check looks at
/// the newest GPU-bound ones covering [`MIN_CHECK_S`] (a timer that goes wrong late in a long
/// scene is caught as soon as an early one), each stretch's bound judged on its own.
pub fn timer_fails(stretches: &[StretchClocks]) -> Option<String> {
    if stretches.iter().any(|s| s.pipelined && s.gpu_s.is_none()) {
        return Some(
            "GPU timer dropped: it returned fewer results than frames were drawn; samples \
             restarted on the CPU clock around glFinish"
                .to_owned(),
        );
    }
    let mut window = Vec::new();
    let mut wall_s = 0.0;
    for s in stretches.iter().rev() {
        if wall_s >= MIN_CHECK_S {
            break;
        }
        if stretch_bound(s) == Bound::Gpu {
            wall_s += s.wall_s;
            window.push(*s);
        }
    }
    let s = sums(&window);
    let r = ratio(s.gpu_s, s.wall_s);
    let plausible = (MIN_TRUSTED_RATIO..=MAX_TRUSTED_RATIO).contains(&r);
    (s.wall_s >= MIN_CHECK_S && !plausible).then(|| {
        format!(
            "GPU timer dropped: its total ({:.1} ms) disagreed with the wall clock ({:.1} ms, \
             ratio {r:.2}) while submission took only {:.0}% of the time; samples restarted on \
             the CPU clock around glFinish",
            s.gpu_s * 1e3,
            s.wall_s * 1e3,
            ratio(s.submit_s, s.wall_s) * 100.0
        )
    })
}

/// The label and the bound of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub timing_source: TimingSource,
    pub bound: Option<Bound>,
    /// Why the GPU timer does not label the result although it was tried, and whether the
    /// bound changed between stretches.
    pub note: Option<String>,
}

/// The bound most stretches had (ties go to the GPU: a scene that is CPU-bound half the time
/// is not reliably CPU-bound), and how many were CPU-bound.
fn majority_bound(stretches: &[StretchClocks]) -> Option<(Bound, usize)> {
    if stretches.is_empty() {
        return None;
    }
    let cpu = stretches
        .iter()
        .filter(|s| stretch_bound(s) == Bound::Cpu)
        .count();
    let bound = if 2 * cpu > stretches.len() {
        Bound::Cpu
    } else {
        Bound::Gpu
    };
    Some((bound, cpu))
}

/// Decides from the scene's stretches (all measured with one method: pipelined with the timer,
/// or finished), whether the timer was tried, why it was dropped if it was, and the relative
/// half-width of the wall-clock estimate (`rel`, infinite when there is none).
pub fn decide(
    stretches: &[StretchClocks],
    timer_tried: bool,
    dropped: Option<&str>,
    rel: f64,
) -> Verdict {
    let majority = majority_bound(stretches);
    let bound = majority.map(|(b, _)| b);
    let mixed = majority.and_then(|(_, cpu)| {
        (cpu > 0 && cpu < stretches.len()).then(|| {
            format!(
                "bound judged per stretch: cpu in {cpu} of {} stretches",
                stretches.len()
            )
        })
    });
    let pipelined = !stretches.is_empty() && stretches.iter().all(|s| s.pipelined);
    let (timing_source, why) = if let Some(why) = dropped {
        (TimingSource::CpuFinish, Some(why.to_owned()))
    } else if timer_tried && pipelined {
        let s = sums(stretches);
        // The timer against the wall time it can see (each stretch's first submission left
        // out), relative to the wall time the interval is on.
        let diff = ratio(s.gpu_s - (s.wall_s - s.fill_s), s.wall_s);
        if bound == Some(Bound::Cpu) {
            (
                TimingSource::CpuFinish,
                Some(format!(
                    "CPU-bound: submission took {:.0}% of the wall time and the GPU timer {:.0}%, \
                     so the result is the wall clock's",
                    ratio(s.submit_s, s.wall_s) * 100.0,
                    ratio(s.gpu_s, s.wall_s) * 100.0
                )),
            )
        } else if diff.abs() <= rel {
            (TimingSource::GpuTimer, None)
        } else {
            (
                TimingSource::CpuFinish,
                Some(format!(
                    "GPU timer total ({:.1} ms) differs from the wall clock ({:.1} ms) by \
                     {:+.2}%, more than the run's interval (±{:.2}%): the result is the wall \
                     clock's",
                    s.gpu_s * 1e3,
                    s.wall_s * 1e3,
                    diff * 100.0,
                    rel * 100.0
                )),
            )
        }
    } else {
        (TimingSource::CpuFinish, None)
    };
    let note = match (why, mixed) {
        (Some(a), Some(b)) => Some(format!("{a}; {b}")),
        (a, b) => a.or(b),
    };
    Verdict {
        timing_source,
        bound,
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn piped(wall: f64, gpu: f64, submit: f64) -> StretchClocks {
        StretchClocks {
            wall_s: wall,
            gpu_s: Some(gpu),
            submit_s: submit,
            fill_s: 0.0,
            pipelined: true,
        }
    }

    fn finished(wall: f64, submit: f64) -> StretchClocks {
        StretchClocks {
            wall_s: wall,
            gpu_s: None,
            submit_s: submit,
            fill_s: 0.0,
            pipelined: false,
        }
    }

    #[test]
    fn a_timer_within_the_interval_labels_the_result() {
        let s = [piped(1.0, 0.99, 0.05); 4];
        let v = decide(&s, true, None, 0.02);
        assert_eq!(v.timing_source, TimingSource::GpuTimer);
        assert_eq!(v.bound, Some(Bound::Gpu));
        assert_eq!(v.note, None);
        // The same 1 % off against a ±0.5 % interval: no fixed allowance lets it through.
        let v = decide(&s, true, None, 0.005);
        assert_eq!(v.timing_source, TimingSource::CpuFinish);
        assert!(v.note.expect("note").contains("-1.00%"));
        // The first submission of each stretch is what the timer cannot see.
        let filled = [StretchClocks {
            fill_s: 0.01,
            ..piped(1.0, 0.99, 0.05)
        }; 4];
        assert_eq!(
            decide(&filled, true, None, 0.001).timing_source,
            TimingSource::GpuTimer
        );
    }

    #[test]
    fn a_cpu_bound_scene_is_labelled_by_the_wall_clock_even_when_its_timer_agrees() {
        // A timer spanning the waits for later flushes reads 95 % of the wall time; the CPU
        // was submitting all along.
        let s = [piped(1.0, 0.95, 0.99); 3];
        assert_eq!(timer_fails(&s), None);
        let v = decide(&s, true, None, 0.1);
        assert_eq!(v.bound, Some(Bound::Cpu));
        assert_eq!(v.timing_source, TimingSource::CpuFinish);
        assert!(v.note.expect("note").contains("CPU-bound"));
    }

    #[test]
    fn an_implausible_timer_fails_and_says_why() {
        let s = [piped(1.0, 0.3, 0.1)];
        let why = timer_fails(&s).expect("dropped");
        assert!(why.contains("ratio 0.30"), "{why}");
        assert_eq!(timer_fails(&[piped(0.1, 0.03, 0.0)]), None, "too short");
        assert_eq!(timer_fails(&[piped(1.0, 0.6, 0.1)]), None, "plausible");
        assert!(timer_fails(&[piped(1.0, 1.2, 0.1)]).is_some());
        let lost = StretchClocks {
            gpu_s: None,
            ..piped(0.01, 0.0, 0.0)
        };
        assert!(timer_fails(&[lost])
            .expect("lost")
            .contains("fewer results"));
        let v = decide(&[finished(1.0, 0.1)], true, Some("why"), 0.01);
        assert_eq!(v.timing_source, TimingSource::CpuFinish);
        assert_eq!(v.note.as_deref(), Some("why"));
    }

    #[test]
    fn a_pipelined_stretch_is_cpu_bound_only_when_both_rules_say_so() {
        // Submission longer than the timer, and most of the wall time.
        assert_eq!(stretch_bound(&piped(1.0, 0.5, 0.9)), Bound::Cpu);
        // Longer than the timer but half the wall time: the wall time is neither's.
        assert_eq!(stretch_bound(&piped(1.0, 0.3, 0.5)), Bound::Gpu);
        // Most of the wall time, but the GPU was busy as long: a tie goes to the GPU.
        assert_eq!(stretch_bound(&piped(1.0, 0.9, 0.9)), Bound::Gpu);
    }

    #[test]
    fn a_timer_that_goes_wrong_late_is_caught_by_the_newest_stretches() {
        // Twenty sound stretches, then one reading 20 %: over the whole scene the timer's
        // total is still 96 % of the wall time.
        let mut s = vec![piped(0.4, 0.4, 0.02); 20];
        s.push(piped(0.4, 0.08, 0.02));
        let why = timer_fails(&s).expect("dropped");
        assert!(why.contains("ratio 0.20"), "{why}");
    }

    #[test]
    fn the_bound_is_the_one_most_stretches_had() {
        // Six CPU-bound stretches and four GPU-bound ones whose totals would say GPU.
        let mut s = vec![piped(0.4, 0.3, 0.39); 6];
        s.extend([piped(0.4, 0.4, 0.02); 4]);
        let v = decide(&s, true, None, 0.05);
        assert_eq!(v.bound, Some(Bound::Cpu));
        assert!(v.note.expect("note").contains("cpu in 6 of 10"));
        s.truncate(5);
        s.extend([piped(0.4, 0.4, 0.02); 5]);
        assert_eq!(decide(&s, true, None, 0.05).bound, Some(Bound::Gpu));
    }

    #[test]
    fn without_a_timer_the_bound_comes_from_submission() {
        let v = decide(&[finished(1.0, 0.1)], false, None, 0.01);
        assert_eq!(v.bound, Some(Bound::Gpu));
        assert_eq!(v.note, None);
        assert_eq!(
            decide(&[finished(1.0, 0.65)], false, None, 0.01).bound,
            Some(Bound::Cpu)
        );
        assert_eq!(decide(&[], false, None, 0.01).bound, None);
    }
}
