//! Every constant that decides the pixels, in one place: lights, attenuation, material, height
//! scale, the safe-math limits and the camera. They go into [`super::suite_version`] through
//! [`describe`] and into the shaders as `#define`s ([`super::shader`]).
//!
//! Lights and camera are functions of the frame index only (never of wall time), so every
//! machine renders the same frame sequence.
//!
//! Where the thesis gives a value it is used (8 lights, 0.15 rad per frame, radius 4, the
//! 10-unit room, simple parallax 0.04 / 0.02, soft-shadow softening 1, 30 layers and steps).
//! Where it is silent (camera, light heights and colours, attenuation, material, relief depth
//! of the layered techniques, texture tiling), the value chosen and why is in its doc comment;
//! the README's table "Where the thesis is silent" lists them.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use glam::Vec3;

/// Point lights per scene (thesis: 8).
pub const NUM_LIGHTS: usize = 8;
/// Angle added per frame (thesis: 0.15 rad).
pub const LIGHT_STEP_RAD: f64 = 0.15;
/// Radius of the light circles (thesis: 4·cos a, 4·cos b).
pub const LIGHT_RADIUS: f32 = 4.0;
/// Height of each light above the floor. The thesis sets only x and z (`Light1Position[0]`,
/// `[2]`); chosen: spread over the lower half of the room, where the camera looks, so that
/// every frame has lights close to the floor (long shadows) and higher up (short ones).
pub const LIGHT_HEIGHTS: [f32; NUM_LIGHTS] = [0.5, 1.1, 1.8, 2.6, 0.8, 3.4, 1.4, 4.2];
/// Diffuse colour of each light (thesis: not given). Chosen: slightly warm and cool whites
/// that sum to a well-exposed room without clipping at 8 bits.
pub const LIGHT_DIFFUSE: [[f32; 3]; NUM_LIGHTS] = [
    [0.55, 0.50, 0.42],
    [0.42, 0.46, 0.55],
    [0.55, 0.48, 0.40],
    [0.45, 0.50, 0.52],
    [0.52, 0.42, 0.36],
    [0.44, 0.48, 0.55],
    [0.50, 0.50, 0.46],
    [0.48, 0.46, 0.50],
];
/// Specular colour of each light (scene 1 only; thesis: not given).
pub const LIGHT_SPECULAR: [f32; 3] = [0.9, 0.9, 0.85];

/// Attenuation 1 / (c + l·d + q·d²). The thesis names the three terms (§5.4.2) but not their
/// values. Chosen: c = 1 (never brighter than the light, and no division by ~0 at d = 0),
/// l and q so that a light 4 units away (the circle's radius) still gives about half (0.49).
pub const ATT_C: f32 = 1.0;
pub const ATT_L: f32 = 0.08;
pub const ATT_Q: f32 = 0.045;
/// Material (thesis: `gl_FrontMaterial`, values not given). Shininess 32: a tight highlight.
pub const MAT_DIFFUSE: f32 = 1.0;
pub const MAT_SPECULAR: f32 = 0.8;
pub const SHININESS: f32 = 32.0;

/// Depth of the relief in texture units, for every parallax and shadow technique. For simple
/// parallax it is the thesis's scale (0.04), with bias = scale / 2 (0.02). The thesis's
/// `bump_scale` of steep parallax, POM and both shadows (scenes 1, 3–5) has no value in the
/// text; chosen: the same 0.04, so the five scenes show the same relief and differ only in
/// technique (and the quality sweep compares like with like).
pub const HEIGHT_SCALE: f32 = 0.04;
/// Shadow softening of the height-map shadows (thesis: 1).
pub const SHADOW_SOFTENING: f32 = 1.0;
/// SAFE_MATH: smallest tangent-space E.z / L.z divided by (limits the parallax/shadow offset).
pub const EZ_MIN: f32 = 0.05;
pub const LZ_MIN: f32 = 0.05;

/// The room: x and z in [-ROOM_HALF, ROOM_HALF], y in [0, ROOM_HEIGHT], as the thesis's wall
/// at x = -5 spans y 0…10 and z ±5 (§5.4.3): a 10-unit cube.
pub const ROOM_HALF: f32 = 5.0;
pub const ROOM_HEIGHT: f32 = 10.0;
/// Texture repeats per world unit on the room's surfaces (thesis: not given). 0.4: four
/// repeats of the 512² maps per 10-unit wall, about two texels per pixel of the 700² image at
/// five units from the camera and more further away, where without mipmaps (thesis §5.4.1)
/// the relief aliases.
pub const ROOM_TILING: f32 = 0.4;

/// Camera (thesis: not given; its scenes were looked at interactively). Chosen: at eye height
/// 2.4 on a slow orbit (0.002 rad per frame, so successive frames differ a little, like the
/// lights) of radius 3.6 around the room's centre, looking down past the centre at height 1,
/// so the view holds floor, two walls and, in scene 1, the objects; the ceiling, 10 units up,
/// stays out of the 70° view, as the walls' upper halves do at the far side.
pub const CAMERA_RADIUS: f32 = 3.6;
pub const CAMERA_HEIGHT: f32 = 2.4;
pub const CAMERA_TARGET_HEIGHT: f32 = 1.0;
pub const CAMERA_START_RAD: f64 = 0.7;
pub const CAMERA_STEP_RAD: f64 = 0.002;
/// Vertical field of view, near and far planes.
pub const FOV_Y_DEG: f32 = 70.0;
pub const Z_NEAR: f32 = 0.05;
pub const Z_FAR: f32 = 40.0;

/// An angle of `frame` steps reduced to [0, 2π) in f64, so late frames lose no precision.
fn angle(start: f64, step: f64, frame: u64) -> f64 {
    (start + step * (frame % 1_000_000_000) as f64).rem_euclid(TAU)
}

/// World positions of the 8 lights at frame `frame`.
///
/// As the thesis, light i is at (4·cos a, y_i, 4·cos b) with a = π/2 + φ_i + 0.15·frame and
/// b = -π + φ_i + 0.15·frame (a circle, since b = a - 3π/2), φ_i = i·π/4.
pub fn light_positions(frame: u64) -> [Vec3; NUM_LIGHTS] {
    let mut out = [Vec3::ZERO; NUM_LIGHTS];
    for (i, p) in out.iter_mut().enumerate() {
        let phase = i as f64 * PI / 4.0;
        let a = angle(FRAC_PI_2 + phase, LIGHT_STEP_RAD, frame);
        let b = angle(-PI + phase, LIGHT_STEP_RAD, frame);
        *p = Vec3::new(
            LIGHT_RADIUS * a.cos() as f32,
            LIGHT_HEIGHTS[i],
            LIGHT_RADIUS * b.cos() as f32,
        );
    }
    out
}

/// Eye and target of the camera at frame `frame`.
pub fn camera(frame: u64) -> (Vec3, Vec3) {
    let t = angle(CAMERA_START_RAD, CAMERA_STEP_RAD, frame);
    let (s, c) = (t.sin() as f32, t.cos() as f32);
    let eye = Vec3::new(CAMERA_RADIUS * c, CAMERA_HEIGHT, CAMERA_RADIUS * s);
    let target = Vec3::new(-0.8 * c, CAMERA_TARGET_HEIGHT, -0.8 * s);
    (eye, target)
}

/// View-projection matrix (right-handed, OpenGL clip space) for a camera and aspect ratio.
pub fn view_proj(eye: Vec3, target: Vec3, aspect: f32) -> glam::Mat4 {
    let proj =
        glam::camera::rh::proj::opengl::perspective(FOV_Y_DEG.to_radians(), aspect, Z_NEAR, Z_FAR);
    let view = glam::camera::rh::view::look_at_mat4(eye, target, Vec3::Y);
    proj * view
}

/// Every parameter above as text, for the suite hash.
pub fn describe() -> String {
    format!(
        "lights {NUM_LIGHTS} step {LIGHT_STEP_RAD:?} r {LIGHT_RADIUS:?} y {LIGHT_HEIGHTS:?} \
         diffuse {LIGHT_DIFFUSE:?} specular {LIGHT_SPECULAR:?} att {ATT_C:?} {ATT_L:?} {ATT_Q:?} \
         mat {MAT_DIFFUSE:?} {MAT_SPECULAR:?} {SHININESS:?} hs {HEIGHT_SCALE:?} \
         soft {SHADOW_SOFTENING:?} min {EZ_MIN:?} {LZ_MIN:?} room {ROOM_HALF:?} {ROOM_HEIGHT:?} \
         {ROOM_TILING:?} camera {CAMERA_RADIUS:?} {CAMERA_HEIGHT:?} {CAMERA_TARGET_HEIGHT:?} \
         {CAMERA_START_RAD:?} {CAMERA_STEP_RAD:?} {FOV_Y_DEG:?} {Z_NEAR:?} {Z_FAR:?}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lights_move_on_circles_inside_the_room() {
        for frame in [0u64, 1, 7, 1000, u64::MAX] {
            for (i, p) in light_positions(frame).iter().enumerate() {
                let r = (p.x * p.x + p.z * p.z).sqrt();
                assert!(
                    (r - LIGHT_RADIUS).abs() < 1e-4,
                    "light {i} frame {frame}: r = {r}"
                );
                assert!(p.x.abs() < ROOM_HALF && p.z.abs() < ROOM_HALF);
                assert!(p.y > 0.0 && p.y < ROOM_HEIGHT);
            }
        }
        // Thesis start: light 0 at (4 cos π/2, y, 4 cos -π) = (0, y, -4).
        let p = light_positions(0)[0];
        assert!(p.x.abs() < 1e-5 && (p.z + 4.0).abs() < 1e-5);
        // One frame later it moved by 0.15 rad along the circle.
        let q = light_positions(1)[0];
        let moved = (q - p).length();
        assert!(
            (moved - 2.0 * 4.0 * (0.075f32).sin()).abs() < 1e-4,
            "{moved}"
        );
        assert_eq!(light_positions(42), light_positions(42));
    }

    #[test]
    fn camera_stays_inside_the_room() {
        for frame in [0u64, 100, 10_000, 1 << 40] {
            let (eye, target) = camera(frame);
            assert!(eye.x.abs() < ROOM_HALF && eye.z.abs() < ROOM_HALF);
            assert!(eye.y > 0.0 && eye.y < ROOM_HEIGHT);
            assert!((eye - target).length() > 1.0);
        }
        assert_ne!(camera(0), camera(1));
    }
}
