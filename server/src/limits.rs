//! What keeps one client from taking the server: a cap on requests in flight (503 beyond it,
//! at once, instead of a queue that grows), a per-client token bucket on writes (429 with
//! `Retry-After`, which the agent honours), and the time limits applied in [`crate::serve_with`]
//! (request timeout, header-read timeout).

use crate::error::ErrorBody;
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The limits a server runs with. The defaults are generous: a busy site's agents, the ingest
/// bench's 32 clients and every test stay far below them.
#[derive(Debug, Clone)]
pub struct Limits {
    /// A request (body upload included) not answered by then gets a 503.
    pub request_timeout: Duration,
    /// A connection that has not sent a whole request head by then (also an idle keep-alive
    /// connection) is closed.
    pub header_read_timeout: Duration,
    /// Requests handled at once; more are answered 503 straight away.
    pub max_in_flight: usize,
    /// Sustained POSTs per second per client address; 0 turns the rate limit off.
    pub post_rate: f64,
    /// POSTs a client may send at once before the rate applies.
    pub post_burst: f64,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            request_timeout: Duration::from_secs(30),
            header_read_timeout: Duration::from_secs(10),
            max_in_flight: 512,
            post_rate: 50.0,
            post_burst: 500.0,
        }
    }
}

/// Requests in flight, counted against [`Limits::max_in_flight`].
#[derive(Clone)]
pub struct InFlight(Arc<tokio::sync::Semaphore>);

impl InFlight {
    pub fn new(max: usize) -> InFlight {
        InFlight(Arc::new(tokio::sync::Semaphore::new(max.max(1))))
    }
}

/// Middleware: 503 with `Retry-After` when [`Limits::max_in_flight`] requests are already
/// being handled.
pub async fn limit_in_flight(
    State(limit): State<InFlight>,
    request: Request,
    next: Next,
) -> Response {
    match limit.0.clone().try_acquire_owned() {
        Ok(_permit) => next.run(request).await,
        Err(_) => refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            "the server is handling too many requests, retry later",
            1,
        ),
    }
}

/// Middleware: 503 with `Retry-After` when a request (reading its body included) takes longer
/// than [`Limits::request_timeout`]; the handler is dropped, so a slow client or a stuck
/// database never holds a request forever.
pub async fn limit_time(State(timeout): State<Duration>, request: Request, next: Next) -> Response {
    match tokio::time::timeout(timeout, next.run(request)).await {
        Ok(response) => response,
        Err(_) => {
            tracing::warn!(timeout_s = timeout.as_secs_f64(), "request timed out");
            refuse(
                StatusCode::SERVICE_UNAVAILABLE,
                "timeout",
                "the request took too long, retry later",
                1,
            )
        }
    }
}

/// Token buckets per client address for POST requests.
#[derive(Clone)]
pub struct PostRate {
    rate: f64,
    burst: f64,
    buckets: Arc<Mutex<HashMap<IpAddr, Bucket>>>,
}

#[derive(Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// Above this many tracked addresses, buckets that have refilled (clients idle long enough to
/// be back at a full burst) are forgotten, so the table cannot grow without bound.
const MAX_TRACKED: usize = 10_000;

impl PostRate {
    pub fn new(rate: f64, burst: f64) -> PostRate {
        PostRate {
            rate,
            burst: burst.max(1.0),
            buckets: Arc::new(Mutex::new(HashMap::new())),
        }
    }

    /// Takes one token of `client`'s bucket at `now`: `Ok` when there was one, else how long
    /// until there is.
    pub fn take(&self, client: IpAddr, now: Instant) -> Result<(), Duration> {
        if self.rate <= 0.0 {
            return Ok(());
        }
        let mut buckets = self
            .buckets
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if buckets.len() >= MAX_TRACKED {
            let (rate, burst) = (self.rate, self.burst);
            buckets.retain(|_, b| b.tokens + now.duration_since(b.at).as_secs_f64() * rate < burst);
        }
        let bucket = buckets.entry(client).or_insert(Bucket {
            tokens: self.burst,
            at: now,
        });
        let refill = now.duration_since(bucket.at).as_secs_f64() * self.rate;
        bucket.tokens = (bucket.tokens + refill).min(self.burst);
        bucket.at = now;
        if bucket.tokens >= 1.0 {
            bucket.tokens -= 1.0;
            Ok(())
        } else {
            // A tiny rate makes the wait overflow a Duration (the flag refuses such rates;
            // this keeps a Limits built in code from panicking): wait "forever".
            let wait = (1.0 - bucket.tokens) / self.rate;
            Err(Duration::try_from_secs_f64(wait).unwrap_or(Duration::MAX))
        }
    }
}

/// Middleware: 429 with `Retry-After` (whole seconds, rounded up) when a client's POSTs exceed
/// [`Limits::post_rate`]. The client is the connection's peer address; requests that come
/// without one (in-process calls, never over the network) are not limited.
pub async fn limit_post_rate(
    State(rate): State<PostRate>,
    request: Request,
    next: Next,
) -> Response {
    // PUT too: frame uploads are writes, as runs are.
    if request.method() == Method::POST || request.method() == Method::PUT {
        if let Some(ConnectInfo(peer)) = request.extensions().get::<ConnectInfo<SocketAddr>>() {
            if let Err(wait) = rate.take(peer.ip(), Instant::now()) {
                let secs = wait.as_secs_f64().ceil().max(1.0) as u64;
                return refuse(
                    StatusCode::TOO_MANY_REQUESTS,
                    "rate_limited",
                    "too many submissions from this address, retry later",
                    secs,
                );
            }
        }
    }
    next.run(request).await
}

fn refuse(status: StatusCode, code: &str, message: &str, retry_after_s: u64) -> Response {
    let mut response = (status, Json(ErrorBody::new(code, message))).into_response();
    response
        .headers_mut()
        .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s));
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tiny_rate_never_panics() {
        let rate = PostRate::new(1e-300, 1.0);
        let (client, now) = (IpAddr::from([192, 0, 2, 1]), Instant::now());
        assert_eq!(rate.take(client, now), Ok(()));
        assert_eq!(rate.take(client, now), Err(Duration::MAX));
    }

    #[test]
    fn buckets_allow_a_burst_then_the_rate() {
        let rate = PostRate::new(2.0, 3.0);
        let a: IpAddr = "192.0.2.1".parse().expect("ip");
        let b: IpAddr = "192.0.2.2".parse().expect("ip");
        let t0 = Instant::now();
        for _ in 0..3 {
            assert!(rate.take(a, t0).is_ok());
        }
        let wait = rate.take(a, t0).expect_err("burst used up");
        assert!((wait.as_secs_f64() - 0.5).abs() < 1e-9, "{wait:?}");
        // Another client has its own bucket.
        assert!(rate.take(b, t0).is_ok());
        // Half a second later one token (2/s) has come back, and only one.
        let t1 = t0 + Duration::from_millis(500);
        assert!(rate.take(a, t1).is_ok());
        assert!(rate.take(a, t1).is_err());
        // Off: everything passes.
        let off = PostRate::new(0.0, 1.0);
        for _ in 0..100 {
            assert!(off.take(a, t0).is_ok());
        }
    }
}
