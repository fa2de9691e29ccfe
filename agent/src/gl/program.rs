//! Shader programs: compile and link with the info log in a typed error (the thesis's program
//! never checked, and parallax shaders failed silently on some cards), and an owner that deletes
//! the program.

use std::time::Instant;

use glow::HasContext;

use super::calls::{record, Call};

/// A shader stage failed to compile or the program failed to link; carries the driver's log.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ProgramError {
    #[error("{stage} shader failed to compile: {log}")]
    Compile { stage: &'static str, log: String },
    #[error("program failed to link: {log}")]
    Link { log: String },
    #[error("GL: {0}")]
    Gl(String),
}

/// A linked program, deleted on drop.
pub struct Program<'gl> {
    gl: &'gl glow::Context,
    raw: glow::Program,
    compile_ms: f64,
}

fn stage_name(kind: u32) -> &'static str {
    match kind {
        glow::VERTEX_SHADER => "vertex",
        glow::FRAGMENT_SHADER => "fragment",
        _ => "other",
    }
}

/// A non-empty log: some drivers return "" on failure, which would hide the failure's reason.
fn nonempty(log: &str, fallback: &str) -> String {
    let log = log.trim().to_owned();
    if log.is_empty() {
        fallback.to_owned()
    } else {
        log
    }
}

impl<'gl> Program<'gl> {
    /// Compiles both stages and links them; `frag_outputs` are bound to colour attachments
    /// 0, 1, … in order before linking.
    pub fn new(
        gl: &'gl glow::Context,
        vertex: &str,
        fragment: &str,
        frag_outputs: &[&str],
    ) -> Result<Self, ProgramError> {
        let start = Instant::now();
        // SAFETY: all objects are created here and deleted on every path.
        unsafe {
            let raw = gl.create_program().map_err(ProgramError::Gl)?;
            let mut shaders = Vec::with_capacity(2);
            for (kind, src) in [
                (glow::VERTEX_SHADER, vertex),
                (glow::FRAGMENT_SHADER, fragment),
            ] {
                let shader = match gl.create_shader(kind) {
                    Ok(s) => s,
                    Err(e) => {
                        shaders.into_iter().for_each(|s| gl.delete_shader(s));
                        gl.delete_program(raw);
                        return Err(ProgramError::Gl(e));
                    }
                };
                gl.shader_source(shader, src);
                gl.compile_shader(shader);
                if !gl.get_shader_compile_status(shader) {
                    let log = nonempty(&gl.get_shader_info_log(shader), "(the driver gave no log)");
                    gl.delete_shader(shader);
                    shaders.into_iter().for_each(|s| gl.delete_shader(s));
                    gl.delete_program(raw);
                    return Err(ProgramError::Compile {
                        stage: stage_name(kind),
                        log,
                    });
                }
                gl.attach_shader(raw, shader);
                shaders.push(shader);
            }
            for (i, name) in frag_outputs.iter().enumerate() {
                gl.bind_frag_data_location(raw, i as u32, name);
            }
            gl.link_program(raw);
            for s in shaders {
                gl.detach_shader(raw, s);
                gl.delete_shader(s);
            }
            if !gl.get_program_link_status(raw) {
                let log = nonempty(&gl.get_program_info_log(raw), "(the driver gave no log)");
                gl.delete_program(raw);
                return Err(ProgramError::Link { log });
            }
            crate::check_gl!(gl, "compiling and linking a program");
            Ok(Program {
                gl,
                raw,
                compile_ms: start.elapsed().as_secs_f64() * 1e3,
            })
        }
    }

    /// Wall time of compile + link, in milliseconds.
    pub fn compile_ms(&self) -> f64 {
        self.compile_ms
    }

    pub fn bind(&self) {
        record(Call::UseProgram);
        // SAFETY: the program is alive and linked.
        unsafe { self.gl.use_program(Some(self.raw)) };
    }

    /// The location of a uniform, `None` when the program has no such active uniform.
    pub fn uniform(&self, name: &str) -> Option<glow::UniformLocation> {
        // SAFETY: plain query on a live program.
        unsafe { self.gl.get_uniform_location(self.raw, name) }
    }

    /// Sets a `mat4` (column-major); a `None` location (uniform not in this program) is skipped.
    pub fn set_mat4(&self, loc: Option<&glow::UniformLocation>, m: &[f32; 16]) {
        if loc.is_some() {
            record(Call::Uniform);
            // SAFETY: the location belongs to this (bound) program.
            unsafe { self.gl.uniform_matrix_4_f32_slice(loc, false, m) };
        }
    }

    pub fn set_vec3(&self, loc: Option<&glow::UniformLocation>, v: [f32; 3]) {
        if loc.is_some() {
            record(Call::Uniform);
            // SAFETY: as above.
            unsafe { self.gl.uniform_3_f32(loc, v[0], v[1], v[2]) };
        }
    }

    pub fn set_f32(&self, loc: Option<&glow::UniformLocation>, v: f32) {
        if loc.is_some() {
            record(Call::Uniform);
            // SAFETY: as above.
            unsafe { self.gl.uniform_1_f32(loc, v) };
        }
    }

    pub fn set_i32(&self, loc: Option<&glow::UniformLocation>, v: i32) {
        if loc.is_some() {
            record(Call::Uniform);
            // SAFETY: as above.
            unsafe { self.gl.uniform_1_i32(loc, v) };
        }
    }

    /// Binds the uniform block `name` to `binding`; false when the program has no such block.
    pub fn bind_block(&self, name: &str, binding: u32) -> bool {
        // SAFETY: plain query and binding on a live program.
        unsafe {
            match self.gl.get_uniform_block_index(self.raw, name) {
                Some(index) => {
                    record(Call::State);
                    self.gl.uniform_block_binding(self.raw, index, binding);
                    true
                }
                None => false,
            }
        }
    }

    /// Every active uniform (`glGetActiveUniform`, array suffix `[0]` removed) followed by the
    /// name of every active uniform block.
    pub fn active_uniforms(&self) -> Vec<String> {
        let gl = self.gl;
        // SAFETY: index-bounded queries on a live program.
        unsafe {
            let count = gl
                .get_program_parameter_i32(self.raw, glow::ACTIVE_UNIFORMS)
                .max(0);
            let mut names: Vec<String> = (0..count as u32)
                .filter_map(|i| gl.get_active_uniform(self.raw, i))
                .map(|u| {
                    u.name
                        .strip_suffix("[0]")
                        .map(str::to_owned)
                        .unwrap_or(u.name)
                })
                .collect();
            let blocks = gl
                .get_program_parameter_i32(self.raw, glow::ACTIVE_UNIFORM_BLOCKS)
                .max(0);
            names.extend((0..blocks as u32).map(|i| gl.get_active_uniform_block_name(self.raw, i)));
            names
        }
    }
}

impl Drop for Program<'_> {
    fn drop(&mut self) {
        // SAFETY: the program was made by this context and is deleted once.
        unsafe { self.gl.delete_program(self.raw) };
    }
}
