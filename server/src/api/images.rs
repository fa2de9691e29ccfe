//! `/api/v1/images`: the frames runs name by `image.sha256`, stored once each, and per scene
//! which GPUs × drivers draw it visibly differently.
//!
//! `PUT` is idempotent and content-addressed: the body must be a PNG whose RGBA8 pixels hash to
//! the sha256 in the path (see [`glperf_shared::image`]) and that a stored run names; sending
//! it again answers 200 and stores nothing. The server stores a PNG it encodes from the
//! checked pixels, never the uploaded bytes, so the first uploader of a public hash cannot
//! attach text, a colour profile or animation to it. `HEAD` lets an agent skip the upload of a frame the server already has. The
//! same submit-token rules as for runs apply to `PUT`; reading is public, like the pages.

use super::extract::{parse_limit, ApiQuery};
use super::gpus::resolve_suite;
use crate::auth::{Admin, MaySubmit};
use crate::db::moderation;
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::images::store::{self, StoreSize};
use crate::images::view::{
    scene_images, ReferenceChoice, SceneImages, Window, DEFAULT_FRAMES, MAX_FRAMES,
};
use crate::images::{png, thumb, work};
use crate::AppState;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, Path, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use glperf_shared::image::{is_sha256_hex, MAX_IMAGE_BYTES};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The image routes, with their own body limit: a PNG may be larger than a run
/// ([`glperf_shared::MAX_BODY_BYTES`]), up to [`MAX_IMAGE_BYTES`].
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(put, head, get, delete_image))
        .routes(routes!(store_size))
        .routes(routes!(scene))
        .layer(DefaultBodyLimit::max(MAX_IMAGE_BYTES))
}

/// A PNG body: 413 over [`MAX_IMAGE_BYTES`] (from `Content-Length` before reading, or while
/// reading).
pub struct PngBody(pub Bytes);

impl<S: Send + Sync> FromRequest<S> for PngBody {
    type Rejection = Error;

    async fn from_request(req: Request, state: &S) -> Result<Self, Error> {
        let too_large = Error::PayloadTooLarge {
            limit: MAX_IMAGE_BYTES,
        };
        let declared = req
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u64>().ok());
        if declared.is_some_and(|n| n > MAX_IMAGE_BYTES as u64) {
            return Err(too_large);
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                too_large
            } else {
                Error::BadRequest {
                    code: "unreadable_body",
                    message: "the request body could not be read".to_owned(),
                }
            }
        })?;
        Ok(PngBody(bytes))
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PutParams {
    /// The frame's width as the run reports it; the PNG must match (422 otherwise).
    pub width: Option<u32>,
    /// The frame's height; the PNG must match.
    pub height: Option<u32>,
}

/// PNG bytes: in the document a binary string (`format: binary`), what client generators
/// read as a file.
#[derive(ToSchema)]
#[allow(dead_code)]
#[schema(value_type = String, format = Binary)]
pub struct PngFile(Vec<u8>);

/// Answer to an uploaded frame.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct StoredImage {
    pub sha256: String,
    pub width: u32,
    pub height: u32,
    /// PNG bytes as stored.
    pub bytes: usize,
    /// False when it was already stored (nothing written).
    pub created: bool,
    /// Where the PNG is served.
    pub url: String,
}

/// Upload a scene's frame as PNG, under the `image.sha256` a run reports for it.
///
/// Content-addressed and idempotent: the PNG's pixels, decoded to RGBA8 rows top to bottom,
/// must hash to `sha256`, and a stored run must name the frame (at the PNG's size); the same
/// frame sent again is answered 200 and stored once. What is stored is a PNG the server encodes
/// from the checked pixels (no ancillary chunks, no animation), not the bytes sent. Nothing is
/// stored unless the answer is 2xx.
#[utoipa::path(
    put, path = "/api/v1/images/{sha256}", tag = "images", operation_id = "put_image",
    params(("sha256" = String, Path, description = "SHA-256 (hex) of the frame's RGBA8 pixels, lower case", pattern = "^[0-9a-f]{64}$"), PutParams),
    request_body(content = PngFile, content_type = "image/png"),
    security((), ("bearer" = [])),
    responses(
        (status = 201, description = "Stored", body = StoredImage),
        (status = 200, description = "Already stored", body = StoredImage),
        (status = 400, description = "Not a PNG", body = ErrorBody),
        (status = 401, description = "The server takes uploads only with a submit token", body = ErrorBody),
        (status = 404, description = "No stored run names this frame (code `frame_not_named`): send it after its run", body = ErrorBody),
        (status = 409, description = "The same pixel bytes are stored with other dimensions", body = ErrorBody),
        (status = 410, description = "Removed by the server's admin", body = ErrorBody),
        (status = 413, description = "Body over 8 MiB", body = ErrorBody),
        (status = 422, description = "The pixels do not hash to sha256, the size is not the one given, or the frame is over 2048×2048 pixels", body = ErrorBody),
    )
)]
pub async fn put(
    State(state): State<AppState>,
    Path(sha256): Path<String>,
    may: MaySubmit,
    ApiQuery(params): ApiQuery<PutParams>,
    PngBody(body): PngBody,
) -> Result<(StatusCode, Json<StoredImage>)> {
    if !is_sha256_hex(&sha256) {
        return Err(Error::invalid(
            "sha256",
            "must be 64 lower-case hex digits (the run's image.sha256)",
        ));
    }
    // Cheap refusals first, before any pixel is inflated.
    if moderation::is_removed(&state.db, &sha256).await? {
        return Err(Error::Removed(format!(
            "frame {sha256} was removed by the server's admin"
        )));
    }
    let sizes = store::named_sizes(&state.db, &sha256).await?;
    if sizes.is_empty() {
        return Err(Error::FrameNotNamed(format!(
            "no stored run names frame {sha256}: upload a frame after the run that names it \
             (this server hosts only its runs' frames)"
        )));
    }
    let uploaded = body.len();
    let (width, height, png) = {
        let sha = sha256.clone();
        work::blocking(move || {
            let pixels = png::verify(&sha, &body, (params.width, params.height))?;
            let canonical = png::canonical(&pixels)?;
            Ok::<_, Error>((pixels.width(), pixels.height(), canonical))
        })
        .await??
    };
    if !sizes.contains(&(i64::from(width), i64::from(height))) {
        let named: Vec<String> = sizes.iter().map(|(w, h)| format!("{w}×{h}")).collect();
        return Err(Error::invalid(
            "png",
            format!(
                "the PNG is {width}×{height}; the runs naming it were rendered at {}",
                named.join(", ")
            ),
        ));
    }
    let created = store::put(&state.db, &sha256, width, height, &png).await?;
    if created {
        tracing::info!(image = %sha256, bytes = png.len(), uploaded,
                       token = may.label.as_deref().unwrap_or("-"), "image stored");
    }
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        Json(StoredImage {
            url: format!("/api/v1/images/{sha256}"),
            sha256,
            width,
            height,
            bytes: png.len(),
            created,
        }),
    ))
}

/// Answer to a removed frame.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct RemovedImage {
    pub sha256: String,
    /// The moderation entry that holds it (`POST /api/v1/moderation/{id}/restore` undoes it).
    pub entry: i64,
}

/// Remove a stored frame (moderation; needs the admin token).
///
/// The PNG leaves the image store (its thumbnails and comparisons with it) for the moderation
/// trail, and uploads of it are answered 410 until the delete is restored. The runs that name
/// it keep their results.
#[utoipa::path(
    delete, path = "/api/v1/images/{sha256}", tag = "images", operation_id = "delete_image",
    params(("sha256" = String, Path, description = "SHA-256 (hex) of the frame's RGBA8 pixels, lower case", pattern = "^[0-9a-f]{64}$")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Removed", body = RemovedImage),
        (status = 401, description = "No token, or an unknown one", body = ErrorBody),
        (status = 403, description = "Not the admin token", body = ErrorBody),
        (status = 404, description = "Not stored", body = ErrorBody),
    )
)]
pub async fn delete_image(
    State(state): State<AppState>,
    admin: Admin,
    Path(sha256): Path<String>,
) -> Result<Json<RemovedImage>> {
    let not_found = || Error::NotFound(format!("no image {sha256:?}"));
    if !is_sha256_hex(&sha256) {
        return Err(not_found());
    }
    let actor = moderation::Actor::admin(&admin.label, admin.peer.clone());
    let entry = moderation::delete_image(&state.db, &sha256, &actor)
        .await?
        .ok_or_else(not_found)?;
    tracing::warn!(
        target: "glperf_server::audit",
        image = %sha256,
        entry,
        token = %actor.label,
        peer = actor.peer.as_deref().unwrap_or("-"),
        "image removed by the admin token"
    );
    Ok(Json(RemovedImage { sha256, entry }))
}

/// Whether a frame is stored (200) or not (404), without its bytes: an agent skips the upload
/// of a frame the server already has.
#[utoipa::path(
    head, path = "/api/v1/images/{sha256}", tag = "images", operation_id = "head_image",
    params(("sha256" = String, Path, description = "SHA-256 (hex) of the frame's RGBA8 pixels, lower case", pattern = "^[0-9a-f]{64}$")),
    responses(
        (status = 200, description = "Stored"),
        (status = 404, description = "Not stored"),
    )
)]
pub async fn head(State(state): State<AppState>, Path(sha256): Path<String>) -> Result<StatusCode> {
    if is_sha256_hex(&sha256) && store::exists(&state.db, &sha256).await? {
        Ok(StatusCode::OK)
    } else {
        Ok(StatusCode::NOT_FOUND)
    }
}

/// The PNG of a stored frame, as the server encoded it from the checked pixels.
#[utoipa::path(
    get, path = "/api/v1/images/{sha256}", tag = "images", operation_id = "get_image",
    params(("sha256" = String, Path, description = "SHA-256 (hex) of the frame's RGBA8 pixels, lower case", pattern = "^[0-9a-f]{64}$")),
    responses(
        (status = 200, description = "The PNG", content_type = "image/png", body = PngFile),
        (status = 404, description = "Not stored", body = ErrorBody),
    )
)]
pub async fn get(State(state): State<AppState>, Path(sha256): Path<String>) -> Result<Response> {
    let not_found = || Error::NotFound(format!("no image {sha256:?}"));
    if !is_sha256_hex(&sha256) {
        return Err(not_found());
    }
    let png = store::png(&state.db, &sha256)
        .await?
        .ok_or_else(not_found)?;
    Ok(png_response(png))
}

/// A PNG answer. Content-addressed, so it never changes: cacheable for good.
pub fn png_response(png: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
        ],
        png,
    )
        .into_response()
}

/// How large the image store is: distinct frames, their PNG bytes, and the thumbnail cache.
#[utoipa::path(
    get, path = "/api/v1/images", tag = "images", operation_id = "image_store_size",
    responses((status = 200, body = StoreSize))
)]
pub async fn store_size(State(state): State<AppState>) -> Result<Json<StoreSize>> {
    Ok(Json(store::size(&state.db).await?))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SceneImagesParams {
    /// Suite version (default: the newest).
    pub suite: Option<String>,
    /// Slug of the reference GPU (default: the most common frame is the reference).
    pub reference: Option<String>,
    /// With `reference`: only that driver version's frames.
    pub driver: Option<String>,
    /// Distinct frames per size, 1 to 500 (default 20).
    pub limit: Option<String>,
    /// Distinct frames to skip per size, in the listed order (default 0).
    pub offset: Option<String>,
}

/// Most frames an `offset` may skip: far past any real scene's distinct frames.
const MAX_OFFSET: usize = 1_000_000;

fn parse_window(p: &SceneImagesParams) -> Result<Window> {
    let limit = parse_limit(p.limit.as_deref(), DEFAULT_FRAMES as i64, MAX_FRAMES as i64);
    let offset = match p.offset.as_deref().map(|o| o.trim().parse::<usize>()) {
        None => Ok(0),
        Some(Ok(o)) if o <= MAX_OFFSET => Ok(o),
        Some(_) => Err(FieldProblem {
            field: "offset".to_owned(),
            message: format!("must be an integer from 0 to {MAX_OFFSET}"),
        }),
    };
    match (limit, offset) {
        (Ok(limit), Ok(offset)) => Ok(Window {
            offset,
            limit: usize::try_from(limit).unwrap_or(DEFAULT_FRAMES),
        }),
        (l, o) => Err(Error::Invalid(
            [l.err(), o.err()].into_iter().flatten().collect(),
        )),
    }
}

/// Scene `n`'s distinct frames, each compared with the reference frame (PSNR, largest channel
/// difference, pixels differing by more than `diff_level`), and the GPUs × drivers whose frame
/// is visibly different (PSNR below `psnr_threshold_db`). Per size, `limit` distinct frames
/// from `offset` are listed (reference first, then the visibly different ones, then by runs);
/// `distinct_images` counts them all, and `visibly_different` is always complete.
#[utoipa::path(
    get, path = "/api/v1/scenes/{n}/images", tag = "scenes", operation_id = "scene_images",
    params(("n" = u8, Path, description = "Scene, 1 to 5", minimum = 1, maximum = 5), SceneImagesParams),
    responses(
        (status = 200, body = SceneImages),
        (status = 404, description = "No such scene or suite version", body = ErrorBody),
        (status = 422, description = "Bad limit or offset", body = ErrorBody),
    )
)]
pub async fn scene(
    State(state): State<AppState>,
    Path(n): Path<String>,
    ApiQuery(params): ApiQuery<SceneImagesParams>,
) -> Result<Json<SceneImages>> {
    let scene = super::extract::scene_path(&n)?;
    let window = parse_window(&params)?;
    let suite = resolve_suite(&state, params.suite.as_deref()).await?;
    let choice = ReferenceChoice {
        gpu: params.reference,
        driver: params.driver,
    };
    Ok(Json(
        scene_images(&state.db, suite.as_deref(), scene, &choice, window).await?,
    ))
}

/// A thumbnail answer (for the pages), made and cached on first request.
pub async fn thumbnail_response(state: &AppState, sha256: &str) -> Result<Response> {
    let not_found = || Error::NotFound(format!("no image {sha256:?}"));
    if !is_sha256_hex(sha256) {
        return Err(not_found());
    }
    let t = store::thumbnail(&state.db, sha256, thumb::THUMB_SIDE)
        .await?
        .ok_or_else(not_found)?;
    Ok(png_response(t))
}
