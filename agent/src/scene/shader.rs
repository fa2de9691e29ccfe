//! The program source of a scene: the shared GLSL under `shaders/` (embedded), a tiny
//! `#include "lib/x.glsl"` expander, and one `#define` per known flag in front.
//!
//! GLSL treats an undefined identifier in `#if` as 0, so a typo in a flag name would silently
//! switch a feature off; every `FEAT_*` name in the sources must be in [`KNOWN_FLAGS`] (a unit
//! test checks) and every known flag gets a `#define` line.

use super::params;
/// The SAFE_MATH limits, also as `#define EZ_MIN` / `LZ_MIN` in the sources.
pub use super::params::{EZ_MIN, LZ_MIN};
use super::{Features, Parallax, Shadow};

/// Every shader file, by the path `#include` uses (relative to `shaders/`).
pub const SOURCES: &[(&str, &str)] = &[
    ("scene.vert", include_str!("../../../shaders/scene.vert")),
    ("scene.frag", include_str!("../../../shaders/scene.frag")),
    (
        "lib/common.glsl",
        include_str!("../../../shaders/lib/common.glsl"),
    ),
    (
        "lib/lighting.glsl",
        include_str!("../../../shaders/lib/lighting.glsl"),
    ),
    (
        "lib/height.glsl",
        include_str!("../../../shaders/lib/height.glsl"),
    ),
    (
        "lib/parallax.glsl",
        include_str!("../../../shaders/lib/parallax.glsl"),
    ),
    (
        "lib/shadow.glsl",
        include_str!("../../../shaders/lib/shadow.glsl"),
    ),
];

/// The feature flags a program is compiled with; nothing else named `FEAT_*` may appear.
pub const KNOWN_FLAGS: &[&str] = &[
    "FEAT_SPECULAR",
    "FEAT_BUMP",
    "FEAT_PARALLAX",
    "FEAT_LAYERS",
    "FEAT_SHADOW",
    "FEAT_SHADOW_STEPS",
    "FEAT_EXTRA_GEOMETRY",
    "FEAT_DEBUG",
];

/// Why a source could not be assembled.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SourceError(pub String);

/// A source by its path under `shaders/`.
pub fn source(path: &str) -> Option<&'static str> {
    SOURCES.iter().find(|(p, _)| *p == path).map(|(_, s)| *s)
}

/// Replaces each `#include "path"` line by that file, recursively (depth ≤ 8). Each file is
/// included at most once per program (later includes of it are dropped), like `#pragma once`.
pub fn expand(path: &str) -> Result<String, SourceError> {
    let mut out = String::new();
    let mut seen = Vec::new();
    expand_into(path, 0, &mut seen, &mut out)?;
    Ok(out)
}

fn expand_into(
    path: &str,
    depth: usize,
    seen: &mut Vec<String>,
    out: &mut String,
) -> Result<(), SourceError> {
    if depth > 8 {
        return Err(SourceError(format!("#include nested too deep at {path}")));
    }
    if seen.iter().any(|s| s == path) {
        return Ok(());
    }
    seen.push(path.to_owned());
    let src = source(path).ok_or_else(|| SourceError(format!("no shader source {path:?}")))?;
    for line in src.lines() {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix("#include") {
            let name = rest
                .trim()
                .strip_prefix('"')
                .and_then(|r| r.strip_suffix('"'))
                .ok_or_else(|| SourceError(format!("bad #include line in {path}: {line}")))?;
            expand_into(name, depth + 1, seen, out)?;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    Ok(())
}

/// Compile-time settings of one program (the scene's features after overrides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgramConfig {
    pub features: Features,
    pub safe_math: bool,
    /// `FEAT_DEBUG`: the loop counter and the two debug outputs, for the stability check and
    /// the CPU reference only (never in a measured program).
    pub debug: bool,
    pub uv_scale: f32,
    /// Depth of the relief (`HEIGHT_SCALE`), [`params::HEIGHT_SCALE`] unless overridden.
    pub height_scale: f32,
}

/// A float as a GLSL literal (always with a decimal point or exponent).
fn glsl_float(v: f32) -> String {
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// The `#version` line and the `#define` block put in front of both stages.
pub fn header(cfg: &ProgramConfig) -> String {
    let f = &cfg.features;
    let parallax = match f.parallax {
        Parallax::None => 0,
        Parallax::Simple => 1,
        Parallax::Steep => 2,
        Parallax::Occlusion => 3,
    };
    let shadow = match f.shadow {
        Shadow::None => 0,
        Shadow::RayMarch => 1,
        Shadow::HeightMap => 2,
    };
    let flags: [(&str, u32); 8] = [
        ("FEAT_SPECULAR", f.specular as u32),
        ("FEAT_BUMP", f.bump as u32),
        ("FEAT_PARALLAX", parallax),
        ("FEAT_LAYERS", if parallax >= 2 { f.layers } else { 0 }),
        ("FEAT_SHADOW", shadow),
        (
            "FEAT_SHADOW_STEPS",
            if shadow == 1 { f.shadow_steps } else { 0 },
        ),
        ("FEAT_EXTRA_GEOMETRY", f.extra_geometry as u32),
        ("FEAT_DEBUG", cfg.debug as u32),
    ];
    debug_assert!(flags
        .iter()
        .map(|(n, _)| *n)
        .eq(KNOWN_FLAGS.iter().copied()));
    let mut s = String::from("#version 330 core\n");
    for (name, value) in flags {
        s.push_str(&format!("#define {name} {value}\n"));
    }
    s.push_str(&format!("#define SAFE_MATH {}\n", cfg.safe_math as u32));
    let consts: [(&str, f32); 12] = [
        ("ATT_C", params::ATT_C),
        ("ATT_L", params::ATT_L),
        ("ATT_Q", params::ATT_Q),
        ("SHININESS", params::SHININESS),
        ("MAT_DIFFUSE", params::MAT_DIFFUSE),
        ("MAT_SPECULAR", params::MAT_SPECULAR),
        ("EZ_MIN", params::EZ_MIN),
        ("LZ_MIN", params::LZ_MIN),
        ("UV_SCALE", cfg.uv_scale),
        ("HEIGHT_SCALE", cfg.height_scale),
        ("SHADOW_SOFTENING", params::SHADOW_SOFTENING),
        ("PI", std::f32::consts::PI),
    ];
    s.push_str(&format!("#define NUM_LIGHTS {}\n", params::NUM_LIGHTS));
    for (name, value) in consts {
        s.push_str(&format!("#define {name} {}\n", glsl_float(value)));
    }
    s
}

/// Vertex and fragment source of a program.
pub fn program_sources(cfg: &ProgramConfig) -> Result<(String, String), SourceError> {
    let head = header(cfg);
    Ok((
        head.clone() + &expand("scene.vert")?,
        head + &expand("scene.frag")?,
    ))
}

/// Every `FEAT_*` identifier in `text`.
pub fn feat_identifiers(text: &str) -> Vec<&str> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(pos) = text[i..].find("FEAT_") {
        let start = i + pos;
        let before_ok =
            start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_');
        let mut end = start + 5;
        while end < bytes.len() && (bytes[end].is_ascii_alphanumeric() || bytes[end] == b'_') {
            end += 1;
        }
        if before_ok {
            out.push(&text[start..end]);
        }
        i = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::REGISTRY;

    #[test]
    fn glsl_uses_only_known_flags() {
        for (path, src) in SOURCES {
            for name in feat_identifiers(src) {
                assert!(KNOWN_FLAGS.contains(&name), "{path}: unknown flag {name}");
            }
        }
        // The scan itself finds names (and would find a misspelt one).
        assert_eq!(
            feat_identifiers("#if FEAT_SPECULAR && FEAT_SPECULR\n"),
            ["FEAT_SPECULAR", "FEAT_SPECULR"]
        );
        assert!(feat_identifiers("MY_FEAT_X").is_empty());
    }

    #[test]
    fn every_known_flag_is_defined_once_and_used() {
        let all: String = SOURCES.iter().map(|(_, s)| *s).collect();
        for desc in &REGISTRY {
            let cfg = ProgramConfig {
                features: desc.features,
                safe_math: true,
                debug: false,
                uv_scale: 1.0,
                height_scale: params::HEIGHT_SCALE,
            };
            let head = header(&cfg);
            for flag in KNOWN_FLAGS {
                assert_eq!(
                    head.matches(&format!("#define {flag} ")).count(),
                    1,
                    "{flag}"
                );
                assert!(
                    feat_identifiers(&all).contains(flag),
                    "{flag} is never used"
                );
            }
            assert!(head.contains("#define SAFE_MATH 1"));
        }
    }

    #[test]
    fn includes_expand_once_and_unknown_ones_fail() {
        let frag = expand("scene.frag").unwrap();
        assert!(!frag.contains("#include"));
        assert_eq!(frag.matches("uniform Lights").count(), 1);
        assert!(expand("nope.glsl").is_err());
        let (v, f) = program_sources(&ProgramConfig {
            features: REGISTRY[0].features,
            safe_math: false,
            debug: true,
            uv_scale: 2.0,
            height_scale: 0.5,
        })
        .unwrap();
        assert!(v.starts_with("#version 330 core\n") && f.starts_with("#version 330 core\n"));
        assert!(f.contains("#define FEAT_PARALLAX 3") && f.contains("#define SAFE_MATH 0"));
        assert!(f.contains("#define UV_SCALE 2.0") && f.contains("#define FEAT_DEBUG 1"));
        assert!(f.contains("#define HEIGHT_SCALE 0.5") && f.contains("#define FEAT_LAYERS 30"));
    }
}
