//! Indexed triangle meshes in a VAO with one interleaved VBO and an index buffer.

use std::ops::Range;

use glow::HasContext;

use super::calls::{record, Call};

/// Vertex layout shared by every mesh and by `shaders/scene.vert`:
/// location 0 position, 1 normal, 2 tangent (direction of increasing u), 3 uv.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub tangent: [f32; 3],
    pub uv: [f32; 2],
}

const FLOATS: usize = 11;

/// A mesh on the GPU, deleted on drop.
pub struct Mesh<'gl> {
    gl: &'gl glow::Context,
    vao: glow::VertexArray,
    vbo: glow::Buffer,
    ebo: glow::Buffer,
    index_count: i32,
}

impl<'gl> Mesh<'gl> {
    pub fn new(
        gl: &'gl glow::Context,
        vertices: &[Vertex],
        indices: &[u32],
    ) -> Result<Self, String> {
        let mut bytes = Vec::with_capacity(vertices.len() * FLOATS * 4);
        for v in vertices {
            for f in v.pos.iter().chain(&v.normal).chain(&v.tangent).chain(&v.uv) {
                bytes.extend_from_slice(&f.to_ne_bytes());
            }
        }
        let index_bytes: Vec<u8> = indices.iter().flat_map(|i| i.to_ne_bytes()).collect();
        let index_count = i32::try_from(indices.len()).map_err(|e| e.to_string())?;
        // SAFETY: the buffers are created, filled with exactly the bytes built above and
        // described by attribute pointers inside that size; all are deleted on drop.
        unsafe {
            let vao = gl.create_vertex_array()?;
            let vbo = gl.create_buffer()?;
            let ebo = gl.create_buffer()?;
            gl.bind_vertex_array(Some(vao));
            gl.bind_buffer(glow::ARRAY_BUFFER, Some(vbo));
            gl.buffer_data_u8_slice(glow::ARRAY_BUFFER, &bytes, glow::STATIC_DRAW);
            gl.bind_buffer(glow::ELEMENT_ARRAY_BUFFER, Some(ebo));
            gl.buffer_data_u8_slice(glow::ELEMENT_ARRAY_BUFFER, &index_bytes, glow::STATIC_DRAW);
            let stride = (FLOATS * 4) as i32;
            let mut offset = 0;
            for (loc, size) in [(0u32, 3i32), (1, 3), (2, 3), (3, 2)] {
                gl.enable_vertex_attrib_array(loc);
                gl.vertex_attrib_pointer_f32(loc, size, glow::FLOAT, false, stride, offset);
                offset += size * 4;
            }
            gl.bind_vertex_array(None);
            gl.bind_buffer(glow::ARRAY_BUFFER, None);
            crate::check_gl!(gl, "creating a mesh");
            Ok(Mesh {
                gl,
                vao,
                vbo,
                ebo,
                index_count,
            })
        }
    }

    /// Triangles in the index buffer.
    pub fn triangles(&self) -> usize {
        self.index_count as usize / 3
    }

    /// Makes this mesh's VAO current (its buffers and attribute layout come with it).
    pub fn bind(&self) {
        record(Call::BindVertexArray);
        // SAFETY: the VAO is alive.
        unsafe { self.gl.bind_vertex_array(Some(self.vao)) };
    }

    /// Draws the triangles of `indices` (a range of the index buffer, cut to it); the VAO must
    /// be bound ([`Mesh::bind`]). One GL call.
    pub fn draw(&self, indices: &Range<u32>) {
        let end = indices.end.min(self.index_count as u32);
        let start = indices.start.min(end);
        record(Call::Draw);
        // SAFETY: the range lies inside the index buffer of the bound VAO.
        unsafe {
            self.gl.draw_elements(
                glow::TRIANGLES,
                (end - start) as i32,
                glow::UNSIGNED_INT,
                (start * 4) as i32,
            );
        }
    }
}

impl Drop for Mesh<'_> {
    fn drop(&mut self) {
        // SAFETY: made by this context, deleted once.
        unsafe {
            self.gl.delete_vertex_array(self.vao);
            self.gl.delete_buffer(self.vbo);
            self.gl.delete_buffer(self.ebo);
        }
    }
}
