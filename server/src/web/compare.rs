//! `/compare?gpu=A&gpu=B[&gpu=C…]`: GPUs side by side per scene, with ratios to the first.

use super::charts::{bar_chart, fmt_sig, fps_note, Bar, BarChart};
use super::layout::{self, num, Nav};
use super::params::{Format, Params};
use super::table::Table;
use super::{Result, WebError};
use crate::db::pages::{self, Gpu, SummaryRow};
use crate::AppState;
use axum::extract::{RawQuery, State};
use axum::response::{IntoResponse, Response};
use maud::{html, Markup};

/// More GPUs than this in one comparison stop being "side by side".
pub const MAX_GPUS: usize = 12;

fn ratio_text(r: Option<f64>) -> String {
    match r {
        Some(r) => format!("×{}", fmt_sig(r)),
        None => "–".to_owned(),
    }
}

fn chooser(all: &[Gpu], chosen: &[Gpu]) -> Markup {
    html! {
        form.filters.chooser method="get" action="/compare" {
            label {
                "GPUs to compare (hold Ctrl or Shift to pick several; the first one in the list is the baseline, ratios are to it) "
                select name="gpu" multiple size=(all.len().clamp(2, 12)) {
                    @for g in all {
                        option value=(g.slug) selected[chosen.iter().any(|c| c.id == g.id)] {
                            (g.name) " (" (g.runs) " runs)"
                        }
                    }
                }
            }
            button type="submit" { "Compare" }
        }
    }
}

pub async fn page(State(state): State<AppState>, RawQuery(q): RawQuery) -> Result<Response> {
    let params = Params::parse(q.as_deref());
    let mut slugs: Vec<&str> = Vec::new();
    for s in params.all("gpu") {
        if !slugs.contains(&s) {
            slugs.push(s);
        }
    }
    if slugs.len() > MAX_GPUS {
        return Err(WebError::BadRequest(format!(
            "At most {MAX_GPUS} GPUs can be compared at once."
        )));
    }
    let mut gpus: Vec<Gpu> = Vec::new();
    for s in &slugs {
        match pages::gpu_by_slug(&state.db, s).await? {
            Some(g) => gpus.push(g),
            None => {
                return Err(WebError::NotFound(format!(
                    "No GPU “{s}” has submitted results."
                )))
            }
        }
    }
    let ids: Vec<i64> = gpus.iter().map(|g| g.id).collect();
    let summary = pages::gpus_summary(&state.db, &ids).await?;
    let suites_all = pages::suites(&state.db).await?;
    // Suites where every chosen GPU has results come first: those compare best.
    let count = |suite: &str| {
        let mut c: Vec<i64> = summary
            .iter()
            .filter(|r| r.suite_version == suite)
            .map(|r| r.gpu_id)
            .collect();
        c.sort_unstable();
        c.dedup();
        c.len()
    };
    let mut suites: Vec<pages::Suite> = suites_all
        .into_iter()
        .filter(|s| count(&s.suite_version) > 0)
        .collect();
    suites.sort_by_key(|s| std::cmp::Reverse(count(&s.suite_version) == gpus.len()));
    let suite = layout::pick_suite(&suites, params.get("suite"));
    let cell = |gpu: &Gpu, scene: i64| -> Option<&SummaryRow> {
        summary.iter().find(|r| {
            r.gpu_id == gpu.id
                && r.summary.scene == scene
                && suite.is_some_and(|s| s.suite_version == r.suite_version)
        })
    };
    let fps = |gpu: &Gpu, scene: i64| cell(gpu, scene).and_then(|c| c.summary.median_fps);
    let ratio =
        |gpu: &Gpu, scene: i64| match (gpus.first().and_then(|b| fps(b, scene)), fps(gpu, scene)) {
            (Some(base), Some(v)) if base > 0.0 => Some(v / base),
            _ => None,
        };

    if params.format() != Format::Html {
        let mut t = Table::new(
            "glperf-compare",
            &[
                "scene",
                "gpu",
                "slug",
                "suite_version",
                "runs",
                "median_fps",
                "q1_fps",
                "q3_fps",
                "ratio_to_first",
            ],
        );
        for n in 1..=5i64 {
            for g in &gpus {
                let c = cell(g, n);
                t.rows.push(vec![
                    n.into(),
                    g.name.as_str().into(),
                    g.slug.as_str().into(),
                    suite
                        .map(|s| s.suite_version.clone())
                        .unwrap_or_default()
                        .into(),
                    c.map_or(0, |c| c.summary.runs).into(),
                    c.and_then(|c| c.summary.median_fps).into(),
                    c.and_then(|c| c.summary.q1_fps).into(),
                    c.and_then(|c| c.summary.q3_fps).into(),
                    ratio(g, n).into(),
                ]);
            }
        }
        return Ok(t.response(params.format()));
    }

    let all = pages::gpus(&state.db).await?;
    if gpus.len() < 2 {
        let body = html! {
            h1 { "Compare GPUs" }
            @if all.is_empty() {
                (layout::how_to_submit())
            } @else {
                p.lede { "Choose two or more GPUs. Each scene is shown side by side, with the ratio of each GPU's median FPS to the first one's." }
                (chooser(&all, &gpus))
            }
        };
        return Ok(layout::page("Compare GPUs", Nav::Compare, &body).into_response());
    }
    // Geometric mean of the ratios over the scenes both GPUs measured: one number per GPU that
    // weights a 2× gain in a slow scene like a 2× gain in a fast one.
    let geomean = |g: &Gpu| {
        let rs: Vec<f64> = (1..=5).filter_map(|n| ratio(g, n)).collect();
        (!rs.is_empty()).then(|| (rs.iter().map(|r| r.ln()).sum::<f64>() / rs.len() as f64).exp())
    };
    let names: Vec<&str> = gpus.iter().map(|g| g.name.as_str()).collect();
    let body = html! {
        h1 { "Compare: " (names.join(" · ")) }
        form.filters method="get" action="/compare" {
            @for g in &gpus { input type="hidden" name="gpu" value=(g.slug); }
            @if let Some(s) = suite { (layout::suite_select(&suites, &s.suite_version)) }
            button type="submit" { "Apply" }
        }
        @if suite.is_none() {
            p.empty { "None of these GPUs has results yet." }
        }
        (layout::export_links("/compare", &params))
        div.table-wrap { table.results.compare {
            thead { tr {
                th { "scene" }
                @for (i, g) in gpus.iter().enumerate() {
                    th.num { a href={ "/gpus/" (g.slug) } { (g.name) } @if i == 0 { br; span.unit { "baseline" } } }
                }
            } }
            tbody {
                @for n in 1..=5i64 {
                    tr data-scene=(n) {
                        td { a href={ "/scenes/" (n) } { (layout::scene_title(n as u8)) } }
                        @for (i, g) in gpus.iter().enumerate() {
                            @let c = cell(g, n);
                            td.num data-gpu=(g.slug) {
                                @match c {
                                    Some(c) if c.summary.median_fps.is_some() => {
                                        strong { (num(c.summary.median_fps)) } " FPS"
                                        br; span.spread { (num(c.summary.q1_fps)) "–" (num(c.summary.q3_fps)) } " " span.n { "n=" (c.summary.runs) }
                                    }
                                    Some(c) => {
                                        a.failed href={ "/gpus/" (g.slug) "#failures" } { "failed ×" (c.summary.failed_runs) }
                                    }
                                    None => { "not measured" }
                                }
                                @if i > 0 { br; span.ratio { (ratio_text(ratio(g, n))) } }
                            }
                        }
                    }
                }
                tr.geomean {
                    td { "geometric mean of ratios" }
                    @for (i, g) in gpus.iter().enumerate() {
                        td.num { @if i == 0 { "×1" } @else { (ratio_text(geomean(g))) } }
                    }
                }
            }
        } }
        h2 { "Side by side per scene" }
        @for n in 1..=5i64 {
            @let bars: Vec<Bar> = gpus.iter().filter_map(|g| {
                let c = cell(g, n)?;
                let v = c.summary.median_fps?;
                let mut note = fps_note(v);
                if let Some(r) = ratio(g, n).filter(|_| g.id != gpus[0].id) {
                    note = format!("{note} ({})", ratio_text(Some(r)));
                }
                Some(Bar {
                    label: g.name.clone(),
                    key: g.slug.clone(),
                    href: Some(format!("/gpus/{}", g.slug)),
                    value: v,
                    low: c.summary.q1_fps,
                    high: c.summary.q3_fps,
                    marked: false,
                    note,
                })
            }).collect();
            (bar_chart(&BarChart {
                id: format!("chart-scene-{n}"),
                title: layout::scene_title(n as u8),
                axis_label: "frames per second (FPS), higher is better".to_owned(),
                bars,
                caption: None,
            }))
        }
        details {
            summary { "Change the GPUs" }
            (chooser(&all, &gpus))
        }
    };
    Ok(layout::page("Compare GPUs", Nav::Compare, &body).into_response())
}
