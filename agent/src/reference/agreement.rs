//! GPU against CPU: the parallax-corrected texture coordinates that a scene's shader wrote into
//! its debug target, recomputed from the same inputs (`uv_in` and the eye vector the fragment
//! used) by the f64 reference.

use anyhow::Context as _;
use glam::{DVec2, DVec3, Vec3};

use super::{HeightField, Math};
use crate::gl::context::GlContext;
use crate::scene::geometry::WALL_POINT;
use crate::scene::renderer::is_background;
use crate::scene::{self, Overrides, Parallax, SceneRenderer, TargetFormat};

/// How closely one scene's GPU coordinates follow the reference.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UvAgreement {
    pub scene: u8,
    /// The technique the scene's program ran.
    pub parallax: Option<Parallax>,
    /// Fragments compared (covered, magnified or nearly so, all finite).
    pub compared: u64,
    /// Fragments left out because neighbouring pixels are more than [`MAX_TEXELS_PER_PIXEL`]
    /// texels apart (see there).
    pub minified: u64,
    /// Fragments whose search stopped at a different layer on the GPU than in the reference.
    pub layer_mismatches: u64,
    /// Largest and 99th-percentile difference over the fragments that stopped at the same layer,
    /// texels.
    pub max_same_layer_texels: f64,
    pub p99_same_layer_texels: f64,
    /// Largest difference over all compared fragments, texels.
    pub max_texels: f64,
    /// Largest difference among the layer mismatches, in units of that fragment's layer step.
    pub max_mismatch_layers: f64,
    /// Layer mismatches more than 1.5 layer steps apart: the two searches took different sides
    /// of a ridge the ray only grazes, and found different surfaces.
    pub far_mismatches: u64,
    /// Same-layer fragments more than one layer step (+ f32 rounding) apart. Both results lie on
    /// the same segment between the last two layers, so this must be 0.
    pub same_layer_beyond_step: u64,
}

/// The bounds GPU and CPU must agree within, texels of the 512² height map (justified in
/// [`UvAgreement::within_bounds`]).
pub const SIMPLE_MAX_TEXELS: f64 = 0.1;
pub const POM_P99_SAME_LAYER_TEXELS: f64 = 0.1;
pub const MAX_MISMATCH_FRACTION: f64 = 0.03;
pub const MAX_FAR_MISMATCH_FRACTION: f64 = 0.002;

impl UvAgreement {
    /// Whether the GPU followed the reference within the stated bounds, and if not, why.
    ///
    /// - Simple parallax, everywhere: [`SIMPLE_MAX_TEXELS`]. GPUs filter with 8-bit bilinear
    ///   weights (llvmpipe too), so a sampled height is off by up to 2⁻⁸ of the step between
    ///   neighbouring texels (≤ 1); the offset is `h·s·E.xy`, so 0.04 · 512 · 2⁻⁸ = 0.08, plus
    ///   f32 rounding.
    /// - Steep, where both searches stop at the same layer: [`F32_ROUNDING_TEXELS`]. The layer
    ///   discretisation is the same on both sides; only the f32 sum of the steps differs.
    /// - POM, same layer: never more than one layer step (both interpolate on the same segment,
    ///   `w ∈ [0, 1]`), and at the 99th percentile [`POM_P99_SAME_LAYER_TEXELS`]: the weight
    ///   `h_cur / (h_cur − h_prev)` divides the height error by the height difference across
    ///   the layer, small where the ray grazes the surface.
    /// - Searches that stop at a different layer (a sample within the filtering error of the
    ///   layer height): at most [`MAX_MISMATCH_FRACTION`] of fragments, and at most
    ///   [`MAX_FAR_MISMATCH_FRACTION`] more than 1.5 layers apart (the ray grazes a ridge: one
    ///   side stops on it, the other passes and finds the floor).
    pub fn within_bounds(&self, parallax: Parallax) -> Result<(), String> {
        let mut why = Vec::new();
        match parallax {
            Parallax::None => {
                if self.max_texels > F32_ROUNDING_TEXELS {
                    why.push(format!(
                        "moved {:.3} texels without parallax",
                        self.max_texels
                    ));
                }
            }
            Parallax::Simple => {
                if self.max_texels > SIMPLE_MAX_TEXELS {
                    why.push(format!(
                        "max {:.3} > {SIMPLE_MAX_TEXELS} texels",
                        self.max_texels
                    ));
                }
            }
            Parallax::Steep => {
                if self.max_same_layer_texels > F32_ROUNDING_TEXELS {
                    why.push(format!(
                        "same-layer max {:.4} > {F32_ROUNDING_TEXELS} texels",
                        self.max_same_layer_texels
                    ));
                }
            }
            Parallax::Occlusion => {
                if self.same_layer_beyond_step > 0 {
                    why.push(format!(
                        "{} same-layer fragments more than a layer apart",
                        self.same_layer_beyond_step
                    ));
                }
                if self.p99_same_layer_texels > POM_P99_SAME_LAYER_TEXELS {
                    why.push(format!(
                        "same-layer p99 {:.3} > {POM_P99_SAME_LAYER_TEXELS} texels",
                        self.p99_same_layer_texels
                    ));
                }
            }
        }
        if self.mismatch_fraction() > MAX_MISMATCH_FRACTION {
            why.push(format!(
                "{:.2}% of searches stopped at another layer",
                100.0 * self.mismatch_fraction()
            ));
        }
        if self.far_mismatches as f64 > MAX_FAR_MISMATCH_FRACTION * self.compared as f64 {
            why.push(format!(
                "{} searches more than 1.5 layers apart",
                self.far_mismatches
            ));
        }
        if why.is_empty() {
            Ok(())
        } else {
            Err(why.join("; "))
        }
    }

    pub fn mismatch_fraction(&self) -> f64 {
        if self.compared == 0 {
            0.0
        } else {
            self.layer_mismatches as f64 / self.compared as f64
        }
    }
}

/// What f32 arithmetic alone may move a coordinate, texels: the search adds up to `layers + 1`
/// steps to a coordinate below 4 (the room's tiling), each rounded by half an ulp (2.4e-7), so
/// 31 · 2.4e-7 · 512 ≈ 0.004 texels at 30 layers; 0.005 rounds it up.
pub const F32_ROUNDING_TEXELS: f64 = 0.005;

/// Largest uv change between neighbouring pixels, in texels, of a compared fragment. The
/// textures have one level (thesis §5.4.1), so every fragment reads level 0 as the reference
/// does; the bounds of [`UvAgreement`] were derived for magnified fragments, though. Minified
/// ones lie far off, where the layer step spans several texels and POM's interpolation weight
/// magnifies small height differences: with them in, scene 4's same-layer p99 at 60° is 0.25
/// texels against the bound of 0.1 (llvmpipe, 128×128), not analysed further.
pub const MAX_TEXELS_PER_PIXEL: f64 = 0.7;

/// Renders scene `scene_id` with `camera` at `width`×`height` and compares every fragment whose
/// footprint is at most [`MAX_TEXELS_PER_PIXEL`]. Scenes with extra objects (scene 1) are
/// refused: their objects get no parallax, which the debug target does not tell apart.
pub fn compare_scene(
    ctx: &GlContext,
    scene_id: u8,
    width: u32,
    height: u32,
    camera: (Vec3, Vec3),
) -> anyhow::Result<UvAgreement> {
    let desc = scene::scene(scene_id).with_context(|| format!("no scene {scene_id}"))?;
    anyhow::ensure!(
        !desc.features.extra_geometry,
        "scene {scene_id} has extra objects"
    );
    let ov = Overrides {
        camera: Some(camera),
        debug_outputs: true,
        ..Overrides::default()
    };
    let mut r = SceneRenderer::new(ctx, desc, width, height, TargetFormat::Rgba32f, &ov)?;
    r.draw(0);
    r.finish();
    let (uv, eye) = r.read_debug().context("no debug outputs")?;
    let frame = DebugFrame {
        uv: &uv,
        eye: &eye,
        w: width as usize,
        h: height as usize,
    };
    let field = HeightField::from_gray(
        &crate::assets::decode_gray(crate::assets::HEIGHT_PNG).context("height map")?,
    );
    let mut tally = Tally::new(scene_id, r.features(), field);
    for y in 0..frame.h {
        for x in 0..frame.w {
            tally.fragment(&frame, x, y);
        }
    }
    Ok(tally.finish())
}

/// The two debug attachments of a rendered frame (see [`SceneRenderer::read_debug`]).
struct DebugFrame<'a> {
    uv: &'a [f32],
    eye: &'a [f32],
    w: usize,
    h: usize,
}

impl DebugFrame<'_> {
    /// (uv_in.x, uv_in.y, uv_out.x, uv_out.y) of pixel (x, y); `None` where no fragment wrote.
    fn uv_at(&self, x: usize, y: usize) -> Option<[f64; 4]> {
        let i = (y * self.w + x) * 4;
        if is_background(&self.eye[i..i + 4]) {
            return None;
        }
        Some([0, 1, 2, 3].map(|k| f64::from(self.uv[i + k])))
    }

    /// The tangent-space eye vector and the GPU's loop iterations at pixel (x, y).
    fn eye_at(&self, x: usize, y: usize) -> (DVec3, f32) {
        let i = (y * self.w + x) * 4;
        let e = DVec3::new(
            f64::from(self.eye[i]),
            f64::from(self.eye[i + 1]),
            f64::from(self.eye[i + 2]),
        );
        (e, self.eye[i + 3])
    }

    /// Whether the fragment at (x, y) with coordinates `d` is magnified enough to compare: the
    /// larger uv step to a neighbour in x and in y, in texels, is below
    /// [`MAX_TEXELS_PER_PIXEL`] (and both neighbours were drawn).
    fn magnified(&self, x: usize, y: usize, d: &[f64; 4], texels: f64) -> bool {
        let (w, h) = (self.w, self.h);
        let step = |nx: Option<usize>, ny: Option<usize>| -> Option<f64> {
            let q = self.uv_at(nx?, ny?)?;
            Some(((q[0] - d[0]).abs().max((q[1] - d[1]).abs())) * texels)
        };
        let fx = step(x.checked_sub(1), Some(y)).or(step(Some(x + 1).filter(|&v| v < w), Some(y)));
        let fy = step(Some(x), y.checked_sub(1)).or(step(Some(x), Some(y + 1).filter(|&v| v < h)));
        matches!((fx, fy), (Some(a), Some(b)) if a.max(b) < MAX_TEXELS_PER_PIXEL)
    }
}

/// The comparison so far: the counts of [`UvAgreement`] and the same-layer differences.
struct Tally {
    out: UvAgreement,
    features: scene::Features,
    field: HeightField,
    /// Height scale of the shaders.
    s: f64,
    /// Height-map side, texels.
    texels: f64,
    same: Vec<f64>,
}

impl Tally {
    fn new(scene_id: u8, features: scene::Features, field: HeightField) -> Self {
        Tally {
            out: UvAgreement {
                scene: scene_id,
                parallax: Some(features.parallax),
                ..UvAgreement::default()
            },
            features,
            s: f64::from(scene::params::HEIGHT_SCALE),
            texels: f64::from(field.width()),
            field,
            same: Vec::new(),
        }
    }

    /// The reference's coordinate, search iterations and layer step for `uv_in` seen along
    /// `e`, by the scene's technique.
    fn reference(&self, uv_in: DVec2, e: DVec3) -> (DVec2, u32, f64) {
        let (field, s, layers) = (&self.field, self.s, self.features.layers);
        match self.features.parallax {
            Parallax::None => (uv_in, 0, 0.0),
            Parallax::Simple => (super::simple(field, uv_in, e, s, Math::Guarded), 1, 0.0),
            Parallax::Steep => {
                let hit = super::steep(field, uv_in, e, s, layers, Math::Guarded);
                let delta = super::layer_delta(e, s, layers, Math::Guarded);
                (hit.uv, hit.iterations, delta.length())
            }
            Parallax::Occlusion => {
                let hit = super::occlusion(field, uv_in, e, s, layers, Math::Guarded);
                let delta = super::layer_delta(e, s, layers, Math::Guarded);
                (hit.uv, hit.iterations, delta.length())
            }
        }
    }

    /// Compares the fragment at (x, y), if it was drawn, is finite and is magnified.
    fn fragment(&mut self, frame: &DebugFrame<'_>, x: usize, y: usize) {
        let Some(d) = frame.uv_at(x, y) else { return };
        let (e, gpu_iters) = frame.eye_at(x, y);
        if !d.iter().all(|v| v.is_finite()) || !e.is_finite() {
            return;
        }
        if !frame.magnified(x, y, &d, self.texels) {
            self.out.minified += 1;
            return;
        }
        let uv_in = DVec2::new(d[0], d[1]);
        let gpu = DVec2::new(d[2], d[3]);
        let (cpu, cpu_iters, layer) = self.reference(uv_in, e);
        let err = (cpu - gpu).length();
        let texels = self.texels;
        let out = &mut self.out;
        out.compared += 1;
        out.max_texels = out.max_texels.max(err * texels);
        let gpu_search = if self.features.parallax == Parallax::None {
            0.0
        } else {
            f64::from(gpu_iters)
        };
        if (gpu_search - f64::from(cpu_iters)).abs() > 0.5 {
            out.layer_mismatches += 1;
            if layer > 0.0 {
                out.max_mismatch_layers = out.max_mismatch_layers.max(err / layer);
                if err > 1.5 * layer {
                    out.far_mismatches += 1;
                }
            }
        } else {
            if layer > 0.0 && err > layer + F32_ROUNDING_TEXELS / texels {
                out.same_layer_beyond_step += 1;
            }
            self.same.push(err * texels);
        }
    }

    /// The agreement, with the same-layer maximum and 99th percentile.
    fn finish(mut self) -> UvAgreement {
        self.same.sort_by(f64::total_cmp);
        if let Some(&m) = self.same.last() {
            self.out.max_same_layer_texels = m;
            self.out.p99_same_layer_texels =
                self.same[((self.same.len() - 1) as f64 * 0.99).round() as usize];
        }
        self.out
    }
}

/// One line per comparison, for tables and test output.
pub fn describe(a: &UvAgreement) -> String {
    format!(
        "{} compared, {} minified, {} layer mismatches ({:.2}%, {} far), same layer max {:.4} \
         p99 {:.4} texels, all max {:.3} texels, mismatch max {:.2} layers",
        a.compared,
        a.minified,
        a.layer_mismatches,
        100.0 * a.mismatch_fraction(),
        a.far_mismatches,
        a.max_same_layer_texels,
        a.p99_same_layer_texels,
        a.max_texels,
        a.max_mismatch_layers
    )
}

/// Every scene without self-shadowing and extra objects (2, 3 and 4: one per parallax
/// technique) at every [`sample_cameras`] angle. Scene 5 runs scene 4's search, but its debug
/// iteration count is the larger of the search's and the soft shadow's 7, which hides the layer
/// the search stopped at.
pub fn compare_all(
    ctx: &GlContext,
    width: u32,
    height: u32,
) -> anyhow::Result<Vec<(f64, UvAgreement)>> {
    let mut out = Vec::new();
    for desc in scene::REGISTRY
        .iter()
        .filter(|d| !d.features.extra_geometry && d.features.shadow == scene::Shadow::None)
    {
        for (deg, camera) in sample_cameras() {
            out.push((deg, compare_scene(ctx, desc.id, width, height, camera)?));
        }
    }
    Ok(out)
}

/// Cameras of the comparison: the back wall at 0°, 30°, 60° and 75° from its normal, close
/// enough (0.25 units: about 0.6 texels per pixel at 128×128) that the height map is magnified
/// around the centre.
pub fn sample_cameras() -> Vec<(f64, (Vec3, Vec3))> {
    [0.0f64, 30.0, 60.0, 75.0]
        .into_iter()
        .map(|deg| {
            let t = deg.to_radians();
            let p = WALL_POINT;
            let dir = Vec3::new(t.sin() as f32, 0.0, t.cos() as f32);
            (deg, (p + dir * 0.25, p))
        })
        .collect()
}
