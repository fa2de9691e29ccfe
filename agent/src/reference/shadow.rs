//! The two self-shadowing functions of the thesis in f64: a ray march toward the light, and the
//! seven-sample soft shadow read from the height map.

use glam::{DVec2, DVec3};

use super::height::HeightField;
use super::LZ_MIN;
use super::{Math, LIGHT_SIGN, LIGHT_Z_MIN};

/// Result of [`raymarch`]: 1 = lit, 0 = in shadow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowHit {
    pub shadow: f64,
    pub iterations: u32,
}

/// Ray-marched self-shadow (thesis §5.4.7.1): from `uv` step toward the light,
/// `ldelta = sign·L.xy · scale / (L.z · steps)`, starting at `h(uv) + step` and rising by `step`
/// while the field stays below the ray and the ray stays below 1; lit if the ray escaped.
///
/// Guarded, a light at or below the surface's horizon (`L.z ≤ 0` after a safe normalisation) is
/// a shadow outright, `L.z` is raised to [`LZ_MIN`] in the division and the loop is capped at
/// `steps + 1` iterations. The thesis's formula divides by `L.z` as it comes, so a light on the
/// plane gives an infinite step.
pub fn raymarch(
    field: &HeightField,
    uv: DVec2,
    l: DVec3,
    height_scale: f64,
    steps: u32,
    math: Math,
) -> ShadowHit {
    let n = steps.max(1);
    let step = 1.0 / f64::from(n);
    let (l, cap) = match math {
        Math::Guarded => {
            let l = super::safe_normalize(l);
            if l.z <= LIGHT_Z_MIN {
                return ShadowHit {
                    shadow: 0.0,
                    iterations: 0,
                };
            }
            (l.truncate().extend(l.z.max(LZ_MIN)), n + 1)
        }
        // The thesis's loop ends by itself once the ray reaches 1 (at most `steps` rises).
        Math::Thesis => (l.normalize(), u32::MAX),
    };
    let ldelta = LIGHT_SIGN * l.truncate() * height_scale / (l.z * f64::from(n));
    let mut offset = uv;
    let mut h = field.sample(offset);
    let mut height = h + step;
    let mut iterations = 0;
    while h < height && height < 1.0 && iterations < cap {
        height += step;
        offset += ldelta;
        h = field.sample(offset);
        iterations += 1;
    }
    ShadowHit {
        shadow: if h < height { 1.0 } else { 0.0 },
        iterations,
    }
}

/// Sample positions `t_k` and weights `m_k` of the soft shadow (Tatarchuk 2006, softening 1).
pub const SOFT_T: [f64; 7] = [0.88, 0.77, 0.66, 0.55, 0.44, 0.33, 0.22];
pub const SOFT_M: [f64; 7] = [4.22, 4.33, 4.44, 4.55, 4.66, 4.77, 4.88];

/// Height-map soft shadow (thesis §5.4.7.2): with `r = sign·L.xy · scale` and `h0 = h(uv)`,
/// `s_k = (h(uv + r·t_k·4) − h0 − t_k)·m_k·softening` and `shadow = (1 − max_k s_k)·0.45`
/// (softening 1 in every scene).
///
/// Guarded, a light at or below the horizon gives 0 and the result is never negative (the
/// thesis's formula goes below 0 behind an occluder, i.e. negative light). Above 1 is kept, as
/// in the thesis: texels looking down a slope toward the light are brightened, by at most
/// `0.45·(1 + 1.88·4.88)`. On a flat map it gives `(1 + 0.22·4.88)·0.45 ≈ 0.93` either way.
/// `L` is used normalised (safely, guarded).
pub fn soft(
    field: &HeightField,
    uv: DVec2,
    l: DVec3,
    height_scale: f64,
    softening: f64,
    math: Math,
) -> f64 {
    let l = match math {
        Math::Guarded => {
            let l = super::safe_normalize(l);
            if l.z <= LIGHT_Z_MIN {
                return 0.0;
            }
            l
        }
        Math::Thesis => l.normalize(),
    };
    let r = LIGHT_SIGN * l.truncate() * height_scale;
    let h0 = field.sample(uv);
    let mut worst = f64::NEG_INFINITY;
    for (t, m) in SOFT_T.iter().zip(SOFT_M) {
        let s = (field.sample(uv + r * *t * 4.0) - h0 - t) * m * softening;
        worst = worst.max(s);
    }
    let shadow = (1.0 - worst) * 0.45;
    match math {
        Math::Guarded => shadow.max(0.0),
        Math::Thesis => shadow,
    }
}
