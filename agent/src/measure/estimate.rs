//! The error estimate of a scene measured in interleaved rounds.
//!
//! Batch means (see [`super::stats`]) are honest for the correlated frames of a *stationary*
//! process. A shared machine, and a real GPU that warms up, boosts and throttles, drifts on the
//! time scale of seconds to minutes, and that drift is what a user meets when comparing two runs.
//! So every scene is measured in rounds spread over the whole run (the scenes take turns), and
//! the interval is built from two estimates of the variance of the mean:
//!
//! - **between rounds**: the spread of the round means (a ratio estimator, because stretches
//!   hold different numbers of frames), Student t with R − 1 degrees of freedom. It sees the
//!   variation at the time scale of the whole run, but with few rounds it is itself uncertain;
//! - **within**: batch means over the scene's frames in order (½⌊√N⌋ batches), many degrees
//!   of freedom, blind to drift slower than a batch;
//! - **long memory**: the between-round estimate assumes round means are independent, so its
//!   variance falls as 1/R. A shared machine's speed wanders on every time scale (its noise is
//!   closer to flicker than to white: measured here, the spread of means of 10 rounds was 2–3×
//!   what independent rounds predict), and then the mean of a run converges much more slowly.
//!   So the variance of block means of 1, 2, 4, … rounds is fitted against the block length on
//!   log–log axes (the variance–time method for self-similar noise), the slope held between −1
//!   (independent rounds: nothing changes) and 0 (flicker: longer runs stop helping), and
//!   extrapolated to the whole run's length.
//!
//! The reported half-width is the largest of the three intervals (each with its own t quantile).
//! Non-stationarity is tested on the round means (a linear trend, a step, or more spread
//! between rounds than the frames within them explain); when found, the scene is marked
//! `stationary: false`, and a significant trend widens the interval to at least half the
//! drift seen across the run, because a rerun minutes later meets a machine somewhere along it.

use super::stats::{batch_means_ci_with, t_975, t_995};

/// One stretch of a scene: the frames it drew in one round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundTotal {
    pub frames: u64,
    /// Σ of the headline frame times of the stretch, ms.
    pub total_ms: f64,
    /// Middle of the stretch, seconds since the run started.
    pub t_mid_s: f64,
}

/// The interval of a scene's mean frame time and what it rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Σ frame time / Σ frames, ms (the same frames `fps` counts).
    pub mean: f64,
    /// Half-width of the 95% interval, ms.
    pub half_width: f64,
    /// `half_width / mean`.
    pub rel: f64,
    pub rounds: usize,
    /// Frames / (variance of the mean as reported ÷ naive variance of the mean), in [1, N].
    pub effective_samples: f64,
    /// Linear trend of the round means from the first round to the last, relative to the mean.
    pub drift_rel: f64,
    pub stationary: bool,
    /// The between-round, within (batch-means) and long-memory half-widths, relative; the
    /// largest is `rel` unless drift widened it further.
    pub between_rel: f64,
    pub within_rel: f64,
    pub long_memory_rel: f64,
    /// Slope of log variance of block means against log block length (−1: independent
    /// rounds, 0: flicker); `None` with too few rounds to fit it.
    pub memory_slope: Option<f64>,
}

/// Fewest rounds for the long-memory fit: block lengths 1 and 2 with at least
/// [`MIN_BLOCKS`] blocks each.
pub const MIN_ROUNDS_FOR_MEMORY: usize = 8;

/// Fewest rounds for the step test (three rounds in each half).
pub const MIN_ROUNDS_FOR_STEP: usize = 6;

/// Fewest rounds with which every drift test (trend, step, long memory) can fire.
pub const MIN_ROUNDS_FOR_DRIFT: usize = if MIN_ROUNDS_FOR_MEMORY > MIN_ROUNDS_FOR_STEP {
    MIN_ROUNDS_FOR_MEMORY
} else {
    MIN_ROUNDS_FOR_STEP
};

/// Fewest blocks a block length needs to enter the variance–time fit (3 degrees of freedom).
const MIN_BLOCKS: usize = 4;

/// The long-memory interval of the mean (relative half-width) and the fitted slope: see the
/// module documentation. `None` below [`MIN_ROUNDS_FOR_MEMORY`] rounds.
fn long_memory(rounds: &[RoundTotal], mean: f64) -> Option<(f64, f64)> {
    let r = rounds.len();
    if r < MIN_ROUNDS_FOR_MEMORY || mean <= 0.0 {
        return None;
    }
    // (ln m, ln V(m), blocks) for m = 1, 2, 4, …
    let mut points: Vec<(f64, f64, usize)> = Vec::new();
    let mut m = 1;
    while r / m >= MIN_BLOCKS {
        let k = r / m;
        let means: Vec<f64> = rounds[..k * m]
            .chunks(m)
            .map(|b| {
                let frames: u64 = b.iter().map(|x| x.frames).sum();
                let total: f64 = b.iter().map(|x| x.total_ms).sum();
                total / frames.max(1) as f64 / mean
            })
            .collect();
        let avg = means.iter().sum::<f64>() / k as f64;
        let var = means.iter().map(|x| (x - avg).powi(2)).sum::<f64>() / (k - 1) as f64;
        if var > 0.0 {
            points.push(((m as f64).ln(), var.ln(), k));
        }
        m *= 2;
    }
    if points.len() < 2 {
        return None;
    }
    // Weighted least squares, each block length weighted by its degrees of freedom.
    let w = |p: &(f64, f64, usize)| (p.2 - 1) as f64;
    let wsum: f64 = points.iter().map(w).sum();
    let xbar = points.iter().map(|p| w(p) * p.0).sum::<f64>() / wsum;
    let ybar = points.iter().map(|p| w(p) * p.1).sum::<f64>() / wsum;
    let sxx: f64 = points.iter().map(|p| w(p) * (p.0 - xbar).powi(2)).sum();
    let sxy: f64 = points
        .iter()
        .map(|p| w(p) * (p.0 - xbar) * (p.1 - ybar))
        .sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { -1.0 };
    let slope = slope.clamp(-1.0, 0.0);
    let var_run = (ybar + slope * ((r as f64).ln() - xbar)).exp();
    // Degrees of freedom of the two longest block lengths fitted: the extrapolation rests on
    // them most.
    let dof: usize = points.iter().rev().take(2).map(|p| p.2 - 1).sum();
    Some((t_975(dof as u64) * var_run.sqrt(), slope))
}

/// Fewest rounds for an interval (one degree of freedom between them).
pub const MIN_ROUNDS_FOR_CI: usize = 2;

/// The interval of the mean from a scene's rounds and its frames in order (`samples_ms`, the
/// rounds' frames concatenated). `None` with fewer than [`MIN_ROUNDS_FOR_CI`] rounds or too
/// few frames for batch means.
pub fn estimate(rounds: &[RoundTotal], samples_ms: &[f64]) -> Option<Estimate> {
    let r = rounds.len();
    if r < MIN_ROUNDS_FOR_CI {
        return None;
    }
    let frames: u64 = rounds.iter().map(|x| x.frames).sum();
    let total: f64 = rounds.iter().map(|x| x.total_ms).sum();
    if frames == 0 || total <= 0.0 {
        return None;
    }
    let n = frames as f64;
    let mean = total / n;
    let rf = r as f64;
    let n_bar = n / rf;

    // Ratio estimator of the variance of Σt/Σn over clusters (the rounds).
    let ss: f64 = rounds
        .iter()
        .map(|x| {
            let e = x.total_ms - mean * x.frames as f64;
            e * e
        })
        .sum();
    let var_between = ss / (rf * (rf - 1.0) * n_bar * n_bar);
    let half_between = t_975(r as u64 - 1) * var_between.sqrt();

    // Half as many batches as the classic ⌊√N⌋, each twice as long: frames of a scene are
    // correlated over tens of frames (lights move smoothly with the frame index), and short
    // batches then understate the variance.
    let within = batch_means_ci_with(samples_ms, (samples_ms.len() as f64).sqrt() as usize / 2);
    let half_within = within.map_or(0.0, |c| c.half_width);
    let var_within = within.map_or(0.0, |c| {
        let t = t_975(c.batches as u64 - 1);
        (c.half_width / t).powi(2)
    });

    let (drift_rel, trend_significant) = trend(rounds, mean);
    let spread_significant = within.is_some_and(|c| {
        excess_spread(var_between, var_within, r - 1, c.batches.saturating_sub(1))
    });
    let step_significant = step(rounds);
    let stationary = !(trend_significant || spread_significant || step_significant);

    let memory = long_memory(rounds, mean);
    let half_memory = memory.map_or(0.0, |(rel, _)| rel * mean);
    let mut half = half_between.max(half_within).max(half_memory);
    if trend_significant {
        // A real trend: a rerun meets the machine somewhere along it. (A step or excess spread
        // without a trend is already in the between-round spread; a trend fitted to noise is
        // not widened on.)
        half = half.max(0.5 * drift_rel.abs() * mean);
    }
    Some(Estimate {
        mean,
        half_width: half,
        rel: half / mean,
        rounds: r,
        effective_samples: effective_samples(half, r, samples_ms),
        drift_rel,
        stationary,
        between_rel: half_between / mean,
        within_rel: half_within / mean,
        long_memory_rel: half_memory / mean,
        memory_slope: memory.map(|(_, slope)| slope),
    })
}

impl Estimate {
    /// The same estimate with its interval widened to at least `rel` (relative half-width),
    /// `effective_samples` following it. `samples_ms` are the frames it was computed from.
    pub fn at_least(self, rel: f64, samples_ms: &[f64]) -> Estimate {
        if rel.is_nan() || rel <= self.rel {
            return self;
        }
        let half = rel * self.mean;
        Estimate {
            half_width: half,
            rel,
            effective_samples: effective_samples(half, self.rounds, samples_ms),
            ..self
        }
    }

    /// The same estimate with `effective_samples` computed from `frame_ms`, the frames' own
    /// times that the reported percentiles and SD describe (on pipelined GPU-bound frames they
    /// differ from the wall-clock gaps the interval came from; same count and sum).
    pub fn for_frames(self, frame_ms: &[f64]) -> Estimate {
        Estimate {
            effective_samples: effective_samples(self.half_width, self.rounds, frame_ms),
            ..self
        }
    }
}

/// Frames ÷ (the variance of the mean that half-width `half` over `rounds` rounds implies ÷
/// the naive variance of the mean), in [1, N].
fn effective_samples(half: f64, rounds: usize, samples_ms: &[f64]) -> f64 {
    let n = samples_ms.len() as f64;
    let naive_var = naive_variance_of_mean(samples_ms);
    let reported_var = (half / t_975(rounds as u64 - 1)).powi(2);
    if reported_var > 0.0 && naive_var.is_finite() {
        (n * naive_var / reported_var).clamp(1.0, n)
    } else {
        n
    }
}

fn naive_variance_of_mean(samples: &[f64]) -> f64 {
    let w = super::stats::Welford::of(samples);
    if samples.len() < 2 {
        f64::NAN
    } else {
        w.variance() / samples.len() as f64
    }
}

/// Least-squares line through the round means against time: the change it predicts from the
/// first round to the last relative to `mean`, and whether its slope is significant at 1%.
fn trend(rounds: &[RoundTotal], mean: f64) -> (f64, bool) {
    let r = rounds.len();
    if r < 3 {
        return (0.0, false);
    }
    let ys: Vec<(f64, f64)> = rounds
        .iter()
        .filter(|x| x.frames > 0)
        .map(|x| (x.t_mid_s, x.total_ms / x.frames as f64))
        .collect();
    let k = ys.len() as f64;
    let tx = ys.iter().map(|p| p.0).sum::<f64>() / k;
    let ty = ys.iter().map(|p| p.1).sum::<f64>() / k;
    let sxx: f64 = ys.iter().map(|p| (p.0 - tx).powi(2)).sum();
    if sxx <= 0.0 {
        return (0.0, false);
    }
    let sxy: f64 = ys.iter().map(|p| (p.0 - tx) * (p.1 - ty)).sum();
    let slope = sxy / sxx;
    let span = ys.last().map_or(0.0, |l| l.0) - ys.first().map_or(0.0, |f| f.0);
    let drift_rel = slope * span / mean;
    if ys.len() < 4 {
        return (drift_rel, false);
    }
    let resid: f64 = ys
        .iter()
        .map(|p| (p.1 - ty - slope * (p.0 - tx)).powi(2))
        .sum();
    let s2 = resid / (k - 2.0);
    let se = (s2 / sxx).sqrt();
    let significant = if se > 0.0 {
        (slope / se).abs() > t_995(ys.len() as u64 - 2)
    } else {
        slope != 0.0
    };
    (drift_rel, significant)
}

/// A step between the first and the second half of the rounds beyond their noise (Welch's t
/// at 1%). A trend test alone misses a step in the middle only if it is small; a step near
/// either end it misses more often, and the halves catch the middle best, where a step moves
/// the mean most.
fn step(rounds: &[RoundTotal]) -> bool {
    let means: Vec<f64> = rounds
        .iter()
        .filter(|x| x.frames > 0)
        .map(|x| x.total_ms / x.frames as f64)
        .collect();
    if means.len() < MIN_ROUNDS_FOR_STEP {
        return false;
    }
    let (a, b) = means.split_at(means.len() / 2);
    let stat = |xs: &[f64]| {
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        (m, v / xs.len() as f64)
    };
    let (ma, va) = stat(a);
    let (mb, vb) = stat(b);
    let se = (va + vb).sqrt();
    if se <= 0.0 {
        return ma != mb;
    }
    // Welch–Satterthwaite degrees of freedom.
    let dof = (va + vb).powi(2)
        / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64).max(1e-300);
    ((ma - mb) / se).abs() > t_995(dof.floor().max(1.0) as u64)
}

/// True when the round means spread more than the frames within the rounds explain: the ratio
/// of the two variance estimates of the mean beyond its 99% point (an F test; the within
/// estimate has many degrees of freedom, so (R − 1)·F is close to χ²(R − 1), whose quantile
/// comes from the Wilson–Hilferty approximation).
fn excess_spread(var_between: f64, var_within: f64, dof_between: usize, dof_within: usize) -> bool {
    if dof_between == 0 || dof_within < 4 || var_within <= 0.0 {
        return false;
    }
    let k = dof_between as f64;
    let z = 2.326_347_874; // 99%
    let a = 2.0 / (9.0 * k);
    let chi2 = k * (1.0 - a + z * a.sqrt()).powi(3);
    // The within estimate's own uncertainty widens the critical value (F with finite dof).
    let widen = 1.0 + 2.0 * z * (2.0 / dof_within as f64).sqrt() / 2.0;
    var_between / var_within > chi2 / k * widen
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rounds_of(means: &[f64], frames: u64) -> (Vec<RoundTotal>, Vec<f64>) {
        let mut rounds = Vec::new();
        let mut samples = Vec::new();
        for (i, &m) in means.iter().enumerate() {
            rounds.push(RoundTotal {
                frames,
                total_ms: m * frames as f64,
                t_mid_s: i as f64,
            });
            // A little deterministic wobble within the round.
            for k in 0..frames {
                samples.push(m + 0.001 * ((k % 5) as f64 - 2.0));
            }
        }
        (rounds, samples)
    }

    #[test]
    fn the_mean_is_total_time_over_frames() {
        let rounds = [
            RoundTotal {
                frames: 10,
                total_ms: 100.0,
                t_mid_s: 0.0,
            },
            RoundTotal {
                frames: 30,
                total_ms: 330.0,
                t_mid_s: 1.0,
            },
        ];
        let samples = [10.0; 40];
        let e = estimate(&rounds, &samples).expect("two rounds");
        assert!((e.mean - 430.0 / 40.0).abs() < 1e-12);
        assert!(estimate(&rounds[..1], &samples).is_none());
    }

    #[test]
    fn a_trend_is_found_measured_and_widens_the_interval() {
        let means: Vec<f64> = (0..10).map(|i| 10.0 * (1.0 + 0.01 * i as f64)).collect();
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(!e.stationary);
        assert!((e.drift_rel - 0.09 / 1.045).abs() < 1e-3, "{}", e.drift_rel);
        // What the interval is for: a rerun meets the machine somewhere along the trend, so
        // the interval holds the mean of either half of the run.
        for half in [&means[..5], &means[5..]] {
            let m = half.iter().sum::<f64>() / half.len() as f64;
            assert!((m - e.mean).abs() <= e.half_width, "{m} outside {e:?}");
        }
    }

    #[test]
    fn a_step_is_not_stationary() {
        let means = [
            10.0, 10.01, 9.99, 10.0, 10.02, 11.0, 11.01, 10.99, 11.0, 11.02,
        ];
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(!e.stationary, "{e:?}");
    }

    #[test]
    fn flat_rounds_are_stationary() {
        let means = [
            10.0, 10.01, 9.99, 10.0, 10.02, 9.98, 10.01, 9.99, 10.0, 10.0,
        ];
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(e.stationary, "{e:?}");
        assert!(e.drift_rel.abs() < 0.005, "{e:?}");
        assert!(e.rel < 0.01, "{e:?}");
    }

    /// Rounds made of the given frames (each round's total is its frames' sum), one second
    /// apart.
    fn rounds_from(frames: &[Vec<f64>]) -> (Vec<RoundTotal>, Vec<f64>) {
        let rounds = frames
            .iter()
            .enumerate()
            .map(|(i, f)| RoundTotal {
                frames: f.len() as u64,
                total_ms: f.iter().sum(),
                t_mid_s: i as f64,
            })
            .collect();
        (rounds, frames.concat())
    }

    // Each of the three tests below is a departure that only one of the three detectors sees
    // (the others are asserted quiet), so `stationary` must consult all three.

    #[test]
    fn a_drift_too_short_for_the_halves_is_found_by_the_trend_alone() {
        // Five rounds: too few for the step test, enough for the line.
        let means: Vec<f64> = (0..5).map(|i| 10.0 + 0.1 * f64::from(i)).collect();
        assert!(means.len() < MIN_ROUNDS_FOR_STEP);
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(!step(&rounds));
        assert!(trend(&rounds, e.mean).1);
        assert!(!e.stationary, "{e:?}");
    }

    #[test]
    fn a_step_the_line_misses_is_found_by_the_halves() {
        // Two falling halves, the second a whole millisecond above the first: the line
        // through all ten fits badly and its slope is not significant, the halves differ.
        let means = [10.2, 10.1, 10.0, 9.9, 9.8, 11.2, 11.1, 11.0, 10.9, 10.8];
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(!trend(&rounds, e.mean).1);
        assert!(step(&rounds));
        assert!(!e.stationary, "{e:?}");
    }

    #[test]
    fn rounds_that_alternate_beyond_their_frames_noise_are_found_by_the_spread_test() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.1).expect("normal");
        // 40 rounds of 10 frames with independent 1 % noise; every other round 2 % slower. A
        // batch (40 frames) spans four rounds, so the alternation cancels in the batches and
        // the rounds spread far more than the frames' noise explains; no line, no step.
        let frames = |alternate: bool, rng: &mut rand::rngs::StdRng| -> Vec<Vec<f64>> {
            (0..40)
                .map(|i| {
                    let m = if alternate && i % 2 == 1 { 10.2 } else { 10.0 };
                    (0..10).map(|_| m + noise.sample(rng)).collect()
                })
                .collect()
        };
        let (rounds, samples) = rounds_from(&frames(true, &mut rng));
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(!trend(&rounds, e.mean).1);
        assert!(!step(&rounds));
        assert!(!e.stationary, "{e:?}");
        // The same noise without the alternation is stationary.
        let (rounds, samples) = rounds_from(&frames(false, &mut rng));
        let e = estimate(&rounds, &samples).expect("rounds");
        assert!(e.stationary, "{e:?}");
    }

    #[test]
    fn the_spread_test_flags_beyond_the_widened_99_percent_point_and_not_below() {
        // The critical ratio is χ²₀.₉₉(k)/k · (1 + z₀.₉₉ · √(2/d)), d the within estimate's
        // degrees of freedom. From the exact quantiles: k = 9, d = 100: 21.666/9 · 1.3290 =
        // 3.199; k = 4, d = 10: 13.277/4 · 2.0404 = 6.772 (the Wilson–Hilferty form the code
        // uses is within 0.3 % of both). Ratios 2 % either side must fall either side.
        for (k, d, critical) in [(9, 100, 3.199), (4, 10, 6.772)] {
            assert!(
                !excess_spread(0.98 * critical, 1.0, k, d),
                "k = {k}, d = {d}"
            );
            assert!(
                excess_spread(1.02 * critical, 1.0, k, d),
                "k = {k}, d = {d}"
            );
        }
        // Nothing to compare with: no between-round freedom, a within estimate of under four
        // degrees of freedom (four is enough), or no within variance.
        assert!(!excess_spread(100.0, 1.0, 0, 100));
        assert!(!excess_spread(100.0, 1.0, 4, 3));
        assert!(excess_spread(100.0, 1.0, 4, 4));
        assert!(!excess_spread(100.0, 0.0, 4, 100));
    }

    #[test]
    fn an_interval_twice_the_naive_one_counts_a_quarter_of_the_frames() {
        // 100 frames of 9 and 11 ms: sample SD √(100/99), naive SD of the mean a tenth of it.
        // An interval twice as wide as those frames would give if independent (with the
        // rounds' t) is the interval of a quarter as many independent frames.
        let samples: Vec<f64> = (0..100)
            .map(|i| if i % 2 == 0 { 9.0 } else { 11.0 })
            .collect();
        let naive_sd_of_mean = (100.0f64 / 99.0).sqrt() / 10.0;
        let rounds = 10;
        let half = 2.0 * t_975(rounds as u64 - 1) * naive_sd_of_mean;
        let n = effective_samples(half, rounds, &samples);
        assert!((n - 25.0).abs() < 1e-9, "{n}");
    }

    #[test]
    fn constant_frames_have_a_zero_interval_and_every_frame_counts() {
        let (rounds, samples) = rounds_of(&[10.0; 10], 1);
        let e = estimate(&rounds, &samples).expect("rounds");
        assert_eq!(e.half_width, 0.0);
        assert_eq!(e.effective_samples, samples.len() as f64);
    }

    #[test]
    fn widening_an_estimate_moves_its_interval_and_effective_samples_together() {
        let means = [
            10.0, 10.01, 9.99, 10.0, 10.02, 9.98, 10.01, 9.99, 10.0, 10.0,
        ];
        let (rounds, samples) = rounds_of(&means, 50);
        let e = estimate(&rounds, &samples).expect("rounds");
        // The frames' own times change only effective_samples, and it follows their spread.
        let steady = vec![e.mean; samples.len()];
        let f = e.for_frames(&steady);
        assert_eq!((f.half_width, f.rel, f.mean), (e.half_width, e.rel, e.mean));
        assert_eq!(
            f.effective_samples, 1.0,
            "constant frames: no spread to count"
        );
        assert_eq!(e.for_frames(&samples), e);
        assert_eq!(e.at_least(e.rel / 2.0, &samples), e, "never narrowed");
        assert_eq!(e.at_least(f64::NAN, &samples), e);
        let w = e.at_least(3.0 * e.rel, &samples);
        assert!((w.rel - 3.0 * e.rel).abs() < 1e-15);
        assert!((w.half_width - w.rel * e.mean).abs() < 1e-12);
        assert_eq!(
            (w.mean, w.rounds, w.stationary),
            (e.mean, e.rounds, e.stationary)
        );
        // Three times the half-width is a ninth of the effective samples (inside the clamp).
        assert!(e.effective_samples < samples.len() as f64, "{e:?}");
        assert!((w.effective_samples * 9.0 / e.effective_samples - 1.0).abs() < 1e-9);
    }
}
