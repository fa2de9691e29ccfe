//! 2D textures: repeat wrapping, bilinear filtering without mipmaps (as the thesis, §5.4.1:
//! `GL_LINEAR` for minification and magnification, one level), deleted on drop.
//!
//! Without mip levels every fetch reads level 0, so the shaders need no LOD: the loops read
//! with `textureLod(…, 0.0)` (no derivatives, which are undefined in divergent control flow,
//! and about a quarter cheaper than `textureGrad` on llvmpipe). Distant relief aliases more
//! than it would with mipmaps; that is the thesis's choice and part of what it measured.

use glow::HasContext;

use super::calls::{record, record_n, Call};

/// Pixel layout of the data handed to [`Texture::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelFormat {
    /// One byte per texel (height maps), sampled as `.r`.
    R8,
    /// Four bytes per texel.
    Rgba8,
}

/// A single-level 2D texture, deleted on drop.
pub struct Texture<'gl> {
    gl: &'gl glow::Context,
    raw: glow::Texture,
}

impl<'gl> Texture<'gl> {
    /// Uploads `data` (rows in order: row 0 goes to t = 0) as the only level.
    pub fn new(
        gl: &'gl glow::Context,
        width: u32,
        height: u32,
        format: TexelFormat,
        data: &[u8],
    ) -> Result<Self, String> {
        let (internal, fmt, bpp) = match format {
            TexelFormat::R8 => (glow::R8, glow::RED, 1),
            TexelFormat::Rgba8 => (glow::RGBA8, glow::RGBA, 4),
        };
        let expected = width as usize * height as usize * bpp;
        if data.len() != expected {
            return Err(format!(
                "texture data is {} bytes, expected {expected}",
                data.len()
            ));
        }
        // SAFETY: the size was checked above; the texture is deleted on drop.
        unsafe {
            let raw = gl.create_texture()?;
            gl.bind_texture(glow::TEXTURE_2D, Some(raw));
            gl.pixel_store_i32(glow::UNPACK_ALIGNMENT, 1);
            gl.tex_image_2d(
                glow::TEXTURE_2D,
                0,
                internal as i32,
                width as i32,
                height as i32,
                0,
                fmt,
                glow::UNSIGNED_BYTE,
                glow::PixelUnpackData::Slice(Some(data)),
            );
            // One level: GL_TEXTURE_MAX_LEVEL 0 makes the texture complete without a mip chain.
            let params = [
                (glow::TEXTURE_WRAP_S, glow::REPEAT),
                (glow::TEXTURE_WRAP_T, glow::REPEAT),
                (glow::TEXTURE_MIN_FILTER, glow::LINEAR),
                (glow::TEXTURE_MAG_FILTER, glow::LINEAR),
                (glow::TEXTURE_MAX_LEVEL, 0),
            ];
            for (p, v) in params {
                gl.tex_parameter_i32(glow::TEXTURE_2D, p, v as i32);
            }
            gl.bind_texture(glow::TEXTURE_2D, None);
            crate::check_gl!(gl, "uploading a texture");
            Ok(Texture { gl, raw })
        }
    }

    /// Binds the texture to texture unit `unit`.
    pub fn bind(&self, unit: u32) {
        record_n(Call::BindTexture, 2);
        // SAFETY: the texture is alive.
        unsafe {
            self.gl.active_texture(glow::TEXTURE0 + unit);
            self.gl.bind_texture(glow::TEXTURE_2D, Some(self.raw));
        }
    }
}

impl Texture<'_> {
    /// Whether `raw` names this texture (for [`bound_2d`] checks).
    pub fn is(&self, raw: glow::Texture) -> bool {
        self.raw == raw
    }
}

/// The texture bound to `GL_TEXTURE_2D` of unit `unit` (state query, for tests of what a draw
/// binds).
pub fn bound_2d(gl: &glow::Context, unit: u32) -> Option<glow::Texture> {
    record(Call::BindTexture);
    // SAFETY: plain state queries.
    unsafe {
        gl.active_texture(glow::TEXTURE0 + unit);
        gl.get_parameter_texture(glow::TEXTURE_BINDING_2D)
    }
}

/// Unbinds `GL_TEXTURE_2D` on units `0..units`.
pub fn unbind_all(gl: &glow::Context, units: u32) {
    record_n(Call::BindTexture, 2 * u64::from(units));
    // SAFETY: binding no texture is always valid.
    unsafe {
        for unit in 0..units {
            gl.active_texture(glow::TEXTURE0 + unit);
            gl.bind_texture(glow::TEXTURE_2D, None);
        }
    }
}

impl Drop for Texture<'_> {
    fn drop(&mut self) {
        // SAFETY: made by this context, deleted once.
        unsafe { self.gl.delete_texture(self.raw) };
    }
}
