//! What the GL implementation itself says about the GPU: dedicated video memory
//! (`GL_NVX_gpu_memory_info`) and the highest core-profile version the driver creates a
//! context for. The answers come through [`GlAnswers`] and a probe closure, so the tests fake
//! them; the real ones are in [`crate::gl::facts`].
//!
//! Not `GL_ATI_meminfo`: it reports only *free* memory, which says nothing about the card.

/// `GL_GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX`: dedicated video memory, KiB.
pub const GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX: u32 = 0x9047;
/// The extension that defines it (NVIDIA's driver; Mesa's radeonsi and others too).
pub const NVX_GPU_MEMORY_INFO: &str = "GL_NVX_gpu_memory_info";

/// Core-profile versions tried, highest first; the agent needs 3.3, so nothing below.
pub const CORE_VERSIONS: [(u8, u8); 8] = [
    (4, 6),
    (4, 5),
    (4, 4),
    (4, 3),
    (4, 2),
    (4, 1),
    (4, 0),
    (3, 3),
];

/// The answers of a current GL context that the facts need.
pub trait GlAnswers {
    /// The context lists extension `name`.
    fn has_extension(&self, name: &str) -> bool;
    /// `glGetIntegerv(pname)`, `None` when it raised a GL error.
    fn integer(&self, pname: u32) -> Option<i64>;
}

/// Dedicated video memory from `GL_NVX_gpu_memory_info`, MiB.
pub fn vram_mb(gl: &dyn GlAnswers) -> Option<u32> {
    if !gl.has_extension(NVX_GPU_MEMORY_INFO) {
        tracing::debug!("gpu facts: no {NVX_GPU_MEMORY_INFO}");
        return None;
    }
    let kib = gl.integer(GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX)?;
    let mb = u32::try_from(kib / 1024).ok().filter(|mb| *mb > 0);
    if mb.is_none() {
        tracing::debug!("gpu facts: {NVX_GPU_MEMORY_INFO} gave {kib} KiB");
    }
    mb
}

/// What a context made for a probe said about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreContext {
    /// `GL_VERSION`'s `major.minor` as parsed, when it parsed (a driver may give more than was
    /// asked for).
    pub version: Option<(u32, u32)>,
    /// `GL_SHADING_LANGUAGE_VERSION`, e.g. `4.60 NVIDIA`.
    pub glsl: String,
}

/// The highest core-profile version `probe(major, minor)` makes a context for, as `4.6`, and
/// that context's GLSL version as `4.60` (`None` when its string does not start with a
/// version). Tries [`CORE_VERSIONS`] from the top and stops at the first that works.
pub fn highest_core_version(
    mut probe: impl FnMut(u8, u8) -> Result<CoreContext, String>,
) -> Option<(String, Option<String>)> {
    for (major, minor) in CORE_VERSIONS {
        match probe(major, minor) {
            Ok(ctx) => {
                let asked = (u32::from(major), u32::from(minor));
                let (ma, mi) = ctx.version.filter(|v| *v > asked).unwrap_or(asked);
                return Some((format!("{ma}.{mi}"), glsl_version(&ctx.glsl)));
            }
            Err(e) => tracing::debug!("gpu facts: no GL {major}.{minor} core context: {e}"),
        }
    }
    None
}

/// `4.60` from a `GL_SHADING_LANGUAGE_VERSION` such as `4.60 NVIDIA`, `4.50` or `4.6`
/// (the minor number written with two digits, as GLSL versions are).
pub fn glsl_version(s: &str) -> Option<String> {
    let head = s.split_whitespace().next()?;
    let mut parts = head.split('.');
    let (major, minor) = (parts.next()?, parts.next()?);
    let digits = |p: &str| !p.is_empty() && p.len() <= 2 && p.bytes().all(|b| b.is_ascii_digit());
    if !digits(major) || !digits(minor) {
        return None;
    }
    let minor = if minor.len() == 1 {
        format!("{minor}0")
    } else {
        minor.to_owned()
    };
    Some(format!("{major}.{minor}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::collections::HashMap;

    struct FakeGl {
        extensions: Vec<&'static str>,
        integers: HashMap<u32, i64>,
    }

    impl GlAnswers for FakeGl {
        fn has_extension(&self, name: &str) -> bool {
            self.extensions.contains(&name)
        }
        fn integer(&self, pname: u32) -> Option<i64> {
            self.integers.get(&pname).copied()
        }
    }

    #[test]
    fn vram_comes_from_nvx_in_kib() {
        let nvidia = FakeGl {
            extensions: vec!["GL_ARB_debug_output", NVX_GPU_MEMORY_INFO],
            integers: HashMap::from([(GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX, 1_572_864)]),
        };
        assert_eq!(vram_mb(&nvidia), Some(1536));
        // The enum answers but the extension is not listed: not trusted.
        let unlisted = FakeGl {
            extensions: vec!["GL_ATI_meminfo"],
            integers: nvidia.integers,
        };
        assert_eq!(vram_mb(&unlisted), None);
        // Listed, but the query fails or says 0.
        let failing = FakeGl {
            extensions: vec![NVX_GPU_MEMORY_INFO],
            integers: HashMap::new(),
        };
        assert_eq!(vram_mb(&failing), None);
        let zero = FakeGl {
            extensions: vec![NVX_GPU_MEMORY_INFO],
            integers: HashMap::from([(GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX, 512)]),
        };
        assert_eq!(vram_mb(&zero), None);
    }

    #[test]
    fn the_highest_core_context_wins_and_its_glsl_is_read() {
        // llvmpipe: 4.6 fails, 4.5 works.
        let asked = RefCell::new(Vec::new());
        let got = highest_core_version(|major, minor| {
            asked.borrow_mut().push((major, minor));
            if (major, minor) > (4, 5) {
                Err("EGL_BAD_MATCH".into())
            } else {
                Ok(CoreContext {
                    version: Some((4, 5)),
                    glsl: "4.50".into(),
                })
            }
        });
        assert_eq!(got, Some(("4.5".into(), Some("4.50".into()))));
        assert_eq!(*asked.borrow(), [(4, 6), (4, 5)]);
        // NVIDIA: the first try works.
        let got = highest_core_version(|_, _| {
            Ok(CoreContext {
                version: Some((4, 6)),
                glsl: "4.60 NVIDIA".into(),
            })
        });
        assert_eq!(got, Some(("4.6".into(), Some("4.60".into()))));
        // Only 3.3 works, and the driver reports more than asked: what it reports counts.
        let got = highest_core_version(|major, _| {
            if major == 3 {
                Ok(CoreContext {
                    version: Some((3, 3)),
                    glsl: "3.30 - Build 27.20".into(),
                })
            } else {
                Err("no".into())
            }
        });
        assert_eq!(got, Some(("3.3".into(), Some("3.30".into()))));
        let got = highest_core_version(|_, _| {
            Ok(CoreContext {
                version: Some((4, 6)),
                glsl: String::new(),
            })
        });
        assert_eq!(got, Some(("4.6".into(), None)));
        // Nothing works (a GLES-only driver): nothing known.
        assert_eq!(highest_core_version(|_, _| Err("no".into())), None);
    }

    #[test]
    fn glsl_versions_are_major_dot_two_digits() {
        assert_eq!(glsl_version("4.60 NVIDIA").as_deref(), Some("4.60"));
        assert_eq!(glsl_version("4.50").as_deref(), Some("4.50"));
        assert_eq!(glsl_version("4.6").as_deref(), Some("4.60"));
        assert_eq!(glsl_version("4.60.1").as_deref(), Some("4.60"));
        assert_eq!(glsl_version("OpenGL ES GLSL ES 3.20"), None);
        assert_eq!(glsl_version(""), None);
        assert_eq!(glsl_version("4.600"), None);
    }
}
