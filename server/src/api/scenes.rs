//! `/api/v1/scenes/{n}/results`: one scene across every GPU (the data behind its bar chart).

use super::extract::ApiQuery;
use super::gpus::resolve_suite;
use crate::db::api::{self as q, GpuRef, SceneSummary};
use crate::error::{Error, ErrorBody, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

#[derive(Debug, Deserialize, IntoParams)]
pub struct SceneParams {
    /// Suite version (default: the newest).
    pub suite: Option<String>,
}

/// One GPU's aggregate of the scene.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SceneGpuResult {
    pub gpu: GpuRef,
    #[serde(flatten)]
    pub summary: SceneSummary,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SceneResults {
    pub scene: i64,
    /// `null` when nothing was submitted yet.
    pub suite_version: Option<String>,
    /// One row per GPU that ran this suite version, fastest (median FPS) first.
    pub results: Vec<SceneGpuResult>,
}

/// Scene `n` (1 to 5) across all GPUs, for one suite version.
#[utoipa::path(
    get, path = "/api/v1/scenes/{n}/results", tag = "scenes",
    params(("n" = u8, Path, description = "Scene, 1 to 5"), SceneParams),
    responses(
        (status = 200, body = SceneResults),
        (status = 404, description = "No such scene or suite version", body = ErrorBody),
    )
)]
pub async fn results(
    State(state): State<AppState>,
    Path(n): Path<String>,
    ApiQuery(params): ApiQuery<SceneParams>,
) -> Result<Json<SceneResults>> {
    let scene = match n.parse::<i64>() {
        Ok(s @ 1..=5) => s,
        _ => {
            return Err(Error::NotFound(format!(
                "no scene {n:?}; scenes are 1 to 5"
            )))
        }
    };
    let suite = resolve_suite(&state, params.suite.as_deref()).await?;
    let results = match &suite {
        None => Vec::new(),
        Some(suite) => q::scene_results(&state.db, suite, scene)
            .await?
            .into_iter()
            .map(|r| SceneGpuResult {
                gpu: r.gpu,
                summary: r.summary,
            })
            .collect(),
    };
    Ok(Json(SceneResults {
        scene,
        suite_version: suite,
        results,
    }))
}
