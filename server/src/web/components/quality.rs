//! The image-quality section (`glperf-agent quality`): image error against cost per technique
//! and layer count, with its Pareto front, on the GPU page and the run page.

use crate::db::pages::{Gpu, StoredRun};
use crate::web::charts::{fmt_sig, pareto_front, xy_chart, Axis, Mark, Series, XyChart};
use glperf_shared::{QualityPoint, QualityReport};
use maud::{html, Markup};

fn technique_label(p: &QualityPoint) -> String {
    match p.layers {
        Some(l) => format!("{} {}", p.technique, l),
        None => p.technique.clone(),
    }
}

/// Indices of the points on the front: on the cost intervals where the agent measured them
/// ([`glperf_shared::quality::interval_front`]), else on the bare values (older agents).
fn front_of(points: &[&QualityPoint]) -> Vec<usize> {
    if points.iter().all(|p| p.gpu_ms_ci95.is_some()) {
        let owned: Vec<QualityPoint> = points.iter().map(|p| (*p).clone()).collect();
        glperf_shared::quality::interval_front(&owned)
            .into_iter()
            .enumerate()
            .filter_map(|(i, on)| on.then_some(i))
            .collect()
    } else {
        let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.gpu_ms, p.rmse)).collect();
        pareto_front(&xy)
    }
}

/// Image error against cost for one scene of a quality report: one point per technique and
/// layer count, the Pareto front (nothing both cheaper and better) joined and ringed.
pub fn quality_chart(id: &str, gpu_name: &str, scene: u8, points: &[&QualityPoint]) -> Markup {
    let mut techniques: Vec<&str> = points.iter().map(|p| p.technique.as_str()).collect();
    techniques.sort();
    techniques.dedup();
    let mut series: Vec<Series> = techniques
        .iter()
        .map(|t| Series::new(*t, *t, Mark::Points))
        .collect();
    for p in points {
        if let Some(i) = techniques.iter().position(|t| *t == p.technique) {
            series[i].points.push((p.gpu_ms, p.rmse));
            series[i].x_err.push(p.gpu_ms_ci95.unwrap_or(0.0));
            series[i].labels.push(format!(
                "{}: {} ms{}, RMSE {}, PSNR {} dB, SSIM {}",
                technique_label(p),
                fmt_sig(p.gpu_ms),
                p.gpu_ms_ci95
                    .map_or_else(String::new, |c| format!(" ± {}", fmt_sig(c))),
                fmt_sig(p.rmse),
                fmt_sig(p.psnr_db),
                fmt_sig(p.ssim)
            ));
        }
    }
    let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.gpu_ms, p.rmse)).collect();
    let mut front = Series::new("Pareto front", "pareto", Mark::Front);
    for i in front_of(points) {
        front.points.push(xy[i]);
        front
            .labels
            .push(format!("Pareto front: {}", technique_label(points[i])));
    }
    // The front goes first so that the palette of the techniques is stable.
    let mut all = vec![front];
    all.extend(series);
    xy_chart(&XyChart {
        id: id.to_owned(),
        title: format!("{gpu_name}, scene {scene}: image error against ms per frame"),
        x: Axis {
            zero: true,
            ..Axis::linear("GPU time per frame (ms), lower is cheaper")
        },
        y: Axis::log("image RMSE (log scale), lower is better"),
        series: all,
        caption: Some(
            "One point per technique and layer count, with the 95% interval of its cost as a \
             horizontal bar. Ringed and joined: the Pareto front — no other setting is closer to \
             the reference and cheaper beyond both intervals; points whose costs cannot be told \
             apart stay on it together."
                .to_owned(),
        ),
    })
}

pub fn quality_section(gpu: &Gpu, run: Option<&StoredRun>) -> Markup {
    let Some((stored, report)) = run.and_then(|s| s.run.quality.as_ref().map(|q| (s, q))) else {
        return html! {
            p.note {
                "No quality sweep submitted yet. Run " code { "glperf-agent quality" }
                " on this GPU to measure image error against cost."
            }
        };
    };
    let report: &QualityReport = report;
    let mut scenes: Vec<u8> = report.points.iter().map(|p| p.scene).collect();
    scenes.sort_unstable();
    scenes.dedup();
    html! {
        p {
            "From run " a href={ "/runs/" (stored.run.id) } { (stored.run.id) } ", "
            (report.width) "×" (report.height) ", reference: " (report.reference) "."
        }
        @for s in &scenes {
            @let pts: Vec<&QualityPoint> = report.points.iter().filter(|p| p.scene == *s).collect();
            @let front = front_of(&pts);
            (quality_chart(&format!("chart-quality-{s}"), &gpu.name, *s, &pts))
            details {
                summary { "Scene " (s) ": the numbers" }
                div.table-wrap { table {
                    thead { tr {
                        th { "technique" } th.num { "layers" } th.num { "ms per frame" } th.num { "± ms (95%)" }
                        th.num { "RMSE" } th.num { "PSNR (dB)" } th.num { "SSIM" } th { "Pareto" }
                    } }
                    tbody {
                        @for (i, p) in pts.iter().enumerate() {
                            tr.front-row[front.contains(&i)] {
                                td { (p.technique) }
                                td.num { @if let Some(l) = p.layers { (l) } @else { "–" } }
                                td.num { (fmt_sig(p.gpu_ms)) }
                                td.num { @if let Some(c) = p.gpu_ms_ci95 { (fmt_sig(c)) } @else { "–" } }
                                td.num { (fmt_sig(p.rmse)) }
                                td.num { (fmt_sig(p.psnr_db)) }
                                td.num { (fmt_sig(p.ssim)) }
                                td { @if front.contains(&i) { "on the front" } }
                            }
                        }
                    }
                } }
            }
        }
    }
}
