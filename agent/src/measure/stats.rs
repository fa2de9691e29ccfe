//! Statistics of frame times, all in f64.
//!
//! Frame times of a GPU benchmark are not independent: a frame that waits on a thermal or
//! clock change is followed by more slow frames, and light positions move smoothly with the
//! frame index, so the cost of consecutive frames is correlated. A textbook confidence interval
//! (`1.96 · s / √N`) then claims far more precision than the data hold. The interval here uses
//! **non-overlapping batch means**: the samples are cut into ≈√N consecutive batches, the batch
//! means are nearly independent once a batch is longer than the correlation time, and the spread
//! of the batch means gives the variance of the overall mean. `tests/stats.rs` shows on an AR(1)
//! series (φ = 0.9) that the naive interval covers the true mean about a third of the time while
//! this one covers it about 95% of the time.
//!
//! Definitions used on the wire (`glperf_shared::FrameStats`, `SceneResult`):
//! - quantiles (median, p1, p99) interpolate linearly between order statistics at position
//!   `h = (N − 1)·q` (Hyndman & Fan type 7, the default of R and NumPy), see [`quantile_sorted`];
//! - `stddev` is the sample standard deviation (divisor N − 1);
//! - `fps_1pct_low` = 1000 / p99 frame time in ms: the frame rate that 99% of frames reach or
//!   beat. (Some tools instead report 1000 / mean of the slowest 1% of frames, which is lower and
//!   noisier; we use the percentile because it has a defined interpolation and a stable estimate.)

use glperf_shared::FrameStats;

/// Running mean and variance (Welford 1962), numerically stable in one pass.
///
/// The values are additionally shifted by the first sample before they enter the recurrence,
/// so that a large common offset (frame times are all close to each other) costs no precision:
/// with 10⁷ values of 1e9 + N(0, 1), the naive `Σx² − (Σx)²/N` loses every digit while this
/// stays right to better than 1e-6 relative (see `tests/stats.rs`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Welford {
    n: u64,
    shift: f64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Welford {
    pub fn new() -> Self {
        Self::default()
    }

    #[inline]
    pub fn push(&mut self, x: f64) {
        if self.n == 0 {
            self.shift = x;
            self.min = x;
            self.max = x;
        }
        self.n += 1;
        let y = x - self.shift;
        let delta = y - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (y - self.mean);
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    pub fn count(&self) -> u64 {
        self.n
    }

    /// Mean, or NaN when empty.
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.shift + self.mean
        }
    }

    /// Sample variance (divisor N − 1); 0 for a single value, NaN when empty.
    pub fn variance(&self) -> f64 {
        match self.n {
            0 => f64::NAN,
            1 => 0.0,
            n => self.m2 / (n - 1) as f64,
        }
    }

    pub fn stddev(&self) -> f64 {
        self.variance().sqrt()
    }

    pub fn min(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.min
        }
    }

    pub fn max(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.max
        }
    }

    /// Statistics of a slice in one pass.
    pub fn of(xs: &[f64]) -> Self {
        let mut w = Self::new();
        for &x in xs {
            w.push(x);
        }
        w
    }
}

/// Quantile `q` ∈ [0, 1] of an ascending slice: linear interpolation between the order
/// statistics around position `h = (N − 1)·q` (Hyndman & Fan type 7). Returns NaN when empty.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    glperf_shared::stats::quantile(sorted, q).unwrap_or(f64::NAN)
}

/// Two-sided 95% quantile of Student's t distribution, `t(0.975, dof)`.
///
/// Exact table values for 1–30 degrees of freedom; beyond, the Cornish–Fisher expansion around
/// the normal quantile, whose error there is below 1e-4.
pub fn t_975(dof: u64) -> f64 {
    const TABLE: [f64; 30] = [
        12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281, 2.2010,
        2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860, 2.0796, 2.0739,
        2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
    ];
    match dof {
        0 => f64::INFINITY,
        1..=30 => TABLE[dof as usize - 1],
        _ => cornish_fisher(1.959_963_984_540_054, dof as f64),
    }
}

/// Two-sided 99% quantile of Student's t distribution, `t(0.995, dof)`: the significance
/// threshold of the drift tests. Table values for 1–30 degrees of freedom, beyond them the
/// same Cornish–Fisher expansion as [`t_975`] around z = 2.5758.
pub fn t_995(dof: u64) -> f64 {
    const TABLE: [f64; 30] = [
        63.657, 9.925, 5.841, 4.604, 4.032, 3.707, 3.499, 3.355, 3.250, 3.169, 3.106, 3.055, 3.012,
        2.977, 2.947, 2.921, 2.898, 2.878, 2.861, 2.845, 2.831, 2.819, 2.807, 2.797, 2.787, 2.779,
        2.771, 2.763, 2.756, 2.750,
    ];
    match dof {
        0 => f64::INFINITY,
        1..=30 => TABLE[dof as usize - 1],
        _ => cornish_fisher(2.575_829_303_548_901, dof as f64),
    }
}

/// Student's t quantile for `v` degrees of freedom from the normal quantile `z` (accurate to
/// about 1e-4 for v > 30).
fn cornish_fisher(z: f64, v: f64) -> f64 {
    let z2 = z * z;
    let z3 = z2 * z;
    let z5 = z3 * z2;
    let z7 = z5 * z2;
    let z9 = z7 * z2;
    z + (z3 + z) / (4.0 * v)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * v * v)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * v * v * v)
        + (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z)
            / (92160.0 * v * v * v * v)
}

/// A 95% confidence interval of the mean of a correlated series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanCi {
    /// Mean of all samples.
    pub mean: f64,
    /// Half-width of the interval (same unit as the samples).
    pub half_width: f64,
    /// `half_width / mean`.
    pub rel: f64,
    pub batches: usize,
    pub batch_size: usize,
    /// N · (naive variance of the mean) / (batch-means variance of the mean), in [1, N]:
    /// N divided by the integrated autocorrelation time.
    pub effective_samples: f64,
}

/// Fewest samples for which [`batch_means_ci`] gives an interval (two batches of two).
pub const MIN_CI_SAMPLES: usize = 4;

/// 95% CI of the mean by non-overlapping batch means with ⌊√N⌋ batches and Student's t with
/// batches − 1 degrees of freedom. When N is not a multiple of the batch size the *first*
/// `N mod size` samples (those closest to the warm-up) are left out of the batches; the mean
/// itself is over all samples. `None` below [`MIN_CI_SAMPLES`] samples.
///
/// O(N), no allocation: it runs at the stopping-rule checks of the frame loop.
pub fn batch_means_ci(samples: &[f64]) -> Option<MeanCi> {
    let batches = (samples.len() as f64).sqrt().floor() as usize;
    batch_means_ci_with(samples, batches)
}

/// [`batch_means_ci`] with a chosen number of batches (at least 2, at most N / 2).
pub fn batch_means_ci_with(samples: &[f64], batches: usize) -> Option<MeanCi> {
    let n = samples.len();
    if n < MIN_CI_SAMPLES {
        return None;
    }
    let batches = batches.clamp(2, n / 2);
    let batch_size = n / batches;
    let skip = n - batches * batch_size;
    let all = Welford::of(samples);
    let mut of_batches = Welford::new();
    for batch in samples[skip..].chunks_exact(batch_size) {
        let sum: f64 = batch.iter().map(|x| x - all.shift).sum();
        of_batches.push(sum / batch_size as f64);
    }
    let mean = all.mean();
    let var_of_mean = of_batches.variance() / batches as f64;
    let half_width = t_975(batches as u64 - 1) * var_of_mean.sqrt();
    let naive_var_of_mean = all.variance() / n as f64;
    let effective_samples = if var_of_mean > 0.0 {
        (n as f64 * naive_var_of_mean / var_of_mean).clamp(1.0, n as f64)
    } else {
        n as f64
    };
    Some(MeanCi {
        mean,
        half_width,
        rel: relative(half_width, mean),
        batches,
        batch_size,
        effective_samples,
    })
}

/// The textbook 95% CI, `t(N−1) · s / √N`, valid only for independent samples. Kept for
/// comparison (the tests show how it fails on correlated frames); the agent never reports it.
pub fn naive_ci(samples: &[f64]) -> Option<MeanCi> {
    let n = samples.len();
    if n < 2 {
        return None;
    }
    let w = Welford::of(samples);
    let half_width = t_975(n as u64 - 1) * (w.variance() / n as f64).sqrt();
    Some(MeanCi {
        mean: w.mean(),
        half_width,
        rel: relative(half_width, w.mean()),
        batches: n,
        batch_size: 1,
        effective_samples: n as f64,
    })
}

fn relative(half_width: f64, mean: f64) -> f64 {
    if mean > 0.0 {
        half_width / mean
    } else {
        f64::INFINITY
    }
}

/// Everything the run reports about a scene's frame times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub frame_ms: FrameStats,
    pub ci: MeanCi,
    /// 1000 / p99 (see the module documentation).
    pub fps_1pct_low: f64,
}

/// Summary of frame times in ms. Sorts a copy (this runs after the timed loop, where
/// allocation is allowed). `None` below [`MIN_CI_SAMPLES`] samples.
pub fn summarize(samples_ms: &[f64]) -> Option<Summary> {
    let ci = batch_means_ci(samples_ms)?;
    let w = Welford::of(samples_ms);
    let mut sorted = samples_ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let p99 = quantile_sorted(&sorted, 0.99);
    Some(Summary {
        frame_ms: FrameStats {
            mean: w.mean(),
            median: quantile_sorted(&sorted, 0.5),
            p1: quantile_sorted(&sorted, 0.01),
            p99,
            min: w.min(),
            max: w.max(),
            stddev: w.stddev(),
        },
        ci,
        fps_1pct_low: if p99 > 0.0 { 1000.0 / p99 } else { 0.0 },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_interpolates_between_order_statistics() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&xs, 0.0), 1.0);
        assert_eq!(quantile_sorted(&xs, 1.0), 4.0);
        assert_eq!(quantile_sorted(&xs, 0.5), 2.5);
        assert!((quantile_sorted(&xs, 0.99) - 3.97).abs() < 1e-12);
        assert_eq!(quantile_sorted(&[7.0], 0.3), 7.0);
        assert!(quantile_sorted(&[], 0.5).is_nan());
    }

    #[test]
    fn t_quantile_matches_tables_and_joins_smoothly() {
        assert!((t_975(1) - 12.7062).abs() < 1e-4);
        assert!((t_975(40) - 2.0211).abs() < 2e-4);
        assert!((t_975(60) - 2.0003).abs() < 2e-4);
        assert!((t_975(120) - 1.9799).abs() < 2e-4);
        assert!((t_975(1_000_000) - 1.95996).abs() < 1e-4);
        // Monotone decreasing across the table/expansion seam.
        for dof in 1..200 {
            assert!(t_975(dof + 1) < t_975(dof), "dof {dof}");
            assert!(t_995(dof + 1) < t_995(dof), "dof {dof}");
            assert!(t_995(dof) > t_975(dof), "dof {dof}");
        }
        assert!((t_995(60) - 2.6603).abs() < 2e-3);
        assert!((t_995(120) - 2.6174).abs() < 2e-3);
    }

    #[test]
    fn welford_small_cases() {
        let w = Welford::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(w.count(), 8);
        assert!((w.mean() - 5.0).abs() < 1e-12);
        assert!((w.variance() - 32.0 / 7.0).abs() < 1e-12);
        assert_eq!(w.min(), 2.0);
        assert_eq!(w.max(), 9.0);
        assert_eq!(Welford::of(&[3.0]).variance(), 0.0);
        assert!(Welford::new().mean().is_nan());
    }

    #[test]
    fn batch_means_of_constant_series_is_exact() {
        let ci = batch_means_ci(&[2.5; 100]).expect("enough samples");
        assert_eq!(ci.mean, 2.5);
        assert_eq!(ci.half_width, 0.0);
        assert_eq!(ci.batches, 10);
        assert_eq!(ci.batch_size, 10);
        assert_eq!(ci.effective_samples, 100.0);
        assert!(batch_means_ci(&[1.0, 2.0, 3.0]).is_none());
    }

    #[test]
    fn summary_fields_are_consistent() {
        let xs: Vec<f64> = (1..=1000).map(f64::from).collect();
        let s = summarize(&xs).expect("enough samples");
        assert_eq!(s.frame_ms.min, 1.0);
        assert_eq!(s.frame_ms.max, 1000.0);
        assert!((s.frame_ms.median - 500.5).abs() < 1e-9);
        assert!((s.frame_ms.p99 - 990.01).abs() < 1e-9);
        assert!((s.fps_1pct_low - 1000.0 / 990.01).abs() < 1e-12);
        assert!((s.ci.rel - s.ci.half_width / s.frame_ms.mean).abs() < 1e-15);
    }
}
