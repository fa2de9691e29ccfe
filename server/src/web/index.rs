//! `/`: every GPU × every scene of one suite version, as a table and one bar chart per scene.
//!
//! Reads only `suites` and `gpu_scene_summary` ⋈ `gpus` (one indexed query each), so it stays
//! fast with 100,000 runs: the cost is one row per (GPU, scene).

use super::charts::{bar_chart, Bar, BarChart};
use super::components::bars::{log_scale, scale_switch, summary_bar};
use super::components::facts;
use super::components::format::{count, day, num};
use super::layout::{self, Nav};
use super::params::Params;
use super::table::{Cell, Table};
use super::{answer, Result};
use crate::db::facts::GpuFactsEntry;
use crate::db::pages::{self, Suite, SummaryRow};
use crate::db::Store;
use crate::AppState;
use axum::extract::{RawQuery, State};
use axum::response::Response;
use glperf_shared::scenes::{self, SCENE_COUNT};
use maud::{html, Markup};
use std::collections::BTreeMap;

/// Bars per chart on the overview; beyond that the scene page has the whole chart.
pub const CHART_LIMIT: usize = 200;

/// One GPU's line of the table.
pub struct GpuLine {
    pub slug: String,
    pub name: String,
    pub vendor: String,
    pub software: bool,
    /// Index = scene − 1, one per scene of the catalogue.
    pub cells: Vec<Option<SummaryRow>>,
    /// What the GPU is (clock, VRAM, ...) and when it was first seen.
    pub facts: Option<GpuFactsEntry>,
}

impl GpuLine {
    /// Runs of this GPU in the suite: every run has a result for each scene it ran, ok or not.
    pub fn runs(&self) -> i64 {
        self.cells
            .iter()
            .flatten()
            .map(|c| c.summary.runs + c.summary.failed_runs)
            .max()
            .unwrap_or(0)
    }
    /// The GPU's database id (every line has at least one cell).
    pub fn gpu_id(&self) -> Option<i64> {
        self.cells.iter().flatten().map(|c| c.gpu_id).next()
    }
    pub fn fps(&self, scene: usize) -> Option<f64> {
        self.cells[scene]
            .as_ref()
            .and_then(|c| c.summary.median_fps)
    }
}

/// Groups summary rows by GPU, keeping the filters' choice.
pub fn group(rows: Vec<SummaryRow>, vendor: Option<&str>, renderer: Option<&str>) -> Vec<GpuLine> {
    let mut by_gpu: BTreeMap<i64, GpuLine> = BTreeMap::new();
    for r in rows {
        if vendor.is_some_and(|v| v != r.vendor) {
            continue;
        }
        match renderer {
            Some("software") if !r.software => continue,
            Some("hardware") if r.software => continue,
            _ => {}
        }
        let line = by_gpu.entry(r.gpu_id).or_insert_with(|| GpuLine {
            slug: r.slug.clone(),
            name: r.name.clone(),
            vendor: r.vendor.clone(),
            software: r.software,
            cells: vec![None; SCENE_COUNT],
            facts: None,
        });
        if let Some(i) = scenes::index(r.summary.scene) {
            line.cells[i] = Some(r);
        }
    }
    by_gpu.into_values().collect()
}

/// The fastest median FPS of each scene among `lines`.
pub fn fastest(lines: &[GpuLine]) -> Vec<Option<f64>> {
    (0..SCENE_COUNT)
        .map(|i| {
            lines
                .iter()
                .filter_map(|l| l.fps(i))
                .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v))))
        })
        .collect()
}

fn sort(lines: &mut [GpuLine], key: &str, desc: bool) {
    use std::cmp::Ordering;
    let dir = |o: Ordering| if desc { o.reverse() } else { o };
    if facts::sort_by_fact(lines, key, desc, |l| l.facts.as_ref(), |l| &l.name) {
        return;
    }
    match key {
        "vendor" => lines.sort_by(|a, b| dir(a.vendor.cmp(&b.vendor).then(a.name.cmp(&b.name)))),
        "runs" => lines.sort_by(|a, b| dir(a.runs().cmp(&b.runs()))),
        k if k.len() == 2 && k.starts_with('s') => {
            let i = usize::from(k.as_bytes()[1].wrapping_sub(b'1')).min(SCENE_COUNT - 1);
            // GPUs without a result sort last whatever the direction.
            lines.sort_by(|a, b| match (a.fps(i), b.fps(i)) {
                (Some(x), Some(y)) => dir(x.total_cmp(&y)),
                (Some(_), None) => Ordering::Less,
                (None, Some(_)) => Ordering::Greater,
                (None, None) => a.name.cmp(&b.name),
            });
        }
        _ => lines.sort_by(|a, b| dir(a.name.to_lowercase().cmp(&b.name.to_lowercase()))),
    }
}

/// The export of the table: one row per GPU, per scene median, quartiles and counts.
pub fn export(lines: &[GpuLine], suite: &str) -> Table {
    let mut cols: Vec<String> = ["gpu", "slug", "vendor", "software", "suite_version", "runs"]
        .iter()
        .chain(facts::EXPORT_COLUMNS.iter())
        .map(|s| (*s).to_owned())
        .collect();
    for n in scenes::ids() {
        for c in [
            "median_fps",
            "q1_fps",
            "q3_fps",
            "median_frame_ms",
            "runs",
            "failed_runs",
        ] {
            cols.push(format!("scene{n}_{c}"));
        }
    }
    let col_refs: Vec<&str> = cols.iter().map(String::as_str).collect();
    let mut t = Table::new("glperf-results", &col_refs);
    for l in lines {
        let mut row: Vec<Cell> = vec![
            l.name.as_str().into(),
            l.slug.as_str().into(),
            l.vendor.as_str().into(),
            i64::from(l.software).into(),
            suite.into(),
            l.runs().into(),
        ];
        row.extend(facts::export_cells(l.facts.as_ref()));
        for c in &l.cells {
            match c {
                Some(c) => row.extend([
                    c.summary.median_fps.into(),
                    c.summary.q1_fps.into(),
                    c.summary.q3_fps.into(),
                    c.summary.median_frame_ms.into(),
                    c.summary.runs.into(),
                    c.summary.failed_runs.into(),
                ]),
                None => row.extend([
                    Cell::Num(None),
                    Cell::Num(None),
                    Cell::Num(None),
                    Cell::Num(None),
                    Cell::Int(0),
                    Cell::Int(0),
                ]),
            }
        }
        t.rows.push(row);
    }
    t
}

/// The bars of scene `i` (0-based) over `lines`, fastest first, at most `limit`; and how many
/// GPUs measured it.
pub fn scene_bars(
    lines: &[GpuLine],
    i: usize,
    best: Option<f64>,
    limit: usize,
) -> (Vec<Bar>, usize) {
    let mut with: Vec<&GpuLine> = lines.iter().filter(|l| l.fps(i).is_some()).collect();
    with.sort_by(|a, b| b.fps(i).unwrap_or(0.0).total_cmp(&a.fps(i).unwrap_or(0.0)));
    let bars = with
        .iter()
        .take(limit)
        .filter_map(|l| {
            let c = l.cells[i].as_ref()?;
            summary_bar(&l.name, &l.slug, &c.summary, best == c.summary.median_fps)
        })
        .collect();
    (bars, with.len())
}

/// One bar chart of scene `i` (0-based).
fn scene_chart(bars: Vec<Bar>, total: usize, i: usize, limit: usize, log: bool) -> Markup {
    let n = i + 1;
    let caption = if total > limit {
        format!(
            "The {limit} fastest of {total} GPUs; the scene's page shows all of them. \
             Bars: median FPS across runs; whiskers: interquartile range."
        )
    } else {
        "Bars: median FPS across runs; whiskers: interquartile range (first to third quartile). \
         ★ fastest."
            .to_owned()
    };
    html! {
        (bar_chart(&BarChart {
            id: format!("chart-scene-{n}"),
            title: layout::scene_title(n as u8),
            axis_label: "frames per second (FPS), higher is better".to_owned(),
            bars,
            caption: Some(caption),
            log,
        }))
        p.more { a href={ "/scenes/" (n) } { "Scene " (n) " in detail →" } }
    }
}

/// Everything `/` shows.
pub struct IndexData {
    params: Params,
    suites: Vec<Suite>,
    /// The suite shown; `None` on an empty server.
    suite: Option<Suite>,
    vendors: Vec<String>,
    lines: Vec<GpuLine>,
    best: Vec<Option<f64>>,
}

/// The only queries of `/`: the suites, and one suite's summary cells.
pub async fn load(db: &Store, params: Params) -> Result<IndexData> {
    let suites = pages::suites(db).await?;
    let suite = layout::pick_suite(&suites, params.get("suite")).cloned();
    let rows = match &suite {
        Some(s) => pages::suite_summary(db, &s.suite_version).await?,
        None => Vec::new(),
    };
    let mut vendors: Vec<String> = rows.iter().map(|r| r.vendor.clone()).collect();
    vendors.sort();
    vendors.dedup();
    let mut lines = group(rows, params.get("vendor"), params.get("renderer"));
    let ids: Vec<i64> = lines.iter().filter_map(GpuLine::gpu_id).collect();
    let mut known = crate::db::facts::facts_of_gpus(db, &ids).await?;
    for l in &mut lines {
        l.facts = l.gpu_id().and_then(|id| known.remove(&id));
    }
    sort(
        &mut lines,
        params.get("sort").unwrap_or("name"),
        params.get("dir") == Some("desc"),
    );
    let best = fastest(&lines);
    Ok(IndexData {
        params,
        suites,
        suite,
        vendors,
        lines,
        best,
    })
}

pub async fn page(State(state): State<AppState>, RawQuery(q): RawQuery) -> Result<Response> {
    let data = load(&state.db, Params::parse(q.as_deref())).await?;
    let suite = data.suite.as_ref().map_or("", |s| s.suite_version.as_str());
    Ok(answer(
        data.params.format(),
        || export(&data.lines, suite),
        || layout::page("All results", Nav::Results, &render(&data)),
    ))
}

/// The HTML of `/`.
pub fn render(d: &IndexData) -> Markup {
    let Some(suite) = &d.suite else {
        return html! { h1 { "glperf results" } (layout::how_to_submit()) };
    };
    let total_runs: i64 = d.lines.iter().map(GpuLine::runs).sum();
    let charts: Vec<(Vec<Bar>, usize)> = (0..SCENE_COUNT)
        .map(|i| scene_bars(&d.lines, i, d.best[i], CHART_LIMIT))
        .collect();
    let all_bars: Vec<&[Bar]> = charts.iter().map(|(b, _)| b.as_slice()).collect();
    let log = log_scale(&d.params);
    html! {
        h1 { "glperf results" }
        p.lede {
            "Median frames per second across runs, per GPU and scene, at 700×700 (the thesis's size). "
            "Only runs of one suite version are compared; runs at another render size form their "
            "own set, listed in the selector as suite@WxH. Software renderers are listed per CPU."
        }
        (filters(d, suite))
        p.summary {
            (count(d.lines.len(), "GPU")) " · " (count(total_runs, "run")) " of suite " code { (layout::short_suite(&suite.suite_version)) }
            " (first seen " (day(&suite.first_seen)) ")"
        }
        @if d.lines.is_empty() {
            p.empty { "No GPU matches these filters. " a href="/" { "Show all" } }
        } @else {
            (layout::export_links("/", &d.params))
            (results_table(d))
            p.legend-note { "★ fastest GPU of the scene among those shown. Click a column heading to sort." }
            h2 { "Frames per second by scene" }
            (scale_switch("/", &d.params, &all_bars))
            @for (i, (bars, total)) in charts.into_iter().enumerate() {
                (scene_chart(bars, total, i, CHART_LIMIT, log))
            }
        }
    }
}

fn filters(d: &IndexData, suite: &Suite) -> Markup {
    let (vendor, renderer) = (d.params.get("vendor"), d.params.get("renderer"));
    html! {
        form.filters method="get" action="/" {
            (layout::suite_select(&d.suites, &suite.suite_version))
            label {
                "Vendor "
                select name="vendor" {
                    option value="" { "all" }
                    @for v in &d.vendors {
                        option value=(v) selected[vendor == Some(v.as_str())] { (v) }
                    }
                }
            }
            label {
                "Renderer "
                select name="renderer" {
                    option value="" { "hardware and software" }
                    option value="hardware" selected[renderer == Some("hardware")] { "hardware only" }
                    option value="software" selected[renderer == Some("software")] { "software only (llvmpipe, …)" }
                }
            }
            @for key in ["sort", "dir", "scale"] {
                @if let Some(v) = d.params.get(key) { input type="hidden" name=(key) value=(v); }
            }
            button type="submit" { "Apply" }
        }
    }
}

fn results_table(d: &IndexData) -> Markup {
    let params = &d.params;
    let sort_key = params.get("sort").unwrap_or("name");
    let desc = params.get("dir") == Some("desc");
    let sort_link = |key: &str| {
        // Numbers sort fastest first on the first click; names A→Z.
        let first_desc =
            key.starts_with('s') || key == "runs" || key == "clock" || key == "vram" || key == "gl";
        let next_desc = if sort_key == key { !desc } else { first_desc };
        params.with_many(&[
            ("sort", Some(key)),
            ("dir", Some(if next_desc { "desc" } else { "asc" })),
            ("format", None),
        ])
    };
    let aria = |key: &str| -> Option<&'static str> {
        (sort_key == key).then_some(if desc { "descending" } else { "ascending" })
    };
    html! {
        div.table-wrap {
            table.results.sortable id="results" {
                thead {
                    tr {
                        th aria-sort=[aria("name")] { a href=(sort_link("name")) data-sort="text" { "GPU" } }
                        th aria-sort=[aria("vendor")] { a href=(sort_link("vendor")) data-sort="text" { "Vendor" } }
                        th.num aria-sort=[aria("runs")] { a href=(sort_link("runs")) data-sort="num" { "Runs" } }
                        @for (key, heading) in facts::SORT_KEYS {
                            th.num.fact aria-sort=[aria(key)] { a href=(sort_link(key)) data-sort="num" { (heading) } }
                        }
                        @for n in scenes::ids() {
                            @let key = format!("s{n}");
                            th.num aria-sort=[aria(&key)] {
                                a href=(sort_link(&key)) data-sort="num" { "Scene " (n) }
                                br; span.unit { "FPS (IQR)" }
                            }
                        }
                    }
                }
                tbody {
                    @for l in &d.lines {
                        tr data-gpu=(l.slug) {
                            td data-value=(l.name) {
                                a href={ "/gpus/" (l.slug) } { (l.name) }
                                @if l.software { " " span.tag title="software renderer" { "software" } }
                            }
                            td data-value=(l.vendor) { (l.vendor) }
                            td.num data-value=(l.runs()) { (l.runs()) }
                            (facts::cells(l.facts.as_ref()))
                            @for (i, c) in l.cells.iter().enumerate() {
                                (cell(c.as_ref(), d.best[i], &l.slug))
                            }
                        }
                    }
                }
            }
        }
    }
}

fn cell(c: Option<&SummaryRow>, best: Option<f64>, slug: &str) -> Markup {
    match c {
        Some(c) if c.summary.median_fps.is_some() => {
            let fps = c.summary.median_fps.unwrap_or(0.0);
            let is_best = best == Some(fps);
            html! {
                td.num.fastest[is_best] data-value=(fps) title=[is_best.then_some("fastest in this scene")] {
                    strong { (num(Some(fps))) } @if is_best { " ★" }
                    br;
                    span.spread { (num(c.summary.q1_fps)) "–" (num(c.summary.q3_fps)) }
                    " " span.n { "n=" (c.summary.runs) }
                    @if c.summary.failed_runs > 0 {
                        " " a.failed href={ "/gpus/" (slug) "#failures" } { (c.summary.failed_runs) " failed" }
                    }
                }
            }
        }
        Some(c) => html! {
            td.num.failed-cell data-value="" {
                a.failed href={ "/gpus/" (slug) "#failures" } { "failed ×" (c.summary.failed_runs) }
            }
        },
        None => html! { td.num data-value="" { "–" } },
    }
}
