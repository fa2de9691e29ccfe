//! `/api/v1/moderation`: the moderation trail, for the admin token only. Every delete (of a run
//! or of a frame) is an entry saying what, when, which admin token (by label) and from which
//! address; a deleted run's entry keeps its body, so a wrong delete is undone by restoring the
//! entry. See [`crate::db::moderation`].

use super::extract::{parse_limit, ApiQuery};
use crate::auth::Admin;
use crate::db::moderation::{self, Actor, Entry, Restored};
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use serde::Deserialize;
use utoipa::IntoParams;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrailParams {
    /// Entries to list, 1 to 500 (default 50), newest first.
    pub limit: Option<String>,
    /// Only entries older than this entry id (the last id of the previous page).
    pub before: Option<String>,
}

/// The moderation trail, newest entry first (needs the admin token).
#[utoipa::path(
    get, path = "/api/v1/moderation", tag = "moderation", operation_id = "moderation_trail",
    params(TrailParams),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Entries, newest first", body = Vec<Entry>),
        (status = 401, description = "No token, or an unknown one", body = ErrorBody),
        (status = 403, description = "Not the admin token", body = ErrorBody),
        (status = 422, description = "Bad limit or before", body = ErrorBody),
    )
)]
pub async fn trail(
    State(state): State<AppState>,
    _admin: Admin,
    ApiQuery(params): ApiQuery<TrailParams>,
) -> Result<Json<Vec<Entry>>> {
    let limit = parse_limit(params.limit.as_deref(), 50, 500);
    let before = match params.before.as_deref().map(|b| b.trim().parse::<i64>()) {
        None => Ok(None),
        Some(Ok(b)) if b >= 1 => Ok(Some(b)),
        Some(_) => Err(FieldProblem {
            field: "before".to_owned(),
            message: "must be an entry id (an integer from 1)".to_owned(),
        }),
    };
    match (limit, before) {
        (Ok(limit), Ok(before)) => Ok(Json(moderation::entries(&state.db, limit, before).await?)),
        (l, b) => Err(Error::Invalid(
            [l.err(), b.err()].into_iter().flatten().collect(),
        )),
    }
}

/// Undo a delete (needs the admin token).
///
/// A deleted run is stored again, with its id, body and submitter as they were (it arrives
/// anew: its `received_at` is now), and the frames its delete removed return to the image
/// store; a removed frame returns and may be uploaded again. The restore is an entry of the
/// trail too.
#[utoipa::path(
    post, path = "/api/v1/moderation/{id}/restore", tag = "moderation",
    operation_id = "restore_moderation_entry",
    params(("id" = i64, Path, description = "The delete's entry id", minimum = 1)),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Restored", body = Restored),
        (status = 401, description = "No token, or an unknown one", body = ErrorBody),
        (status = 403, description = "Not the admin token", body = ErrorBody),
        (status = 404, description = "No such entry", body = ErrorBody),
        (status = 409, description = "Already restored, or another run now has the deleted run's id", body = ErrorBody),
        (status = 422, description = "The entry is not a delete", body = ErrorBody),
    )
)]
pub async fn restore(
    State(state): State<AppState>,
    admin: Admin,
    Path(id): Path<String>,
) -> Result<Json<Restored>> {
    let id = id
        .trim()
        .parse::<i64>()
        .ok()
        .filter(|i| *i >= 1)
        .ok_or_else(|| Error::NotFound(format!("no moderation entry {id:?}")))?;
    let actor = Actor::admin(&admin.label, admin.peer.clone());
    let restored = moderation::restore(&state.db, id, &actor).await?;
    tracing::warn!(
        target: "glperf_server::audit",
        entry = id,
        restore_entry = restored.restore_entry,
        run = restored.run.as_deref().unwrap_or("-"),
        frames = restored.frames,
        token = %actor.label,
        peer = actor.peer.as_deref().unwrap_or("-"),
        "delete undone by the admin token"
    );
    Ok(Json(restored))
}
