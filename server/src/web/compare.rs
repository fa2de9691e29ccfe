//! `/compare?gpu=A&gpu=B[&gpu=C…]`: GPUs side by side per scene, with each GPU's ratio to the
//! first and the ratio's 95% interval from the runs of both, saying when two GPUs cannot be told
//! apart.

use super::charts::{bar_chart, fps_note, Bar, BarChart};
use super::components::bars::{log_scale, scale_switch};
use super::components::format::{ci_text, count, num, ratio_text};
use super::layout::{self, Nav};
use super::params::Params;
use super::table::Table;
use super::{answer, Result, WebError};
use crate::db::derived;
use crate::db::pages::{self, Gpu, Suite, SummaryRow};
use crate::db::Store;
use crate::stats::{self, RatioCi};
use crate::AppState;
use axum::extract::{RawQuery, State};
use axum::response::Response;
use glperf_shared::scenes;
use maud::{html, Markup};
use std::collections::BTreeMap;

/// More GPUs than this in one comparison stop being "side by side".
pub const MAX_GPUS: usize = 12;

/// Everything the compare page shows.
pub struct CompareData {
    params: Params,
    /// Every GPU, for the chooser.
    all: Vec<Gpu>,
    /// The GPUs compared, baseline first.
    gpus: Vec<Gpu>,
    suites: Vec<Suite>,
    suite: Option<Suite>,
    /// Summary cells of the chosen GPUs in the suite shown.
    cells: Vec<SummaryRow>,
    /// FPS of every measured run, per (GPU id, scene), in the suite shown.
    fps: BTreeMap<(i64, i64), Vec<f64>>,
}

impl CompareData {
    fn cell(&self, gpu: &Gpu, scene: i64) -> Option<&SummaryRow> {
        self.cells
            .iter()
            .find(|r| r.gpu_id == gpu.id && r.summary.scene == scene)
    }

    fn median(&self, gpu: &Gpu, scene: i64) -> Option<f64> {
        self.cell(gpu, scene).and_then(|c| c.summary.median_fps)
    }

    /// Ratio of `gpu`'s median FPS to the baseline's.
    fn ratio(&self, gpu: &Gpu, scene: i64) -> Option<f64> {
        let base = self.gpus.first().and_then(|b| self.median(b, scene))?;
        let v = self.median(gpu, scene)?;
        (base > 0.0).then(|| v / base)
    }

    /// The ratio with its 95% interval: the interval's width from both GPUs' runs (Welch on log
    /// FPS, [`stats::ratio_ci`]), around the ratio of medians the page shows. `None` when
    /// either GPU has fewer than two runs of the scene.
    fn ratio_ci(&self, gpu: &Gpu, scene: i64) -> Option<RatioCi> {
        let base = self.gpus.first()?;
        let a = self.fps.get(&(base.id, scene))?;
        let b = self.fps.get(&(gpu.id, scene))?;
        Some(stats::ratio_ci(a, b)?.around(self.ratio(gpu, scene)?))
    }

    /// Geometric mean of the ratios over the scenes both GPUs measured: one number per GPU that
    /// weights a 2× gain in a slow scene like a 2× gain in a fast one.
    fn geomean(&self, gpu: &Gpu) -> Option<f64> {
        let rs: Vec<f64> = scenes::ids()
            .filter_map(|n| self.ratio(gpu, i64::from(n)))
            .collect();
        (!rs.is_empty()).then(|| (rs.iter().map(|r| r.ln()).sum::<f64>() / rs.len() as f64).exp())
    }
}

/// The GPUs a query names, each once, in order: 400 beyond [`MAX_GPUS`], 404 for an unknown one.
async fn chosen_gpus(db: &Store, params: &Params) -> Result<Vec<Gpu>> {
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
    let mut gpus = Vec::new();
    for s in slugs {
        gpus.push(
            pages::gpu_by_slug(db, s).await?.ok_or_else(|| {
                WebError::NotFound(format!("No GPU “{s}” has submitted results."))
            })?,
        );
    }
    Ok(gpus)
}

/// The only queries of the compare page: the GPUs, their summaries, their runs' FPS.
pub async fn load(db: &Store, params: Params) -> Result<CompareData> {
    let gpus = chosen_gpus(db, &params).await?;
    let ids: Vec<i64> = gpus.iter().map(|g| g.id).collect();
    let summary = pages::gpus_summary(db, &ids).await?;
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
    let mut suites: Vec<Suite> = pages::suites(db)
        .await?
        .into_iter()
        .filter(|s| count(&s.suite_version) > 0)
        .collect();
    suites.sort_by_key(|s| std::cmp::Reverse(count(&s.suite_version) == gpus.len()));
    let suite = layout::pick_suite(&suites, params.get("suite")).cloned();
    let in_suite = |v: &str| suite.as_ref().is_some_and(|s| s.suite_version == v);
    let mut fps: BTreeMap<(i64, i64), Vec<f64>> = BTreeMap::new();
    for g in &gpus {
        for r in derived::gpu_results(db, g.id).await? {
            if r.ok() && in_suite(&r.suite_version) {
                fps.entry((g.id, r.scene)).or_default().push(r.fps);
            }
        }
    }
    let cells = summary
        .into_iter()
        .filter(|r| in_suite(&r.suite_version))
        .collect();
    Ok(CompareData {
        all: pages::gpus(db).await?,
        params,
        gpus,
        suites,
        suite,
        cells,
        fps,
    })
}

pub async fn page(State(state): State<AppState>, RawQuery(q): RawQuery) -> Result<Response> {
    let data = load(&state.db, Params::parse(q.as_deref())).await?;
    Ok(answer(
        data.params.format(),
        || export(&data),
        || layout::page("Compare GPUs", Nav::Compare, &render(&data)),
    ))
}

/// One row per scene × GPU, with the ratio to the first GPU and its interval.
pub fn export(d: &CompareData) -> Table {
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
            "ratio_ci_low",
            "ratio_ci_high",
            "distinguishable",
        ],
    );
    let suite = d
        .suite
        .as_ref()
        .map(|s| s.suite_version.clone())
        .unwrap_or_default();
    for n in scenes::ids().map(i64::from) {
        for g in &d.gpus {
            let c = d.cell(g, n);
            let ci = d.ratio_ci(g, n).filter(|_| g.id != d.gpus[0].id);
            t.rows.push(vec![
                n.into(),
                g.name.as_str().into(),
                g.slug.as_str().into(),
                suite.as_str().into(),
                c.map_or(0, |c| c.summary.runs).into(),
                c.and_then(|c| c.summary.median_fps).into(),
                c.and_then(|c| c.summary.q1_fps).into(),
                c.and_then(|c| c.summary.q3_fps).into(),
                d.ratio(g, n).into(),
                ci.map(|r| r.low).into(),
                ci.map(|r| r.high).into(),
                ci.map_or(String::new(), |r| r.distinguishable().to_string())
                    .into(),
            ]);
        }
    }
    t
}

fn chooser(all: &[Gpu], chosen: &[Gpu]) -> Markup {
    html! {
        form.filters.chooser method="get" action="/compare" {
            label {
                "GPUs to compare (hold Ctrl or Shift to pick several; the first one in the list is the baseline, ratios are to it) "
                select name="gpu" multiple size=(all.len().clamp(2, 12)) {
                    @for g in all {
                        option value=(g.slug) selected[chosen.iter().any(|c| c.id == g.id)] {
                            (g.name) " (" (count(g.runs, "run")) ")"
                        }
                    }
                }
            }
            button type="submit" { "Compare" }
        }
    }
}

/// The ratio of one GPU to the baseline, its interval, and whether the two can be told apart.
fn ratio_cell(d: &CompareData, g: &Gpu, n: i64) -> Markup {
    let ci = d.ratio_ci(g, n);
    html! {
        br; span.ratio { (ratio_text(d.ratio(g, n))) }
        @if let Some(r) = ci {
            br; span.spread.ci { (ci_text(&r)) }
            @if !r.distinguishable() { br; span.indistinct { "not distinguishable" } }
        } @else if d.ratio(g, n).is_some() {
            br; span.spread { "no interval (fewer than 2 runs)" }
        }
    }
}

/// The HTML of the compare page.
pub fn render(d: &CompareData) -> Markup {
    if d.gpus.len() < 2 {
        return html! {
            h1 { "Compare GPUs" }
            @if d.all.is_empty() {
                (layout::how_to_submit())
            } @else {
                p.lede { "Choose two or more GPUs. Each scene is shown side by side, with the ratio of each GPU's median FPS to the first one's and its 95% interval." }
                (chooser(&d.all, &d.gpus))
            }
        };
    }
    let names: Vec<&str> = d.gpus.iter().map(|g| g.name.as_str()).collect();
    let charts: Vec<(i64, Vec<Bar>)> = scenes::ids()
        .map(|n| (i64::from(n), scene_bars(d, i64::from(n))))
        .collect();
    let all_bars: Vec<&[Bar]> = charts.iter().map(|(_, b)| b.as_slice()).collect();
    html! {
        h1 { "Compare: " (names.join(" · ")) }
        form.filters method="get" action="/compare" {
            @for g in &d.gpus { input type="hidden" name="gpu" value=(g.slug); }
            @if let Some(s) = &d.suite { (layout::suite_select(&d.suites, &s.suite_version)) }
            @if let Some(v) = d.params.get("scale") { input type="hidden" name="scale" value=(v); }
            button type="submit" { "Apply" }
        }
        @if d.suite.is_none() {
            p.empty { "None of these GPUs has results yet." }
        }
        p.note {
            "Ratios are of median FPS, to the first GPU. Their 95% interval comes from the runs of both "
            "GPUs (Welch's t on log FPS); where it contains ×1 the two GPUs are not distinguishable in that scene."
        }
        (layout::export_links("/compare", &d.params))
        (compare_table(d))
        h2 { "Side by side per scene" }
        (scale_switch("/compare", &d.params, &all_bars))
        @for (n, bars) in charts {
            (bar_chart(&BarChart {
                id: format!("chart-scene-{n}"),
                title: layout::scene_title(n as u8),
                axis_label: "frames per second (FPS), higher is better".to_owned(),
                bars,
                caption: None,
                log: log_scale(&d.params),
            }))
        }
        details {
            summary { "Change the GPUs" }
            (chooser(&d.all, &d.gpus))
        }
    }
}

fn compare_table(d: &CompareData) -> Markup {
    html! {
        div.table-wrap { table.results.compare {
            thead { tr {
                th { "scene" }
                @for (i, g) in d.gpus.iter().enumerate() {
                    th.num { a href={ "/gpus/" (g.slug) } { (g.name) } @if i == 0 { br; span.unit { "baseline" } } }
                }
            } }
            tbody {
                @for n in scenes::ids().map(i64::from) {
                    tr data-scene=(n) {
                        td { a href={ "/scenes/" (n) } { (layout::scene_title(n as u8)) } }
                        @for (i, g) in d.gpus.iter().enumerate() {
                            td.num data-gpu=(g.slug) {
                                @match d.cell(g, n) {
                                    Some(c) if c.summary.median_fps.is_some() => {
                                        strong { (num(c.summary.median_fps)) } " FPS"
                                        br; span.spread { (num(c.summary.q1_fps)) "–" (num(c.summary.q3_fps)) } " " span.n { "n=" (c.summary.runs) }
                                    }
                                    Some(c) => {
                                        a.failed href={ "/gpus/" (g.slug) "#failures" } { "failed ×" (c.summary.failed_runs) }
                                    }
                                    None => { "not measured" }
                                }
                                @if i > 0 { (ratio_cell(d, g, n)) }
                            }
                        }
                    }
                }
                tr.geomean {
                    td { "geometric mean of ratios" }
                    @for (i, g) in d.gpus.iter().enumerate() {
                        td.num { @if i == 0 { "×1" } @else { (ratio_text(d.geomean(g))) } }
                    }
                }
            }
        } }
    }
}

/// The bars of scene `n`, in the order asked for (baseline first), each note with the ratio and
/// its interval.
fn scene_bars(d: &CompareData, n: i64) -> Vec<Bar> {
    d.gpus
        .iter()
        .filter_map(|g| {
            let c = d.cell(g, n)?;
            let v = c.summary.median_fps?;
            let mut note = fps_note(v);
            if g.id != d.gpus[0].id {
                if let Some(r) = d.ratio(g, n) {
                    note = match d.ratio_ci(g, n) {
                        Some(ci) => format!("{note} ({}, {})", ratio_text(Some(r)), ci_text(&ci)),
                        None => format!("{note} ({})", ratio_text(Some(r))),
                    };
                }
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
        })
        .collect()
}
