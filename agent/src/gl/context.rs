//! The headless OpenGL context: EGL device platform, GL 3.3 core, surfaceless.
//!
//! The path follows glutin's `egl_device` example: `Device::query_devices()` →
//! `Display::with_device` → a config with *no* surface type (the default template asks for
//! window surfaces, which a device display does not have) → a GL 3.3 core context →
//! `make_current_surfaceless()`. Everything is then drawn into an FBO ([`super::target`]), so no
//! window and no display server are needed.
//!
//! This file and [`super::facts`] (the EGL device's DRM node, probe contexts) are the agent's
//! only EGL code; `docs/porting.md` says what replaces them with WGL (Windows) or CGL (macOS).

#[cfg(not(target_os = "linux"))]
compile_error!(
    "glperf-agent makes its OpenGL context through EGL devices, on Linux only: docs/porting.md \
     says what a port changes (agent/src/gl/context.rs, agent/src/gl/facts.rs)"
);

use std::cell::Cell;
use std::ffi::CStr;
use std::fmt::Write as _;

use glow::HasContext;
use glutin::api::egl::context::PossiblyCurrentContext;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::config::{Api, ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::*;

/// What to install when no context can be made (Debian/Ubuntu package names).
const INSTALL_HINT: &str = "install Mesa's EGL and DRI drivers (Debian/Ubuntu: \
     `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`; Fedora: `mesa-libEGL mesa-dri-drivers`), \
     or the vendor's EGL driver for a GPU";

/// Why no headless context could be made. The message names what was tried and what to install.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    /// libEGL is missing or exposes no device enumeration (`EGL_EXT_device_enumeration`).
    #[error("no EGL device found: querying EGL devices failed ({reason}); {INSTALL_HINT}")]
    NoEgl { reason: String },
    /// EGL works but lists no device at all.
    #[error("no EGL device found: EGL lists 0 devices; {INSTALL_HINT}")]
    NoDevice,
    /// `--device N` named a device that does not exist.
    #[error("EGL device {index} does not exist (found {count}; see --list-devices)")]
    BadIndex { index: usize, count: usize },
    /// Every device was tried and none gave a GL 3.3 core context.
    #[error("no OpenGL 3.3 core context could be made; tried: {tried}; {INSTALL_HINT}")]
    AllFailed { tried: String },
}

/// One EGL device as `--list-devices` shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Position in EGL's device list (what `--device N` takes).
    pub index: usize,
    /// Vendor and name from `EGL_EXT_device_query_name`, else the DRM node, else "unknown".
    pub name: String,
    /// Mesa's software device (`EGL_MESA_device_software`, i.e. llvmpipe/softpipe).
    pub software: bool,
}

/// The GL strings of a context, for the run's `machine` section.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GlInfo {
    pub vendor: String,
    pub renderer: String,
    pub version: String,
    pub glsl_version: String,
    /// How the context was made, e.g. `egl-device surfaceless, GL 3.3 core, device 0: Mesa llvmpipe`.
    pub context: String,
}

/// An owned headless context: the EGL display, the current GL context and its glow loader.
///
/// Field order matters for drop: the glow wrapper goes first, then the context, then the display.
pub struct GlContext {
    gl: glow::Context,
    _context: PossiblyCurrentContext,
    _display: Display,
    device: DeviceInfo,
    /// Who bound the state that is current now ([`GlContext::state_owner`]); 0 = nobody.
    state_owner: Cell<u64>,
    /// The last id handed out by [`GlContext::new_state_owner`].
    last_owner: Cell<u64>,
}

fn describe(index: usize, device: &Device) -> DeviceInfo {
    let software = device.extensions().contains("EGL_MESA_device_software");
    let mut name = String::new();
    if let Some(vendor) = device.vendor() {
        name.push_str(vendor);
    }
    if let Some(n) = device.name() {
        if !name.is_empty() {
            name.push(' ');
        }
        name.push_str(n);
    }
    if name.is_empty() {
        name = match device
            .drm_render_device_node_path()
            .or(device.drm_device_node_path())
        {
            Some(path) => path.display().to_string(),
            None if software => "Mesa software renderer".to_owned(),
            None => "unknown".to_owned(),
        };
    }
    DeviceInfo {
        index,
        name,
        software,
    }
}

fn query() -> Result<Vec<(DeviceInfo, Device)>, ContextError> {
    let devices = Device::query_devices().map_err(|e| ContextError::NoEgl {
        reason: e.to_string(),
    })?;
    Ok(devices
        .enumerate()
        .map(|(i, d)| (describe(i, &d), d))
        .collect())
}

/// Every EGL device, in EGL's order (hardware and Mesa's software device alike).
pub fn list_devices() -> Result<Vec<DeviceInfo>, ContextError> {
    Ok(query()?.into_iter().map(|(info, _)| info).collect())
}

impl GlContext {
    /// Makes a surfaceless GL 3.3 core context.
    ///
    /// `None` prefers a hardware device over Mesa's software one (and falls back to the next
    /// device when one fails); `Some(n)` uses device `n` only.
    pub fn headless(device: Option<usize>) -> Result<GlContext, ContextError> {
        let devices = query()?;
        if devices.is_empty() {
            return Err(ContextError::NoDevice);
        }
        let mut order: Vec<usize> = match device {
            Some(index) if index >= devices.len() => {
                return Err(ContextError::BadIndex {
                    index,
                    count: devices.len(),
                })
            }
            Some(index) => vec![index],
            None => (0..devices.len()).collect(),
        };
        // Stable sort: hardware first, EGL's order otherwise.
        order.sort_by_key(|&i| devices[i].0.software);
        let mut tried = String::new();
        for i in order {
            let (info, dev) = &devices[i];
            match Self::on_device(info, dev) {
                Ok(ctx) => return Ok(ctx),
                Err(e) => {
                    if !tried.is_empty() {
                        tried.push_str("; ");
                    }
                    let _ = write!(tried, "device {} ({}): {e}", info.index, info.name);
                }
            }
        }
        Err(ContextError::AllFailed { tried })
    }

    fn on_device(info: &DeviceInfo, device: &Device) -> Result<GlContext, String> {
        let (display, config) = surfaceless_display(device)?;
        let attributes = ContextAttributesBuilder::new()
            .with_profile(GlProfile::Core)
            .with_context_api(ContextApi::OpenGl(Some(Version::new(3, 3))))
            .build(None);
        // SAFETY: the config comes from this display.
        let not_current = unsafe { display.create_context(&config, &attributes) }
            .map_err(|e| format!("eglCreateContext (GL 3.3 core): {e}"))?;
        let context = not_current
            .make_current_surfaceless()
            .map_err(|e| format!("eglMakeCurrent (surfaceless): {e}"))?;
        // SAFETY: the context is current on this thread; the loader returns EGL's pointers.
        let gl = unsafe {
            glow::Context::from_loader_function_cstr(|s: &CStr| display.get_proc_address(s))
        };
        Ok(GlContext {
            gl,
            _context: context,
            _display: display,
            device: info.clone(),
            state_owner: Cell::new(0),
            last_owner: Cell::new(0),
        })
    }

    /// The glow function table of the current context.
    pub fn gl(&self) -> &glow::Context {
        &self.gl
    }

    /// A new id (never 0) for something that binds long-lived state on this context, e.g. a
    /// scene renderer. Several renderers share one context (the measurement interleaves
    /// scenes); each marks the state it bound with its id ([`GlContext::set_state_owner`]) and
    /// rebinds only when the mark is someone else's, so a frame binds nothing while it runs
    /// alone and the right things after another renderer ran.
    pub fn new_state_owner(&self) -> u64 {
        let id = self.last_owner.get() + 1;
        self.last_owner.set(id);
        id
    }

    /// The id of whoever bound the current long-lived state (0: nobody, or unknown).
    pub fn state_owner(&self) -> u64 {
        self.state_owner.get()
    }

    /// Marks the current long-lived state as bound by `id` (0: unknown, everyone rebinds).
    pub fn set_state_owner(&self, id: u64) {
        self.state_owner.set(id);
    }

    /// The EGL device the context runs on.
    pub fn device(&self) -> &DeviceInfo {
        &self.device
    }

    /// GL vendor/renderer/version strings and a line saying how the context was made.
    pub fn info(&self) -> GlInfo {
        // SAFETY: plain string queries on the current context.
        let (vendor, renderer, version, glsl_version) = unsafe {
            (
                self.gl.get_parameter_string(glow::VENDOR),
                self.gl.get_parameter_string(glow::RENDERER),
                self.gl.get_parameter_string(glow::VERSION),
                self.gl.get_parameter_string(glow::SHADING_LANGUAGE_VERSION),
            )
        };
        let context = format!(
            "egl-device surfaceless, GL 3.3 core, device {}: {}{}",
            self.device.index,
            self.device.name,
            if self.device.software {
                " (software)"
            } else {
                ""
            }
        );
        GlInfo {
            vendor,
            renderer,
            version,
            glsl_version,
            context,
        }
    }
}

/// The EGL display of `device` and a desktop-OpenGL config without surfaces (the default
/// template asks for window surfaces, which a headless device has none of): what both the
/// benchmark's context and the GPU-facts probe contexts are made from.
pub(super) fn surfaceless_display(
    device: &Device,
) -> Result<(Display, glutin::api::egl::config::Config), String> {
    // SAFETY: no raw display handle is passed; glutin owns the EGLDisplay it opens (and
    // terminates it on drop only where EGL counts references to it).
    let display = unsafe { Display::with_device(device, None) }
        .map_err(|e| format!("eglGetPlatformDisplay: {e}"))?;
    let template = ConfigTemplateBuilder::new()
        .with_api(Api::OPENGL)
        .with_surface_type(ConfigSurfaceTypes::empty())
        .build();
    // SAFETY: the template holds no raw window handle.
    let config = unsafe { display.find_configs(template) }
        .map_err(|e| format!("eglChooseConfig: {e}"))?
        .next()
        .ok_or("no EGL config for desktop OpenGL without surfaces")?;
    Ok((display, config))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_say_what_to_install() {
        for e in [
            ContextError::NoEgl {
                reason: "libEGL.so.1 not found".into(),
            },
            ContextError::NoDevice,
            ContextError::AllFailed {
                tried: "device 0 (x): eglCreateContext failed".into(),
            },
        ] {
            let msg = e.to_string();
            assert!(
                msg.contains("libegl-mesa0") && msg.contains("libgl1-mesa-dri"),
                "{msg}"
            );
        }
        let msg = ContextError::NoEgl {
            reason: "libEGL.so.1 not found".into(),
        }
        .to_string();
        assert!(msg.starts_with("no EGL device found") && msg.contains("libEGL.so.1 not found"));
        let msg = ContextError::AllFailed {
            tried: "device 0 (x): boom".into(),
        }
        .to_string();
        assert!(msg.contains("device 0 (x): boom"));
    }
}
