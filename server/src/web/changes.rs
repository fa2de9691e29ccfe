//! `/changes`: significant changes between consecutive driver versions, every GPU and scene,
//! newest first, filterable by vendor and GPU. The same list as `GET /api/v1/changes`.

use super::components::changes::changes_table;
use super::components::format::count;
use super::layout::{self, Nav};
use super::params::Params;
use super::table::Table;
use super::{answer, Result, WebError};
use crate::db::derived::{self, ChangeFilter, ChangeRow};
use crate::db::pages::{self, Gpu};
use crate::db::Store;
use crate::stats::{MIN_CHANGE, MIN_CHANGE_RUNS};
use crate::AppState;
use axum::extract::{RawQuery, State};
use axum::response::Response;
use maud::{html, Markup};

/// Changes listed at most.
pub const LIMIT: i64 = 500;

/// Everything `/changes` shows.
pub struct ChangesData {
    params: Params,
    vendors: Vec<String>,
    /// The GPU filtered on, when one is.
    gpu: Option<Gpu>,
    changes: Vec<ChangeRow>,
}

/// The only queries of `/changes`: the cache brought up to date, then the filtered list.
pub async fn load(db: &Store, params: Params) -> Result<ChangesData> {
    let gpu = match params.get("gpu") {
        Some(slug) => Some(pages::gpu_by_slug(db, slug).await?.ok_or_else(|| {
            WebError::NotFound(format!("No GPU “{slug}” has submitted results."))
        })?),
        None => None,
    };
    let filter = ChangeFilter {
        vendor: params.get("vendor"),
        gpu_id: gpu.as_ref().map(|g| g.id),
        suite: None,
    };
    let changes = derived::list_changes(db, filter, LIMIT).await?;
    let vendors = pages::vendors(db).await?;
    Ok(ChangesData {
        params,
        vendors,
        gpu,
        changes,
    })
}

pub async fn page(State(state): State<AppState>, RawQuery(q): RawQuery) -> Result<Response> {
    let data = load(&state.db, Params::parse(q.as_deref())).await?;
    Ok(answer(
        data.params.format(),
        || export(&data),
        || layout::page("Driver changes", Nav::Changes, &render(&data)),
    ))
}

/// The table behind `?format=csv|json`.
pub fn export(d: &ChangesData) -> Table {
    let mut t = Table::new(
        "glperf-driver-changes",
        &[
            "gpu",
            "slug",
            "vendor",
            "suite_version",
            "scene",
            "from_driver",
            "to_driver",
            "from_runs",
            "to_runs",
            "ratio",
            "ci_low",
            "ci_high",
            "first_seen",
        ],
    );
    for c in &d.changes {
        t.rows.push(vec![
            c.gpu.name.as_str().into(),
            c.gpu.slug.as_str().into(),
            c.gpu.vendor.as_str().into(),
            c.suite_version.as_str().into(),
            c.scene.into(),
            c.from_driver.as_str().into(),
            c.to_driver.as_str().into(),
            c.from_runs.into(),
            c.to_runs.into(),
            c.ratio.into(),
            c.ci_low.into(),
            c.ci_high.into(),
            c.to_first_seen.as_str().into(),
        ]);
    }
    t
}

/// The HTML of `/changes`.
pub fn render(d: &ChangesData) -> Markup {
    html! {
        h1 {
            "Changes between driver versions"
            @if let Some(g) = &d.gpu { ": " (g.name) }
        }
        p.lede {
            "For each GPU and scene, consecutive driver versions (in release order, each with at "
            "least " (count(MIN_CHANGE_RUNS, "run")) ") are compared on their runs' frame rates. Listed: "
            "changes whose 95% interval excludes no change (Welch's t on log FPS) and that are at "
            "least " (MIN_CHANGE * 100.0) "%. Newest first, by the first run of the newer driver."
        }
        (filters(d))
        @if d.changes.is_empty() {
            p.empty { "No significant change between driver versions" @if d.params.get("vendor").is_some() || d.gpu.is_some() { " matches these filters. " a href="/changes" { "Show all" } } @else { " yet." } }
        } @else {
            (layout::export_links("/changes", &d.params))
            (changes_table(&d.changes, true))
        }
    }
}

fn filters(d: &ChangesData) -> Markup {
    let vendor = d.params.get("vendor");
    html! {
        form.filters method="get" action="/changes" {
            label {
                "Vendor "
                select name="vendor" {
                    option value="" { "all" }
                    @for v in &d.vendors {
                        option value=(v) selected[vendor == Some(v.as_str())] { (v) }
                    }
                }
            }
            @if let Some(g) = &d.gpu {
                input type="hidden" name="gpu" value=(g.slug);
                span.note { "GPU: " (g.name) " · " a href={ "/changes" (d.params.with("gpu", None)) } { "all GPUs" } }
            }
            button type="submit" { "Apply" }
        }
    }
}
