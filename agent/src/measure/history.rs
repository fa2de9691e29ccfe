//! Reruns on this machine: the part of the error that no single run can see.
//!
//! A run's interval (see [`super::estimate`]) covers the drift *inside* the run. A shared
//! machine, and a GPU whose clocks depend on its temperature, is also faster or slower minutes
//! or hours later (measured on a 2-core VM with llvmpipe: 2.8–18 % between back-to-back runs of
//! the same scene, while each run's own interval was ±1–5 %). That spread is exactly what a
//! user meets when comparing two runs, and only reruns show it. So the agent keeps a short local
//! history of its results (per renderer, driver, size, suite and scene) and adds the spread
//! between reruns to every interval it reports:
//!
//! - the spread is the **sample SD of the log means of the previous runs only** — a run that
//!   counted itself would widen its own bar by its own distance from the others — measured
//!   directly, not as the excess over each run's own interval;
//! - a few reruns that happen to agree say little (six back-to-back runs agreed to 0.7 % at
//!   700×700, the next twenty scattered by 4–7 %), so that SD is combined with a **prior** as
//!   a conjugate (scaled-inverse-χ²) estimate, `s² = (ν₀·s₀² + (n − 1)·s²ₙ) / (ν₀ + n − 1)`:
//!   the prior counts as ν₀ = 3 runs' worth of evidence and yields to a long history, with no
//!   hard floor. Its `s₀` depends on what the agent sees (GL_RENDERER): a software rasterizer
//!   shares the CPUs with everything else on the machine (6 %, the median spread measured
//!   here), a hardware GPU is steadier (2 %; see [`Prior`]);
//! - the half-width is that of a prediction for one more run, `1.96 · √(1 + 1/n)` times the
//!   posterior's 75 % quantile of the SD, `s · √(ν / χ²(0.25; ν))` with ν = ν₀ + n − 1 (the
//!   estimate's own uncertainty as a margin; see [`margin`]). The previous means already
//!   scatter by their own within-run error, so the current run's own interval adds only what it
//!   exceeds their median own interval by (in quadrature);
//! - before two reruns are known the prior alone is used: `√(own² + (m(ν₀) · s₀)²)`,
//!   `m(ν) = 1.96 · √(ν / χ²(0.25; ν))`.
//!
//! Measuring longer cannot shrink that spread, so the stopping rule looks at the run's own
//! interval only. The derivation and the figures are in docs/measurement-method.md.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// What the agent assumes about the spread between reruns (relative SD of a run's mean) before
/// its history says more, and how much that assumption weighs against the history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// The assumed relative SD between runs' means, `s₀`.
    pub sd_rel: f64,
    /// The runs' worth of evidence it counts as, ν₀ (its degrees of freedom).
    pub dof: u64,
}

/// A software rasterizer (llvmpipe and the like) renders on the CPUs that every other process
/// of the machine shares, so its speed follows the machine's load. `s₀` = 6 %: the twelve
/// spreads between back-to-back held-out runs measured on the development VM (2026-12-18,
/// llvmpipe, 22 runs each, 2.8–18.3 %) have a median of 6.3 %; a scaled-inverse-χ² fitted to
/// them by maximum likelihood has ν₀ ≈ 2.2 (s₀ = 5.2 % at ν₀ = 3). ν₀ = 3: the prior's
/// 5–95 % range of the SD is then 3.7–17.5 %, where nine of the twelve lie.
pub const SOFTWARE_PRIOR: Prior = Prior {
    sd_rel: 0.06,
    dof: 3,
};

/// A hardware GPU draws on its own chip and clocks; the CPU only submits. 2 % is the value the
/// agent assumed for every renderer before; no hardware GPU was measured for it here, which is
/// why it weighs as little as the software prior and a history of a few reruns overrides it.
pub const HARDWARE_PRIOR: Prior = Prior {
    sd_rel: 0.02,
    dof: 3,
};

/// GL_RENDERER substrings (lower case) of the software rasterizers: Mesa's llvmpipe, softpipe
/// and swrast, lavapipe (through Zink), SwiftShader, and the Windows software renderers.
const SOFTWARE_RENDERERS: [&str; 7] = [
    "llvmpipe",
    "softpipe",
    "swrast",
    "lavapipe",
    "swiftshader",
    "basic render",
    "gdi generic",
];

/// True when `renderer` (GL_RENDERER) names a software rasterizer.
pub fn is_software_renderer(renderer: &str) -> bool {
    let r = renderer.to_ascii_lowercase();
    SOFTWARE_RENDERERS.iter().any(|s| r.contains(s))
}

impl Prior {
    /// The prior for a GL_RENDERER string: [`SOFTWARE_PRIOR`] for a software rasterizer,
    /// [`HARDWARE_PRIOR`] otherwise.
    pub fn for_renderer(renderer: &str) -> Self {
        if is_software_renderer(renderer) {
            SOFTWARE_PRIOR
        } else {
            HARDWARE_PRIOR
        }
    }
}

/// Fewest previous runs from which the spread is estimated (one run has no spread).
pub const MIN_PREVIOUS: usize = 2;
/// Most previous runs of one scene used (the newest): a machine changes over months.
pub const MAX_PREVIOUS: usize = 20;
/// The history file is rewritten with its newest lines once it holds more than this.
const MAX_LINES: usize = 4000;

/// One scene's result in the history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// What must match for two results to be reruns of each other: see [`key`].
    pub key: String,
    /// Mean frame time, ms.
    pub mean_ms: f64,
    /// The run's own relative 95 % half-width (before the between-run part).
    pub rel: f64,
    pub at: chrono::DateTime<chrono::Utc>,
}

/// The key of a scene's results: renderer, driver, size, suite and scene.
pub fn key(
    renderer: &str,
    version: &str,
    width: u32,
    height: u32,
    suite: &str,
    scene: u8,
) -> String {
    format!("{renderer}|{version}|{width}x{height}|{suite}|{scene}")
}

/// The between-run part of a scene's interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BetweenRuns {
    /// Previous runs it rests on.
    pub previous: usize,
    /// Relative SD between runs' means used: the prior's, or the prior combined with the
    /// previous runs' spread.
    pub sd_rel: f64,
    /// Degrees of freedom of `sd_rel`: ν₀, plus n − 1 with n ≥ 2 previous runs.
    pub dof: u64,
    /// The half-width's multiple of `sd_rel`: `m(ν₀)` for the prior alone,
    /// `m(ν₀ + n − 1) · √(1 + 1/n)` with n previous runs, `m(ν) = 1.96 · √(ν / χ²(0.25; ν))`
    /// (see [`margin`]).
    pub factor: f64,
    /// Median own relative half-width of the previous runs: the within-run error their spread
    /// already holds (0 for the prior).
    pub typical_within: f64,
}

impl BetweenRuns {
    /// The prior alone (no rerun known).
    pub fn prior(prior: Prior) -> Self {
        BetweenRuns {
            previous: 0,
            sd_rel: prior.sd_rel,
            dof: prior.dof,
            factor: margin(prior.dof),
            typical_within: 0.0,
        }
    }

    /// From previous runs' (mean ms, own relative half-width) and the prior; the current run is
    /// never among them (see the module documentation). Points that are not a positive mean with
    /// a finite non-negative half-width are left out.
    pub fn from_previous(previous: &[(f64, f64)], prior: Prior) -> Self {
        let points: Vec<(f64, f64)> = previous
            .iter()
            .copied()
            .filter(|&(m, r)| m > 0.0 && m.is_finite() && r.is_finite() && r >= 0.0)
            .collect();
        let n = points.len();
        if n < MIN_PREVIOUS {
            return BetweenRuns {
                previous: n,
                ..Self::prior(prior)
            };
        }
        let logs: Vec<f64> = points.iter().map(|&(m, _)| m.ln()).collect();
        let mut own: Vec<f64> = points.iter().map(|&(_, r)| r).collect();
        own.sort_by(f64::total_cmp);
        let data_dof = (n - 1) as u64;
        let dof = prior.dof + data_dof;
        let pooled = (prior.dof as f64 * prior.sd_rel.powi(2)
            + data_dof as f64 * sample_sd(&logs).powi(2))
            / dof as f64;
        BetweenRuns {
            previous: n,
            sd_rel: pooled.sqrt(),
            dof,
            factor: margin(dof) * (1.0 + 1.0 / n as f64).sqrt(),
            typical_within: super::stats::quantile_sorted(&own, 0.5),
        }
    }

    /// A run's own relative half-width widened by the between-run part.
    pub fn widen(&self, rel: f64) -> f64 {
        let excess = (rel * rel - self.typical_within * self.typical_within).max(0.0);
        ((self.factor * self.sd_rel).powi(2) + excess).sqrt()
    }
}

/// The two-sided 95 % quantile of the normal distribution.
const Z_975: f64 = 1.959_963_984_540_054;

/// The multiple of the scale `s` of a scaled-inverse-χ² posterior with `dof` degrees of
/// freedom that makes a 95 % half-width for one run: 1.96 times the posterior's 75 % quantile
/// of the SD, `s · √(dof / χ²(0.25; dof))` (a σ the evidence puts 75 % probability below; the
/// form of a tolerance interval, as with the sample SD alone before).
fn margin(dof: u64) -> f64 {
    Z_975 * (dof as f64 / chi2_25(dof)).sqrt()
}

/// The 25 % quantile of the χ² distribution with `dof` ≥ 1 degrees of freedom (the lower
/// quantile behind a 75 % upper bound): exact table values to 30, beyond them Wilson–Hilferty
/// (relative error below 4e-4 there).
fn chi2_25(dof: u64) -> f64 {
    const TABLE: [f64; 30] = [
        0.1015, 0.5754, 1.2125, 1.9226, 2.6746, 3.4546, 4.2549, 5.0706, 5.8988, 6.7372, 7.5841,
        8.4384, 9.2991, 10.1653, 11.0365, 11.9122, 12.7919, 13.6753, 14.5620, 15.4518, 16.3444,
        17.2396, 18.1373, 19.0373, 19.9393, 20.8434, 21.7494, 22.6572, 23.5666, 24.4776,
    ];
    const Z_25: f64 = -0.674_489_750_196_081_7;
    match dof {
        0 => f64::NAN,
        1..=30 => TABLE[dof as usize - 1],
        _ => {
            let k = dof as f64;
            let c = 2.0 / (9.0 * k);
            k * (1.0 - c + Z_25 * c.sqrt()).powi(3)
        }
    }
}

/// Sample standard deviation (divisor n − 1) of at least two values.
fn sample_sd(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// Widens each measured scene's interval (and its `error_vs_time`, so that the curve still says
/// what stopping there would give) by the between-run part from `history`, records it in the
/// scene's `reruns`, and returns the entries this run adds to the history (scenes measured
/// while the machine was busy are left out). `key_of` gives a scene's [`key`], `prior` the
/// renderer's [`Prior`] ([`Prior::for_renderer`]).
pub fn apply(
    measurements: &mut [super::SceneMeasurement],
    history: &History,
    prior: Prior,
    key_of: impl Fn(u8) -> String,
    at: chrono::DateTime<chrono::Utc>,
) -> Vec<Entry> {
    let mut new = Vec::new();
    for m in measurements {
        let r = &mut m.result;
        let Some(mean) = r.frame_ms.as_ref().map(|f| f.mean) else {
            continue;
        };
        let own = r.rel_ci95;
        if r.status != glperf_shared::SceneStatus::Ok || !own.is_finite() || mean <= 0.0 {
            continue;
        }
        let key = key_of(r.scene);
        let b = BetweenRuns::from_previous(&history.previous(&key), prior);
        r.rel_ci95 = b.widen(own);
        r.ci95_ms = r.rel_ci95 * mean;
        for p in &mut r.error_vs_time {
            if p.rel_ci95.is_finite() {
                p.rel_ci95 = b.widen(p.rel_ci95);
            }
        }
        r.diagnostics.reruns = Some(glperf_shared::RerunSpread {
            previous_runs: u32::try_from(b.previous).unwrap_or(u32::MAX),
            between_sd_rel: b.sd_rel,
            within_rel_ci95: own,
        });
        // A scene measured while other processes used the machine is flagged busy and kept
        // out of the history: one such run would otherwise widen every later run's bars for
        // as long as it stays among the newest (seen here: one run 80 % slower than the rest
        // gave the next runs ±50 %).
        if !r.diagnostics.busy() {
            new.push(Entry {
                key,
                mean_ms: mean,
                rel: own,
                at,
            });
        }
    }
    new
}

/// The local history: a JSON-lines file, or memory only.
#[derive(Debug, Default)]
pub struct History {
    path: Option<PathBuf>,
    entries: Vec<Entry>,
}

impl History {
    /// `$XDG_DATA_HOME/glperf/history.jsonl`, else `~/.local/share/glperf/history.jsonl`.
    pub fn default_path() -> PathBuf {
        crate::submit::Spool::default_dir().parent().map_or_else(
            || PathBuf::from("glperf-history.jsonl"),
            |d| d.join("history.jsonl"),
        )
    }

    /// A history that lives in memory only (tests, benchmarks).
    pub fn in_memory() -> Self {
        Self::default()
    }

    /// Reads `path` (a missing file is an empty history; lines that do not parse are skipped
    /// with a warning, so a damaged history never stops a run).
    pub fn open(path: &Path) -> Self {
        let mut entries = Vec::new();
        match std::fs::read_to_string(path) {
            Ok(text) => {
                let mut bad = 0usize;
                for line in text.lines().filter(|l| !l.trim().is_empty()) {
                    match serde_json::from_str::<Entry>(line) {
                        Ok(e) => entries.push(e),
                        Err(_) => bad += 1,
                    }
                }
                if bad > 0 {
                    tracing::warn!("{}: skipped {bad} unreadable line(s)", path.display());
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!("cannot read the history {}: {e}", path.display()),
        }
        History {
            path: Some(path.to_owned()),
            entries,
        }
    }

    /// The newest previous results under `key`, oldest first: (mean ms, own relative half-width).
    pub fn previous(&self, key: &str) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = self
            .entries
            .iter()
            .rev()
            .filter(|e| e.key == key)
            .take(MAX_PREVIOUS)
            .map(|e| (e.mean_ms, e.rel))
            .collect();
        v.reverse();
        v
    }

    /// Results held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Adds a run's results and writes them (appended; the file is rewritten with its newest
    /// lines when it grows past its bound). A history that cannot be written costs only the
    /// between-run estimate of later runs, so the error is returned for a warning, not a failure.
    pub fn append(&mut self, new: Vec<Entry>) -> std::io::Result<()> {
        let Some(path) = self.path.clone() else {
            self.entries.extend(new);
            return Ok(());
        };
        let path = path.as_path();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut text = String::new();
        for e in &new {
            text.push_str(&serde_json::to_string(e)?);
            text.push('\n');
        }
        self.entries.extend(new);
        if self.entries.len() > MAX_LINES {
            let keep = self.entries.split_off(self.entries.len() - MAX_LINES / 2);
            self.entries = keep;
            let tmp = path.with_extension("jsonl.tmp");
            let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
            for e in &self.entries {
                writeln!(f, "{}", serde_json::to_string(e)?)?;
            }
            f.into_inner()?.sync_all()?;
            return std::fs::rename(&tmp, path);
        }
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        f.write_all(text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SW: Prior = SOFTWARE_PRIOR;
    const HW: Prior = HARDWARE_PRIOR;

    /// Sample SD of the logs of `means`, computed here without the module's helpers.
    fn log_sd(means: &[f64]) -> f64 {
        let y: Vec<f64> = means.iter().map(|m| m.ln()).collect();
        let n = y.len() as f64;
        let m = y.iter().sum::<f64>() / n;
        (y.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0)).sqrt()
    }

    /// The conjugate estimate written out: (ν₀ s₀² + (n − 1) s²) / (ν₀ + n − 1).
    fn pooled(prior: Prior, means: &[f64]) -> f64 {
        let k = (means.len() - 1) as f64;
        let nu = prior.dof as f64;
        ((nu * prior.sd_rel.powi(2) + k * log_sd(means).powi(2)) / (nu + k)).sqrt()
    }

    #[test]
    fn without_reruns_the_prior_is_used() {
        for prior in [SW, HW] {
            let b = BetweenRuns::from_previous(&[], prior);
            assert_eq!((b.previous, b.dof), (0, 3));
            assert!((b.sd_rel - prior.sd_rel).abs() < 1e-12);
            // m(3) = 1.96 · √(3 / 1.2125) times s₀, combined with the run's own 1 %.
            let w = b.widen(0.01);
            let want = (0.01f64.powi(2) + (3.0830 * prior.sd_rel).powi(2)).sqrt();
            assert!((w - want).abs() < 1e-5, "{w} {want}");
        }
        // A first run on llvmpipe claims about ±18.5 %, on a hardware GPU about ±6.2 %.
        assert!((BetweenRuns::prior(SW).widen(0.0) - 0.1850).abs() < 1e-3);
        assert!((BetweenRuns::prior(HW).widen(0.0) - 0.0617).abs() < 1e-3);
    }

    #[test]
    fn the_renderer_chooses_the_prior() {
        for r in [
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "softpipe",
            "Mesa X11 swrast",
            "zink (lavapipe)",
            "Google SwiftShader",
            "D3D12 (Microsoft Basic Render Driver)",
            "GDI Generic",
        ] {
            assert_eq!(Prior::for_renderer(r), SW, "{r}");
        }
        for r in [
            "NVIDIA GeForce RTX 3080/PCIe/SSE2",
            // radeonsi names its LLVM too: "LLVM" alone does not mean software.
            "AMD Radeon RX 6800 XT (navi21, LLVM 15.0.6, DRM 3.49, 6.1.0)",
            "Mesa Intel(R) UHD Graphics 620 (KBL GT2)",
            "NVIDIA H100 80GB HBM3/PCIe/SSE2",
        ] {
            assert_eq!(Prior::for_renderer(r), HW, "{r}");
        }
        const { assert!(SW.sd_rel > HW.sd_rel) };
    }

    #[test]
    fn a_long_history_of_agreeing_reruns_overrides_the_prior() {
        // Twenty runs of a steady GPU agreeing to 0.5 %: no floor keeps the bars at the prior's
        // width; the prior's three runs' worth only lifts the SD a little above 0.5 %.
        let means: Vec<f64> = (0..20)
            .map(|i| 10.0 * (1.0 + 0.005 * ((i % 5) as f64 - 2.0) / 1.58))
            .collect();
        let prev: Vec<(f64, f64)> = means.iter().map(|&m| (m, 0.004)).collect();
        let b = BetweenRuns::from_previous(&prev, HW);
        assert_eq!((b.previous, b.dof), (20, 22));
        assert!((b.sd_rel - pooled(HW, &means)).abs() < 1e-12, "{b:?}");
        assert!(b.sd_rel < 0.01, "{b:?}");
        let m22 = 1.959_964 * (22.0f64 / 17.2396).sqrt();
        assert!((b.factor - m22 * (1.0f64 + 1.0 / 20.0).sqrt()).abs() < 1e-5);
        // ±2.0 %, against ±4.0 % with the old 2 % floor (1.96 · √(21/20) · 2 %).
        assert!(b.widen(0.004) < 0.025, "{}", b.widen(0.004));
        assert!(
            floor_estimate(&prev, 0.004) > 0.039,
            "the old floor held it at ±4 %"
        );
        // The same history on a software rasterizer is also mostly its own evidence.
        let c = BetweenRuns::from_previous(&prev, SW);
        assert!(c.sd_rel < 0.025 && c.sd_rel > b.sd_rel, "{c:?}");
    }

    #[test]
    fn a_few_agreeing_reruns_do_not_narrow_a_software_rasterizers_bars() {
        // Six back-to-back runs agreeing to 0.7 % (700×700 on llvmpipe, 2026-12-18): the prior
        // still counts as three runs at 6 %.
        let means = [9.80, 9.85, 9.96, 9.90, 9.82, 9.88];
        let prev: Vec<(f64, f64)> = means.iter().map(|&m| (m, 0.035)).collect();
        let b = BetweenRuns::from_previous(&prev, SW);
        assert_eq!(b.dof, 8);
        assert!((b.sd_rel - pooled(SW, &means)).abs() < 1e-12);
        assert!(b.sd_rel > 0.035, "{b:?}");
        let m8 = 1.959_964 * (8.0f64 / 5.0706).sqrt();
        assert!((b.factor - m8 * (7.0f64 / 6.0).sqrt()).abs() < 1e-5);
        assert!(b.widen(0.035) > 0.09, "{}", b.widen(0.035));
    }

    #[test]
    fn reruns_that_disagree_beyond_their_intervals_widen_it() {
        // Runs that each claim ±1 % but scatter by 10 %: the spread is measured directly, not
        // as the part beyond their intervals, and outweighs the prior.
        let means = [9.0, 11.0, 10.0, 12.0, 8.5, 10.5, 9.5, 11.5];
        let prev: Vec<(f64, f64)> = means.iter().map(|&m| (m, 0.01)).collect();
        let b = BetweenRuns::from_previous(&prev, SW);
        assert!((b.sd_rel - pooled(SW, &means)).abs() < 1e-12, "{b:?}");
        assert!(b.sd_rel > 0.10, "{}", b.sd_rel);
        assert!(b.widen(0.01) > 0.22, "{}", b.widen(0.01));
    }

    #[test]
    fn more_reruns_are_trusted_more() {
        let means = [10.0, 10.5, 9.5, 10.2, 9.8, 10.6];
        let prev: Vec<(f64, f64)> = means.iter().map(|&m| (m, 0.01)).collect();
        let b = BetweenRuns::from_previous(&prev, HW);
        assert!((b.sd_rel - pooled(HW, &means)).abs() < 1e-12);
        // Twenty reruns with about the same sample SD: more degrees of freedom, a smaller t.
        let twenty: Vec<(f64, f64)> = (0..20).map(|i| (means[i % 6], 0.01)).collect();
        let c = BetweenRuns::from_previous(&twenty, HW);
        assert!(
            c.factor < b.factor && c.widen(0.01) < b.widen(0.01),
            "{c:?} {b:?}"
        );
        // Two previous runs are enough for an estimate (one degree of freedom from them), one
        // has no spread: the prior.
        let two = BetweenRuns::from_previous(&prev[..2], HW);
        assert_eq!((two.previous, two.dof), (2, 4));
        assert!(
            (two.sd_rel - pooled(HW, &means[..2])).abs() < 1e-12,
            "{two:?}"
        );
        let m4 = 1.959_964 * (4.0f64 / 1.9226).sqrt();
        assert!((two.factor - m4 * 1.5f64.sqrt()).abs() < 1e-5);
        let one = BetweenRuns::from_previous(&prev[..1], HW);
        assert_eq!(one.previous, 1);
        assert_eq!((one.sd_rel, one.dof), (HW.sd_rel, 3));
        assert!((one.factor - 3.0830).abs() < 1e-4, "{one:?}");
        // Points that are no mean are left out.
        let bad = BetweenRuns::from_previous(&[(f64::NAN, 0.01), (-1.0, 0.01), (5.0, -0.1)], HW);
        assert_eq!(bad.previous, 0);
    }

    #[test]
    fn a_run_noisier_than_its_history_adds_only_its_excess() {
        // The previous means already scatter by their own within-run error (median ±2 %): a
        // run whose own interval is ±5 % adds √(5² − 2²) %, one at ±1 % adds nothing.
        let prev: Vec<(f64, f64)> = [(10.0, 0.01), (10.4, 0.02), (9.7, 0.03), (10.1, 0.02)]
            .into_iter()
            .collect();
        let b = BetweenRuns::from_previous(&prev, SW);
        assert!((b.typical_within - 0.02).abs() < 1e-12);
        let base = b.factor * b.sd_rel;
        assert!((b.widen(0.01) - base).abs() < 1e-12);
        assert!((b.widen(0.02) - base).abs() < 1e-12);
        let want = (base * base + 0.05f64.powi(2) - 0.02f64.powi(2)).sqrt();
        assert!(
            (b.widen(0.05) - want).abs() < 1e-12,
            "{} {want}",
            b.widen(0.05)
        );
    }

    #[test]
    fn chi_square_quantiles_match_published_values() {
        for (dof, want) in [(1, 0.1015), (5, 2.6746), (10, 6.7372), (30, 24.4776)] {
            assert!((chi2_25(dof) - want).abs() < 1e-9, "dof {dof}");
        }
        // Wilson–Hilferty beyond the table: χ²(0.25; 40) = 33.660, χ²(0.25; 100) = 90.133.
        for (dof, want) in [(31, 25.3904), (40, 33.660), (100, 90.133)] {
            assert!(
                (chi2_25(dof) / want - 1.0).abs() < 4e-4,
                "dof {dof}: {}",
                chi2_25(dof)
            );
        }
        assert!(chi2_25(0).is_nan());
    }

    /// The estimator before the conjugate prior, for comparison: the 75 % upper confidence
    /// bound of the previous runs' SD, never below a 2 % floor, times 1.96 · √(1 + 1/n).
    fn floor_estimate(prev: &[(f64, f64)], own: f64) -> f64 {
        let n = prev.len();
        let means: Vec<f64> = prev.iter().map(|p| p.0).collect();
        let dof = (n - 1) as u64;
        let upper = log_sd(&means) * (dof as f64 / chi2_25(dof)).sqrt();
        let mut within: Vec<f64> = prev.iter().map(|p| p.1).collect();
        within.sort_by(f64::total_cmp);
        let typical = crate::measure::stats::quantile_sorted(&within, 0.5);
        let base = 1.959_964 * (1.0 + 1.0 / n as f64).sqrt() * upper.max(0.02);
        (base * base + (own * own - typical * typical).max(0.0)).sqrt()
    }

    /// One simulated run's log mean (relative to the true long-run mean) and own half-width:
    /// the machine's state `level` during the run, a part `fast` that changes from run to run,
    /// a within-run error of 0.5–1.5 % that the run's own interval overstates 1–3× (as the
    /// agent's "largest of three" interval does).
    fn sim_run(rng: &mut rand::rngs::StdRng, level: f64, fast: f64) -> (f64, f64) {
        use rand::Rng;
        use rand_distr::{Distribution, Normal};
        let z = Normal::new(0.0, 1.0).expect("normal");
        let within: f64 = rng.gen_range(0.005..0.015);
        let y = level + fast * z.sample(rng) + within * z.sample(rng);
        (y, 1.96 * within * rng.gen_range(1.0..3.0))
    }

    /// Per simulated history of `n` previous runs: the fraction of 20 later runs whose widened
    /// interval holds the true mean, for the new estimator (with `prior`) and the old one, and
    /// the new one's calibration (typical half-width ÷ 1.96 × the true SD of a later run).
    ///
    /// The machine's speed has a slow part of SD `slow` that back-to-back runs share: the `n`
    /// previous runs all see one draw of it, every later run a new one (the machine minutes or
    /// hours later), and a part of SD `fast` that differs from run to run.
    fn held_out(n: usize, slow: f64, fast: f64, prior: Prior, seed: u64) -> Vec<[f64; 3]> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let z = Normal::new(0.0, 1.0).expect("normal");
        (0..2000)
            .map(|_| {
                let level = slow * z.sample(&mut rng);
                let prev: Vec<(f64, f64)> = (0..n)
                    .map(|_| {
                        let (y, own) = sim_run(&mut rng, level, fast);
                        (10.0 * y.exp(), own)
                    })
                    .collect();
                let b = BetweenRuns::from_previous(&prev, prior);
                let (mut hits, mut old_hits) = (0, 0);
                for _ in 0..20 {
                    let later = slow * z.sample(&mut rng);
                    let (y, own) = sim_run(&mut rng, later, fast);
                    hits += usize::from(y.abs() <= b.widen(own));
                    old_hits += usize::from(y.abs() <= floor_estimate(&prev, own));
                }
                let true_sd = (slow * slow + fast * fast + 0.01f64.powi(2)).sqrt();
                [
                    hits as f64 / 20.0,
                    old_hits as f64 / 20.0,
                    b.widen(b.typical_within) / (1.96 * true_sd),
                ]
            })
            .collect()
    }

    /// (share of histories covering ≥ 85 % of their later runs, mean coverage) of column `k`,
    /// and the median of column 2 (calibration).
    fn score(h: &[[f64; 3]], k: usize) -> (f64, f64, f64) {
        let good = h.iter().filter(|c| c[k] >= 0.85).count() as f64 / h.len() as f64;
        let mean = h.iter().map(|c| c[k]).sum::<f64>() / h.len() as f64;
        let mut cal: Vec<f64> = h.iter().map(|c| c[2]).collect();
        cal.sort_by(f64::total_cmp);
        (
            good,
            mean,
            crate::measure::stats::quantile_sorted(&cal, 0.5),
        )
    }

    #[test]
    fn held_out_reruns_are_covered_where_own_intervals_overstate_the_error() {
        // Every run independent (no slow part), spreads of 5 % and 15 %, and a steady GPU at
        // 1 % with its hardware prior.
        for (n, fast, prior) in [(6, 0.05, SW), (6, 0.15, SW), (12, 0.05, SW), (12, 0.01, HW)] {
            let h = held_out(n, 0.0, fast, prior, 19 + n as u64);
            let (good, mean, cal) = score(&h, 0);
            eprintln!(
                "{n} previous, independent runs at {fast}: {:.1} % of histories cover >= 85 %, \
                 mean coverage {:.1} %, median calibration {cal:.2}",
                good * 100.0,
                mean * 100.0
            );
            assert!(good >= 0.85, "{n} runs, {fast}: {good}");
            assert!(mean >= 0.93, "{n} runs, {fast}: {mean}");
            assert!((0.9..2.0).contains(&cal), "{n}, {fast}: {cal}");
        }
    }

    #[test]
    fn learning_runs_that_share_the_machines_state_do_not_set_narrow_bars() {
        // Back-to-back previous runs share the machine's slow state (SD 5 %) and scatter by
        // only 1 % among themselves; later runs meet the machine in other states. The learned
        // spread is 1 %, the spread a later run meets 5 %. The old estimator (2 % floor, 75 %
        // upper bound) covers far too few of the later runs; the conjugate prior keeps enough.
        let h = held_out(6, 0.05, 0.01, SW, 700);
        let (good, mean, cal) = score(&h, 0);
        let (old_good, old_mean, _) = score(&h, 1);
        eprintln!(
            "shared slow state 5 %, 6 previous runs: new {:.1} % of histories cover >= 85 %, \
             mean {:.1} %, calibration {cal:.2}; old {:.1} %, mean {:.1} %",
            good * 100.0,
            mean * 100.0,
            old_good * 100.0,
            old_mean * 100.0
        );
        assert!(mean >= 0.85, "new mean coverage {mean}");
        assert!((0.7..2.0).contains(&cal), "calibration {cal}");
        assert!(
            old_mean < 0.75,
            "the old estimator should miss here: {old_mean}"
        );
    }

    fn measurement(result: glperf_shared::SceneResult) -> crate::measure::SceneMeasurement {
        crate::measure::SceneMeasurement {
            result,
            warmup_frames: 0,
            warmup_s: 0.0,
            gpu_cpu_ratio: f64::NAN,
            wall_s: 1.0,
            inside_gl_s: 1.0,
            reached_target: true,
            rounds: 8,
            round_totals: Vec::new(),
            within_rel: 0.01,
            frame: None,
        }
    }

    #[test]
    fn apply_widens_each_ok_scene_by_its_own_reruns_and_returns_its_entries() {
        let run = glperf_shared::fixture::RunBuilder::new().build();
        let mut ms: Vec<_> = run.scenes.iter().cloned().map(measurement).collect();
        let last = ms.len() - 1;
        ms[last].result.diagnostics.load = Some(glperf_shared::LoadInfo {
            steal_frac: Some(0.0),
            other_busy_frac: Some(0.9),
            loadavg_1m: None,
            cpu_mhz_min: None,
            cpu_mhz_max: None,
            busy: true,
        });
        let key_of = |scene: u8| key("r", "v", 64, 64, "s", scene);
        let first = ms[0].result.clone();
        let mean = first.frame_ms.as_ref().expect("stats").mean;
        let own = first.rel_ci95;
        let at = chrono::Utc::now();
        let mut h = History::in_memory();
        let scattered: Vec<Entry> = [0.9, 1.1, 1.0, 1.2, 0.85]
            .iter()
            .map(|f| Entry {
                key: key_of(first.scene),
                mean_ms: mean * f,
                rel: own,
                at,
            })
            .collect();
        h.append(scattered).expect("memory");
        let new = apply(&mut ms, &h, SW, key_of, at);
        let ok = run
            .scenes
            .iter()
            .filter(|s| s.status == glperf_shared::SceneStatus::Ok)
            .count();
        // Every ok scene but the busy one.
        assert_eq!(new.len(), ok - 1);
        assert!(
            ms[last].result.diagnostics.reruns.is_some(),
            "a busy scene is still widened"
        );
        assert!(new.iter().all(|e| e.rel.is_finite()));
        let a = &ms[0].result;
        let spread = a.diagnostics.reruns.as_ref().expect("recorded");
        assert_eq!(spread.previous_runs, 5);
        assert_eq!(spread.within_rel_ci95, own);
        assert!(spread.between_sd_rel > 0.06, "{spread:?}");
        assert!(a.rel_ci95 > 0.12, "{}", a.rel_ci95);
        assert!((a.ci95_ms - a.rel_ci95 * mean).abs() < 1e-9);
        for (p, q) in a.error_vs_time.iter().zip(&first.error_vs_time) {
            assert!(p.rel_ci95 > q.rel_ci95);
        }
        // A scene with no reruns gets the prior.
        assert!(
            ok >= 3,
            "the fixture run needs a second ok scene besides the busy one"
        );
        let b = ms
            .iter()
            .skip(1)
            .find(|m| m.result.diagnostics.reruns.is_some())
            .expect("a second ok scene");
        let r = b.result.diagnostics.reruns.as_ref().expect("recorded");
        assert_eq!(r.previous_runs, 0);
        assert!((r.between_sd_rel - SW.sd_rel).abs() < 1e-12);
    }

    #[test]
    fn the_current_run_does_not_widen_its_own_bar() {
        // Five agreeing previous runs; the current run 30 % off them gets the same between-run
        // part as one right at their median (counting itself, it would widen its own bar).
        let run = glperf_shared::fixture::RunBuilder::new().build();
        let first = run
            .scenes
            .iter()
            .find(|s| s.status == glperf_shared::SceneStatus::Ok)
            .expect("an ok scene")
            .clone();
        let mean = first.frame_ms.as_ref().expect("stats").mean;
        let key_of = |scene: u8| key("r", "v", 64, 64, "s", scene);
        let at = chrono::Utc::now();
        let mut h = History::in_memory();
        let agreeing: Vec<Entry> = [0.99, 1.0, 1.01, 1.0, 0.995]
            .iter()
            .map(|f| Entry {
                key: key_of(first.scene),
                mean_ms: mean * f,
                rel: 0.01,
                at,
            })
            .collect();
        h.append(agreeing).expect("memory");
        let sd_of = |factor: f64| {
            let mut r = first.clone();
            let mut fm = r.frame_ms.expect("stats");
            fm.mean = mean * factor;
            r.frame_ms = Some(fm);
            r.rel_ci95 = 0.01;
            let mut ms = vec![measurement(r)];
            apply(&mut ms, &h, SW, key_of, at);
            let spread = ms[0].result.diagnostics.reruns.clone().expect("recorded");
            assert_eq!(spread.previous_runs, 5);
            (spread.between_sd_rel, ms[0].result.rel_ci95)
        };
        let (central, central_rel) = sd_of(1.0);
        let (outlier, outlier_rel) = sd_of(1.3);
        assert_eq!(central, outlier);
        assert_eq!(central_rel, outlier_rel);
        assert!(outlier_rel < 0.12, "{outlier_rel}");
    }

    #[test]
    fn the_history_file_round_trips_and_skips_damaged_lines() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sub").join("history.jsonl");
        let mut h = History::open(&path);
        assert!(h.is_empty());
        let at = chrono::Utc::now();
        let k = key("llvmpipe", "4.5", 64, 64, "s1", 3);
        h.append(vec![Entry {
            key: k.clone(),
            mean_ms: 5.0,
            rel: 0.02,
            at,
        }])
        .expect("append");
        h.append(vec![Entry {
            key: k.clone(),
            mean_ms: 6.0,
            rel: 0.01,
            at,
        }])
        .expect("append");
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .expect("open");
        writeln!(f, "{{not json").expect("write");
        let h = History::open(&path);
        assert_eq!(h.previous(&k), vec![(5.0, 0.02), (6.0, 0.01)]);
        assert!(h
            .previous(&key("llvmpipe", "4.5", 64, 64, "s1", 2))
            .is_empty());
    }

    #[test]
    fn the_file_stays_bounded() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("history.jsonl");
        let mut h = History::open(&path);
        let at = chrono::Utc::now();
        for i in 0..(MAX_LINES + 1) {
            h.append(vec![Entry {
                key: "k".into(),
                mean_ms: i as f64 + 1.0,
                rel: 0.01,
                at,
            }])
            .expect("append");
        }
        let h = History::open(&path);
        assert!(h.len() <= MAX_LINES / 2 + 1, "{} lines", h.len());
        assert_eq!(
            h.previous("k").last(),
            Some(&((MAX_LINES + 1) as f64, 0.01))
        );
    }
}
