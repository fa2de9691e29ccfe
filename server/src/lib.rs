//! glperf-server: stores runs submitted by agents and serves the results.
//!
//! - [`api`]: the REST API under `/api/v1` (JSON), with its OpenAPI document.
//! - [`web`]: server-rendered HTML pages and SVG charts.
//! - [`db`]: everything that touches the database: ingest and the queries pages and API use.
//! - [`images`]: scene frames stored once per distinct picture, thumbnails, comparisons.
//! - [`error`]: the one error type, and how it becomes a JSON response.
//! - [`auth`], [`limits`]: tokens, and what keeps one client from taking the server.
//! - [`pci_ids`]: vendor and device names of the GPUs' PCI ids (`pci.ids`).
//! - [`stats`]: quantiles, ratios with their intervals, and the rule for driver changes.

pub mod api;
pub mod auth;
pub mod config;
pub mod db;
pub mod error;
pub mod images;
pub mod lane;
pub mod limits;
pub mod pci_ids;
pub mod stats;
pub mod web;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{header, HeaderName, HeaderValue, Request, StatusCode};
use axum::middleware::from_fn_with_state;
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json, Router};
use error::ErrorBody;
use glperf_shared::{PROTOCOL_HEADER, PROTOCOL_VERSION};
use hyper_util::rt::{TokioIo, TokioTimer};
use tower::ServiceExt;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use tracing::Level;

pub use db::open_database;
pub use db::sqlite::MIGRATOR;

/// State shared by every handler.
#[derive(Clone)]
pub struct AppState {
    pub db: db::Store,
}

/// How a server is run beyond its database: tokens and limits.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub tokens: auth::Tokens,
    pub limits: limits::Limits,
}

/// The whole application with default [`Options`] (no tokens, default limits).
pub fn app(state: AppState) -> Router {
    app_with(state, &Options::default())
}

/// The whole application: API and pages, every response stamped with the protocol version so
/// an agent built for another version can say so instead of failing to parse a body.
pub fn app_with(state: AppState, options: &Options) -> Router {
    let limits = &options.limits;
    // Each `.layer` wraps those above it, so a request meets the limits bottom-up: who the
    // client is, its write and failure rates (before it takes an in-flight slot), the
    // in-flight budgets, the time limit, the body's per-chunk timeout.
    Router::new()
        .merge(api::router())
        .merge(web::router())
        // Unknown `/api/...` paths answer JSON (api::router); every other unknown path an HTML page.
        .fallback(web::not_found)
        .with_state(state)
        .layer(from_fn_with_state(
            limits.body_chunk_timeout,
            limits::body::limit_body_stalls,
        ))
        .layer(from_fn_with_state(
            limits.request_timeout,
            limits::in_flight::limit_time,
        ))
        .layer(from_fn_with_state(
            limits::in_flight::Budgets::new(
                limits.max_in_flight,
                limits.max_uploads_in_flight,
                limits.max_in_flight_per_client,
            ),
            limits::in_flight::limit_in_flight,
        ))
        .layer(from_fn_with_state(
            limits::rate::Rates::new(
                limits.post_rate,
                limits.post_burst,
                limits.auth_failure_rate,
                limits.auth_failure_burst,
            ),
            limits::rate::limit_rates,
        ))
        .layer(from_fn_with_state(
            Arc::new(limits.proxies.clone()),
            limits::client::resolve_client,
        ))
        .layer(Extension(Arc::new(options.tokens.clone())))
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
        // Every answer, the limits' refusals and the JSON 500 included: never sniffed as
        // another type, and whatever is not a page (JSON, PNG, the OpenAPI document) may load
        // nothing and be framed by nobody. The pages set their own policy, which stays.
        .layer(SetResponseHeaderLayer::overriding(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(NOT_A_PAGE_CSP),
        ))
}

/// The `Content-Security-Policy` of every answer that is not an HTML page.
pub const NOT_A_PAGE_CSP: &str = "default-src 'none'; frame-ancestors 'none'";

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

/// Serves the application with default [`Options`]; see [`serve_with`].
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    serve_with(listener, state, Options::default(), shutdown).await
}

/// Serves the application on an already bound listener until `shutdown` completes, then lets
/// in-flight requests finish. Binding first (tests bind `127.0.0.1:0`) means a caller knows the
/// address and that it accepts connections before this is even spawned: no sleeps, no races.
///
/// HTTP/1.1 with a header-read timeout: a connection that has not sent a whole request head
/// within [`limits::Limits::header_read_timeout`] (slowloris, or an idle keep-alive) is closed.
/// The connection caps ([`limits::connections`]) are applied here: the loop accepts only when
/// a connection slot is free, closes at once a connection beyond its peer's cap, and gives each
/// connection a write timeout. Each request carries its peer address
/// (`ConnectInfo<SocketAddr>`) for the per-client limits.
pub async fn serve_with(
    listener: tokio::net::TcpListener,
    state: AppState,
    options: Options,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let router = app_with(state, &options);
    let limits = &options.limits;
    let header_timeout = limits.header_read_timeout;
    let write_timeout = limits.write_timeout;
    let connections = limits::connections::Connections::new(
        limits.max_connections,
        limits.max_connections_per_address,
        Arc::new(limits.proxies.clone()),
    );
    // Connections hold a receiver each: `closed()` on the sender resolves when all are gone.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(());
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let slot = tokio::select! {
            slot = connections.slot() => slot,
            () = &mut shutdown => break,
        };
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Some(admitted) = connections.admit(slot, peer.ip()) else {
            // Dropped unread: one line per refused connection would let a flood fill the log.
            tracing::debug!(peer = %peer, "too many connections from this address: closed");
            continue;
        };
        let _ = stream.set_nodelay(true);
        let service =
            router
                .clone()
                .map_request(move |mut request: Request<hyper::body::Incoming>| {
                    request
                        .extensions_mut()
                        .insert(ConnectInfo::<SocketAddr>(peer));
                    request.map(Body::new)
                });
        let service = hyper_util::service::TowerToHyperService::new(service);
        let mut stop = stop_rx.clone();
        let stream = limits::connections::WriteTimeout::new(stream, write_timeout);
        tokio::spawn(async move {
            // The connection's slots are given back when it ends.
            let _admitted = admitted;
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_timeout)
                .serve_connection(TokioIo::new(stream), service)
                .with_upgrades();
            let mut connection = std::pin::pin!(connection);
            let ended = tokio::select! {
                ended = connection.as_mut() => ended,
                _ = stop.changed() => {
                    connection.as_mut().graceful_shutdown();
                    connection.await
                }
            };
            if let Err(e) = ended {
                tracing::debug!(peer = %peer, error = %e, "connection ended");
            }
        });
    }
    drop(stop_rx);
    // Tell every connection to finish its request in flight and close, then wait for them.
    let _ = stop_tx.send(());
    stop_tx.closed().await;
    Ok(())
}
