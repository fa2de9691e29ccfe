//! The extreme cases: each one a change to a scene ([`Overrides`]) and a target size.

use glam::Vec3;
use image::{GrayImage, Luma};

use crate::assets::TEXTURE_SIZE;
use crate::scene::params::{self, HEIGHT_SCALE, NUM_LIGHTS, ROOM_HALF};
use crate::scene::Overrides;

/// One extreme case: a name (stable, it is stored with the run) and what it changes.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// The change to the scene; `safe_math` and `debug_outputs` are set by the check.
    pub overrides: Overrides,
    /// Every light is at or below the horizon of every visible surface: a scene with a
    /// self-shadowing technique must then render black (the `L.z ≤ 0 → shadow` guard).
    pub expect_dark: bool,
}

pub use crate::scene::geometry::WALL_POINT;
/// Distance of the camera from [`WALL_POINT`].
const VIEW_DISTANCE: f32 = 6.0;

/// View angles from the wall's normal, degrees: `E.z = cos θ` at the wall point, down to
/// 0.0017 at 89.9°.
pub const VIEW_ANGLES_DEG: [f64; 5] = [0.0, 45.0, 80.0, 89.0, 89.9];

/// A camera that sees [`WALL_POINT`] at `deg` degrees from the wall's normal, inside the room.
pub fn camera_at_angle(deg: f64) -> (Vec3, Vec3) {
    let t = deg.to_radians();
    let dir = Vec3::new(t.sin() as f32, 0.0, t.cos() as f32);
    (WALL_POINT + dir * VIEW_DISTANCE, WALL_POINT)
}

/// 8 lights spread over the plane `z = z` parallel to the back wall (on it when `z` is the
/// wall's, behind it when smaller).
fn lights_on_plane(z: f32) -> Vec<Vec3> {
    (0..NUM_LIGHTS)
        .map(|i| {
            let x = -4.0 + i as f32 * 8.0 / (NUM_LIGHTS - 1) as f32;
            let y = 0.5 + (i % 4) as f32 * 1.5;
            Vec3::new(x, y, z)
        })
        .collect()
}

fn height_map(f: impl Fn(u32, u32) -> u8) -> GrayImage {
    GrayImage::from_fn(TEXTURE_SIZE, TEXTURE_SIZE, |x, y| Luma([f(x, y)]))
}

/// The height maps of the flat and spiky cases.
pub fn flat_map(value: u8) -> GrayImage {
    height_map(|_, _| value)
}

/// One-texel checkerboard of 0 and 255: every bilinear sample between texel centres is a
/// blend, and the layer search meets a wall at every texel.
pub fn checker_map() -> GrayImage {
    height_map(|x, y| if (x + y) % 2 == 0 { 0 } else { 255 })
}

/// All 0 but one texel at 255.
pub fn spike_map() -> GrayImage {
    let c = TEXTURE_SIZE / 2;
    height_map(|x, y| if x == c && y == c { 255 } else { 0 })
}

/// Every case at `width`×`height`, plus the 1×1 target and, with `large`, the 4096×4096 one.
pub fn all(width: u32, height: u32, large: bool) -> Vec<Case> {
    let mut cases: Vec<(String, u32, u32, Overrides, bool)> = Vec::new();
    let mut push = |name: &str, w: u32, h: u32, overrides: Overrides| {
        cases.push((name.to_owned(), w, h, overrides, false));
    };
    push("default", width, height, Overrides::default());
    // Odd sizes put a pixel centre on the image centre, where the camera aims: the fragment at
    // WALL_POINT itself is drawn, at exactly the stated angle. (With an even size the nearest
    // pixel centres sit half a pixel off it, E.z ≈ 0.044 at 16×16, and the grazing band next
    // to the wall's vanishing line falls between them.)
    let (ow, oh) = (width | 1, height | 1);
    for deg in VIEW_ANGLES_DEG {
        let name = format!("view_{}", format!("{deg}").replace('.', "_"));
        push(
            &name,
            ow,
            oh,
            Overrides {
                camera: Some(camera_at_angle(deg)),
                ..Overrides::default()
            },
        );
    }
    // The most stretched search: grazing view, everything at the bottom, ten times the depth.
    push(
        "view_89_9_deep",
        ow,
        oh,
        Overrides {
            camera: Some(camera_at_angle(89.9)),
            height_map: Some(flat_map(0)),
            height_scale: Some(HEIGHT_SCALE * 10.0),
            ..Overrides::default()
        },
    );
    let side = camera_at_angle(45.0);
    let mut on_surface = params::light_positions(0).to_vec();
    on_surface[0] = WALL_POINT;
    on_surface[1] = Vec3::new(0.0, 0.0, 0.0); // on the floor
    push(
        "light_on_surface",
        width | 1,
        height | 1,
        Overrides {
            camera: Some(side),
            lights: Some(on_surface),
            ..Overrides::default()
        },
    );
    let (eye, target) = params::camera(0);
    let mut at_eye = params::light_positions(0).to_vec();
    at_eye[0] = eye;
    push(
        "camera_at_light",
        width,
        height,
        Overrides {
            camera: Some((eye, target)),
            lights: Some(at_eye),
            ..Overrides::default()
        },
    );
    let maps = [
        ("height_all_0", flat_map(0)),
        ("height_all_1", flat_map(255)),
        ("height_checker", checker_map()),
        ("height_spike", spike_map()),
    ];
    for (name, map) in maps {
        push(
            name,
            width,
            height,
            Overrides {
                height_map: Some(map),
                ..Overrides::default()
            },
        );
    }
    push(
        "height_scale_x10",
        width,
        height,
        Overrides {
            height_scale: Some(HEIGHT_SCALE * 10.0),
            ..Overrides::default()
        },
    );
    push(
        "uv_scale_1000",
        width,
        height,
        Overrides {
            uv_scale: Some(1000.0),
            ..Overrides::default()
        },
    );
    push("size_1x1", 1, 1, Overrides::default());
    if large {
        push("size_4096", 4096, 4096, Overrides::default());
    }
    // Lights on and behind the back wall's plane, seen square-on from 1 unit: only the back
    // wall is in view (the view spans ±0.7 units around WALL_POINT).
    let facing = (WALL_POINT + Vec3::Z, WALL_POINT);
    for (name, z) in [
        ("light_at_horizon", -ROOM_HALF),
        ("light_below_horizon", -ROOM_HALF - 0.5),
    ] {
        let ov = Overrides {
            camera: Some(facing),
            lights: Some(lights_on_plane(z)),
            ..Overrides::default()
        };
        cases.push((name.to_owned(), width, height, ov, true));
    }
    cases
        .into_iter()
        .map(|(name, width, height, overrides, expect_dark)| Case {
            name,
            width,
            height,
            overrides,
            expect_dark,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cameras_see_the_wall_point_at_the_stated_angle_from_inside_the_room() {
        for deg in VIEW_ANGLES_DEG {
            let (eye, target) = camera_at_angle(deg);
            assert_eq!(target, WALL_POINT);
            let to_eye = (eye - target).normalize();
            let angle = f64::from(to_eye.dot(Vec3::Z)).acos().to_degrees();
            assert!((angle - deg).abs() < 1e-3, "{deg}: {angle}");
            assert!(eye.x.abs() < ROOM_HALF && eye.z > -ROOM_HALF && eye.z < ROOM_HALF);
        }
    }

    #[test]
    fn case_names_are_unique_and_large_only_on_request() {
        let small = all(16, 16, false);
        let large = all(16, 16, true);
        assert_eq!(large.len(), small.len() + 1);
        let mut names: Vec<_> = large.iter().map(|c| c.name.clone()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), large.len());
        assert!(names.contains(&"view_89_9".to_owned()));
        assert!(small.iter().all(|c| c.width <= 17 && c.overrides.safe_math));
        let dark: Vec<_> = small
            .iter()
            .filter(|c| c.expect_dark)
            .map(|c| &c.name)
            .collect();
        assert_eq!(dark, ["light_at_horizon", "light_below_horizon"]);
        let grazing = small
            .iter()
            .find(|c| c.name == "view_89_9")
            .expect("grazing case");
        assert_eq!((grazing.width % 2, grazing.height % 2), (1, 1));
    }

    #[test]
    fn lights_on_the_wall_plane_have_zero_normal_component() {
        for p in lights_on_plane(-ROOM_HALF) {
            assert_eq!(p.z - WALL_POINT.z, 0.0);
        }
        assert_eq!(spike_map().pixels().filter(|p| p.0[0] == 255).count(), 1);
        let c = checker_map();
        assert_ne!(c.get_pixel(0, 0), c.get_pixel(1, 0));
    }
}
