//! A uniform buffer object, updated in place every frame, deleted on drop.

use glow::HasContext;

/// A UBO of fixed size bound to one binding point.
pub struct UniformBuffer<'gl> {
    gl: &'gl glow::Context,
    raw: glow::Buffer,
    size: usize,
    binding: u32,
}

impl<'gl> UniformBuffer<'gl> {
    /// Allocates `size` bytes (zeroed) for binding point `binding`.
    pub fn new(gl: &'gl glow::Context, size: usize, binding: u32) -> Result<Self, String> {
        // SAFETY: the buffer is created and sized here and deleted on drop.
        unsafe {
            let raw = gl.create_buffer()?;
            gl.bind_buffer(glow::UNIFORM_BUFFER, Some(raw));
            gl.buffer_data_size(glow::UNIFORM_BUFFER, size as i32, glow::DYNAMIC_DRAW);
            gl.bind_buffer_base(glow::UNIFORM_BUFFER, binding, Some(raw));
            gl.bind_buffer(glow::UNIFORM_BUFFER, None);
            crate::check_gl!(gl, "creating a uniform buffer");
            Ok(UniformBuffer {
                gl,
                raw,
                size,
                binding,
            })
        }
    }

    /// Re-binds the buffer to its binding point (another renderer may have taken it).
    pub fn bind_base(&self) {
        // SAFETY: the buffer is alive.
        unsafe {
            self.gl
                .bind_buffer_base(glow::UNIFORM_BUFFER, self.binding, Some(self.raw))
        };
    }

    /// Overwrites the start of the buffer; `data` longer than the buffer is cut (never happens:
    /// the caller packs exactly the block it declared).
    pub fn write(&self, data: &[u8]) {
        let n = data.len().min(self.size);
        // SAFETY: n ≤ the allocated size.
        unsafe {
            self.gl.bind_buffer(glow::UNIFORM_BUFFER, Some(self.raw));
            self.gl
                .buffer_sub_data_u8_slice(glow::UNIFORM_BUFFER, 0, &data[..n]);
            self.gl.bind_buffer(glow::UNIFORM_BUFFER, None);
        }
    }
}

impl Drop for UniformBuffer<'_> {
    fn drop(&mut self) {
        // SAFETY: made by this context, deleted once.
        unsafe { self.gl.delete_buffer(self.raw) };
    }
}
