//! glperf-server: stores runs submitted by agents and serves the results.
//!
//! - [`api`]: the REST API under `/api/v1` (JSON), with its OpenAPI document.
//! - [`web`]: server-rendered HTML pages and SVG charts.
//! - [`db`]: everything that touches the database: ingest and the queries pages and API use.

pub mod api;
pub mod db;
pub mod web;

use axum::Router;

/// Schema migrations, applied at start-up.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// State shared by every handler.
#[derive(Clone)]
pub struct AppState {
    pub db: sqlx::SqlitePool,
}

/// The whole application: API and pages.
pub fn app(state: AppState) -> Router {
    Router::new()
        .merge(api::router())
        .merge(web::router())
        .with_state(state)
}
