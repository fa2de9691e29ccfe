//! `/gpus/{slug}`: one GPU — the raw strings it was seen with, its per-scene results with
//! spread, the same per driver version with the changes between versions and the error-bar
//! audits, its history, frame-time percentiles, failures with their logs, which extreme cases
//! its driver failed, and its image error against cost.

use super::charts::{
    bar_chart, fmt_sig, fps_note, xy_chart, Axis, Bar, BarChart, Mark, Series, XyChart,
};
use super::components::audit::audit_badge;
use super::components::bars::{log_scale, scale_switch};
use super::components::changes::changes_table;
use super::components::checks::check_section;
use super::components::facts;
use super::components::format::{count, day, driver, minute, num};
use super::components::quality::quality_section;
use super::components::quantile;
use super::layout::{self, Nav};
use super::params::{encode, Params};
use super::table::{summary_cells, Cell, Table, SUMMARY_COLUMNS};
use super::{answer, Result, WebError};
use crate::db::derived::{self, ChangeRow, DriverSummary};
use crate::db::facts::GpuFactsEntry;
use crate::db::pages::{self, Gpu, RendererSeen, ResultRow, StoredRun, Suite, SummaryRow};
use crate::db::Store;
use crate::images::store::Usage;
use crate::AppState;
use axum::extract::{Path, RawQuery, State};
use axum::response::Response;
use glperf_shared::scenes;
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

fn export(gpu: &Gpu, known: Option<&GpuFactsEntry>, rows: &[SummaryRow]) -> Table {
    let columns: Vec<&str> = ["gpu", "slug"]
        .into_iter()
        .chain(SUMMARY_COLUMNS)
        .chain(facts::EXPORT_COLUMNS)
        .collect();
    let mut t = Table::new(format!("glperf-gpu-{}", gpu.slug), &columns);
    for r in rows {
        let mut row: Vec<Cell> = vec![gpu.name.as_str().into(), gpu.slug.as_str().into()];
        row.extend(summary_cells(r));
        row.extend(facts::export_cells(known));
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
    let mut series: Vec<Series> = scenes::ids()
        .map(|n| Series::new(format!("scene {n}"), n.to_string(), Mark::Line))
        .collect();
    for r in results
        .iter()
        .rev()
        .filter(|r| r.status == "ok" && r.fps > 0.0)
    {
        let (Some(t), Some(s)) = (epoch(&r.started_at), scenes::index(r.scene)) else {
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

/// Everything a GPU page shows.
pub struct GpuData {
    params: Params,
    gpu: Gpu,
    /// What it is (clock, VRAM, ...), from its newest run that said.
    facts: Option<GpuFactsEntry>,
    /// Suites this GPU has results in, newest first, and the one shown.
    suites: Vec<Suite>,
    suite: Option<Suite>,
    /// Ingest's summary cells of the suite shown, by scene.
    rows: Vec<SummaryRow>,
    /// Per driver version × scene of the suite shown, oldest release first.
    drivers: Vec<DriverSummary>,
    /// Significant changes between driver versions, newest first (every suite).
    changes: Vec<ChangeRow>,
    renderers: Vec<RendererSeen>,
    results: Vec<ResultRow>,
    failures: Vec<ResultRow>,
    checked: Option<StoredRun>,
    quality: Option<StoredRun>,
    /// The frames it drew in the suite shown, per scene and driver.
    frames: Vec<Usage>,
}

/// The only queries of a GPU page: the GPU, its summaries, its runs' results (per driver,
/// history), its newest checked and quality runs, and the frames it drew.
pub async fn load(db: &Store, slug: &str, params: Params) -> Result<GpuData> {
    let gpu = pages::gpu_by_slug(db, slug)
        .await?
        .ok_or_else(|| WebError::NotFound(format!("No GPU “{slug}” has submitted results.")))?;
    let summary = pages::gpus_summary(db, &[gpu.id]).await?;
    let suites: Vec<Suite> = pages::suites(db)
        .await?
        .into_iter()
        .filter(|s| summary.iter().any(|r| r.suite_version == s.suite_version))
        .collect();
    let suite = layout::pick_suite(&suites, params.get("suite")).cloned();
    let in_suite = |v: &str| suite.as_ref().is_some_and(|s| s.suite_version == v);
    let mut rows: Vec<SummaryRow> = summary
        .into_iter()
        .filter(|r| in_suite(&r.suite_version))
        .collect();
    rows.sort_by_key(|r| r.summary.scene);
    let all = derived::gpu_results(db, gpu.id).await?;
    let changes = derived::changes(&all)
        .into_iter()
        .map(|c| ChangeRow {
            gpu: gpu.as_ref(),
            suite_version: c.suite_version,
            scene: c.scene,
            from_driver: c.from_driver,
            to_driver: c.to_driver,
            from_runs: c.from_runs,
            to_runs: c.to_runs,
            ratio: c.ratio.ratio,
            ci_low: c.ratio.low,
            ci_high: c.ratio.high,
            to_first_seen: c.to_first_seen,
        })
        .collect();
    let drivers = derived::per_driver(&all)
        .into_iter()
        .filter(|d| in_suite(&d.suite_version))
        .collect();
    let results = match &suite {
        Some(s) => pages::gpu_results(db, gpu.id, &s.suite_version, HISTORY_RESULTS).await?,
        None => Vec::new(),
    };
    let frames = super::components::frames::load_gpu(
        db,
        gpu.id,
        suite.as_ref().map(|s| s.suite_version.as_str()),
    )
    .await?;
    Ok(GpuData {
        facts: crate::db::facts::facts_of_gpu(db, gpu.id).await?,
        frames,
        renderers: pages::renderers_seen(db, gpu.id).await?,
        failures: pages::gpu_failures(db, gpu.id, FAILURES).await?,
        checked: pages::latest_checked_run(db, gpu.id).await?,
        quality: pages::latest_quality_run(db, gpu.id).await?,
        params,
        gpu,
        suites,
        suite,
        rows,
        drivers,
        changes,
        results,
    })
}

pub async fn page(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    RawQuery(q): RawQuery,
) -> Result<Response> {
    let data = load(&state.db, &slug, Params::parse(q.as_deref())).await?;
    Ok(answer(
        data.params.format(),
        || export(&data.gpu, data.facts.as_ref(), &data.rows),
        || layout::page(&data.gpu.name, Nav::None, &render(&data)),
    ))
}

/// The HTML of a GPU page.
pub fn render(d: &GpuData) -> Markup {
    let gpu = &d.gpu;
    html! {
        h1 { (gpu.name) }
        p.lede {
            (gpu.vendor) " · "
            @if gpu.software { span.tag { "software renderer" } " (one entry per CPU model and thread count)" } @else { "hardware renderer" }
            " · " (count(gpu.runs, "run")) " since " (day(&gpu.first_seen)) " · "
            a href={ "/compare?gpu=" (encode(&gpu.slug)) } { "compare with other GPUs" }
            " · " a href={ "/changes?gpu=" (encode(&gpu.slug)) } { "driver changes" }
        }
        h2 id="facts" { "What it is" }
        (facts::gpu_section(d.facts.as_ref()))
        h2 { "Renderer strings and drivers seen" }
        (renderers_table(&d.renderers))
        @if let Some(s) = &d.suite {
            form.filters method="get" action={ "/gpus/" (gpu.slug) } {
                (layout::suite_select(&d.suites, &s.suite_version))
                button type="submit" { "Apply" }
            }
            h2 { "Results per scene" }
            (layout::export_links(&format!("/gpus/{}", gpu.slug), &d.params))
            (scenes_table(&d.rows))
            h2 id="drivers" { "Per driver version" }
            (drivers_section(d))
            h2 id="changes" { "Changes between driver versions" }
            @if d.changes.is_empty() {
                p.note { "No significant change between consecutive driver versions (each needs at least 3 runs of a scene)." }
            } @else {
                (changes_table(&d.changes, false))
            }
            h2 id="frames" { "Frames, drivers grouped by identical images" }
            (super::components::frames::gpu_groups(&d.frames))
            h2 { "Frame-time percentiles" }
            (percentiles_table(&percentiles(&d.results)))
            h2 { "History" }
            (history_chart(gpu, &d.results))
            (history_table(&d.results))
        } @else {
            p.empty { "This GPU has no results yet." }
        }
        h2 id="failures" { "Failures" }
        (failures_section(&d.failures))
        h2 { "Stability on extreme cases" }
        (check_section(d.checked.as_ref()))
        h2 { "Image error against cost" }
        (quality_section(gpu, d.quality.as_ref()))
    }
}

fn renderers_table(renderers: &[RendererSeen]) -> Markup {
    html! {
        div.table-wrap { table.renderers {
            thead { tr {
                th { "GL_RENDERER" } th { "GL_VENDOR" } th { "GL_VERSION" } th { "driver" }
                th.num { "runs" } th { "first" } th { "last" }
            } }
            tbody {
                @for r in renderers {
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
    }
}

fn scenes_table(rows: &[SummaryRow]) -> Markup {
    html! {
        div.table-wrap { table.results {
            thead { tr {
                th { "scene" } th.num { "runs" } th.num { "median FPS" } th.num { "IQR (FPS)" }
                th.num { "best FPS" } th.num title="Median over the runs of each run's median frame time (its frame-time percentiles), not 1000 / FPS" { "median frame time (ms)" }
                th.num { "failed runs" }
            } }
            tbody {
                @for r in rows {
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
    }
}

/// `1234 FPS · 1000 / FPS = 0.810 ms`: a bar's frame rate with its inverse, labelled as such,
/// because the results table of the same page shows the median frame time, a different figure.
fn inverse_fps_note(fps: f64) -> String {
    if fps > 0.0 {
        format!(
            "{} FPS · 1000 / FPS = {} ms",
            fmt_sig(fps),
            fmt_sig(1000.0 / fps)
        )
    } else {
        fps_note(fps)
    }
}

/// The bars of the per-driver chart: one per scene × driver, grouped by scene.
fn driver_bars(drivers: &[DriverSummary]) -> Vec<Bar> {
    drivers
        .iter()
        .filter_map(|d| {
            let fps = d.median_fps?;
            let audit = d
                .ci_audit
                .map_or_else(String::new, |a| format!(", {}", a.sentence()));
            Some(Bar {
                label: format!("scene {} · driver {}", d.scene, driver(&d.driver_version)),
                key: format!("s{}-{}", d.scene, d.driver_version),
                href: None,
                value: fps,
                low: d.q1_fps,
                high: d.q3_fps,
                marked: false,
                note: format!("{} (n={}{audit})", inverse_fps_note(fps), d.runs),
            })
        })
        .collect()
}

fn drivers_section(d: &GpuData) -> Markup {
    let bars = driver_bars(&d.drivers);
    let path = format!("/gpus/{}", d.gpu.slug);
    let versions: Vec<&str> = {
        let mut v: Vec<&str> = d
            .drivers
            .iter()
            .map(|x| x.driver_version.as_str())
            .collect();
        v.dedup();
        v
    };
    html! {
        p.note {
            "Median FPS of each driver version's runs, per scene (" (count(versions.len(), "driver version"))
            "). The API gives the same per driver: "
            code { "/api/v1/gpus/" (d.gpu.slug) "/scenes?driver=VERSION" } "."
        }
        (scale_switch(&path, &d.params, &[&bars]))
        (bar_chart(&BarChart {
            id: "chart-drivers".to_owned(),
            title: format!("{}: median FPS per driver version and scene", d.gpu.name),
            axis_label: "frames per second (FPS), higher is better".to_owned(),
            bars,
            caption: Some("Bars: median FPS of the driver's runs; whiskers: interquartile range. The ms beside each bar is 1000 / median FPS, not the median frame time of the results table.".to_owned()),
            log: log_scale(&d.params),
        }))
        div.table-wrap { table.results.drivers {
            thead { tr {
                th { "scene" } th { "driver" } th.num { "runs" } th.num { "median FPS" }
                th.num { "IQR (FPS)" } th { "error bars" }
            } }
            tbody {
                @for x in &d.drivers {
                    tr data-scene=(x.scene) data-driver=(x.driver_version) {
                        td { a href={ "/scenes/" (x.scene) } { (x.scene) } }
                        td { (driver(&x.driver_version)) }
                        td.num { (x.runs) }
                        td.num { strong { (num(x.median_fps)) } }
                        td.num { (num(x.q1_fps)) "–" (num(x.q3_fps)) }
                        td { @if let Some(a) = &x.ci_audit { (audit_badge(a)) } @else { span.note { "fewer than 5 runs" } } }
                    }
                }
            }
        } }
    }
}

fn percentiles_table(perc: &[Percentiles]) -> Markup {
    html! {
        p.note { "Median across the GPU's runs of each run's percentile; 1% low is 1000 / p99." }
        div.table-wrap { table.percentiles {
            thead { tr {
                th { "scene" } th.num { "runs" } th.num { "p1 (ms)" } th.num { "median (ms)" }
                th.num { "p99 (ms)" } th.num { "1% low (FPS)" }
            } }
            tbody {
                @for p in perc {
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
    }
}

fn history_table(results: &[ResultRow]) -> Markup {
    // Newest runs first, one column per scene.
    let mut runs: Vec<(i64, Vec<&ResultRow>)> = Vec::new();
    for r in results {
        match runs.last_mut() {
            Some((seq, v)) if *seq == r.run_seq => v.push(r),
            _ => runs.push((r.run_seq, vec![r])),
        }
    }
    runs.truncate(HISTORY_ROWS);
    html! {
        div.table-wrap { table.history {
            thead { tr {
                th { "run" } th { "started" } th { "driver" }
                @for n in scenes::ids() { th.num { "scene " (n) " FPS" } }
            } }
            tbody {
                @for (_, rs) in &runs {
                    @let first = rs[0];
                    tr {
                        td { a href={ "/runs/" (first.run_id) } { (first.run_id.get(..8).unwrap_or(&first.run_id)) } }
                        td { (minute(&first.started_at)) }
                        td { (first.driver_version.as_deref().unwrap_or("–")) }
                        @for n in scenes::ids() {
                            td.num {
                                @match rs.iter().find(|r| r.scene == i64::from(n)) {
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
    }
}

fn failures_section(failures: &[ResultRow]) -> Markup {
    html! {
        @if failures.is_empty() {
            p { "Every scene of every run compiled and ran." }
        } @else {
            p.note { "Scenes whose shaders failed to compile or link, or that failed otherwise, with the driver's log." }
            @for f in failures {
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
    }
}
