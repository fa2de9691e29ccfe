//! "Leave out what a scene does not need" (thesis §5.1): each scene's program, textures and
//! buffers are exactly what its declaration implies. Also: compile failures come back typed with
//! the driver's log, and GL errors are caught.

mod common;

use std::collections::BTreeSet;

use common::{context, renderer, renderer_with};
use glperf_agent::gl::{self, program::ProgramError};
use glperf_agent::scene::renderer::compile_program;
use glperf_agent::scene::{
    textures_for, Features, Overrides, Parallax, SceneError, SceneRenderer, Shadow, TargetFormat,
    TextureKind, REGISTRY,
};

const SIZE: u32 = 32;

/// The uniforms a program with these features must have, derived from the features alone.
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
    // The eye vector serves parallax and the specular half vector only.
    if f.parallax != Parallax::None || f.specular {
        add("u_eye");
    }
    if f.bump {
        add("u_normal_map");
    }
    if f.parallax != Parallax::None || f.shadow != Shadow::None {
        add("u_height_map");
        add("u_height_scale");
    }
    if matches!(f.parallax, Parallax::Steep | Parallax::Occlusion) {
        add("u_layers");
    }
    if f.specular {
        add("u_light_specular");
    }
    match f.shadow {
        Shadow::None => {}
        Shadow::RayMarch => add("u_shadow_steps"),
        Shadow::HeightMap => add("u_shadow_softening"),
    }
    if f.extra_geometry {
        add("u_model");
        add("u_relief");
    }
    u
}

fn expected_buffers(f: &Features) -> BTreeSet<&'static str> {
    let mut b: BTreeSet<&str> = ["room_vbo", "room_ibo", "lights_ubo"].into();
    if f.extra_geometry {
        b.extend(["objects_vbo", "objects_ibo"]);
    }
    b
}

fn check(r: &SceneRenderer, f: &Features, what: &str) {
    let uniforms: BTreeSet<String> = r.active_uniforms().into_iter().collect();
    assert_eq!(uniforms, expected_uniforms(f), "{what}: active uniforms");
    assert_eq!(
        r.textures_bound_in_draw(),
        textures_for(f),
        "{what}: textures bound in draw"
    );
    let buffers: BTreeSet<&str> = r.buffers().into_iter().collect();
    assert_eq!(buffers, expected_buffers(f), "{what}: buffers");
}

#[test]
fn each_scene_has_exactly_what_it_declares() {
    let ctx = context();
    for desc in &REGISTRY {
        let mut r = renderer(&ctx, desc, SIZE, TargetFormat::Rgba8);
        r.draw(3);
        check(&r, &desc.features, &format!("scene {}", desc.id));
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
    let s2 = uniforms(2);
    for absent in [
        "u_light_specular",
        "u_layers",
        "u_shadow_steps",
        "u_shadow_softening",
        "u_model",
    ] {
        assert!(!s2.contains(absent), "scene 2 has {absent}");
    }
    for id in 2..=4 {
        assert!(
            !uniforms(id).iter().any(|u| u.starts_with("u_shadow")),
            "scene {id} has shadow uniforms"
        );
    }
    assert!(uniforms(1).contains("u_shadow_steps") && uniforms(5).contains("u_shadow_softening"));
    assert!(uniforms(1).contains("u_light_specular"));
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
    check(&r, &f, "scene 4 without parallax");
    assert!(!r.textures_bound_in_draw().contains(&TextureKind::Height));

    // And switching a shadow technique on brings its uniform and loop with it.
    let ov = Overrides {
        shadow: Some(Shadow::RayMarch),
        ..Default::default()
    };
    let r = renderer_with(&ctx, &REGISTRY[3], SIZE, TargetFormat::Rgba8, &ov);
    assert_eq!(r.features().shadow_steps, 30);
    check(&r, &r.features(), "scene 4 with ray-marched shadows");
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
