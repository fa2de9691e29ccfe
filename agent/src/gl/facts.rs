//! The raw EGL and GL queries behind [`crate::gpu_facts`]: the EGL device's DRM node, the
//! integer and extension answers of the current context, and probe contexts of each
//! core-profile version. Every failure is an `Err` or `None` for the caller to log, never a
//! panic: these facts describe a run, they are not needed to measure it.

use std::ffi::CStr;
use std::path::{Path, PathBuf};

use glow::HasContext;
use glutin::api::egl::config::Config;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::*;

use crate::gpu_facts::gl::{CoreContext, GlAnswers};

/// The answers of the context current on this thread.
pub struct Answers<'a>(pub &'a glow::Context);

impl GlAnswers for Answers<'_> {
    fn has_extension(&self, name: &str) -> bool {
        self.0.supported_extensions().contains(name)
    }

    fn integer(&self, pname: u32) -> Option<i64> {
        // Errors left by someone else must not be taken for this query's.
        let _ = super::check_error(self.0, "before a GPU fact query");
        // SAFETY: glGetIntegerv with one output value; an enum the context does not know only
        // raises GL_INVALID_ENUM, read just below.
        let value = unsafe { self.0.get_parameter_i32(pname) };
        match super::check_error(self.0, "glGetIntegerv") {
            Ok(()) => Some(i64::from(value)),
            Err(e) => {
                tracing::debug!("gpu facts: glGetIntegerv(0x{pname:04x}): {e}");
                None
            }
        }
    }
}

/// The DRM node of EGL device `index` (`EGL_EXT_device_drm`: `/dev/dri/card1`, else the
/// render node of `EGL_EXT_device_drm_render_node`); `None` for a device without one
/// (Mesa's software device).
pub fn drm_node(index: usize) -> Result<Option<PathBuf>, String> {
    let device = Device::query_devices()
        .map_err(|e| format!("querying EGL devices: {e}"))?
        .nth(index)
        .ok_or_else(|| format!("EGL device {index} is gone"))?;
    Ok(device
        .drm_device_node_path()
        .or(device.drm_render_device_node_path())
        .map(Path::to_path_buf))
}

/// Makes throw-away contexts on EGL device `index`'s display (the same `EGLDisplay` the
/// benchmark's context lives on: EGL hands out one per device). Use it on a thread of its own:
/// [`Prober::try_core`] makes its contexts current on the calling thread.
pub struct Prober {
    display: Display,
    config: Config,
}

impl Prober {
    pub fn new(index: usize) -> Result<Prober, String> {
        let device = Device::query_devices()
            .map_err(|e| format!("querying EGL devices: {e}"))?
            .nth(index)
            .ok_or_else(|| format!("EGL device {index} is gone"))?;
        let (display, config) = super::context::surfaceless_display(&device)?;
        Ok(Prober { display, config })
    }

    /// Makes a GL `major.minor` core context current on this thread, reads what it says about
    /// itself, and destroys it.
    pub fn try_core(&self, major: u8, minor: u8) -> Result<CoreContext, String> {
        let attributes = ContextAttributesBuilder::new()
            .with_profile(GlProfile::Core)
            .with_context_api(ContextApi::OpenGl(Some(Version::new(major, minor))))
            .build(None);
        // SAFETY: the config comes from this display.
        let not_current = unsafe { self.display.create_context(&self.config, &attributes) }
            .map_err(|e| format!("eglCreateContext: {e}"))?;
        let context = not_current
            .make_current_surfaceless()
            .map_err(|e| format!("eglMakeCurrent (surfaceless): {e}"))?;
        // SAFETY: the context is current on this thread; the loader returns EGL's pointers.
        let gl = unsafe {
            glow::Context::from_loader_function_cstr(|s: &CStr| self.display.get_proc_address(s))
        };
        let v = gl.version();
        let version = (!v.is_embedded).then_some((v.major, v.minor));
        // SAFETY: a plain string query on the current context.
        let glsl = unsafe { gl.get_parameter_string(glow::SHADING_LANGUAGE_VERSION) };
        drop(gl);
        if let Err(e) = context.make_not_current() {
            tracing::debug!("gpu facts: releasing the GL {major}.{minor} probe context: {e}");
        }
        Ok(CoreContext { version, glsl })
    }
}
