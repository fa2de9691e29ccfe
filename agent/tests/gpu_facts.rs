//! `machine.gpu` from the real driver: on llvmpipe (CI, this machine) only the GL versions are
//! known; on a GPU the PCI ids are too. Either way the benchmark's own context is still current
//! and working after the probe contexts came and went.

mod common;

use glperf_agent::gpu_facts;
use glperf_agent::scene::{self, TargetFormat};

#[test]
fn facts_of_this_driver_and_the_context_still_renders_after_the_probe() {
    let ctx = common::context();
    let before = ctx.info();
    let facts = gpu_facts::collect(&ctx).expect("some fact about any driver (its GL version)");
    let gl = facts.max_gl_version.as_deref().expect("max_gl_version");
    assert!(glperf_shared::validate::is_gl_version(gl), "{gl}");
    let (major, minor) = gl.split_once('.').expect("major.minor");
    let v: (u32, u32) = (major.parse().expect("major"), minor.parse().expect("minor"));
    assert!(v >= (3, 3), "{gl}");
    if let Some(glsl) = &facts.max_glsl_version {
        assert!(glperf_shared::validate::is_gl_version(glsl), "{glsl}");
        assert!(glsl.starts_with(major), "GL {gl}, GLSL {glsl}");
    }
    if ctx.device().software {
        // llvmpipe: no PCI device, no video memory, no clock of its own.
        assert_eq!(
            (facts.pci_vendor_id, facts.vram_mb, facts.max_core_clock_mhz),
            (None, None, None),
            "{facts:?}"
        );
        // Mesa's own GL version string names the same version its highest context has.
        assert!(before.version.starts_with(gl), "{} vs {gl}", before.version);
    }
    // The benchmark's context is current again (it never stopped being: the probe runs on its
    // own thread) and draws.
    assert_eq!(ctx.info(), before);
    let desc = scene::scene(1).expect("scene 1");
    let mut r = common::renderer(&ctx, desc, 32, TargetFormat::Rgba8);
    r.draw(0);
    r.finish();
    let px = r.read_rgba8();
    assert!(px.iter().any(|&b| b > 0), "a black frame after the probe");
    glperf_agent::gl::check_error(ctx.gl(), "after the probe").expect("no GL error");
}
