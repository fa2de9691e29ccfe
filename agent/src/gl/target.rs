//! The offscreen render target: an FBO with a colour attachment (RGBA8 or RGBA32F), a depth
//! buffer and, for checks, extra RGBA32F attachments. Everything is a renderbuffer, deleted on
//! drop. Read-backs return rows top to bottom (image order), not GL's bottom-up order.

use glow::HasContext;

use super::calls::{record, record_n, Call};

/// Storage of colour attachment 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorFormat {
    Rgba8,
    Rgba32f,
}

/// Why a render target could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TargetError {
    /// The driver could not allocate the attachments: `GL_OUT_OF_MEMORY`, or the framebuffer
    /// incomplete for an attachment after its storage was requested (what a failed allocation
    /// leaves), or more bytes than the testing cap of [`RenderTarget::new`].
    #[error("not enough memory for a {width}x{height} render target: {why}")]
    OutOfMemory {
        width: u32,
        height: u32,
        why: String,
    },
    /// Anything else (a size out of range, an object GL would not create, an unsupported
    /// combination of attachments).
    #[error("{0}")]
    Other(String),
}

impl From<String> for TargetError {
    fn from(s: String) -> Self {
        TargetError::Other(s)
    }
}

/// An FBO with its attachments.
pub struct RenderTarget<'gl> {
    gl: &'gl glow::Context,
    fbo: glow::Framebuffer,
    color: glow::Renderbuffer,
    depth: glow::Renderbuffer,
    extra: Vec<glow::Renderbuffer>,
    draw_buffers: Vec<u32>,
    width: u32,
    height: u32,
    format: ColorFormat,
}

impl<'gl> RenderTarget<'gl> {
    /// `extra` adds that many RGBA32F attachments (1, 2, …) after the colour attachment.
    ///
    /// `memory_cap` is a testing aid: a target needing more bytes than this ([`Self::bytes`])
    /// fails as a driver that ran out of memory does, with [`TargetError::OutOfMemory`], so the
    /// callers' handling of that case can be tested on a machine that never runs out.
    pub fn new(
        gl: &'gl glow::Context,
        width: u32,
        height: u32,
        format: ColorFormat,
        extra: usize,
        memory_cap: Option<u64>,
    ) -> Result<Self, TargetError> {
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(TargetError::Other(format!(
                "render target size {width}x{height} is out of range"
            )));
        }
        let bytes = Self::bytes(width, height, format, extra);
        if let Some(cap) = memory_cap.filter(|&cap| bytes > cap) {
            return Err(TargetError::OutOfMemory {
                width,
                height,
                why: format!("{bytes} bytes, over the cap of {cap}"),
            });
        }
        let (w, h) = (width as i32, height as i32);
        // SAFETY: objects are created and attached here; all are deleted on drop (also when the
        // completeness check fails, through the owner built before it).
        unsafe {
            let fbo = gl.create_framebuffer()?;
            let color = gl.create_renderbuffer()?;
            let depth = gl.create_renderbuffer()?;
            let mut target = RenderTarget {
                gl,
                fbo,
                color,
                depth,
                extra: Vec::new(),
                draw_buffers: vec![glow::COLOR_ATTACHMENT0],
                width,
                height,
                format,
            };
            gl.bind_framebuffer(glow::FRAMEBUFFER, Some(fbo));
            let internal = match format {
                ColorFormat::Rgba8 => glow::RGBA8,
                ColorFormat::Rgba32f => glow::RGBA32F,
            };
            attach(gl, color, internal, glow::COLOR_ATTACHMENT0, w, h);
            attach(
                gl,
                depth,
                glow::DEPTH_COMPONENT24,
                glow::DEPTH_ATTACHMENT,
                w,
                h,
            );
            for i in 0..extra {
                let rb = gl.create_renderbuffer()?;
                target.extra.push(rb);
                let attachment = glow::COLOR_ATTACHMENT1 + i as u32;
                attach(gl, rb, glow::RGBA32F, attachment, w, h);
                target.draw_buffers.push(attachment);
            }
            gl.draw_buffers(&target.draw_buffers);
            gl.bind_renderbuffer(glow::RENDERBUFFER, None);
            allocated(gl, width, height)?;
            crate::check_gl!(gl, "creating the render target");
            Ok(target)
        }
    }

    /// Bytes of a target's attachments: the colour (4 or 16 per pixel), the 24-bit depth
    /// (stored in 4) and 16 per pixel for each extra RGBA32F attachment.
    pub fn bytes(width: u32, height: u32, format: ColorFormat, extra: usize) -> u64 {
        let color = match format {
            ColorFormat::Rgba8 => 4,
            ColorFormat::Rgba32f => 16,
        };
        u64::from(width) * u64::from(height) * (color + 4 + 16 * extra as u64)
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    pub fn format(&self) -> ColorFormat {
        self.format
    }

    /// Binds the FBO as the draw framebuffer, sets the viewport to the whole target and the
    /// clear values of [`RenderTarget::clear`]: state that lasts until someone else binds.
    pub fn bind(&self, clear: [f32; 4]) {
        record(Call::BindFramebuffer);
        record_n(Call::State, 3);
        // SAFETY: the FBO is alive and complete.
        unsafe {
            let gl = self.gl;
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(self.fbo));
            gl.viewport(0, 0, self.width as i32, self.height as i32);
            gl.clear_color(clear[0], clear[1], clear[2], clear[3]);
            gl.clear_depth_f64(1.0);
        }
    }

    /// Clears colour (to the value [`RenderTarget::bind`] set) and depth in one call; with
    /// extra attachments, each attachment is cleared on its own and those to `extra_clear`.
    /// The target must be bound.
    pub fn clear(&self, clear: [f32; 4], extra_clear: [f32; 4]) {
        // SAFETY: the bound FBO is this one (caller's contract); clears have no other needs.
        unsafe {
            let gl = self.gl;
            if self.extra.is_empty() {
                record(Call::Clear);
                gl.clear(glow::COLOR_BUFFER_BIT | glow::DEPTH_BUFFER_BIT);
                return;
            }
            record_n(Call::Clear, 2 + self.extra.len() as u64);
            gl.clear_buffer_f32_slice(glow::COLOR, 0, &clear);
            for i in 0..self.extra.len() {
                gl.clear_buffer_f32_slice(glow::COLOR, 1 + i as u32, &extra_clear);
            }
            gl.clear_buffer_f32_slice(glow::DEPTH, 0, &[1.0]);
        }
    }

    fn read_raw(&self, attachment: u32, format: u32, ty: u32, out: &mut [u8]) {
        // Reads through GL_READ_FRAMEBUFFER only, so the draw binding stays as it was.
        record_n(Call::BindFramebuffer, 2);
        record_n(Call::State, 2);
        record(Call::Sync);
        // SAFETY: `out` holds width*height*4 components of `ty`, checked by the callers.
        unsafe {
            let gl = self.gl;
            gl.bind_framebuffer(glow::READ_FRAMEBUFFER, Some(self.fbo));
            gl.read_buffer(attachment);
            gl.pixel_store_i32(glow::PACK_ALIGNMENT, 1);
            gl.read_pixels(
                0,
                0,
                self.width as i32,
                self.height as i32,
                format,
                ty,
                glow::PixelPackData::Slice(Some(out)),
            );
            gl.bind_framebuffer(glow::READ_FRAMEBUFFER, None);
            crate::check_gl!(gl, "reading pixels");
        }
    }

    /// Colour attachment 0 as RGBA8, rows top to bottom (float targets are clamped by GL).
    pub fn read_rgba8(&self) -> Vec<u8> {
        let mut out = vec![0u8; self.width as usize * self.height as usize * 4];
        self.read_raw(
            glow::COLOR_ATTACHMENT0,
            glow::RGBA,
            glow::UNSIGNED_BYTE,
            &mut out,
        );
        flip_rows(&mut out, self.width as usize * 4);
        out
    }

    /// Colour attachment `index` (0 = colour, 1.. = extra) as RGBA f32, rows top to bottom.
    pub fn read_rgba32f(&self, index: usize) -> Vec<f32> {
        let n = self.width as usize * self.height as usize * 4;
        let mut bytes = vec![0u8; n * 4];
        self.read_raw(
            glow::COLOR_ATTACHMENT0 + index as u32,
            glow::RGBA,
            glow::FLOAT,
            &mut bytes,
        );
        flip_rows(&mut bytes, self.width as usize * 16);
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }

    /// Number of extra attachments.
    pub fn extra_count(&self) -> usize {
        self.extra.len()
    }
}

/// Allocates `rb` as `internal` storage of `w`×`h` and attaches it to the bound framebuffer.
///
/// # Safety
/// `rb` is a live renderbuffer of `gl` and a framebuffer is bound to `GL_FRAMEBUFFER`.
unsafe fn attach(
    gl: &glow::Context,
    rb: glow::Renderbuffer,
    internal: u32,
    attachment: u32,
    w: i32,
    h: i32,
) {
    gl.bind_renderbuffer(glow::RENDERBUFFER, Some(rb));
    gl.renderbuffer_storage(glow::RENDERBUFFER, internal, w, h);
    gl.framebuffer_renderbuffer(glow::FRAMEBUFFER, attachment, glow::RENDERBUFFER, Some(rb));
}

/// Whether the attachments of the bound framebuffer were allocated: `GL_OUT_OF_MEMORY`, or an
/// attachment incomplete (what a failed allocation leaves), is [`TargetError::OutOfMemory`].
/// Read in every build (not only through `check_gl!`): running out of memory is an answer for
/// the caller, not a bug; any other pending error still panics in debug builds.
///
/// # Safety
/// A framebuffer of `gl` is bound to `GL_FRAMEBUFFER`.
unsafe fn allocated(gl: &glow::Context, width: u32, height: u32) -> Result<(), TargetError> {
    if let Err(e) = super::check_error(gl, "allocating the render target") {
        if e.code == super::error_name(glow::OUT_OF_MEMORY) {
            return Err(TargetError::OutOfMemory {
                width,
                height,
                why: e.to_string(),
            });
        }
        if cfg!(debug_assertions) {
            panic!("{} ({}:{})", e, file!(), line!());
        }
    }
    let status = gl.check_framebuffer_status(glow::FRAMEBUFFER);
    if status == glow::FRAMEBUFFER_INCOMPLETE_ATTACHMENT {
        return Err(TargetError::OutOfMemory {
            width,
            height,
            why: format!("framebuffer incomplete (status 0x{status:x})"),
        });
    }
    if status != glow::FRAMEBUFFER_COMPLETE {
        return Err(TargetError::Other(format!(
            "framebuffer incomplete (status 0x{status:x})"
        )));
    }
    Ok(())
}

fn flip_rows(data: &mut [u8], row: usize) {
    let rows = data.len() / row;
    for y in 0..rows / 2 {
        let (top, bottom) = data.split_at_mut((rows - 1 - y) * row);
        top[y * row..(y + 1) * row].swap_with_slice(&mut bottom[..row]);
    }
}

impl Drop for RenderTarget<'_> {
    fn drop(&mut self) {
        // SAFETY: made by this context, deleted once.
        unsafe {
            let gl = self.gl;
            gl.delete_framebuffer(self.fbo);
            gl.delete_renderbuffer(self.color);
            gl.delete_renderbuffer(self.depth);
            for rb in &self.extra {
                gl.delete_renderbuffer(*rb);
            }
        }
    }
}
