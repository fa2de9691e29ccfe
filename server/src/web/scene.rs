//! `/scenes/{n}`: what scene n uses, its chart across every GPU with each GPU's error-bar
//! audit, how the measurement error of each GPU fell with run time, and one technique's image
//! error against cost across GPUs.

use super::charts::{bar_chart, fmt_sig, xy_chart, Axis, Bar, BarChart, Mark, Series, XyChart};
use super::components::audit::audit_over_drivers;
use super::components::bars::{log_scale, scale_switch, summary_bar};
use super::components::error_chart::{error_chart, points_of};
use super::components::format::{count, num};
use super::components::{fact_chart, facts};
use super::layout::{self, Nav};
use super::params::{encode, Params};
use super::table::{summary_cells, Cell, Table, SUMMARY_COLUMNS};
use super::{answer, Result, WebError};
use crate::db::derived::{self, AuditTotal};
use crate::db::facts::GpuFactsEntry;
use crate::db::pages::{self, Suite, SummaryRow};
use crate::db::Store;
use crate::AppState;
use axum::extract::{Path, RawQuery, State};
use axum::response::Response;
use glperf_shared::{scenes, ErrorPoint, QualityPoint};
use maud::{html, Markup};
use std::collections::HashMap;

/// Lines in the error-against-time chart when the visitor did not choose GPUs: more would not be
/// legible.
pub const ERROR_LINES: usize = 12;

/// The scene a path names: one of the catalogue's, else a 404 page.
pub fn parse_scene(n: &str) -> Result<u8> {
    scenes::parse_id(n).ok_or_else(|| {
        WebError::NotFound(format!(
            "There is no scene “{n}”: the suite has scenes 1 to {}.",
            scenes::LAST_SCENE
        ))
    })
}

/// The scene's row of the scene table (docs/design.md, "The five scenes"), from the catalogue.
pub fn spec_row(n: u8) -> Markup {
    let Some(s) = scenes::spec(n) else {
        return html! {};
    };
    let f = &s.features;
    html! {
        table.spec {
            thead { tr {
                th { "scene" } th { "point lights" } th { "specular" } th { "bump" }
                th { "parallax technique" } th { "self-shadowing" } th { "extra geometry" }
            } }
            tbody { tr {
                td { (s.id) } td { (s.lights) } td { (s.specular_text()) } td { @if f.bump { "yes" } @else { "no" } }
                td { (f.parallax.describe(f.layers)) } td { (f.shadow.describe()) } td { (s.geometry) }
            } }
        }
    }
}

fn export(rows: &[SummaryRow], known: &HashMap<i64, GpuFactsEntry>, n: u8) -> Table {
    let columns: Vec<&str> = ["gpu", "slug", "vendor", "software"]
        .into_iter()
        .chain(SUMMARY_COLUMNS)
        .chain(facts::EXPORT_COLUMNS)
        .collect();
    let mut t = Table::new(format!("glperf-scene-{n}"), &columns);
    for r in rows {
        let mut row: Vec<Cell> = vec![
            r.name.as_str().into(),
            r.slug.as_str().into(),
            r.vendor.as_str().into(),
            i64::from(r.software).into(),
        ];
        row.extend(summary_cells(r));
        row.extend(facts::export_cells(known.get(&r.gpu_id)));
        t.rows.push(row);
    }
    t
}

/// One GPU's line through a technique's layer counts.
struct QualityLine {
    name: String,
    slug: String,
    points: Vec<QualityPoint>,
}

/// Everything a scene page shows.
pub struct SceneData {
    params: Params,
    n: u8,
    suites: Vec<Suite>,
    suite: Option<Suite>,
    /// Every GPU's cell of the scene, fastest first.
    rows: Vec<SummaryRow>,
    /// Error-bar audits per GPU (id), summed over its drivers.
    audits: HashMap<i64, AuditTotal>,
    /// What each GPU (id) is.
    facts: HashMap<i64, GpuFactsEntry>,
    /// Error against run time of the chosen GPUs' newest runs.
    lines: Vec<(String, String, Vec<ErrorPoint>)>,
    technique: String,
    techniques: Vec<String>,
    quality: Vec<QualityLine>,
    /// The scene's distinct frames and how each compares with the reference.
    frames: Option<crate::images::view::SceneImages>,
}

impl SceneData {
    fn measured(&self) -> Vec<&SummaryRow> {
        self.rows
            .iter()
            .filter(|r| r.summary.median_fps.is_some())
            .collect()
    }
}

/// GPUs of the error chart: those asked for, else the ones with the most runs; fastest first.
fn chosen<'a>(measured: &[&'a SummaryRow], asked: &[&str]) -> Vec<&'a SummaryRow> {
    let mut chosen: Vec<&SummaryRow> = if asked.is_empty() {
        let mut by_runs = measured.to_vec();
        by_runs.sort_by(|a, b| {
            b.summary
                .runs
                .cmp(&a.summary.runs)
                .then(a.name.cmp(&b.name))
        });
        by_runs.truncate(ERROR_LINES);
        by_runs
    } else {
        measured
            .iter()
            .copied()
            .filter(|r| asked.contains(&r.slug.as_str()))
            .collect()
    };
    chosen.sort_by(|a, b| {
        b.summary
            .median_fps
            .unwrap_or(0.0)
            .total_cmp(&a.summary.median_fps.unwrap_or(0.0))
    });
    chosen
}

/// The only queries of a scene page.
pub async fn load(db: &Store, n: u8, params: Params) -> Result<SceneData> {
    let suites = pages::suites(db).await?;
    let suite = layout::pick_suite(&suites, params.get("suite")).cloned();
    let technique = params.get("technique").unwrap_or("pom").to_owned();
    let mut data = SceneData {
        params,
        n,
        suites,
        suite: None,
        rows: Vec::new(),
        audits: HashMap::new(),
        facts: HashMap::new(),
        lines: Vec::new(),
        technique,
        techniques: Vec::new(),
        quality: Vec::new(),
        frames: None,
    };
    let Some(suite) = suite else {
        return Ok(data);
    };
    // The frames and the results are independent: read them side by side (SQLite's pool has
    // several readers), so the page waits for the slower of the two, not for both.
    let suite_version = suite.suite_version.as_str();
    let frames = super::components::frames::load_scene(db, suite_version, n, &data.params);
    let results = async {
        let rows = pages::scene_summary(db, suite_version, n).await?;
        let audits = derived::scene_audit_totals(db, suite_version, i64::from(n)).await?;
        Ok::<_, WebError>((rows, audits))
    };
    let (frames, (rows, audits)) = tokio::try_join!(frames, results)?;
    data.frames = Some(frames);
    data.rows = rows;
    data.audits = audits.into_iter().map(|a| (a.gpu_id, a)).collect();
    let all: Vec<i64> = data.rows.iter().map(|r| r.gpu_id).collect();
    data.facts = crate::db::facts::facts_of_gpus(db, &all).await?;
    let measured = data.measured();
    let chosen = chosen(&measured, &data.params.all("gpu"));
    let ids: Vec<i64> = chosen.iter().map(|r| r.gpu_id).collect();
    let runs = pages::latest_ok_runs(db, &ids, &suite.suite_version, n).await?;
    let mut lines = Vec::new();
    let mut quality = Vec::new();
    let mut techniques: Vec<String> = Vec::new();
    for r in &chosen {
        if let Some(run) = runs.iter().find(|x| x.gpu.id == r.gpu_id) {
            lines.push((r.name.clone(), r.slug.clone(), points_of(run, n)));
        }
        let Some(stored) = pages::latest_quality_run(db, r.gpu_id).await? else {
            continue;
        };
        let Some(report) = stored.run.quality else {
            continue;
        };
        let mut pts: Vec<QualityPoint> =
            report.points.into_iter().filter(|p| p.scene == n).collect();
        techniques.extend(pts.iter().map(|p| p.technique.clone()));
        pts.retain(|p| p.technique == data.technique);
        pts.sort_by_key(|p| p.layers);
        if !pts.is_empty() {
            quality.push(QualityLine {
                name: r.name.clone(),
                slug: r.slug.clone(),
                points: pts,
            });
        }
    }
    techniques.sort();
    techniques.dedup();
    data.lines = lines;
    data.quality = quality;
    data.techniques = techniques;
    data.suite = Some(suite);
    Ok(data)
}

pub async fn page(
    State(state): State<AppState>,
    Path(n): Path<String>,
    RawQuery(q): RawQuery,
) -> Result<Response> {
    let n = parse_scene(&n)?;
    let data = load(&state.db, n, Params::parse(q.as_deref())).await?;
    Ok(answer(
        data.params.format(),
        || export(&data.rows, &data.facts, n),
        || layout::page(&format!("Scene {n}"), Nav::Scene(n), &render(&data)),
    ))
}

/// The HTML of a scene page.
pub fn render(d: &SceneData) -> Markup {
    let n = d.n;
    let Some(suite) = &d.suite else {
        return html! { h1 { (layout::scene_title(n)) } (spec_row(n)) (layout::how_to_submit()) };
    };
    let measured = d.measured();
    let best = measured.first().and_then(|r| r.summary.median_fps);
    let bars: Vec<Bar> = measured
        .iter()
        .filter_map(|r| summary_bar(&r.name, &r.slug, &r.summary, r.summary.median_fps == best))
        .collect();
    let path = format!("/scenes/{n}");
    html! {
        h1 { (layout::scene_title(n)) }
        h2 { "What the scene uses" }
        @if let Some(frames) = &d.frames {
            (super::components::frames::beside_spec(&spec_row(n), frames))
        } @else {
            (spec_row(n))
        }
        form.filters method="get" action=(path) {
            (layout::suite_select(&d.suites, &suite.suite_version))
            @if let Some(v) = d.params.get("scale") { input type="hidden" name="scale" value=(v); }
            button type="submit" { "Apply" }
        }
        @if measured.is_empty() {
            p.empty { "No GPU has measured this scene in this suite version yet." }
        }
        (scale_switch(&path, &d.params, &[&bars]))
        (bar_chart(&BarChart {
            id: format!("chart-scene-{n}"),
            title: format!("Scene {n} across {}", count(measured.len(), "GPU")),
            axis_label: "frames per second (FPS), higher is better".to_owned(),
            bars,
            caption: Some("Bars: median FPS across runs; whiskers: interquartile range. ★ fastest.".to_owned()),
            log: log_scale(&d.params),
        }))
        h2 id="facts" { "Frames per second against what the GPU is" }
        (fact_chart::section(n, &d.params, &d.rows, &d.facts))
        @if let Some(frames) = &d.frames {
            h2 id="frames" { "What it looks like on each driver" }
            (super::components::frames::scene_differences(n, frames, &d.params))
        }
        h2 { "Error against run time" }
        @if d.lines.len() < measured.len() {
            p.note {
                "Showing " (d.lines.len()) " of " (count(measured.len(), "GPU")) " (those with the most runs). "
                "Choose others with " code { "?gpu=SLUG&gpu=SLUG" } "."
            }
        }
        (error_chart("chart-error", format!("Scene {n}: relative 95% error against run time"), d.lines.clone()))
        h2 { "Image error against cost across GPUs" }
        (quality_across_gpus(d))
        h2 { "Results" }
        (layout::export_links(&path, &d.params))
        (results_table(d, best))
    }
}

fn results_table(d: &SceneData, best: Option<f64>) -> Markup {
    html! {
        p.note {
            "Error bars: of each GPU × driver version with at least 5 runs, how many runs' 95% "
            "intervals contain the group's median (honest intervals hold for about 19 of 20), "
            "summed over the GPU's driver versions; each version's figure is on the GPU page."
        }
        div.table-wrap {
            table.results.sortable {
                thead { tr {
                    th { a href="#" data-sort="text" { "GPU" } }
                    th { a href="#" data-sort="text" { "Vendor" } }
                    th.num { a href="#" data-sort="num" { "Runs" } }
                    th.num { a href="#" data-sort="num" { "Median FPS" } }
                    th.num { "IQR" }
                    th.num { a href="#" data-sort="num" { "Best FPS" } }
                    th.num { a href="#" data-sort="num" { "Median ms" } }
                    th.num { a href="#" data-sort="num" { "Failed" } }
                    @for (_, heading) in facts::SORT_KEYS {
                        th.num.fact { a href="#" data-sort="num" { (heading) } }
                    }
                    th { "Error bars" }
                } }
                tbody {
                    @for r in &d.rows {
                        tr data-gpu=(r.slug) {
                            td data-value=(r.name) { a href={ "/gpus/" (r.slug) } { (r.name) } }
                            td data-value=(r.vendor) { (r.vendor) }
                            td.num data-value=(r.summary.runs) { (r.summary.runs) }
                            td.num.fastest[r.summary.median_fps.is_some() && r.summary.median_fps == best] data-value=(r.summary.median_fps.unwrap_or(0.0)) { (num(r.summary.median_fps)) }
                            td.num { (num(r.summary.q1_fps)) "–" (num(r.summary.q3_fps)) }
                            td.num data-value=(r.summary.best_fps.unwrap_or(0.0)) {
                                @if let Some(id) = &r.summary.best_run_id { a href={ "/runs/" (id) } { (num(r.summary.best_fps)) } } @else { "–" }
                            }
                            td.num data-value=(r.summary.median_frame_ms.unwrap_or(0.0)) { (num(r.summary.median_frame_ms)) }
                            td.num data-value=(r.summary.failed_runs) { (r.summary.failed_runs) }
                            (facts::cells(d.facts.get(&r.gpu_id)))
                            td.audits {
                                @if let Some(a) = d.audits.get(&r.gpu_id) { (audit_over_drivers(a)) }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// One technique's image error against its cost on the chosen GPUs (their newest quality
/// sweep), one line per GPU through its layer counts, with links to the other techniques.
fn quality_across_gpus(d: &SceneData) -> Markup {
    let n = d.n;
    if d.quality.is_empty() && d.techniques.is_empty() {
        return html! {
            p.note {
                "None of the GPUs shown here has submitted a quality sweep for this scene ("
                code { "glperf-agent quality" } ")."
            }
        };
    }
    let series: Vec<Series> = d
        .quality
        .iter()
        .map(|g| {
            let mut s = Series::new(g.name.clone(), g.slug.clone(), Mark::Line);
            for p in &g.points {
                s.points.push((p.gpu_ms, p.rmse));
                s.x_err.push(p.gpu_ms_ci95.unwrap_or(0.0));
                s.labels.push(format!(
                    "{}: {} {}: {} ms, RMSE {}",
                    g.name,
                    p.technique,
                    p.layers.map(|l| format!("{l} layers")).unwrap_or_default(),
                    fmt_sig(p.gpu_ms),
                    fmt_sig(p.rmse)
                ));
            }
            s
        })
        .collect();
    html! {
        p.note {
            "Technique: "
            @for (i, t) in d.techniques.iter().enumerate() {
                @if i > 0 { " · " }
                @if *t == d.technique { strong { (t) } }
                @else { a href={ "/scenes/" (n) "?technique=" (encode(t)) } { (t) } }
            }
        }
        (xy_chart(&XyChart {
            id: "chart-quality-gpus".to_owned(),
            title: format!("Scene {n}, {}: image error against ms per frame, per GPU", d.technique),
            x: Axis {
                zero: true,
                ..Axis::linear("GPU time per frame (ms)")
            },
            y: Axis::log("image RMSE (log scale), lower is better"),
            series,
            caption: Some(
                "One line per GPU through the technique's layer counts, from its newest quality \
                 sweep: where more layers stop buying image quality on that GPU."
                    .to_owned(),
            ),
        }))
    }
}
