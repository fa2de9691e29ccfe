//! Simple, steep and occlusion parallax mapping in f64, line by line as in the fragment shader,
//! and an accurate intersection of the same ray with the same height field.

use glam::{DVec2, DVec3};

use super::height::HeightField;
use super::{Math, EYE_SIGN, EYE_Z_MIN};

/// Where a parallax search ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// The parallax-corrected texture coordinate.
    pub uv: DVec2,
    /// How many times the search loop body ran.
    pub iterations: u32,
    /// The layer height the search stopped at (1 = top, 0 = bottom).
    pub layer_height: f64,
}

/// Per-layer texture-coordinate step of the steep and occlusion searches:
/// `delta = sign·E.xy · scale / (E.z · layers)`.
///
/// Guarded, `E` is normalised safely and `E.z` is raised to [`EYE_Z_MIN`] (the offset of a
/// fragment seen at grazing angles then stays at most `scale / EYE_Z_MIN` texture units instead
/// of growing without limit as `E.z → 0`). The thesis's formula divides by the raw `E.z`.
pub fn layer_delta(e: DVec3, height_scale: f64, layers: u32, math: Math) -> DVec2 {
    let n = f64::from(layers.max(1));
    let (xy, z) = match math {
        Math::Guarded => {
            let e = super::safe_normalize(e);
            (e.truncate(), e.z.max(EYE_Z_MIN))
        }
        Math::Thesis => (e.truncate(), e.z),
    };
    EYE_SIGN * xy * height_scale / (z * n)
}

/// Simple parallax mapping with offset limiting (Welsh 2004):
/// `uv' = uv + (h·s − s/2) · normalize(E).xy`, with the thesis's `s = 0.04` (bias 0.02) as the
/// scenes' default height scale. A raised texel is seen earlier along the ray, i.e. toward `E`.
pub fn simple(field: &HeightField, uv: DVec2, e: DVec3, height_scale: f64, math: Math) -> DVec2 {
    let h = field.sample(uv);
    let v = h * height_scale - 0.5 * height_scale;
    let dir = match math {
        Math::Guarded => super::safe_normalize(e),
        Math::Thesis => e.normalize(),
    };
    uv + v * dir.truncate()
}

/// The hard cap on the search loop, guarded, as in `shaders/lib/parallax.glsl`: `layers + 1`.
///
/// After `layers` steps the ray is at depth 1, where every height (≥ 0) stops it; the extra
/// iteration is reached only when `height -= step` accumulated in floating point leaves `height`
/// a hair above 0 (f32 at 15 layers: 4.5e-8; f64 at 15 and 30), and it then moves the coordinate
/// one layer past the full offset.
pub fn loop_cap(layers: u32) -> u32 {
    layers.max(1) + 1
}

/// Steep parallax mapping (McGuire 2005): walk down from height 1 in `layers` equal steps until
/// the height field is at or above the ray.
pub fn steep(
    field: &HeightField,
    uv: DVec2,
    e: DVec3,
    height_scale: f64,
    layers: u32,
    math: Math,
) -> Hit {
    let step = 1.0 / f64::from(layers.max(1));
    let delta = layer_delta(e, height_scale, layers, math);
    let cap = match math {
        Math::Guarded => loop_cap(layers),
        // The thesis's loop has no cap; this bound only keeps the reference itself finite and is
        // far above anything a terminating search reaches.
        Math::Thesis => 1_000_000,
    };
    let mut height = 1.0;
    let mut offset = uv;
    let mut h = field.sample(offset);
    let mut iterations = 0;
    while h < height && iterations < cap {
        height -= step;
        offset += delta;
        h = field.sample(offset);
        iterations += 1;
    }
    Hit {
        uv: offset,
        iterations,
        layer_height: height,
    }
}

/// Parallax occlusion mapping (Tatarchuk 2006): the steep search, then one step back and a
/// linear interpolation between the last two layers.
///
/// Guarded, the weight `w = h_cur / (h_cur − h_prev)` is taken as 0 when the denominator is
/// (nearly) zero and clamped to `[0, 1]`, so the result always lies between the two layers.
pub fn occlusion(
    field: &HeightField,
    uv: DVec2,
    e: DVec3,
    height_scale: f64,
    layers: u32,
    math: Math,
) -> Hit {
    let hit = steep(field, uv, e, height_scale, layers, math);
    let step = 1.0 / f64::from(layers.max(1));
    let delta = layer_delta(e, height_scale, layers, math);
    let prev = hit.uv - delta;
    let h_prev = field.sample(prev) - (hit.layer_height + step);
    let h_cur = field.sample(hit.uv) - hit.layer_height;
    let denom = h_cur - h_prev;
    let w = match math {
        Math::Guarded => {
            if denom.abs() > POM_DENOM_MIN {
                (h_cur / denom).clamp(0.0, 1.0)
            } else {
                0.0
            }
        }
        Math::Thesis => h_cur / denom,
    };
    Hit {
        uv: w * prev + (1.0 - w) * hit.uv,
        ..hit
    }
}

/// Below this magnitude the POM weight's denominator counts as zero (guarded).
pub const POM_DENOM_MIN: f64 = 1e-6;

/// How [`exact`] intersects: linear steps, then bisection of the bracketing step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExactSearch {
    pub linear_steps: u32,
    pub refinements: u32,
}

impl Default for ExactSearch {
    /// 2048 linear steps and 24 bisections: the bracket ends far below an f32 ulp of a texture
    /// coordinate.
    fn default() -> Self {
        Self {
            linear_steps: 2048,
            refinements: 24,
        }
    }
}

/// The first point where the ray from `(uv, height 1)` down to `(uv + D, height 0)`,
/// `D = layers · delta` (the full offset of the guarded search), meets the height field.
///
/// This is the problem every search above approximates; a layer search with the same `math`
/// differs from it only by its discretisation. Linear steps find the first bracket (so thin
/// features are not skipped unless thinner than a step), bisection refines it.
pub fn exact(
    field: &HeightField,
    uv: DVec2,
    e: DVec3,
    height_scale: f64,
    math: Math,
    search: ExactSearch,
) -> DVec2 {
    let full = layer_delta(e, height_scale, 1, math);
    let at = |t: f64| uv + full * t;
    // g(t) >= 0 once the field is at or above the ray at depth t.
    let g = |t: f64| field.sample(at(t)) - (1.0 - t);
    if g(0.0) >= 0.0 {
        return uv;
    }
    let n = f64::from(search.linear_steps.max(1));
    let mut lo = 0.0;
    let mut hi = 1.0;
    for k in 1..=search.linear_steps.max(1) {
        let t = f64::from(k) / n;
        if g(t) >= 0.0 {
            hi = t;
            break;
        }
        lo = t;
    }
    for _ in 0..search.refinements {
        let mid = 0.5 * (lo + hi);
        if g(mid) >= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    at(hi)
}
