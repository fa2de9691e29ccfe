//! The image-quality sweep on one scene at a small size: error falls as layers rise, POM is at
//! least as good as steep at equal layers, and the reference against itself gives zero.

mod common;

use common::context;
use glperf_agent::quality::{self, metrics, QualityOptions};
use glperf_shared::QualityPoint;

/// Image error that counts as equal: one pixel of 48×48 changing by 0.1 in one channel moves
/// the RMSE by about 1e-3; a tie allows a tenth of that.
const RMSE_TIE: f64 = 1e-4;

fn opts() -> QualityOptions {
    QualityOptions {
        width: 48,
        height: 48,
        // At 48×48 POM reaches the error floor of the 8-bit height map by about 8 layers, so
        // the sweep starts lower to see it fall.
        layers: vec![1, 2, 4, 8, 16, 30],
        reference_layers: 1024,
        // A short cost measurement: every point is timed, with an interval.
        time_budget_s: 2.0,
        shadows: false,
        ..QualityOptions::default()
    }
}

fn series<'a>(points: &'a [QualityPoint], technique: &str) -> Vec<&'a QualityPoint> {
    points.iter().filter(|p| p.technique == technique).collect()
}

#[test]
fn error_falls_with_layers_and_pom_beats_steep() {
    let ctx = context();
    let report = quality::run_quality(&ctx, &opts()).expect("sweep runs");
    print!("{}", quality::table(&report));
    for technique in ["steep", "pom"] {
        let s = series(&report.points, technique);
        assert_eq!(s.len(), 6);
        for pair in s.windows(2) {
            assert!(
                pair[1].rmse <= pair[0].rmse + RMSE_TIE,
                "{technique}: {} layers rmse {} > {} layers rmse {}",
                pair[1].layers.unwrap_or(0),
                pair[1].rmse,
                pair[0].layers.unwrap_or(0),
                pair[0].rmse
            );
        }
        // Over the whole sweep the fall is real, not a tie.
        assert!(
            s[4].rmse < s[0].rmse - RMSE_TIE,
            "{technique}: no improvement"
        );
    }
    let (steep, pom) = (
        series(&report.points, "steep"),
        series(&report.points, "pom"),
    );
    for (s, p) in steep.iter().zip(&pom) {
        assert_eq!(s.layers, p.layers);
        assert!(p.rmse <= s.rmse + RMSE_TIE, "{:?} vs {:?}", p, s);
    }
    for p in &report.points {
        assert!(p.rmse.is_finite() && p.psnr_db.is_finite() && (-1.0..=1.0).contains(&p.ssim));
        assert!(p.gpu_ms > 0.0, "{p:?}");
        assert!(
            p.gpu_ms_ci95.is_some_and(|c| c >= 0.0 && c.is_finite()),
            "{p:?}"
        );
        assert!(p.on_front.is_some(), "{p:?}");
    }
    // The cheapest point and the best one are always on the front.
    let best = report
        .points
        .iter()
        .min_by(|a, b| a.rmse.total_cmp(&b.rmse))
        .expect("points");
    assert_eq!(best.on_front, Some(true), "{best:?}");
}

#[test]
fn the_reference_against_itself_is_zero() {
    let ctx = context();
    let o = QualityOptions {
        layers: vec![1024],
        ..opts()
    };
    let report = quality::run_quality(&ctx, &o).expect("sweep runs");
    // POM at the reference's own layer count renders the reference again.
    let p = series(&report.points, "pom")[0];
    assert_eq!(p.rmse, 0.0, "{p:?}");
    assert_eq!(p.psnr_db, metrics::PSNR_IDENTICAL_DB);
    assert!((p.ssim - 1.0).abs() < 1e-12);
}

/// With the shadow points (scenes 1 and 5) in the sweep, `on_front` is each scene's own front,
/// as the pages compute it (`interval_front` over that scene's points): the JSON and the pages
/// agree, and a scene's best point is on its front whatever the other scenes cost.
#[test]
fn the_front_in_the_json_is_each_scenes_own() {
    let ctx = context();
    let o = QualityOptions {
        width: 32,
        height: 32,
        layers: vec![4, 30],
        reference_layers: 256,
        reference_shadow_steps: 64,
        time_budget_s: 1.5,
        shadows: true,
        ..QualityOptions::default()
    };
    let report = quality::run_quality(&ctx, &o).expect("sweep runs");
    print!("{}", quality::table(&report));
    let mut scenes: Vec<u8> = report.points.iter().map(|p| p.scene).collect();
    scenes.sort_unstable();
    scenes.dedup();
    assert_eq!(scenes, [1, 4, 5]);
    for scene in scenes {
        let group: Vec<QualityPoint> = report
            .points
            .iter()
            .filter(|p| p.scene == scene)
            .cloned()
            .collect();
        let pages = glperf_shared::quality::interval_front(&group);
        let json: Vec<bool> = group.iter().map(|p| p.on_front == Some(true)).collect();
        assert_eq!(json, pages, "scene {scene}: {group:?}");
        let best = group
            .iter()
            .min_by(|a, b| a.rmse.total_cmp(&b.rmse))
            .expect("points");
        assert_eq!(best.on_front, Some(true), "scene {scene}: {best:?}");
    }
}

/// The full sweep as `glperf-agent quality` runs it (128×128, shadows included), with
/// timings. Run it with
/// `cargo test --release -p glperf-agent --test quality -- --ignored --nocapture`.
#[test]
#[ignore]
fn full_sweep() {
    let ctx = context();
    let start = std::time::Instant::now();
    let report = quality::run_quality(&ctx, &QualityOptions::default()).expect("sweep runs");
    print!("{}", quality::table(&report));
    println!("full sweep: {:.1} s", start.elapsed().as_secs_f64());
    println!("{}", serde_json::to_string(&report).expect("serialises"));
}

/// The guards act only on extreme cases: at the scenes' own cameras the guarded and the
/// thesis's unguarded programs draw nearly the same frame. What differs (scene 1, about 1% of
/// the pixels, by a few levels) is where a light is below a curved object's horizon (L.z ≤ 0)
/// while its normal map still faces the light: the thesis marches a shadow ray there, the guard
/// counts it as shadowed.
#[test]
fn the_guards_do_not_change_the_look_at_the_scenes_cameras() {
    let ctx = context();
    for scene in glperf_shared::scenes::ids() {
        for frame in [0u64, 200] {
            let (rmse, share) = quality::guard_effect(&ctx, scene, 64, 64, frame).expect("renders");
            println!(
                "scene {scene} frame {frame}: rmse {rmse:.5}, {:.2}% pixels differ",
                100.0 * share
            );
            // Scene 5: the thesis's soft shadow (1 - max s_k) * 0.45 goes negative where the
            // height field rises steeply toward a light, and one light's negative term darkens
            // what the others lit; the guard clamps it at 0 ("never negative light"). In the
            // thesis's 10-unit room, with unfiltered (mip-less) heights, that happens on about
            // 14% of the pixels of frame 0 at 64x64, by RMSE 0.012. Elsewhere the guards
            // change nearly nothing.
            let (max_rmse, max_share) = if scene == 5 {
                (0.02, 0.2)
            } else {
                (0.005, 0.03)
            };
            assert!(rmse <= max_rmse, "scene {scene} frame {frame}: rmse {rmse}");
            assert!(share <= max_share, "scene {scene} frame {frame}: {share}");
        }
    }
}
