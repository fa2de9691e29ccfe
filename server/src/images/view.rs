//! Per scene: the distinct frames its runs drew, each against a reference frame, and which
//! GPUs × drivers drew which. The scene page and `GET /api/v1/scenes/{n}/images` show this.
//!
//! The reference is, per render size, the frame most runs drew (ties: the smaller sha256, so
//! the choice is stable), or the most common frame of a chosen GPU (and driver). Frames are only
//! ever compared with a reference of the same scene, suite version (so the same frame index:
//! the agent's `IMAGE_FRAME` is part of the suite) and size. Comparisons are computed on first
//! need and stored: a request spends at most [`COMPARE_BUDGET`] on them itself and leaves the
//! rest to one background task (so a first visit after many uploads stays quick, and the next
//! visits find them done).
//!
//! A scene of a large site has thousands of distinct frames (every GPU × driver that draws a
//! pixel differently adds one), so an answer lists one window of them: the reference first, then
//! the visibly different ones, then the others by runs; [`SizeGroup::distinct_images`] says how
//! many there are in all. Each frame lists at most [`MAX_DRIVERS_LISTED`] GPU × driver pairs.

use super::diff::{compare, Comparison, DIFF_LEVEL, VISIBLE_PSNR_DB};
use super::store::{self, FrameCount, Usage};
use crate::db::Store;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::{LazyLock, Mutex};
use std::time::{Duration, Instant};
use utoipa::ToSchema;

/// Time one request spends comparing frames itself (its queries not counted) (each comparison decodes a frame: about
/// 10 ms at 700×700); the frames left are compared in the background.
pub const COMPARE_BUDGET: Duration = Duration::from_millis(30);

/// Distinct frames per size group in one answer, unless asked otherwise.
pub const DEFAULT_FRAMES: usize = 20;

/// Most distinct frames per size group one answer lists.
pub const MAX_FRAMES: usize = 500;

/// Most GPU × driver pairs listed per frame ([`ImageEntry::driver_pairs`] counts them all).
pub const MAX_DRIVERS_LISTED: usize = 50;

/// Which distinct frames of each size group an answer lists: `limit` of them from `offset`, in
/// the order reference, visibly different, others by runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub offset: usize,
    pub limit: usize,
}

impl Default for Window {
    fn default() -> Self {
        Window {
            offset: 0,
            limit: DEFAULT_FRAMES,
        }
    }
}

/// Which frame the others are compared with.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReferenceChoice {
    /// A GPU's slug: its most common frame is the reference. `None`: the most common frame.
    pub gpu: Option<String>,
    /// With `gpu`: only that driver version's runs.
    pub driver: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SceneImages {
    pub scene: u8,
    /// `null` when nothing was submitted yet.
    pub suite_version: Option<String>,
    /// A frame is visibly different when its PSNR against the reference is below this (dB).
    pub psnr_threshold_db: f64,
    /// A pixel counts in `diff_pixels` when a channel differs by more than this (of 255).
    pub diff_level: u8,
    /// One group per render size, most runs first.
    pub sizes: Vec<SizeGroup>,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SizeGroup {
    pub width: i64,
    pub height: i64,
    /// Runs with a frame at this size.
    pub runs: i64,
    pub reference: Reference,
    /// Distinct frames at this size, in all.
    pub distinct_images: usize,
    /// Of them, not compared with the reference yet (being compared in the background, or a
    /// PNG not uploaded).
    pub uncompared: usize,
    /// Where `images` starts in the whole list.
    pub offset: usize,
    /// Distinct frames from `offset` (at most the `limit` asked for): the reference first, then
    /// the visibly different ones, then the others by runs.
    pub images: Vec<ImageEntry>,
    /// Every GPU × driver pair whose frame is visibly different from the reference.
    pub visibly_different: Vec<DriverImage>,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Reference {
    pub sha256: String,
    /// `most_common`, or `gpu` when a reference GPU was asked for and has a frame here.
    pub chosen_by: String,
    pub gpu: Option<String>,
    pub driver: Option<String>,
    /// Runs that drew it.
    pub runs: i64,
    /// Whether its PNG is stored (else nothing can be compared with it).
    pub stored: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ImageEntry {
    pub sha256: String,
    pub runs: i64,
    pub stored: bool,
    /// The reference itself (or the same pixels).
    pub identical: bool,
    /// Against the reference; `null` when identical or not compared (yet, or a PNG missing).
    pub comparison: Option<Comparison>,
    pub visibly_different: bool,
    /// GPU × driver pairs that drew it, in all.
    pub driver_pairs: usize,
    /// The pairs that drew it, most runs first, at most [`MAX_DRIVERS_LISTED`].
    pub drivers: Vec<DriverRuns>,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct DriverRuns {
    pub gpu: String,
    pub name: String,
    /// `null` when none could be parsed from GL_VERSION.
    pub driver: Option<String>,
    pub runs: i64,
}

#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct DriverImage {
    pub gpu: String,
    pub name: String,
    pub driver: Option<String>,
    pub sha256: String,
    pub psnr_db: Option<f64>,
    pub max_diff: u8,
    pub diff_pixels: u64,
}

fn driver_of(u: &Usage) -> Option<String> {
    (!u.driver_version.is_empty()).then(|| u.driver_version.clone())
}

/// The reference among `(sha, runs)` pairs of one size: the most runs, ties to the smaller sha.
fn most_common<'a>(rows: impl Iterator<Item = (&'a str, i64)>) -> Option<(String, i64)> {
    let mut runs: BTreeMap<&str, i64> = BTreeMap::new();
    for (sha, n) in rows {
        *runs.entry(sha).or_default() += n;
    }
    // BTreeMap iterates by sha, and max_by_key keeps the last maximum: reverse for the first.
    runs.into_iter()
        .rev()
        .max_by_key(|(_, n)| *n)
        .map(|(s, n)| (s.to_owned(), n))
}

/// Scene `scene` of `suite` (`None`: nothing submitted), its frames against the reference,
/// `window` of them per size.
///
/// The distinct frames are counted in the database; GPU × driver rows are read only for the
/// frames listed and the visibly different ones, so the cost follows the answer, not the site.
pub async fn scene_images(
    db: &Store,
    suite: Option<&str>,
    scene: u8,
    choice: &ReferenceChoice,
    window: Window,
) -> sqlx::Result<SceneImages> {
    let mut out = SceneImages {
        scene,
        suite_version: suite.map(str::to_owned),
        psnr_threshold_db: VISIBLE_PSNR_DB,
        diff_level: DIFF_LEVEL,
        sizes: Vec::new(),
    };
    let Some(suite) = suite else { return Ok(out) };
    let frames = store::scene_frames(db, suite, scene).await?;
    let chosen = match &choice.gpu {
        Some(slug) => {
            store::scene_usage_by(db, suite, scene, slug, choice.driver.as_deref()).await?
        }
        None => Vec::new(),
    };
    let mut by_size: BTreeMap<(i64, i64), Vec<&FrameCount>> = BTreeMap::new();
    for f in &frames {
        by_size.entry((f.width, f.height)).or_default().push(f);
    }
    let mut budget = COMPARE_BUDGET;
    for ((width, height), rows) in by_size {
        let of_gpu = chosen
            .iter()
            .filter(|u| (u.width, u.height) == (width, height))
            .map(|u| (u.sha256.as_str(), u.runs));
        let reference = match most_common(of_gpu) {
            Some((sha, _)) => (sha, "gpu"),
            None => {
                let all = rows.iter().map(|f| (f.sha256.as_str(), f.runs));
                (most_common(all).unwrap_or_default().0, "most_common")
            }
        };
        let mut group = size_group(db, (width, height), &rows, reference, &mut budget).await?;
        if group.reference.chosen_by == "gpu" {
            group.reference.gpu.clone_from(&choice.gpu);
            group.reference.driver.clone_from(&choice.driver);
        }
        list_drivers(db, suite, scene, &mut group, window).await?;
        out.sizes.push(group);
    }
    out.sizes.sort_by_key(|g| std::cmp::Reverse(g.runs));
    Ok(out)
}

/// One size's distinct frames against `reference`, all of them, without their drivers yet.
async fn size_group(
    db: &Store,
    (width, height): (i64, i64),
    rows: &[&FrameCount],
    (ref_sha, chosen_by): (String, &str),
    budget: &mut Duration,
) -> sqlx::Result<SizeGroup> {
    let mut images: Vec<ImageEntry> = rows
        .iter()
        .map(|f| ImageEntry {
            sha256: f.sha256.clone(),
            runs: f.runs,
            stored: f.stored,
            identical: f.sha256 == ref_sha,
            comparison: None,
            visibly_different: false,
            driver_pairs: usize::try_from(f.pairs).unwrap_or(0),
            drivers: Vec::new(),
        })
        .collect();
    let ref_entry = images.iter().find(|e| e.identical);
    let ref_runs = ref_entry.map_or(0, |e| e.runs);
    let ref_stored = ref_entry.is_some_and(|e| e.stored);
    images.sort_by(|a, b| b.runs.cmp(&a.runs).then(a.sha256.cmp(&b.sha256)));

    let mut uncompared = 0;
    if ref_stored {
        uncompared = compare_with_reference(db, rows, &ref_sha, &mut images, budget).await?;
    }
    uncompared += images.iter().filter(|e| !e.identical && !e.stored).count();
    images.sort_by(|a, b| {
        b.identical
            .cmp(&a.identical)
            .then(b.visibly_different.cmp(&a.visibly_different))
            .then(b.runs.cmp(&a.runs))
            .then(a.sha256.cmp(&b.sha256))
    });
    Ok(SizeGroup {
        width,
        height,
        runs: rows.iter().map(|f| f.runs).sum(),
        reference: Reference {
            sha256: ref_sha,
            chosen_by: chosen_by.to_owned(),
            gpu: None,
            driver: None,
            runs: ref_runs,
            stored: ref_stored,
        },
        distinct_images: images.len(),
        uncompared,
        offset: 0,
        images,
        visibly_different: Vec::new(),
    })
}

/// Compares each stored frame of `images` with the reference `ref_sha`: with the comparison
/// stored beside the frame where there is one, else computed here while `budget` lasts; the
/// rest go to the background comparer. Returns how many are left uncompared.
async fn compare_with_reference(
    db: &Store,
    rows: &[&FrameCount],
    ref_sha: &str,
    images: &mut [ImageEntry],
    budget: &mut Duration,
) -> sqlx::Result<usize> {
    // The frames came with their comparisons against the most common frame; another reference
    // (a chosen GPU's) has its own.
    let known: HashMap<String, Comparison> = if rows.iter().all(|f| f.reference == ref_sha) {
        rows.iter()
            .filter_map(|f| Some((f.sha256.clone(), f.comparison()?)))
            .collect()
    } else {
        store::comparisons_with(db, ref_sha).await?
    };
    let mut reference_pixels = None;
    let mut left = Vec::new();
    for e in images.iter_mut().filter(|e| !e.identical && e.stored) {
        if let Some(c) = known.get(&e.sha256) {
            e.comparison = Some(*c);
        } else if !budget.is_zero() {
            let started = Instant::now();
            e.comparison = compute(db, &e.sha256, ref_sha, &mut reference_pixels).await?;
            *budget = budget.saturating_sub(started.elapsed());
        }
        if e.comparison.is_none() {
            left.push(e.sha256.clone());
        }
        e.visibly_different = e.comparison.is_some_and(|c| c.visibly_different());
    }
    let uncompared = left.len();
    compare_in_background(db, ref_sha, left);
    Ok(uncompared)
}

/// Cuts `group` to `window` and reads the GPU × driver pairs of the frames it lists and of the
/// visibly different ones (all of which [`SizeGroup::visibly_different`] names).
async fn list_drivers(
    db: &Store,
    suite: &str,
    scene: u8,
    group: &mut SizeGroup,
    window: Window,
) -> sqlx::Result<()> {
    let flagged: Vec<(String, Comparison)> = group
        .images
        .iter()
        .filter(|e| e.visibly_different)
        .map(|e| {
            (
                e.sha256.clone(),
                e.comparison.unwrap_or(Comparison::IDENTICAL),
            )
        })
        .collect();
    let all = std::mem::take(&mut group.images);
    group.images = all
        .into_iter()
        .skip(window.offset)
        .take(window.limit)
        .collect();
    group.offset = window.offset;
    let mut wanted: Vec<&str> = group.images.iter().map(|e| e.sha256.as_str()).collect();
    wanted.extend(flagged.iter().map(|(s, _)| s.as_str()));
    wanted.sort_unstable();
    wanted.dedup();
    let rows =
        store::scene_usage_of(db, suite, scene, (group.width, group.height), &wanted).await?;
    for e in &mut group.images {
        let mut drivers: Vec<DriverRuns> = rows
            .iter()
            .filter(|u| u.sha256 == e.sha256)
            .map(|u| DriverRuns {
                gpu: u.slug.clone(),
                name: u.name.clone(),
                driver: driver_of(u),
                runs: u.runs,
            })
            .collect();
        drivers.sort_by_key(|d| std::cmp::Reverse(d.runs));
        drivers.truncate(MAX_DRIVERS_LISTED);
        e.drivers = drivers;
    }
    for (sha, c) in &flagged {
        for u in rows.iter().filter(|u| &u.sha256 == sha) {
            group.visibly_different.push(DriverImage {
                gpu: u.slug.clone(),
                name: u.name.clone(),
                driver: driver_of(u),
                sha256: sha.clone(),
                psnr_db: c.psnr_db,
                max_diff: c.max_diff,
                diff_pixels: c.diff_pixels,
            });
        }
    }
    group
        .visibly_different
        .sort_by(|a, b| a.name.cmp(&b.name).then(a.driver.cmp(&b.driver)));
    Ok(())
}

/// (frame, reference) pairs queued for or being compared in the background.
static PENDING: LazyLock<Mutex<HashSet<(String, String)>>> = LazyLock::new(Mutex::default);

/// One background comparison at a time: they fill in, they do not take the machine.
static BACKGROUND: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(1);

/// Compares `shas` with `reference` in a background task and stores the results, skipping pairs
/// already queued. A failure is logged and the pair is tried again on a later visit.
fn compare_in_background(db: &Store, reference: &str, shas: Vec<String>) {
    let queued: Vec<String> = {
        let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
        shas.into_iter()
            .filter(|s| pending.insert((s.clone(), reference.to_owned())))
            .collect()
    };
    if queued.is_empty() {
        return;
    }
    let queued = Queued {
        reference: reference.to_owned(),
        shas: queued,
    };
    let db = db.clone();
    // On the lane: nobody waits for these comparisons, and their pixel work (on the lane's
    // blocking threads) then runs at its priority too.
    crate::lane::spawn(async move {
        let _one_at_a_time = BACKGROUND.acquire().await;
        let mut pixels = None;
        for sha in &queued.shas {
            if let Err(e) = compute(&db, sha, &queued.reference, &mut pixels).await {
                tracing::warn!(error = %e, sha, reference = queued.reference, "a background frame comparison failed");
            }
        }
    });
}

/// Frames queued against one reference; dropped (done, failed or cancelled with its runtime),
/// they leave [`PENDING`], so a later visit can queue whatever is still missing.
struct Queued {
    reference: String,
    shas: Vec<String>,
}

impl Drop for Queued {
    fn drop(&mut self) {
        let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
        for sha in self.shas.drain(..) {
            pending.remove(&(sha, self.reference.clone()));
        }
    }
}

/// Compares stored frame `sha` with the stored reference (decoded once per request, kept in
/// `reference`), stores the result and returns it; `None` when a PNG cannot be read.
async fn compute(
    db: &Store,
    sha: &str,
    reference_sha: &str,
    reference: &mut Option<std::sync::Arc<image::RgbaImage>>,
) -> sqlx::Result<Option<Comparison>> {
    if reference.is_none() {
        let Some(png) = store::png(db, reference_sha).await? else {
            return Ok(None);
        };
        *reference = decode_blocking(png).await.map(std::sync::Arc::new);
    }
    let (Some(reference_pixels), Some(png)) = (reference.clone(), store::png(db, sha).await?)
    else {
        return Ok(None);
    };
    let Some(pixels) = decode_blocking(png).await else {
        return Ok(None);
    };
    let result = super::work::blocking(move || compare(&pixels, &reference_pixels))
        .await
        .ok()
        .flatten();
    if let Some(c) = &result {
        store::save_comparison(db, sha, reference_sha, c);
    }
    Ok(result)
}

/// Decodes a stored PNG off the async threads; `None` (logged) if it cannot be read, which a
/// verified upload never is.
pub async fn decode_blocking(png: Vec<u8>) -> Option<image::RgbaImage> {
    match super::work::blocking(move || super::png::decode(&png)).await {
        Ok(Ok(img)) => Some(img),
        Ok(Err(e)) => {
            tracing::error!(error = %e, "a stored frame does not decode");
            None
        }
        Err(e) => {
            tracing::error!(error = %e, "decoding a frame failed");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_is_the_most_common_frame_ties_to_the_smaller_hash() {
        let rows = [("b", 2), ("a", 1), ("c", 2), ("a", 1)];
        assert_eq!(most_common(rows.into_iter()), Some(("a".to_owned(), 2)));
        let rows = [("b", 3), ("a", 1), ("c", 2)];
        assert_eq!(most_common(rows.into_iter()), Some(("b".to_owned(), 3)));
        assert_eq!(most_common(std::iter::empty()), None);
    }
}
