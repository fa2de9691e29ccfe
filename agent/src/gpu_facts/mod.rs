//! What the GPU is, beside how fast it is: the run's `machine.gpu` (PCI ids, video memory,
//! highest core clock, highest core-profile GL version), like the thesis's chapter 6 listing
//! "GPU clock: 600 MHz, OpenGL 3.2".
//!
//! Each fact comes from one source, and a source that fails (a missing file, an extension the
//! driver lacks, no NVML) leaves its facts unknown, logged at debug level; the run never fails
//! for it. Nothing is guessed:
//!
//! | fact | source |
//! |---|---|
//! | PCI vendor, device, revision | the EGL device's DRM node (`EGL_EXT_device_drm`) → sysfs ([`sysfs`]) |
//! | video memory | `GL_NVX_gpu_memory_info`, else amdgpu's `mem_info_vram_total` |
//! | highest core clock | amdgpu's `pp_dpm_sclk`, i915/xe frequencies (sysfs), else NVML for NVIDIA |
//! | highest GL / GLSL version | the highest core context the driver creates, 4.6 down to 3.3 ([`gl`]) |
//!
//! A software renderer (llvmpipe) has no DRM node, no video memory and no clock of its own: only
//! its GL versions are recorded (the run still names its CPU, as before).

pub mod gl;
pub mod sysfs;

use std::path::Path;

use glperf_shared::GpuFacts;

use crate::gl::GlContext;
use gl::GlAnswers;
use sysfs::SysfsFacts;

/// PCI vendor id of NVIDIA.
pub const PCI_VENDOR_NVIDIA: u32 = 0x10de;

/// Reads every fact about the GPU `ctx` runs on; `None` when nothing is known. Call it on the
/// thread `ctx` is current on.
pub fn collect(ctx: &GlContext) -> Option<GpuFacts> {
    let device = ctx.device();
    let node = crate::gl::facts::drm_node(device.index).unwrap_or_else(|e| {
        tracing::debug!("gpu facts: DRM node of EGL device {}: {e}", device.index);
        None
    });
    let sysfs = match node.as_deref().and_then(sysfs::node_name) {
        Some(name) => sysfs::read(Path::new("/"), &name),
        None => {
            tracing::debug!(
                "gpu facts: EGL device {} ({}) has no DRM node",
                device.index,
                device.name
            );
            SysfsFacts::default()
        }
    };
    tracing::debug!("gpu facts: sysfs {sysfs:?}");
    let vendor = ctx.info().vendor;
    let facts = assemble(
        &sysfs,
        &crate::gl::facts::Answers(ctx.gl()),
        device.software,
        &vendor,
        |bus| {
            crate::gl::nvml::max_graphics_clock_mhz(bus)
                .map_err(|e| tracing::debug!("gpu facts: NVML: {e}"))
                .ok()
        },
        probe_versions(device.index),
    );
    tracing::debug!("gpu facts: {facts:?}");
    (!facts.is_empty()).then_some(facts)
}

/// The highest core-profile version on EGL device `index`, probed on a thread of its own so
/// the benchmark's context stays current on this one.
fn probe_versions(index: usize) -> Option<(String, Option<String>)> {
    let probed = std::thread::scope(|s| {
        s.spawn(move || {
            let prober = crate::gl::facts::Prober::new(index)?;
            Ok::<_, String>(gl::highest_core_version(|major, minor| {
                prober.try_core(major, minor)
            }))
        })
        .join()
    });
    match probed {
        Ok(Ok(v)) => v,
        Ok(Err(e)) => {
            tracing::debug!("gpu facts: no GL version probe: {e}");
            None
        }
        Err(_) => {
            tracing::debug!("gpu facts: the GL version probe panicked");
            None
        }
    }
}

/// The facts from what each source answered. `nvml_clock(bus_id)` is asked only for an
/// NVIDIA GPU whose sysfs gave no clock; `versions` is [`gl::highest_core_version`]'s answer.
pub fn assemble(
    sysfs: &SysfsFacts,
    gl: &dyn GlAnswers,
    software: bool,
    gl_vendor: &str,
    nvml_clock: impl FnOnce(Option<&str>) -> Option<u32>,
    versions: Option<(String, Option<String>)>,
) -> GpuFacts {
    let (max_gl_version, max_glsl_version) = match versions {
        Some((gl, glsl)) => (Some(gl), glsl),
        None => (None, None),
    };
    let mut facts = GpuFacts {
        pci_vendor_id: sysfs.pci_vendor_id,
        pci_device_id: sysfs.pci_device_id,
        pci_revision: sysfs.pci_revision,
        max_gl_version,
        max_glsl_version,
        ..GpuFacts::default()
    };
    if software {
        // A software renderer's "video memory" would be the machine's, its clock the CPU's.
        return facts;
    }
    facts.vram_mb = gl::vram_mb(gl).or(sysfs.vram_mb);
    let nvidia = match sysfs.pci_vendor_id {
        Some(v) => v == PCI_VENDOR_NVIDIA,
        None => gl_vendor.to_ascii_uppercase().contains("NVIDIA"),
    };
    facts.max_core_clock_mhz = sysfs.max_core_clock_mhz.or_else(|| {
        if nvidia {
            nvml_clock(sysfs.pci_bus_id.as_deref())
        } else {
            None
        }
    });
    facts
}

/// One line for the agent's table header, e.g. `PCI 10de:06c0 rev a3, 1536 MB VRAM, 700 MHz
/// max core clock, max GL 4.6 core (GLSL 4.60)`; only what is known.
pub fn describe(f: &GpuFacts) -> String {
    let mut parts: Vec<String> = Vec::new();
    match (f.pci_vendor_id, f.pci_device_id) {
        (Some(v), Some(d)) => {
            let mut pci = format!("PCI {v:04x}:{d:04x}");
            if let Some(r) = f.pci_revision {
                pci.push_str(&format!(" rev {r:02x}"));
            }
            parts.push(pci);
        }
        (Some(v), None) => parts.push(format!("PCI vendor {v:04x}")),
        _ => {}
    }
    if let Some(mb) = f.vram_mb {
        parts.push(format!("{mb} MB VRAM"));
    }
    if let Some(mhz) = f.max_core_clock_mhz {
        parts.push(format!("{mhz} MHz max core clock"));
    }
    if let Some(v) = &f.max_gl_version {
        let mut s = format!("max GL {v} core");
        if let Some(glsl) = &f.max_glsl_version {
            s.push_str(&format!(" (GLSL {glsl})"));
        }
        parts.push(s);
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// GL answers: `vram_kib` from `GL_NVX_gpu_memory_info` when given.
    struct Fake {
        vram_kib: Option<i64>,
    }

    impl GlAnswers for Fake {
        fn has_extension(&self, name: &str) -> bool {
            name == gl::NVX_GPU_MEMORY_INFO && self.vram_kib.is_some()
        }
        fn integer(&self, pname: u32) -> Option<i64> {
            (pname == gl::GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX)
                .then_some(self.vram_kib)
                .flatten()
        }
    }

    fn versions(gl: &str, glsl: &str) -> Option<(String, Option<String>)> {
        Some((gl.to_owned(), Some(glsl.to_owned())))
    }

    #[test]
    fn nvidia_takes_vram_from_gl_and_the_clock_from_nvml_by_bus_id() {
        let sysfs = SysfsFacts {
            pci_vendor_id: Some(0x10de),
            pci_device_id: Some(0x2684),
            pci_revision: Some(0xa1),
            pci_bus_id: Some("0000:01:00.0".into()),
            driver: Some("nvidia".into()),
            ..SysfsFacts::default()
        };
        let asked = Cell::new(None);
        let f = assemble(
            &sysfs,
            &Fake {
                vram_kib: Some(24_563_712),
            },
            false,
            "NVIDIA Corporation",
            |bus| {
                asked.set(bus.map(str::to_owned));
                Some(3105)
            },
            versions("4.6", "4.60"),
        );
        assert_eq!(asked.take().as_deref(), Some("0000:01:00.0"));
        assert_eq!(
            f,
            GpuFacts {
                pci_vendor_id: Some(0x10de),
                pci_device_id: Some(0x2684),
                pci_revision: Some(0xa1),
                vram_mb: Some(23988),
                max_core_clock_mhz: Some(3105),
                max_gl_version: Some("4.6".into()),
                max_glsl_version: Some("4.60".into()),
            }
        );
        assert_eq!(
            describe(&f),
            "PCI 10de:2684 rev a1, 23988 MB VRAM, 3105 MHz max core clock, max GL 4.6 core (GLSL 4.60)"
        );
    }

    #[test]
    fn amdgpu_takes_what_sysfs_says_when_gl_has_no_answer_and_never_asks_nvml() {
        let sysfs = SysfsFacts {
            pci_vendor_id: Some(0x1002),
            pci_device_id: Some(0x73bf),
            vram_mb: Some(16368),
            max_core_clock_mhz: Some(2575),
            ..SysfsFacts::default()
        };
        let f = assemble(
            &sysfs,
            &Fake { vram_kib: None },
            false,
            "AMD",
            |_| panic!("NVML asked about an AMD GPU"),
            versions("4.6", "4.60"),
        );
        assert_eq!((f.vram_mb, f.max_core_clock_mhz), (Some(16368), Some(2575)));
        // GL_NVX_gpu_memory_info (radeonsi has it) wins over sysfs when both answer.
        let f = assemble(
            &sysfs,
            &Fake {
                vram_kib: Some(8 * 1024 * 1024),
            },
            false,
            "AMD",
            |_| None,
            None,
        );
        assert_eq!(f.vram_mb, Some(8192));
        assert_eq!(f.max_gl_version, None);
    }

    #[test]
    fn nvidia_in_a_container_without_a_drm_node_asks_nvml_without_a_bus_id() {
        let asked = Cell::new(false);
        let f = assemble(
            &SysfsFacts::default(),
            &Fake {
                vram_kib: Some(81_559_552),
            },
            false,
            "NVIDIA Corporation",
            |bus| {
                assert_eq!(bus, None);
                asked.set(true);
                None
            },
            versions("4.6", "4.60"),
        );
        assert!(asked.get());
        assert_eq!(f.pci_vendor_id, None);
        assert_eq!(f.vram_mb, Some(79648));
        assert_eq!(f.max_core_clock_mhz, None);
    }

    #[test]
    fn a_software_renderer_records_only_its_gl_versions() {
        let f = assemble(
            &SysfsFacts::default(),
            &Fake {
                vram_kib: Some(16 * 1024 * 1024),
            },
            true,
            "Mesa",
            |_| panic!("NVML asked about llvmpipe"),
            versions("4.5", "4.50"),
        );
        assert_eq!(
            f,
            GpuFacts {
                max_gl_version: Some("4.5".into()),
                max_glsl_version: Some("4.50".into()),
                ..GpuFacts::default()
            }
        );
        assert_eq!(describe(&f), "max GL 4.5 core (GLSL 4.50)");
        // Nothing at all: empty, and the agent then leaves machine.gpu out.
        let none = assemble(
            &SysfsFacts::default(),
            &Fake { vram_kib: None },
            true,
            "Mesa",
            |_| None,
            None,
        );
        assert!(none.is_empty());
        assert_eq!(describe(&none), "");
    }

    #[test]
    fn the_table_header_lists_the_facts_when_there_are_any() {
        let mut run = glperf_shared::fixture::RunBuilder::new().build();
        let t = crate::report::table(&run, &|n| format!("tech{n}"));
        assert!(!t.contains("GPU: "), "{t}");
        run.machine.gpu = Some(GpuFacts {
            pci_vendor_id: Some(0x10de),
            pci_device_id: Some(0x06c0),
            vram_mb: Some(1536),
            ..GpuFacts::default()
        });
        let t = crate::report::table(&run, &|n| format!("tech{n}"));
        assert!(
            t.contains("\nGPU:         PCI 10de:06c0, 1536 MB VRAM\n"),
            "{t}"
        );
        run.machine.gpu = Some(GpuFacts::default());
        let t = crate::report::table(&run, &|n| format!("tech{n}"));
        assert!(!t.contains("GPU: "), "{t}");
    }
}
