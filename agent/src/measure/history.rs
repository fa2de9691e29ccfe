//! Reruns on this machine: the part of the error that no single run can see.
//!
//! A run's interval (see [`super::estimate`]) covers the drift *inside* the run. A shared
//! machine, and a GPU whose clocks depend on its temperature, is also faster or slower minutes
//! or hours later (measured on a 2-core VM: 10–45 % between runs of the same scene, while each
//! run's own interval was ±1–3 %). That spread is exactly what a user meets when comparing two
//! runs, and only reruns show it. So the agent keeps a short local history of its results
//! (per renderer, driver, size, suite and scene) and adds the spread between reruns beyond
//! their own intervals — the between-run variance τ² of a random-effects model — to every
//! interval it reports:
//!
//! - τ² is estimated by DerSimonian–Laird on the log means of the **previous runs only**, each
//!   weighted by its own interval: a run that counted itself would widen its own bar by its own
//!   distance from the others, so an outlying run would look consistent with them;
//! - with few reruns that estimate is itself uncertain, so it is pooled with a prior of
//!   [`PRIOR_BETWEEN_REL`] worth [`PRIOR_RUNS`] runs (what reruns on real machines typically
//!   show); the history replaces the prior as it grows;
//! - the interval is `√(within² + (t·τ)²)`, t with the pooled degrees of freedom.
//!
//! Measuring longer cannot shrink τ, so the stopping rule looks at the run's own interval only
//! (a scene that reached the target stops, and reports the larger error it really has).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::stats::t_975;

/// Between-run spread (relative SD of a run's mean) assumed before any rerun is known. A
/// floor rather than a typical value: back-to-back reruns on the development VM scattered by
/// 3–18 % (docs/measurement-method.md, "The prior's floor"), and the history supplies the rest
/// as it grows; the floor only keeps a first run from claiming its own ±1–3 %.
pub const PRIOR_BETWEEN_REL: f64 = 0.02;
/// How many runs the prior is worth (a first run reports about ±5.6 %: t(4) · 2 %).
pub const PRIOR_RUNS: f64 = 4.0;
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
    /// Relative SD between runs' means (pooled with the prior).
    pub sd_rel: f64,
    /// Degrees of freedom of `sd_rel`.
    pub dof: f64,
}

impl BetweenRuns {
    /// The prior alone (no rerun known).
    pub fn prior() -> Self {
        Self::from_previous(&[])
    }

    /// From previous runs' (mean ms, own relative half-width); the current run is never among
    /// them (see the module documentation). Points that are not a positive mean with a finite
    /// non-negative half-width are left out.
    pub fn from_previous(previous: &[(f64, f64)]) -> Self {
        let points: Vec<(f64, f64)> = previous
            .iter()
            .copied()
            .filter(|&(m, r)| m > 0.0 && m.is_finite() && r.is_finite() && r >= 0.0)
            .collect();
        let used = points.len();
        let tau2 = if used >= 2 {
            dersimonian_laird(&points)
        } else {
            0.0
        };
        let data_dof = used.saturating_sub(1) as f64;
        let pooled =
            (PRIOR_RUNS * PRIOR_BETWEEN_REL.powi(2) + data_dof * tau2) / (PRIOR_RUNS + data_dof);
        BetweenRuns {
            previous: used,
            sd_rel: pooled.sqrt(),
            dof: PRIOR_RUNS + data_dof,
        }
    }

    /// A run's own relative half-width widened by the between-run part.
    pub fn widen(&self, rel: f64) -> f64 {
        let t = t_975(self.dof.floor().max(1.0) as u64);
        (rel * rel + (t * self.sd_rel).powi(2)).sqrt()
    }
}

/// Widens each measured scene's interval (and its `error_vs_time`, so that the curve still says
/// what stopping there would give) by the between-run part from `history`, records it in the
/// scene's `reruns`, and returns the entries this run adds to the history (scenes measured
/// while the machine was busy are left out). `key_of` gives a scene's [`key`].
pub fn apply(
    measurements: &mut [super::SceneMeasurement],
    history: &History,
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
        let b = BetweenRuns::from_previous(&history.previous(&key));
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

/// DerSimonian–Laird estimate of the between-run variance of log means, each run's variance
/// taken from its own 95 % half-width.
fn dersimonian_laird(points: &[(f64, f64)]) -> f64 {
    // A run that claims no error at all would take every weight: floor at 0.1 %.
    let w: Vec<f64> = points
        .iter()
        .map(|&(_, r)| 1.0 / (r.max(0.001) / 1.96).powi(2))
        .collect();
    let y: Vec<f64> = points.iter().map(|&(m, _)| m.ln()).collect();
    let sw: f64 = w.iter().sum();
    let sw2: f64 = w.iter().map(|x| x * x).sum();
    let ybar = w.iter().zip(&y).map(|(w, y)| w * y).sum::<f64>() / sw;
    let q: f64 = w.iter().zip(&y).map(|(w, y)| w * (y - ybar).powi(2)).sum();
    let c = sw - sw2 / sw;
    if c <= 0.0 {
        return 0.0;
    }
    ((q - (points.len() - 1) as f64) / c).max(0.0)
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

    #[test]
    fn without_reruns_the_prior_is_used() {
        let b = BetweenRuns::from_previous(&[]);
        assert_eq!(b.previous, 0);
        assert!((b.sd_rel - PRIOR_BETWEEN_REL).abs() < 1e-12);
        // t(4) · 2 % combined with the run's own 1 %.
        let w = b.widen(0.01);
        assert!((w - (0.01f64.powi(2) + (2.7764 * 0.02f64).powi(2)).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn reruns_that_agree_shrink_the_between_part_below_the_prior() {
        let prev: Vec<(f64, f64)> = (0..19)
            .map(|i| (10.0 * (1.0 + 0.001 * ((i % 3) as f64 - 1.0)), 0.01))
            .collect();
        let b = BetweenRuns::from_previous(&prev);
        assert_eq!(b.previous, 19);
        assert!((b.dof - (PRIOR_RUNS + 18.0)).abs() < 1e-12, "{}", b.dof);
        assert!(b.sd_rel < 0.01, "agreeing reruns: {}", b.sd_rel);
        assert!(b.widen(0.01) < 0.03);
    }

    #[test]
    fn reruns_that_disagree_beyond_their_intervals_widen_it() {
        // Runs that each claim ±1 % but scatter by 10 %.
        let prev: Vec<(f64, f64)> = [9.0, 11.0, 10.0, 12.0, 8.5, 10.5, 9.5, 11.5]
            .iter()
            .map(|&m| (m, 0.01))
            .collect();
        let b = BetweenRuns::from_previous(&prev);
        assert!(b.sd_rel > 0.08 && b.sd_rel < 0.15, "sd {}", b.sd_rel);
        assert!(b.widen(0.01) > 0.15);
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
        let new = apply(&mut ms, &h, key_of, at);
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
        assert!((r.between_sd_rel - PRIOR_BETWEEN_REL).abs() < 1e-12);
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
            apply(&mut ms, &h, key_of, at);
            let spread = ms[0].result.diagnostics.reruns.clone().expect("recorded");
            assert_eq!(spread.previous_runs, 5);
            (spread.between_sd_rel, ms[0].result.rel_ci95)
        };
        let (central, central_rel) = sd_of(1.0);
        let (outlier, outlier_rel) = sd_of(1.3);
        assert_eq!(central, outlier);
        assert_eq!(central_rel, outlier_rel);
        assert!(outlier_rel < 0.1, "{outlier_rel}");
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
