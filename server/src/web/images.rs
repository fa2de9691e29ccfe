//! The routes that serve scene frames to the pages: full PNG, cached thumbnail, difference
//! image. The markup the scene, run and GPU pages place them with is
//! [`super::components::frames`].
//!
//! Every image URL is content-addressed (`/images/{sha256}...`), so answers are cached by
//! browsers for good, and on the server too: thumbnails in the database (asked for on every page
//! view), difference images in memory ([`crate::images::diff_cache`]).

use super::{Result, WebError};
use crate::api::images::{png_response, thumbnail_response};
use crate::images::diff::difference_image;
use crate::images::store;
use crate::images::{diff_cache, png, view, work};
use crate::AppState;
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use glperf_shared::image::is_sha256_hex;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/images/{sha}", get(full))
        .route("/images/{sha}/thumb", get(thumb))
        .route("/images/{sha}/diff/{reference}", get(diff))
}

fn no_image(sha: &str) -> WebError {
    WebError::NotFound(format!("No frame “{sha}” is stored."))
}

async fn full(State(state): State<AppState>, Path(sha): Path<String>) -> Result<Response> {
    if !is_sha256_hex(&sha) {
        return Err(no_image(&sha));
    }
    let png = store::png(&state.db, &sha)
        .await?
        .ok_or_else(|| no_image(&sha))?;
    Ok(png_response(png))
}

async fn thumb(State(state): State<AppState>, Path(sha): Path<String>) -> Response {
    match thumbnail_response(&state, &sha).await {
        Ok(r) => r,
        Err(_) => no_image(&sha).into_response(),
    }
}

/// Black where the frames agree, red where they differ visibly, at full size.
async fn diff(
    State(state): State<AppState>,
    Path((sha, reference)): Path<(String, String)>,
) -> Result<Response> {
    for s in [&sha, &reference] {
        if !is_sha256_hex(s) || !store::exists(&state.db, s).await? {
            return Err(no_image(s));
        }
    }
    if let Some(png) = diff_cache::get(&sha, &reference) {
        return Ok(png_response(png.as_ref().clone()));
    }
    let mut frames = Vec::new();
    for s in [&sha, &reference] {
        let png = store::png(&state.db, s).await?.ok_or_else(|| no_image(s))?;
        frames.push(
            view::decode_blocking(png)
                .await
                .ok_or_else(|| no_image(s))?,
        );
    }
    let made =
        work::blocking(move || difference_image(&frames[0], &frames[1]).map(|d| png::encode(&d)))
            .await
            .ok()
            .flatten();
    match made {
        Some(Ok(bytes)) => {
            diff_cache::put(&sha, &reference, std::sync::Arc::new(bytes.clone()));
            Ok(png_response(bytes))
        }
        _ => Err(WebError::BadRequest(
            "These two frames have different sizes and are not compared.".to_owned(),
        )),
    }
}
