//! The statistics the server draws from stored runs: quantiles, the ratio of two groups of runs
//! with its 95% interval, and the rule that calls a change between driver versions real.
//!
//! Ratios are taken on log FPS: frame rates are multiplicative (a driver that is 5% faster is
//! 5% faster at 20 FPS and at 2,000), their run-to-run noise is roughly proportional to the
//! rate, and the log makes both symmetric. The interval is Welch's t interval of the difference
//! of mean log FPS (unequal variances, small groups), exponentiated back into a ratio.

/// Quantile by linear interpolation between order statistics (Hyndman–Fan type 7, the default
/// of R and numpy, the one ingest's summaries use). `sorted` must be sorted ascending.
pub use glperf_shared::stats::quantile;

/// Sorts a copy of `values` (finite ones only) and takes quantile `q`.
pub fn quantile_of(values: impl IntoIterator<Item = f64>, q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    quantile(&v, q)
}

/// Two-sided 95% critical value of Student's t with `df` degrees of freedom (non-integer for
/// Welch). Exact table values up to 10, interpolated in 1/df between them; above 10 the
/// Cornish–Fisher expansion around the normal quantile, within 0.002 of the exact value.
pub fn t_critical_95(df: f64) -> f64 {
    const TABLE: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    if !df.is_finite() || df <= 0.0 {
        return f64::INFINITY;
    }
    if df < 1.0 {
        // Wider than any tabulated value; rare enough that a coarse bound does.
        return TABLE[0] / df;
    }
    if df <= 10.0 {
        let lo = df.floor();
        let i = lo as usize - 1;
        if lo == df || i + 1 >= TABLE.len() {
            return TABLE[i.min(TABLE.len() - 1)];
        }
        // Linear in 1/df between the neighbouring integers.
        let (a, b) = (1.0 / lo, 1.0 / (lo + 1.0));
        let w = (1.0 / df - b) / (a - b);
        return TABLE[i + 1] + w * (TABLE[i] - TABLE[i + 1]);
    }
    let z: f64 = 1.959_964;
    let z3 = z.powi(3);
    let z5 = z.powi(5);
    z + (z3 + z) / (4.0 * df) + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * df * df)
}

/// A ratio `after / before` with its 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct RatioCi {
    pub ratio: f64,
    /// Lower end of the 95% interval.
    pub low: f64,
    /// Upper end of the 95% interval.
    pub high: f64,
}

impl RatioCi {
    /// The interval excludes 1: the two groups differ at the 5% level.
    pub fn distinguishable(&self) -> bool {
        self.low > 1.0 || self.high < 1.0
    }

    /// The same relative interval around another point estimate (e.g. the ratio of medians
    /// that a page shows): the interval's width on the log scale is the groups' spread, which
    /// does not depend on which centre is reported.
    pub fn around(&self, ratio: f64) -> RatioCi {
        let k = ratio / self.ratio;
        RatioCi {
            ratio,
            low: self.low * k,
            high: self.high * k,
        }
    }
}

fn mean_var(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var)
}

/// Ratio of the geometric means of `after` and `before` (FPS of runs), with Welch's 95% interval
/// on log FPS. `None` with fewer than two positive values in either group.
pub fn ratio_ci(before: &[f64], after: &[f64]) -> Option<RatioCi> {
    let logs = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .filter(|x| x.is_finite() && **x > 0.0)
            .map(|x| x.ln())
            .collect()
    };
    let (a, b) = (logs(before), logs(after));
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, va) = mean_var(&a);
    let (mb, vb) = mean_var(&b);
    let (sa, sb) = (va / a.len() as f64, vb / b.len() as f64);
    let se2 = sa + sb;
    let d = mb - ma;
    if se2 <= 0.0 {
        let r = d.exp();
        return Some(RatioCi {
            ratio: r,
            low: r,
            high: r,
        });
    }
    // Welch–Satterthwaite degrees of freedom.
    let df = se2 * se2 / (sa * sa / (a.len() as f64 - 1.0) + sb * sb / (b.len() as f64 - 1.0));
    let half = t_critical_95(df) * se2.sqrt();
    Some(RatioCi {
        ratio: d.exp(),
        low: (d - half).exp(),
        high: (d + half).exp(),
    })
}

/// Fewest runs on each side before two driver versions are compared.
pub const MIN_CHANGE_RUNS: usize = 3;

/// Smallest change worth listing: below 2% a difference is rarely worth a user's attention even
/// when it is statistically clear.
pub const MIN_CHANGE: f64 = 0.02;

/// The change from `before` to `after` (FPS of the runs on each driver version) when it is
/// real: at least [`MIN_CHANGE_RUNS`] runs each, a 95% interval that excludes 1, and a ratio at
/// least [`MIN_CHANGE`] away from 1.
pub fn change(before: &[f64], after: &[f64]) -> Option<RatioCi> {
    if before.len() < MIN_CHANGE_RUNS || after.len() < MIN_CHANGE_RUNS {
        return None;
    }
    let r = ratio_ci(before, after)?;
    (r.distinguishable() && (r.ratio - 1.0).abs() >= MIN_CHANGE).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(quantile_of([3.0, f64::NAN, 1.0, 2.0], 0.5), Some(2.0));
    }

    #[test]
    fn t_critical_values_match_the_table_and_the_normal_limit() {
        assert!((t_critical_95(1.0) - 12.706).abs() < 1e-9);
        assert!((t_critical_95(4.0) - 2.776).abs() < 1e-9);
        assert!((t_critical_95(10.0) - 2.228).abs() < 1e-9);
        // Exact: t(0.975, 20) = 2.086, t(0.975, 30) = 2.042, t(0.975, 120) = 1.980.
        assert!((t_critical_95(20.0) - 2.086).abs() < 0.003);
        assert!((t_critical_95(30.0) - 2.042).abs() < 0.002);
        assert!((t_critical_95(120.0) - 1.980).abs() < 0.002);
        // Between table entries it lies between them.
        let mid = t_critical_95(4.5);
        assert!(mid < 2.776 && mid > 2.571, "{mid}");
        assert!(t_critical_95(0.0).is_infinite());
    }

    #[test]
    fn ratio_of_identical_groups_is_one_and_a_clear_step_is_found() {
        let a = [100.0, 101.0, 99.0, 100.5];
        let r = ratio_ci(&a, &a).expect("enough runs");
        assert!((r.ratio - 1.0).abs() < 1e-12);
        assert!(!r.distinguishable());
        let b: Vec<f64> = a.iter().map(|x| x * 1.1).collect();
        let r = change(&a, &b).expect("a 10% step");
        assert!((r.ratio - 1.1).abs() < 1e-9);
        assert!(r.low > 1.0 && r.high > r.ratio);
        assert_eq!(ratio_ci(&[1.0], &a), None);
        assert_eq!(change(&a[..2], &b), None, "two runs are too few");
        let around = r.around(2.0);
        assert!((around.low / 2.0 - r.low / r.ratio).abs() < 1e-12);
    }

    /// Runs of one GPU × scene on a driver: FPS with 2% run-to-run noise (log-normal).
    fn runs(rng: &mut rand::rngs::StdRng, n: usize, fps: f64) -> Vec<f64> {
        (0..n)
            .map(|_| {
                // Box–Muller.
                let (u1, u2): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen());
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                fps * (0.02 * z).exp()
            })
            .collect()
    }

    #[test]
    fn a_five_percent_step_is_found_and_no_step_rarely_is() {
        const SEEDS: u64 = 2000;
        let (mut found, mut false_alarms) = (0, 0);
        for seed in 0..SEEDS {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let before = runs(&mut rng, 5, 300.0);
            let step = runs(&mut rng, 5, 315.0);
            let same = runs(&mut rng, 5, 300.0);
            if let Some(c) = change(&before, &step) {
                assert!(c.ratio > 1.0, "a step up is never reported as a step down");
                found += 1;
            }
            if change(&before, &same).is_some() {
                false_alarms += 1;
            }
        }
        let power = found as f64 / SEEDS as f64;
        let false_rate = false_alarms as f64 / SEEDS as f64;
        eprintln!("5% step found in {power:.3} of seeds; 0% step in {false_rate:.4}");
        assert!(power >= 0.9, "power {power}");
        assert!(false_rate <= 0.05, "false positives {false_rate}");
    }
}
