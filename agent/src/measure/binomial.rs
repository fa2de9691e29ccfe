//! The exact (Clopper–Pearson) 95 % interval of a proportion, for coverage figures: "17 of 20
//! runs held" says little without the range of true rates it is consistent with (17/20 is
//! consistent with anything from 62 % to 97 %).
//!
//! The bounds are where the binomial tail of the observed count is 2.5 %: the lower bound `p`
//! solves P(X ≥ k | n, p) = 0.025, the upper P(X ≤ k | n, p) = 0.025. Both tails are monotone
//! in `p`, so bisection finds them to machine precision; the binomial terms are summed in log
//! space so that counts in the thousands do not overflow.

/// One-sided tail probability at each bound.
const TAIL: f64 = 0.025;

/// P(X ≤ k) for X ~ Binomial(n, p).
fn cdf(k: u64, n: u64, p: f64) -> f64 {
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return if k >= n { 1.0 } else { 0.0 };
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    // ln C(n, i) built up term by term.
    let mut ln_choose = 0.0f64;
    let mut sum = 0.0;
    for i in 0..=k.min(n) {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        sum += (ln_choose + i as f64 * lp + (n - i) as f64 * lq).exp();
    }
    sum.min(1.0)
}

/// The `p` in (0, 1) where the decreasing function `f` crosses `target`.
fn bisect(f: impl Fn(f64) -> f64, target: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The Clopper–Pearson 95 % interval of `k` successes in `n` trials, or `None` when there is
/// no proportion (`n` = 0 or `k` > `n`).
pub fn clopper_pearson(k: u64, n: u64) -> Option<(f64, f64)> {
    if n == 0 || k > n {
        return None;
    }
    // P(X ≥ k) = 1 − P(X ≤ k − 1) rises with p; P(X ≤ k) falls with p.
    let lower = if k == 0 {
        0.0
    } else {
        bisect(|p| cdf(k - 1, n, p), 1.0 - TAIL)
    };
    let upper = if k == n {
        1.0
    } else {
        bisect(|p| cdf(k, n, p), TAIL)
    };
    Some((lower, upper))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: (f64, f64), b: (f64, f64)) -> bool {
        (a.0 - b.0).abs() < 5e-4 && (a.1 - b.1).abs() < 5e-4
    }

    #[test]
    fn matches_published_values() {
        // Tables of the exact interval (e.g. R's binom.test).
        let ci = clopper_pearson(17, 20).expect("ci");
        assert!(close(ci, (0.6211, 0.9679)), "{ci:?}");
        let ci = clopper_pearson(5, 10).expect("ci");
        assert!(close(ci, (0.1871, 0.8129)), "{ci:?}");
        let ci = clopper_pearson(45, 50).expect("ci");
        assert!(close(ci, (0.7819, 0.9667)), "{ci:?}");
        // All held: the lower bound is 0.025^(1/n) (8 of 8: 63 %).
        let ci = clopper_pearson(8, 8).expect("ci");
        assert!(close(ci, (0.025f64.powf(1.0 / 8.0), 1.0)), "{ci:?}");
        let ci = clopper_pearson(0, 10).expect("ci");
        assert!(close(ci, (0.0, 1.0 - 0.025f64.powf(0.1))), "{ci:?}");
    }

    #[test]
    fn large_counts_do_not_overflow_and_the_interval_narrows() {
        let (lo, hi) = clopper_pearson(4500, 5000).expect("ci");
        assert!(lo > 0.89 && lo < 0.9 && hi > 0.9 && hi < 0.91, "{lo} {hi}");
    }

    #[test]
    fn no_proportion_no_interval() {
        assert_eq!(clopper_pearson(0, 0), None);
        assert_eq!(clopper_pearson(3, 2), None);
    }
}
