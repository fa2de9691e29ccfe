//! A uniform buffer object, updated in place, deleted on drop.

use glow::HasContext;

use super::calls::{record, Call};

/// A UBO of fixed size bound to one binding point.
pub struct UniformBuffer<'gl> {
    gl: &'gl glow::Context,
    raw: glow::Buffer,
    size: usize,
    binding: u32,
}

impl<'gl> UniformBuffer<'gl> {
    /// Allocates `size` bytes (zeroed) for binding point `binding` and leaves it bound there
    /// and on the generic `GL_UNIFORM_BUFFER` target.
    pub fn new(gl: &'gl glow::Context, size: usize, binding: u32) -> Result<Self, String> {
        // SAFETY: the buffer is created and sized here and deleted on drop.
        unsafe {
            let raw = gl.create_buffer()?;
            gl.bind_buffer(glow::UNIFORM_BUFFER, Some(raw));
            gl.buffer_data_size(glow::UNIFORM_BUFFER, size as i32, glow::DYNAMIC_DRAW);
            gl.bind_buffer_base(glow::UNIFORM_BUFFER, binding, Some(raw));
            crate::check_gl!(gl, "creating a uniform buffer");
            Ok(UniformBuffer {
                gl,
                raw,
                size,
                binding,
            })
        }
    }

    /// Binds the buffer to its binding point and to the generic `GL_UNIFORM_BUFFER` target,
    /// which [`UniformBuffer::write`] writes through (another renderer may have taken both).
    pub fn bind_base(&self) {
        record(Call::BindBuffer);
        // SAFETY: the buffer is alive.
        unsafe {
            self.gl
                .bind_buffer_base(glow::UNIFORM_BUFFER, self.binding, Some(self.raw))
        };
    }

    /// Overwrites `data.len()` bytes from `offset`, through the generic `GL_UNIFORM_BUFFER`
    /// binding, which must be this buffer ([`UniformBuffer::bind_base`] leaves it so): one GL
    /// call, no bind. A range past the end is cut (never happens: the caller packs exactly the
    /// block it declared).
    pub fn write(&self, offset: usize, data: &[u8]) {
        let start = offset.min(self.size);
        let n = data.len().min(self.size - start);
        record(Call::BufferUpload);
        // SAFETY: start + n ≤ the allocated size.
        unsafe {
            self.gl
                .buffer_sub_data_u8_slice(glow::UNIFORM_BUFFER, start as i32, &data[..n]);
        }
    }
}

impl Drop for UniformBuffer<'_> {
    fn drop(&mut self) {
        // SAFETY: made by this context, deleted once.
        unsafe { self.gl.delete_buffer(self.raw) };
    }
}
