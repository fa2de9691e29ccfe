//! The frame-time statistics on synthetic data with known answers.

use glperf_agent::measure::stats::{batch_means_ci, naive_ci, summarize, Welford};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Exp, Normal, StandardNormal};

fn draw<D: Distribution<f64>>(d: D, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n).map(|_| d.sample(&mut rng)).collect()
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} ± {tol}"
    );
}

#[test]
fn uniform_distribution() {
    let mut rng = StdRng::seed_from_u64(1);
    let xs: Vec<f64> = (0..200_000).map(|_| rng.gen::<f64>()).collect();
    let s = summarize(&xs).expect("enough samples");
    close("mean", s.frame_ms.mean, 0.5, 0.003);
    close("median", s.frame_ms.median, 0.5, 0.005);
    close("p1", s.frame_ms.p1, 0.01, 0.002);
    close("p99", s.frame_ms.p99, 0.99, 0.002);
    close("stddev", s.frame_ms.stddev, 1.0 / 12f64.sqrt(), 0.002);
    assert!(s.frame_ms.min >= 0.0 && s.frame_ms.min < 1e-3);
    assert!(s.frame_ms.max <= 1.0 && s.frame_ms.max > 1.0 - 1e-3);
}

#[test]
fn normal_distribution() {
    let xs = draw(Normal::new(5.0, 2.0).expect("valid"), 200_000, 2);
    let s = summarize(&xs).expect("enough samples");
    close("mean", s.frame_ms.mean, 5.0, 0.02);
    close("median", s.frame_ms.median, 5.0, 0.03);
    // z(0.99) = 2.326348
    close("p1", s.frame_ms.p1, 5.0 - 2.0 * 2.326348, 0.06);
    close("p99", s.frame_ms.p99, 5.0 + 2.0 * 2.326348, 0.06);
    close("stddev", s.frame_ms.stddev, 2.0, 0.02);
    // Independent samples: batch means and the naive interval agree, N_eff ≈ N.
    let naive = naive_ci(&xs).expect("enough samples");
    assert!((s.ci.half_width / naive.half_width - 1.0).abs() < 0.3);
    assert!(s.ci.effective_samples > 0.6 * xs.len() as f64);
}

#[test]
fn exponential_distribution() {
    let xs = draw(Exp::new(1.0).expect("valid"), 200_000, 3);
    let s = summarize(&xs).expect("enough samples");
    close("mean", s.frame_ms.mean, 1.0, 0.01);
    close("median", s.frame_ms.median, std::f64::consts::LN_2, 0.01);
    close("p99", s.frame_ms.p99, 100f64.ln(), 0.08);
    close("p1", s.frame_ms.p1, -(0.99f64.ln()), 0.001);
    close("stddev", s.frame_ms.stddev, 1.0, 0.02);
    close("1% low", s.fps_1pct_low, 1000.0 / s.frame_ms.p99, 1e-9);
}

/// AR(1) series x_t = μ + φ (x_{t−1} − μ) + ε_t, started from its stationary distribution.
fn ar1(n: usize, phi: f64, mu: f64, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut dev: f64 = {
        let e: f64 = StandardNormal.sample(&mut rng);
        e / (1.0 - phi * phi).sqrt()
    };
    let mut xs = Vec::with_capacity(n);
    for _ in 0..n {
        xs.push(mu + dev);
        let e: f64 = StandardNormal.sample(&mut rng);
        dev = phi * dev + e;
    }
    xs
}

#[test]
fn correlated_series_naive_ci_fails_batch_means_holds() {
    const SEEDS: u64 = 600;
    const N: usize = 10_000;
    const MU: f64 = 10.0;
    const PHI: f64 = 0.9;
    let (mut naive_hits, mut batch_hits) = (0u32, 0u32);
    let mut neff_sum = 0.0;
    for seed in 0..SEEDS {
        let xs = ar1(N, PHI, MU, 1000 + seed);
        let naive = naive_ci(&xs).expect("enough samples");
        let batch = batch_means_ci(&xs).expect("enough samples");
        naive_hits += u32::from((naive.mean - MU).abs() <= naive.half_width);
        batch_hits += u32::from((batch.mean - MU).abs() <= batch.half_width);
        neff_sum += batch.effective_samples;
    }
    let naive_cov = f64::from(naive_hits) / SEEDS as f64;
    let batch_cov = f64::from(batch_hits) / SEEDS as f64;
    assert!(naive_cov < 0.80, "naive coverage {naive_cov}");
    assert!(
        (0.90..=0.99).contains(&batch_cov),
        "batch-means coverage {batch_cov}"
    );
    // τ_int = (1 + φ) / (1 − φ) = 19, so N_eff ≈ N / 19 ≈ 526 (batches of 100 see a bit less
    // correlation than the infinite-lag value, so the estimate sits a little above).
    let neff = neff_sum / SEEDS as f64;
    assert!(
        (400.0..=700.0).contains(&neff),
        "mean effective samples {neff}"
    );
}

#[test]
fn welford_survives_a_large_offset_where_sum_of_squares_does_not() {
    const N: usize = 10_000_000;
    const OFFSET: f64 = 1e9;
    let mut rng = StdRng::seed_from_u64(7);
    let mut w = Welford::new();
    let (mut sum, mut sum_sq) = (0.0f64, 0.0f64);
    // Reference: shifted two-pass in f64. 1e9 + z is exact to 1.2e-7 and (1e9 + z) − 1e9 is
    // computed exactly (Sterbenz), so the reference sees the same values the estimators see.
    let mut dev_sum = 0.0f64;
    let mut devs = Vec::with_capacity(N);
    for _ in 0..N {
        let z: f64 = StandardNormal.sample(&mut rng);
        let x = OFFSET + z;
        w.push(x);
        sum += x;
        sum_sq += x * x;
        let d = x - OFFSET;
        dev_sum += d;
        devs.push(d);
    }
    let dev_mean = dev_sum / N as f64;
    let truth = devs.iter().map(|d| (d - dev_mean).powi(2)).sum::<f64>() / (N - 1) as f64;
    assert!((truth - 1.0).abs() < 0.01, "reference variance {truth}");

    let naive = (sum_sq - sum * sum / N as f64) / (N - 1) as f64;
    let naive_rel = ((naive - truth) / truth).abs();
    assert!(
        naive_rel > 1.0,
        "naive variance {naive} should be far off {truth}"
    );

    let welford_rel = ((w.variance() - truth) / truth).abs();
    assert!(
        welford_rel < 1e-6,
        "Welford variance {} vs {truth}",
        w.variance()
    );
    assert!(((w.mean() - OFFSET) - dev_mean).abs() < 1e-6);
}
