//! `/api/v1/runs`: submitting runs and reading them back.

use super::extract::{parse_limit, ApiJson, ApiQuery};
use crate::auth::{Admin, MaySubmit};
use crate::db::api::{self as q, GpuRef};
use crate::db::ingest::{delete_run_by, insert_run_by, Inserted};
use crate::db::moderation::Actor;
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use glperf_shared::Run;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};
use uuid::Uuid;

/// Answer to a submitted run.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Submitted {
    pub id: Uuid,
    /// The run's page.
    pub url: String,
    pub gpu: SubmittedGpu,
    /// False when this exact run was already stored (an idempotent retry).
    pub created: bool,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SubmittedGpu {
    pub slug: String,
    pub name: String,
}

/// Checks a decoded run before it is stored; every problem is reported at once.
fn validate_run(run: &Run) -> Result<()> {
    glperf_shared::validate::validate(run).map_err(|errors| {
        Error::Invalid(
            errors
                .into_iter()
                .map(|e| FieldProblem {
                    field: e.field,
                    message: e.message,
                })
                .collect(),
        )
    })
}

/// Submit a run.
///
/// Idempotent on `id`: the same run sent again is answered 200 and stored once; a different run
/// with a stored `id` is a 409. Nothing is stored unless the answer is 2xx, and a 2xx means the
/// run is on disk.
#[utoipa::path(
    post, path = "/api/v1/runs", tag = "runs", operation_id = "create_run",
    request_body(content = Run, content_type = "application/json"),
    security((), ("bearer" = [])),
    responses(
        (status = 201, description = "Stored", body = Submitted),
        (status = 200, description = "Already stored with the same body", body = Submitted),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "The server takes runs only with a submit token", body = ErrorBody),
        (status = 409, description = "Same id, different body", body = ErrorBody),
        (status = 413, description = "Body over 1 MiB", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Invalid values; every field listed", body = ErrorBody),
        (status = 429, description = "Too many submissions from this address; see Retry-After", body = ErrorBody),
        (status = 503, description = "Database unavailable or server overloaded; see Retry-After", body = ErrorBody),
    )
)]
pub async fn create(
    State(state): State<AppState>,
    may: MaySubmit,
    ApiJson(run): ApiJson<Run>,
) -> Result<(StatusCode, Json<Submitted>)> {
    let run = crate::lane::compute(move || validate_run(&run).map(|()| run)).await?;
    let outcome = insert_run_by(&state.db, &run, may.label.as_deref()).await?;
    let (status, gpu) = match outcome {
        Inserted::Created => {
            // Stored under the identity of this very machine description.
            let gpu = crate::db::gpu_identity(&run.machine);
            tracing::info!(run = %run.id, gpu = %gpu.slug, "run stored");
            let gpu = SubmittedGpu {
                slug: gpu.slug,
                name: gpu.name,
            };
            (StatusCode::CREATED, gpu)
        }
        Inserted::Unchanged => {
            // Stored earlier, perhaps by a version with other identity rules: as stored.
            let stored = q::run_by_id(&state.db, &run.id.to_string())
                .await?
                .ok_or_else(|| anyhow::anyhow!("run {} vanished after insert", run.id))?;
            let gpu = SubmittedGpu {
                slug: stored.gpu.slug,
                name: stored.gpu.name,
            };
            (StatusCode::OK, gpu)
        }
    };
    Ok((
        status,
        Json(Submitted {
            id: run.id,
            url: format!("/runs/{}", run.id),
            gpu,
            created: outcome == Inserted::Created,
        }),
    ))
}

/// Answer to a deleted run.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct DeletedRun {
    pub id: Uuid,
    /// Slug of the GPU it was stored under.
    pub gpu: String,
    /// Summary groups (GPU × scene) recomputed without it.
    pub groups_recomputed: usize,
    /// The moderation entry that keeps the run's body (`POST
    /// /api/v1/moderation/{id}/restore` undoes the delete).
    pub moderation_entry: i64,
}

/// Delete a run (moderation; needs the admin token).
///
/// The run, its scene results and its share of every summary are removed: every page, export
/// and aggregate is afterwards as if it had never been submitted, and its frames that no other
/// run names leave the image store. Each deletion is recorded in the moderation trail (who,
/// when, from where) with the run's body, so that it can be undone.
#[utoipa::path(
    delete, path = "/api/v1/runs/{id}", tag = "runs", operation_id = "delete_run",
    params(("id" = String, Path, description = "Run id (UUID)")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Deleted", body = DeletedRun),
        (status = 401, description = "No token, or an unknown one", body = ErrorBody),
        (status = 403, description = "Not the admin token", body = ErrorBody),
        (status = 404, description = "No such run", body = ErrorBody),
    )
)]
pub async fn delete(
    State(state): State<AppState>,
    admin: Admin,
    Path(id): Path<String>,
) -> Result<Json<DeletedRun>> {
    let not_found = || Error::NotFound(format!("no run with id {id:?}"));
    let uuid = Uuid::parse_str(&id).map_err(|_| not_found())?;
    let actor = Actor::admin(&admin.label, admin.peer.clone());
    let deleted = delete_run_by(&state.db, &uuid.to_string(), &actor)
        .await?
        .ok_or_else(not_found)?;
    tracing::warn!(
        target: "glperf_server::audit",
        run = %uuid,
        gpu = %deleted.gpu_slug,
        suite = %deleted.suite,
        groups = deleted.groups,
        entry = deleted.moderation_entry,
        token = %actor.label,
        peer = actor.peer.as_deref().unwrap_or("-"),
        "run deleted by the admin token"
    );
    Ok(Json(DeletedRun {
        id: uuid,
        gpu: deleted.gpu_slug,
        groups_recomputed: deleted.groups,
        moderation_entry: deleted.moderation_entry.unwrap_or_default(),
    }))
}

/// A stored run, as submitted (canonical form), with the GPU the server identified.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct RunDetail {
    pub run: Run,
    pub gpu: GpuRef,
    /// When the server stored it (RFC 3339).
    pub received_at: String,
    /// True when some scene was measured while the machine was busy (`scenes[].load.busy`):
    /// its numbers may be slower or noisier than the hardware's.
    pub busy: bool,
}

/// One stored run.
#[utoipa::path(
    get, path = "/api/v1/runs/{id}", tag = "runs", operation_id = "get_run",
    params(("id" = String, Path, description = "Run id (UUID)")),
    responses(
        (status = 200, body = RunDetail),
        (status = 404, description = "No such run", body = ErrorBody),
    )
)]
pub async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<RunDetail>> {
    let not_found = || Error::NotFound(format!("no run with id {id:?}"));
    // Runs are stored under the hyphenated lower-case form; anything that is not a UUID cannot
    // name a run.
    let uuid = Uuid::parse_str(&id).map_err(|_| not_found())?;
    let stored = q::run_by_id(&state.db, &uuid.to_string())
        .await?
        .ok_or_else(not_found)?;
    let run = stored.run;
    Ok(Json(RunDetail {
        busy: run.busy(),
        run,
        gpu: GpuRef {
            slug: stored.gpu.slug,
            name: stored.gpu.name,
            vendor: stored.gpu.vendor,
            software: stored.gpu.software,
        },
        received_at: stored.received_at,
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Only runs of this GPU (slug).
    pub gpu: Option<String>,
    /// Page size, 1 to 500 (default 50).
    pub limit: Option<String>,
    /// The `next` value of the previous page.
    pub before: Option<String>,
}

/// One scene of a listed run.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct RunSceneFps {
    pub scene: i64,
    /// `ok`, `compile_failed` or `failed`.
    pub status: String,
    pub fps: f64,
}

/// A run in a list.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct RunSummary {
    pub id: String,
    pub url: String,
    pub gpu: GpuRef,
    pub suite_version: String,
    pub agent_version: String,
    pub started_at: String,
    pub received_at: String,
    /// True when some scene was measured while the machine was busy (`scenes[].load.busy`).
    pub busy: bool,
    pub scenes: Vec<RunSceneFps>,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct RunList {
    /// Newest first.
    pub runs: Vec<RunSummary>,
    /// Cursor for the next (older) page, `null` on the last page.
    pub next: Option<String>,
}

pub const DEFAULT_LIMIT: i64 = 50;
pub const MAX_LIMIT: i64 = 500;

/// Parses a `before` cursor: the sequence number of the last run of the previous page.
fn parse_cursor(raw: Option<&str>) -> Result<i64, FieldProblem> {
    match raw {
        None => Ok(i64::MAX),
        Some(raw) => match raw.parse::<i64>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(FieldProblem {
                field: "before".to_owned(),
                message: "not a cursor returned by this endpoint".to_owned(),
            }),
        },
    }
}

/// Runs, newest first, optionally of one GPU. Paginated by cursor: pass `next` as `before`.
#[utoipa::path(
    get, path = "/api/v1/runs", tag = "runs", operation_id = "list_runs",
    params(ListParams),
    responses(
        (status = 200, body = RunList),
        (status = 404, description = "No such GPU", body = ErrorBody),
        (status = 422, description = "Bad limit or cursor", body = ErrorBody),
    )
)]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<ListParams>,
) -> Result<Json<RunList>> {
    let limit = parse_limit(params.limit.as_deref(), DEFAULT_LIMIT, MAX_LIMIT);
    let before = parse_cursor(params.before.as_deref());
    let (limit, before) = match (limit, before) {
        (Ok(l), Ok(b)) => (l, b),
        (l, b) => {
            return Err(Error::Invalid(
                [l.err(), b.err()].into_iter().flatten().collect(),
            ))
        }
    };
    let gpu_id = match &params.gpu {
        None => None,
        Some(slug) => Some(
            q::gpu_by_slug(&state.db, slug)
                .await?
                .ok_or_else(|| Error::NotFound(format!("no GPU with slug {slug:?}")))?
                .id,
        ),
    };

    // One extra row tells whether there is a next page.
    let mut rows = q::list_runs(&state.db, gpu_id, before, limit + 1).await?;
    let more = rows.len() as i64 > limit;
    rows.truncate(limit as usize);
    let next = if more {
        rows.last().map(|r| r.seq.to_string())
    } else {
        None
    };

    let seqs: Vec<i64> = rows.iter().map(|r| r.seq).collect();
    let mut scenes: BTreeMap<i64, Vec<RunSceneFps>> = BTreeMap::new();
    for s in q::scenes_of_runs(&state.db, &seqs).await? {
        scenes.entry(s.run_seq).or_default().push(RunSceneFps {
            scene: s.scene,
            status: s.status,
            fps: s.fps,
        });
    }
    let runs = rows
        .into_iter()
        .map(|r| RunSummary {
            url: format!("/runs/{}", r.id),
            scenes: scenes.remove(&r.seq).unwrap_or_default(),
            id: r.id,
            gpu: GpuRef {
                slug: r.slug,
                name: r.name,
                vendor: r.vendor,
                software: r.software,
            },
            suite_version: r.suite_version,
            agent_version: r.agent_version,
            started_at: r.started_at,
            received_at: r.received_at,
            busy: r.busy,
        })
        .collect();
    Ok(Json(RunList { runs, next }))
}
