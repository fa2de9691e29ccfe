//! `/`: every GPU × every scene of one suite version, as a table and one bar chart per scene.
//!
//! Reads only `suites` and `gpu_scene_summary` ⋈ `gpus` (one indexed query each), so it stays
//! fast with 100,000 runs: the cost is one row per (GPU, scene).

use super::charts::{bar_chart, fps_note, Bar, BarChart};
use super::layout::{self, day, num, Nav};
use super::params::{Format, Params};
use super::table::{Cell, Table};
use super::Result;
use crate::db::pages::{self, SummaryRow};
use crate::AppState;
use axum::extract::{RawQuery, State};
use axum::response::{IntoResponse, Response};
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
    /// Index = scene − 1.
    pub cells: [Option<SummaryRow>; 5],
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
            cells: Default::default(),
        });
        if let Some(i) = usize::try_from(r.summary.scene - 1).ok().filter(|i| *i < 5) {
            line.cells[i] = Some(r);
        }
    }
    by_gpu.into_values().collect()
}

/// The fastest median FPS of each scene among `lines`.
pub fn fastest(lines: &[GpuLine]) -> [Option<f64>; 5] {
    let mut best = [None; 5];
    for (i, b) in best.iter_mut().enumerate() {
        *b = lines
            .iter()
            .filter_map(|l| l.fps(i))
            .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v))));
    }
    best
}

fn sort(lines: &mut [GpuLine], key: &str, desc: bool) {
    use std::cmp::Ordering;
    let dir = |o: Ordering| if desc { o.reverse() } else { o };
    match key {
        "vendor" => lines.sort_by(|a, b| dir(a.vendor.cmp(&b.vendor).then(a.name.cmp(&b.name)))),
        "runs" => lines.sort_by(|a, b| dir(a.runs().cmp(&b.runs()))),
        k if k.len() == 2 && k.starts_with('s') => {
            let i = usize::from(k.as_bytes()[1].wrapping_sub(b'1')).min(4);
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
        .map(|s| (*s).to_owned())
        .collect();
    for n in 1..=5 {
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

/// One bar chart of scene `i` (0-based) over `lines`, sorted fastest first.
pub fn scene_chart(lines: &[GpuLine], i: usize, best: Option<f64>, limit: usize) -> Markup {
    let mut with: Vec<&GpuLine> = lines.iter().filter(|l| l.fps(i).is_some()).collect();
    with.sort_by(|a, b| b.fps(i).unwrap_or(0.0).total_cmp(&a.fps(i).unwrap_or(0.0)));
    let total = with.len();
    let bars = with
        .iter()
        .take(limit)
        .filter_map(|l| {
            let c = l.cells[i].as_ref()?;
            let fps = c.summary.median_fps?;
            Some(Bar {
                label: l.name.clone(),
                key: l.slug.clone(),
                href: Some(format!("/gpus/{}", l.slug)),
                value: fps,
                low: c.summary.q1_fps,
                high: c.summary.q3_fps,
                marked: best == Some(fps),
                note: fps_note(fps),
            })
        })
        .collect();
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
        }))
        p.more { a href={ "/scenes/" (n) } { "Scene " (n) " in detail →" } }
    }
}

pub async fn page(State(state): State<AppState>, RawQuery(q): RawQuery) -> Result<Response> {
    let params = Params::parse(q.as_deref());
    let suites = pages::suites(&state.db).await?;
    let Some(suite) = layout::pick_suite(&suites, params.get("suite")) else {
        if params.format() != Format::Html {
            return Ok(export(&[], "").response(params.format()));
        }
        return Ok(layout::page(
            "All results",
            Nav::Results,
            &html! { h1 { "glperf results" } (layout::how_to_submit()) },
        )
        .into_response());
    };
    let rows = pages::suite_summary(&state.db, &suite.suite_version).await?;
    let mut vendors: Vec<String> = rows.iter().map(|r| r.vendor.clone()).collect();
    vendors.sort();
    vendors.dedup();
    let vendor = params.get("vendor");
    let renderer = params.get("renderer");
    let mut lines = group(rows, vendor, renderer);
    let sort_key = params.get("sort").unwrap_or("name");
    let desc = params.get("dir") == Some("desc");
    sort(&mut lines, sort_key, desc);
    if params.format() != Format::Html {
        return Ok(export(&lines, &suite.suite_version).response(params.format()));
    }
    let best = fastest(&lines);
    let total_runs: i64 = lines.iter().map(GpuLine::runs).sum();

    let sort_link = |key: &str| {
        // Numbers sort fastest first on the first click; names A→Z.
        let first_desc = key.starts_with('s') || key == "runs";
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

    let body = html! {
        h1 { "glperf results" }
        p.lede {
            "Median frames per second across runs, per GPU and scene, at 700×700 (the thesis's size). "
            "Only runs of one suite version are compared; runs at another render size form their "
            "own set, listed in the selector as suite@WxH."
        }
        form.filters method="get" action="/" {
            (layout::suite_select(&suites, &suite.suite_version))
            label {
                "Vendor "
                select name="vendor" {
                    option value="" { "all" }
                    @for v in &vendors {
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
            @if let Some(s) = params.get("sort") { input type="hidden" name="sort" value=(s); }
            @if let Some(d) = params.get("dir") { input type="hidden" name="dir" value=(d); }
            button type="submit" { "Apply" }
        }
        p.summary {
            (lines.len()) " GPUs · " (total_runs) " runs of suite " code { (layout::short_suite(&suite.suite_version)) }
            " (first seen " (day(&suite.first_seen)) ")"
        }
        @if lines.is_empty() {
            p.empty { "No GPU matches these filters. " a href="/" { "Show all" } }
        } @else {
            (export_links_for(&params))
            div.table-wrap {
                table.results.sortable id="results" {
                    thead {
                        tr {
                            th aria-sort=[aria("name")] { a href=(sort_link("name")) data-sort="text" { "GPU" } }
                            th aria-sort=[aria("vendor")] { a href=(sort_link("vendor")) data-sort="text" { "Vendor" } }
                            th.num aria-sort=[aria("runs")] { a href=(sort_link("runs")) data-sort="num" { "Runs" } }
                            @for n in 1..=5 {
                                @let key = format!("s{n}");
                                th.num aria-sort=[aria(&key)] {
                                    a href=(sort_link(&key)) data-sort="num" { "Scene " (n) }
                                    br; span.unit { "FPS (IQR)" }
                                }
                            }
                        }
                    }
                    tbody {
                        @for l in &lines {
                            tr data-gpu=(l.slug) {
                                td data-value=(l.name) {
                                    a href={ "/gpus/" (l.slug) } { (l.name) }
                                    @if l.software { " " span.tag title="software renderer" { "software" } }
                                }
                                td data-value=(l.vendor) { (l.vendor) }
                                td.num data-value=(l.runs()) { (l.runs()) }
                                @for (i, c) in l.cells.iter().enumerate() {
                                    (cell(c.as_ref(), best[i], &l.slug))
                                }
                            }
                        }
                    }
                }
            }
            p.legend-note { "★ fastest GPU of the scene among those shown. Click a column heading to sort." }
            h2 { "Frames per second by scene" }
            @for i in 0..5 {
                (scene_chart(&lines, i, best[i], CHART_LIMIT))
            }
        }
    };
    Ok(layout::page("All results", Nav::Results, &body).into_response())
}

fn export_links_for(params: &Params) -> Markup {
    layout::export_links("/", params)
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
