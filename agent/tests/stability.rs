//! The extreme-case matrix at a small size on the machine at hand (llvmpipe in CI): every case
//! finite and bounded with the guarded shaders, and the check able to fail (the thesis's
//! unguarded formulas fail some case).

mod common;

use common::context;
use glperf_agent::stability::{self, cases, CheckOptions};

fn small(safe_math: bool) -> CheckOptions {
    CheckOptions {
        width: 16,
        height: 16,
        safe_math,
        large: false,
        ..CheckOptions::default()
    }
}

#[test]
fn every_extreme_case_is_finite_and_bounded_with_the_guards() {
    let ctx = context();
    let results = stability::run_all(&ctx, &small(true)).expect("check runs");
    print!("{}", stability::table(&results));
    let cases = cases::all(16, 16, false).len();
    assert_eq!(results.len(), cases * 5, "every case with every scene");
    for r in &results {
        assert!(
            r.stats.covered > 0,
            "{} scene {}: nothing drawn",
            r.case.case,
            r.case.scene
        );
        assert!(
            r.case.passed,
            "{} scene {}: {:?}",
            r.case.case, r.case.scene, r.case.detail
        );
    }
    let report = stability::report(&results);
    assert!(report.passed);
    // The grazing views really are grazing: the search ran into the E.z limit somewhere.
    let grazing = results
        .iter()
        .find(|r| r.case.case == "view_89_9_deep" && r.case.scene == 3)
        .expect("grazing case");
    assert!(grazing.case.max_offset_texels > 100.0, "{:?}", grazing.case);
}

#[test]
fn the_unguarded_thesis_formulas_fail_some_case() {
    let ctx = context();
    let results = stability::run_all(&ctx, &small(false)).expect("check runs");
    print!("{}", stability::table(&results));
    let failed: Vec<String> = results
        .iter()
        .filter(|r| !r.case.passed)
        .map(|r| format!("{}/{}", r.case.case, r.case.scene))
        .collect();
    assert!(!failed.is_empty(), "the check never fails");
    // The grazing view divides by E.z ≈ 0.0017: far past the offset the guard allows.
    assert!(
        failed.iter().any(|f| f.starts_with("view_89_9")),
        "{failed:?}"
    );
    assert!(!stability::report(&results).passed);
}

/// The full check as `glperf-agent check` runs it (64×64, the 1×1 and the 4096×4096 targets),
/// with timings. Too slow for CI on llvmpipe; run it with
/// `cargo test --release -p glperf-agent --test stability -- --ignored --nocapture`.
#[test]
#[ignore]
fn full_check_with_the_large_target() {
    let ctx = context();
    let start = std::time::Instant::now();
    let results = stability::run_all(&ctx, &CheckOptions::default()).expect("check runs");
    print!("{}", stability::table(&results));
    println!("full check: {:.1} s", start.elapsed().as_secs_f64());
    assert!(stability::report(&results).passed);
}

/// A case whose targets the driver cannot allocate is skipped, not failed: the 4096×4096 case
/// under a memory cap that refuses it (the machine at hand never runs out; the cap fails the
/// allocation as `GL_OUT_OF_MEMORY` does).
#[test]
fn a_case_whose_targets_do_not_fit_is_skipped_and_the_check_still_passes() {
    use glperf_agent::gl::target::{ColorFormat, RenderTarget, TargetError};
    let ctx = context();
    let refused = RenderTarget::new(
        ctx.gl(),
        4096,
        4096,
        ColorFormat::Rgba32f,
        2,
        Some(64 << 20),
    );
    assert!(
        matches!(refused, Err(TargetError::OutOfMemory { .. })),
        "{:?}",
        refused.err()
    );
    assert!(RenderTarget::new(ctx.gl(), 8, 8, ColorFormat::Rgba32f, 2, Some(64 << 20)).is_ok());

    let opts = CheckOptions {
        width: 8,
        height: 8,
        scenes: vec![2],
        large: true,
        target_memory_cap: Some(64 << 20),
        ..CheckOptions::default()
    };
    let results = stability::run_all(&ctx, &opts).expect("the check runs");
    let table = stability::table(&results);
    print!("{table}");
    let (large, rest): (Vec<_>, Vec<_>) = results.iter().partition(|r| r.case.case == "size_4096");
    assert_eq!(large.len(), 1);
    assert!(
        large[0].skipped && large[0].case.passed,
        "{:?}",
        large[0].case
    );
    assert_eq!(
        large[0].case.detail.as_deref(),
        Some(stability::SKIPPED_NO_MEMORY)
    );
    assert!(rest.iter().all(|r| !r.skipped && r.case.passed));
    assert!(stability::report(&results).passed);
    assert!(table.contains("size_4096") && table.contains("skipped: not enough memory"));
}
