//! Rates: a token bucket on writes (POST, PUT, DELETE) per submitter, and one on failed
//! authentication per client network, with a log line for every failed authentication and
//! every DELETE.
//!
//! A write that carries a valid token is charged to that token (by its SHA-256: the table never
//! holds a token), whatever address it comes from, so agents behind one NAT or proxy do not
//! share an allowance; any other write is charged to its client network. A request whose
//! credentials will be refused is never charged to the write allowance of anyone: it goes to
//! the failure bucket of its network instead, and once that is empty such requests are answered
//! 429 before anything checks them, which also bounds the log lines a stranger can cause. A
//! request with a valid token is never refused for its neighbours' failures (guessing a token
//! of 16 or more characters is hopeless at any rate; what the limit protects is the log and the
//! agents).

use super::buckets::Buckets;
use super::client::{Client, Network};
use super::{is_write, refuse};
use crate::auth::{self, Role, Tokens};
use axum::extract::{Request, State};
use axum::http::{Method, StatusCode};
use axum::middleware::Next;
use axum::response::Response;
use sha2::{Digest, Sha256};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What a write is charged to.
#[derive(Clone, PartialEq, Eq, Hash)]
pub enum Payer {
    /// The SHA-256 of a valid bearer token.
    Token([u8; 32]),
    /// A client network (anonymous writes, or an unknown token on a server that needs none).
    Network(Network),
}

/// The buckets of [`super::Limits`]'s write and failure rates.
#[derive(Clone)]
pub struct Rates {
    pub writes: Buckets<Payer>,
    pub failures: Buckets<Network>,
}

impl Rates {
    pub fn new(write_rate: f64, write_burst: f64, fail_rate: f64, fail_burst: f64) -> Rates {
        Rates {
            writes: Buckets::new(write_rate, write_burst),
            failures: Buckets::new(fail_rate, fail_burst),
        }
    }
}

/// Will the handler refuse this request's credentials (401 or 403)? The same rules the
/// extractors apply ([`Tokens::check_submit`] for writes, [`Tokens::check_admin`] for
/// DELETE), so that the charge can be decided before the handler runs.
fn credentials_refused(tokens: &Tokens, request: &Request) -> bool {
    let headers = request.headers();
    match *request.method() {
        Method::DELETE => tokens.check_admin(headers).is_err(),
        Method::POST | Method::PUT | Method::PATCH => tokens.check_submit(headers).is_err(),
        _ => false,
    }
}

/// Who pays for a write from `net` with these credentials.
fn payer(tokens: &Tokens, request: &Request, net: Network) -> Payer {
    match tokens.role(request.headers()) {
        Role::Submitter | Role::Admin => match auth::bearer(request.headers()) {
            Some(token) => Payer::Token(Sha256::digest(token.as_bytes()).into()),
            None => Payer::Network(net),
        },
        Role::Anonymous | Role::Invalid => Payer::Network(net),
    }
}

fn retry_after(wait: Duration) -> u64 {
    // Whole seconds, rounded up; "forever" saturates.
    wait.as_secs_f64().ceil().max(1.0) as u64
}

/// Middleware: the write and failure rates, and the log lines of failed authentications and
/// DELETEs. Requests without a [`Client`] (in-process calls) are logged but never limited.
pub async fn limit_rates(State(rates): State<Rates>, request: Request, next: Next) -> Response {
    let client = request.extensions().get::<Client>().copied();
    let tokens = request
        .extensions()
        .get::<Arc<Tokens>>()
        .cloned()
        .unwrap_or_default();
    let refused = credentials_refused(&tokens, &request);
    let now = Instant::now();
    let mut over_rate = None;
    if let Some(client) = client {
        if refused {
            if let Err(wait) = rates.failures.take(&client.net, now) {
                // Not logged above debug: these are what would flood the log.
                tracing::debug!(client = %client.addr, "failed authentication limit reached");
                return refuse(
                    StatusCode::TOO_MANY_REQUESTS,
                    "rate_limited",
                    "too many failed authentications from this address, retry later",
                    retry_after(wait),
                );
            }
        } else if is_write(request.method()) {
            let payer = payer(&tokens, &request, client.net);
            if let Err(wait) = rates.writes.take(&payer, now) {
                let whose = match payer {
                    Payer::Token(_) => "this token",
                    Payer::Network(_) => "this address",
                };
                over_rate = Some(refuse(
                    StatusCode::TOO_MANY_REQUESTS,
                    "rate_limited",
                    &format!("too many writes from {whose}, retry later"),
                    retry_after(wait),
                ));
            }
        }
    }
    let method = request.method().clone();
    let path = request.uri().path().to_owned();
    let response = match over_rate {
        Some(refusal) => refusal,
        None => next.run(request).await,
    };
    let status = response.status();
    let (client_addr, peer) = client.map_or_else(
        || ("-".to_owned(), "-".to_owned()),
        |c| (c.addr.to_string(), c.peer.to_string()),
    );
    if status == StatusCode::UNAUTHORIZED || status == StatusCode::FORBIDDEN {
        tracing::warn!(
            target: "glperf_server::audit",
            client = %client_addr,
            peer = %peer,
            method = %method,
            path = %path,
            status = status.as_u16(),
            "authentication failed"
        );
    } else if method == Method::DELETE {
        tracing::warn!(
            target: "glperf_server::audit",
            client = %client_addr,
            peer = %peer,
            path = %path,
            status = status.as_u16(),
            "delete request"
        );
    }
    response
}
