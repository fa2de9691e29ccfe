//! The summary row of one GPU × comparison set × scene (`gpu_scene_summary`), defined once:
//! its columns ([`summary_columns!`], [`anchor_columns!`]) and its struct ([`StoredSummary`]).
//! Every writer (the per-run path of both engines, both engines' batches) and every reader
//! (the API, the pages, the writers' caches) goes through these, so a column is added here and
//! nowhere else: the INSERT, the SELECTs and the struct follow, and a test holds the upsert's
//! SET list to the same columns.
//!
//! A row has two parts. What the API and the pages show ([`SceneSummary`]: counts, FPS median
//! and quartiles, best run, median frame time) and what only the writers need to move the
//! quantiles on by a few index seeks instead of a scan (the `*_seq` anchors: the run at each
//! quantile's lower rank; see `ingest`'s `quantile`).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The columns of [`SceneSummary`], in its field order, each after the table alias `$p`
/// (`""` or `"s."`).
#[macro_export]
macro_rules! summary_columns {
    ($p:literal) => {
        concat!(
            $p,
            "scene, ",
            $p,
            "runs, ",
            $p,
            "failed_runs, ",
            $p,
            "median_fps, ",
            $p,
            "q1_fps, ",
            $p,
            "q3_fps, ",
            $p,
            "best_fps, ",
            $p,
            "best_run_id, ",
            $p,
            "median_frame_ms"
        )
    };
}

/// The writers' columns of a summary row after [`summary_columns!`], in [`StoredSummary`]'s
/// field order.
#[macro_export]
macro_rules! anchor_columns {
    ($p:literal) => {
        concat!(
            $p,
            "frame_ms_runs, ",
            $p,
            "q1_seq, ",
            $p,
            "median_seq, ",
            $p,
            "q3_seq, ",
            $p,
            "frame_ms_seq"
        )
    };
}

/// Aggregate of one scene over the runs of one GPU and one suite version. Only runs whose scene
/// status is `ok` count toward the FPS statistics; the others are `failed_runs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, sqlx::FromRow, ToSchema)]
pub struct SceneSummary {
    pub scene: i64,
    /// Runs in which this scene was measured.
    pub runs: i64,
    /// Runs in which this scene failed (compile failure or other error).
    pub failed_runs: i64,
    /// Median of the runs' FPS (linear interpolation between the middle two).
    pub median_fps: Option<f64>,
    /// First quartile of the runs' FPS (type-7 quantile, as numpy's default).
    pub q1_fps: Option<f64>,
    /// Third quartile of the runs' FPS; `q3_fps - q1_fps` is the interquartile range.
    pub q3_fps: Option<f64>,
    pub best_fps: Option<f64>,
    /// The run that reached `best_fps`.
    pub best_run_id: Option<String>,
    /// Median of the runs' median frame time, ms.
    pub median_frame_ms: Option<f64>,
}

/// A whole stored summary row after its GPU and suite: what the API shows and the quantiles'
/// anchor runs. The writers read the previous row as this, write this, and their caches are
/// trusted only while the table still holds the row they wrote (equal, field by field).
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct StoredSummary {
    #[sqlx(flatten)]
    pub shown: SceneSummary,
    /// `ok` runs that have frame times (the median frame time is over these).
    pub frame_ms_runs: i64,
    pub q1_seq: Option<i64>,
    pub median_seq: Option<i64>,
    pub q3_seq: Option<i64>,
    pub frame_ms_seq: Option<i64>,
}

/// A quantile as the writers find it: its value and the run at its lower rank.
pub type Anchored = Option<(f64, i64)>;

/// The quantiles of a group as computed, with their anchor runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quantiles {
    pub q1: Anchored,
    pub median: Anchored,
    pub q3: Anchored,
    /// The median of the runs' median frame times.
    pub frame_ms: Anchored,
}

impl StoredSummary {
    /// The row of group `scene` with these counts, quantiles and best (FPS, run id).
    pub fn new(
        scene: i64,
        (runs, failed_runs, frame_ms_runs): (i64, i64, i64),
        q: Quantiles,
        best: Option<(f64, String)>,
    ) -> StoredSummary {
        let (best_fps, best_run_id) = best.map_or((None, None), |(f, id)| (Some(f), Some(id)));
        StoredSummary {
            shown: SceneSummary {
                scene,
                runs,
                failed_runs,
                median_fps: q.median.map(|a| a.0),
                q1_fps: q.q1.map(|a| a.0),
                q3_fps: q.q3.map(|a| a.0),
                best_fps,
                best_run_id,
                median_frame_ms: q.frame_ms.map(|a| a.0),
            },
            frame_ms_runs,
            q1_seq: q.q1.map(|a| a.1),
            median_seq: q.median.map(|a| a.1),
            q3_seq: q.q3.map(|a| a.1),
            frame_ms_seq: q.frame_ms.map(|a| a.1),
        }
    }

    /// The row's quantiles with their anchors; a quantile without its anchor counts as none.
    pub fn quantiles(&self) -> Quantiles {
        let s = &self.shown;
        Quantiles {
            q1: s.q1_fps.zip(self.q1_seq),
            median: s.median_fps.zip(self.median_seq),
            q3: s.q3_fps.zip(self.q3_seq),
            frame_ms: s.median_frame_ms.zip(self.frame_ms_seq),
        }
    }

    /// The best (FPS, run id).
    pub fn best(&self) -> Option<(f64, String)> {
        self.shown.best_fps.zip(self.shown.best_run_id.clone())
    }

    /// An empty group's row: what a group reads before its first result.
    pub fn empty(scene: i64) -> StoredSummary {
        StoredSummary::new(scene, (0, 0, 0), Quantiles::default(), None)
    }
}

/// The row's INSERT up to its values: GPU, suite, then [`summary_columns!`] and
/// [`anchor_columns!`], the order in which every writer binds them.
#[macro_export]
macro_rules! summary_insert {
    () => {
        concat!(
            "INSERT INTO gpu_scene_summary (gpu_id, suite_version, ",
            $crate::summary_columns!(""),
            ", ",
            $crate::anchor_columns!(""),
            ")"
        )
    };
}

/// What follows the values of [`summary_insert!`]: an existing row is replaced, column by
/// column (a test holds this list to the two column lists).
#[macro_export]
macro_rules! summary_upsert {
    () => {
        " ON CONFLICT (gpu_id, suite_version, scene) DO UPDATE SET
             runs = excluded.runs, failed_runs = excluded.failed_runs,
             median_fps = excluded.median_fps, q1_fps = excluded.q1_fps,
             q3_fps = excluded.q3_fps, best_fps = excluded.best_fps,
             best_run_id = excluded.best_run_id,
             median_frame_ms = excluded.median_frame_ms,
             frame_ms_runs = excluded.frame_ms_runs, q1_seq = excluded.q1_seq,
             median_seq = excluded.median_seq, q3_seq = excluded.q3_seq,
             frame_ms_seq = excluded.frame_ms_seq"
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &str) -> Vec<&str> {
        list.split(',').map(str::trim).collect()
    }

    /// The upsert replaces every column but the key, and nothing else.
    #[test]
    fn the_upsert_sets_every_column_of_the_row() {
        let mut want: Vec<&str> = names(summary_columns!(""))
            .into_iter()
            .chain(names(anchor_columns!("")))
            .filter(|c| *c != "scene")
            .collect();
        let set = summary_upsert!();
        let set = &set[set.find("SET").expect("SET") + 3..];
        let mut got: Vec<&str> = set
            .split(',')
            .map(|a| {
                let (col, value) = a.split_once('=').expect("col = excluded.col");
                assert_eq!(value.trim(), format!("excluded.{}", col.trim()));
                col.trim()
            })
            .collect();
        want.sort_unstable();
        got.sort_unstable();
        assert_eq!(got, want);
    }

    /// The column lists name the struct's fields in order, so a row read with them decodes
    /// into [`StoredSummary`] and the writers' binds line up with the INSERT.
    #[test]
    fn the_columns_are_the_fields_in_order() {
        assert_eq!(
            names(summary_columns!("s.")),
            [
                "s.scene",
                "s.runs",
                "s.failed_runs",
                "s.median_fps",
                "s.q1_fps",
                "s.q3_fps",
                "s.best_fps",
                "s.best_run_id",
                "s.median_frame_ms"
            ]
        );
        assert_eq!(
            summary_insert!(),
            concat!(
                "INSERT INTO gpu_scene_summary (gpu_id, suite_version, scene, runs, failed_runs, ",
                "median_fps, q1_fps, q3_fps, best_fps, best_run_id, median_frame_ms, ",
                "frame_ms_runs, q1_seq, median_seq, q3_seq, frame_ms_seq)"
            )
        );
    }

    /// Anchored quantiles survive the row's round trip; a value without an anchor does not.
    #[test]
    fn quantiles_round_trip_through_the_row() {
        let q = Quantiles {
            q1: Some((1.0, 3)),
            median: Some((2.0, 5)),
            q3: Some((3.0, 7)),
            frame_ms: Some((9.5, 5)),
        };
        let row = StoredSummary::new(4, (5, 1, 4), q, Some((3.5, "r".to_owned())));
        let back = row.quantiles();
        assert_eq!(
            (back.q1, back.median, back.q3, back.frame_ms),
            (q.q1, q.median, q.q3, q.frame_ms)
        );
        assert_eq!(row.best(), Some((3.5, "r".to_owned())));
        assert_eq!(
            (row.shown.scene, row.shown.runs, row.frame_ms_runs),
            (4, 5, 4)
        );
        let mut half = row;
        half.median_seq = None;
        assert_eq!(half.quantiles().median, None);
        assert_eq!(StoredSummary::empty(2).quantiles().q1, None);
    }
}
