//! Difference images, kept in memory once made: a page view asks for one per visibly
//! different frame, and making one decodes two full frames. Both frames are immutable
//! (content-addressed), so a cached image never goes stale; the cache is bounded by bytes
//! ([`BUDGET`]) and drops the least recently used image first. Unlike thumbnails (kept in the
//! database, a fraction of the image store), these are not worth a table: they are made from
//! two stored frames in milliseconds, and a pair nobody looks at should cost nothing.

use hashlink::LruCache;
use std::sync::{Arc, LazyLock, Mutex};

/// Bytes of PNG the cache holds at most.
pub const BUDGET: usize = 32 << 20;

/// An LRU map of PNGs whose total size stays within a byte budget.
pub struct ByteLru {
    entries: LruCache<(String, String), Arc<Vec<u8>>>,
    bytes: usize,
    budget: usize,
}

impl ByteLru {
    pub fn new(budget: usize) -> ByteLru {
        ByteLru {
            entries: LruCache::new_unbounded(),
            bytes: 0,
            budget,
        }
    }

    pub fn get(&mut self, key: &(String, String)) -> Option<Arc<Vec<u8>>> {
        self.entries.get(key).cloned()
    }

    /// Keeps `png` under `key` unless it alone is over the budget, dropping the least recently
    /// used entries until the total fits.
    pub fn insert(&mut self, key: (String, String), png: Arc<Vec<u8>>) {
        if png.len() > self.budget {
            return;
        }
        self.bytes += png.len();
        if let Some(old) = self.entries.insert(key, png) {
            self.bytes -= old.len();
        }
        while self.bytes > self.budget {
            match self.entries.remove_lru() {
                Some((_, gone)) => self.bytes -= gone.len(),
                None => break,
            }
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }
}

static CACHE: LazyLock<Mutex<ByteLru>> = LazyLock::new(|| Mutex::new(ByteLru::new(BUDGET)));

/// The cached difference image of `sha` against `reference`.
pub fn get(sha: &str, reference: &str) -> Option<Arc<Vec<u8>>> {
    let key = (sha.to_owned(), reference.to_owned());
    CACHE.lock().ok()?.get(&key)
}

pub fn put(sha: &str, reference: &str, png: Arc<Vec<u8>>) {
    if let Ok(mut cache) = CACHE.lock() {
        cache.insert((sha.to_owned(), reference.to_owned()), png);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(n: u8) -> (String, String) {
        (n.to_string(), "r".to_owned())
    }

    #[test]
    fn the_cache_stays_within_its_budget_dropping_the_oldest_use_first() {
        let mut c = ByteLru::new(100);
        c.insert(key(1), Arc::new(vec![0; 40]));
        c.insert(key(2), Arc::new(vec![0; 40]));
        assert!(c.get(&key(1)).is_some(), "1 is now the most recently used");
        c.insert(key(3), Arc::new(vec![0; 40]));
        assert_eq!(c.bytes(), 80);
        assert!(c.get(&key(2)).is_none(), "2 was the least recently used");
        assert!(c.get(&key(1)).is_some() && c.get(&key(3)).is_some());
        c.insert(key(4), Arc::new(vec![0; 101]));
        assert!(c.get(&key(4)).is_none(), "over the budget alone: not kept");
        c.insert(key(1), Arc::new(vec![0; 10]));
        assert_eq!(c.bytes(), 50, "a replaced entry's bytes are given back");
    }
}
