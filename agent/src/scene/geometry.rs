//! Meshes: the room (seen from inside) and the extra objects of scene 1.
//!
//! Tangent frame of every vertex: T = direction of increasing u, N = out of the surface (into
//! the room for the walls), and B = cross(N, T) = direction of increasing v; the shaders rely on
//! it (`shaders/lib/parallax.glsl`). Every triangle winds counter-clockwise seen from the side
//! its normal points to (back faces are culled).
//!
//! Extra objects: the thesis put GLUT teapots of 22,086 polygons in all into scene 1. Here they
//! are two tori (64 × 48 quads each, 6,144 triangles each) and a UV sphere (71 slices × 70
//! stacks, one triangle per pole quad, 9,798 triangles): [`EXTRA_TRIANGLES`] = 22,086 triangles,
//! counted from the index buffers. They have their own program, as the thesis's teapots had
//! theirs: normal-mapped and lit like the room (specular included), no parallax offset and no
//! self-shadowing on the curved surfaces. They are drawn before the room, so the room's
//! fragments behind them fail the depth test before its parallax and shadow loops run.
//!
//! A scene's meshes share one vertex and one index buffer ([`scene_mesh`]): one VAO, bound
//! once, and each part drawn as a range of indices.

use std::f32::consts::{PI, TAU};
use std::ops::Range;

use glam::{Mat4, Quat, Vec3};

use super::params::{ROOM_HALF, ROOM_HEIGHT, ROOM_TILING};
use crate::gl::mesh::Vertex;

/// Triangles of scene 1's extra objects (the thesis's 22,086 polygons).
pub const EXTRA_TRIANGLES: usize = 22_086;

/// The point on the back wall (`z = −ROOM_HALF`, normal +z, `u` along +x, `v` along +y) that
/// the check's view-angle and light cases and the GPU-against-reference comparison look at.
pub const WALL_POINT: Vec3 = Vec3::new(-1.5, 2.5, -ROOM_HALF);

/// A mesh on the CPU.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshData {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

impl MeshData {
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }

    fn append(&mut self, other: MeshData) {
        let base = self.vertices.len() as u32;
        self.vertices.extend(other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }
}

/// The room: floor, ceiling and four walls, normals pointing inward, 12 triangles.
pub fn room() -> MeshData {
    let (h, y) = (ROOM_HALF, ROOM_HEIGHT);
    let size = 2.0 * h;
    // (origin, U edge = +u, V edge = +v); N = normalize(U × V) points into the room.
    let faces = [
        (Vec3::new(-h, 0.0, h), Vec3::X * size, Vec3::NEG_Z * size), // floor, N +y
        (Vec3::new(-h, y, -h), Vec3::X * size, Vec3::Z * size),      // ceiling, N -y
        (Vec3::new(-h, 0.0, -h), Vec3::X * size, Vec3::Y * y),       // back z = -h, N +z
        (Vec3::new(h, 0.0, h), Vec3::NEG_X * size, Vec3::Y * y),     // front z = +h, N -z
        (Vec3::new(-h, 0.0, h), Vec3::NEG_Z * size, Vec3::Y * y),    // left x = -h, N +x
        (Vec3::new(h, 0.0, -h), Vec3::Z * size, Vec3::Y * y),        // right x = +h, N -x
    ];
    let mut mesh = MeshData::default();
    for (o, u, v) in faces {
        let n = u.cross(v).normalize();
        let t = u.normalize();
        let (su, sv) = (u.length() * ROOM_TILING, v.length() * ROOM_TILING);
        let base = mesh.vertices.len() as u32;
        for (p, uv) in [
            (o, [0.0, 0.0]),
            (o + u, [su, 0.0]),
            (o + u + v, [su, sv]),
            (o + v, [0.0, sv]),
        ] {
            mesh.vertices.push(Vertex {
                pos: p.into(),
                normal: n.into(),
                tangent: t.into(),
                uv,
            });
        }
        mesh.indices
            .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    mesh
}

/// The geometry of a scene in one buffer pair: scene 1's objects first, then the room.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneMesh {
    pub data: MeshData,
    /// Index range of the extra objects (scene 1).
    pub objects: Option<Range<u32>>,
    /// Index range of the room.
    pub room: Range<u32>,
}

/// The room, and with `extra_geometry` the objects in front of it in the buffers.
pub fn scene_mesh(extra_geometry: bool) -> SceneMesh {
    let mut data = MeshData::default();
    let objects = extra_geometry.then(|| {
        data.append(objects());
        0..data.indices.len() as u32
    });
    let start = data.indices.len() as u32;
    data.append(room());
    let room = start..data.indices.len() as u32;
    SceneMesh {
        data,
        objects,
        room,
    }
}

/// A (nu × nv)-quad grid over (s, t) ∈ [0,1]², where `f` gives position, normal and tangent and
/// dP/ds × dP/dt points along the normal. With `poles`, the rows t = 0 and t = 1 collapse to a
/// point and their quads give one triangle each.
fn grid(
    nu: u32,
    nv: u32,
    uv_repeat: (f32, f32),
    poles: bool,
    f: impl Fn(f32, f32) -> (Vec3, Vec3, Vec3),
) -> MeshData {
    let mut mesh = MeshData::default();
    for j in 0..=nv {
        for i in 0..=nu {
            let (s, t) = (i as f32 / nu as f32, j as f32 / nv as f32);
            let (p, n, tan) = f(s, t);
            mesh.vertices.push(Vertex {
                pos: p.into(),
                normal: n.into(),
                tangent: tan.into(),
                uv: [s * uv_repeat.0, t * uv_repeat.1],
            });
        }
    }
    let at = |i: u32, j: u32| j * (nu + 1) + i;
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if !(poles && j == 0) {
                mesh.indices.extend([a, b, c]);
            }
            if !(poles && j == nv - 1) {
                mesh.indices.extend([a, c, d]);
            }
        }
    }
    mesh
}

/// A torus around the y axis: major radius `r_major`, tube radius `r_minor`.
pub fn torus(nu: u32, nv: u32, r_major: f32, r_minor: f32) -> MeshData {
    grid(nu, nv, (6.0, 2.0), false, |s, t| {
        let theta = s * TAU;
        // φ runs backwards so that dP/dt = N × T (see the module doc).
        let phi = -t * TAU;
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let n = Vec3::new(cp * ct, sp, cp * st);
        let p = Vec3::new(
            (r_major + r_minor * cp) * ct,
            r_minor * sp,
            (r_major + r_minor * cp) * st,
        );
        let tangent = Vec3::new(-st, 0.0, ct);
        (p, n, tangent)
    })
}

/// A UV sphere: `slices` around y, `stacks` from the top pole to the bottom one.
pub fn sphere(slices: u32, stacks: u32, radius: f32) -> MeshData {
    grid(slices, stacks, (4.0, 2.0), true, |s, t| {
        let theta = s * TAU;
        let phi = t * PI;
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let n = Vec3::new(sp * ct, cp, sp * st);
        (n * radius, n, Vec3::new(-st, 0.0, ct))
    })
}

/// The objects of scene 1 in their own frame; [`objects_model`] places them in the room.
pub fn objects() -> MeshData {
    let mut mesh = MeshData::default();
    // A sphere resting on the floor.
    let mut ball = sphere(71, 70, 0.7);
    transform(&mut ball, Mat4::from_translation(Vec3::new(0.0, 0.7, 0.0)));
    mesh.append(ball);
    // A ring lying on the floor around it.
    let mut ring = torus(64, 48, 1.35, 0.28);
    transform(&mut ring, Mat4::from_translation(Vec3::new(0.0, 0.28, 0.0)));
    mesh.append(ring);
    // An upright ring floating above, tilted.
    let mut hoop = torus(64, 48, 0.8, 0.18);
    let place = Mat4::from_translation(Vec3::new(0.0, 2.1, 0.0))
        * Mat4::from_quat(Quat::from_rotation_x(1.2) * Quat::from_rotation_z(0.3));
    transform(&mut hoop, place);
    mesh.append(hoop);
    mesh
}

/// Model matrix of the objects at frame `frame`: a slow turn about y (0.01 rad per frame),
/// rotation only, so `mat3(u_model)` transforms normals.
pub fn objects_model(frame: u64) -> Mat4 {
    let a = (0.01 * (frame % 1_000_000_000) as f64).rem_euclid(std::f64::consts::TAU);
    Mat4::from_rotation_y(a as f32)
}

/// The geometry parameters as text, for the suite hash.
pub fn describe() -> String {
    format!("room 12 tris tiling {ROOM_TILING:?}; objects sphere 71x70 r0.7, torus 64x48 1.35/0.28, torus 64x48 0.8/0.18 tilt 1.2/0.3; spin 0.01; {EXTRA_TRIANGLES}")
}

fn transform(mesh: &mut MeshData, m: Mat4) {
    for v in &mut mesh.vertices {
        v.pos = m.transform_point3(Vec3::from(v.pos)).into();
        v.normal = m.transform_vector3(Vec3::from(v.normal)).normalize().into();
        v.tangent = m
            .transform_vector3(Vec3::from(v.tangent))
            .normalize()
            .into();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Winding and tangent frame of every non-degenerate triangle: counter-clockwise around N,
    /// T along +u and cross(N, T) along +v (from the triangle's own positions and uvs).
    fn check_frames(mesh: &MeshData) {
        for tri in mesh.indices.chunks_exact(3) {
            let v: Vec<&Vertex> = tri.iter().map(|&i| &mesh.vertices[i as usize]).collect();
            let p: Vec<Vec3> = v.iter().map(|v| Vec3::from(v.pos)).collect();
            let e1 = p[1] - p[0];
            let e2 = p[2] - p[0];
            let face = e1.cross(e2);
            assert!(face.length() > 1e-9, "degenerate triangle {tri:?}");
            let n: Vec3 = v
                .iter()
                .map(|v| Vec3::from(v.normal))
                .sum::<Vec3>()
                .normalize();
            assert!(face.dot(n) > 0.0, "triangle {tri:?} winds clockwise");
            // dP/du and dP/dv from the uv edges.
            let (du1, dv1) = (v[1].uv[0] - v[0].uv[0], v[1].uv[1] - v[0].uv[1]);
            let (du2, dv2) = (v[2].uv[0] - v[0].uv[0], v[2].uv[1] - v[0].uv[1]);
            let det = du1 * dv2 - du2 * dv1;
            assert!(det.abs() > 1e-12);
            let dpdu = (e1 * dv2 - e2 * dv1) / det;
            let dpdv = (e2 * du1 - e1 * du2) / det;
            let t = Vec3::from(v[0].tangent);
            assert!(t.dot(dpdu) > 0.0, "T not along +u in {tri:?}");
            assert!(
                n.cross(t).dot(dpdv) > 0.0,
                "cross(N, T) not along +v in {tri:?}"
            );
        }
    }

    #[test]
    fn extra_objects_have_the_thesis_triangle_count() {
        assert_eq!(sphere(71, 70, 1.0).triangles(), 9_798);
        assert_eq!(torus(64, 48, 1.0, 0.2).triangles(), 6_144);
        assert_eq!(objects().triangles(), EXTRA_TRIANGLES);
    }

    #[test]
    fn scene_mesh_puts_the_objects_first_and_keeps_both_parts() {
        let plain = scene_mesh(false);
        assert_eq!(plain.objects, None);
        assert_eq!(plain.room, 0..36);
        assert_eq!(plain.data, room());
        let s1 = scene_mesh(true);
        let n = (EXTRA_TRIANGLES * 3) as u32;
        assert_eq!(s1.objects, Some(0..n));
        assert_eq!(s1.room, n..n + 36);
        assert_eq!(s1.data.triangles(), EXTRA_TRIANGLES + 12);
        // The room's indices point at the room's vertices, after the objects'.
        let first_room_vertex = objects().vertices.len() as u32;
        assert!(s1.data.indices[n as usize..]
            .iter()
            .all(|&i| i >= first_room_vertex));
    }

    #[test]
    fn room_faces_inward_with_right_handed_frames() {
        let room = room();
        assert_eq!(room.triangles(), 12);
        check_frames(&room);
        let centre = Vec3::new(0.0, ROOM_HEIGHT / 2.0, 0.0);
        for v in &room.vertices {
            assert!(Vec3::from(v.normal).dot(centre - Vec3::from(v.pos)) > 0.0);
        }
    }

    #[test]
    fn objects_have_right_handed_frames_and_outward_normals() {
        check_frames(&torus(16, 12, 1.0, 0.3));
        check_frames(&sphere(16, 12, 1.0));
        check_frames(&objects());
        for v in &sphere(8, 6, 1.0).vertices {
            assert!(Vec3::from(v.normal).dot(Vec3::from(v.pos)) > 0.0);
        }
    }
}
