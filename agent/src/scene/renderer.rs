//! Draws one scene into an offscreen target: builds its program(s) from the shared sources with
//! its flags, creates exactly the textures and buffers its declaration needs, and renders frame
//! `n` with lights and camera that depend on `n` only.
//!
//! GL state, so that a frame issues only what changes (the per-frame budget that
//! `agent/tests/leave_out.rs` proves with [`crate::gl::calls`]):
//! - [`SceneRenderer::new`] and [`SceneRenderer::bind_state`] bind what stays: the target and
//!   its viewport and clear values, depth/cull state, the textures, the VAO, the light buffer
//!   and the room's program. Constant uniforms (samplers) and the lights' colours are set once
//!   at creation; uniforms are program state and buffer contents are the buffer's, so neither
//!   is lost when another renderer draws in between.
//! - [`SceneRenderer::draw`] uploads the light positions and the camera only when they moved
//!   since this renderer last uploaded them, clears once and draws. Scene 1 also switches to the
//!   objects' program and back and uploads their model matrix: its objects are drawn first.
//! - Several renderers may share a context (the measurement interleaves scenes). Each marks
//!   the state it bound with its id ([`GlContext::set_state_owner`]); `draw` rebinds through
//!   `bind_state` by itself when the mark is another's, so a forgotten `bind_state` costs a
//!   rebind, never a wrong image.

use std::ops::Range;

use glam::{Mat4, Vec3};
use image::GrayImage;

use super::params::{self, NUM_LIGHTS};
use super::shader::{self, ProgramConfig};
use super::{geometry, Features, Parallax, SceneDesc, Shadow, TextureKind};
use crate::gl::buffer::UniformBuffer;
use crate::gl::calls::{self, GlCalls};
use crate::gl::mesh::Mesh;
use crate::gl::program::{Program, ProgramError};
use crate::gl::target::{ColorFormat, RenderTarget, TargetError};
use crate::gl::texture::{self, TexelFormat, Texture};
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
    /// The driver could not allocate the render target (or the testing cap
    /// [`Overrides::target_memory_cap`] refused it).
    #[error("GL: {0}")]
    OutOfMemory(String),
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

    /// The render target did not fit in the memory the driver had.
    pub fn is_out_of_memory(&self) -> bool {
        matches!(self, SceneError::OutOfMemory(_))
    }
}

/// Changes to a scene for `check` and `quality`; [`Overrides::default`] is the scene as declared.
#[derive(Debug, Clone)]
pub struct Overrides {
    /// A fixed (eye, target) instead of the frame-indexed camera.
    pub camera: Option<(Vec3, Vec3)>,
    /// Fixed world positions of the 8 lights (length 8; other lengths are an error).
    pub lights: Option<Vec<Vec3>>,
    /// Depth of the relief (compiled in as `HEIGHT_SCALE`).
    pub height_scale: Option<f32>,
    /// Layers of the steep/POM search (compiled in as `FEAT_LAYERS`).
    pub layers: Option<u32>,
    /// Steps of the ray-marched shadow (compiled in as `FEAT_SHADOW_STEPS`).
    pub shadow_steps: Option<u32>,
    pub parallax: Option<Parallax>,
    pub shadow: Option<Shadow>,
    /// Replaces the height texture (flat, checker, spike cases).
    pub height_map: Option<GrayImage>,
    /// Multiplies every texture coordinate (coordinates far outside [0, 1]).
    pub uv_scale: Option<f32>,
    /// `true` (default): the guarded shaders; `false`: the thesis's formulas unguarded.
    pub safe_math: bool,
    /// Compiles the programs with `FEAT_DEBUG` (loop counter, two extra outputs) and adds two
    /// RGBA32F attachments, see [`SceneRenderer::read_debug`]. For checks only: a measured
    /// program never has them.
    pub debug_outputs: bool,
    /// Appends an `#error` to the fragment source, so callers can test their compile-failure
    /// path on any driver.
    pub force_compile_error: bool,
    /// Testing aid: a render target needing more bytes than this fails as if the driver ran
    /// out of memory ([`SceneError::OutOfMemory`]); see [`RenderTarget::new`].
    pub target_memory_cap: Option<u64>,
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
            target_memory_cap: None,
        }
    }
}

/// Default layer / step count when an override switches a technique on.
const DEFAULT_STEPS: u32 = 30;
/// Texture units probed by [`SceneRenderer::textures_bound_in_draw`].
const PROBE_UNITS: u32 = 8;
/// Bytes of the light positions at the start of the light block, one vec4 per light: the only
/// part of it that changes per frame (the colours after it are written once).
const POSITIONS_BYTES: usize = NUM_LIGHTS * 16;
/// Colour the target is cleared to.
const CLEAR: [f32; 4] = [0.0, 0.0, 0.0, 1.0];
/// Clear value of the debug attachments: pixels no fragment wrote keep (-1, -1, -1, -1).
pub const DEBUG_BACKGROUND: f32 = -1.0;

/// True for a pixel of a debug attachment that no fragment wrote: the renderer clears both
/// debug attachments to [`DEBUG_BACKGROUND`], and a fragment always writes a unit eye vector
/// and iterations ≥ 0.
pub fn is_background(eye: &[f32]) -> bool {
    eye.iter().all(|&c| c == DEBUG_BACKGROUND)
}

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

/// One program and the part of the mesh it draws.
struct Pass<'a> {
    program: Program<'a>,
    view_proj: Option<glow::UniformLocation>,
    eye: Option<glow::UniformLocation>,
    model: Option<glow::UniformLocation>,
    indices: Range<u32>,
}

impl<'a> Pass<'a> {
    /// Compiles the program for `features`, binds it, points its samplers at `textures`'
    /// units and its light block at binding 0.
    fn new(
        ctx: &'a GlContext,
        cfg: &ProgramConfig,
        force_compile_error: bool,
        indices: Range<u32>,
    ) -> Result<Self, SceneError> {
        let (vs, mut fs) =
            shader::program_sources(cfg).map_err(|e| SceneError::Gl(e.to_string()))?;
        if force_compile_error {
            fs.push_str("\n#error forced compile error (Overrides::force_compile_error)\n");
        }
        let program = compile_program(ctx, &vs, &fs)?;
        program.bind();
        // Unit = position in `textures_for`, which lists the base colour and the normal map
        // first, so the objects' program (no height map) uses the room's units 0 and 1.
        for (unit, kind) in super::textures_for(&cfg.features).iter().enumerate() {
            program.set_i32(program.uniform(kind.sampler()).as_ref(), unit as i32);
        }
        program.bind_block("Lights", 0);
        Ok(Pass {
            view_proj: program.uniform("u_view_proj"),
            eye: program.uniform("u_eye"),
            model: program.uniform("u_model"),
            program,
            indices,
        })
    }

    /// Uploads the camera; the program must be bound.
    fn set_camera(&self, view_proj: &Mat4, eye: Vec3) {
        self.program
            .set_mat4(self.view_proj.as_ref(), &view_proj.to_cols_array());
        self.program.set_vec3(self.eye.as_ref(), eye.into());
    }
}

/// What this renderer last uploaded (uniforms and buffer contents outlive other renderers'
/// frames, so this stays true until this renderer changes it).
#[derive(Debug, Default)]
struct Uploaded {
    lights: Option<[Vec3; NUM_LIGHTS]>,
    camera: Option<(Vec3, Vec3)>,
    model: Option<Mat4>,
}

/// One scene ready to draw at one size.
pub struct SceneRenderer<'a> {
    ctx: &'a GlContext,
    /// Marks the GL state this renderer bound ([`GlContext::state_owner`]).
    id: u64,
    features: Features,
    /// The room; its program is the one left bound between frames.
    room: Pass<'a>,
    /// Scene 1's objects, drawn first with their own program.
    objects: Option<Pass<'a>>,
    target: RenderTarget<'a>,
    textures: Vec<(TextureKind, u32, Texture<'a>)>,
    mesh: Mesh<'a>,
    parts: Vec<(&'static str, usize)>,
    lights_ubo: UniformBuffer<'a>,
    buffers: Vec<&'static str>,
    camera: Option<(Vec3, Vec3)>,
    lights: Option<[Vec3; NUM_LIGHTS]>,
    aspect: f32,
    last_frame: u64,
    uploaded: Uploaded,
    last_calls: GlCalls,
}

/// Decodes an embedded PNG; `what` names the asset in the error.
fn decode_png(png: &[u8], what: &str) -> Result<image::DynamicImage, SceneError> {
    image::load_from_memory_with_format(png, image::ImageFormat::Png)
        .map_err(|e| SceneError::Asset(format!("{what}: {e}")))
}

/// The features of scene 1's objects' program: the scene's lighting (bump mapping, specular),
/// no parallax and no shadow (the thesis drew its teapots with their own, simpler shader).
pub fn objects_features(f: &Features) -> Features {
    Features {
        specular: f.specular,
        bump: f.bump,
        parallax: Parallax::None,
        layers: 0,
        shadow: Shadow::None,
        shadow_steps: 0,
        extra_geometry: true,
    }
}

/// The features of the room's program: the scene's, without the objects.
pub fn room_features(f: &Features) -> Features {
    Features {
        extra_geometry: false,
        ..*f
    }
}

/// `Overrides::lights` as the fixed array the renderer keeps, or an error for a wrong count.
fn fixed_lights(ov: &Overrides) -> Result<Option<[Vec3; NUM_LIGHTS]>, SceneError> {
    match &ov.lights {
        None => Ok(None),
        Some(v) => Ok(Some(<[Vec3; NUM_LIGHTS]>::try_from(v.as_slice()).map_err(
            |_| {
                SceneError::Asset(format!(
                    "Overrides::lights has {} lights, need {NUM_LIGHTS}",
                    v.len()
                ))
            },
        )?)),
    }
}

/// The program configuration of `features` under the overrides.
fn program_config(features: Features, ov: &Overrides) -> ProgramConfig {
    ProgramConfig {
        features,
        safe_math: ov.safe_math,
        debug: ov.debug_outputs,
        uv_scale: ov.uv_scale.unwrap_or(1.0),
        height_scale: ov.height_scale.unwrap_or(params::HEIGHT_SCALE),
    }
}

/// The room's pass and, with extra geometry, the objects' pass (compiled in that order).
fn build_passes<'a>(
    ctx: &'a GlContext,
    features: &Features,
    geo: &geometry::SceneMesh,
    ov: &Overrides,
) -> Result<(Pass<'a>, Option<Pass<'a>>), SceneError> {
    let room = Pass::new(
        ctx,
        &program_config(room_features(features), ov),
        ov.force_compile_error,
        geo.room.clone(),
    )?;
    let objects = match &geo.objects {
        Some(indices) => Some(Pass::new(
            ctx,
            &program_config(objects_features(features), ov),
            ov.force_compile_error,
            indices.clone(),
        )?),
        None => None,
    };
    Ok((room, objects))
}

/// The colour target in `format`, with the two debug attachments when `debug_outputs`.
fn create_target<'a>(
    gl: &'a glow::Context,
    width: u32,
    height: u32,
    format: TargetFormat,
    ov: &Overrides,
) -> Result<RenderTarget<'a>, SceneError> {
    let color = match format {
        TargetFormat::Rgba8 => ColorFormat::Rgba8,
        TargetFormat::Rgba32f => ColorFormat::Rgba32f,
    };
    let extra = if ov.debug_outputs { 2 } else { 0 };
    RenderTarget::new(gl, width, height, color, extra, ov.target_memory_cap).map_err(|e| match e {
        TargetError::OutOfMemory { .. } => SceneError::OutOfMemory(e.to_string()),
        TargetError::Other(why) => SceneError::Gl(why),
    })
}

/// Size, texels and format of one texture: the embedded PNG, or the overriding height map.
fn texture_texels(
    kind: TextureKind,
    ov: &Overrides,
) -> Result<(u32, u32, Vec<u8>, TexelFormat), SceneError> {
    Ok(match kind {
        TextureKind::BaseColor | TextureKind::Normal => {
            let (png, what) = if kind == TextureKind::BaseColor {
                (crate::assets::BASE_COLOR_PNG, "base colour")
            } else {
                (crate::assets::NORMAL_PNG, "normal map")
            };
            let img = decode_png(png, what)?.to_rgba8();
            (
                img.width(),
                img.height(),
                img.into_raw(),
                TexelFormat::Rgba8,
            )
        }
        TextureKind::Height => {
            let img = match &ov.height_map {
                Some(img) => img.clone(),
                None => decode_png(crate::assets::HEIGHT_PNG, "height map")?.to_luma8(),
            };
            (img.width(), img.height(), img.into_raw(), TexelFormat::R8)
        }
    })
}

/// Textures: exactly those the (possibly overridden) features sample, which for the declared
/// scenes is their `textures` list (a registry test checks); unit = position.
fn create_textures<'a>(
    gl: &'a glow::Context,
    features: &Features,
    ov: &Overrides,
) -> Result<Vec<(TextureKind, u32, Texture<'a>)>, SceneError> {
    let needed = super::textures_for(features);
    let mut textures = Vec::with_capacity(needed.len());
    for (unit, kind) in needed.iter().enumerate() {
        let (w, h, texels, format) = texture_texels(*kind, ov)?;
        let tex = Texture::new(gl, w, h, format, &texels).map_err(SceneError::Gl)?;
        textures.push((*kind, unit as u32, tex));
    }
    Ok(textures)
}

/// The parts of the mesh in drawing order (objects first), with their triangles.
fn mesh_parts(geo: &geometry::SceneMesh) -> Vec<(&'static str, usize)> {
    let mut parts = Vec::with_capacity(2);
    if let Some(r) = &geo.objects {
        parts.push(("objects", r.len() / 3));
    }
    parts.push(("room", geo.room.len() / 3));
    parts
}

/// The light block: positions (changed per frame by `draw`), then the colours, written once
/// here (the specular colours only with specular).
fn light_buffer<'a>(
    gl: &'a glow::Context,
    features: &Features,
) -> Result<UniformBuffer<'a>, SceneError> {
    let colours = if features.specular { 2 } else { 1 };
    let ubo_len = POSITIONS_BYTES * (1 + colours);
    let lights_ubo = UniformBuffer::new(gl, ubo_len, 0).map_err(SceneError::Gl)?;
    let mut block = [0u8; POSITIONS_BYTES * 2];
    for i in 0..NUM_LIGHTS {
        let d = params::LIGHT_DIFFUSE[i];
        put_vec4(&mut block, i, [d[0], d[1], d[2], 1.0]);
        let s = params::LIGHT_SPECULAR;
        put_vec4(&mut block, NUM_LIGHTS + i, [s[0], s[1], s[2], 1.0]);
    }
    lights_ubo.write(POSITIONS_BYTES, &block[..POSITIONS_BYTES * colours]);
    Ok(lights_ubo)
}

impl<'a> SceneRenderer<'a> {
    /// Builds the scene and leaves its state bound (as [`SceneRenderer::bind_state`]): the
    /// program(s), the target, the textures, the mesh and the light block, in that order.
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
        let lights = fixed_lights(ov)?;
        let geo = geometry::scene_mesh(features.extra_geometry);
        let (room, objects) = build_passes(ctx, &features, &geo, ov)?;
        let target = create_target(gl, width, height, format, ov)?;
        let textures = create_textures(gl, &features, ov)?;
        let mesh = Mesh::new(gl, &geo.data.vertices, &geo.data.indices).map_err(SceneError::Gl)?;
        let parts = mesh_parts(&geo);
        let lights_ubo = light_buffer(gl, &features)?;
        crate::check_gl!(gl, "setting up a scene");

        let r = SceneRenderer {
            ctx,
            id: ctx.new_state_owner(),
            features,
            room,
            objects,
            target,
            textures,
            mesh,
            parts,
            lights_ubo,
            buffers: vec!["scene_vbo", "scene_ibo", "lights_ubo"],
            camera: ov.camera,
            lights,
            aspect: width as f32 / height as f32,
            last_frame: 0,
            uploaded: Uploaded::default(),
            last_calls: GlCalls::NONE,
        };
        r.bind();
        Ok(r)
    }

    /// Compile + link time of the program(s), in milliseconds.
    pub fn compile_ms(&self) -> f64 {
        self.room.program.compile_ms()
            + self
                .objects
                .as_ref()
                .map_or(0.0, |o| o.program.compile_ms())
    }

    /// The features the program was compiled with (the declaration after overrides).
    pub fn features(&self) -> Features {
        self.features
    }

    /// Makes this renderer's GL state current again (target, viewport and clear values,
    /// depth/cull state, textures, VAO, light buffer, the room's program) after another
    /// renderer or a read-back bound something else. The measurement interleaves scenes in
    /// stretches and calls this once at the start of each, never per frame. [`Self::draw`]
    /// also calls it when another renderer bound its state since (see the module doc).
    pub fn bind_state(&mut self) {
        self.bind();
    }

    fn bind(&self) {
        let gl = self.ctx.gl();
        self.target.bind(CLEAR);
        state::scene_pass(gl);
        for (_, unit, tex) in &self.textures {
            tex.bind(*unit);
        }
        self.mesh.bind();
        self.lights_ubo.bind_base();
        self.room.program.bind();
        self.ctx.set_state_owner(self.id);
        crate::check_gl!(gl, "binding a scene's state");
    }

    /// Renders frame `frame`; lights, camera and object rotation depend on `frame` only.
    /// Issues only what changed since this renderer's last frame (see the module doc); no
    /// allocation and no I/O.
    pub fn draw(&mut self, frame: u64) {
        let before = calls::snapshot();
        if self.ctx.state_owner() != self.id {
            self.bind();
        }
        self.last_frame = frame;

        let lights = self
            .lights
            .unwrap_or_else(|| params::light_positions(frame));
        if self.uploaded.lights != Some(lights) {
            let mut block = [0u8; POSITIONS_BYTES];
            for (i, p) in lights.iter().enumerate() {
                put_vec4(&mut block, i, [p.x, p.y, p.z, 1.0]);
            }
            self.lights_ubo.write(0, &block);
            self.uploaded.lights = Some(lights);
        }
        let camera = self.camera.unwrap_or_else(|| params::camera(frame));
        let view_proj = (self.uploaded.camera != Some(camera))
            .then(|| params::view_proj(camera.0, camera.1, self.aspect));

        self.target.clear(CLEAR, [DEBUG_BACKGROUND; 4]);
        if let Some(objects) = &self.objects {
            // First, so that the room behind them fails the depth test before its loops run.
            objects.program.bind();
            if let Some(vp) = &view_proj {
                objects.set_camera(vp, camera.0);
            }
            let model = geometry::objects_model(frame);
            if self.uploaded.model != Some(model) {
                objects
                    .program
                    .set_mat4(objects.model.as_ref(), &model.to_cols_array());
                self.uploaded.model = Some(model);
            }
            self.mesh.draw(&objects.indices);
            self.room.program.bind();
        }
        if let Some(vp) = &view_proj {
            self.room.set_camera(vp, camera.0);
        }
        self.mesh.draw(&self.room.indices);
        self.uploaded.camera = Some(camera);
        self.last_calls = calls::snapshot().since(&before);
        crate::check_gl!(self.ctx.gl(), "drawing a scene");
    }

    /// The GL calls the last [`SceneRenderer::draw`] issued, by kind.
    pub fn last_frame_calls(&self) -> GlCalls {
        self.last_calls
    }

    /// Triangles drawn per frame (room + extra objects).
    pub fn triangles(&self) -> usize {
        self.parts.iter().map(|(_, t)| t).sum()
    }

    /// The parts of the mesh in the order they are drawn, with their triangles.
    pub fn parts(&self) -> &[(&'static str, usize)] {
        &self.parts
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

    /// The room program's active uniforms (array members without `[0]`) and uniform block
    /// names.
    pub fn active_uniforms(&self) -> Vec<String> {
        self.room.program.active_uniforms()
    }

    /// The same for scene 1's objects' program; `None` without extra objects.
    pub fn object_uniforms(&self) -> Option<Vec<String>> {
        self.objects.as_ref().map(|o| o.program.active_uniforms())
    }

    /// The textures bound while drawing, read back from GL: unbinds units 0..8, binds this
    /// renderer's state, redraws the last frame and reports, in unit order, which of this
    /// renderer's textures are bound.
    pub fn textures_bound_in_draw(&mut self) -> Vec<TextureKind> {
        let gl = self.ctx.gl();
        texture::unbind_all(gl, PROBE_UNITS);
        self.bind_state();
        self.draw(self.last_frame);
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

/// Writes `v` as the `slot`-th vec4 (16 bytes, std140) of `block`.
fn put_vec4(block: &mut [u8], slot: usize, v: [f32; 4]) {
    for (k, x) in v.iter().enumerate() {
        let at = slot * 16 + k * 4;
        block[at..at + 4].copy_from_slice(&x.to_ne_bytes());
    }
}
