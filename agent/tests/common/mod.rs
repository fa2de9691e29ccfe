//! What the integration tests share: the headless context and scene renderers built from a
//! registry entry for the GL tests, and a real server ([`server`]) for the submission tests.
//!
//! Each test binary compiles its own copy and uses only part of it.
#![allow(dead_code)]

pub mod server;

use glperf_agent::gl::GlContext;
use glperf_agent::scene::{Overrides, SceneDesc, SceneRenderer, TargetFormat};

/// A headless context on the default device; the message says what to install when there is
/// none (llvmpipe in CI).
pub fn context() -> GlContext {
    GlContext::headless(None).expect("a headless GL context (install libegl-mesa0 libgl1-mesa-dri)")
}

/// The scene as declared at `size`×`size`.
pub fn renderer<'a>(
    ctx: &'a GlContext,
    desc: &SceneDesc,
    size: u32,
    format: TargetFormat,
) -> SceneRenderer<'a> {
    renderer_with(ctx, desc, size, format, &Overrides::default())
}

/// The scene with `ov` at `size`×`size`; a scene that cannot be set up fails the test with its
/// id and the error.
pub fn renderer_with<'a>(
    ctx: &'a GlContext,
    desc: &SceneDesc,
    size: u32,
    format: TargetFormat,
    ov: &Overrides,
) -> SceneRenderer<'a> {
    SceneRenderer::new(ctx, desc, size, size, format, ov)
        .unwrap_or_else(|e| panic!("scene {}: {e}", desc.id))
}
