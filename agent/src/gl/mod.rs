#![allow(unsafe_code)] // GL is an unsafe C API; every unsafe call of the agent lives here.
//! Every unsafe GL call of the agent: the headless context, programs, textures, meshes,
//! uniform buffers, render targets and timers; and the driver queries behind the run's GPU
//! facts ([`facts`]: EGL device, probe contexts; [`nvml`]: NVIDIA's library, loaded at run
//! time). Each GL object has an owner that deletes it on drop; nothing outside this module
//! touches a raw GL name. [`calls`] counts, by kind, the
//! calls the wrappers make, so tests can hold a frame to its budget.
//!
//! GL errors: [`check_error`] drains `glGetError`; the [`check_gl!`](crate::check_gl) macro calls
//! it after GL calls in debug builds and panics with the call site, so a wrong enum or a bad
//! buffer size is found by the tests instead of silently producing a black frame. Release builds
//! skip it (a `glGetError` per call would stall the pipeline that is being measured).

pub mod alloc_count;
pub mod buffer;
pub mod calls;
pub mod context;
pub mod facts;
pub mod mesh;
pub mod nvml;
pub mod program;
pub mod state;
pub mod target;
pub mod texture;
pub mod timer;

pub use context::{list_devices, ContextError, DeviceInfo, GlContext, GlInfo};

use glow::HasContext;

/// A GL error code read by [`check_error`], with what was being done.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{code} after {what}")]
pub struct GlError {
    /// The symbolic name, e.g. `GL_INVALID_ENUM`.
    pub code: &'static str,
    pub what: String,
}

/// The symbolic name of a `glGetError` code.
pub fn error_name(code: u32) -> &'static str {
    match code {
        glow::INVALID_ENUM => "GL_INVALID_ENUM",
        glow::INVALID_VALUE => "GL_INVALID_VALUE",
        glow::INVALID_OPERATION => "GL_INVALID_OPERATION",
        glow::INVALID_FRAMEBUFFER_OPERATION => "GL_INVALID_FRAMEBUFFER_OPERATION",
        glow::OUT_OF_MEMORY => "GL_OUT_OF_MEMORY",
        glow::STACK_OVERFLOW => "GL_STACK_OVERFLOW",
        glow::STACK_UNDERFLOW => "GL_STACK_UNDERFLOW",
        _ => "GL error (unknown code)",
    }
}

/// Drains `glGetError` and returns the first error, if any.
pub fn check_error(gl: &glow::Context, what: &str) -> Result<(), GlError> {
    let mut first = None;
    // Bounded: a lost context may report errors forever.
    for _ in 0..16 {
        // SAFETY: glGetError has no preconditions.
        let code = unsafe { gl.get_error() };
        if code == glow::NO_ERROR {
            break;
        }
        first.get_or_insert(code);
    }
    match first {
        None => Ok(()),
        Some(code) => Err(GlError {
            code: error_name(code),
            what: what.to_owned(),
        }),
    }
}

/// Debug builds: panics with the call site if a GL error is pending. Release builds: nothing.
#[macro_export]
macro_rules! check_gl {
    ($gl:expr, $what:expr) => {
        if cfg!(debug_assertions) {
            if let Err(e) = $crate::gl::check_error($gl, $what) {
                panic!("{} ({}:{})", e, file!(), line!());
            }
        }
    };
}

/// Simulates a GL call with a wrong enum, so a test can show [`check_gl!`](crate::check_gl)
/// catches it.
pub fn provoke_invalid_enum(gl: &glow::Context) {
    // SAFETY: an invalid target only raises GL_INVALID_ENUM.
    unsafe { gl.enable(0xFFFF_FFF0) };
}
