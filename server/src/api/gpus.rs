//! `/api/v1/gpus`: every GPU seen, and one GPU's per-scene results.

use super::extract::{parse_limit, ApiQuery};
use crate::db::api::{self as q, GpuRef, SceneSummary};
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

/// Resolves `?suite=`: the given one (404 if unknown) or the newest (None if there are no runs).
pub(super) async fn resolve_suite(state: &AppState, suite: Option<&str>) -> Result<Option<String>> {
    match suite {
        Some(s) if q::suite_exists(&state.db, s).await? => Ok(Some(s.to_owned())),
        Some(s) => Err(Error::NotFound(format!("no runs of suite version {s:?}"))),
        None => Ok(q::newest_suite(&state.db).await?),
    }
}

#[derive(Debug, Deserialize, IntoParams)]
pub struct GpuListParams {
    /// Suite version of the per-scene summaries (default: the newest).
    pub suite: Option<String>,
    /// Page size, 1 to 500 (default 100).
    pub limit: Option<String>,
    /// The `next` value of the previous page.
    pub after: Option<String>,
}

/// A GPU with its per-scene summary for one suite version.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuEntry {
    #[serde(flatten)]
    pub gpu: GpuRef,
    /// Runs of this GPU, all suite versions.
    pub runs: i64,
    pub first_seen: String,
    /// Scenes measured on this GPU in the listed suite version; empty when it has no run of it.
    pub scenes: Vec<SceneSummary>,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuList {
    /// The suite version the summaries are of (`null` when nothing was submitted yet).
    pub suite_version: Option<String>,
    /// Ordered by slug.
    pub gpus: Vec<GpuEntry>,
    /// Cursor for the next page (`after=`), `null` on the last page.
    pub next: Option<String>,
}

pub const DEFAULT_LIMIT: i64 = 100;
pub const MAX_LIMIT: i64 = 500;

/// Every GPU seen, with its per-scene summary for one suite version. Paginated by slug.
#[utoipa::path(
    get, path = "/api/v1/gpus", tag = "gpus",
    params(GpuListParams),
    responses(
        (status = 200, body = GpuList),
        (status = 404, description = "No such suite version", body = ErrorBody),
        (status = 422, description = "Bad limit", body = ErrorBody),
    )
)]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<GpuListParams>,
) -> Result<Json<GpuList>> {
    let limit = parse_limit(params.limit.as_deref(), DEFAULT_LIMIT, MAX_LIMIT)
        .map_err(|p: FieldProblem| Error::Invalid(vec![p]))?;
    let suite = resolve_suite(&state, params.suite.as_deref()).await?;
    let mut rows =
        q::list_gpus(&state.db, params.after.as_deref().unwrap_or(""), limit + 1).await?;
    let more = rows.len() as i64 > limit;
    rows.truncate(limit as usize);
    let next = if more {
        rows.last().map(|g| g.slug.clone())
    } else {
        None
    };

    let mut by_gpu: BTreeMap<i64, Vec<SceneSummary>> = BTreeMap::new();
    if let Some(suite) = &suite {
        let ids: Vec<i64> = rows.iter().map(|g| g.id).collect();
        for row in q::summaries_for_gpus(&state.db, suite, &ids).await? {
            by_gpu.entry(row.gpu_id).or_default().push(row.summary);
        }
    }
    let gpus = rows
        .into_iter()
        .map(|g| GpuEntry {
            scenes: by_gpu.remove(&g.id).unwrap_or_default(),
            gpu: g.as_ref(),
            runs: g.runs,
            first_seen: g.first_seen,
        })
        .collect();
    Ok(Json(GpuList {
        suite_version: suite,
        gpus,
        next,
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
pub struct GpuScenesParams {
    /// Only this suite version (default: every suite version this GPU ran).
    pub suite: Option<String>,
}

/// One suite version's per-scene aggregates.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SuiteScenes {
    pub suite_version: String,
    pub scenes: Vec<SceneSummary>,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuScenes {
    pub gpu: GpuRef,
    pub runs: i64,
    /// Newest suite version first; runs of different suite versions are never aggregated
    /// together.
    pub suites: Vec<SuiteScenes>,
}

/// Per-scene results of one GPU, one aggregate per (suite version, scene).
#[utoipa::path(
    get, path = "/api/v1/gpus/{slug}/scenes", tag = "gpus",
    params(("slug" = String, Path, description = "GPU slug"), GpuScenesParams),
    responses(
        (status = 200, body = GpuScenes),
        (status = 404, description = "No such GPU or suite version", body = ErrorBody),
    )
)]
pub async fn scenes(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    ApiQuery(params): ApiQuery<GpuScenesParams>,
) -> Result<Json<GpuScenes>> {
    let gpu = q::gpu_by_slug(&state.db, &slug)
        .await?
        .ok_or_else(|| Error::NotFound(format!("no GPU with slug {slug:?}")))?;
    if let Some(s) = &params.suite {
        resolve_suite(&state, Some(s)).await?;
    }
    let mut suites: Vec<SuiteScenes> = Vec::new();
    for row in q::summaries_of_gpu(&state.db, gpu.id, params.suite.as_deref()).await? {
        match suites.last_mut() {
            Some(last) if last.suite_version == row.suite_version => last.scenes.push(row.summary),
            _ => suites.push(SuiteScenes {
                suite_version: row.suite_version,
                scenes: vec![row.summary],
            }),
        }
    }
    Ok(Json(GpuScenes {
        gpu: gpu.as_ref(),
        runs: gpu.runs,
        suites,
    }))
}
