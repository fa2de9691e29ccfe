//! "Leave out what a scene does not need" (thesis §5.1): each scene's program, textures and
//! buffers are exactly what its declaration implies, and each frame issues exactly its GL call
//! budget (counted by `glperf_agent::gl::calls`): nothing bound or uploaded that did not change,
//! nothing for a feature the scene lacks. Also: compile failures come back typed with the
//! driver's log, and GL errors are caught.

mod common;

use std::collections::BTreeSet;

use common::{context, renderer, renderer_with};
use glperf_agent::gl::calls::{Call, GlCalls};
use glperf_agent::gl::{self, program::ProgramError};
use glperf_agent::scene::renderer::{compile_program, objects_features, room_features};
use glperf_agent::scene::{
    textures_for, Features, Overrides, Parallax, SceneError, SceneRenderer, Shadow, TargetFormat,
    TextureKind, REGISTRY,
};

const SIZE: u32 = 32;

/// The uniforms a program with these features must have, derived from the features alone.
/// Counts, depths and the softening are compile-time constants: never uniforms.
fn expected_uniforms(f: &Features) -> BTreeSet<String> {
    let mut u: BTreeSet<String> = [
        "u_view_proj",
        "u_base_color",
        "u_light_pos",
        "u_light_diffuse",
        "Lights",
    ]
    .map(String::from)
    .into();
    let mut add = |name: &str| {
        u.insert(name.to_owned());
    };
    if uses_eye(f) {
        add("u_eye");
    }
    if f.bump {
        add("u_normal_map");
    }
    if f.parallax != Parallax::None || f.shadow != Shadow::None {
        add("u_height_map");
    }
    if f.specular {
        add("u_light_specular");
    }
    if f.extra_geometry {
        add("u_model");
    }
    u
}

/// The eye vector serves parallax and the specular half vector only.
fn uses_eye(f: &Features) -> bool {
    f.parallax != Parallax::None || f.specular
}

fn expected_buffers() -> BTreeSet<&'static str> {
    ["scene_vbo", "scene_ibo", "lights_ubo"].into()
}

/// The GL calls of one frame of a scene whose lights and camera moved since the last frame:
/// one clear; per program its camera (view-projection, and the eye where it has one) and one
/// draw; one upload of the light positions; scene 1 also switches to the objects' program and
/// back and uploads their model matrix. No texture, VAO, buffer or framebuffer bind, no state.
fn frame_budget(f: &Features) -> GlCalls {
    let mut passes = vec![room_features(f)];
    if f.extra_geometry {
        passes.push(objects_features(f));
    }
    let camera: u64 = passes.iter().map(|p| 1 + uses_eye(p) as u64).sum();
    let model = f.extra_geometry as u64;
    GlCalls::NONE
        .with(Call::Clear, 1)
        .with(Call::Draw, passes.len() as u64)
        .with(Call::BufferUpload, 1)
        .with(Call::Uniform, camera + model)
        .with(Call::UseProgram, if f.extra_geometry { 2 } else { 0 })
}

fn check(r: &mut SceneRenderer, f: &Features, what: &str) {
    let uniforms: BTreeSet<String> = r.active_uniforms().into_iter().collect();
    assert_eq!(
        uniforms,
        expected_uniforms(&room_features(f)),
        "{what}: active uniforms"
    );
    let objects: Option<BTreeSet<String>> = r
        .object_uniforms()
        .map(|u| u.into_iter().collect::<BTreeSet<String>>());
    assert_eq!(
        objects,
        f.extra_geometry
            .then(|| expected_uniforms(&objects_features(f))),
        "{what}: active uniforms of the objects' program"
    );
    assert_eq!(
        r.textures_bound_in_draw(),
        textures_for(f),
        "{what}: textures bound in draw"
    );
    let buffers: BTreeSet<&str> = r.buffers().into_iter().collect();
    assert_eq!(buffers, expected_buffers(), "{what}: buffers");
    let parts: Vec<&str> = r.parts().iter().map(|(name, _)| *name).collect();
    let want: &[&str] = if f.extra_geometry {
        &["objects", "room"]
    } else {
        &["room"]
    };
    assert_eq!(parts, want, "{what}: parts drawn, in order");
}

#[test]
fn each_scene_has_exactly_what_it_declares() {
    let ctx = context();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        r.draw(3);
        check(&mut r, &desc.features, &format!("scene {}", desc.id));
        assert_eq!(
            r.textures_bound_in_draw(),
            desc.textures,
            "scene {}",
            desc.id
        );
    }
}

#[test]
fn the_spec_examples_hold() {
    let ctx = context();
    let uniforms = |id: usize| -> BTreeSet<String> {
        let r = renderer(&ctx, &REGISTRY[id - 1], SIZE, TargetFormat::Rgba8);
        r.active_uniforms().into_iter().collect()
    };
    // Constants of a scene are compiled in, never uniforms (each program serves one scene).
    for id in 1..=REGISTRY.len() {
        let u = uniforms(id);
        for absent in [
            "u_layers",
            "u_shadow_steps",
            "u_shadow_softening",
            "u_height_scale",
            "u_relief",
            "u_model",
        ] {
            assert!(
                !u.contains(absent),
                "scene {id}'s room program has {absent}"
            );
        }
    }
    assert!(!uniforms(2).contains("u_light_specular"));
    assert!(uniforms(1).contains("u_light_specular"));
    // Scene 1's objects: lit and normal-mapped, no height map (no parallax, no shadow).
    let r = renderer(&ctx, &REGISTRY[0], SIZE, TargetFormat::Rgba8);
    let objects: BTreeSet<String> = r.object_uniforms().expect("objects").into_iter().collect();
    assert!(objects.contains("u_model") && objects.contains("u_normal_map"));
    assert!(!objects.contains("u_height_map"));
    assert!(renderer(&ctx, &REGISTRY[1], SIZE, TargetFormat::Rgba8)
        .object_uniforms()
        .is_none());
}

#[test]
fn overrides_that_drop_a_technique_drop_its_uniforms_and_textures() {
    let ctx = context();
    let ov = Overrides {
        parallax: Some(Parallax::None),
        shadow: Some(Shadow::None),
        ..Default::default()
    };
    let mut r = renderer_with(&ctx, &REGISTRY[3], SIZE, TargetFormat::Rgba8, &ov);
    r.draw(0);
    let f = r.features();
    assert_eq!(
        (f.parallax, f.layers, f.shadow, f.shadow_steps),
        (Parallax::None, 0, Shadow::None, 0)
    );
    check(&mut r, &f, "scene 4 without parallax");
    assert!(!r.textures_bound_in_draw().contains(&TextureKind::Height));

    // And switching a shadow technique on brings its uniform and loop with it.
    let ov = Overrides {
        shadow: Some(Shadow::RayMarch),
        ..Default::default()
    };
    let mut r = renderer_with(&ctx, &REGISTRY[3], SIZE, TargetFormat::Rgba8, &ov);
    assert_eq!(r.features().shadow_steps, 30);
    let f = r.features();
    check(&mut r, &f, "scene 4 with ray-marched shadows");
}

#[test]
fn each_frame_issues_exactly_its_budget() {
    let ctx = context();
    for desc in &REGISTRY {
        let f = desc.features;
        let mut r = renderer(&ctx, desc, 16, TargetFormat::Rgba8);
        let budget = frame_budget(&f);
        // From the first frame on: `new` left everything bound.
        for frame in 0..6 {
            r.draw(frame);
            assert_eq!(
                r.last_frame_calls(),
                budget,
                "scene {} frame {frame}: {} (budget {budget})",
                desc.id,
                r.last_frame_calls()
            );
        }
        // A read-back between frames binds only the read framebuffer: still the budget.
        r.finish();
        let _ = r.read_rgba8();
        r.draw(6);
        assert_eq!(
            r.last_frame_calls(),
            budget,
            "scene {} after a read",
            desc.id
        );

        // Lights and camera fixed: nothing of them is uploaded again after the first frame;
        // only scene 1's objects, which turn every frame, get their model matrix.
        let ov = Overrides {
            camera: Some(glperf_agent::scene::params::camera(3)),
            lights: Some(glperf_agent::scene::params::light_positions(3).to_vec()),
            ..Default::default()
        };
        let mut r = renderer_with(&ctx, desc, 16, TargetFormat::Rgba8, &ov);
        r.draw(0);
        assert_eq!(
            r.last_frame_calls(),
            budget,
            "scene {} first fixed frame",
            desc.id
        );
        for frame in 1..4 {
            r.draw(frame);
            let still = budget
                .with(Call::BufferUpload, 0)
                .with(Call::Uniform, f.extra_geometry as u64);
            assert_eq!(
                r.last_frame_calls(),
                still,
                "scene {} fixed frame {frame}: {}",
                desc.id,
                r.last_frame_calls()
            );
        }
    }
}

#[test]
fn bind_state_binds_everything_once_and_interleaving_keeps_the_pixels() {
    let ctx = context();
    let (a_desc, b_desc) = (&REGISTRY[0], &REGISTRY[4]);
    // Scene 1 alone: frame 5 after frame 4.
    let alone = {
        let mut a = renderer(&ctx, a_desc, 16, TargetFormat::Rgba8);
        a.draw(4);
        a.draw(5);
        a.finish();
        a.read_rgba8()
    };
    let mut a = renderer(&ctx, a_desc, 16, TargetFormat::Rgba8);
    a.draw(4);
    // Another scene is built and drawn on the same context in between.
    let mut b = renderer(&ctx, b_desc, 16, TargetFormat::Rgba8);
    b.draw(0);
    let before = gl::calls::snapshot();
    a.bind_state();
    let bound = gl::calls::snapshot().since(&before);
    // Target, viewport and clear values, depth/cull state, every texture, VAO, light buffer,
    // the room's program: each once.
    let textures = a_desc.textures.len() as u64;
    assert_eq!(
        bound,
        GlCalls::NONE
            .with(Call::BindFramebuffer, 1)
            .with(Call::State, 3 + 6)
            .with(Call::BindTexture, 2 * textures)
            .with(Call::BindVertexArray, 1)
            .with(Call::BindBuffer, 1)
            .with(Call::UseProgram, 1),
        "bind_state: {bound}"
    );
    a.draw(5);
    assert_eq!(a.last_frame_calls(), frame_budget(&a_desc.features));
    a.finish();
    assert_eq!(
        a.read_rgba8(),
        alone,
        "scene 1 changed when scene 5 ran in between"
    );

    // Without bind_state, draw notices the other renderer and rebinds by itself.
    b.draw(1);
    a.draw(5);
    assert!(a.last_frame_calls().get(Call::BindTexture) > 0);
    a.finish();
    assert_eq!(a.read_rgba8(), alone, "scene 1 after an unannounced switch");
    a.draw(6);
    assert_eq!(a.last_frame_calls(), frame_budget(&a_desc.features));
}

#[test]
fn broken_shader_gives_a_compile_error_with_the_log() {
    let ctx = context();
    let vs = "#version 330 core\nvoid main() { gl_Position = vec4(0.0); }\n";
    let fs = "#version 330 core\nout vec4 o;\nvoid main() { o = vec4(undeclared_name); }\n";
    match compile_program(&ctx, vs, fs) {
        Err(SceneError::Program(ProgramError::Compile { stage, log })) => {
            assert_eq!(stage, "fragment");
            assert!(!log.trim().is_empty());
        }
        Err(e) => panic!("expected a compile error, got {e}"),
        Ok(_) => panic!("a broken shader compiled"),
    }
    // Through the scene path too (what `compile_failed` reports).
    let ov = Overrides {
        force_compile_error: true,
        ..Default::default()
    };
    match SceneRenderer::new(&ctx, &REGISTRY[1], SIZE, SIZE, TargetFormat::Rgba8, &ov) {
        Err(SceneError::Program(ProgramError::Compile {
            stage: "fragment",
            log,
        })) => assert!(log.contains("forced")),
        Err(e) => panic!("expected a fragment compile error, got {e}"),
        Ok(_) => panic!("a broken scene shader compiled"),
    }
    // A link error: both stages compile, but the vertex stage has no main().
    let vs = "#version 330 core\nvoid helper() {}\n";
    let fs = "#version 330 core\nout vec4 o;\nvoid main() { o = vec4(1.0); }\n";
    match compile_program(&ctx, vs, fs) {
        Err(SceneError::Program(ProgramError::Link { log })) => assert!(!log.trim().is_empty()),
        Err(e) => panic!("expected a link error, got {e}"),
        Ok(_) => panic!("a program without a vertex main() linked"),
    };
}

#[test]
fn gl_errors_are_detected() {
    let ctx = context();
    assert!(gl::check_error(ctx.gl(), "nothing").is_ok());
    gl::provoke_invalid_enum(ctx.gl());
    let err =
        gl::check_error(ctx.gl(), "a wrong enum").expect_err("GL_INVALID_ENUM must be reported");
    assert_eq!(err.code, "GL_INVALID_ENUM");
    assert!(err.to_string().contains("a wrong enum"));
    // Drained: the next check is clean.
    assert!(gl::check_error(ctx.gl(), "after").is_ok());
}

#[test]
#[cfg(debug_assertions)]
#[should_panic(expected = "GL_INVALID_ENUM")]
fn check_gl_panics_in_debug_builds() {
    let ctx = context();
    gl::provoke_invalid_enum(ctx.gl());
    glperf_agent::check_gl!(ctx.gl(), "a wrong enum");
}
