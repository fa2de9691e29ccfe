//! The error-against-run-time chart: how each run's relative 95% error fell with the time it
//! measured, log–log, with a 1/√t guide. On the scene page (one line per GPU) and the run page
//! (one line per scene).

use super::format::count;
use crate::db::pages::StoredRun;
use crate::stats::quantile;
use crate::web::charts::{fmt_percent, fmt_sig, xy_chart, Axis, Mark, Series, XyChart};
use glperf_shared::ErrorPoint;
use maud::Markup;

/// The error-against-time chart: relative 95% error against seconds, log–log, one line per run,
/// with a 1/√t guide through the median of `error·√t` over every point.
pub fn error_chart(
    id: &str,
    title: String,
    lines: Vec<(String, String, Vec<ErrorPoint>)>,
) -> Markup {
    let mut series = Vec::new();
    let mut consts = Vec::new();
    let (mut tmin, mut tmax) = (f64::INFINITY, 0.0f64);
    for (name, key, pts) in lines {
        let mut s = Series::new(name, key, Mark::Line);
        for p in pts.iter().filter(|p| p.t_s > 0.0 && p.rel_ci95 > 0.0) {
            s.points.push((p.t_s, p.rel_ci95));
            s.labels.push(format!(
                "{}: {} s, {}, ±{} ",
                s.name,
                fmt_sig(p.t_s),
                count(p.frames, "frame"),
                fmt_percent(p.rel_ci95)
            ));
            consts.push(p.rel_ci95 * p.t_s.sqrt());
            tmin = tmin.min(p.t_s);
            tmax = tmax.max(p.t_s);
        }
        series.push(s);
    }
    consts.sort_by(f64::total_cmp);
    if let Some(c) = quantile(&consts, 0.5) {
        if tmax > tmin {
            let mut g = Series::new("1/√t guide", "guide", Mark::Guide);
            let steps = 16;
            for k in 0..=steps {
                let t = tmin * (tmax / tmin).powf(k as f64 / steps as f64);
                g.points.push((t, c / t.sqrt()));
            }
            series.push(g);
        }
    }
    xy_chart(&XyChart {
        id: id.to_owned(),
        title,
        x: Axis::log("run time (s, log scale)"),
        y: Axis {
            fmt: fmt_percent,
            ..Axis::log("relative 95% error of the mean frame time (log scale)")
        },
        series,
        caption: Some(
            "Each line: the confidence interval's half-width relative to the mean frame time, \
             at the agent's checkpoints, for the GPU's newest run. Dashed: 1/√t, how the error \
             of independent frames would fall; lines flatter than it show correlated frame times."
                .to_owned(),
        ),
    })
}

/// The error-against-time points of scene `n` in a stored run.
pub fn points_of(run: &StoredRun, n: u8) -> Vec<ErrorPoint> {
    run.run
        .scenes
        .iter()
        .find(|s| s.scene == n)
        .map(|s| s.error_vs_time.clone())
        .unwrap_or_default()
}
