//! Scene frames as the pages show them: the scene's picture beside its row of the scene table
//! (docs/design.md, "The five scenes"), its distinct frames against the reference (one window at
//! a time), a run's five frames, and a GPU's drivers grouped by the frame they drew; with the
//! loaders that read them for a page.

use super::format::{count, fmt_sig};
use crate::db::Store;
use crate::images::diff::{DIFF_LEVEL, VISIBLE_PSNR_DB};
use crate::images::store::{self, Usage};
use crate::images::view::{
    self, ImageEntry, ReferenceChoice, SceneImages, SizeGroup, Window, DEFAULT_FRAMES,
};
use crate::web::params::Params;
use crate::web::Result;
use glperf_shared::Run;
use maud::{html, Markup};
use std::collections::{BTreeMap, HashSet};

/// GPU × driver pairs named per frame row, and in the "visibly different" sentence.
const DRIVERS_SHOWN: usize = 8;
const DIFFERENT_SHOWN: usize = 30;

/// Which page of distinct frames `?frame_page=K` asks for (1-based; anything else: the first).
fn frame_page(params: &Params) -> usize {
    params
        .get("frame_page")
        .and_then(|p| p.parse::<usize>().ok())
        .filter(|p| (1..=100_000).contains(p))
        .unwrap_or(1)
}

/// The scene's frames against the reference `?reference=SLUG&driver=VERSION` names (default:
/// the most common frame), [`DEFAULT_FRAMES`] distinct frames per page (`?frame_page=K`).
pub async fn load_scene(db: &Store, suite: &str, n: u8, params: &Params) -> Result<SceneImages> {
    let choice = ReferenceChoice {
        gpu: params.get("reference").map(str::to_owned),
        driver: params.get("driver").map(str::to_owned),
    };
    let window = Window {
        offset: (frame_page(params) - 1) * DEFAULT_FRAMES,
        limit: DEFAULT_FRAMES,
    };
    Ok(view::scene_images(db, Some(suite), n, &choice, window).await?)
}

/// Which of the run's frames are stored.
pub async fn load_run(db: &Store, run: &Run) -> Result<HashSet<String>> {
    let shas: Vec<&str> = run
        .scenes
        .iter()
        .filter_map(|s| s.image.as_ref())
        .map(|i| i.sha256.as_str())
        .collect();
    Ok(store::stored(db, &shas).await?)
}

/// The frames a GPU drew in `suite`, per scene and driver.
pub async fn load_gpu(db: &Store, gpu_id: i64, suite: Option<&str>) -> Result<Vec<Usage>> {
    match suite {
        Some(s) => Ok(store::gpu_usage(db, gpu_id, s).await?),
        None => Ok(Vec::new()),
    }
}

fn short(sha: &str) -> &str {
    sha.get(..12).unwrap_or(sha)
}

fn thumb_img(sha: &str, alt: &str) -> Markup {
    html! {
        a href={ "/images/" (sha) } {
            img.frame-thumb src={ "/images/" (sha) "/thumb" } alt=(alt) loading="lazy";
        }
    }
}

fn psnr(p: Option<f64>) -> String {
    p.map_or_else(
        || "∞ (identical)".to_owned(),
        |p| format!("{} dB", fmt_sig(p)),
    )
}

/// The scene's picture (the frame most of its runs drew) beside its row of the scene table
/// (docs/design.md, "The five scenes").
pub fn beside_spec(spec: &Markup, images: &SceneImages) -> Markup {
    let main = images.sizes.first();
    html! {
        div.spec-with-frame {
            (spec)
            @if let Some(g) = main.filter(|g| g.reference.stored) {
                figure.scene-frame {
                    (thumb_img(&g.reference.sha256, "the scene's frame"))
                    figcaption {
                        "Frame " code title=(g.reference.sha256) { (short(&g.reference.sha256)) }
                        ", " (g.width) "×" (g.height) ", drawn by " (g.reference.runs) " of "
                        (count(g.runs, "run"))
                    }
                }
            } @else if let Some(g) = main {
                figure.scene-frame.missing {
                    figcaption { "The most common frame (" code { (short(&g.reference.sha256)) } ") has not been uploaded yet." }
                }
            }
        }
    }
}

/// Which GPUs × drivers draw the scene visibly differently, with each distinct frame against
/// the reference: side by side with a difference image for those below the threshold.
pub fn scene_differences(n: u8, images: &SceneImages, params: &Params) -> Markup {
    html! {
        @if images.sizes.is_empty() {
            p.empty { "No run of this suite version has reported a frame of this scene yet." }
        }
        p.note {
            "Each distinct frame is compared with the reference frame of the same size (the one "
            "most runs drew, or " code { "?reference=GPU-SLUG" } "'s): PSNR over R, G, B, the "
            "largest channel difference, and the pixels differing by more than " (DIFF_LEVEL)
            " levels. Below " (VISIBLE_PSNR_DB) " dB it counts as visibly different; the same "
            "driver draws the same frame bit for bit (∞ dB). Also as JSON: "
            a href={ "/api/v1/scenes/" (n) "/images" } { "/api/v1/scenes/" (n) "/images" } "."
        }
        @for g in &images.sizes {
            (size_group(g, params))
        }
    }
}

/// "frames 21–40 of 2,000" with links to the neighbouring pages, when there is more than one.
fn pager(g: &SizeGroup, params: &Params) -> Markup {
    let page = g.offset / DEFAULT_FRAMES + 1;
    let link = |p: usize| {
        format!(
            "?{}#frames",
            params.with("frame_page", Some(&p.to_string()))
        )
    };
    let last = g.distinct_images.div_ceil(DEFAULT_FRAMES).max(1);
    html! {
        @if g.distinct_images > DEFAULT_FRAMES || g.offset > 0 {
            p.pager {
                @if page > 1 { a href=(link(page - 1)) { "‹ previous" } " · " }
                "frames " (g.offset + usize::from(!g.images.is_empty())) "–" (g.offset + g.images.len())
                " of " (g.distinct_images) " (reference first, then the visibly different ones, then by runs)"
                @if page < last { " · " a href=(link(page + 1)) { "next ›" } }
            }
        }
    }
}

fn size_group(g: &SizeGroup, params: &Params) -> Markup {
    let hidden = g.visibly_different.len().saturating_sub(DIFFERENT_SHOWN);
    html! {
        h3 { (g.width) "×" (g.height) ": " (count(g.distinct_images, "distinct frame")) " in " (count(g.runs, "run")) }
        @if g.visibly_different.is_empty() {
            p.same-frames { "No GPU × driver draws it visibly differently from the reference." }
        } @else {
            p.differs {
                strong {
                    (count(g.visibly_different.len(), "GPU × driver pair"))
                    @if g.visibly_different.len() == 1 { " draws" } @else { " draw" }
                    " it visibly differently: "
                }
                @for (i, d) in g.visibly_different.iter().take(DIFFERENT_SHOWN).enumerate() {
                    @if i > 0 { ", " }
                    a href={ "/gpus/" (d.gpu) } { (d.name) } " " (d.driver.as_deref().unwrap_or("")) " (" (psnr(d.psnr_db)) ")"
                }
                @if hidden > 0 { ", and " (hidden) " more (all in the JSON answer)" }
            }
        }
        @if g.uncompared > 0 {
            p.note {
                (count(g.uncompared, "frame")) @if g.uncompared == 1 { " is" } @else { " are" }
                " not compared with the reference yet (being compared now, or not uploaded)."
            }
        }
        (pager(g, params))
        div.table-wrap { table.results.frames {
            thead { tr {
                th { "frame" } th { "drawn by (GPU, driver: runs)" } th.num { "runs" }
                th.num { "PSNR" } th.num { "max diff" } th.num { "pixels > " (DIFF_LEVEL) } th { "" }
            } }
            tbody {
                @for e in &g.images {
                    tr.flagged[e.visibly_different] data-frame=(e.sha256) {
                        td {
                            @if e.stored { (thumb_img(&e.sha256, "frame")) } @else { span.note { "not uploaded" } }
                            br; code title=(e.sha256) { (short(&e.sha256)) }
                        }
                        td { (drivers(e)) }
                        td.num { (e.runs) }
                        @if e.identical {
                            td.num { "reference" } td.num { "0" } td.num { "0" }
                        } @else if let Some(c) = &e.comparison {
                            td.num { (psnr(c.psnr_db)) } td.num { (c.max_diff) } td.num { (c.diff_pixels) }
                        } @else {
                            td.num colspan="3" { "not compared yet" }
                        }
                        td { @if e.visibly_different { strong.fail { "visibly different" } } }
                    }
                }
            }
        } }
        (pager(g, params))
        @for e in g.images.iter().filter(|e| e.visibly_different) {
            figure.side-by-side {
                div { (thumb_img(&g.reference.sha256, "reference frame")) span { "reference" } }
                div { (thumb_img(&e.sha256, "this frame")) span { (drivers(e)) } }
                div {
                    a href={ "/images/" (e.sha256) "/diff/" (g.reference.sha256) } {
                        img.frame-diff src={ "/images/" (e.sha256) "/diff/" (g.reference.sha256) } alt="difference" loading="lazy";
                    }
                    span { "difference (red: > " (DIFF_LEVEL) " levels)" }
                }
            }
        }
    }
}

/// The GPU × driver pairs that drew a frame, the first [`DRIVERS_SHOWN`] by runs.
fn drivers(e: &ImageEntry) -> Markup {
    let hidden = e.driver_pairs.saturating_sub(DRIVERS_SHOWN);
    html! {
        @for (i, d) in e.drivers.iter().take(DRIVERS_SHOWN).enumerate() {
            @if i > 0 { "; " }
            a href={ "/gpus/" (d.gpu) } { (d.name) } " " (d.driver.as_deref().unwrap_or("–")) ": " (d.runs)
        }
        @if hidden > 0 { "; and " (hidden) " more" }
    }
}

/// The run's five frames (`stored`: the sha256s whose PNG the server has).
pub fn run_frames(run: &Run, stored: &HashSet<String>) -> Markup {
    html! {
        div.run-frames {
            @for s in &run.scenes {
                figure {
                    @match &s.image {
                        Some(img) if stored.contains(&img.sha256) => { (thumb_img(&img.sha256, "frame")) }
                        Some(_) => { div.no-frame { "frame not uploaded" } }
                        None => { div.no-frame { "no frame" } }
                    }
                    figcaption {
                        a href={ "/scenes/" (s.scene) } { "scene " (s.scene) }
                        @if let Some(img) = &s.image { " " code title=(img.sha256) { (short(&img.sha256)) } }
                    }
                }
            }
        }
    }
}

/// The GPU's drivers grouped by the frame they drew, per scene: drivers in one row draw the
/// scene identically.
pub fn gpu_groups(usage: &[Usage]) -> Markup {
    let mut by_scene: BTreeMap<i64, BTreeMap<&str, Vec<&Usage>>> = BTreeMap::new();
    for u in usage {
        by_scene
            .entry(u.scene)
            .or_default()
            .entry(u.sha256.as_str())
            .or_default()
            .push(u);
    }
    html! {
        @if by_scene.is_empty() {
            p.empty { "No frames reported in this suite version." }
        } @else {
            p.note { "Drivers in one row drew the scene's frame bit for bit identically." }
            div.table-wrap { table.results.frame-groups {
                thead { tr { th { "scene" } th { "frame" } th { "drivers (runs)" } } }
                tbody {
                    @for (scene, groups) in &by_scene {
                        @for (sha, rows) in groups {
                            tr data-scene=(scene) {
                                td { a href={ "/scenes/" (scene) } { "scene " (scene) } }
                                td {
                                    @if rows[0].stored { (thumb_img(sha, "frame")) } @else { span.note { "not uploaded" } }
                                    br; code title=(sha) { (short(sha)) }
                                }
                                td {
                                    @for (i, u) in rows.iter().enumerate() {
                                        @if i > 0 { ", " }
                                        (if u.driver_version.is_empty() { "unknown driver" } else { u.driver_version.as_str() })
                                        " (" (u.runs) ")"
                                    }
                                }
                            }
                        }
                    }
                }
            } }
        }
    }
}
