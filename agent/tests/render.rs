//! Every scene renders on the machine at hand (llvmpipe in CI): non-black, finite, deterministic
//! per frame index, and different from frame to frame.

mod common;

use common::{context, renderer, renderer_with};
use glperf_agent::gl::GlContext;
use glperf_agent::scene::{Overrides, SceneRenderer, TargetFormat, REGISTRY};
use glperf_agent::stability::eval::COLOR_MAX;
use sha2::{Digest, Sha256};

const SIZE: u32 = 64;

fn sha(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// Mean Rec. 709 luma of an RGBA8 image, in [0, 1].
fn mean_luma(px: &[u8]) -> f64 {
    let n = px.len() / 4;
    px.chunks_exact(4)
        .map(|p| (0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64) / 255.0)
        .sum::<f64>()
        / n as f64
}

/// Draws `frame`, waits for it and reads the RGBA8 target.
fn frame_rgba8(r: &mut SceneRenderer, frame: u64) -> Vec<u8> {
    r.draw(frame);
    r.finish();
    r.read_rgba8()
}

#[test]
fn every_scene_renders_lit_finite_and_deterministic() {
    let ctx = context();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        assert!(r.compile_ms() > 0.0);
        let a = frame_rgba8(&mut r, 10);
        assert_eq!(a.len(), (SIZE * SIZE * 4) as usize);
        let luma = mean_luma(&a);
        assert!(
            luma > 0.05,
            "scene {} is nearly black: mean luma {luma}",
            desc.id
        );
        // Not one flat colour either.
        let distinct: std::collections::HashSet<&[u8]> = a.chunks_exact(4).collect();
        assert!(
            distinct.len() > 50,
            "scene {}: only {} colours",
            desc.id,
            distinct.len()
        );

        // Same frame index, same pixels (drawn after another frame in between).
        r.draw(11);
        assert_eq!(
            sha(&a),
            sha(&frame_rgba8(&mut r, 10)),
            "scene {} is not deterministic",
            desc.id
        );

        // The lights move: another frame gives another image.
        assert_ne!(
            sha(&a),
            sha(&frame_rgba8(&mut r, 20)),
            "scene {}: frames 10 and 20 are equal",
            desc.id
        );
    }
}

#[test]
fn float_render_has_no_nan_or_inf() {
    let ctx = context();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba32f);
        for frame in [0, 33] {
            r.draw(frame);
            r.finish();
            let px = r.read_rgba32f();
            let bad = px.iter().filter(|v| !v.is_finite()).count();
            assert_eq!(
                bad, 0,
                "scene {} frame {frame}: {bad} non-finite values",
                desc.id
            );
            // The shader writes its colour unclamped (an RGBA8 target clamps on write), so the
            // bound is the stability check's: finite, never negative, never absurdly bright.
            assert!(
                px.iter().all(|v| (0.0..=COLOR_MAX).contains(v)),
                "scene {}: colour outside [0, {COLOR_MAX}]",
                desc.id
            );
            let mean = px.iter().sum::<f32>() / px.len() as f32;
            assert!(mean > 0.05, "scene {} frame {frame}: mean {mean}", desc.id);
        }
    }
}

#[test]
fn scenes_differ_from_each_other() {
    let ctx = context();
    let mut hashes = std::collections::HashSet::new();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        hashes.insert(sha(&frame_rgba8(&mut r, 5)));
    }
    assert_eq!(
        hashes.len(),
        REGISTRY.len(),
        "two scenes render the same image"
    );
}

/// Writes every scene at 700×700 to `$GLPERF_DUMP_DIR/scene{N}.png` (for looking at them).
/// `GLPERF_DUMP_DIR=/tmp/glperf cargo test -p glperf-agent --test render -- --ignored dump`
#[test]
#[ignore = "writes PNGs; run by hand"]
fn dump_pngs() {
    let Ok(dir) = std::env::var("GLPERF_DUMP_DIR") else {
        return;
    };
    std::fs::create_dir_all(&dir).unwrap();
    let frame: u64 = std::env::var("GLPERF_DUMP_FRAME")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let ctx = context();
    eprintln!("{:?}", ctx.info());
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, 700, TargetFormat::Rgba8);
        let img = image::RgbaImage::from_raw(700, 700, frame_rgba8(&mut r, frame)).unwrap();
        img.save(format!("{dir}/scene{}.png", desc.id)).unwrap();
    }
}

/// Rough FPS of each scene at 700×700: CPU clock around glFinish for about 2 s.
/// `cargo test --release -p glperf-agent --test render -- --ignored fps --nocapture`
#[test]
#[ignore = "benchmark; run by hand in release"]
fn fps() {
    let ctx = context();
    eprintln!("{}", ctx.info().renderer);
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, 700, TargetFormat::Rgba8);
        for f in 0..3 {
            r.draw(f);
        }
        r.finish();
        let start = std::time::Instant::now();
        let mut frames = 0u64;
        while start.elapsed().as_secs_f64() < 2.0 {
            r.draw(frames);
            r.finish();
            frames += 1;
        }
        let s = start.elapsed().as_secs_f64();
        eprintln!(
            "scene {}: {:.1} FPS ({frames} frames in {s:.2} s, {} triangles)",
            desc.id,
            frames as f64 / s,
            r.triangles()
        );
    }
}

#[test]
fn safe_math_looks_the_same_at_normal_angles() {
    let ctx = context();
    for desc in &REGISTRY {
        let render = |safe_math: bool| {
            let ov = Overrides {
                safe_math,
                ..Default::default()
            };
            let mut r = SceneRenderer::new(&ctx, desc, SIZE, SIZE, TargetFormat::Rgba8, &ov)
                .unwrap_or_else(|e| panic!("scene {} safe_math {safe_math}: {e}", desc.id));
            frame_rgba8(&mut r, 7)
        };
        let (safe, raw) = (render(true), render(false));
        let diffs: Vec<u8> = safe.iter().zip(&raw).map(|(a, b)| a.abs_diff(*b)).collect();
        let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
        let big = diffs.iter().filter(|&&d| d > 8).count() as f64 / diffs.len() as f64;
        eprintln!(
            "scene {}: mean |diff| {mean:.3}, {:.2}% channels differ by > 8",
            desc.id,
            big * 100.0
        );
        assert!(
            mean < 1.0,
            "scene {}: mean |safe - unsafe| = {mean}",
            desc.id
        );
        // Scene 5 differs where the guard counts a light below the geometric horizon
        // (L.z <= 0) as shadowed while the bumped normal still faces it (ndotl > 0): the
        // thesis's soft-shadow formula lights those fragments through the surface. In the
        // thesis's 10-unit room (lights nearer the walls' horizon) that is about 3% of the
        // channels at this size; everywhere else the guards change nothing.
        let allowed = if desc.id == 5 { 0.04 } else { 0.01 };
        assert!(
            big < allowed,
            "scene {}: {:.2}% of channels differ by > 8",
            desc.id,
            big * 100.0
        );
    }
}

#[test]
fn debug_outputs_report_uv_eye_and_iterations() {
    let ctx = context();
    let plain = renderer(&ctx, &REGISTRY[3], SIZE, TargetFormat::Rgba8);
    assert!(
        plain.read_debug().is_none(),
        "debug attachments without debug_outputs"
    );

    let ov = Overrides {
        debug_outputs: true,
        ..Default::default()
    };
    // (scene, fewest and most loop iterations a drawn pixel can report); scene 1's curved objects
    // have no loops (0); scene 5 tests shadows only where a light reaches the surface, so a
    // pixel no light reaches reports its parallax search alone.
    for (id, min_iters, max_iters) in [
        (2usize, 1.0f32, 1.0f32),
        (4, 1.0, 31.0),
        (5, 1.0, 31.0),
        (1, 0.0, 31.0),
    ] {
        let mut r = renderer_with(&ctx, &REGISTRY[id - 1], SIZE, TargetFormat::Rgba32f, &ov);
        r.draw(4);
        r.finish();
        let (uv, eye) = r.read_debug().expect("debug attachments");
        assert_eq!(uv.len(), (SIZE * SIZE * 4) as usize);
        let mut drawn = 0;
        let mut moved = 0;
        for (uv, e) in uv.chunks_exact(4).zip(eye.chunks_exact(4)) {
            if e[3] < 0.0 {
                continue; // background marker (-1): nothing drawn here
            }
            drawn += 1;
            let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-3, "scene {id}: |E| = {len}");
            assert!(
                e[2] > 0.0,
                "scene {id}: a visible surface faces away from the eye"
            );
            assert!(
                e[3] >= min_iters && e[3] <= max_iters,
                "scene {id}: {} iterations",
                e[3]
            );
            let shift = ((uv[2] - uv[0]).powi(2) + (uv[3] - uv[1]).powi(2)).sqrt();
            // Bounded by height_scale / EZ_MIN (the guard) plus a layer.
            assert!(
                shift <= 0.04 / 0.05 + 0.01,
                "scene {id}: parallax shift {shift}"
            );
            if shift > 1e-4 {
                moved += 1;
            }
        }
        assert_eq!(drawn, SIZE * SIZE, "scene {id}: the room fills the view");
        assert!(
            moved > drawn / 2,
            "scene {id}: parallax moved only {moved} of {drawn} pixels"
        );
    }
}

/// The parallax search moves the texture coordinate away from the eye: the view ray enters the
/// relief and travels on under the surface. In tangent space that is dot(uv_out - uv_in, E.xy)
/// < 0; on the floor seen from +z, whose v runs toward -z (B = cross(N, T) = cross(+y, +x)), the
/// eye vector has E.y < 0 and the search moves v up.
#[test]
fn parallax_moves_away_from_the_eye() {
    use glam::Vec3;
    let ctx = context();
    let ov = Overrides {
        debug_outputs: true,
        camera: Some((Vec3::new(0.0, 1.0, 4.0), Vec3::new(0.0, 0.0, 0.0))),
        ..Default::default()
    };
    for id in [3usize, 4] {
        let mut r = renderer_with(&ctx, &REGISTRY[id - 1], SIZE, TargetFormat::Rgba32f, &ov);
        r.draw(0);
        r.finish();
        let (uv, eye) = r.read_debug().expect("debug attachments");
        let (mut moved, mut away, mut floor_up) = (0, 0, 0);
        // Bottom quarter of the image: the floor.
        let start = (SIZE * SIZE * 3 / 4 * 4) as usize;
        for (uv, e) in uv[start..]
            .chunks_exact(4)
            .zip(eye[start..].chunks_exact(4))
        {
            let (du, dv) = (uv[2] - uv[0], uv[3] - uv[1]);
            if du.hypot(dv) < 1e-4 {
                continue;
            }
            moved += 1;
            if du * e[0] + dv * e[1] < 0.0 {
                away += 1;
            }
            if e[1] < 0.0 && dv > 0.0 {
                floor_up += 1;
            }
        }
        assert!(moved > 100, "scene {id}: only {moved} floor pixels moved");
        assert_eq!(away, moved, "scene {id}: some offsets point toward the eye");
        assert_eq!(
            floor_up, moved,
            "scene {id}: floor tangent frame not as built"
        );
    }
}

#[test]
fn context_reports_device_and_gl_strings() {
    let ctx = context();
    let info = ctx.info();
    assert!(!info.vendor.is_empty() && !info.renderer.is_empty());
    assert!(
        info.version.starts_with(|c: char| c.is_ascii_digit()),
        "{}",
        info.version
    );
    assert!(!info.glsl_version.is_empty());
    assert!(
        info.context
            .starts_with("egl-device surfaceless, GL 3.3 core, device "),
        "{}",
        info.context
    );
    let devices = glperf_agent::gl::list_devices().expect("devices");
    assert!(devices
        .iter()
        .enumerate()
        .all(|(i, d)| d.index == i && !d.name.is_empty()));
    assert!(devices.contains(ctx.device()));
    // Choosing the same device explicitly works; a device that does not exist is a clear error.
    assert!(GlContext::headless(Some(ctx.device().index)).is_ok());
    let err = GlContext::headless(Some(devices.len() + 5))
        .err()
        .expect("no such device");
    assert!(err.to_string().contains("--list-devices"), "{err}");
}

#[test]
fn scene_one_draws_the_thesis_triangle_count() {
    let ctx = context();
    for desc in &REGISTRY {
        let r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        let extra = if desc.features.extra_geometry {
            22_086
        } else {
            0
        };
        assert_eq!(r.triangles(), 12 + extra, "scene {}", desc.id);
    }
}

#[global_allocator]
static ALLOC: glperf_agent::gl::alloc_count::CountingAlloc =
    glperf_agent::gl::alloc_count::CountingAlloc;

#[test]
fn draw_does_not_allocate() {
    // The counter sees allocations at all.
    let b = glperf_agent::gl::alloc_count::allocations();
    let v = std::hint::black_box(vec![1u8; 64]);
    assert!(glperf_agent::gl::alloc_count::allocations() > b);
    drop(v);
    let ctx = context();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        r.draw(0);
        r.finish();
        let before = glperf_agent::gl::alloc_count::allocations();
        for frame in 1..20 {
            r.draw(frame);
        }
        r.finish();
        let made = glperf_agent::gl::alloc_count::allocations() - before;
        assert_eq!(
            made, 0,
            "scene {}: draw() allocated {made} times in 19 frames",
            desc.id
        );
    }
}

/// With SAFE_MATH the extreme cases stay finite and bounded: a light on the surface (d = 0), a
/// grazing camera (E.z → 0), flat and spiky height maps, a huge height scale, coordinates far
/// outside [0, 1]. The loops never exceed their caps.
#[test]
fn safe_math_survives_extreme_cases() {
    use glam::Vec3;
    let ctx = context();
    let flat = image::GrayImage::from_pixel(64, 64, image::Luma([0]));
    let spikes = image::GrayImage::from_fn(64, 64, |x, y| {
        image::Luma([if (x * 7 + y * 3) % 11 == 0 { 255 } else { 0 }])
    });
    let cases: Vec<(&str, Overrides)> = vec![
        (
            "light on the floor, grazing eye",
            Overrides {
                lights: Some(vec![Vec3::new(0.0, 0.0, 0.0); 8]),
                camera: Some((Vec3::new(0.0, 0.01, 4.9), Vec3::new(0.0, 0.0, -5.0))),
                ..Default::default()
            },
        ),
        (
            "flat zero height, huge scale",
            Overrides {
                height_map: Some(flat),
                height_scale: Some(50.0),
                ..Default::default()
            },
        ),
        (
            "spikes, uv far outside",
            Overrides {
                height_map: Some(spikes),
                uv_scale: Some(1.0e4),
                ..Default::default()
            },
        ),
        (
            "lights below every surface",
            Overrides {
                lights: Some(vec![Vec3::new(0.0, -3.0, 0.0); 8]),
                height_scale: Some(-1.0),
                ..Default::default()
            },
        ),
    ];
    for desc in &REGISTRY {
        for (what, ov) in &cases {
            let ov = Overrides {
                debug_outputs: true,
                ..ov.clone()
            };
            let mut r = SceneRenderer::new(&ctx, desc, SIZE, SIZE, TargetFormat::Rgba32f, &ov)
                .unwrap_or_else(|e| panic!("scene {} {what}: {e}", desc.id));
            r.draw(1);
            r.finish();
            let px = r.read_rgba32f();
            assert!(
                px.iter()
                    .all(|v| v.is_finite() && (0.0..=COLOR_MAX).contains(v)),
                "scene {} {what}: colour out of range",
                desc.id
            );
            let (uv, eye) = r.read_debug().expect("debug");
            assert!(
                uv.iter().chain(&eye).all(|v| v.is_finite()),
                "scene {} {what}: non-finite debug output",
                desc.id
            );
            let cap = desc.features.layers.max(desc.features.shadow_steps).max(7) as f32 + 1.0;
            assert!(
                eye.chunks_exact(4).all(|e| e[3] <= cap),
                "scene {} {what}: a loop ran past its cap",
                desc.id
            );
        }
    }
}
