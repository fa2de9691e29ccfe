//! What the user sees: a progress bar per scene while it runs (on a terminal only) and the
//! result table afterwards.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::sync::Arc;
use std::time::Duration;

use glperf_shared::{Run, SceneResult, SceneStatus};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::measure::{ProgressSink, ProgressState};

/// Lines of a driver's compile log shown under the table (the JSON has all of it).
const LOG_LINES: usize = 6;

/// The result table with the GL strings above it and, for scenes that did not run, the first
/// lines of their error (the driver's log for a compile failure) below it.
///
/// `technique_of` names a scene's technique (from the scene registry).
pub fn table(run: &Run, technique_of: &dyn Fn(u8) -> String) -> String {
    let m = &run.machine;
    let mut out = String::new();
    let _ = writeln!(out, "GL vendor:   {}", m.gl_vendor);
    let _ = writeln!(out, "GL renderer: {}", m.gl_renderer);
    let _ = writeln!(
        out,
        "GL version:  {} (GLSL {})",
        m.gl_version, m.glsl_version
    );
    let _ = writeln!(
        out,
        "Size {}x{}, target ±{}%, {}–{} s per scene",
        run.settings.width,
        run.settings.height,
        run.settings.target_rel_error * 100.0,
        run.settings.min_time_s,
        run.settings.max_time_s
    );
    out.push('\n');

    let header = [
        "scene",
        "technique",
        "FPS",
        "median ms",
        "p99 ms",
        "±",
        "frames",
        "seconds",
        "status",
    ];
    let mut rows: Vec<[String; 9]> = Vec::with_capacity(run.scenes.len());
    for s in &run.scenes {
        rows.push(row(s, &technique_of(s.scene)));
    }
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, cell) in widths.iter_mut().zip(r) {
            *w = (*w).max(cell.chars().count());
        }
    }
    // Text columns left-aligned, numbers right-aligned.
    let left = [true, true, false, false, false, false, false, false, true];
    let line = |cells: &[String]| {
        let mut l = String::new();
        for (i, cell) in cells.iter().enumerate() {
            if i > 0 {
                l.push_str("  ");
            }
            let pad = widths[i] - cell.chars().count();
            if left[i] {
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
    };
    let header: Vec<String> = header.iter().map(|h| (*h).to_owned()).collect();
    let _ = writeln!(out, "{}", line(&header));
    let total: usize = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
    let _ = writeln!(out, "{}", "-".repeat(total));
    for r in &rows {
        let _ = writeln!(out, "{}", line(r));
    }

    if let Some(check) = &run.check {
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
    out
}

fn row(s: &SceneResult, technique: &str) -> [String; 9] {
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

/// Progress display of one scene: a bar over `max_time`, elapsed time and the current ± error.
/// Hidden when stderr is not a terminal or with `--quiet`. Drawing happens on indicatif's
/// ticker thread; the frame loop only stores atomics (see [`ProgressSink`]).
pub struct SceneProgress {
    bar: ProgressBar,
    state: Arc<ProgressState>,
    max_time_s: f64,
}

impl SceneProgress {
    pub fn start(label: &str, max_time_s: f64, quiet: bool) -> Self {
        let visible = !quiet && std::io::stderr().is_terminal();
        let state = Arc::new(ProgressState::new());
        let bar = if visible {
            ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        let st = Arc::clone(&state);
        let st2 = Arc::clone(&state);
        let st3 = Arc::clone(&state);
        let style = ProgressStyle::with_template(
            "{prefix:<26} [{bar:30}] {secs} s  {err}  {frames} frames",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
        .with_key(
            "secs",
            move |_: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{:5.1}", st.elapsed_s());
            },
        )
        .with_key(
            "err",
            move |_: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let rel = st2.rel_ci95();
                if st2.frames() == 0 {
                    let _ = write!(w, "warm-up");
                } else if rel.is_finite() {
                    let _ = write!(w, "±{:.2}%", rel * 100.0);
                } else {
                    let _ = write!(w, "±  …  ");
                }
            },
        )
        .with_key(
            "frames",
            move |_: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{}", st3.frames());
            },
        );
        bar.set_style(style);
        bar.set_prefix(label.to_owned());
        if visible {
            bar.enable_steady_tick(Duration::from_millis(100));
        }
        Self {
            bar,
            state,
            max_time_s,
        }
    }

    /// Clears the bar (the table follows).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl ProgressSink for SceneProgress {
    fn update(&self, elapsed_s: f64, frames: u64, rel_ci95: f64) {
        self.state.update(elapsed_s, frames, rel_ci95);
        let frac = (elapsed_s / self.max_time_s.max(1e-9)).clamp(0.0, 1.0);
        // The bar's position is the fraction of max_time, in thousandths.
        self.bar.set_position((frac * 1000.0) as u64);
    }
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
    fn numbers_keep_about_four_digits() {
        assert_eq!(fmt_num(2843.4), "2843");
        assert_eq!(fmt_num(284.34), "284.3");
        assert_eq!(fmt_num(28.434), "28.43");
        assert_eq!(fmt_num(2.8434), "2.843");
        assert_eq!(fmt_num(0.28434), "0.2843");
    }
}
