//! What keeps one client from taking the server from the others (docs/server.md, "Limits"):
//!
//! - [`connections`]: a global connection cap, a cap per peer network, a write timeout;
//! - [`client`]: who a request comes from (the peer, or behind a trusted proxy the client it
//!   names) and the network per-address limits count it under (IPv6 by /64);
//! - [`in_flight`]: separate in-flight budgets for uploads and reads, a cap per client, the
//!   request time limit;
//! - [`body`]: the per-chunk body read timeout (408);
//! - [`rate`]: token buckets on writes (per token, else per address, charged only to requests
//!   whose credentials pass) and on failed authentication, with their log lines.
//!
//! Every refusal is immediate and carries `Retry-After`: nothing queues.

pub mod body;
pub mod buckets;
pub mod client;
pub mod connections;
pub mod in_flight;
pub mod rate;

use crate::error::ErrorBody;
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use std::time::Duration;

pub use client::{ProxyHeader, TrustedProxies};

/// The limits a server runs with. The defaults are generous for agents and browsers (a busy
/// site's agents, the ingest bench's 32 clients and every test stay below them) and small
/// enough that one address cannot take what the others need.
#[derive(Debug, Clone)]
pub struct Limits {
    /// A request (body upload included) not answered by then gets a 503.
    pub request_timeout: Duration,
    /// A connection that has not sent a whole request head by then (also an idle keep-alive
    /// connection) is closed.
    pub header_read_timeout: Duration,
    /// A request body that sends nothing for this long is answered 408.
    pub body_chunk_timeout: Duration,
    /// A connection whose client takes no byte of its answer for this long is closed.
    pub write_timeout: Duration,
    /// Reads (GET, HEAD, OPTIONS) handled at once; more are answered 503 straight away.
    pub max_in_flight: usize,
    /// Writes (POST, PUT, DELETE) handled at once, apart from the reads' budget.
    pub max_uploads_in_flight: usize,
    /// Requests of one client network handled at once; more are answered 429.
    pub max_in_flight_per_client: usize,
    /// Connections open at once; the server accepts no more until one closes.
    pub max_connections: usize,
    /// Connections open at once from one peer network (trusted proxies excepted); more are
    /// closed as soon as they are accepted.
    pub max_connections_per_address: usize,
    /// Sustained writes per second per token (or per client network without a valid token);
    /// 0 turns the rate limit off.
    pub post_rate: f64,
    /// Writes a token or client may send at once before the rate applies.
    pub post_burst: f64,
    /// Sustained failed authentications per second per client network; 0 turns it off.
    pub auth_failure_rate: f64,
    /// Failed authentications a client network may have at once before that rate applies.
    pub auth_failure_burst: f64,
    /// Reverse proxies whose forwarded header names the client.
    pub proxies: TrustedProxies,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            request_timeout: Duration::from_secs(30),
            header_read_timeout: Duration::from_secs(10),
            body_chunk_timeout: Duration::from_secs(5),
            write_timeout: Duration::from_secs(10),
            max_in_flight: 512,
            max_uploads_in_flight: 128,
            max_in_flight_per_client: 32,
            max_connections: 1024,
            max_connections_per_address: 64,
            post_rate: 50.0,
            post_burst: 500.0,
            auth_failure_rate: 1.0,
            auth_failure_burst: 20.0,
            proxies: TrustedProxies::default(),
        }
    }
}

/// Requests that write (and count against the upload budget and the write rate): everything
/// but GET, HEAD, OPTIONS and TRACE.
pub fn is_write(method: &Method) -> bool {
    !matches!(
        *method,
        Method::GET | Method::HEAD | Method::OPTIONS | Method::TRACE
    )
}

/// A JSON refusal with `Retry-After`.
pub fn refuse(status: StatusCode, code: &str, message: &str, retry_after_s: u64) -> Response {
    let mut response = (status, Json(ErrorBody::new(code, message))).into_response();
    response
        .headers_mut()
        .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s));
    response
}
