//! glperf-server: stores runs submitted by agents and serves the results.
//!
//! - [`api`]: the REST API under `/api/v1` (JSON), with its OpenAPI document.
//! - [`web`]: server-rendered HTML pages and SVG charts.
//! - [`db`]: everything that touches the database: ingest and the queries pages and API use.
//! - [`error`]: the one error type, and how it becomes a JSON response.

pub mod api;
pub mod config;
pub mod db;
pub mod error;
pub mod web;

use std::future::Future;
use std::str::FromStr;
use std::time::Duration;

use anyhow::Context;
use axum::http::{HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use error::ErrorBody;
use glperf_shared::{PROTOCOL_HEADER, PROTOCOL_VERSION};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use tracing::Level;

/// Schema migrations, applied at start-up.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// State shared by every handler.
#[derive(Clone)]
pub struct AppState {
    pub db: sqlx::SqlitePool,
}

/// The whole application: API and pages, every response stamped with the protocol version so
/// an agent built for another version can say so instead of failing to parse a body.
pub fn app(state: AppState) -> Router {
    Router::new()
        .merge(api::router())
        .merge(web::router())
        // Unknown `/api/...` paths answer JSON (api::router); every other unknown path an HTML page.
        .fallback(web::not_found)
        .with_state(state)
        // A bug in a handler answers a JSON 500 (with the protocol header) instead of
        // dropping the connection.
        .layer(CatchPanicLayer::custom(panic_response))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(DefaultMakeSpan::new().level(Level::INFO))
                .on_response(DefaultOnResponse::new().level(Level::INFO)),
        )
        .layer(SetResponseHeaderLayer::overriding(
            HeaderName::from_static(PROTOCOL_HEADER),
            HeaderValue::from(PROTOCOL_VERSION),
        ))
}

// CatchPanicLayer hands the panic payload over by value.
#[allow(clippy::needless_pass_by_value)]
fn panic_response(panic: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let detail = panic
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| panic.downcast_ref::<&str>().copied())
        .unwrap_or("(no message)");
    tracing::error!(panic = detail, "handler panicked");
    (
        StatusCode::INTERNAL_SERVER_ERROR,
        Json(ErrorBody::new("internal", "internal server error")),
    )
        .into_response()
}

/// Opens (creating if missing) and migrates the SQLite database at `url`.
///
/// WAL lets pages read while a run is written; `synchronous = FULL` makes every commit reach
/// the disk before it returns, so a 2xx answer to a POST means the run survives a power cut.
pub async fn open_database(url: &str) -> anyhow::Result<sqlx::SqlitePool> {
    let options = SqliteConnectOptions::from_str(url)
        .with_context(|| format!("bad database URL {url:?}"))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .acquire_timeout(Duration::from_secs(10))
        .connect_with(options)
        .await
        .with_context(|| format!("cannot open database {url}"))?;
    MIGRATOR
        .run(&pool)
        .await
        .with_context(|| format!("cannot migrate database {url}"))?;
    Ok(pool)
}

/// Serves the application on an already bound listener until `shutdown` completes, then lets
/// in-flight requests finish. Binding first (tests bind `127.0.0.1:0`) means a caller knows the
/// address and that it accepts connections before this is even spawned: no sleeps, no races.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await
}
