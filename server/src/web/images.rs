//! Scene frames on the pages: the routes that serve them (full PNG, cached thumbnail,
//! difference image) and the pure pieces of markup the scene, run and GPU pages place.
//!
//! Every image URL is content-addressed (`/images/{sha256}...`), so answers are cached by
//! browsers for good; only thumbnails are also cached on the server (they are asked for on every
//! page view), difference images are made on request from the two stored frames.

use super::charts::fmt_sig;
use super::params::Params;
use super::{Result, WebError};
use crate::api::images::{png_response, thumbnail_response};
use crate::db::Store;
use crate::images::diff::{difference_image, DIFF_LEVEL, VISIBLE_PSNR_DB};
use crate::images::store::{self, Usage};
use crate::images::view::{ImageEntry, ReferenceChoice, SceneImages, SizeGroup};
use crate::images::{png, view};
use crate::AppState;
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use glperf_shared::image::is_sha256_hex;
use glperf_shared::Run;
use maud::{html, Markup};
use std::collections::{BTreeMap, HashSet};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/images/{sha}", get(full))
        .route("/images/{sha}/thumb", get(thumb))
        .route("/images/{sha}/diff/{reference}", get(diff))
}

fn no_image(sha: &str) -> WebError {
    WebError::NotFound(format!("No frame “{sha}” is stored."))
}

async fn full(State(state): State<AppState>, Path(sha): Path<String>) -> Result<Response> {
    if !is_sha256_hex(&sha) {
        return Err(no_image(&sha));
    }
    let png = store::png(&state.db, &sha)
        .await?
        .ok_or_else(|| no_image(&sha))?;
    Ok(png_response(png))
}

async fn thumb(State(state): State<AppState>, Path(sha): Path<String>) -> Response {
    match thumbnail_response(&state, &sha).await {
        Ok(r) => r,
        Err(_) => no_image(&sha).into_response(),
    }
}

/// Black where the frames agree, red where they differ visibly, at full size.
async fn diff(
    State(state): State<AppState>,
    Path((sha, reference)): Path<(String, String)>,
) -> Result<Response> {
    let mut frames = Vec::new();
    for s in [&sha, &reference] {
        if !is_sha256_hex(s) {
            return Err(no_image(s));
        }
        let png = store::png(&state.db, s).await?.ok_or_else(|| no_image(s))?;
        frames.push(
            view::decode_blocking(png)
                .await
                .ok_or_else(|| no_image(s))?,
        );
    }
    let made = tokio::task::spawn_blocking(move || {
        difference_image(&frames[0], &frames[1]).map(|d| png::encode(&d))
    })
    .await
    .ok()
    .flatten();
    match made {
        Some(Ok(bytes)) => Ok(png_response(bytes)),
        _ => Err(WebError::BadRequest(
            "These two frames have different sizes and are not compared.".to_owned(),
        )),
    }
}

/// The scene's frames against the reference `?reference=SLUG&driver=VERSION` names (default:
/// the most common frame).
pub async fn load_scene(db: &Store, suite: &str, n: u8, params: &Params) -> Result<SceneImages> {
    let choice = ReferenceChoice {
        gpu: params.get("reference").map(str::to_owned),
        driver: params.get("driver").map(str::to_owned),
    };
    Ok(view::scene_images(db, Some(suite), n, &choice).await?)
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

/// The scene's picture (the frame most of its runs drew) beside its SPEC row.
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
                        (g.runs) " runs"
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
pub fn scene_differences(n: u8, images: &SceneImages) -> Markup {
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
            (size_group(g))
        }
    }
}

fn size_group(g: &SizeGroup) -> Markup {
    html! {
        h3 { (g.width) "×" (g.height) ": " (g.images.len()) " distinct frames in " (g.runs) " runs" }
        @if g.visibly_different.is_empty() {
            p.same-frames { "No GPU × driver draws it visibly differently from the reference." }
        } @else {
            p.differs {
                strong { (g.visibly_different.len()) " GPU × driver pairs draw it visibly differently: " }
                @for (i, d) in g.visibly_different.iter().enumerate() {
                    @if i > 0 { ", " }
                    a href={ "/gpus/" (d.gpu) } { (d.name) } " " (d.driver.as_deref().unwrap_or("")) " (" (psnr(d.psnr_db)) ")"
                }
            }
        }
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

fn drivers(e: &ImageEntry) -> Markup {
    html! {
        @for (i, d) in e.drivers.iter().enumerate() {
            @if i > 0 { "; " }
            a href={ "/gpus/" (d.gpu) } { (d.name) } " " (d.driver.as_deref().unwrap_or("–")) ": " (d.runs)
        }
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
