//! `/api/v1/scenes/{n}/results`: one scene across every GPU (the data behind its bar chart).

use super::extract::ApiQuery;
use super::gpus::resolve_suite;
use crate::db::api::{self as q, GpuRef, SceneSummary};
use crate::db::derived;
use crate::error::{ErrorBody, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use glperf_shared::audit::Verdict;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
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
    /// Error-bar audits of this GPU's driver versions with an ok run of the scene (`too_few`
    /// below 5 non-busy runs).
    #[serde(default)]
    pub ci_audits: Vec<SceneAudit>,
}

/// The error-bar audit of one driver version of a GPU in this scene (as `DriverAudit` of
/// `GET /api/v1/gpus/{slug}/scenes`).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SceneAudit {
    /// Empty when the runs' `GL_VERSION` names no driver version.
    pub driver_version: String,
    /// Runs audited: the group's ok runs measured on a machine that was not busy.
    pub runs: u32,
    /// Audited runs whose 95% interval of the mean frame time holds the median mean of the other
    /// audited runs.
    pub holding: u32,
    /// Ok runs measured on a busy machine (their scene's `load.busy`): left out of the audit.
    pub busy_runs: u32,
    /// `holds`, `too_narrow` (fewer hold than honest 95% intervals give in 95% of groups of
    /// that size), `too_wide` (median half-width over 3 × 1.96 × the SD of the runs' means), or
    /// `too_few` (under 5 audited runs).
    pub verdict: Verdict,
    /// E.g. `error bars hold for 9 of 10 runs`.
    pub sentence: String,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SceneResults {
    pub scene: i64,
    /// `null` when nothing was submitted yet.
    pub suite_version: Option<String>,
    /// One row per GPU that ran this suite version, fastest (median FPS) first.
    pub results: Vec<SceneGpuResult>,
}

/// Scene `n` (an id of the scene catalogue, 1 to 5 today) across all GPUs, for one suite
/// version, with the error-bar audit of each GPU's driver versions.
#[utoipa::path(
    get, path = "/api/v1/scenes/{n}/results", tag = "scenes", operation_id = "scene_results",
    params(("n" = u8, Path, description = "Scene id, 1 to 5 (the number of scenes)", minimum = 1, maximum = 5), SceneParams),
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
    let scene = super::extract::scene_path(&n)?;
    let scene = i64::from(scene);
    let suite = resolve_suite(&state, params.suite.as_deref()).await?;
    let results = match &suite {
        None => Vec::new(),
        Some(suite) => {
            let mut audits: BTreeMap<String, Vec<SceneAudit>> = BTreeMap::new();
            for a in derived::scene_audits(&state.db, suite, scene).await? {
                let audit = a.audit();
                audits.entry(a.slug).or_default().push(SceneAudit {
                    driver_version: a.driver_version,
                    runs: audit.runs,
                    holding: audit.holding,
                    busy_runs: audit.busy_runs,
                    verdict: audit.verdict,
                    sentence: audit.sentence(),
                });
            }
            q::scene_results(&state.db, suite, scene)
                .await?
                .into_iter()
                .map(|r| SceneGpuResult {
                    ci_audits: audits.remove(&r.gpu.slug).unwrap_or_default(),
                    gpu: r.gpu,
                    summary: r.summary,
                })
                .collect()
        }
    };
    Ok(Json(SceneResults {
        scene,
        suite_version: suite,
        results,
    }))
}
