//! The five scenes: what each one declares it needs ([`REGISTRY`]), its geometry, its lights and
//! camera as functions of the frame index, the program source it is compiled from, and the
//! renderer that draws it.
//!
//! A scene is a [`SceneDesc`]: its [`Features`] decide the `#define FEAT_*` lines its program is
//! compiled with ([`shader`]), layer and step counts included, and the [`SceneRenderer`]
//! creates, uploads and binds only the textures and buffers those features need ("leave out
//! what a scene does not need", thesis §5.1). Scene 1's extra objects get a second, simpler
//! program ([`renderer::objects_features`]). `agent/tests/leave_out.rs` checks the programs,
//! the bindings and each frame's GL calls against the declarations.

pub mod geometry;
pub mod params;
pub mod renderer;
pub mod shader;

use glperf_shared::scenes::{CATALOGUE, SCENE_COUNT};
use sha2::{Digest, Sha256};

pub use renderer::{Overrides, SceneError, SceneRenderer, TargetFormat};

// The scene catalogue (ids, names, features) lives in `glperf_shared::scenes`, shared with the
// server; the registry below adds what only the renderer needs (the textures).
pub use glperf_shared::scenes::{Features, Parallax, Shadow};

/// The textures a scene can sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TextureKind {
    BaseColor,
    Normal,
    Height,
}

impl TextureKind {
    /// Name of the sampler uniform in `shaders/`.
    pub fn sampler(self) -> &'static str {
        match self {
            TextureKind::BaseColor => "u_base_color",
            TextureKind::Normal => "u_normal_map",
            TextureKind::Height => "u_height_map",
        }
    }
}

/// The textures a program with these features samples: the base colour always, the normal map
/// with bump mapping, the height map with any parallax or self-shadowing.
pub fn textures_for(f: &Features) -> Vec<TextureKind> {
    let mut t = vec![TextureKind::BaseColor];
    if f.bump {
        t.push(TextureKind::Normal);
    }
    if f.parallax != Parallax::None || f.shadow != Shadow::None {
        t.push(TextureKind::Height);
    }
    t
}

/// One scene as declared: everything the loader and the compiler need to know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneDesc {
    pub id: u8,
    pub name: &'static str,
    /// Short, for tables.
    pub technique: &'static str,
    pub features: Features,
    /// Exactly the textures its program samples.
    pub textures: &'static [TextureKind],
}

const ALL_TEXTURES: &[TextureKind] = &[
    TextureKind::BaseColor,
    TextureKind::Normal,
    TextureKind::Height,
];

/// [`textures_for`] at compile time, as a static slice (the registry is a `static`).
const fn static_textures(f: &Features) -> &'static [TextureKind] {
    let height = !matches!(f.parallax, Parallax::None) || !matches!(f.shadow, Shadow::None);
    match (f.bump, height) {
        (true, true) => ALL_TEXTURES,
        (true, false) => &[TextureKind::BaseColor, TextureKind::Normal],
        (false, true) => &[TextureKind::BaseColor, TextureKind::Height],
        (false, false) => &[TextureKind::BaseColor],
    }
}

/// The registry, one [`SceneDesc`] per entry of the shared catalogue, in its order.
const fn registry() -> [SceneDesc; SCENE_COUNT] {
    let first = &CATALOGUE[0];
    let mut out = [SceneDesc {
        id: first.id,
        name: first.name,
        technique: first.technique,
        features: first.features,
        textures: ALL_TEXTURES,
    }; SCENE_COUNT];
    let mut i = 0;
    while i < SCENE_COUNT {
        let spec = &CATALOGUE[i];
        out[i] = SceneDesc {
            id: spec.id,
            name: spec.name,
            technique: spec.technique,
            features: spec.features,
            textures: static_textures(&spec.features),
        };
        i += 1;
    }
    out
}

/// Every scene of the catalogue (`glperf_shared::scenes::CATALOGUE`, the scene table of
/// docs/design.md, thesis §5.1), in order, with the textures its program samples.
pub static REGISTRY: [SceneDesc; SCENE_COUNT] = registry();

/// The scene with this id.
pub fn scene(id: u8) -> Option<&'static SceneDesc> {
    REGISTRY.iter().find(|s| s.id == id)
}

/// Hex SHA-256 (first 16 hex digits) of everything that decides the pixels: every shader source,
/// the registry, the scene parameters and the embedded textures. Runs compare only within one
/// suite version.
pub fn suite_version() -> String {
    let mut h = Sha256::new();
    for (name, src) in shader::SOURCES {
        h.update(name.as_bytes());
        h.update(src.as_bytes());
    }
    h.update(format!("{REGISTRY:?}").as_bytes());
    h.update(params::describe().as_bytes());
    h.update(geometry::describe().as_bytes());
    for png in [
        crate::assets::BASE_COLOR_PNG,
        crate::assets::NORMAL_PNG,
        crate::assets::HEIGHT_PNG,
    ] {
        h.update((png.len() as u64).to_le_bytes());
        h.update(png);
    }
    let digest = h.finalize();
    hex::encode(&digest[..8])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_matches_the_spec_table() {
        let ids: Vec<u8> = REGISTRY.iter().map(|s| s.id).collect();
        assert_eq!(
            ids,
            (1..=glperf_shared::scenes::LAST_SCENE).collect::<Vec<_>>()
        );
        let catalogue: Vec<u8> = glperf_shared::scenes::ids().collect();
        assert_eq!(ids, catalogue);
        let f: Vec<Features> = REGISTRY.iter().map(|s| s.features).collect();
        assert!(f[0].specular && f.iter().skip(1).all(|f| !f.specular));
        assert!(f.iter().all(|f| f.bump));
        assert_eq!(
            f.iter().map(|f| f.parallax).collect::<Vec<_>>(),
            [
                Parallax::Occlusion,
                Parallax::Simple,
                Parallax::Steep,
                Parallax::Occlusion,
                Parallax::Occlusion
            ]
        );
        assert_eq!(
            f.iter().map(|f| f.layers).collect::<Vec<_>>(),
            [30, 0, 30, 30, 30]
        );
        assert_eq!(
            f.iter().map(|f| f.shadow).collect::<Vec<_>>(),
            [
                Shadow::RayMarch,
                Shadow::None,
                Shadow::None,
                Shadow::None,
                Shadow::HeightMap
            ]
        );
        assert_eq!(
            f.iter().map(|f| f.shadow_steps).collect::<Vec<_>>(),
            [30, 0, 0, 0, 0]
        );
        assert_eq!(
            f.iter().map(|f| f.extra_geometry).collect::<Vec<_>>(),
            [true, false, false, false, false]
        );
        for desc in &REGISTRY {
            assert_eq!(
                desc.textures,
                textures_for(&desc.features).as_slice(),
                "scene {}",
                desc.id
            );
        }
        assert!(scene(0).is_none() && scene(6).is_none());
        assert_eq!(scene(3).map(|s| s.id), Some(3));
    }

    #[test]
    fn suite_version_is_stable_hex() {
        let v = suite_version();
        assert_eq!(v.len(), 16);
        assert!(v.chars().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(v, suite_version());
    }
}
