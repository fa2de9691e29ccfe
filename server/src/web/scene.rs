//! `/scenes/{n}`: what scene n uses, its chart across every GPU, and how the measurement error
//! of each GPU fell with run time.

use super::charts::{
    bar_chart, fmt_percent, fps_note, quantile, xy_chart, Axis, Bar, BarChart, Mark, Series,
    XyChart,
};
use super::layout::{self, num, Nav, SCENES};
use super::params::{Format, Params};
use super::table::{summary_cells, Cell, Table, SUMMARY_COLUMNS};
use super::{Result, WebError};
use crate::db::pages::{self, StoredRun, SummaryRow};
use crate::AppState;
use axum::extract::{Path, RawQuery, State};
use axum::response::{IntoResponse, Response};
use glperf_shared::{ErrorPoint, QualityPoint};
use maud::{html, Markup};

/// Lines in the error-against-time chart when the visitor did not choose GPUs: more would not be
/// legible.
pub const ERROR_LINES: usize = 12;

pub fn parse_scene(n: &str) -> Result<u8> {
    n.parse::<u8>()
        .ok()
        .filter(|n| (1..=5).contains(n))
        .ok_or_else(|| {
            WebError::NotFound(format!(
                "There is no scene “{n}”: the suite has scenes 1 to 5."
            ))
        })
}

pub fn spec_row(n: u8) -> Markup {
    let s = SCENES[usize::from(n) - 1];
    html! {
        table.spec {
            thead { tr {
                th { "scene" } th { "point lights" } th { "specular" } th { "bump" }
                th { "parallax technique" } th { "self-shadowing" } th { "extra geometry" }
            } }
            tbody { tr {
                td { (s.n) } td { (s.lights) } td { (s.specular) } td { (s.bump) }
                td { (s.parallax) } td { (s.shadows) } td { (s.geometry) }
            } }
        }
    }
}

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
                "{}: {} s, {} frames, ±{} ",
                s.name,
                super::charts::fmt_sig(p.t_s),
                p.frames,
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

fn export(rows: &[SummaryRow], n: u8) -> Table {
    let columns: Vec<&str> = ["gpu", "slug", "vendor", "software"]
        .into_iter()
        .chain(SUMMARY_COLUMNS)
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
        t.rows.push(row);
    }
    t
}

/// One technique's image error against its cost on each of `gpus` (their newest quality sweep),
/// one line per GPU through its layer counts, with links to the other techniques.
async fn quality_across_gpus(
    state: &AppState,
    gpus: &[&SummaryRow],
    n: u8,
    technique: &str,
) -> Result<Markup> {
    let mut techniques: Vec<String> = Vec::new();
    let mut series = Vec::new();
    for g in gpus {
        let Some(stored) = pages::latest_quality_run(&state.db, g.gpu_id).await? else {
            continue;
        };
        let Some(report) = &stored.run.quality else {
            continue;
        };
        let mut pts: Vec<&QualityPoint> = report.points.iter().filter(|p| p.scene == n).collect();
        techniques.extend(pts.iter().map(|p| p.technique.clone()));
        pts.retain(|p| p.technique == technique);
        pts.sort_by_key(|p| p.layers);
        if pts.is_empty() {
            continue;
        }
        let mut s = Series::new(g.name.clone(), g.slug.clone(), Mark::Line);
        for p in pts {
            s.points.push((p.gpu_ms, p.rmse));
            s.x_err.push(p.gpu_ms_ci95.unwrap_or(0.0));
            s.labels.push(format!(
                "{}: {} {}: {} ms, RMSE {}",
                g.name,
                p.technique,
                p.layers.map(|l| format!("{l} layers")).unwrap_or_default(),
                super::charts::fmt_sig(p.gpu_ms),
                super::charts::fmt_sig(p.rmse)
            ));
        }
        series.push(s);
    }
    techniques.sort();
    techniques.dedup();
    if series.is_empty() && techniques.is_empty() {
        return Ok(html! {
            p.note {
                "None of the GPUs shown here has submitted a quality sweep for this scene ("
                code { "glperf-agent quality" } ")."
            }
        });
    }
    Ok(html! {
        p.note {
            "Technique: "
            @for (i, t) in techniques.iter().enumerate() {
                @if i > 0 { " · " }
                @if t == technique { strong { (t) } }
                @else { a href={ "/scenes/" (n) "?technique=" (super::params::encode(t)) } { (t) } }
            }
        }
        (xy_chart(&XyChart {
            id: "chart-quality-gpus".to_owned(),
            title: format!("Scene {n}, {technique}: image error against ms per frame, per GPU"),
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
    })
}

pub async fn page(
    State(state): State<AppState>,
    Path(n): Path<String>,
    RawQuery(q): RawQuery,
) -> Result<Response> {
    let n = parse_scene(&n)?;
    let params = Params::parse(q.as_deref());
    let suites = pages::suites(&state.db).await?;
    let title = format!("Scene {n}");
    let Some(suite) = layout::pick_suite(&suites, params.get("suite")) else {
        if params.format() != Format::Html {
            return Ok(export(&[], n).response(params.format()));
        }
        return Ok(layout::page(
            &title,
            Nav::Scene(n),
            &html! { h1 { (layout::scene_title(n)) } (spec_row(n)) (layout::how_to_submit()) },
        )
        .into_response());
    };
    let rows = pages::scene_summary(&state.db, &suite.suite_version, n).await?;
    if params.format() != Format::Html {
        return Ok(export(&rows, n).response(params.format()));
    }
    let measured: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.summary.median_fps.is_some())
        .collect();
    let best = measured.first().and_then(|r| r.summary.median_fps);
    let bars: Vec<Bar> = measured
        .iter()
        .map(|r| {
            let fps = r.summary.median_fps.unwrap_or(0.0);
            Bar {
                label: r.name.clone(),
                key: r.slug.clone(),
                href: Some(format!("/gpus/{}", r.slug)),
                value: fps,
                low: r.summary.q1_fps,
                high: r.summary.q3_fps,
                marked: Some(fps) == best,
                note: fps_note(fps),
            }
        })
        .collect();

    // GPUs of the error chart: those asked for, else the ones with the most runs.
    let asked = params.all("gpu");
    let mut chosen: Vec<&SummaryRow> = if asked.is_empty() {
        let mut by_runs = measured.clone();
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
    let ids: Vec<i64> = chosen.iter().map(|r| r.gpu_id).collect();
    let runs = pages::latest_ok_runs(&state.db, &ids, &suite.suite_version, n).await?;
    let lines: Vec<(String, String, Vec<ErrorPoint>)> = chosen
        .iter()
        .filter_map(|r| {
            let run = runs.iter().find(|x| x.gpu.id == r.gpu_id)?;
            Some((r.name.clone(), r.slug.clone(), points_of(run, n)))
        })
        .collect();

    let frames = super::images::load_scene(&state, &suite.suite_version, n, &params).await?;

    let technique = params.get("technique").unwrap_or("pom");
    let quality = quality_across_gpus(&state, &chosen, n, technique).await?;

    let body = html! {
        h1 { (layout::scene_title(n)) }
        h2 { "What the scene uses" }
        (super::images::beside_spec(&spec_row(n), &frames))
        form.filters method="get" action={ "/scenes/" (n) } {
            (layout::suite_select(&suites, &suite.suite_version))
            button type="submit" { "Apply" }
        }
        @if measured.is_empty() {
            p.empty { "No GPU has measured this scene in this suite version yet." }
        }
        (bar_chart(&BarChart {
            id: format!("chart-scene-{n}"),
            title: format!("Scene {n} across {} GPUs", measured.len()),
            axis_label: "frames per second (FPS), higher is better".to_owned(),
            bars,
            caption: Some("Bars: median FPS across runs; whiskers: interquartile range. ★ fastest.".to_owned()),
        }))
        h2 id="frames" { "What it looks like on each driver" }
        (super::images::scene_differences(n, &frames))
        h2 { "Error against run time" }
        @if lines.len() < measured.len() {
            p.note {
                "Showing " (lines.len()) " of " (measured.len()) " GPUs (those with the most runs). "
                "Choose others with " code { "?gpu=SLUG&gpu=SLUG" } "."
            }
        }
        (error_chart("chart-error", format!("Scene {n}: relative 95% error against run time"), lines))
        h2 { "Image error against cost across GPUs" }
        (quality)
        h2 { "Results" }
        (layout::export_links(&format!("/scenes/{n}"), &params))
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
                } }
                tbody {
                    @for r in &rows {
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
                        }
                    }
                }
            }
        }
    };
    Ok(layout::page(&title, Nav::Scene(n), &body).into_response())
}
