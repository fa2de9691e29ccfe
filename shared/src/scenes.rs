//! The scene catalogue: the one place that says which scenes the suite has, what each is called
//! and what it computes (docs/design.md, "The five scenes"; thesis §5.1).
//!
//! The agent builds its renderer registry from [`CATALOGUE`] (adding the textures and GL
//! details), the server's pages, navigation, API and validation read it, and nothing else lists
//! the scenes: adding a sixth scene means a sixth entry here plus that scene's own shader code.

use serde::{Deserialize, Serialize};

/// Parallax technique of a scene (`FEAT_PARALLAX` 0, 1, 2, 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Parallax {
    None,
    /// Welsh 2004, offset limiting, scale 0.04 bias 0.02.
    Simple,
    /// McGuire 2005, linear search through `layers` layers.
    Steep,
    /// Tatarchuk 2006, the steep search plus a linear interpolation of the last two layers.
    Occlusion,
}

/// Self-shadowing technique of a scene (`FEAT_SHADOW` 0, 1, 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Shadow {
    None,
    /// March toward each light through `shadow_steps` steps, first step skipped; hard shadows.
    RayMarch,
    /// Seven height-map samples toward each light (Tatarchuk 2006); soft, approximate.
    HeightMap,
}

/// What a scene's program computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Features {
    /// Blinn-Phong specular term (only scene 1).
    pub specular: bool,
    /// Normal from the normal map instead of the interpolated one.
    pub bump: bool,
    pub parallax: Parallax,
    /// Layers of the steep/POM search (0 when the technique has none).
    pub layers: u32,
    pub shadow: Shadow,
    /// Steps of the ray-marched shadow (0 when the technique has none).
    pub shadow_steps: u32,
    /// The extra objects of scene 1. In a program's flags (`FEAT_EXTRA_GEOMETRY`) it marks the
    /// objects' own program (model matrix, no relief); the room's program is compiled without it.
    pub extra_geometry: bool,
}

/// One scene of the suite, as people and programs name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneSpec {
    /// 1-based, as in the thesis and the run JSON (`scenes[].scene`).
    pub id: u8,
    /// Long name, e.g. for the agent's table.
    pub name: &'static str,
    /// Short, for narrow tables.
    pub technique: &'static str,
    pub features: Features,
    /// Point lights (8 in every scene of the thesis).
    pub lights: u8,
    /// The words of the scene table (docs/design.md) for the extra geometry (`—` for none).
    pub geometry: &'static str,
}

const BASE: Features = Features {
    specular: false,
    bump: true,
    parallax: Parallax::None,
    layers: 0,
    shadow: Shadow::None,
    shadow_steps: 0,
    extra_geometry: false,
};

/// Every scene, in id order (ids are 1, 2, … without gaps).
pub const CATALOGUE: &[SceneSpec] = &[
    SceneSpec {
        id: 1,
        name: "POM + ray-marched shadows + specular + extra objects",
        technique: "POM+shadow+objects",
        features: Features {
            specular: true,
            parallax: Parallax::Occlusion,
            layers: 30,
            shadow: Shadow::RayMarch,
            shadow_steps: 30,
            extra_geometry: true,
            ..BASE
        },
        lights: 8,
        geometry: "objects of 22,086 polygons in all",
    },
    SceneSpec {
        id: 2,
        name: "simple parallax mapping (offset limiting)",
        technique: "simple parallax",
        features: Features {
            parallax: Parallax::Simple,
            ..BASE
        },
        lights: 8,
        geometry: "—",
    },
    SceneSpec {
        id: 3,
        name: "steep parallax mapping (30 layers)",
        technique: "steep parallax",
        features: Features {
            parallax: Parallax::Steep,
            layers: 30,
            ..BASE
        },
        lights: 8,
        geometry: "—",
    },
    SceneSpec {
        id: 4,
        name: "parallax occlusion mapping (30 layers)",
        technique: "POM",
        features: Features {
            parallax: Parallax::Occlusion,
            layers: 30,
            ..BASE
        },
        lights: 8,
        geometry: "—",
    },
    SceneSpec {
        id: 5,
        name: "POM + height-map soft shadows",
        technique: "POM+soft shadow",
        features: Features {
            parallax: Parallax::Occlusion,
            layers: 30,
            shadow: Shadow::HeightMap,
            ..BASE
        },
        lights: 8,
        geometry: "—",
    },
];

/// Number of scenes in the suite.
pub const SCENE_COUNT: usize = CATALOGUE.len();

/// The highest scene id (ids run from 1 to this).
pub const LAST_SCENE: u8 = SCENE_COUNT as u8;

/// The scene with this id.
pub fn spec(id: u8) -> Option<&'static SceneSpec> {
    CATALOGUE.iter().find(|s| s.id == id)
}

/// True for the id of a scene of the suite.
pub fn is_scene(id: i64) -> bool {
    (1..=i64::from(LAST_SCENE)).contains(&id)
}

/// The scene a URL path segment names (`"1"` … `"5"`), the one parser of the server's
/// `/scenes/{n}` pages and API paths; `None` for anything else (`"0"`, `"06"` is scene 6 and
/// so none, `"+1"`, `"x"`, a number past `u8`).
pub fn parse_id(segment: &str) -> Option<u8> {
    if segment.is_empty() || !segment.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    segment.parse::<u8>().ok().filter(|&n| spec(n).is_some())
}

/// Every scene id, in order.
pub fn ids() -> impl Iterator<Item = u8> + Clone {
    CATALOGUE.iter().map(|s| s.id)
}

/// Every scene id, comma-separated (`1,2,3,4,5`): the default of the agent's `--scenes` lists.
pub fn default_scene_list() -> &'static str {
    static LIST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    LIST.get_or_init(|| ids().map(|id| id.to_string()).collect::<Vec<_>>().join(","))
}

/// Index of scene `id` in per-scene arrays (`id - 1`), when it is a scene.
pub fn index(id: i64) -> Option<usize> {
    is_scene(id).then(|| usize::try_from(id - 1).unwrap_or(0))
}

impl Parallax {
    /// The words of the scene table (docs/design.md) for the technique.
    pub fn describe(self, layers: u32) -> String {
        match self {
            Parallax::None => "none (bump mapping only)".to_owned(),
            Parallax::Simple => "simple parallax (offset limiting)".to_owned(),
            Parallax::Steep => format!("steep parallax ({layers} layers)"),
            Parallax::Occlusion => "parallax occlusion mapping".to_owned(),
        }
    }
}

impl Shadow {
    /// The words of the scene table (docs/design.md) for the technique.
    pub fn describe(self) -> &'static str {
        match self {
            Shadow::None => "none",
            Shadow::RayMarch => "ray-marched toward each light",
            Shadow::HeightMap => "height-map approximation (soft)",
        }
    }
}

impl SceneSpec {
    /// One line for chart titles: `Scene 5: parallax occlusion mapping, shadows height-map …`.
    pub fn title(&self) -> String {
        let f = &self.features;
        let parallax = f.parallax.describe(f.layers);
        match f.shadow {
            Shadow::None => format!("Scene {}: {parallax}", self.id),
            s => format!("Scene {}: {parallax}, shadows {}", self.id, s.describe()),
        }
    }

    /// `yes (Blinn-Phong)` or `no`.
    pub fn specular_text(&self) -> &'static str {
        if self.features.specular {
            "yes (Blinn-Phong)"
        } else {
            "no"
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn scene_paths_parse_only_catalogue_ids() {
        for id in ids() {
            assert_eq!(super::parse_id(&id.to_string()), Some(id));
        }
        for bad in [
            "0",
            "6",
            "+1",
            "-1",
            " 1",
            "1 ",
            "x",
            "",
            "256",
            "99999999999",
        ] {
            assert_eq!(super::parse_id(bad), None, "{bad:?}");
        }
    }

    use super::*;

    #[test]
    fn ids_run_from_one_without_gaps() {
        for (i, s) in CATALOGUE.iter().enumerate() {
            assert_eq!(usize::from(s.id), i + 1, "{s:?}");
            assert_eq!(spec(s.id), Some(s));
            assert!(is_scene(i64::from(s.id)));
            assert_eq!(index(i64::from(s.id)), Some(i));
        }
        assert!(!is_scene(0));
        assert!(!is_scene(i64::from(LAST_SCENE) + 1));
        assert_eq!(spec(LAST_SCENE + 1), None);
        assert_eq!(ids().count(), SCENE_COUNT);
    }

    #[test]
    fn the_default_list_names_every_scene_once_in_order() {
        let parsed: Vec<u8> = default_scene_list()
            .split(',')
            .map(|s| s.parse().expect("a number"))
            .collect();
        assert_eq!(parsed, ids().collect::<Vec<_>>());
        assert_eq!(default_scene_list(), "1,2,3,4,5");
    }

    #[test]
    fn titles_follow_the_spec_table() {
        let t: Vec<String> = CATALOGUE.iter().map(SceneSpec::title).collect();
        assert_eq!(
            t[0],
            "Scene 1: parallax occlusion mapping, shadows ray-marched toward each light"
        );
        assert_eq!(t[2], "Scene 3: steep parallax (30 layers)");
        assert_eq!(
            t[4],
            "Scene 5: parallax occlusion mapping, shadows height-map approximation (soft)"
        );
    }
}
