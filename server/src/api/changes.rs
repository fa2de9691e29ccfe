//! `/api/v1/changes`: significant changes between consecutive driver versions of a GPU.

use super::extract::{parse_limit, ApiQuery};
use crate::db::api::{self as q, GpuRef};
use crate::db::derived::{self, ChangeFilter, ChangeRow};
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::AppState;
use axum::extract::State;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ChangeParams {
    /// Only GPUs of this vendor (as in `/api/v1/gpus`, e.g. `AMD`).
    pub vendor: Option<String>,
    /// Only this GPU (slug).
    pub gpu: Option<String>,
    /// Only this suite version.
    pub suite: Option<String>,
    /// At most this many, 1 to 500 (default 100).
    pub limit: Option<String>,
}

/// A change between two consecutive driver versions of one GPU in one scene: the runs of the
/// two versions (at least 3 each) differ at the 5% level (Welch's t on log FPS) and by at least
/// 2%.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct DriverChange {
    pub gpu: GpuRef,
    pub suite_version: String,
    pub scene: i64,
    /// The older driver version.
    pub from_driver: String,
    /// The next newer driver version with enough runs.
    pub to_driver: String,
    pub from_runs: i64,
    pub to_runs: i64,
    /// New over old: ratio of the geometric means of the runs' FPS (1.05: 5% faster).
    pub ratio: f64,
    /// 95% interval of `ratio`.
    pub ci_low: f64,
    pub ci_high: f64,
    /// When the newer driver's first run arrived (RFC 3339): the list is newest first by it.
    pub first_seen: String,
}

impl From<ChangeRow> for DriverChange {
    fn from(c: ChangeRow) -> Self {
        DriverChange {
            gpu: c.gpu,
            suite_version: c.suite_version,
            scene: c.scene,
            from_driver: c.from_driver,
            to_driver: c.to_driver,
            from_runs: c.from_runs,
            to_runs: c.to_runs,
            ratio: c.ratio,
            ci_low: c.ci_low,
            ci_high: c.ci_high,
            first_seen: c.to_first_seen,
        }
    }
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ChangeList {
    /// Newest first.
    pub changes: Vec<DriverChange>,
}

pub const DEFAULT_LIMIT: i64 = 100;
pub const MAX_LIMIT: i64 = 500;

/// Significant changes between consecutive driver versions, every GPU and scene, newest first.
#[utoipa::path(
    get, path = "/api/v1/changes", tag = "gpus", operation_id = "list_changes",
    params(ChangeParams),
    responses(
        (status = 200, body = ChangeList),
        (status = 404, description = "No such GPU or suite version", body = ErrorBody),
        (status = 422, description = "Bad limit", body = ErrorBody),
    )
)]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<ChangeParams>,
) -> Result<Json<ChangeList>> {
    let limit = parse_limit(params.limit.as_deref(), DEFAULT_LIMIT, MAX_LIMIT)
        .map_err(|p: FieldProblem| Error::Invalid(vec![p]))?;
    let gpu_id = match &params.gpu {
        None => None,
        Some(slug) => Some(
            q::gpu_by_slug(&state.db, slug)
                .await?
                .ok_or_else(|| Error::NotFound(format!("no GPU with slug {slug:?}")))?
                .id,
        ),
    };
    if let Some(s) = &params.suite {
        super::gpus::resolve_suite(&state, Some(s)).await?;
    }
    let filter = ChangeFilter {
        vendor: params.vendor.as_deref(),
        gpu_id,
        suite: params.suite.as_deref(),
    };
    let changes = derived::list_changes(&state.db, filter, limit)
        .await?
        .into_iter()
        .map(DriverChange::from)
        .collect();
    Ok(Json(ChangeList { changes }))
}
