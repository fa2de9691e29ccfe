//! The frames behind `image.sha256`, end to end on the real renderer and a real server: the
//! frame the agent hashes is the one it sends, and the server's comparison flags a frame drawn
//! with a changed parallax offset while a second run of the same driver is identical.

mod common;

use std::time::Duration;

use common::server::Server;
use glperf_agent::frame::Frame;
use glperf_agent::measure::{self, MeasureOptions, NoProgress, SceneJob, IMAGE_FRAME};
use glperf_agent::scene::params::HEIGHT_SCALE;
use glperf_agent::scene::{self, Overrides, TargetFormat};
use glperf_agent::submit::{send_spooled_images, Spool, SubmitConfig, Submitter};
use glperf_shared::fixture::RunBuilder;
use glperf_shared::{ImageInfo, Run};

const SIZE: u32 = 64;
/// Steep parallax: the offset is the height scale times the layer search.
const SCENE: u8 = 3;

/// Scene `SCENE`'s frame at `IMAGE_FRAME`, drawn by a fresh renderer with `ov`.
fn render(ov: &Overrides) -> Frame {
    let ctx = common::context();
    let desc = scene::scene(SCENE).expect("scene 3");
    let mut r = common::renderer_with(&ctx, desc, SIZE, TargetFormat::Rgba8, ov);
    r.bind_state();
    r.draw(IMAGE_FRAME);
    r.finish();
    Frame::new(SCENE, SIZE, SIZE, r.read_rgba8())
}

#[test]
fn the_measured_frame_is_the_hashed_one_and_its_png_decodes_to_the_hash() {
    let ctx = common::context();
    let desc = scene::scene(SCENE).expect("scene 3");
    let opts = MeasureOptions {
        min_time_s: 0.05,
        max_time_s: 0.3,
        warmup_min_s: 0.02,
        warmup_max_s: 0.1,
        warmup_min_frames: 2,
        ..MeasureOptions::default()
    };
    let opts = opts.normalized();
    let m = measure::measure_scenes(&ctx, &[SceneJob::new(desc)], SIZE, SIZE, &opts, &NoProgress);
    let m = &m[0];
    let image = m
        .result
        .image
        .as_ref()
        .expect("the run reports the frame's hash");
    let frame = m.frame.as_ref().expect("the frame is kept");
    assert_eq!(frame.sha256, image.sha256);
    assert_eq!((frame.width, frame.height), (SIZE, SIZE));
    let png = frame.png().expect("png");
    let decoded = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
        .expect("decodes")
        .to_rgba8();
    assert_eq!(
        glperf_shared::image::pixels_sha256(decoded.as_raw()),
        image.sha256
    );
    // The same frame drawn again by a new renderer: bit for bit the same.
    assert_eq!(render(&Overrides::default()).sha256, image.sha256);
}

/// A run of `renderer` whose scene `SCENE` names `frame`.
fn run_drawing(renderer: &str, version: &str, frame: &Frame) -> Run {
    let mut run = RunBuilder::new()
        .gpu("Mesa", renderer, version)
        .size(SIZE, SIZE)
        .seed(rand::random())
        .build();
    for s in &mut run.scenes {
        if s.scene == SCENE {
            s.image = Some(ImageInfo {
                sha256: frame.sha256.clone(),
                nonfinite_pixels: 0,
            });
        }
    }
    run
}

#[test]
fn a_shifted_parallax_offset_is_flagged_and_another_run_of_the_driver_is_not() {
    let normal = render(&Overrides::default());
    let again = render(&Overrides::default());
    let shifted = render(&Overrides {
        height_scale: Some(HEIGHT_SCALE * 2.5),
        ..Overrides::default()
    });
    assert_eq!(again.sha256, normal.sha256, "same driver, same frame");
    assert_ne!(
        shifted.sha256, normal.sha256,
        "the offset changes the picture"
    );

    let server = Server::start();
    let submitter = Submitter::new(SubmitConfig {
        attempts: 2,
        first_delay: Duration::from_millis(20),
        timeout: Duration::from_secs(10),
        ..SubmitConfig::new(&server.url())
    })
    .expect("client");
    let dir = tempfile::tempdir().expect("tempdir");
    let spool = Spool::new(dir.path());
    let runs = [
        (
            run_drawing(
                "llvmpipe (LLVM 19.1.1, 256 bits)",
                "4.5 (Core Profile) Mesa 24.2.8",
                &normal,
            ),
            &normal,
        ),
        (
            run_drawing(
                "llvmpipe (LLVM 19.1.1, 256 bits)",
                "4.5 (Core Profile) Mesa 24.2.8",
                &again,
            ),
            &again,
        ),
        (
            run_drawing(
                "Mesa Intel(R) UHD Graphics 620 (KBL GT2)",
                "4.6 (Core Profile) Mesa 24.2.8",
                &normal,
            ),
            &normal,
        ),
        (
            run_drawing(
                "AMD Radeon RX 6600 (radeonsi, navi23, LLVM 17.0.6, DRM 3.54)",
                "4.6 (Core Profile) Mesa 23.3.1",
                &shifted,
            ),
            &shifted,
        ),
    ];
    let mut uploaded = 0;
    for (run, frame) in &runs {
        let body = serde_json::to_vec(run).expect("json");
        submitter.post_run(run.id, &body).expect("run stored");
        spool.save_frames(&[*frame]);
        let s = send_spooled_images(&submitter, &spool);
        assert!(s.problems.is_empty(), "{:?}", s.problems);
        uploaded += s.sent;
        assert!(
            spool.images().expect("list").is_empty(),
            "sent frames leave the spool"
        );
    }
    assert_eq!(
        uploaded, 2,
        "two distinct frames, each uploaded once; the rest skipped by HEAD"
    );

    let v: serde_json::Value =
        reqwest::blocking::get(format!("{}/api/v1/scenes/{SCENE}/images", server.url()))
            .expect("get")
            .json()
            .expect("json");
    let group = &v["sizes"][0];
    assert_eq!(group["width"], SIZE);
    assert_eq!(
        group["reference"]["sha256"],
        normal.sha256.as_str(),
        "{v:#}"
    );
    assert_eq!(group["reference"]["runs"], 3);
    let flagged = group["visibly_different"].as_array().expect("list");
    assert_eq!(flagged.len(), 1, "{v:#}");
    assert_eq!(flagged[0]["sha256"], shifted.sha256.as_str());
    assert!(
        flagged[0]["gpu"].as_str().expect("slug").contains("radeon"),
        "{v:#}"
    );
    let psnr = flagged[0]["psnr_db"].as_f64().expect("finite PSNR");
    assert!(
        psnr < v["psnr_threshold_db"].as_f64().expect("threshold"),
        "{psnr}"
    );
    let images = group["images"].as_array().expect("images");
    assert_eq!(images.len(), 2);
    assert_eq!(images[0]["identical"], true);
    assert_eq!(images[0]["visibly_different"], false);
    assert_eq!(
        images[0]["runs"], 3,
        "both llvmpipe runs and the Intel run drew it"
    );

    // The scene page shows the picture and names the GPU that draws it differently.
    let page = reqwest::blocking::get(format!("{}/scenes/{SCENE}", server.url()))
        .expect("page")
        .text()
        .expect("html");
    assert!(
        page.contains(&format!("/images/{}/thumb", normal.sha256)),
        "scene picture"
    );
    assert!(page.contains(&format!(
        "/images/{}/diff/{}",
        shifted.sha256, normal.sha256
    )));
    let diff = reqwest::blocking::get(format!(
        "{}/images/{}/diff/{}",
        server.url(),
        shifted.sha256,
        normal.sha256
    ))
    .expect("diff");
    assert_eq!(diff.status(), 200);
    assert_eq!(diff.headers()["content-type"], "image/png");
}
