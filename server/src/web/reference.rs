//! `/reference/thesis-2012`: the thesis's own results (its chapter 6), reproduced as its table
//! and five charts, and the two GPUs it could not measure. These numbers were read off an
//! on-screen FPS counter by the original application in 2012: FPS only, no averaging, no error.
//! They are embedded data, never read from the database, so they can never be mixed with live
//! results.

use super::charts::{bar_chart, Bar, BarChart};
use super::layout::{self, Nav};
use super::params::{Format, Params};
use super::table::{parse_csv, Cell, Table};
use super::Result;
use axum::extract::RawQuery;
use axum::response::{IntoResponse, Response};
use maud::{html, Markup};

/// The thesis's results (its chapter 6 table), as transcribed into
/// `server/data/thesis-results-2012.csv`.
pub const CSV: &str = include_str!("../../data/thesis-results-2012.csv");

/// GPUs the thesis tested but printed no numbers for: the shaders of every parallax technique
/// failed to compile on them (its section "Pokračovanie a možné rozšírenia", after chapter 6;
/// the author suspected their older drivers).
pub const NOT_COMPILED: [&str; 2] = ["GeForce 6100", "Radeon X1650 Pro"];

/// Scenes the thesis measured: its five, numbered as in the catalogue. A scene added to the
/// suite later has no 2012 numbers, so this stays five whatever the catalogue holds.
pub const THESIS_SCENES: usize = 5;

/// One GPU of the thesis's table.
#[derive(Debug, Clone, PartialEq)]
pub struct ThesisGpu {
    pub gpu: String,
    pub gpu_clock_mhz: Option<f64>,
    pub shader_clock_mhz: Option<f64>,
    pub pipelines: Option<f64>,
    pub directx: String,
    pub opengl: String,
    pub released: String,
    /// FPS of scenes 1–5; `None` where the thesis printed no value.
    pub fps: [Option<f64>; THESIS_SCENES],
    pub note: String,
}

/// Parses the embedded CSV (header names, not positions, pick the columns).
pub fn thesis_rows() -> Vec<ThesisGpu> {
    let rows = parse_csv(CSV);
    let Some((header, data)) = rows.split_first() else {
        return Vec::new();
    };
    let col = |name: &str| header.iter().position(|h| h == name);
    let get = |row: &[String], name: &str| -> String {
        col(name)
            .and_then(|i| row.get(i))
            .cloned()
            .unwrap_or_default()
    };
    let num = |row: &[String], name: &str| get(row, name).trim().parse::<f64>().ok();
    data.iter()
        .filter(|r| r.iter().any(|f| !f.is_empty()))
        .map(|r| ThesisGpu {
            gpu: get(r, "gpu"),
            gpu_clock_mhz: num(r, "gpu_clock_mhz"),
            shader_clock_mhz: num(r, "shader_clock_mhz"),
            pipelines: num(r, "pipelines"),
            directx: get(r, "directx"),
            opengl: get(r, "opengl"),
            released: get(r, "released"),
            fps: std::array::from_fn(|i| num(r, &format!("scene{}_fps", i + 1))),
            note: get(r, "note"),
        })
        .collect()
}

/// What the page shows: the thesis's rows (embedded, so nothing is queried) and its notes.
pub struct ReferenceData {
    pub params: Params,
    pub rows: Vec<ThesisGpu>,
    /// Notes of the transcription, shown as footnotes so the table stays narrow.
    pub notes: Vec<String>,
}

pub fn load(params: Params) -> ReferenceData {
    let rows = thesis_rows();
    let notes = rows
        .iter()
        .map(|r| r.note.clone())
        .filter(|n| !n.is_empty())
        .collect();
    ReferenceData {
        params,
        rows,
        notes,
    }
}

pub fn export(d: &ReferenceData) -> Table {
    let scene_columns: Vec<String> = (1..=THESIS_SCENES)
        .map(|n| format!("scene{n}_fps"))
        .collect();
    let mut columns = vec![
        "gpu",
        "gpu_clock_mhz",
        "shader_clock_mhz",
        "pipelines",
        "directx",
        "opengl",
        "released",
    ];
    columns.extend(scene_columns.iter().map(String::as_str));
    columns.push("note");
    let mut t = Table::new("thesis-results-2012", &columns);
    for r in &d.rows {
        let mut row: Vec<Cell> = vec![
            r.gpu.as_str().into(),
            r.gpu_clock_mhz.into(),
            r.shader_clock_mhz.into(),
            r.pipelines.into(),
            r.directx.as_str().into(),
            r.opengl.as_str().into(),
            r.released.as_str().into(),
        ];
        row.extend(r.fps.iter().map(|v| Cell::Num(*v)));
        row.push(r.note.as_str().into());
        t.rows.push(row);
    }
    t
}

fn slug(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

fn opt(v: Option<f64>) -> Markup {
    html! { @if let Some(v) = v { (v) } @else { "–" } }
}

/// The thesis's chart of scene `i` (0-based), fastest first.
fn thesis_chart(rows: &[ThesisGpu], i: usize) -> Markup {
    let n = i + 1;
    let mut with: Vec<&ThesisGpu> = rows.iter().filter(|r| r.fps[i].is_some()).collect();
    with.sort_by(|a, b| b.fps[i].unwrap_or(0.0).total_cmp(&a.fps[i].unwrap_or(0.0)));
    bar_chart(&BarChart {
        id: format!("chart-thesis-{n}"),
        title: format!(
            "2012 thesis, scene {n}: FPS (measured in 2012 by the original application)"
        ),
        axis_label: "frames per second (FPS) — 2012 measurement".to_owned(),
        bars: with
            .iter()
            .map(|r| Bar::fps(&r.gpu, &slug(&r.gpu), None, r.fps[i].unwrap_or(0.0)))
            .collect(),
        caption: Some(format!(
            "Results of scene {n} in FPS, as printed in the thesis (2012)."
        )),
        log: false,
    })
}

pub async fn page(RawQuery(q): RawQuery) -> Result<Response> {
    let data = load(Params::parse(q.as_deref()));
    if data.params.format() != Format::Html {
        return Ok(export(&data).response(data.params.format()));
    }
    Ok(layout::page("Thesis results, 2012", Nav::Reference, &render(&data)).into_response())
}

/// The HTML of the page: a banner on where the numbers come from, the table, the five charts.
pub fn render(d: &ReferenceData) -> Markup {
    let charts: Vec<Markup> = (0..THESIS_SCENES)
        .map(|i| thesis_chart(&d.rows, i))
        .collect();
    html! {
        h1 { "Thesis results, 2012" }
        div.banner.reference role="note" {
            strong { "Measured in 2012 by the original application, FPS only." }
            " These are the numbers printed in chapter 6 of "
            em { "Měření výkonnosti OpenGL" } " (Rehorčík, Brno University of Technology, 2012), "
            "read off the application's on-screen FPS counter. Chapter 6 does not give the size; "
            "the application opens a fixed 700 × 700 window (chapter 5, which asks not to resize "
            "it so that tests stay comparable), so they are taken to be at 700×700. The "
            "application stored nothing and averaged nothing, so the thesis itself calls the high "
            "values indicative: they fluctuated by hundreds of FPS. There is no error estimate, "
            "and these numbers are never mixed with the live results on the other pages."
        }
        (layout::export_links("/reference/thesis-2012", &d.params))
        (thesis_table(d))
        @if !d.notes.is_empty() {
            ol.notes {
                @for (i, n) in d.notes.iter().enumerate() {
                    li id={ "note-" (i + 1) } { (n) }
                }
            }
        }
        h2 id="not-compiled" { "GPUs the thesis could not measure" }
        p {
            "On " @for (i, gpu) in NOT_COMPILED.iter().enumerate() {
                @if i > 0 { " and " } strong.gpu-name { (gpu) }
            }
            " the shaders of the parallax techniques did not compile, so the thesis printed no "
            "numbers for them (section “Pokračovanie a možné rozšírenia”, after chapter 6; the "
            "author suspected their older drivers). Its application did not check whether a shader "
            "compiled, which the thesis notes it should have; the agent reports such a scene as "
            code { "compile_failed" } ", with the driver's log."
        }
        h2 { "The thesis's five charts" }
        p.note { "Redrawn from the table above, fastest first. Measured in 2012, FPS only, no error bars." }
        @for chart in &charts { (chart) }
        p { a href="/" { "Live results of this server →" } }
    }
}

fn thesis_table(d: &ReferenceData) -> Markup {
    html! {
        div.table-wrap { table.results.thesis {
            thead { tr {
                th { "GPU" }
                th.num { "GPU clock" br; span.unit { "MHz" } }
                th.num { "shader clock" br; span.unit { "MHz" } }
                th.num { "pipelines" }
                th { "DirectX" }
                th { "OpenGL" }
                th { "released" }
                @for n in 1..=THESIS_SCENES { th.num { "scene " (n) br; span.unit { "FPS" } } }
            } }
            tbody {
                @for r in &d.rows {
                    tr {
                        td.gpu-name {
                            (r.gpu)
                            @if let Some(i) = d.notes.iter().position(|n| *n == r.note) {
                                sup { a href={ "#note-" (i + 1) } { "[" (i + 1) "]" } }
                            }
                        }
                        td.num { (opt(r.gpu_clock_mhz)) }
                        td.num { (opt(r.shader_clock_mhz)) }
                        td.num { (opt(r.pipelines)) }
                        td { (r.directx) }
                        td { (r.opengl) }
                        td { (r.released) }
                        @for v in &r.fps { td.num { (opt(*v)) } }
                    }
                }
            }
        } }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_csv_has_the_thesis_numbers() {
        let rows = thesis_rows();
        assert_eq!(rows.len(), 13);
        let gtx480 = rows.iter().find(|r| r.gpu == "Geforce GTX 480").unwrap();
        assert_eq!(
            gtx480.fps,
            [
                Some(25.0),
                Some(2800.0),
                Some(1900.0),
                Some(1800.0),
                Some(280.0)
            ]
        );
        assert_eq!(gtx480.shader_clock_mhz, Some(1401.0));
        let broken = rows
            .iter()
            .find(|r| r.gpu == "Geforce 8600M GT malfunctioning")
            .unwrap();
        assert_eq!(broken.fps, [None; 5]);
        assert!(broken.note.contains("475/950"));
    }

    #[test]
    fn the_page_names_the_gpus_that_failed_and_where_the_size_comes_from() {
        let html = render(&load(Params::parse(None))).into_string();
        for gpu in ["GeForce 6100", "Radeon X1650 Pro"] {
            assert!(html.contains(gpu), "{gpu} not on the page");
        }
        assert!(html.contains("did not compile"));
        // Chapter 6 gives no size: the page says where 700×700 comes from.
        assert!(html.contains("Chapter 6 does not give the size"));
        assert!(html.contains("fixed 700 × 700 window (chapter 5"));
        assert!(!html.contains("FPS counter at 700×700"));
    }

    #[test]
    fn slugs_are_url_safe() {
        assert_eq!(slug("Geforce GTX 480"), "geforce-gtx-480");
        assert_eq!(
            slug("(unattributed second set) x"),
            "unattributed-second-set-x"
        );
    }
}
