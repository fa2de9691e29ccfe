//! Fixed-function state of a scene pass and synchronisation, as safe calls.

use glow::HasContext;

use super::calls::{record, record_n, Call};

/// Depth test on, back faces culled (every mesh winds counter-clockwise seen from the side its
/// normal points to), no blending.
pub fn scene_pass(gl: &glow::Context) {
    record_n(Call::State, 6);
    // SAFETY: plain state changes.
    unsafe {
        gl.enable(glow::DEPTH_TEST);
        gl.depth_func(glow::LESS);
        gl.enable(glow::CULL_FACE);
        gl.cull_face(glow::BACK);
        gl.front_face(glow::CCW);
        gl.disable(glow::BLEND);
    }
}

/// `glFinish`: returns when every queued command has completed.
pub fn finish(gl: &glow::Context) {
    record(Call::Sync);
    // SAFETY: no preconditions.
    unsafe { gl.finish() };
}

/// `glFlush`.
pub fn flush(gl: &glow::Context) {
    record(Call::Sync);
    // SAFETY: no preconditions.
    unsafe { gl.flush() };
}
