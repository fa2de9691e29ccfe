//! Draws one scene into an offscreen target: builds its program from the shared sources with its
//! flags, creates exactly the textures and buffers its declaration needs, and renders frame `n`
//! with lights and camera that depend on `n` only.

use std::cell::Cell;

use glam::{Mat4, Vec3};
use image::GrayImage;

use super::params::{self, NUM_LIGHTS};
use super::shader::{self, ProgramConfig};
use super::{geometry, Features, Parallax, SceneDesc, Shadow, TextureKind};
use crate::gl::buffer::UniformBuffer;
use crate::gl::mesh::Mesh;
use crate::gl::program::{Program, ProgramError};
use crate::gl::target::{ColorFormat, RenderTarget};
use crate::gl::texture::{self, Filter, TexelFormat, Texture};
use crate::gl::{state, GlContext};

/// Storage of the colour target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetFormat {
    /// What is measured.
    Rgba8,
    /// For checks: NaN/Inf and values outside [0, 1] survive.
    Rgba32f,
}

/// Why a scene could not be set up.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SceneError {
    /// Compiling or linking the program failed; a compile or link error carries the driver's
    /// info log (never empty).
    #[error(transparent)]
    Program(#[from] ProgramError),
    #[error("GL: {0}")]
    Gl(String),
    #[error("asset: {0}")]
    Asset(String),
}

impl SceneError {
    /// A shader stage failed to compile or the program failed to link (what a run reports as
    /// `compile_failed`), as opposed to a GL or asset failure.
    pub fn is_compile_failure(&self) -> bool {
        matches!(
            self,
            SceneError::Program(ProgramError::Compile { .. } | ProgramError::Link { .. })
        )
    }
}

/// Changes to a scene for `check` and `quality`; [`Overrides::default`] is the scene as declared.
#[derive(Debug, Clone)]
pub struct Overrides {
    /// A fixed (eye, target) instead of the frame-indexed camera.
    pub camera: Option<(Vec3, Vec3)>,
    /// Fixed world positions of the 8 lights (length 8; other lengths are an error).
    pub lights: Option<Vec<Vec3>>,
    pub height_scale: Option<f32>,
    /// Layers of the steep/POM search (also the compiled loop cap).
    pub layers: Option<u32>,
    /// Steps of the ray-marched shadow (also the compiled loop cap).
    pub shadow_steps: Option<u32>,
    pub parallax: Option<Parallax>,
    pub shadow: Option<Shadow>,
    /// Replaces the height texture (flat, checker, spike cases).
    pub height_map: Option<GrayImage>,
    /// Multiplies every texture coordinate (coordinates far outside [0, 1]).
    pub uv_scale: Option<f32>,
    /// `true` (default): the guarded shaders; `false`: the thesis's formulas unguarded.
    pub safe_math: bool,
    /// Adds two RGBA32F attachments, see [`SceneRenderer::read_debug`].
    pub debug_outputs: bool,
    /// Appends an `#error` to the fragment source, so callers can test their compile-failure
    /// path on any driver.
    pub force_compile_error: bool,
}

impl Default for Overrides {
    fn default() -> Self {
        Overrides {
            camera: None,
            lights: None,
            height_scale: None,
            layers: None,
            shadow_steps: None,
            parallax: None,
            shadow: None,
            height_map: None,
            uv_scale: None,
            safe_math: true,
            debug_outputs: false,
            force_compile_error: false,
        }
    }
}

/// Default layer / step count when an override switches a technique on.
const DEFAULT_STEPS: u32 = 30;
/// Texture units probed by [`SceneRenderer::textures_bound_in_draw`].
const PROBE_UNITS: u32 = 8;
/// Bytes of the light block: positions, diffuse and (scene 1) specular, one vec4 each per light.
const UBO_MAX: usize = NUM_LIGHTS * 16 * 3;
/// Clear value of the debug attachments: pixels no fragment wrote keep (-1, -1, -1, -1).
pub const DEBUG_BACKGROUND: f32 = -1.0;

/// The scene's features after overrides.
pub fn effective_features(desc: &SceneDesc, ov: &Overrides) -> Features {
    let mut f = desc.features;
    if let Some(p) = ov.parallax {
        f.parallax = p;
    }
    if let Some(s) = ov.shadow {
        f.shadow = s;
    }
    f.layers = match f.parallax {
        Parallax::Steep | Parallax::Occlusion => loop_steps(ov.layers, f.layers),
        _ => 0,
    };
    f.shadow_steps = match f.shadow {
        Shadow::RayMarch => loop_steps(ov.shadow_steps, f.shadow_steps),
        _ => 0,
    };
    f
}

/// Step count of a loop that is switched on: the override, else the declared count, else
/// [`DEFAULT_STEPS`] when the scene declared none (an override switched the technique on); at
/// least 1.
fn loop_steps(requested: Option<u32>, declared: u32) -> u32 {
    requested
        .unwrap_or(if declared == 0 {
            DEFAULT_STEPS
        } else {
            declared
        })
        .max(1)
}

/// Compiles and links a program from explicit sources (the scene path and tests use it).
pub fn compile_program<'a>(
    ctx: &'a GlContext,
    vertex: &str,
    fragment: &str,
) -> Result<Program<'a>, SceneError> {
    Ok(Program::new(ctx.gl(), vertex, fragment, &[])?)
}

struct Locations {
    view_proj: Option<glow::UniformLocation>,
    eye: Option<glow::UniformLocation>,
    model: Option<glow::UniformLocation>,
    height_scale: Option<glow::UniformLocation>,
    relief: Option<glow::UniformLocation>,
}

/// One scene ready to draw at one size.
pub struct SceneRenderer<'a> {
    ctx: &'a GlContext,
    features: Features,
    program: Program<'a>,
    target: RenderTarget<'a>,
    textures: Vec<(TextureKind, u32, Texture<'a>)>,
    room: Mesh<'a>,
    objects: Option<Mesh<'a>>,
    lights_ubo: UniformBuffer<'a>,
    buffers: Vec<&'static str>,
    loc: Locations,
    camera: Option<(Vec3, Vec3)>,
    lights: Option<[Vec3; NUM_LIGHTS]>,
    aspect: f32,
    ubo_len: usize,
    last_frame: Cell<u64>,
}

/// Decodes an embedded PNG; `what` names the asset in the error.
fn decode_png(png: &[u8], what: &str) -> Result<image::DynamicImage, SceneError> {
    image::load_from_memory_with_format(png, image::ImageFormat::Png)
        .map_err(|e| SceneError::Asset(format!("{what}: {e}")))
}

impl<'a> SceneRenderer<'a> {
    pub fn new(
        ctx: &'a GlContext,
        desc: &SceneDesc,
        width: u32,
        height: u32,
        format: TargetFormat,
        ov: &Overrides,
    ) -> Result<Self, SceneError> {
        let gl = ctx.gl();
        let features = effective_features(desc, ov);
        let lights = match &ov.lights {
            None => None,
            Some(v) => Some(<[Vec3; NUM_LIGHTS]>::try_from(v.as_slice()).map_err(|_| {
                SceneError::Asset(format!(
                    "Overrides::lights has {} lights, need {NUM_LIGHTS}",
                    v.len()
                ))
            })?),
        };
        let cfg = ProgramConfig {
            features,
            safe_math: ov.safe_math,
            debug: ov.debug_outputs,
            uv_scale: ov.uv_scale.unwrap_or(1.0),
        };
        let (vs, mut fs) =
            shader::program_sources(&cfg).map_err(|e| SceneError::Gl(e.to_string()))?;
        if ov.force_compile_error {
            fs.push_str("\n#error forced compile error (Overrides::force_compile_error)\n");
        }
        let program = compile_program(ctx, &vs, &fs)?;

        let color = match format {
            TargetFormat::Rgba8 => ColorFormat::Rgba8,
            TargetFormat::Rgba32f => ColorFormat::Rgba32f,
        };
        let extra = if ov.debug_outputs { 2 } else { 0 };
        let target = RenderTarget::new(gl, width, height, color, extra).map_err(SceneError::Gl)?;

        // Textures: exactly those the (possibly overridden) features sample, which for the
        // declared scenes is their `textures` list (a registry test checks); unit = position.
        program.bind();
        let needed = super::textures_for(&features);
        let mut textures = Vec::with_capacity(needed.len());
        for (unit, kind) in needed.iter().enumerate() {
            let unit = unit as u32;
            let tex = match kind {
                TextureKind::BaseColor | TextureKind::Normal => {
                    let (png, what) = if *kind == TextureKind::BaseColor {
                        (crate::assets::BASE_COLOR_PNG, "base colour")
                    } else {
                        (crate::assets::NORMAL_PNG, "normal map")
                    };
                    let img = decode_png(png, what)?.to_rgba8();
                    Texture::new(
                        gl,
                        img.width(),
                        img.height(),
                        TexelFormat::Rgba8,
                        Filter::Trilinear,
                        img.as_raw(),
                    )
                }
                TextureKind::Height => {
                    let img = match &ov.height_map {
                        Some(img) => img.clone(),
                        None => decode_png(crate::assets::HEIGHT_PNG, "height map")?.to_luma8(),
                    };
                    Texture::new(
                        gl,
                        img.width(),
                        img.height(),
                        TexelFormat::R8,
                        Filter::NearestMip,
                        img.as_raw(),
                    )
                }
            }
            .map_err(SceneError::Gl)?;
            program.set_i32(program.uniform(kind.sampler()).as_ref(), unit as i32);
            textures.push((*kind, unit, tex));
        }

        let mut buffers = vec!["room_vbo", "room_ibo"];
        let room_data = geometry::room();
        let room =
            Mesh::new(gl, &room_data.vertices, &room_data.indices).map_err(SceneError::Gl)?;
        let objects = if features.extra_geometry {
            let data = geometry::objects();
            buffers.extend(["objects_vbo", "objects_ibo"]);
            Some(Mesh::new(gl, &data.vertices, &data.indices).map_err(SceneError::Gl)?)
        } else {
            None
        };

        let ubo_len = NUM_LIGHTS * 16 * if features.specular { 3 } else { 2 };
        let lights_ubo = UniformBuffer::new(gl, ubo_len, 0).map_err(SceneError::Gl)?;
        buffers.push("lights_ubo");
        program.bind_block("Lights", 0);

        // Constant uniforms, set once; each only where the program has it.
        let height_scale = ov.height_scale.unwrap_or(params::HEIGHT_SCALE);
        program.set_i32(program.uniform("u_layers").as_ref(), features.layers as i32);
        program.set_i32(
            program.uniform("u_shadow_steps").as_ref(),
            features.shadow_steps as i32,
        );
        program.set_f32(
            program.uniform("u_shadow_softening").as_ref(),
            params::SHADOW_SOFTENING,
        );
        let loc = Locations {
            view_proj: program.uniform("u_view_proj"),
            eye: program.uniform("u_eye"),
            model: program.uniform("u_model"),
            height_scale: program.uniform("u_height_scale"),
            relief: program.uniform("u_relief"),
        };
        program.set_f32(loc.height_scale.as_ref(), height_scale);
        crate::check_gl!(gl, "setting up a scene");

        Ok(SceneRenderer {
            ctx,
            features,
            program,
            target,
            textures,
            room,
            objects,
            lights_ubo,
            buffers,
            loc,
            camera: ov.camera,
            lights,
            aspect: width as f32 / height as f32,
            ubo_len,
            last_frame: Cell::new(0),
        })
    }

    /// Compile + link time of the program, in milliseconds.
    pub fn compile_ms(&self) -> f64 {
        self.program.compile_ms()
    }

    /// The features the program was compiled with (the declaration after overrides).
    pub fn features(&self) -> Features {
        self.features
    }

    /// Makes this renderer's GL state current again (target, program, textures, buffers) after
    /// another renderer drew on the same context. The measurement interleaves scenes in rounds
    /// and calls this once at the start of each stretch, never per frame. Today `draw` binds
    /// everything itself, so this has nothing left to do.
    pub fn bind_state(&mut self) {}

    /// Renders frame `frame`; lights, camera and object rotation depend on `frame` only.
    /// No allocation and no I/O.
    pub fn draw(&mut self, frame: u64) {
        self.draw_frame(frame);
    }

    fn draw_frame(&self, frame: u64) {
        let gl = self.ctx.gl();
        self.last_frame.set(frame);
        self.target
            .begin([0.0, 0.0, 0.0, 1.0], [DEBUG_BACKGROUND; 4]);
        state::scene_pass(gl);
        self.program.bind();

        let lights = self
            .lights
            .unwrap_or_else(|| params::light_positions(frame));
        let mut ubo = [0u8; UBO_MAX];
        let mut put = |slot: usize, v: [f32; 4]| {
            for (k, x) in v.iter().enumerate() {
                let at = slot * 16 + k * 4;
                ubo[at..at + 4].copy_from_slice(&x.to_ne_bytes());
            }
        };
        for (i, p) in lights.iter().enumerate() {
            put(i, [p.x, p.y, p.z, 1.0]);
            let d = params::LIGHT_DIFFUSE[i];
            put(NUM_LIGHTS + i, [d[0], d[1], d[2], 1.0]);
            if self.features.specular {
                let s = params::LIGHT_SPECULAR;
                put(2 * NUM_LIGHTS + i, [s[0], s[1], s[2], 1.0]);
            }
        }
        self.lights_ubo.bind_base();
        self.lights_ubo.write(&ubo[..self.ubo_len]);

        let (eye, target) = self.camera.unwrap_or_else(|| params::camera(frame));
        let vp = params::view_proj(eye, target, self.aspect);
        self.program
            .set_mat4(self.loc.view_proj.as_ref(), &vp.to_cols_array());
        self.program.set_vec3(self.loc.eye.as_ref(), eye.into());
        for (_, unit, tex) in &self.textures {
            tex.bind(*unit);
        }

        self.program
            .set_mat4(self.loc.model.as_ref(), &Mat4::IDENTITY.to_cols_array());
        self.program.set_i32(self.loc.relief.as_ref(), 1);
        self.room.draw();
        if let Some(objects) = &self.objects {
            // Curved objects: normal-mapped, no parallax offset, no self-shadow.
            let model = geometry::objects_model(frame);
            self.program
                .set_mat4(self.loc.model.as_ref(), &model.to_cols_array());
            self.program.set_i32(self.loc.relief.as_ref(), 0);
            objects.draw();
        }
        crate::check_gl!(gl, "drawing a scene");
    }

    /// Triangles drawn per frame (room + extra objects).
    pub fn triangles(&self) -> usize {
        self.room.triangles() + self.objects.as_ref().map_or(0, |m| m.triangles())
    }

    /// `glFinish`.
    pub fn finish(&self) {
        state::finish(self.ctx.gl());
    }

    /// The colour target as RGBA8, rows top to bottom.
    pub fn read_rgba8(&self) -> Vec<u8> {
        self.target.read_rgba8()
    }

    /// The colour target as RGBA f32, rows top to bottom (use [`TargetFormat::Rgba32f`] to see
    /// values outside [0, 1] and non-finite ones).
    pub fn read_rgba32f(&self) -> Vec<f32> {
        self.target.read_rgba32f(0)
    }

    /// With `debug_outputs`: attachment 1 = (uv_in.x, uv_in.y, uv_out.x, uv_out.y) and
    /// attachment 2 = (E_ts.x, E_ts.y, E_ts.z normalized, loop iterations: the maximum over the
    /// parallax loop and every light's shadow loop; 1 for simple parallax, 7 for height-map
    /// shadows). Pixels no fragment wrote hold [`DEBUG_BACKGROUND`] in all four channels.
    pub fn read_debug(&self) -> Option<(Vec<f32>, Vec<f32>)> {
        (self.target.extra_count() == 2)
            .then(|| (self.target.read_rgba32f(1), self.target.read_rgba32f(2)))
    }

    pub fn size(&self) -> (u32, u32) {
        self.target.size()
    }

    /// The program's active uniforms (array members without `[0]`) and uniform block names.
    pub fn active_uniforms(&self) -> Vec<String> {
        self.program.active_uniforms()
    }

    /// The textures bound while drawing, read back from GL: unbinds units 0..8, redraws the
    /// last frame and reports, in unit order, which of this renderer's textures are bound.
    pub fn textures_bound_in_draw(&self) -> Vec<TextureKind> {
        let gl = self.ctx.gl();
        texture::unbind_all(gl, PROBE_UNITS);
        self.draw_frame(self.last_frame.get());
        (0..PROBE_UNITS)
            .filter_map(|unit| texture::bound_2d(gl, unit))
            .filter_map(|raw| {
                self.textures
                    .iter()
                    .find(|(_, _, t)| t.is(raw))
                    .map(|(k, _, _)| *k)
            })
            .collect()
    }

    /// Names of the GL buffers this renderer created.
    pub fn buffers(&self) -> Vec<&'static str> {
        self.buffers.clone()
    }
}
