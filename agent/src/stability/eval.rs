//! Reads one rendered extreme case (colour + the two debug attachments) and decides whether it is
//! finite and bounded. Pure: works on the read-back buffers, so it is tested without GL.

use crate::scene::{Features, Parallax, Shadow};

/// Largest colour channel value accepted (the guarded shaders clamp to 1; the thesis's sum of 8
/// lights with attenuation ≤ 1 and a specular term stays far below this).
pub const COLOR_MAX: f32 = 64.0;

/// What a case may produce, from the features the program was compiled with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub parallax: Parallax,
    /// Compiled layer count of the steep/POM search.
    pub layers: u32,
    pub height_scale: f64,
    /// Hard cap on any loop's iteration count for one fragment.
    pub iteration_cap: u32,
    /// Height-map width in texels (offsets are reported in texels of it).
    pub texture_size: u32,
}

impl Limits {
    pub fn new(features: &Features, height_scale: f64, texture_size: u32) -> Self {
        let search = match features.parallax {
            Parallax::None => 0,
            Parallax::Simple => 1,
            Parallax::Steep | Parallax::Occlusion => {
                crate::reference::parallax::loop_cap(features.layers)
            }
        };
        let shadow = match features.shadow {
            Shadow::None => 0,
            Shadow::RayMarch => features.shadow_steps.max(1) + 1,
            Shadow::HeightMap => 7,
        };
        Self {
            parallax: features.parallax,
            layers: features.layers,
            height_scale,
            iteration_cap: search.max(shadow),
            texture_size,
        }
    }

    /// The largest texture-coordinate offset the guarded formulas allow for a fragment with this
    /// normalised tangent-space eye vector.
    ///
    /// Steep/POM: the full offset `s·|E.xy| / max(E.z, EZ_MIN)`, times `(n+1)/n` because the
    /// guarded loop may take one step past the bottom when `height` rounds to a hair above 0.
    /// Simple: `(h·s − s/2)·E.xy` with `h ∈ [0, 1]`, i.e. `s/2·|E.xy|`. None: 0.
    pub fn offset_bound(&self, e: [f32; 3]) -> f64 {
        let (x, y, z) = (f64::from(e[0]), f64::from(e[1]), f64::from(e[2]));
        let xy = (x * x + y * y).sqrt();
        match self.parallax {
            Parallax::None => 0.0,
            Parallax::Simple => 0.5 * self.height_scale * xy,
            Parallax::Steep | Parallax::Occlusion => {
                let n = f64::from(self.layers.max(1));
                self.height_scale * xy / z.max(crate::reference::EYE_Z_MIN) * (n + 1.0) / n
            }
        }
    }

    /// The bound over every eye direction, in texels: what the table states.
    pub fn offset_bound_texels(&self) -> f64 {
        let worst = match self.parallax {
            Parallax::None => 0.0,
            Parallax::Simple => 0.5 * self.height_scale,
            Parallax::Steep | Parallax::Occlusion => {
                // |E.xy| → 1 while the divisor stays at EZ_MIN as E.z → 0.
                let n = f64::from(self.layers.max(1));
                self.height_scale / crate::reference::EYE_Z_MIN * (n + 1.0) / n
            }
        };
        worst * f64::from(self.texture_size)
    }
}

/// What one case produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Pixels written by a fragment.
    pub covered: u64,
    /// Pixels with a NaN or ±Inf in the colour or in a debug channel.
    pub nonfinite: u64,
    /// Pixels whose colour is finite but outside `[0, COLOR_MAX]`.
    pub out_of_range: u64,
    /// Largest finite `|uv_out − uv_in|`, texels.
    pub max_offset_texels: f64,
    /// Fragments whose offset exceeds [`Limits::offset_bound`].
    pub offset_violations: u64,
    /// Offset of the worst violation relative to its bound.
    pub worst_offset_ratio: f64,
    pub max_iterations: u32,
    /// Smallest tangent-space `E.z` of a covered fragment (how grazing the case really got).
    pub min_eye_z: f64,
    /// In a case whose lights are all at or below the horizon, with a self-shadowing scene:
    /// pixels brighter than [`DARK_MAX`] (lit through the surface).
    pub lit_below_horizon: u64,
}

/// Brightest channel that still counts as black: one 8-bit step.
pub const DARK_MAX: f32 = 1.0 / 255.0;

/// Counts the pixels of `color` (RGBA f32) brighter than [`DARK_MAX`]; NaN counts as lit.
pub fn lit_pixels(color: &[f32], eye: &[f32]) -> u64 {
    color
        .chunks_exact(4)
        .zip(eye.chunks_exact(4))
        .filter(|(c, e)| !is_background(e) && c[..3].iter().any(|v| v.is_nan() || *v > DARK_MAX))
        .count() as u64
}

impl Stats {
    pub fn passed(&self, limits: &Limits) -> bool {
        self.nonfinite == 0
            && self.out_of_range == 0
            && self.offset_violations == 0
            && self.max_iterations <= limits.iteration_cap
            && self.lit_below_horizon == 0
    }

    /// Why a case failed, in words (`None` when it passed).
    pub fn failure(&self, limits: &Limits) -> Option<String> {
        let mut why = Vec::new();
        if self.nonfinite > 0 {
            why.push(format!("{} non-finite pixels", self.nonfinite));
        }
        if self.out_of_range > 0 {
            why.push(format!(
                "{} pixels outside [0, {COLOR_MAX}]",
                self.out_of_range
            ));
        }
        if self.offset_violations > 0 {
            why.push(format!(
                "{} offsets above their bound (worst {:.3}× it)",
                self.offset_violations, self.worst_offset_ratio
            ));
        }
        if self.max_iterations > limits.iteration_cap {
            why.push(format!(
                "{} loop iterations > cap {}",
                self.max_iterations, limits.iteration_cap
            ));
        }
        if self.lit_below_horizon > 0 {
            why.push(format!(
                "{} pixels lit by lights at or below the horizon",
                self.lit_below_horizon
            ));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

pub use crate::scene::renderer::is_background;

/// Spacing of f32 values near `x`: the rounding a texture coordinate of that size carries.
fn ulp(x: f64) -> f64 {
    let x = x.abs().max(1.0) as f32;
    f64::from(f32::from_bits(x.to_bits() + 1) - x)
}

/// Scans one frame: `color`, `uv` and `eye` are RGBA f32 buffers of equal length.
pub fn evaluate(color: &[f32], uv: &[f32], eye: &[f32], limits: &Limits) -> Stats {
    let mut s = Stats {
        min_eye_z: 1.0,
        ..Stats::default()
    };
    let texels = f64::from(limits.texture_size);
    // Each layer step adds up to half an ulp to the coordinate; allow a few ulps per step.
    let steps = f64::from(limits.iteration_cap.max(1) + 2);
    for ((c, d), e) in color
        .chunks_exact(4)
        .zip(uv.chunks_exact(4))
        .zip(eye.chunks_exact(4))
    {
        if is_background(e) {
            continue;
        }
        s.covered += 1;
        let finite = c.iter().chain(d).chain(e).all(|v| v.is_finite());
        if !finite {
            s.nonfinite += 1;
        } else if c[..3].iter().any(|&v| !(0.0..=COLOR_MAX).contains(&v)) {
            s.out_of_range += 1;
        }
        if e[2].is_finite() {
            s.min_eye_z = s.min_eye_z.min(f64::from(e[2]));
        }
        if e[3].is_finite() && e[3] >= 0.0 {
            s.max_iterations = s.max_iterations.max(e[3].round() as u32);
        }
        if d.iter().all(|v| v.is_finite()) {
            let dx = f64::from(d[2]) - f64::from(d[0]);
            let dy = f64::from(d[3]) - f64::from(d[1]);
            let off = (dx * dx + dy * dy).sqrt();
            s.max_offset_texels = s.max_offset_texels.max(off * texels);
            if e[..3].iter().all(|v| v.is_finite()) {
                let mag = f64::from(d[0].abs().max(d[1].abs()));
                let bound = limits.offset_bound([e[0], e[1], e[2]]) * (1.0 + 1e-4)
                    + 4.0 * steps * ulp(mag + 1.0);
                if off > bound {
                    s.offset_violations += 1;
                    let ratio = off / bound.max(1e-30);
                    s.worst_offset_ratio = s.worst_offset_ratio.max(ratio);
                }
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::renderer::DEBUG_BACKGROUND;

    fn pom(layers: u32) -> Limits {
        Limits {
            parallax: Parallax::Occlusion,
            layers,
            height_scale: 0.04,
            iteration_cap: layers + 1,
            texture_size: 512,
        }
    }

    #[test]
    fn background_pixels_are_skipped() {
        let bg = [DEBUG_BACKGROUND; 4];
        let s = evaluate(&[f32::NAN; 4], &bg, &bg, &pom(30));
        assert_eq!(s.covered, 0);
        assert!(s.passed(&pom(30)));
    }

    #[test]
    fn finite_in_range_bounded_passes() {
        let l = pom(30);
        let e = [0.6, 0.0, 0.8];
        // Full offset s·0.6/0.8 = 0.03 → 15.36 texels; the pixel moved 0.02.
        let s = evaluate(
            &[0.5, 0.2, 1.0, 1.0],
            &[0.1, 0.1, 0.08, 0.1],
            &[e[0], e[1], e[2], 30.0],
            &l,
        );
        assert!(s.passed(&l), "{s:?}");
        assert_eq!(s.covered, 1);
        assert!((s.max_offset_texels - 0.02 * 512.0).abs() < 1e-3);
        assert_eq!(s.max_iterations, 30);
        assert!((s.min_eye_z - 0.8).abs() < 1e-6);
    }

    #[test]
    fn each_failure_is_caught() {
        let l = pom(30);
        let e = [0.6, 0.0, 0.8, 3.0];
        let ok_uv = [0.1, 0.1, 0.1, 0.1];
        let nan = evaluate(&[f32::NAN, 0.0, 0.0, 1.0], &ok_uv, &e, &l);
        assert_eq!(nan.nonfinite, 1);
        let inf_uv = evaluate(&[0.0; 4], &[0.1, 0.1, f32::INFINITY, 0.1], &e, &l);
        assert_eq!(inf_uv.nonfinite, 1);
        let neg = evaluate(&[-0.1, 0.0, 0.0, 1.0], &ok_uv, &e, &l);
        assert_eq!(neg.out_of_range, 1);
        let big = evaluate(&[65.0, 0.0, 0.0, 1.0], &ok_uv, &e, &l);
        assert_eq!(big.out_of_range, 1);
        // 0.04 moved where at most 0.03·31/30 is allowed.
        let far = evaluate(&[0.0; 4], &[0.1, 0.1, 0.14, 0.1], &e, &l);
        assert_eq!(far.offset_violations, 1);
        assert!(far.failure(&l).is_some_and(|w| w.contains("offsets")));
        let long = evaluate(&[0.0; 4], &ok_uv, &[0.6, 0.0, 0.8, 32.0], &l);
        assert!(!long.passed(&l));
        let through = Stats {
            lit_below_horizon: 2,
            ..Stats::default()
        };
        for s in [nan, inf_uv, neg, big, far, long, through] {
            assert!(!s.passed(&l));
        }
        let bg = [DEBUG_BACKGROUND; 4];
        let eyes = [
            [0.0, 0.0, 1.0, 1.0],
            bg,
            [0.0, 0.0, 1.0, 1.0],
            [0.0, 0.0, 1.0, 1.0],
        ]
        .concat();
        let colors = [
            [0.0, 0.0, 0.0, 1.0],
            [1.0; 4],
            [0.0, 0.5, 0.0, 1.0],
            [f32::NAN; 4],
        ]
        .concat();
        assert_eq!(lit_pixels(&colors, &eyes), 2);
    }

    #[test]
    fn grazing_bound_uses_the_clamped_eye_z() {
        let l = pom(30);
        let grazing = [0.9999, 0.0, 0.001];
        let b = l.offset_bound(grazing);
        assert!((b - 0.04 * 0.9999 / 0.05 * 31.0 / 30.0).abs() < 1e-6);
        assert!(b * 512.0 <= l.offset_bound_texels() + 1e-9);
    }
}
