//! REST API under `/api/v1`, split by resource, and its OpenAPI document at
//! `/api/openapi.json`, generated from the handlers' `#[utoipa::path]` annotations so it cannot
//! drift from the code.
//!
//! Every error answer is JSON (`{"error": {...}}`): handlers return [`crate::error::Error`],
//! extractors reject with it ([`extract`]), unknown `/api/` paths get a JSON 404, and
//! [`json_errors`] rewrites what axum itself answers (405, ...) into the same shape.

pub mod changes;
pub mod constraints;
pub mod extract;
pub mod gpus;
pub mod health;
pub mod images;
pub mod moderation;
pub mod refusals;
pub mod runs;
pub mod scenes;

use crate::error::{Error, ErrorBody};
use crate::AppState;
use axum::extract::DefaultBodyLimit;
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::map_response;
use axum::response::{IntoResponse, Response};
use axum::routing::{any, get};
use axum::{Json, Router};
use glperf_shared::{MAX_BODY_BYTES, PROTOCOL_VERSION};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "glperf-server",
        description = "Stores OpenGL benchmark runs submitted by glperf-agent and serves \
                       per-GPU and per-scene aggregates. Every response carries the \
                       `x-glperf-protocol` header."
    ),
    components(schemas(ErrorBody, crate::error::ErrorDetail, crate::error::FieldProblem)),
    tags(
        (name = "runs", description = "Submitting and reading runs"),
        (name = "gpus", description = "GPUs, their per-scene aggregates per driver, and changes between driver versions"),
        (name = "scenes", description = "One scene across GPUs"),
        (name = "images", description = "Scene frames, stored once per distinct picture"),
        (name = "health", description = "Liveness"),
        (name = "moderation", description = "The admin's trail of deletes, and their undo"),
    )
)]
struct ApiDoc;

/// The API's routes and their OpenAPI document.
fn parts() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let mut doc = ApiDoc::openapi();
    doc.info.version = format!(
        "{} (protocol {PROTOCOL_VERSION})",
        env!("CARGO_PKG_VERSION")
    );
    let (router, mut doc) = OpenApiRouter::with_openapi(doc)
        .routes(routes!(runs::create, runs::list))
        .routes(routes!(runs::get_one, runs::delete))
        .routes(routes!(gpus::list))
        .routes(routes!(gpus::scenes))
        .routes(routes!(changes::list))
        .routes(routes!(scenes::results))
        .routes(routes!(health::healthz))
        .routes(routes!(moderation::trail))
        .routes(routes!(moderation::restore))
        .merge(images::router())
        .split_for_parts();
    if let Err(e) = constraints::apply(&mut doc) {
        // A test fails on this; a release never gets here.
        tracing::error!(error = %e, "the OpenAPI document lacks validation constraints");
    }
    refusals::apply(&mut doc);
    let components = doc.components.get_or_insert_with(Default::default);
    components.add_security_scheme(
        "bearer",
        SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
    );
    (router, doc)
}

/// The OpenAPI document, as served at `/api/openapi.json`.
pub fn openapi() -> utoipa::openapi::OpenApi {
    parts().1
}

pub fn router() -> Router<AppState> {
    let (router, doc) = parts();
    // Serialised once: the document is fixed for the life of the process.
    let doc = match doc.to_json() {
        Ok(json) => json,
        Err(e) => {
            tracing::error!(error = %e, "cannot serialise the OpenAPI document");
            String::from("{}")
        }
    };
    router
        .route(
            "/api/openapi.json",
            get(move || {
                let doc = doc.clone();
                async move { ([(header::CONTENT_TYPE, "application/json")], doc) }
            }),
        )
        .route("/api", any(unknown_endpoint))
        .route("/api/{*rest}", any(unknown_endpoint))
        .layer(map_response(json_errors))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
}

async fn unknown_endpoint() -> Error {
    Error::NotFound("no such API endpoint".to_owned())
}

/// Rewrites error answers that did not come from [`Error`] (axum's own 405, for instance) as
/// JSON, so an API client never has to parse plain text.
async fn json_errors(response: Response) -> Response {
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (code, message) = match status {
        StatusCode::METHOD_NOT_ALLOWED => ("method_not_allowed", "method not allowed here"),
        StatusCode::NOT_FOUND => ("not_found", "not found"),
        StatusCode::PAYLOAD_TOO_LARGE => ("payload_too_large", "request body too large"),
        s if s.is_client_error() => ("bad_request", "the request could not be handled"),
        _ => ("internal", "internal server error"),
    };
    let (mut parts, _) = response.into_parts();
    let body = Json(ErrorBody::new(code, message)).into_response();
    parts.headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    parts.headers.remove(header::CONTENT_LENGTH);
    let (_, body) = body.into_parts();
    Response::from_parts(parts, body)
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_constraint_finds_its_field() {
        let (_, mut doc) = utoipa_axum::router::OpenApiRouter::<crate::AppState>::with_openapi(
            <super::ApiDoc as utoipa::OpenApi>::openapi(),
        )
        .routes(utoipa_axum::routes!(super::runs::create))
        .split_for_parts();
        assert_eq!(super::constraints::apply(&mut doc), Ok(()));
    }
}
