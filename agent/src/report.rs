//! What the user sees: a progress bar per scene while it runs (on a terminal only) and the
//! result table afterwards.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::time::Duration;

use glperf_shared::{CheckReport, Run, SceneResult, SceneStatus};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::measure::{ProgressSink, RunProgress};

/// Lines of a driver's compile log shown under the table (the JSON has all of it).
const LOG_LINES: usize = 6;

/// The result table with the GL strings above it and, for scenes that did not run, the first
/// lines of their error (the driver's log for a compile failure) below it.
///
/// `technique_of` names a scene's technique (from the scene registry).
pub fn table(run: &Run, technique_of: &dyn Fn(u8) -> String) -> String {
    let mut out = String::new();
    write_machine(&mut out, run);
    out.push('\n');
    write_scene_rows(&mut out, run, technique_of);
    let notes = measurement_notes(run);
    if !notes.is_empty() {
        out.push('\n');
        for n in notes {
            let _ = writeln!(out, "{n}");
        }
    }
    if let Some(check) = &run.check {
        write_check(&mut out, check);
    }
    write_errors(&mut out, run);
    out
}

/// The GL strings and the run's settings.
fn write_machine(out: &mut String, run: &Run) {
    let m = &run.machine;
    let _ = writeln!(out, "GL vendor:   {}", m.gl_vendor);
    let _ = writeln!(out, "GL renderer: {}", m.gl_renderer);
    let _ = writeln!(
        out,
        "GL version:  {} (GLSL {})",
        m.gl_version, m.glsl_version
    );
    if let Some(g) = m.gpu.as_ref().filter(|g| !g.is_empty()) {
        let _ = writeln!(out, "GPU:         {}", crate::gpu_facts::describe(g));
    }
    let _ = writeln!(
        out,
        "Size {}x{}, target ±{}%, {}–{} s per scene",
        run.settings.width,
        run.settings.height,
        run.settings.target_rel_error * 100.0,
        run.settings.min_time_s,
        run.settings.max_time_s
    );
}

/// Columns of the scene table.
const HEADER: [&str; 10] = [
    "scene",
    "technique",
    "FPS",
    "median ms",
    "p99 ms",
    "±",
    "frames",
    "seconds",
    "bound",
    "status",
];
/// Text columns left-aligned, numbers right-aligned.
const LEFT: [bool; 10] = [
    true, true, false, false, false, false, false, false, true, true,
];

/// The header, a rule and one row per scene, each column as wide as its widest cell.
fn write_scene_rows(out: &mut String, run: &Run, technique_of: &dyn Fn(u8) -> String) {
    let mut rows: Vec<[String; 10]> = Vec::with_capacity(run.scenes.len());
    for s in &run.scenes {
        rows.push(row(s, &technique_of(s.scene)));
    }
    let mut widths: Vec<usize> = HEADER.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, cell) in widths.iter_mut().zip(r) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let header: Vec<String> = HEADER.iter().map(|h| (*h).to_owned()).collect();
    let _ = writeln!(out, "{}", aligned_line(&header, &widths));
    let total: usize = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
    let _ = writeln!(out, "{}", "-".repeat(total));
    for r in &rows {
        let _ = writeln!(out, "{}", aligned_line(r, &widths));
    }
}

/// One line of the table: cells two spaces apart, padded to `widths` as [`LEFT`] says (no
/// trailing spaces after a left-aligned last cell).
fn aligned_line(cells: &[String], widths: &[usize]) -> String {
    let mut l = String::new();
    for (i, cell) in cells.iter().enumerate() {
        if i > 0 {
            l.push_str("  ");
        }
        let pad = widths[i] - cell.chars().count();
        if LEFT[i] {
            l.push_str(cell);
            if i + 1 < cells.len() {
                l.push_str(&" ".repeat(pad));
            }
        } else {
            l.push_str(&" ".repeat(pad));
            l.push_str(cell);
        }
    }
    l
}

/// One line on the stability check: passed, or which cases failed.
fn write_check(out: &mut String, check: &CheckReport) {
    let failed: Vec<String> = check
        .cases
        .iter()
        .filter(|c| !c.passed)
        .map(|c| format!("scene {} {}", c.scene, c.case))
        .collect();
    if failed.is_empty() {
        let _ = writeln!(
            out,
            "\nStability check: passed ({} cases)",
            check.cases.len()
        );
    } else {
        let _ = writeln!(
            out,
            "\nStability check: {} of {} cases failed: {}",
            failed.len(),
            check.cases.len(),
            failed.join(", ")
        );
    }
}

/// The first [`LOG_LINES`] lines of the error of each scene that did not run.
fn write_errors(out: &mut String, run: &Run) {
    for s in run.scenes.iter().filter(|s| s.status != SceneStatus::Ok) {
        let Some(error) = &s.error else { continue };
        let _ = writeln!(out, "\nscene {} {}:", s.scene, s.status.as_str());
        let lines: Vec<&str> = error.lines().collect();
        for l in lines.iter().take(LOG_LINES) {
            let _ = writeln!(out, "    {l}");
        }
        if lines.len() > LOG_LINES {
            let _ = writeln!(
                out,
                "    ... ({} more lines in the run JSON)",
                lines.len() - LOG_LINES
            );
        }
    }
}

fn row(s: &SceneResult, technique: &str) -> [String; 10] {
    let dash = || "–".to_owned();
    let ok = s.status == SceneStatus::Ok;
    let fm = s.frame_ms.filter(|_| ok);
    [
        s.scene.to_string(),
        technique.to_owned(),
        if ok { fmt_num(s.fps) } else { dash() },
        fm.map_or_else(dash, |f| fmt_num(f.median)),
        fm.map_or_else(dash, |f| fmt_num(f.p99)),
        if ok {
            format!("±{:.2}%", s.rel_ci95 * 100.0)
        } else {
            dash()
        },
        if ok { s.frames.to_string() } else { dash() },
        if ok {
            format!("{:.1}", s.measured_s)
        } else {
            dash()
        },
        s.diagnostics
            .bound
            .filter(|_| ok)
            .map_or_else(dash, |b| b.as_str().to_owned()),
        s.status.as_str().to_owned(),
    ]
}

/// About four significant digits without exponent: 2843, 284.3, 28.43, 2.843, 0.2843.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    let a = x.abs();
    let decimals = if a >= 1000.0 {
        0
    } else if a >= 100.0 {
        1
    } else if a >= 10.0 {
        2
    } else if a >= 1.0 {
        3
    } else {
        4
    };
    format!("{x:.decimals$}")
}

/// Progress display of a run: one bar over the run's time budget (it shrinks as scenes reach
/// their target) and, per scene, its current ± error, a tick once done. Hidden when stderr is
/// not a terminal or with `--quiet`. Updated between stretches, drawn on indicatif's ticker.
pub struct RunProgressBar {
    bar: ProgressBar,
}

impl RunProgressBar {
    pub fn start(quiet: bool) -> Self {
        let visible = !quiet && std::io::stderr().is_terminal();
        let bar = if visible {
            ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        let style = ProgressStyle::with_template("measuring [{bar:30}] {elapsed:>4}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        bar.set_style(style);
        bar.set_message("warm-up");
        if visible {
            bar.enable_steady_tick(Duration::from_millis(200));
        }
        Self { bar }
    }

    /// Clears the bar (the table follows).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The bar's message: round and each scene's current error.
pub fn progress_message(p: &RunProgress) -> String {
    let mut msg = format!("round {}", p.round);
    for s in &p.scenes {
        let err = if s.rel_ci95.is_finite() {
            format!("±{:.1}%", s.rel_ci95 * 100.0)
        } else {
            "±…".to_owned()
        };
        let _ = write!(
            msg,
            "  {}:{}{}",
            s.scene,
            err,
            if s.done { "✓" } else { "" }
        );
    }
    msg
}

impl ProgressSink for RunProgressBar {
    fn update(&self, p: &RunProgress) {
        let frac = (p.measured_s / p.budget_s.max(1e-9)).clamp(0.0, 1.0);
        self.bar.set_position((frac * 1000.0) as u64);
        self.bar.set_message(progress_message(p));
    }
}

/// Lines under the table about how each scene was measured: a busy machine, drift across the
/// run, a clock that was dropped or a CPU-bound scene.
pub fn measurement_notes(run: &Run) -> Vec<String> {
    let mut notes = Vec::new();
    let ok = || run.scenes.iter().filter(|s| s.status == SceneStatus::Ok);
    let busy: Vec<&SceneResult> = ok().filter(|s| s.diagnostics.busy()).collect();
    if !busy.is_empty() {
        let most = |f: fn(&glperf_shared::LoadInfo) -> Option<f64>| {
            busy.iter()
                .filter_map(|s| s.diagnostics.load.as_ref().and_then(f))
                .fold(0.0f64, f64::max)
        };
        let ids: Vec<String> = busy.iter().map(|s| s.scene.to_string()).collect();
        notes.push(format!(
            "warning: the machine was busy while scene{} {} {} measured (other processes used \
             up to {:.0}% of the CPUs, the hypervisor stole up to {:.0}%): the errors include \
             that noise, and a rerun on a quiet machine may well be faster",
            if ids.len() == 1 { "" } else { "s" },
            ids.join(", "),
            if ids.len() == 1 { "was" } else { "were" },
            most(|l| l.other_busy_frac) * 100.0,
            most(|l| l.steal_frac) * 100.0
        ));
    }
    let reruns: Vec<&glperf_shared::RerunSpread> =
        ok().filter_map(|s| s.diagnostics.reruns.as_ref()).collect();
    if !reruns.is_empty() {
        let lo = |f: fn(&glperf_shared::RerunSpread) -> f64| {
            reruns.iter().map(|r| f(r)).fold(f64::INFINITY, f64::min) * 100.0
        };
        let hi = |f: fn(&glperf_shared::RerunSpread) -> f64| {
            reruns.iter().map(|r| f(r)).fold(0.0f64, f64::max) * 100.0
        };
        let previous = reruns.iter().map(|r| r.previous_runs).min().unwrap_or(0);
        let spread = if (previous as usize) < crate::measure::history::MIN_PREVIOUS {
            format!(
                "an assumed {:.0}% SD between reruns (some of these scenes were not run here \
                 twice before; later runs measure it)",
                hi(|r| r.between_sd_rel)
            )
        } else {
            format!(
                "the spread between reruns on this machine, SD {:.1}-{:.1}% from {previous}+ \
                 earlier runs",
                lo(|r| r.between_sd_rel),
                hi(|r| r.between_sd_rel)
            )
        };
        notes.push(format!(
            "the ± include {spread}; this run alone: ±{:.1}-{:.1}%",
            lo(|r| r.within_rel_ci95),
            hi(|r| r.within_rel_ci95)
        ));
    }
    for s in ok() {
        let d = &s.diagnostics;
        if d.stationary == Some(false) {
            notes.push(format!(
                "scene {}: frame times drifted by {:+.1}% across the run; the ± includes it",
                s.scene,
                d.drift_rel.unwrap_or(0.0) * 100.0
            ));
        }
        if let Some(note) = d.clocks.as_ref().and_then(|c| c.note.as_ref()) {
            notes.push(format!("scene {}: {note}", s.scene));
        }
    }
    notes
}

#[cfg(test)]
mod tests {
    use super::*;
    use glperf_shared::{FrameStats, ImageInfo, TimingSource};

    fn scene(n: u8, status: SceneStatus) -> SceneResult {
        let ok = status == SceneStatus::Ok;
        SceneResult {
            scene: n,
            status,
            error: (!ok).then(|| "0:12(3): error: `foo' undeclared\nline two".to_owned()),
            frames: if ok { 1234 } else { 0 },
            measured_s: if ok { 2.04 } else { 0.0 },
            fps: if ok { 604.9 } else { 0.0 },
            timing_source: TimingSource::CpuFinish,
            frame_ms: ok.then_some(FrameStats {
                mean: 1.653,
                median: 1.6,
                p1: 1.5,
                p99: 2.25,
                min: 1.4,
                max: 3.0,
                stddev: 0.1,
            }),
            ci95_ms: 0.01,
            rel_ci95: if ok { 0.0061 } else { 0.0 },
            effective_samples: 100.0,
            fps_1pct_low: 444.4,
            compile_ms: 12.0,
            error_vs_time: vec![],
            image: ok.then(|| ImageInfo {
                sha256: "00".into(),
                nonfinite_pixels: 0,
            }),
            diagnostics: Default::default(),
        }
    }

    #[test]
    fn table_has_gl_strings_rows_and_failure_logs() {
        let mut run = glperf_shared::fixture::RunBuilder::new()
            .gpu(
                "Mesa",
                "llvmpipe (LLVM 19.1.1, 256 bits)",
                "4.5 (Core Profile) Mesa 24.2.8",
            )
            .build();
        run.scenes = vec![
            scene(1, SceneStatus::Ok),
            scene(2, SceneStatus::CompileFailed),
        ];
        let t = table(&run, &|n| format!("tech{n}"));
        assert!(
            t.contains("GL renderer: llvmpipe (LLVM 19.1.1, 256 bits)"),
            "{t}"
        );
        assert!(
            t.contains("GL version:  4.5 (Core Profile) Mesa 24.2.8"),
            "{t}"
        );
        let row1 = t
            .lines()
            .find(|l| l.starts_with("1 "))
            .expect("row of scene 1");
        for cell in [
            "tech1", "604.9", "1.600", "2.250", "±0.61%", "1234", "2.0", "ok",
        ] {
            assert!(row1.contains(cell), "{cell} missing in {row1:?}");
        }
        let row2 = t
            .lines()
            .find(|l| l.starts_with("2 "))
            .expect("row of scene 2");
        assert!(row2.ends_with("compile_failed"), "{row2:?}");
        assert!(t.contains("scene 2 compile_failed:\n    0:12(3): error: `foo' undeclared"));
    }

    #[test]
    fn busy_drifting_and_dropped_clock_scenes_are_explained_under_the_table() {
        let mut run = glperf_shared::fixture::RunBuilder::new().build();
        let mut a = scene(1, SceneStatus::Ok);
        a.diagnostics.load = Some(glperf_shared::LoadInfo {
            steal_frac: Some(0.01),
            other_busy_frac: Some(0.6),
            loadavg_1m: Some(3.0),
            cpu_mhz_min: None,
            cpu_mhz_max: None,
            busy: true,
        });
        a.diagnostics.stationary = Some(false);
        a.diagnostics.drift_rel = Some(0.081);
        let mut b = scene(2, SceneStatus::Ok);
        b.diagnostics.clocks = Some(glperf_shared::ClockTotals {
            wall_s: 1.0,
            gpu_s: Some(0.6),
            submit_s: 0.01,
            note: Some("GPU timer dropped: ratio 0.60".into()),
        });
        b.diagnostics.reruns = Some(glperf_shared::RerunSpread {
            previous_runs: 7,
            between_sd_rel: 0.018,
            within_rel_ci95: 0.006,
        });
        run.scenes = vec![a, b];
        let t = table(&run, &|n| format!("tech{n}"));
        assert!(
            t.contains("SD 1.8-1.8% from 7+ earlier runs; this run alone: ±0.6-0.6%"),
            "{t}"
        );
        assert!(t.contains("busy while scene 1 was measured"), "{t}");
        assert!(t.contains("up to 60% of the CPUs"), "{t}");
        assert!(t.contains("scene 1: frame times drifted by +8.1%"), "{t}");
        assert!(t.contains("scene 2: GPU timer dropped: ratio 0.60"), "{t}");
        run.scenes.truncate(0);
        assert!(!table(&run, &|n| format!("tech{n}")).contains("warning"));
    }

    #[test]
    fn numbers_keep_about_four_digits() {
        assert_eq!(fmt_num(2843.4), "2843");
        assert_eq!(fmt_num(284.34), "284.3");
        assert_eq!(fmt_num(28.434), "28.43");
        assert_eq!(fmt_num(2.8434), "2.843");
        assert_eq!(fmt_num(0.28434), "0.2843");
    }
}
