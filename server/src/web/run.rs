//! `/runs/{id}`: everything one run reported, a warning when the machine was busy, and its
//! error-against-time chart.

use super::components::busy::busy_warning;
use super::components::checks::check_section;
use super::components::error_chart::error_chart;
use super::components::format::{fmt_sig, minute, num};
use super::components::quality::quality_section;
use super::layout::{self, Nav};
use super::params::Params;
use super::table::Table;
use super::{answer, Result, WebError};
use crate::db::pages::{self, StoredRun};
use crate::db::Store;
use crate::AppState;
use axum::extract::{Path, RawQuery, State};
use axum::response::Response;
use glperf_shared::{Run, SceneStatus};
use maud::{html, Markup};
use std::collections::HashSet;

fn export(s: &StoredRun) -> Table {
    let mut t = Table::new(
        format!("glperf-run-{}", s.run.id),
        &[
            "run_id",
            "gpu",
            "suite_version",
            "scene",
            "status",
            "fps",
            "frames",
            "measured_s",
            "median_ms",
            "p1_ms",
            "p99_ms",
            "mean_ms",
            "ci95_ms",
            "rel_ci95",
            "effective_samples",
            "fps_1pct_low",
            "compile_ms",
            "timing_source",
            "image_sha256",
            "error",
        ],
    );
    for sc in &s.run.scenes {
        let f = sc.frame_ms.as_ref();
        t.rows.push(vec![
            s.run.id.to_string().into(),
            s.gpu.name.as_str().into(),
            s.run.suite_version.as_str().into(),
            i64::from(sc.scene).into(),
            sc.status.as_str().into(),
            sc.fps.into(),
            i64::try_from(sc.frames).unwrap_or(i64::MAX).into(),
            sc.measured_s.into(),
            f.map(|f| f.median).into(),
            f.map(|f| f.p1).into(),
            f.map(|f| f.p99).into(),
            f.map(|f| f.mean).into(),
            sc.ci95_ms.into(),
            sc.rel_ci95.into(),
            sc.effective_samples.into(),
            sc.fps_1pct_low.into(),
            sc.compile_ms.into(),
            sc.timing_source.as_str().into(),
            sc.image
                .as_ref()
                .map(|i| i.sha256.clone())
                .unwrap_or_default()
                .into(),
            sc.error.clone().unwrap_or_default().into(),
        ]);
    }
    t
}

/// What a run page shows: the stored run, and which of its frames the server has.
pub struct RunData {
    pub params: Params,
    pub stored: StoredRun,
    pub frames_stored: HashSet<String>,
}

/// The only queries of a run page.
pub async fn load(db: &Store, id: &str, params: Params) -> Result<RunData> {
    let stored = pages::run_by_id(db, id)
        .await?
        .ok_or_else(|| WebError::NotFound(format!("No run has the id “{id}”.")))?;
    let frames_stored = super::components::frames::load_run(db, &stored.run).await?;
    Ok(RunData {
        params,
        stored,
        frames_stored,
    })
}

pub async fn page(
    State(state): State<AppState>,
    Path(id): Path<String>,
    RawQuery(q): RawQuery,
) -> Result<Response> {
    let data = load(&state.db, &id, Params::parse(q.as_deref())).await?;
    Ok(answer(
        data.params.format(),
        || export(&data.stored),
        || {
            let title = format!("Run {}", data.stored.run.id);
            layout::page(&title, Nav::None, &render(&data))
        },
    ))
}

/// The HTML of a run page.
pub fn render(d: &RunData) -> Markup {
    let stored = &d.stored;
    let run = &stored.run;
    let lines = run
        .scenes
        .iter()
        .filter(|s| s.status == SceneStatus::Ok)
        .map(|s| {
            (
                format!("scene {}", s.scene),
                s.scene.to_string(),
                s.error_vs_time.clone(),
            )
        })
        .collect();
    html! {
        h1 { "Run " code { (run.id) } }
        p.lede {
            "On " a href={ "/gpus/" (stored.gpu.slug) } { (stored.gpu.name) }
            ", started " (minute(&run.started_at.to_rfc3339()))
            ", received " (minute(&stored.received_at))
            ", agent " (run.agent_version)
            ", suite " code { (layout::short_suite(&run.suite_version)) }
        }
        (busy_warning(run))
        div.two-col {
            section { h2 { "Machine" } (machine_table(stored)) }
            section { h2 { "Settings" } (settings_table(run)) }
        }
        h2 { "Frames" }
        (super::components::frames::run_frames(run, &d.frames_stored))
        h2 { "Scenes" }
        (layout::export_links(&format!("/runs/{}", run.id), &d.params))
        (scenes_table(run))
        @for s in run.scenes.iter().filter(|s| s.error.is_some()) {
            details.failure open {
                summary { "Scene " (s.scene) ": " (s.status.as_str().replace('_', " ")) }
                pre.log { (s.error.as_deref().unwrap_or("")) }
            }
        }
        h2 { "Error against run time" }
        (error_chart("chart-error", "Relative 95% error against run time, per scene".to_owned(), lines))
        @if run.check.is_some() {
            h2 { "Stability on extreme cases" }
            (check_section(Some(stored)))
        }
        @if run.quality.is_some() {
            h2 { "Image error against cost" }
            (quality_section(&stored.gpu, Some(stored)))
        }
    }
}

fn machine_table(stored: &StoredRun) -> Markup {
    let m = &stored.run.machine;
    html! {
        table.kv { tbody {
            tr { th { "GL_VENDOR" } td { (m.gl_vendor) } }
            tr { th { "GL_RENDERER" } td { code { (m.gl_renderer) } } }
            tr { th { "GL_VERSION" } td { code { (m.gl_version) } } }
            tr { th { "driver" } td { (stored.driver_version.as_deref().unwrap_or("–")) } }
            tr { th { "GLSL" } td { (m.glsl_version) } }
            tr { th { "context" } td { (m.context) } }
            tr { th { "OS" } td { (m.os) } }
            tr { th { "kernel" } td { (m.kernel) } }
            tr { th { "CPU" } td { (m.cpu) " (" (m.cpu_cores) " cores)" } }
            tr { th { "memory" } td { (m.memory_mb) " MB" } }
        } }
    }
}

fn settings_table(run: &Run) -> Markup {
    let st = &run.settings;
    html! {
        table.kv { tbody {
            tr { th { "render size" } td { (st.width) "×" (st.height) } }
            tr { th { "target relative error" } td { (fmt_sig(st.target_rel_error * 100.0)) "%" } }
            tr { th { "minimum time" } td { (fmt_sig(st.min_time_s)) " s" } }
            tr { th { "maximum time" } td { (fmt_sig(st.max_time_s)) " s" } }
            tr { th { "suite version" } td { code { (run.suite_version) } } }
        } }
    }
}

/// One row per scene: its statistics, timing source and frame hash.
fn scenes_table(run: &Run) -> Markup {
    html! {
        div.table-wrap { table.results.run-scenes {
            thead { tr {
                th { "scene" } th { "status" } th.num { "FPS" } th.num { "median ms" }
                th.num { "p1 ms" } th.num { "p99 ms" } th.num { "95% CI (ms)" } th.num { "rel. CI" }
                th.num { "frames" } th.num { "measured s" } th.num { "eff. samples" }
                th.num { "1% low FPS" } th.num { "compile ms" } th { "timing" } th { "image" }
            } }
            tbody {
                @for s in &run.scenes {
                    @let f = s.frame_ms.as_ref();
                    tr data-scene=(s.scene) {
                        td { a href={ "/scenes/" (s.scene) } { (s.scene) } }
                        td {
                            @if s.status == SceneStatus::Ok { "ok" } @else { strong.fail { (s.status.as_str().replace('_', " ")) } }
                            @if s.diagnostics.busy() { " " span.tag.busy title="the machine was busy while this scene was measured" { "busy" } }
                        }
                        td.num { @if s.status == SceneStatus::Ok { strong { (fmt_sig(s.fps)) } } @else { "–" } }
                        td.num { (num(f.map(|f| f.median))) }
                        td.num { (num(f.map(|f| f.p1))) }
                        td.num { (num(f.map(|f| f.p99))) }
                        td.num { "±" (fmt_sig(s.ci95_ms)) }
                        td.num { (fmt_sig(s.rel_ci95 * 100.0)) "%" }
                        td.num { (s.frames) }
                        td.num { (fmt_sig(s.measured_s)) }
                        td.num { (fmt_sig(s.effective_samples)) }
                        td.num { (fmt_sig(s.fps_1pct_low)) }
                        td.num { (fmt_sig(s.compile_ms)) }
                        td { (s.timing_source.as_str().replace('_', " ")) }
                        td {
                            @if let Some(img) = &s.image {
                                code title=(img.sha256) { (img.sha256.get(..12).unwrap_or(&img.sha256)) }
                                @if img.nonfinite_pixels > 0 { " " span.fail { (img.nonfinite_pixels) " non-finite px" } }
                            } @else { "–" }
                        }
                    }
                }
            }
        } }
    }
}
