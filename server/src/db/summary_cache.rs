//! The values of SQLite's summary groups, kept in memory by its single writer.
//!
//! On PostgreSQL several processes write, so each summary is moved in the database itself
//! (quantile anchors, index seeks, an advisory lock per group; see [`super::ingest`]): about 14
//! statements per scene, 80 per run. SQLite has one writer at a time, and sqlx answers each
//! statement through a channel to the connection's thread, so those statements, not the disk,
//! bounded SQLite's ingest. Its writer therefore keeps each group it has touched as two sorted
//! vectors (FPS and median frame time of the `ok` results, ordered by value then `run_seq`, the
//! order of the database's indexes), and a group commit updates every group it touched with
//! two statements in all: one read of the groups' summary rows, one multi-row write.
//!
//! The cache is only ever trusted against the database: a group is used only if the summary
//! row it last wrote is still the row in the table. Anything else that changed the group (a
//! delete, a rebuild, another process on the same file) changed that row, and the group is read
//! again from `scene_results`. A delete or rebuild in this process also clears the cache. When
//! a batch fails, every cached group is dropped. Memory is bounded by [`MAX_CACHED_VALUES`]:
//! past it the cache starts again empty, and groups are read again as they are touched.

use std::collections::HashMap;

/// Most (value, run) pairs held over all groups: 16 bytes each, so about 64 MiB. A site past
/// that re-reads a group from its index when a batch touches it, which costs one query.
pub const MAX_CACHED_VALUES: usize = 4_000_000;

/// A summary group's key: (GPU id, comparison set, scene).
pub type GroupKey = (i64, String, i64);

/// One scene result a batch added to a group.
#[derive(Debug, Clone)]
pub struct Added {
    pub seq: i64,
    pub run_id: String,
    pub ok: bool,
    pub fps: f64,
    pub median_ms: Option<f64>,
}

/// The summary row as stored: what a cached group must still find in the table to be used.
pub use super::summary_row::StoredSummary;

/// A group's values, sorted as the database's indexes sort them.
#[derive(Debug, Clone, Default)]
pub struct GroupValues {
    /// (fps, run_seq) of the `ok` results, ascending.
    pub fps: Vec<(f64, i64)>,
    /// (median_ms, run_seq) of the `ok` results that have frame times, ascending.
    pub frame_ms: Vec<(f64, i64)>,
    pub failed: i64,
    /// Id of the run at the top of `fps` (the best; ties go to the newest run).
    pub best_run_id: Option<String>,
    /// The row this group last wrote.
    pub written: Option<StoredSummary>,
}

/// Quantile `p` (type 7) of sorted `values` and the run at its lower rank, as the database
/// path computes it (the same arithmetic, so both give identical rows).
pub fn quantile(values: &[(f64, i64)], p: f64) -> Option<(f64, i64)> {
    let n = values.len() as i64;
    if n == 0 {
        return None;
    }
    let (lo, frac) = super::ingest::quantile_position(n, p);
    let at = values[lo as usize];
    let value = if frac > 0.0 {
        match values.get(lo as usize + 1) {
            Some(next) => at.0 + frac * (next.0 - at.0),
            None => at.0,
        }
    } else {
        at.0
    };
    Some((value, at.1))
}

fn insert_sorted(values: &mut Vec<(f64, i64)>, v: (f64, i64)) {
    let at = values.partition_point(|x| x.0.total_cmp(&v.0).then(x.1.cmp(&v.1)).is_lt());
    values.insert(at, v);
}

impl GroupValues {
    /// Built from the `ok` results' (fps, run_seq) and (median_ms, run_seq) pairs, in any order
    /// (sorting what an index already sorted costs one pass), and the count of failed results.
    pub fn from_columns(
        mut fps: Vec<(f64, i64)>,
        mut frame_ms: Vec<(f64, i64)>,
        failed: i64,
    ) -> Self {
        let order = |a: &(f64, i64), b: &(f64, i64)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        fps.sort_by(order);
        frame_ms.sort_by(order);
        GroupValues {
            fps,
            frame_ms,
            failed,
            ..GroupValues::default()
        }
    }

    /// Adds one result; keeps the best run's id when the result becomes the best.
    pub fn add(&mut self, a: &Added) {
        if !a.ok {
            self.failed += 1;
            return;
        }
        insert_sorted(&mut self.fps, (a.fps, a.seq));
        if let Some(ms) = a.median_ms {
            insert_sorted(&mut self.frame_ms, (ms, a.seq));
        }
        if self.fps.last().is_some_and(|top| top.1 == a.seq) {
            self.best_run_id = Some(a.run_id.clone());
        }
    }

    /// (value, run_seq) pairs held.
    pub fn len(&self) -> usize {
        self.fps.len() + self.frame_ms.len()
    }

    /// True when the group holds no value (failed results only).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The run_seq of the best result, whose id [`Self::best_run_id`] must name.
    pub fn best_seq(&self) -> Option<i64> {
        self.fps.last().map(|top| top.1)
    }
}

/// The groups SQLite's writer holds; guarded by the store's write lock.
#[derive(Debug, Default)]
pub struct SummaryCache {
    groups: HashMap<GroupKey, GroupValues>,
    values: usize,
    /// Groups read from the database since start (misses), for tests and diagnostics.
    pub reads: u64,
}

impl SummaryCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every group (after a delete, a rebuild or a failed batch).
    pub fn clear(&mut self) {
        self.groups.clear();
        self.values = 0;
    }

    /// The cached group `key` if the summary row it last wrote is still `stored`.
    pub fn take_valid(
        &mut self,
        key: &GroupKey,
        stored: Option<&StoredSummary>,
    ) -> Option<GroupValues> {
        let g = self.groups.remove(key)?;
        self.values -= g.len();
        (g.written.as_ref() == stored && stored.is_some()).then_some(g)
    }

    /// Puts a group (back) after its summary was written.
    pub fn put(&mut self, key: GroupKey, g: GroupValues) {
        self.values += g.len();
        if let Some(old) = self.groups.insert(key, g) {
            self.values -= old.len();
        }
        if self.values > MAX_CACHED_VALUES {
            self.clear();
        }
    }

    /// Groups held.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn added(seq: i64, fps: f64) -> Added {
        Added {
            seq,
            run_id: format!("run-{seq}"),
            ok: true,
            fps,
            median_ms: Some(1000.0 / fps),
        }
    }

    #[test]
    fn added_values_stay_sorted_by_value_then_run() {
        let mut g = GroupValues::default();
        for (seq, fps) in [(1, 50.0), (2, 40.0), (3, 50.0), (4, 60.0), (5, 40.0)] {
            g.add(&added(seq, fps));
        }
        let fps: Vec<(f64, i64)> = g.fps.clone();
        assert_eq!(
            fps,
            vec![(40.0, 2), (40.0, 5), (50.0, 1), (50.0, 3), (60.0, 4)]
        );
        assert_eq!(g.best_run_id.as_deref(), Some("run-4"));
        g.add(&added(6, 60.0));
        // A tie with the best goes to the newest run.
        assert_eq!(g.best_run_id.as_deref(), Some("run-6"));
        g.add(&Added {
            ok: false,
            ..added(7, 1.0)
        });
        assert_eq!(g.failed, 1);
        assert_eq!(g.fps.len(), 6);
    }

    #[test]
    fn quantiles_are_type_7() {
        let v: Vec<(f64, i64)> = [1.0, 2.0, 3.0, 4.0]
            .iter()
            .enumerate()
            .map(|(i, &x)| (x, i as i64))
            .collect();
        assert_eq!(quantile(&v, 0.25), Some((1.75, 0)));
        assert_eq!(quantile(&v, 0.5), Some((2.5, 1)));
        assert_eq!(quantile(&v, 1.0), Some((4.0, 3)));
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn a_group_is_used_only_while_its_row_is_unchanged() {
        let mut cache = SummaryCache::new();
        let key: GroupKey = (1, "s".into(), 2);
        let at = Some((50.0, 1));
        let row = StoredSummary::new(
            2,
            (1, 0, 1),
            super::super::summary_row::Quantiles {
                q1: at,
                median: at,
                q3: at,
                frame_ms: Some((20.0, 1)),
            },
            Some((50.0, "run-1".into())),
        );
        let mut g = GroupValues::default();
        g.add(&added(1, 50.0));
        g.written = Some(row.clone());
        cache.put(key.clone(), g.clone());
        assert!(cache.take_valid(&key, Some(&row)).is_some());
        cache.put(key.clone(), g.clone());
        let mut changed = row.clone();
        changed.shown.runs = 2;
        assert!(cache.take_valid(&key, Some(&changed)).is_none());
        assert!(cache.is_empty(), "a stale group is dropped");
        cache.put(key.clone(), g);
        assert!(
            cache.take_valid(&key, None).is_none(),
            "the row was deleted"
        );
    }
}
