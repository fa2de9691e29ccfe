//! SQLite's group commit, set-based: a batch of runs is stored with a fixed handful of
//! statements, whatever its size, instead of several statements (and a savepoint) per run.
//!
//! The writer is SQLite's one writer, and each statement costs a round trip through sqlx's
//! channel to the connection's thread, so statements per batch, not per run, is what lets a
//! batch grow with the load. Per batch:
//! 1. one `SELECT` of the batch's ids already stored (idempotent retries, conflicts), and the
//!    batch checked against itself (the same id twice: the second is a retry or a conflict);
//! 2. one upsert of the batch's GPUs, one multi-row insert of its runs, one upsert of its
//!    suites, one insert of all its scene results;
//! 3. one `SELECT` of the summary rows the batch touches and one multi-row upsert of them
//!    ([`update_batch_summaries`]).
//!
//! What the writer needs of a run (its canonical JSON and hash, its GPU identity and comparison
//! set) is computed beforehand by the submitting request ([`Prepared`]), in parallel with the
//! others, not in the single writer.
//!
//! When any statement of the set-based path fails, the caller rolls the batch back and stores it
//! again run by run, each in its own savepoint, so one bad run is answered with its own error and
//! the others still land.

use super::{comparison_set, load_group, Added, Error, GroupKey, GroupValues, Inserted, Job};
use super::{Quantiles, StoredSummary, SummaryCache};
use crate::db::{gpu_identity, GpuIdentity};
use chrono::SecondsFormat;
use glperf_shared::{Run, SceneStatus};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};

type Tx<'t> = sqlx::Transaction<'t, sqlx::Sqlite>;

/// Rows per multi-row statement at most: far below SQLite's 32,766 bound parameters (16 columns
/// at most here) whatever the scenes of a run.
const ROWS_PER_STATEMENT: usize = 1000;

/// A submitted run and what storing it needs, computed by the submitting task.
pub(super) struct Prepared {
    pub run: Run,
    pub id: String,
    /// Canonical JSON of the run, as stored.
    pub body: String,
    /// SHA-256 (hex) of `body`.
    pub sha: String,
    pub gpu: GpuIdentity,
    /// The comparison set (see [`comparison_set`]).
    pub suite: String,
    pub started_at: String,
    /// The label of the token that submitted it (`runs.submitted_by`).
    pub submitted_by: Option<String>,
}

impl Prepared {
    pub fn new(run: Run) -> Prepared {
        let body = run.canonical_json();
        let sha = hex(&Sha256::digest(body.as_bytes()));
        Prepared {
            id: run.id.to_string(),
            gpu: gpu_identity(&run.machine),
            suite: comparison_set(&run).into_owned(),
            started_at: run.started_at.to_rfc3339_opts(SecondsFormat::AutoSi, true),
            body,
            sha,
            run,
            submitted_by: None,
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(char::from(DIGITS[usize::from(b >> 4)]));
        s.push(char::from(DIGITS[usize::from(b & 0xf)]));
    }
    s
}

fn json<T: serde::Serialize>(value: &T) -> Result<String, Error> {
    Ok(serde_json::to_string(value).map_err(anyhow::Error::from)?)
}

/// Stores the runs of `batch` (inside the open transaction) with the summaries they change, and
/// returns each run's outcome in batch order. An `Err` leaves the transaction (and `cache`) in
/// an unknown state: the caller rolls back and clears the cache.
pub(super) async fn insert_set(
    tx: &mut Tx<'_>,
    cache: &mut SummaryCache,
    batch: &[Job],
    now: &str,
) -> Result<Vec<Result<Inserted, Error>>, Error> {
    // 1. Which runs are new.
    let ids: Vec<&str> = batch.iter().map(|j| j.prep.id.as_str()).collect();
    let stored: HashMap<String, String> = sqlx::query_as::<_, (String, String)>(
        "SELECT id, body_sha256 FROM runs WHERE id IN (SELECT value FROM json_each($1))",
    )
    .bind(json(&ids)?)
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .collect();
    let (outcomes, fresh) = classify(batch, &stored);
    if fresh.is_empty() {
        return Ok(outcomes);
    }

    // 2. GPUs, runs, suites, scene results.
    let gpu_ids = upsert_gpus(tx, &fresh, now).await?;
    let stored_runs = insert_runs(tx, &fresh, &gpu_ids, now).await?;
    upsert_suites(tx, &stored_runs, now).await?;
    let (scenes, touched) = scene_rows(&stored_runs);
    for chunk in scenes.chunks(ROWS_PER_STATEMENT) {
        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(scene_results_insert!());
        q.push_values(chunk, |mut b, (p, gpu_id, seq, scene)| {
            push_scene_row!(b, *seq, *gpu_id, p.suite.as_str(), scene);
        });
        q.build().persistent(false).execute(&mut **tx).await?;
    }

    // 3. The summaries.
    update_batch_summaries(tx, cache, touched).await?;
    Ok(outcomes)
}

/// Upserts the batch's GPUs (one row per slug, its run count raised by the batch's runs of
/// it); their ids by slug.
async fn upsert_gpus(
    tx: &mut Tx<'_>,
    fresh: &[&Prepared],
    now: &str,
) -> Result<HashMap<String, i64>, Error> {
    let gpus = gpu_counts(fresh);
    let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
        "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs) ",
    );
    q.push_values(&gpus, |mut b, (gpu, runs)| {
        b.push_bind(gpu.slug.as_str())
            .push_bind(gpu.name.as_str())
            .push_bind(gpu.vendor.as_str())
            .push_bind(gpu.software)
            .push_bind(now)
            .push_bind(*runs);
    });
    q.push(" ON CONFLICT (slug) DO UPDATE SET runs = gpus.runs + excluded.runs RETURNING slug, id");
    let gpu_ids: HashMap<String, i64> = q
        .build_query_as::<(String, i64)>()
        .persistent(false)
        .fetch_all(&mut **tx)
        .await?
        .into_iter()
        .collect();
    Ok(gpu_ids)
}

/// Inserts the runs in batch order (so their seqs follow it); each with its GPU id and seq.
async fn insert_runs<'a>(
    tx: &mut Tx<'_>,
    fresh: &[&'a Prepared],
    gpu_ids: &HashMap<String, i64>,
    now: &str,
) -> Result<Vec<StoredBatchRun<'a>>, Error> {
    let gpu_id = |p: &Prepared| {
        gpu_ids
            .get(&p.gpu.slug)
            .copied()
            .ok_or_else(|| Error::Anyhow(anyhow::anyhow!("no id for GPU {}", p.gpu.slug)))
    };

    let mut rows = Vec::with_capacity(fresh.len());
    for p in fresh {
        rows.push((*p, gpu_id(p)?));
    }
    let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
        "INSERT INTO runs (id, gpu_id, suite_version, agent_version, started_at, received_at,
                           gl_vendor, gl_renderer, gl_version, driver_version, check_passed,
                           body_sha256, body, submitted_by) ",
    );
    q.push_values(&rows, |mut b, (p, gpu_id)| {
        b.push_bind(p.id.as_str())
            .push_bind(*gpu_id)
            .push_bind(p.suite.as_str())
            .push_bind(p.run.agent_version.as_str())
            .push_bind(p.started_at.as_str())
            .push_bind(now)
            .push_bind(p.run.machine.gl_vendor.as_str())
            .push_bind(p.run.machine.gl_renderer.as_str())
            .push_bind(p.run.machine.gl_version.as_str())
            .push_bind(p.gpu.driver_version.as_deref())
            .push_bind(p.run.check.as_ref().map(|c| c.passed))
            .push_bind(p.sha.as_str())
            .push_bind(p.body.as_str())
            .push_bind(p.submitted_by.as_deref());
    });
    q.push(" RETURNING id, seq");
    let seqs: HashMap<String, i64> = q
        .build_query_as::<(String, i64)>()
        .persistent(false)
        .fetch_all(&mut **tx)
        .await?
        .into_iter()
        .collect();
    with_seqs(rows, &seqs)
}

/// Counts the runs in their suites' rows: run count raised, last seen now, first run the
/// batch's first if new.
async fn upsert_suites(
    tx: &mut Tx<'_>,
    stored_runs: &[StoredBatchRun<'_>],
    now: &str,
) -> Result<(), Error> {
    let suites = suite_counts(stored_runs);
    let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
        "INSERT INTO suites (suite_version, first_seen, last_seen, runs, first_run_seq) ",
    );
    q.push_values(&suites, |mut b, (suite, runs, first)| {
        b.push_bind(*suite)
            .push_bind(now)
            .push_bind(now)
            .push_bind(*runs)
            .push_bind(*first);
    });
    q.push(
        " ON CONFLICT (suite_version) DO UPDATE
          SET last_seen = excluded.last_seen, runs = suites.runs + excluded.runs",
    );
    q.build().persistent(false).execute(&mut **tx).await?;

    Ok(())
}

/// A group's new values and its summary row, to be written.
pub(super) type Written = (GroupKey, GroupValues, StoredSummary);

/// A stored summary row with its key.
#[derive(sqlx::FromRow)]
struct KeyedRow {
    gpu_id: i64,
    suite_version: String,
    /// Its scene is the key's third part.
    #[sqlx(flatten)]
    row: StoredSummary,
}

/// Updates the summary row of every group in `touched` with the results the batch added, in
/// two statements: one read of the groups' rows, one multi-row upsert. A group's values come
/// from `cache` when the row is still the one the cache wrote, else from the group's rows in
/// `scene_results` (which already hold the batch's results: one read per such group).
pub(super) async fn update_batch_summaries(
    tx: &mut Tx<'_>,
    cache: &mut SummaryCache,
    touched: BTreeMap<GroupKey, Vec<Added>>,
) -> Result<(), Error> {
    if touched.is_empty() {
        return Ok(());
    }
    let keys: Vec<&GroupKey> = touched.keys().collect();
    let mut stored: HashMap<GroupKey, StoredSummary> = sqlx::query_as::<_, KeyedRow>(concat!(
        "SELECT s.gpu_id, s.suite_version, ",
        crate::summary_columns!("s."),
        ", ",
        crate::anchor_columns!("s."),
        " FROM json_each($1) AS j CROSS JOIN gpu_scene_summary AS s
             WHERE s.gpu_id = json_extract(j.value, '$[0]')
               AND s.suite_version = json_extract(j.value, '$[1]')
               AND s.scene = json_extract(j.value, '$[2]')"
    ))
    .bind(json(&keys)?)
    .fetch_all(&mut **tx)
    .await?
    .into_iter()
    .map(|k| ((k.gpu_id, k.suite_version, k.row.shown.scene), k.row))
    .collect();

    let mut written: Vec<Written> = Vec::with_capacity(touched.len());
    for (key, added) in touched {
        let row = stored.remove(&key);
        let values = match cache.take_valid(&key, row.as_ref()) {
            Some(mut g) => {
                for a in &added {
                    g.add(a);
                }
                g
            }
            None => {
                cache.reads += 1;
                load_group(tx, &key).await?
            }
        };
        written.push(summarise(key, values));
    }

    for chunk in written.chunks(ROWS_PER_STATEMENT) {
        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(concat!(crate::summary_insert!(), " "));
        q.push_values(chunk, |mut b, (key, _, row)| {
            let s = &row.shown;
            b.push_bind(key.0)
                .push_bind(key.1.as_str())
                .push_bind(s.scene)
                .push_bind(s.runs)
                .push_bind(s.failed_runs)
                .push_bind(s.median_fps)
                .push_bind(s.q1_fps)
                .push_bind(s.q3_fps)
                .push_bind(s.best_fps)
                .push_bind(s.best_run_id.as_deref())
                .push_bind(s.median_frame_ms)
                .push_bind(row.frame_ms_runs)
                .push_bind(row.q1_seq)
                .push_bind(row.median_seq)
                .push_bind(row.q3_seq)
                .push_bind(row.frame_ms_seq);
        });
        q.push(crate::summary_upsert!());
        q.build().persistent(false).execute(&mut **tx).await?;
    }

    remember(cache, written);
    Ok(())
}

/// One run of the batch as stored: its preparation, GPU id and seq.
pub(super) type StoredBatchRun<'a> = (&'a Prepared, i64, i64);

/// Splits a batch into outcomes (in batch order) and the runs to store: a run whose id is
/// `stored` (id → body hash) or earlier in the batch is a retry when its body is the same and a
/// conflict when not; the others are new ([`Inserted::Created`]).
pub(super) fn classify<'a>(
    batch: &'a [Job],
    stored: &HashMap<String, String>,
) -> (Vec<Result<Inserted, Error>>, Vec<&'a Prepared>) {
    let mut outcomes = Vec::with_capacity(batch.len());
    let mut fresh: Vec<&Prepared> = Vec::with_capacity(batch.len());
    let mut in_batch: HashMap<&str, &str> = HashMap::new();
    for job in batch {
        let p = &job.prep;
        let known = stored
            .get(&p.id)
            .map(String::as_str)
            .or_else(|| in_batch.get(p.id.as_str()).copied());
        outcomes.push(match known {
            Some(sha) if sha == p.sha => Ok(Inserted::Unchanged),
            Some(_) => Err(Error::Conflict(format!(
                "run {} is already stored with a different body",
                p.id
            ))),
            None => {
                in_batch.insert(&p.id, &p.sha);
                fresh.push(p);
                Ok(Inserted::Created)
            }
        });
    }
    (outcomes, fresh)
}

/// The batch's GPUs, one per slug in order of first appearance, each with its number of runs.
pub(super) fn gpu_counts<'a>(fresh: &[&'a Prepared]) -> Vec<(&'a GpuIdentity, i64)> {
    let mut gpus: Vec<(&GpuIdentity, i64)> = Vec::new();
    let mut gpu_at: HashMap<&str, usize> = HashMap::new();
    for p in fresh {
        match gpu_at.get(p.gpu.slug.as_str()) {
            Some(&i) => gpus[i].1 += 1,
            None => {
                gpu_at.insert(&p.gpu.slug, gpus.len());
                gpus.push((&p.gpu, 1));
            }
        }
    }
    gpus
}

/// The batch's suites: (suite, runs, first seq of the batch in it), in order of appearance.
pub(super) fn suite_counts<'a>(stored_runs: &[StoredBatchRun<'a>]) -> Vec<(&'a str, i64, i64)> {
    let mut suites: Vec<(&str, i64, i64)> = Vec::new();
    let mut suite_at: HashMap<&str, usize> = HashMap::new();
    for (p, _, seq) in stored_runs {
        match suite_at.get(p.suite.as_str()) {
            Some(&i) => {
                suites[i].1 += 1;
                suites[i].2 = suites[i].2.min(*seq);
            }
            None => {
                suite_at.insert(&p.suite, suites.len());
                suites.push((&p.suite, 1, *seq));
            }
        }
    }
    suites
}

/// Each run with its GPU id and the seq the database gave it (`seqs`: run id → seq).
pub(super) fn with_seqs<'a>(
    rows: Vec<(&'a Prepared, i64)>,
    seqs: &HashMap<String, i64>,
) -> Result<Vec<StoredBatchRun<'a>>, Error> {
    rows.into_iter()
        .map(|(p, gpu_id)| {
            let seq = seqs
                .get(&p.id)
                .copied()
                .ok_or_else(|| Error::Anyhow(anyhow::anyhow!("no seq for run {}", p.id)))?;
            Ok((p, gpu_id, seq))
        })
        .collect()
}

/// A scene result to insert: its run, GPU id, seq and the result.
pub(super) type SceneRow<'a> = (&'a Prepared, i64, i64, &'a glperf_shared::SceneResult);

/// Every scene result of the stored runs, and the summary groups they add to.
pub(super) fn scene_rows<'a>(
    stored_runs: &[StoredBatchRun<'a>],
) -> (Vec<SceneRow<'a>>, BTreeMap<GroupKey, Vec<Added>>) {
    let mut scenes = Vec::new();
    let mut touched: BTreeMap<GroupKey, Vec<Added>> = BTreeMap::new();
    for (p, gpu_id, seq) in stored_runs {
        for scene in &p.run.scenes {
            scenes.push((*p, *gpu_id, *seq, scene));
            touched
                .entry((*gpu_id, p.suite.clone(), i64::from(scene.scene)))
                .or_default()
                .push(Added {
                    seq: *seq,
                    run_id: p.id.clone(),
                    ok: scene.status == SceneStatus::Ok,
                    fps: scene.fps,
                    median_ms: scene.frame_ms.as_ref().map(|f| f.median),
                });
        }
    }
    (scenes, touched)
}

/// A group's summary row from its values (the batch's results already in them).
pub(super) fn summarise(key: GroupKey, values: GroupValues) -> Written {
    use crate::db::summary_cache::quantile;
    let q = Quantiles {
        q1: quantile(&values.fps, 0.25),
        median: quantile(&values.fps, 0.5),
        q3: quantile(&values.fps, 0.75),
        frame_ms: quantile(&values.frame_ms, 0.5),
    };
    let counts = (
        values.fps.len() as i64,
        values.failed,
        values.frame_ms.len() as i64,
    );
    let best = values
        .fps
        .last()
        .map(|top| top.0)
        .zip(values.best_run_id.clone());
    let row = StoredSummary::new(key.2, counts, q, best);
    (key, values, row)
}

/// Puts the written groups in the cache, each with the row it wrote (what validates it later).
pub(super) fn remember(cache: &mut SummaryCache, written: Vec<Written>) {
    for (key, mut values, row) in written {
        values.written = Some(row);
        cache.put(key, values);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    // The batch's behaviour on both engines is tested in server/tests/group_commit.rs.

    #[test]
    fn hex_is_lower_case_sha256_hex() {
        let run = glperf_shared::fixture::realistic_runs(1, 7).remove(0);
        let p = Prepared::new(run.clone());
        assert_eq!(p.sha, run.body_sha256());
        assert_eq!(p.body, run.canonical_json());
    }
}
