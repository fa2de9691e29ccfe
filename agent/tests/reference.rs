//! The f64 reference of the parallax and shadow functions on cases with a closed-form answer.

mod common;

use common::context;
use glam::{DVec2, DVec3};
use glperf_agent::reference::{
    self, exact, occlusion, parallax, raymarch, simple, soft, steep, ExactSearch, HeightField,
    Math, EYE_SIGN, LIGHT_SIGN,
};

const S: f64 = 0.1;

/// An eye vector whose full search offset `layers · delta` is `d` (for height scale [`S`]).
fn eye_for_offset(d: DVec2) -> DVec3 {
    DVec3::new(d.x / (EYE_SIGN.x * S), d.y / (EYE_SIGN.y * S), 1.0)
}

/// A light vector whose full shadow-march offset is `d`.
fn light_for_offset(d: DVec2) -> DVec3 {
    DVec3::new(d.x / (LIGHT_SIGN.x * S), d.y / (LIGHT_SIGN.y * S), 1.0)
}

fn close(a: DVec2, b: DVec2, tol: f64) -> bool {
    (a - b).abs().max_element() <= tol
}

/// 256×1 texels: 1 on texels `lo..hi`, 0 elsewhere (constant along `v`).
fn wall(lo: u32, hi: u32) -> HeightField {
    HeightField::from_fn(256, 1, |i, _| if (lo..hi).contains(&i) { 1.0 } else { 0.0 })
}

#[test]
fn simple_parallax_on_flat_maps() {
    let uv = DVec2::new(0.3, 0.7);
    let e = DVec3::new(0.3, -0.4, 0.5);
    let dir = e.normalize().truncate();
    let mid = HeightField::flat(8, 0.5);
    assert!(close(simple(&mid, uv, e, 0.04, Math::Guarded), uv, 1e-15));
    let low = HeightField::flat(8, 0.0);
    assert!(close(
        simple(&low, uv, e, 0.04, Math::Guarded),
        uv - 0.02 * dir,
        1e-15
    ));
    let high = HeightField::flat(8, 1.0);
    assert!(close(
        simple(&high, uv, e, 0.04, Math::Guarded),
        uv + 0.02 * dir,
        1e-15
    ));
}

#[test]
fn flat_height_one_gives_zero_offset_in_steep_and_pom() {
    let high = HeightField::flat(8, 1.0);
    let uv = DVec2::new(0.1, 0.2);
    for e in [DVec3::new(0.7, 0.1, 0.2), DVec3::new(0.0, 0.0, 1.0)] {
        for layers in [4, 15, 30, 128] {
            let s = steep(&high, uv, e, S, layers, Math::Guarded);
            assert_eq!(s.uv, uv);
            assert_eq!(s.iterations, 0);
            assert_eq!(occlusion(&high, uv, e, S, layers, Math::Guarded).uv, uv);
        }
    }
}

#[test]
fn flat_height_zero_gives_the_full_offset() {
    let low = HeightField::flat(8, 0.0);
    let uv = DVec2::new(0.1, 0.2);
    let d = DVec2::new(0.3, -0.12);
    let e = eye_for_offset(d);
    // The full offset is sign·E.xy·scale/E.z = d: the ray meets the flat bottom at depth 1,
    // after `layers` steps. With a power-of-two layer count `height -= step` is exact and the
    // search stops there.
    for layers in [4, 8, 16, 32, 128] {
        let s = steep(&low, uv, e, S, layers, Math::Guarded);
        assert!(close(s.uv, uv + d, 1e-12), "{layers}: {:?}", s.uv);
        assert_eq!(s.iterations, layers);
        let p = occlusion(&low, uv, e, S, layers, Math::Guarded);
        assert!(close(p.uv, uv + d, 1e-12), "{layers}: {:?}", p.uv);
    }
    // Otherwise the accumulated height may stay a hair above 0 and the search takes the one
    // extra step its cap allows (f64: at 15 and 30 layers), one layer past the bottom. POM's
    // interpolation then lands between the last two layers, at most one layer past.
    for layers in [15, 30] {
        let s = steep(&low, uv, e, S, layers, Math::Guarded);
        assert!(
            s.iterations == layers || s.iterations == layers + 1,
            "{}",
            s.iterations
        );
        let k = f64::from(s.iterations) / f64::from(layers);
        assert!(close(s.uv, uv + d * k, 1e-12));
        let p = occlusion(&low, uv, e, S, layers, Math::Guarded);
        assert!((p.uv - uv).length() <= d.length() * k + 1e-12);
        assert!((p.uv - uv).length() >= d.length() - 1e-12);
    }
    assert!(close(
        exact(&low, uv, e, S, Math::Guarded, ExactSearch::default()),
        uv + d,
        1e-12
    ));
}

#[test]
fn pom_is_exact_on_any_flat_map_and_equals_steep_on_a_layer() {
    let uv = DVec2::new(0.5, 0.5);
    let d = DVec2::new(-0.2, 0.05);
    let e = eye_for_offset(d);
    for value in [0.0, 0.25, 0.5, 0.37, 0.9] {
        let f = HeightField::flat(4, value);
        let expect = uv + d * (1.0 - value);
        let p = occlusion(&f, uv, e, S, 30, Math::Guarded);
        assert!(
            close(p.uv, expect, 1e-9),
            "{value}: {:?} vs {expect:?}",
            p.uv
        );
        let x = exact(&f, uv, e, S, Math::Guarded, ExactSearch::default());
        assert!(close(x, expect, 1e-9), "{value}");
        // Steep stops on the first layer at or below the field: exact for 0 and 0.25 and 0.5
        // with 4 layers, one layer late otherwise.
        let s = steep(&f, uv, e, S, 4, Math::Guarded);
        let k = ((1.0 - value) * 4.0).ceil() / 4.0;
        assert!(close(s.uv, uv + d * k, 1e-9), "{value}: {:?}", s.uv);
    }
}

#[test]
fn a_step_edge_is_found_where_the_ray_enters_the_ramp() {
    // High on texels 0..128 (u < 0.5), low beyond; bilinear filtering makes a one-texel ramp
    // from 1 at u_a = 127.5/256 down to 0 at u_b = 128.5/256.
    let f = wall(0, 128);
    let uv = DVec2::new(0.75, 0.5);
    let d = DVec2::new(-0.3, 0.0);
    let e = eye_for_offset(d);
    // Ray: u(t) = 0.75 − 0.3t at height 1 − t; in the ramp the field is 256·(u_b − u).
    let u_b = 128.5 / 256.0;
    let t_b = (0.75 - u_b) / 0.3;
    let t = (1.0 + 256.0 * 0.3 * t_b) / (1.0 + 256.0 * 0.3);
    let expect = uv + d * t;
    let x = exact(&f, uv, e, S, Math::Guarded, ExactSearch::default());
    assert!(close(x, expect, 1e-9), "{x:?} vs {expect:?}");
    for layers in [8, 15, 30, 64] {
        let delta = d.length() / f64::from(layers);
        let s = steep(&f, uv, e, S, layers, Math::Guarded);
        // Steep stops on the first layer past the hit: later than it by less than one step.
        let past = (s.uv - uv).length() - (expect - uv).length();
        assert!(
            (0.0..delta + 1e-12).contains(&past),
            "{layers}: {past} vs {delta}"
        );
        let p = occlusion(&f, uv, e, S, layers, Math::Guarded);
        assert!((p.uv - expect).length() <= delta, "{layers}");
    }
    // Looking the other way the ray never meets the wall in time and reaches the bottom.
    let away = eye_for_offset(DVec2::new(0.2, 0.0));
    let x = exact(&f, uv, away, S, Math::Guarded, ExactSearch::default());
    assert!(close(x, uv + DVec2::new(0.2, 0.0), 1e-9));
}

#[test]
fn more_layers_approach_the_exact_intersection() {
    let f = HeightField::from_fn(64, 64, |i, j| {
        let x = f64::from(i) / 64.0 * std::f64::consts::TAU;
        let y = f64::from(j) / 64.0 * std::f64::consts::TAU;
        0.5 + 0.25 * x.sin() * (2.0 * y).cos()
    });
    let e = eye_for_offset(DVec2::new(0.15, 0.1));
    let mut worst = Vec::new();
    for layers in [4, 16, 64, 256] {
        let mut w_steep: f64 = 0.0;
        let mut w_pom: f64 = 0.0;
        for k in 0..50 {
            let uv = DVec2::new(f64::from(k) * 0.0193, f64::from(k) * 0.0311);
            let x = exact(&f, uv, e, S, Math::Guarded, ExactSearch::default());
            w_steep = w_steep.max((steep(&f, uv, e, S, layers, Math::Guarded).uv - x).length());
            w_pom = w_pom.max((occlusion(&f, uv, e, S, layers, Math::Guarded).uv - x).length());
        }
        worst.push((w_steep, w_pom));
    }
    for pair in worst.windows(2) {
        assert!(pair[1].0 < pair[0].0 && pair[1].1 < pair[0].1, "{worst:?}");
    }
    for (s, p) in &worst {
        assert!(p <= s, "{worst:?}");
    }
}

#[test]
fn grazing_eye_offsets_are_bounded_only_when_guarded() {
    let low = HeightField::flat(8, 0.0);
    let uv = DVec2::new(0.5, 0.5);
    let grazing = DVec3::new(1.0, 0.0, 1e-9);
    let g = steep(&low, uv, grazing, S, 30, Math::Guarded);
    // At most the full offset with E.z at its limit, plus the one extra layer the cap allows.
    assert!((g.uv - uv).length() <= S / reference::EYE_Z_MIN * 31.0 / 30.0 + 1e-12);
    let t = steep(&low, uv, grazing, S, 30, Math::Thesis);
    assert!((t.uv - uv).length() > 1e6, "{:?}", t.uv);
    // E.z = 0 exactly: the thesis's step is infinite.
    let flat_on = DVec3::new(1.0, 0.0, 0.0);
    assert!(!parallax::layer_delta(flat_on, S, 30, Math::Thesis).is_finite());
    assert!(parallax::layer_delta(flat_on, S, 30, Math::Guarded).is_finite());
    // A zero eye vector (eye on the surface) has no direction; guarded it looks down the normal.
    let zero = DVec3::ZERO;
    assert_eq!(steep(&low, uv, zero, S, 30, Math::Guarded).uv, uv);
    assert!(!simple(&low, uv, zero, 0.04, Math::Thesis).is_finite());
    assert_eq!(simple(&low, uv, zero, 0.04, Math::Guarded), uv);
}

#[test]
fn shadows_on_a_flat_map_are_lit() {
    let f = HeightField::flat(8, 0.5);
    let uv = DVec2::new(0.3, 0.3);
    for l in [
        DVec3::new(1.0, 0.0, 1.0),
        DVec3::new(-0.3, 0.8, 0.2),
        DVec3::Z,
    ] {
        let r = raymarch(&f, uv, l, S, 30, Math::Guarded);
        assert_eq!(r.shadow, 1.0, "{l:?}");
        // Rising from 0.5 + step by step until the ray reaches 1.
        assert!(r.iterations <= 15, "{}", r.iterations);
        let lit = (1.0 + 0.22 * 4.88) * 0.45;
        assert!((soft(&f, uv, l, S, 1.0, Math::Guarded) - lit).abs() < 1e-12);
        assert!((soft(&f, uv, l, S, 1.0, Math::Thesis) - lit).abs() < 1e-12);
    }
}

#[test]
fn a_wall_between_the_fragment_and_the_light_shadows_it() {
    // A wall on u in [0.375, 0.5); the fragment at u = 0.75 on the floor.
    let f = wall(96, 128);
    let uv = DVec2::new(0.75, 0.5);
    // Toward the wall: the ray reaches u = 0.5 at depth 0.5 < 1, below the wall's top.
    let toward = light_for_offset(DVec2::new(-0.5, 0.0));
    assert_eq!(raymarch(&f, uv, toward, S, 30, Math::Guarded).shadow, 0.0);
    assert_eq!(soft(&f, uv, toward, S, 1.0, Math::Guarded), 0.0);
    // The thesis's soft shadow goes negative here (a darkening below black), the guard clamps.
    assert!(soft(&f, uv, toward, S, 1.0, Math::Thesis) < 0.0);
    // Away from it the ray climbs to 1 at u = 1.25 ≡ 0.25, before the wrapped wall at 0.375.
    let away = light_for_offset(DVec2::new(0.5, 0.0));
    assert_eq!(raymarch(&f, uv, away, S, 30, Math::Guarded).shadow, 1.0);
    assert!(soft(&f, uv, away, S, 1.0, Math::Guarded) > 0.9);
    // On top of the wall looking over its edge down to the floor, toward the light: every sample
    // is 1 below h0, the thesis brightens (shadow > 1) and the guard keeps it.
    let top = DVec2::new(0.45, 0.5);
    let bright = 0.45 * (1.0 + 1.22 * 4.88);
    for math in [Math::Guarded, Math::Thesis] {
        assert!((soft(&f, top, away, S, 1.0, math) - bright).abs() < 1e-12);
    }
}

#[test]
fn a_light_at_or_below_the_horizon_shadows() {
    let f = HeightField::flat(8, 0.5);
    let uv = DVec2::new(0.3, 0.3);
    for l in [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.3, -0.2, -0.5)] {
        let r = raymarch(&f, uv, l, S, 30, Math::Guarded);
        assert_eq!((r.shadow, r.iterations), (0.0, 0), "{l:?}");
        assert_eq!(soft(&f, uv, l, S, 1.0, Math::Guarded), 0.0, "{l:?}");
    }
    // A light on the surface itself (L = 0) has no direction: safe normalisation looks along the
    // normal, which counts as overhead, hence lit; the thesis's normalize(0) is NaN, every
    // sample is NaN and the max over them never rises from its start: an infinite shadow.
    assert_eq!(
        raymarch(&f, uv, DVec3::ZERO, S, 30, Math::Guarded).shadow,
        1.0
    );
    assert!(soft(&f, uv, DVec3::ZERO, S, 1.0, Math::Guarded) > 0.9);
    assert!(!soft(&f, uv, DVec3::ZERO, S, 1.0, Math::Thesis).is_finite());
}

/// GPU against CPU on the scenes' own height map: the texture coordinates the shaders computed
/// (read from the debug target) against the f64 reference fed the same `uv_in` and eye vector,
/// within the bounds stated and justified at `UvAgreement::within_bounds`.
#[test]
fn gpu_texture_coordinates_agree_with_the_reference() {
    use glperf_agent::reference::agreement;
    let ctx = context();
    let all = agreement::compare_all(&ctx, 128, 128).expect("renders");
    let mut per_scene = std::collections::BTreeMap::new();
    for (deg, a) in &all {
        println!("scene {} at {deg}°: {}", a.scene, agreement::describe(a));
        let parallax = a.parallax.expect("technique recorded");
        if let Err(why) = a.within_bounds(parallax) {
            panic!("scene {} at {deg}°: {why}", a.scene);
        }
        *per_scene.entry(a.scene).or_insert(0) += a.compared;
    }
    assert_eq!(per_scene.keys().copied().collect::<Vec<_>>(), [2, 3, 4]);
    for (scene, compared) in per_scene {
        assert!(
            compared > 10_000,
            "scene {scene}: only {compared} fragments compared"
        );
    }
    // The check can fail: a coordinate moved by a tenth of a layer is out of the steep bound.
    let off = agreement::UvAgreement {
        compared: 100,
        max_same_layer_texels: 0.05,
        ..agreement::UvAgreement::default()
    };
    assert!(off
        .within_bounds(glperf_agent::scene::Parallax::Steep)
        .is_err());
}
