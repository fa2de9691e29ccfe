//! Server-rendered HTML pages and SVG charts.
use crate::AppState;
use axum::Router;

pub fn router() -> Router<AppState> {
    Router::new()
}
