//! f64 CPU reference of the parallax and self-shadowing functions of the shaders.
//!
//! Each function follows its GLSL counterpart line by line (same loop structure, same order of
//! operations, same guards when [`Math::Guarded`]) but in f64, so that a GPU result can be
//! compared with it and any difference traced to the GPU's f32 arithmetic and texture filtering,
//! never to a different algorithm. [`parallax::exact`] is the accurate intersection that the
//! layer searches approximate; the quality sweep and the tests measure the searches against it.
//!
//! Vectors are in tangent space `(T, B, N)`: `E` points from the surface to the eye, `L` from the
//! surface to the light; neither needs to be normalised.

pub mod agreement;
pub mod height;
pub mod parallax;
pub mod shadow;

use glam::{DVec2, DVec3};

pub use height::HeightField;
pub use parallax::{exact, layer_delta, occlusion, simple, steep, ExactSearch, Hit};
pub use shadow::{raymarch, soft, ShadowHit};

/// Which formulas to follow: the shaders' `SAFE_MATH 1` guards, or the thesis's as printed
/// (`SAFE_MATH 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Math {
    Guarded,
    Thesis,
}

/// Sign applied to `E.xy` in the search step. The thesis writes `vec2(-E.x, E.y)` for its own
/// tangent basis; ours (`u` along `T`, `v` along `B = N × T`, see the scene geometry) moves the
/// texture coordinate away from the eye in both components, i.e. along `−E.xy`.
pub const EYE_SIGN: DVec2 = DVec2::new(-1.0, -1.0);
/// Sign applied to `L.xy` in the shadow step: toward the light, i.e. along `+L.xy` (the
/// thesis's `vec2(L.x, -L.y)` again belongs to its flipped-v basis).
pub const LIGHT_SIGN: DVec2 = DVec2::new(1.0, 1.0);

/// Smallest tangent-space `E.z` of the normalised eye vector the guarded search divides by
/// (`EZ_MIN` of the shaders).
pub const EYE_Z_MIN: f64 = crate::scene::params::EZ_MIN as f64;
/// Smallest `L.z` the guarded shadow march divides by (`LZ_MIN` of the shaders).
pub const LZ_MIN: f64 = crate::scene::params::LZ_MIN as f64;
/// A light whose normalised tangent-space `L.z` is at most this is at or below the horizon.
pub const LIGHT_Z_MIN: f64 = 0.0;

/// Below this length a vector has no direction and [`safe_normalize`] returns the normal, as
/// `safe_normalize` in `shaders/lib/common.glsl`.
pub const NORMALIZE_EPS: f64 = 1e-6;

/// Normalises `v`, or answers the surface normal `(0, 0, 1)` when `v` is (nearly) zero or not
/// finite: a light on the surface or an eye in it then looks straight down the normal instead of
/// producing NaN.
pub fn safe_normalize(v: DVec3) -> DVec3 {
    let len = v.length();
    if len.is_finite() && len > NORMALIZE_EPS {
        v / len
    } else {
        DVec3::Z
    }
}
