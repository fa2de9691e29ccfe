//! Server-rendered HTML pages and SVG charts: the results of every submitted run, like the
//! thesis's chapter 6, live from the database.
//!
//! One module per page (`index`, `scene`, `gpu`, `run`, `compare`, `changes`, `reference`), the
//! page shell in [`layout`], the pieces pages share in [`components`], the SVG in [`charts`] and
//! the CSV/JSON exports in [`table`]. Every page has the same shape: `load(&db, params)` is the
//! only place that queries and returns the page's data; `render(&data)` is pure and gives the
//! HTML; `export(&data)` is pure and gives the table behind `?format=csv|json`; the handler
//! only joins them ([`answer`]). No page imports another. Pages work
//! without JavaScript (charts are SVG made here, sorting and filtering are links and forms);
//! `static/app.js` only makes sorting instant. Every submitted string goes through maud, which
//! escapes it, and every response carries a Content-Security-Policy that allows no inline
//! script or style.

mod changes;
pub mod charts;
mod compare;
pub mod components;
mod gpu;
mod images;
mod index;
pub mod layout;
pub mod params;
mod reference;
mod run;
mod scene;
pub mod table;

use crate::AppState;
use axum::{
    http::{header, HeaderValue, StatusCode},
    response::{IntoResponse, Response},
    routing::get,
    Router,
};
use tower_http::set_header::SetResponseHeaderLayer;

/// Scripts and styles only from this server's `/static/`, no inline code, no framing.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
    style-src 'self'; img-src 'self'; connect-src 'self'; base-uri 'none'; form-action 'self'; \
    frame-ancestors 'none'";

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/", get(index::page))
        .route("/scenes/{n}", get(scene::page))
        .route("/gpus/{slug}", get(gpu::page))
        .route("/runs/{id}", get(run::page))
        .route("/compare", get(compare::page))
        .route("/changes", get(changes::page))
        .route("/reference/thesis-2012", get(reference::page))
        .merge(images::router())
        .route("/static/app.css", get(css))
        .route("/static/app.js", get(js))
        .route("/static/favicon.svg", get(favicon))
        .layer(SetResponseHeaderLayer::overriding(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
        ))
        .layer(SetResponseHeaderLayer::overriding(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(SetResponseHeaderLayer::overriding(
            header::REFERRER_POLICY,
            HeaderValue::from_static("same-origin"),
        ))
}

/// A page's answer: the export in the format asked for, or the HTML page. Both closures are
/// pure functions of data already loaded, so an export never disagrees with its page.
pub(crate) fn answer(
    format: params::Format,
    export: impl FnOnce() -> table::Table,
    html: impl FnOnce() -> maud::Markup,
) -> Response {
    match format {
        params::Format::Html => html().into_response(),
        f => export().response(f),
    }
}

/// An HTML 404 page for paths no route matches. Not installed here because a router may have
/// only one fallback and `app()` decides which; `app()` can use it with
/// `.fallback(web::not_found)`.
pub async fn not_found() -> Response {
    WebError::NotFound("There is no page at this address.".to_owned()).into_response()
}

fn static_file(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "public, max-age=3600"),
        ],
        body,
    )
        .into_response()
}

async fn css() -> Response {
    static_file(
        "text/css; charset=utf-8",
        include_str!("../../static/app.css"),
    )
}

async fn js() -> Response {
    static_file(
        "text/javascript; charset=utf-8",
        include_str!("../../static/app.js"),
    )
}

async fn favicon() -> Response {
    static_file("image/svg+xml", include_str!("../../static/favicon.svg"))
}

/// Why a page could not be shown. Every variant renders as an HTML page, never JSON: these are
/// pages for people.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    #[error("not found: {0}")]
    NotFound(String),
    #[error("bad request: {0}")]
    BadRequest(String),
    #[error(transparent)]
    Sqlx(#[from] sqlx::Error),
}

pub type Result<T, E = WebError> = std::result::Result<T, E>;

impl IntoResponse for WebError {
    fn into_response(self) -> Response {
        let (status, title, message) = match &self {
            WebError::NotFound(m) => (StatusCode::NOT_FOUND, "Not found", m.clone()),
            WebError::BadRequest(m) => (StatusCode::BAD_REQUEST, "Bad request", m.clone()),
            WebError::Sqlx(e) => {
                // The details go to the log; the visitor gets a generic message.
                tracing::error!(error = %e, "page query failed");
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "Server error",
                    "The server could not build this page; the error has been logged.".to_owned(),
                )
            }
        };
        let body = layout::page(
            title,
            layout::Nav::None,
            &maud::html! {
                h1 { (title) }
                p.error-message { (message) }
                p { a href="/" { "Back to all results" } }
            },
        );
        (
            status,
            [(header::CONTENT_SECURITY_POLICY, CONTENT_SECURITY_POLICY)],
            body,
        )
            .into_response()
    }
}
