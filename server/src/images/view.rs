//! Per scene: the distinct frames its runs drew, each against a reference frame, and which
//! GPUs × drivers drew which. The scene page and `GET /api/v1/scenes/{n}/images` show this.
//!
//! The reference is, per render size, the frame most runs drew (ties: the smaller sha256, so
//! the choice is stable), or the most common frame of a chosen GPU (and driver). Frames are only
//! ever compared with a reference of the same scene, suite version (so the same frame index:
//! the agent's `IMAGE_FRAME` is part of the suite) and size. Comparisons are computed on first
//! need and stored; at most [`MAX_NEW_COMPARISONS`] per request, so a first visit after many
//! uploads stays quick, and the rest are filled in by the next visits.

use super::diff::{compare, Comparison, DIFF_LEVEL, VISIBLE_PSNR_DB};
use super::store::{self, Usage};
use crate::db::Store;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// Comparisons computed in one request at most (each decodes a frame: ~10 ms at 700×700).
pub const MAX_NEW_COMPARISONS: usize = 16;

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
    /// Every distinct frame, the reference first, then by runs.
    pub images: Vec<ImageEntry>,
    /// The GPU × driver pairs whose frame is visibly different from the reference.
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
    /// The GPU × driver pairs that drew it.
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

/// The reference sha among `rows` (one size): the most runs, ties to the smaller sha.
fn most_common<'a>(rows: impl Iterator<Item = &'a Usage>) -> Option<(String, i64)> {
    let mut runs: BTreeMap<&str, i64> = BTreeMap::new();
    for u in rows {
        *runs.entry(u.sha256.as_str()).or_default() += u.runs;
    }
    // BTreeMap iterates by sha, and max_by_key keeps the last maximum: reverse for the first.
    runs.into_iter()
        .rev()
        .max_by_key(|(_, n)| *n)
        .map(|(s, n)| (s.to_owned(), n))
}

/// Scene `scene` of `suite` (`None`: nothing submitted), its frames against the reference.
pub async fn scene_images(
    db: &Store,
    suite: Option<&str>,
    scene: u8,
    choice: &ReferenceChoice,
) -> sqlx::Result<SceneImages> {
    let mut out = SceneImages {
        scene,
        suite_version: suite.map(str::to_owned),
        psnr_threshold_db: VISIBLE_PSNR_DB,
        diff_level: DIFF_LEVEL,
        sizes: Vec::new(),
    };
    let Some(suite) = suite else { return Ok(out) };
    let usage = store::scene_usage(db, suite, scene).await?;
    let mut by_size: BTreeMap<(i64, i64), Vec<&Usage>> = BTreeMap::new();
    for u in &usage {
        by_size.entry((u.width, u.height)).or_default().push(u);
    }
    let mut budget = MAX_NEW_COMPARISONS;
    for ((width, height), rows) in by_size {
        out.sizes
            .push(size_group(db, width, height, &rows, choice, &mut budget).await?);
    }
    out.sizes.sort_by_key(|g| std::cmp::Reverse(g.runs));
    Ok(out)
}

async fn size_group(
    db: &Store,
    width: i64,
    height: i64,
    rows: &[&Usage],
    choice: &ReferenceChoice,
    budget: &mut usize,
) -> sqlx::Result<SizeGroup> {
    let chosen = choice.gpu.as_deref().and_then(|slug| {
        let of_gpu = rows.iter().copied().filter(|u| {
            u.slug == slug
                && choice
                    .driver
                    .as_deref()
                    .is_none_or(|d| u.driver_version == d)
        });
        most_common(of_gpu)
    });
    let (chosen_by, (ref_sha, _)) = match chosen {
        Some(c) => ("gpu", c),
        None => (
            "most_common",
            most_common(rows.iter().copied()).unwrap_or_default(),
        ),
    };
    let mut images: BTreeMap<&str, ImageEntry> = BTreeMap::new();
    for u in rows {
        let e = images
            .entry(u.sha256.as_str())
            .or_insert_with(|| ImageEntry {
                sha256: u.sha256.clone(),
                runs: 0,
                stored: u.stored,
                identical: u.sha256 == ref_sha,
                comparison: None,
                visibly_different: false,
                drivers: Vec::new(),
            });
        e.runs += u.runs;
        e.drivers.push(DriverRuns {
            gpu: u.slug.clone(),
            name: u.name.clone(),
            driver: driver_of(u),
            runs: u.runs,
        });
    }
    let ref_runs = images.get(ref_sha.as_str()).map_or(0, |e| e.runs);
    let ref_stored = images.get(ref_sha.as_str()).is_some_and(|e| e.stored);
    let mut images: Vec<ImageEntry> = images.into_values().collect();
    images.sort_by(|a, b| {
        b.identical
            .cmp(&a.identical)
            .then(b.runs.cmp(&a.runs))
            .then(a.sha256.cmp(&b.sha256))
    });

    if ref_stored {
        let known = store::comparisons_with(db, &ref_sha).await?;
        let mut reference_pixels = None;
        for e in images.iter_mut().filter(|e| !e.identical && e.stored) {
            if let Some(c) = known.get(&e.sha256) {
                e.comparison = Some(*c);
            } else if *budget > 0 {
                *budget -= 1;
                e.comparison = compute(db, &e.sha256, &ref_sha, &mut reference_pixels).await?;
            }
            e.visibly_different = e.comparison.is_some_and(|c| c.visibly_different());
        }
    }
    let mut visibly_different = Vec::new();
    for e in images.iter().filter(|e| e.visibly_different) {
        let c = e.comparison.unwrap_or(Comparison::IDENTICAL);
        for d in &e.drivers {
            visibly_different.push(DriverImage {
                gpu: d.gpu.clone(),
                name: d.name.clone(),
                driver: d.driver.clone(),
                sha256: e.sha256.clone(),
                psnr_db: c.psnr_db,
                max_diff: c.max_diff,
                diff_pixels: c.diff_pixels,
            });
        }
    }
    visibly_different.sort_by(|a, b| a.name.cmp(&b.name).then(a.driver.cmp(&b.driver)));
    Ok(SizeGroup {
        width,
        height,
        runs: rows.iter().map(|u| u.runs).sum(),
        reference: Reference {
            sha256: ref_sha,
            chosen_by: chosen_by.to_owned(),
            gpu: (chosen_by == "gpu").then(|| choice.gpu.clone()).flatten(),
            driver: (chosen_by == "gpu")
                .then(|| choice.driver.clone())
                .flatten(),
            runs: ref_runs,
            stored: ref_stored,
        },
        images,
        visibly_different,
    })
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
    let result = tokio::task::spawn_blocking(move || compare(&pixels, &reference_pixels))
        .await
        .ok()
        .flatten();
    if let Some(c) = &result {
        store::save_comparison(db, sha, reference_sha, c).await?;
    }
    Ok(result)
}

/// Decodes a stored PNG off the async threads; `None` (logged) if it cannot be read, which a
/// verified upload never is.
pub async fn decode_blocking(png: Vec<u8>) -> Option<image::RgbaImage> {
    match tokio::task::spawn_blocking(move || super::png::decode(&png)).await {
        Ok(Ok(img)) => Some(img),
        Ok(Err(e)) => {
            tracing::error!(error = %e, "a stored frame does not decode");
            None
        }
        Err(e) => {
            tracing::error!(error = %e, "decoding a frame panicked");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn usage(sha: &str, runs: i64) -> Usage {
        Usage {
            scene: 1,
            width: 8,
            height: 8,
            gpu_id: 1,
            slug: "g".into(),
            name: "G".into(),
            driver_version: String::new(),
            sha256: sha.into(),
            runs,
            stored: true,
        }
    }

    #[test]
    fn the_reference_is_the_most_common_frame_ties_to_the_smaller_hash() {
        let rows = [usage("b", 2), usage("a", 1), usage("c", 2), usage("a", 1)];
        assert_eq!(most_common(rows.iter()), Some(("a".to_owned(), 2)));
        let rows = [usage("b", 3), usage("a", 1), usage("c", 2)];
        assert_eq!(most_common(rows.iter()), Some(("b".to_owned(), 3)));
        let none: [Usage; 0] = [];
        assert_eq!(most_common(none.iter()), None);
    }
}
