//! `/gpus/{slug}`: one GPU — the raw strings it was seen with, its per-scene results with
//! spread, its history, frame-time percentiles, failures with their logs, which extreme cases
//! its driver failed, and its image error against cost.

use super::charts::{fmt_sig, pareto_front, quantile, xy_chart, Axis, Mark, Series, XyChart};
use super::layout::{self, day, minute, num, Nav};
use super::params::{Format, Params};
use super::table::{summary_cells, Cell, Table, SUMMARY_COLUMNS};
use super::{Result, WebError};
use crate::db::pages::{self, Gpu, ResultRow, StoredRun, SummaryRow};
use crate::AppState;
use axum::extract::{Path, RawQuery, State};
use axum::response::{IntoResponse, Response};
use glperf_shared::{CheckReport, QualityPoint, QualityReport};
use maud::{html, Markup};
use std::collections::BTreeMap;

/// Scene results read for history and percentiles (newest first): 500 runs of 5 scenes.
const HISTORY_RESULTS: i64 = 2500;
/// Runs listed in the history table.
const HISTORY_ROWS: usize = 50;
/// Failures listed with their logs.
const FAILURES: i64 = 50;

fn epoch(ts: &str) -> Option<f64> {
    chrono::DateTime::parse_from_rfc3339(ts)
        .ok()
        .map(|d| d.timestamp() as f64)
}

fn export(gpu: &Gpu, rows: &[SummaryRow]) -> Table {
    let columns: Vec<&str> = ["gpu", "slug"].into_iter().chain(SUMMARY_COLUMNS).collect();
    let mut t = Table::new(format!("glperf-gpu-{}", gpu.slug), &columns);
    for r in rows {
        let mut row: Vec<Cell> = vec![gpu.name.as_str().into(), gpu.slug.as_str().into()];
        row.extend(summary_cells(r));
        t.rows.push(row);
    }
    t
}

/// Median across runs of each scene's p1 / median / p99 frame time and of its 1% low.
struct Percentiles {
    scene: i64,
    runs: usize,
    p1: Option<f64>,
    median: Option<f64>,
    p99: Option<f64>,
}

fn percentiles(results: &[ResultRow]) -> Vec<Percentiles> {
    let mut by_scene: BTreeMap<i64, Vec<&ResultRow>> = BTreeMap::new();
    for r in results.iter().filter(|r| r.status == "ok") {
        by_scene.entry(r.scene).or_default().push(r);
    }
    let med = |v: Vec<f64>| {
        let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        quantile(&v, 0.5)
    };
    by_scene
        .into_iter()
        .map(|(scene, rs)| Percentiles {
            scene,
            runs: rs.len(),
            p1: med(rs.iter().filter_map(|r| r.p1_ms).collect()),
            median: med(rs.iter().filter_map(|r| r.median_ms).collect()),
            p99: med(rs.iter().filter_map(|r| r.p99_ms).collect()),
        })
        .collect()
}

fn history_chart(gpu: &Gpu, results: &[ResultRow]) -> Markup {
    let mut series: Vec<Series> = (1..=5)
        .map(|n| Series::new(format!("scene {n}"), n.to_string(), Mark::Line))
        .collect();
    for r in results
        .iter()
        .rev()
        .filter(|r| r.status == "ok" && r.fps > 0.0)
    {
        let (Some(t), Some(s)) = (epoch(&r.started_at), usize::try_from(r.scene - 1).ok()) else {
            continue;
        };
        if let Some(s) = series.get_mut(s) {
            s.labels.push(format!(
                "scene {}: {} FPS on {} (run {})",
                r.scene,
                fmt_sig(r.fps),
                minute(&r.started_at),
                r.run_id
            ));
            s.points.push((t, r.fps));
        }
    }
    series.retain(|s| !s.points.is_empty());
    xy_chart(&XyChart {
        id: "chart-history".to_owned(),
        title: format!("{}: FPS of each run over time", gpu.name),
        x: Axis::time("when the run started (UTC)"),
        y: Axis::log("frames per second (log scale)"),
        series,
        caption: Some(
            "One point per run and scene; a step shows a driver or system change.".to_owned(),
        ),
    })
}

pub(super) fn check_section(run: Option<&StoredRun>) -> Markup {
    let Some(stored) = run else {
        return html! {
            p.note {
                "No stability check submitted yet. Run " code { "glperf-agent check" }
                " on this GPU to test the shaders on extreme cases."
            }
        };
    };
    let Some(report): Option<&CheckReport> = stored.run.check.as_ref() else {
        return html! {};
    };
    let failed: Vec<_> = report.cases.iter().filter(|c| !c.passed).collect();
    html! {
        p {
            "From run " a href={ "/runs/" (stored.run.id) } { (stored.run.id) }
            " of " (day(&stored.run.started_at.to_rfc3339())) ": "
            @if report.passed && failed.is_empty() {
                strong.pass { "every case finite and bounded" }
                " (" (report.cases.len()) " cases)."
            } @else {
                strong.fail { (failed.len()) " of " (report.cases.len()) " cases failed" } "."
            }
        }
        @if !failed.is_empty() {
            (cases_table(&failed))
        }
        details {
            summary { "All " (report.cases.len()) " cases" }
            (cases_table(&report.cases.iter().collect::<Vec<_>>()))
        }
    }
}

fn cases_table(cases: &[&glperf_shared::CheckCase]) -> Markup {
    html! {
        div.table-wrap { table.cases {
            thead { tr {
                th { "case" } th.num { "scene" } th.num { "size" } th.num { "non-finite px" }
                th.num { "out-of-range px" } th.num { "max offset (texels)" }
                th.num { "max iterations" } th { "result" } th { "detail" }
            } }
            tbody {
                @for c in cases {
                    tr.failed-row[!c.passed] {
                        td { code { (c.case) } }
                        td.num { (c.scene) }
                        td.num { (c.width) "×" (c.height) }
                        td.num { (c.nonfinite_pixels) }
                        td.num { (c.out_of_range_pixels) }
                        td.num { (fmt_sig(c.max_offset_texels)) }
                        td.num { (c.max_iterations) }
                        td { @if c.passed { "passed" } @else { strong.fail { "failed" } } }
                        td { (c.detail.as_deref().unwrap_or("")) }
                    }
                }
            }
        } }
    }
}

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

pub(super) fn quality_section(gpu: &Gpu, run: Option<&StoredRun>) -> Markup {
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

pub async fn page(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    RawQuery(q): RawQuery,
) -> Result<Response> {
    let params = Params::parse(q.as_deref());
    let gpu = pages::gpu_by_slug(&state.db, &slug)
        .await?
        .ok_or_else(|| WebError::NotFound(format!("No GPU “{slug}” has submitted results.")))?;
    let summary = pages::gpus_summary(&state.db, &[gpu.id]).await?;
    let all_suites = pages::suites(&state.db).await?;
    // Suites this GPU has results in, newest first.
    let suites: Vec<pages::Suite> = all_suites
        .into_iter()
        .filter(|s| summary.iter().any(|r| r.suite_version == s.suite_version))
        .collect();
    let suite = layout::pick_suite(&suites, params.get("suite"));
    let mut rows: Vec<SummaryRow> = summary
        .into_iter()
        .filter(|r| suite.is_some_and(|s| s.suite_version == r.suite_version))
        .collect();
    rows.sort_by_key(|r| r.summary.scene);
    if params.format() != Format::Html {
        return Ok(export(&gpu, &rows).response(params.format()));
    }
    let renderers = pages::renderers_seen(&state.db, gpu.id).await?;
    let results = match suite {
        Some(s) => pages::gpu_results(&state.db, gpu.id, &s.suite_version, HISTORY_RESULTS).await?,
        None => Vec::new(),
    };
    let failures = pages::gpu_failures(&state.db, gpu.id, FAILURES).await?;
    let frames =
        super::images::load_gpu(&state, gpu.id, suite.map(|s| s.suite_version.as_str())).await?;
    let checked = pages::latest_checked_run(&state.db, gpu.id).await?;
    let quality = pages::latest_quality_run(&state.db, gpu.id).await?;

    // History table: newest runs first, one column per scene.
    let mut runs: Vec<(i64, Vec<&ResultRow>)> = Vec::new();
    for r in &results {
        match runs.last_mut() {
            Some((seq, v)) if *seq == r.run_seq => v.push(r),
            _ => runs.push((r.run_seq, vec![r])),
        }
    }
    runs.truncate(HISTORY_ROWS);
    let perc = percentiles(&results);

    let body = html! {
        h1 { (gpu.name) }
        p.lede {
            (gpu.vendor) " · "
            @if gpu.software { span.tag { "software renderer" } } @else { "hardware renderer" }
            " · " (gpu.runs) " runs since " (day(&gpu.first_seen)) " · "
            a href={ "/compare?gpu=" (super::params::encode(&gpu.slug)) } { "compare with other GPUs" }
        }
        h2 { "Renderer strings and drivers seen" }
        div.table-wrap { table.renderers {
            thead { tr {
                th { "GL_RENDERER" } th { "GL_VENDOR" } th { "GL_VERSION" } th { "driver" }
                th.num { "runs" } th { "first" } th { "last" }
            } }
            tbody {
                @for r in &renderers {
                    tr {
                        td { code { (r.gl_renderer) } }
                        td { (r.gl_vendor) }
                        td { code { (r.gl_version) } }
                        td { (r.driver_version.as_deref().unwrap_or("–")) }
                        td.num { (r.runs) }
                        td { (day(&r.first)) }
                        td { (day(&r.last)) }
                    }
                }
            }
        } }
        @if let Some(s) = suite {
            form.filters method="get" action={ "/gpus/" (gpu.slug) } {
                (layout::suite_select(&suites, &s.suite_version))
                button type="submit" { "Apply" }
            }
            h2 { "Results per scene" }
            (layout::export_links(&format!("/gpus/{}", gpu.slug), &params))
            div.table-wrap { table.results {
                thead { tr {
                    th { "scene" } th.num { "runs" } th.num { "median FPS" } th.num { "IQR (FPS)" }
                    th.num { "best FPS" } th.num { "median ms" } th.num { "failed runs" }
                } }
                tbody {
                    @for r in &rows {
                        tr data-scene=(r.summary.scene) {
                            td { a href={ "/scenes/" (r.summary.scene) } { (layout::scene_title(r.summary.scene as u8)) } }
                            td.num { (r.summary.runs) }
                            td.num { strong { (num(r.summary.median_fps)) } }
                            td.num { (num(r.summary.q1_fps)) "–" (num(r.summary.q3_fps)) }
                            td.num {
                                @if let Some(id) = &r.summary.best_run_id { a href={ "/runs/" (id) } { (num(r.summary.best_fps)) } } @else { "–" }
                            }
                            td.num { (num(r.summary.median_frame_ms)) }
                            td.num { @if r.summary.failed_runs > 0 { a.failed href="#failures" { (r.summary.failed_runs) } } @else { "0" } }
                        }
                    }
                }
            } }
            h2 id="frames" { "Frames, drivers grouped by identical images" }
            (super::images::gpu_groups(&frames))
            h2 { "Frame-time percentiles" }
            p.note { "Median across the GPU's runs of each run's percentile; 1% low is 1000 / p99." }
            div.table-wrap { table.percentiles {
                thead { tr {
                    th { "scene" } th.num { "runs" } th.num { "p1 (ms)" } th.num { "median (ms)" }
                    th.num { "p99 (ms)" } th.num { "1% low (FPS)" }
                } }
                tbody {
                    @for p in &perc {
                        tr {
                            td { "scene " (p.scene) }
                            td.num { (p.runs) }
                            td.num { (num(p.p1)) }
                            td.num { (num(p.median)) }
                            td.num { (num(p.p99)) }
                            td.num { (num(p.p99.filter(|v| *v > 0.0).map(|v| 1000.0 / v))) }
                        }
                    }
                }
            } }
            h2 { "History" }
            (history_chart(&gpu, &results))
            div.table-wrap { table.history {
                thead { tr {
                    th { "run" } th { "started" } th { "driver" }
                    @for n in 1..=5 { th.num { "scene " (n) " FPS" } }
                } }
                tbody {
                    @for (_, rs) in &runs {
                        @let first = rs[0];
                        tr {
                            td { a href={ "/runs/" (first.run_id) } { (first.run_id.get(..8).unwrap_or(&first.run_id)) } }
                            td { (minute(&first.started_at)) }
                            td { (first.driver_version.as_deref().unwrap_or("–")) }
                            @for n in 1..=5i64 {
                                td.num {
                                    @match rs.iter().find(|r| r.scene == n) {
                                        Some(r) if r.status == "ok" => { (fmt_sig(r.fps)) }
                                        Some(r) => { span.fail { (r.status.replace('_', " ")) } }
                                        None => { "–" }
                                    }
                                }
                            }
                        }
                    }
                }
            } }
        } @else {
            p.empty { "This GPU has no results yet." }
        }
        h2 id="failures" { "Failures" }
        @if failures.is_empty() {
            p { "Every scene of every run compiled and ran." }
        } @else {
            p.note { "Scenes whose shaders failed to compile or link, or that failed otherwise, with the driver's log." }
            @for f in &failures {
                details.failure {
                    summary {
                        "Scene " (f.scene) ": " strong.fail { (f.status.replace('_', " ")) }
                        " — run " a href={ "/runs/" (f.run_id) } { (f.run_id.get(..8).unwrap_or(&f.run_id)) }
                        ", " (minute(&f.started_at))
                        ", driver " (f.driver_version.as_deref().unwrap_or("unknown"))
                    }
                    pre.log { (f.error.as_deref().unwrap_or("(no log)")) }
                }
            }
        }
        h2 { "Stability on extreme cases" }
        (check_section(checked.as_ref()))
        h2 { "Image error against cost" }
        (quality_section(&gpu, quality.as_ref()))
    };
    Ok(layout::page(&gpu.name, Nav::None, &body).into_response())
}
