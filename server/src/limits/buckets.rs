//! Token buckets, one per key (a client network or a token's hash): `burst` requests at once,
//! then `rate` per second.

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Buckets per key. Cloning shares the table.
#[derive(Clone)]
pub struct Buckets<K> {
    rate: f64,
    burst: f64,
    table: Arc<Mutex<HashMap<K, Bucket>>>,
}

#[derive(Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// Above this many tracked keys, buckets that have refilled (clients idle long enough to be
/// back at a full burst) are forgotten, so the table cannot grow without bound.
const MAX_TRACKED: usize = 10_000;

impl<K: Hash + Eq + Clone> Buckets<K> {
    /// `rate` per second after a `burst`; a rate of 0 (or less) lets everything through.
    pub fn new(rate: f64, burst: f64) -> Buckets<K> {
        Buckets {
            rate,
            burst: burst.max(1.0),
            table: Arc::new(Mutex::new(HashMap::new())),
        }
    }

    /// Takes one token of `key`'s bucket at `now`: `Ok` when there was one, else how long
    /// until there is.
    pub fn take(&self, key: &K, now: Instant) -> Result<(), Duration> {
        if self.rate <= 0.0 {
            return Ok(());
        }
        let mut table = self
            .table
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if table.len() >= MAX_TRACKED {
            let (rate, burst) = (self.rate, self.burst);
            table.retain(|_, b| b.tokens + now.duration_since(b.at).as_secs_f64() * rate < burst);
        }
        let bucket = table.entry(key.clone()).or_insert(Bucket {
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
            // A tiny rate makes the wait overflow a Duration (the flags refuse such rates;
            // this keeps a Limits built in code from panicking): wait "forever".
            let wait = (1.0 - bucket.tokens) / self.rate;
            Err(Duration::try_from_secs_f64(wait).unwrap_or(Duration::MAX))
        }
    }

    /// Keys tracked now (for tests of the bound).
    pub fn tracked(&self) -> usize {
        self.table
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tiny_rate_never_panics() {
        let rate = Buckets::new(1e-300, 1.0);
        let now = Instant::now();
        assert_eq!(rate.take(&1, now), Ok(()));
        assert_eq!(rate.take(&1, now), Err(Duration::MAX));
    }

    #[test]
    fn buckets_allow_a_burst_then_the_rate() {
        let rate = Buckets::new(2.0, 3.0);
        let t0 = Instant::now();
        for _ in 0..3 {
            assert!(rate.take(&"a", t0).is_ok());
        }
        let wait = rate.take(&"a", t0).expect_err("burst used up");
        assert!((wait.as_secs_f64() - 0.5).abs() < 1e-9, "{wait:?}");
        // Another key has its own bucket.
        assert!(rate.take(&"b", t0).is_ok());
        // Half a second later one token (2/s) has come back, and only one.
        let t1 = t0 + Duration::from_millis(500);
        assert!(rate.take(&"a", t1).is_ok());
        assert!(rate.take(&"a", t1).is_err());
        // Long idle: back to the burst, never above it.
        let t2 = t1 + Duration::from_secs(3600);
        for _ in 0..3 {
            assert!(rate.take(&"a", t2).is_ok());
        }
        assert!(rate.take(&"a", t2).is_err());
        // Off: everything passes.
        let off = Buckets::new(0.0, 1.0);
        for _ in 0..100 {
            assert!(off.take(&"a", t0).is_ok());
        }
    }

    #[test]
    fn refilled_buckets_are_forgotten_past_the_bound() {
        let rate = Buckets::new(2.0, 2.0);
        let t0 = Instant::now();
        for k in 0..MAX_TRACKED {
            assert!(rate.take(&k, t0).is_ok());
        }
        assert_eq!(rate.tracked(), MAX_TRACKED);
        // Half a second later (at 2/s) every bucket is full again: the next new key sweeps
        // them out.
        let t1 = t0 + Duration::from_millis(500);
        assert!(rate.take(&usize::MAX, t1).is_ok());
        assert_eq!(rate.tracked(), 1);
        // Buckets still below their burst are kept.
        for k in 0..MAX_TRACKED - 1 {
            assert!(rate.take(&k, t1).is_ok());
        }
        assert_eq!(rate.tracked(), MAX_TRACKED);
        assert!(rate.take(&(usize::MAX - 1), t1).is_ok());
        assert_eq!(rate.tracked(), MAX_TRACKED + 1);
    }
}
