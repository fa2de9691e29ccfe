//! Error bars that audit themselves: of the runs of one GPU × driver × scene, how many have a
//! 95% interval that contains the median mean frame time of the *other* runs of the group, and
//! what that says about the intervals.
//!
//! The rule ([`audit`]):
//! - **Busy runs are left out** (measured while other work took the machine: their scene's
//!   `load.busy`) and only counted ([`CiAudit::busy_runs`]).
//! - **Leave-one-out**: run *i* holds when `|mean_i − median(means of the others)| ≤ half-width_i`.
//!   A median that included the run itself would always lie inside the middle run's interval
//!   (with 5 runs, one in five holds for free).
//! - **Verdict** ([`Verdict`]), in this order: `too_few` below [`MIN_AUDIT_RUNS`] runs;
//!   `too_narrow` when fewer runs hold than honest 95% intervals give with probability ≥ 5%
//!   ([`least_honest_holding`]); `too_wide` when the median half-width exceeds
//!   [`WIDE_FACTOR`] × 1.96 × the standard deviation of the group's means (honest half-widths are
//!   about 1.96 of it); otherwise `holds`.
//!
//! Honest intervals hold the others' median less often than 95%: that median is itself off by
//! about `σ·√(π / 2(n − 1))`, so the distance it is checked against has a spread wider than σ
//! (on average 91.5% hold for 5 runs, 93.0% for 10, 94.6% for 50). [`HONEST_5PCT`] is the 5%
//! lower quantile of the holding count per group size under that null: n means drawn from
//! N(0, σ²), each with the honest interval ±1.96σ (σ known), counted with this module's own
//! leave-one-out rule; 10⁶ groups per n. The test `the_null_table_is_what_honest_intervals_give`
//! re-draws it with a fixed seed and checks every entry.

use serde::{Deserialize, Serialize};

/// Fewest (non-busy) runs in a group before it gets a verdict other than `too_few`: with fewer
/// the median is too uncertain.
pub const MIN_AUDIT_RUNS: usize = 5;

/// `too_wide` when the median half-width exceeds this many honest half-widths (1.96 × the SD of
/// the group's means).
pub const WIDE_FACTOR: f64 = 3.0;

/// Largest group size with its own entry in [`HONEST_5PCT`].
pub const TABLE_MAX_RUNS: usize = 50;

/// `HONEST_5PCT[n - MIN_AUDIT_RUNS]`, n = 5..=50: the least holding count that honest 95%
/// intervals give with probability ≥ 5% (so fewer holding happens to them in under 5% of
/// groups: `too_narrow`). From 10⁶ simulated groups per n; see the module documentation.
pub const HONEST_5PCT: [u32; TABLE_MAX_RUNS - MIN_AUDIT_RUNS + 1] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 11, // n = 5..=14
    12, 13, 14, 15, 16, 17, 18, 19, 20, 21, // n = 15..=24
    21, 22, 23, 24, 25, 26, 27, 28, 29, 30, // n = 25..=34
    31, 32, 32, 33, 34, 35, 36, 37, 38, 39, // n = 35..=44
    40, 41, 42, 43, 44, 44, // n = 45..=50
];

/// The fewest runs of `n` that must hold for the verdict not to be `too_narrow`. Beyond
/// [`TABLE_MAX_RUNS`] the fraction of the last entry (44 of 50, rounded down): the true quantile
/// fraction only rises with n, so the threshold errs on the side of fewer false alarms.
pub fn least_honest_holding(n: usize) -> u32 {
    if n < MIN_AUDIT_RUNS {
        0
    } else if n <= TABLE_MAX_RUNS {
        HONEST_5PCT[n - MIN_AUDIT_RUNS]
    } else {
        let last = u64::from(HONEST_5PCT[TABLE_MAX_RUNS - MIN_AUDIT_RUNS]);
        u32::try_from(n as u64 * last / TABLE_MAX_RUNS as u64).unwrap_or(u32::MAX)
    }
}

/// What a group's audit says about its error bars.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// As many intervals hold the others' median as honest 95% intervals would.
    Holds,
    /// Fewer hold than honest intervals give in 95% of groups: the bars claim more precision
    /// than the runs show (or the group mixes machines that are not alike).
    TooNarrow,
    /// The median half-width is over 3 × 1.96 × the SD of the group's means: wider than needed.
    TooWide,
    /// Fewer than 5 non-busy runs: no verdict.
    TooFew,
}

impl Verdict {
    pub const ALL: [Verdict; 4] = [
        Verdict::Holds,
        Verdict::TooNarrow,
        Verdict::TooWide,
        Verdict::TooFew,
    ];

    /// The JSON (and stored) name: `holds`, `too_narrow`, `too_wide`, `too_few`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::TooNarrow => "too_narrow",
            Verdict::TooWide => "too_wide",
            Verdict::TooFew => "too_few",
        }
    }

    /// The inverse of [`Verdict::as_str`].
    pub fn parse(s: &str) -> Option<Verdict> {
        Verdict::ALL.into_iter().find(|v| v.as_str() == s)
    }

    /// In words, for pages: "too narrow".
    pub fn words(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::TooNarrow => "too narrow",
            Verdict::TooWide => "too wide",
            Verdict::TooFew => "too few runs",
        }
    }
}

/// The audit of one group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CiAudit {
    /// Runs audited: the group's non-busy runs with a finite mean and interval.
    pub runs: u32,
    /// Runs whose interval contains the median mean of the group's other audited runs.
    pub holding: u32,
    /// Runs of the group measured on a busy machine: left out of the audit.
    pub busy_runs: u32,
    pub verdict: Verdict,
}

impl CiAudit {
    /// "error bars hold for 9 of 10 runs", with the verdict when it is not `holds` and the busy
    /// runs left out when there were any.
    pub fn sentence(&self) -> String {
        let mut s = match self.verdict {
            Verdict::TooFew => format!(
                "too few runs to audit the error bars ({}, at least {MIN_AUDIT_RUNS} needed)",
                self.runs
            ),
            v => {
                let mut s = format!("error bars hold for {} of {} runs", self.holding, self.runs);
                if v != Verdict::Holds {
                    s.push_str(": ");
                    s.push_str(v.words());
                }
                s
            }
        };
        if self.busy_runs > 0 {
            s.push_str(&format!(
                "; {} left out",
                plural(self.busy_runs, "busy run", "busy runs")
            ));
        }
        s
    }

    pub fn fraction(&self) -> f64 {
        if self.runs == 0 {
            f64::NAN
        } else {
            f64::from(self.holding) / f64::from(self.runs)
        }
    }
}

fn plural(n: u32, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// How many of `runs` (`(mean, half-width)`, finite) hold the median of the other runs' means.
/// 0 for fewer than 2 runs.
pub fn leave_one_out_holding(runs: &[(f64, f64)]) -> usize {
    let n = runs.len();
    if n < 2 {
        return 0;
    }
    let mut sorted: Vec<f64> = runs.iter().map(|r| r.0).collect();
    sorted.sort_by(f64::total_cmp);
    let k = n - 1;
    runs.iter()
        .filter(|&&(m, h)| {
            // Leave out one copy of `m`: equal values are interchangeable.
            let p = sorted.partition_point(|x| x.total_cmp(&m).is_lt());
            let other = |j: usize| if j < p { sorted[j] } else { sorted[j + 1] };
            let median = if k % 2 == 1 {
                other(k / 2)
            } else {
                0.5 * (other(k / 2 - 1) + other(k / 2))
            };
            (m - median).abs() <= h
        })
        .count()
}

/// Audits one group: `runs` are the `(mean, half-width)` pairs (ms) of its non-busy runs (pairs
/// that are not finite are left out), `busy_runs` how many busy ones were left out before.
pub fn audit(runs: &[(f64, f64)], busy_runs: u32) -> CiAudit {
    let runs: Vec<(f64, f64)> = runs
        .iter()
        .copied()
        .filter(|(m, h)| m.is_finite() && h.is_finite())
        .collect();
    let n = runs.len();
    let holding = leave_one_out_holding(&runs);
    let verdict = if n < MIN_AUDIT_RUNS {
        Verdict::TooFew
    } else if (holding as u64) < u64::from(least_honest_holding(n)) {
        Verdict::TooNarrow
    } else {
        let mean = runs.iter().map(|r| r.0).sum::<f64>() / n as f64;
        let sd = (runs.iter().map(|r| (r.0 - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let mut half: Vec<f64> = runs.iter().map(|r| r.1).collect();
        half.sort_by(f64::total_cmp);
        let median_half = if n % 2 == 1 {
            half[n / 2]
        } else {
            0.5 * (half[n / 2 - 1] + half[n / 2])
        };
        if median_half > WIDE_FACTOR * 1.96 * sd {
            Verdict::TooWide
        } else {
            Verdict::Holds
        }
    };
    CiAudit {
        runs: u32::try_from(n).unwrap_or(u32::MAX),
        holding: u32::try_from(holding).unwrap_or(u32::MAX),
        busy_runs,
        verdict,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_run_is_checked_against_the_median_of_the_others() {
        // Sorted means 9.9 10.0 10.05 10.1 10.2 11.0.
        let runs = [
            (10.0, 0.5),   // others' median 10.1: 0.1 off, ±0.5: holds
            (10.2, 0.1),   // others' median 10.05: 0.15 off, ±0.1: misses
            (10.1, 0.06),  // others' median 10.05: 0.05 off, ±0.06: holds
            (11.0, 0.2),   // far off with a narrow bar: misses
            (9.9, 0.3),    // others' median 10.1: 0.2 off, ±0.3: holds
            (10.05, 0.01), // others' median 10.1: 0.05 off, ±0.01: misses
        ];
        assert_eq!(leave_one_out_holding(&runs), 3);
        let a = audit(&runs, 0);
        assert_eq!((a.runs, a.holding, a.busy_runs), (6, 3, 0));
        // 3 of 6: below the 4 that honest intervals reach in 95% of groups of 6.
        assert_eq!(a.verdict, Verdict::TooNarrow);
        assert_eq!(a.sentence(), "error bars hold for 3 of 6 runs: too narrow");
    }

    #[test]
    fn the_run_itself_never_counts_towards_its_median() {
        // Five runs; the middle one (10.2) has a tiny bar. With the run itself in, the median is
        // 10.2 and every bar holds it. Without it, its median is (10.1 + 10.5) / 2 = 10.3: 0.1
        // off, ±0.01: it misses.
        // The others' medians: 10.35, 10.35, 10.3, 10.15, 10.15.
        let runs = [
            (10.0, 0.4),
            (10.1, 0.3),
            (10.2, 0.01),
            (10.5, 0.4),
            (10.6, 0.5),
        ];
        let with_self = {
            let mut m: Vec<f64> = runs.iter().map(|r| r.0).collect();
            m.sort_by(f64::total_cmp);
            runs.iter().filter(|(x, h)| (x - m[2]).abs() <= *h).count()
        };
        assert_eq!(with_self, 5, "the old rule: all five hold");
        assert_eq!(leave_one_out_holding(&runs), 4);
        let a = audit(&runs, 0);
        assert_eq!((a.runs, a.holding), (5, 4));
    }

    #[test]
    fn every_verdict_is_reached() {
        let spread = [9.8, 9.9, 10.0, 10.1, 10.2]; // SD 0.158: honest half-width ≈ 0.31
        let with = |h: f64| -> Vec<(f64, f64)> { spread.iter().map(|&m| (m, h)).collect() };
        let v = |runs: &[(f64, f64)]| audit(runs, 0).verdict;
        assert_eq!(v(&with(0.31)), Verdict::Holds);
        // ±0.05: only the middle run holds; the others lie 0.15 or 0.25 from their others' median.
        assert_eq!(v(&with(0.05)), Verdict::TooNarrow);
        // 3 × 1.96 × 0.158 = 0.93: ±1.0 is too wide, ±0.9 is not.
        assert_eq!(v(&with(1.0)), Verdict::TooWide);
        assert_eq!(v(&with(0.9)), Verdict::Holds);
        // Identical runs with any bar: wider than their spread of zero.
        assert_eq!(v(&[(5.0, 0.05); 7]), Verdict::TooWide);
        assert_eq!(v(&with(0.31)[..4]), Verdict::TooFew);
        let few = audit(&with(0.31)[..4], 3);
        assert_eq!((few.runs, few.busy_runs), (4, 3));
        assert_eq!(
            few.sentence(),
            "too few runs to audit the error bars (4, at least 5 needed); 3 busy runs left out"
        );
        // Values that are not finite are left out, not audited.
        let mut runs = with(0.31);
        runs.push((f64::NAN, 1.0));
        runs.push((10.0, f64::INFINITY));
        assert_eq!(audit(&runs, 0).runs, 5);
        assert_eq!(audit(&[], 0).verdict, Verdict::TooFew);
        for v in Verdict::ALL {
            assert_eq!(Verdict::parse(v.as_str()), Some(v));
            assert_eq!(
                serde_json::to_value(v).expect("JSON"),
                serde_json::Value::from(v.as_str())
            );
        }
    }

    #[test]
    fn the_threshold_goes_on_past_the_table() {
        assert_eq!(least_honest_holding(4), 0);
        assert_eq!(least_honest_holding(5), 3);
        assert_eq!(least_honest_holding(10), 8);
        assert_eq!(least_honest_holding(50), 44);
        assert_eq!(least_honest_holding(100), 88);
        assert!(
            (5..=TABLE_MAX_RUNS).all(|n| least_honest_holding(n) <= least_honest_holding(n + 1))
        );
    }

    /// SplitMix64 with Box–Muller: a fixed, dependency-free stream of N(0, 1) draws.
    struct Normal(u64);

    impl Normal {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        fn draw(&mut self) -> f64 {
            let (u, v) = (self.unit(), self.unit());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// Simulates `reps` groups of `n` honest runs (means N(0, 1), half-width 1.96) through
    /// [`audit`]; returns the histogram of the holding count and how many groups got each
    /// verdict.
    fn simulate(rng: &mut Normal, n: usize, reps: usize) -> (Vec<usize>, [usize; 4]) {
        let mut hist = vec![0; n + 1];
        let mut verdicts = [0; 4];
        let mut runs = vec![(0.0, 1.96); n];
        for _ in 0..reps {
            for r in &mut runs {
                r.0 = rng.draw();
            }
            let a = audit(&runs, 0);
            hist[a.holding as usize] += 1;
            verdicts[Verdict::ALL
                .iter()
                .position(|&v| v == a.verdict)
                .unwrap_or(0)] += 1;
        }
        (hist, verdicts)
    }

    /// The table pinned by a seeded simulation of honest intervals (20 000 groups per n; the
    /// table itself came from 10⁶ per n with the same generator). For each n the tabled `t`
    /// must be the 5% lower quantile of the holding count: fewer than `t` holding in at most 5%
    /// of groups, fewer than `t + 1` in at least 5% (each within 4 standard errors of the
    /// simulation, ±0.6 points, since a few entries lie within 0.5 points of 5% in the large
    /// simulation). So `too_narrow` flags honest intervals in at most 5% of groups, and no
    /// stricter threshold would. Past the table (n = 64, 100) the extrapolated threshold must
    /// keep false alarms at or under 5%. `too_wide` flags honest bars rarely (χ² with n − 1
    /// degrees of freedom below (n − 1) / 9: 2.1% for n = 5, 0.07% for 10).
    ///
    /// Prints the simulated quantiles with `cargo test -p glperf-shared the_null_table --
    /// --nocapture`.
    #[test]
    fn the_null_table_is_what_honest_intervals_give() {
        const REPS: usize = 20_000;
        let tol = 4.0 * (0.05f64 * 0.95 / REPS as f64).sqrt();
        let mut rng = Normal(0x6c70_6572_6621);
        let mut simulated = Vec::new();
        for n in (MIN_AUDIT_RUNS..=TABLE_MAX_RUNS).chain([64, 100]) {
            let (hist, verdicts) = simulate(&mut rng, n, REPS);
            let below = |t: usize| hist[..t].iter().sum::<usize>() as f64 / REPS as f64;
            let t = least_honest_holding(n) as usize;
            let quantile = (0..=n).find(|&h| below(h + 1) >= 0.05).unwrap_or(n);
            simulated.push((n, quantile));
            assert!(
                below(t) <= 0.05 + tol,
                "n = {n}: P(H < {t}) = {}: more than 5% false alarms",
                below(t)
            );
            let narrow = verdicts[1] as f64 / REPS as f64;
            assert!(narrow <= 0.05 + tol, "n = {n}: too_narrow in {narrow}");
            assert!(
                verdicts[2] as f64 / REPS as f64 <= if n == 5 { 0.03 } else { 0.015 },
                "n = {n}: too_wide in {verdicts:?}"
            );
            if n <= TABLE_MAX_RUNS {
                assert!(
                    below(t + 1) >= 0.05 - tol,
                    "n = {n}: P(H < {}) = {}: the table asks only {t} where {} would still \
                     keep false alarms at 5%",
                    t + 1,
                    below(t + 1),
                    t + 1
                );
            }
        }
        println!("simulated 5% quantiles (n, holding): {simulated:?}");
    }
}
