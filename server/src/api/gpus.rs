//! `/api/v1/gpus`: every GPU seen, and one GPU's per-scene results.

use super::extract::{parse_limit, ApiQuery};
use crate::db::api::{self as q, GpuRef, SceneSummary};
use crate::db::derived::{self, GpuResult};
use crate::db::facts::{self, StoredGpuFacts};
use crate::error::{Error, ErrorBody, FieldProblem, Result};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use glperf_shared::audit::Verdict;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

/// Resolves `?suite=`: the given one (404 if unknown) or the newest (None if there are no runs).
pub(super) async fn resolve_suite(state: &AppState, suite: Option<&str>) -> Result<Option<String>> {
    match suite {
        Some(s) if q::suite_exists(&state.db, s).await? => Ok(Some(s.to_owned())),
        Some(s) => Err(Error::NotFound(format!("no runs of suite version {s:?}"))),
        None => Ok(q::newest_suite(&state.db).await?),
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct GpuListParams {
    /// Suite version of the per-scene summaries (default: the newest).
    pub suite: Option<String>,
    /// Page size, 1 to 500 (default 100).
    pub limit: Option<String>,
    /// The `next` value of the previous page.
    pub after: Option<String>,
}

/// A GPU with its per-scene summary for one suite version.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuEntry {
    #[serde(flatten)]
    pub gpu: GpuRef,
    /// Runs of this GPU, all suite versions.
    pub runs: i64,
    pub first_seen: String,
    /// What the GPU is: the `machine.gpu` facts of its newest run that reported any, with that
    /// run's driver; `null` when none did.
    #[serde(default)]
    pub facts: Option<StoredGpuFacts>,
    /// Scenes measured on this GPU in the listed suite version; empty when it has no run of it.
    pub scenes: Vec<SceneSummary>,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuList {
    /// The suite version the summaries are of (`null` when nothing was submitted yet).
    pub suite_version: Option<String>,
    /// Ordered by slug.
    pub gpus: Vec<GpuEntry>,
    /// Cursor for the next page (`after=`), `null` on the last page.
    pub next: Option<String>,
}

pub const DEFAULT_LIMIT: i64 = 100;
pub const MAX_LIMIT: i64 = 500;

/// Every GPU seen, with its per-scene summary for one suite version. Paginated by slug.
#[utoipa::path(
    get, path = "/api/v1/gpus", tag = "gpus", operation_id = "list_gpus",
    params(GpuListParams),
    responses(
        (status = 200, body = GpuList),
        (status = 404, description = "No such suite version", body = ErrorBody),
        (status = 422, description = "Bad limit", body = ErrorBody),
    )
)]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<GpuListParams>,
) -> Result<Json<GpuList>> {
    let limit = parse_limit(params.limit.as_deref(), DEFAULT_LIMIT, MAX_LIMIT)
        .map_err(|p: FieldProblem| Error::Invalid(vec![p]))?;
    let suite = resolve_suite(&state, params.suite.as_deref()).await?;
    let mut rows =
        q::list_gpus(&state.db, params.after.as_deref().unwrap_or(""), limit + 1).await?;
    let more = rows.len() as i64 > limit;
    rows.truncate(limit as usize);
    let next = if more {
        rows.last().map(|g| g.slug.clone())
    } else {
        None
    };

    let mut by_gpu: BTreeMap<i64, Vec<SceneSummary>> = BTreeMap::new();
    let ids: Vec<i64> = rows.iter().map(|g| g.id).collect();
    if let Some(suite) = &suite {
        for row in q::summaries_for_gpus(&state.db, suite, &ids).await? {
            by_gpu.entry(row.gpu_id).or_default().push(row.summary);
        }
    }
    let mut facts = facts::facts_of_gpus(&state.db, &ids).await?;
    let gpus = rows
        .into_iter()
        .map(|g| GpuEntry {
            facts: facts.remove(&g.id).and_then(|f| f.facts),
            scenes: by_gpu.remove(&g.id).unwrap_or_default(),
            gpu: g.as_ref(),
            runs: g.runs,
            first_seen: g.first_seen,
        })
        .collect();
    Ok(Json(GpuList {
        suite_version: suite,
        gpus,
        next,
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct GpuScenesParams {
    /// Only this suite version (default: every suite version this GPU ran).
    pub suite: Option<String>,
    /// Only the runs of this driver version, as parsed from `GL_VERSION` (e.g. `23.1.9`,
    /// `550.54.14`; see `drivers` for the versions seen). Same shape as without it.
    pub driver: Option<String>,
}

/// The error-bar audit of one driver version × scene: of its non-busy runs, how many have a 95%
/// interval of the mean frame time that holds the median of the *other* runs' means, and the
/// verdict. Honest intervals hold for a little under 19 of 20 (the others' median is itself
/// uncertain); `too_narrow` when fewer hold than honest intervals give in 95% of groups of that
/// size, `too_wide` when the median half-width is over 3 × 1.96 × the SD of the runs' means.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct DriverAudit {
    pub scene: i64,
    /// Empty when the runs' `GL_VERSION` names no driver version.
    pub driver_version: String,
    /// Runs audited: the group's ok runs measured on a machine that was not busy.
    pub runs: u32,
    /// Audited runs whose interval holds the median mean of the other audited runs.
    pub holding: u32,
    /// Ok runs measured on a busy machine (their scene's `load.busy`): left out of the audit.
    pub busy_runs: u32,
    /// `holds`, `too_narrow`, `too_wide`, or `too_few` (under 5 audited runs).
    pub verdict: Verdict,
    /// E.g. `error bars hold for 9 of 10 runs`, `error bars hold for 5 of 10 runs: too narrow`.
    pub sentence: String,
}

/// One suite version's per-scene aggregates.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct SuiteScenes {
    pub suite_version: String,
    pub scenes: Vec<SceneSummary>,
    /// Error-bar audits of every driver × scene of this suite with an ok run (`too_few` below 5
    /// non-busy runs).
    #[serde(default)]
    pub ci_audits: Vec<DriverAudit>,
}

#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct GpuScenes {
    pub gpu: GpuRef,
    /// What the GPU is (as in `GET /api/v1/gpus`), whatever `?driver=` or `?suite=` asks for.
    #[serde(default)]
    pub facts: Option<StoredGpuFacts>,
    /// Runs of this GPU (of the driver asked for, with `?driver=`).
    pub runs: i64,
    /// The `?driver=` filter, when given.
    #[serde(default)]
    pub driver: Option<String>,
    /// Every driver version this GPU's runs reported, oldest release first.
    #[serde(default)]
    pub drivers: Vec<String>,
    /// Newest suite version first; runs of different suite versions are never aggregated
    /// together.
    pub suites: Vec<SuiteScenes>,
}

/// The audits of `rows` (one GPU), keyed by suite.
fn audits_by_suite(rows: &[GpuResult]) -> BTreeMap<String, Vec<DriverAudit>> {
    let mut out: BTreeMap<String, Vec<DriverAudit>> = BTreeMap::new();
    for d in derived::per_driver(rows) {
        if let Some(a) = d.ci_audit {
            out.entry(d.suite_version).or_default().push(DriverAudit {
                scene: d.scene,
                driver_version: d.driver_version,
                runs: a.runs,
                holding: a.holding,
                busy_runs: a.busy_runs,
                verdict: a.verdict,
                sentence: a.sentence(),
            });
        }
    }
    out
}

/// The driver versions of `rows`, oldest release first.
pub(crate) fn drivers_of(rows: &[GpuResult]) -> Vec<String> {
    let mut v: Vec<String> = rows
        .iter()
        .map(|r| r.driver_version.clone())
        .filter(|d| !d.is_empty())
        .collect();
    v.sort_by(|a, b| glperf_shared::gpu::cmp_versions(a, b));
    v.dedup();
    v
}

/// Checks `?driver=`: 422 when it is not a version, 404 when this GPU never ran it.
fn check_driver(slug: &str, driver: &str, known: &[String]) -> Result<()> {
    if !glperf_shared::gpu::is_version(driver) {
        return Err(Error::Invalid(vec![FieldProblem {
            field: "driver".to_owned(),
            message: format!(
                "{driver:?} is not a driver version (digits and dots, as parsed from GL_VERSION, e.g. 23.1.9)"
            ),
        }]));
    }
    if !known.iter().any(|k| k == driver) {
        return Err(Error::NotFound(format!(
            "GPU {slug:?} has no runs with driver {driver:?}; its drivers: {}",
            if known.is_empty() {
                "none reported".to_owned()
            } else {
                known.join(", ")
            }
        )));
    }
    Ok(())
}

/// Per-scene results of one GPU, one aggregate per (suite version, scene), overall or of one
/// driver version (`?driver=`), with the error-bar audit of each driver × scene.
#[utoipa::path(
    get, path = "/api/v1/gpus/{slug}/scenes", tag = "gpus", operation_id = "gpu_scenes",
    params(("slug" = String, Path, description = "GPU slug"), GpuScenesParams),
    responses(
        (status = 200, body = GpuScenes),
        (status = 404, description = "No such GPU, suite version, or driver of this GPU", body = ErrorBody),
        (status = 422, description = "`driver` is not a driver version", body = ErrorBody),
    )
)]
pub async fn scenes(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    ApiQuery(params): ApiQuery<GpuScenesParams>,
) -> Result<Json<GpuScenes>> {
    let gpu = q::gpu_by_slug(&state.db, &slug)
        .await?
        .ok_or_else(|| Error::NotFound(format!("no GPU with slug {slug:?}")))?;
    if let Some(s) = &params.suite {
        resolve_suite(&state, Some(s)).await?;
    }
    let mut rows = derived::gpu_results(&state.db, gpu.id).await?;
    let drivers = drivers_of(&rows);
    let (runs, mut suites) = match params.driver.as_deref() {
        None => (
            gpu.runs,
            stored_summaries(&state, gpu.id, params.suite.as_deref()).await?,
        ),
        Some(driver) => {
            check_driver(&slug, driver, &drivers)?;
            rows.retain(|r| r.driver_version == driver);
            let mut seqs: Vec<i64> = rows.iter().map(|r| r.run_seq).collect();
            seqs.dedup();
            let refs: Vec<&GpuResult> = rows
                .iter()
                .filter(|r| params.suite.as_deref().is_none_or(|s| s == r.suite_version))
                .collect();
            let suites = derived::summaries(&refs)
                .into_iter()
                .map(|(suite_version, scenes)| SuiteScenes {
                    suite_version,
                    scenes,
                    ci_audits: Vec::new(),
                })
                .collect();
            (seqs.len() as i64, suites)
        }
    };
    let mut audits = audits_by_suite(&rows);
    for s in &mut suites {
        s.ci_audits = audits.remove(&s.suite_version).unwrap_or_default();
    }
    let facts = facts::facts_of_gpu(&state.db, gpu.id)
        .await?
        .and_then(|f| f.facts);
    Ok(Json(GpuScenes {
        gpu: gpu.as_ref(),
        facts,
        runs,
        driver: params.driver,
        drivers,
        suites,
    }))
}

/// Ingest's summaries of one GPU, per suite, newest suite first.
async fn stored_summaries(
    state: &AppState,
    gpu_id: i64,
    suite: Option<&str>,
) -> Result<Vec<SuiteScenes>> {
    let mut suites: Vec<SuiteScenes> = Vec::new();
    for row in q::summaries_of_gpu(&state.db, gpu_id, suite).await? {
        match suites.last_mut() {
            Some(last) if last.suite_version == row.suite_version => last.scenes.push(row.summary),
            _ => suites.push(SuiteScenes {
                suite_version: row.suite_version,
                scenes: vec![row.summary],
                ci_audits: Vec::new(),
            }),
        }
    }
    Ok(suites)
}
