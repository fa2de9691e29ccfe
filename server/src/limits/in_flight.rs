//! Requests being handled at once: two budgets, one for uploads (requests that write) and one
//! for reads, so that uploads stalled on a slow client can never make `/healthz` or a page
//! wait; and a cap per client network, so that one address cannot take either budget. All
//! refuse at once (503, or 429 for one client's excess) instead of queueing.
//!
//! Also the request time limit, which drops a handler that takes too long.

use super::client::{Client, Network};
use super::{is_write, refuse};
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::middleware::Next;
use axum::response::Response;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::Semaphore;

/// The in-flight budgets of [`super::Limits`].
#[derive(Clone)]
pub struct Budgets {
    reads: Arc<Semaphore>,
    uploads: Arc<Semaphore>,
    per_client: PerKey<Network>,
}

impl Budgets {
    pub fn new(reads: usize, uploads: usize, per_client: usize) -> Budgets {
        Budgets {
            reads: Arc::new(Semaphore::new(reads.max(1))),
            uploads: Arc::new(Semaphore::new(uploads.max(1))),
            per_client: PerKey::new(per_client),
        }
    }
}

/// Counts per key with a cap: [`PerKey::enter`] gives a guard while the key is under it.
#[derive(Clone)]
pub struct PerKey<K: std::hash::Hash + Eq + Copy> {
    cap: usize,
    counts: Arc<Mutex<HashMap<K, usize>>>,
}

impl<K: std::hash::Hash + Eq + Copy> PerKey<K> {
    pub fn new(cap: usize) -> PerKey<K> {
        PerKey {
            cap: cap.max(1),
            counts: Arc::new(Mutex::new(HashMap::new())),
        }
    }

    /// One more for `key`, or `None` when it already has `cap`. The count goes down when the
    /// guard is dropped; keys at zero are removed, so the table holds only keys in use.
    pub fn enter(&self, key: K) -> Option<Entered<K>> {
        let mut counts = self
            .counts
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let count = counts.entry(key).or_insert(0);
        if *count >= self.cap {
            return None;
        }
        *count += 1;
        Some(Entered {
            key,
            counts: self.counts.clone(),
        })
    }

    /// The count of `key` now.
    pub fn count(&self, key: K) -> usize {
        self.counts
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .get(&key)
            .copied()
            .unwrap_or(0)
    }
}

/// One entry of a [`PerKey`], given back on drop.
pub struct Entered<K: std::hash::Hash + Eq + Copy> {
    key: K,
    counts: Arc<Mutex<HashMap<K, usize>>>,
}

impl<K: std::hash::Hash + Eq + Copy> Drop for Entered<K> {
    fn drop(&mut self) {
        let mut counts = self
            .counts
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(count) = counts.get_mut(&self.key) {
            *count -= 1;
            if *count == 0 {
                counts.remove(&self.key);
            }
        }
    }
}

/// Middleware: 429 when the request's client network already has
/// [`super::Limits::max_in_flight_per_client`] requests in flight, 503 when the upload or read
/// budget is used up; both with `Retry-After`.
pub async fn limit_in_flight(
    State(budgets): State<Budgets>,
    request: Request,
    next: Next,
) -> Response {
    let _client = match request.extensions().get::<Client>() {
        Some(client) => match budgets.per_client.enter(client.net) {
            Some(entered) => Some(entered),
            None => {
                return refuse(
                    StatusCode::TOO_MANY_REQUESTS,
                    "too_many_in_flight",
                    "too many requests in flight from this address, retry later",
                    1,
                )
            }
        },
        None => None,
    };
    let (budget, what) = if is_write(request.method()) {
        (&budgets.uploads, "uploads")
    } else {
        (&budgets.reads, "requests")
    };
    let Ok(_permit) = budget.clone().try_acquire_owned() else {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            &format!("the server is handling too many {what}, retry later"),
            1,
        );
    };
    next.run(request).await
}

/// Middleware: 503 with `Retry-After` when a request (reading its body included) takes longer
/// than [`super::Limits::request_timeout`]; the handler is dropped, so a slow client or a
/// stuck database never holds a request forever.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_gets_its_cap_and_no_more_until_one_leaves() {
        let per = PerKey::new(2);
        let a = per.enter("a").expect("first");
        let b = per.enter("a").expect("second");
        assert!(per.enter("a").is_none(), "third refused");
        // Another key is counted apart.
        let other = per.enter("b").expect("other key");
        assert_eq!((per.count("a"), per.count("b")), (2, 1));
        drop(a);
        assert_eq!(per.count("a"), 1);
        let c = per.enter("a").expect("a slot came back");
        drop((b, c, other));
        assert_eq!((per.count("a"), per.count("b")), (0, 0));
        assert!(
            per.counts.lock().expect("lock").is_empty(),
            "keys at 0 leave"
        );
    }
}
