//! Seed data for the page tests and the browser test: runs built field by field, so each test
//! knows exactly which value every bar and cell must show. They go in through `insert_run`, the
//! same path a POST takes, so the summary tables are what ingest maintains.
#![allow(dead_code)]

#[path = "../fixtures/mod.rs"]
mod fixtures;

use chrono::{DateTime, Duration, Utc};
// Not every test that includes this module names both.
#[allow(unused_imports)]
pub use fixtures::{GTX480, LLVMPIPE};
use glperf_server::db::Store;
use glperf_shared::scenes::SCENE_COUNT;
use glperf_shared::{
    CheckCase, CheckReport, ErrorPoint, QualityPoint, QualityReport, Run, SceneResult, SceneStatus,
};

pub const SUITE_OLD: &str = "suite-2026-old-aaaaaaaaaaaa";
pub const SUITE_NEW: &str = "suite-2026-new-bbbbbbbbbbbb";

pub const RX6800: &str = "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)";
pub const EVIL: &str = "<script>alert(1)</script>";

/// Median FPS per scene of each GPU in the new suite (each GPU's runs are spread symmetrically
/// around these, so the stored median is exactly this).
pub const GTX480_FPS: [f64; SCENE_COUNT] = [25.0, 2800.0, 1900.0, 1800.0, 280.0];
pub const RX6800_FPS: [f64; SCENE_COUNT] = [60.0, 5000.0, 3000.0, 2900.0, 600.0];
pub const LLVMPIPE_FPS: [f64; SCENE_COUNT] = [1.0, 40.0, 20.0, 19.0, 2.0];
pub const EVIL_FPS: [f64; SCENE_COUNT] = [5.0, 100.0, 50.0, 45.0, 8.0];
/// The GTX 480 in the old suite.
pub const GTX480_OLD_FPS: [f64; SCENE_COUNT] = [20.0, 2000.0, 1500.0, 1400.0, 200.0];

pub const COMPILE_LOG: &str =
    "0:12(3): error: syntax error, unexpected '<' in \"while (h < height)\"";

pub fn error_points(rel_at_1s: f64) -> Vec<ErrorPoint> {
    [0.25, 0.5, 1.0, 2.0, 4.0]
        .iter()
        .map(|&t| ErrorPoint {
            t_s: t,
            frames: (t * 200.0) as u64,
            mean_ms: 5.0,
            // A little flatter than 1/√t, as correlated frame times make it.
            rel_ci95: rel_at_1s * t.powf(-0.42),
        })
        .collect()
}

/// Scene `scene` measured at `fps`; its error falls from `0.02 × scene` at 1 s.
pub fn ok_scene(scene: u8, fps: f64) -> SceneResult {
    fixtures::measured_scene(scene, fps, error_points(0.02 * f64::from(scene)))
}

pub fn failed_scene(scene: u8, log: &str) -> SceneResult {
    fixtures::failed_scene(scene, SceneStatus::CompileFailed, log)
}

pub fn run(
    renderer: &str,
    vendor: &str,
    suite: &str,
    scenes: Vec<SceneResult>,
    started_at: DateTime<Utc>,
) -> Run {
    fixtures::run(
        fixtures::machine(renderer, vendor),
        suite,
        scenes,
        started_at,
    )
}

/// Scenes at `base` FPS × `factor`. The error curves differ per GPU (faster GPUs measure more
/// frames, so their error falls lower), as they would on real machines.
fn spread(base: [f64; SCENE_COUNT], factor: f64) -> Vec<SceneResult> {
    glperf_shared::scenes::ids()
        .map(|n| {
            let fps = base[usize::from(n) - 1] * factor;
            let mut s = ok_scene(n, fps);
            let rel = 0.2 / (1.0 + fps.log10().max(0.0) * 1.5);
            s.error_vs_time = error_points(rel);
            s
        })
        .collect()
}

pub fn check_report() -> CheckReport {
    let case = |name: &str, scene: u8, nonfinite: u64, passed: bool| CheckCase {
        case: name.to_owned(),
        scene,
        width: 64,
        height: 64,
        nonfinite_pixels: nonfinite,
        out_of_range_pixels: 0,
        max_offset_texels: 3.5,
        max_iterations: 31,
        passed,
        detail: (!passed).then(|| "NaN where E.z = 0".to_owned()),
    };
    CheckReport {
        passed: false,
        cases: vec![
            case("grazing_89_9", 4, 12, false),
            case("light_below_horizon", 1, 0, true),
            case("height_checker", 3, 0, true),
        ],
    }
}

/// Scene 4 quality points. The Pareto front (cost, error) is bump, simple, steep 8, pom 8,
/// pom 30: steep 30 and pom 64 are dominated.
pub fn quality_report() -> QualityReport {
    let p = |technique: &str, layers: Option<u32>, rmse: f64, gpu_ms: f64| QualityPoint {
        scene: 4,
        technique: technique.to_owned(),
        layers,
        rmse,
        psnr_db: -20.0 * rmse.log10(),
        ssim: 1.0 - rmse,
        gpu_ms,
        gpu_ms_ci95: None,
        on_front: None,
    };
    QualityReport {
        width: 256,
        height: 256,
        reference: "2048 linear steps + 8 binary refinements".to_owned(),
        points: vec![
            p("bump", None, 0.2, 0.5),
            p("simple", None, 0.15, 0.55),
            p("steep", Some(8), 0.1, 0.8),
            p("steep", Some(30), 0.06, 1.5),
            p("pom", Some(8), 0.05, 0.9),
            p("pom", Some(30), 0.03, 1.6),
            p("pom", Some(64), 0.031, 2.5),
        ],
    }
}

pub const PARETO_POINTS: usize = 5;

/// What [`seed`] stored.
pub struct Seeded {
    /// A run of the RX 6800 in the new suite (has a quality report).
    pub rx_run: Run,
    /// The llvmpipe run with the compile failure.
    pub failed_run: Run,
    pub evil_run: Run,
}

/// Four GPUs in the new suite (GTX 480 ×3 runs, RX 6800 ×3, llvmpipe ×2 with scene 3 failing
/// to compile in both, an escaping test GPU ×1) and the GTX 480 ×2 in an older suite, ingested
/// first so the new suite is the newest.
pub async fn seed(db: &Store) -> Seeded {
    let t0 = Utc::now() - Duration::days(10);
    let mut at = 0;
    let mut next = || {
        at += 1;
        t0 + Duration::hours(at)
    };
    for f in [0.9, 1.1] {
        insert(
            db,
            &run(
                GTX480,
                "NVIDIA Corporation",
                SUITE_OLD,
                spread(GTX480_OLD_FPS, f),
                next(),
            ),
        )
        .await;
    }
    for f in [0.9, 1.0, 1.1] {
        let mut r = run(
            GTX480,
            "NVIDIA Corporation",
            SUITE_NEW,
            spread(GTX480_FPS, f),
            next(),
        );
        if f == 1.0 {
            r.check = Some(check_report());
        }
        insert(db, &r).await;
    }
    let mut rx_run = None;
    for f in [0.9, 1.0, 1.1] {
        let mut r = run(RX6800, "AMD", SUITE_NEW, spread(RX6800_FPS, f), next());
        if f == 1.0 {
            r.quality = Some(quality_report());
            rx_run = Some(r.clone());
        }
        insert(db, &r).await;
    }
    let mut failed_run = None;
    for f in [0.9, 1.1] {
        let mut scenes = spread(LLVMPIPE_FPS, f);
        scenes[2] = failed_scene(3, COMPILE_LOG);
        let r = run(LLVMPIPE, "Mesa", SUITE_NEW, scenes, next());
        failed_run = Some(r.clone());
        insert(db, &r).await;
    }
    let evil_run = run(
        EVIL,
        "Evil <b>Corp</b>",
        SUITE_NEW,
        spread(EVIL_FPS, 1.0),
        next(),
    );
    insert(db, &evil_run).await;
    Seeded {
        rx_run: rx_run.expect("seeded"),
        failed_run: failed_run.expect("seeded"),
        evil_run,
    }
}

pub async fn insert(db: &Store, run: &Run) {
    if let Err(problems) = glperf_shared::validate::validate(run) {
        panic!("seed run is invalid: {problems:?}");
    }
    glperf_server::db::ingest::insert_run(db, run)
        .await
        .expect("insert seed run");
}

/// The slug the server gave the GPU whose renderer string is `renderer`.
pub async fn slug_of(db: &Store, renderer: &str) -> String {
    glperf_server::with_pool!(db, p => sqlx::query_scalar(
        "SELECT g.slug FROM gpus g JOIN runs r ON r.gpu_id = g.id WHERE r.gl_renderer = $1 LIMIT 1",
    )
    .bind(renderer)
    .fetch_one(p)
    .await)
    .expect("GPU of renderer")
}

/// Renderer strings of more GPUs, for pages that should look like a real deployment.
pub const MORE_GPUS: [(&str, &str, f64); 8] = [
    (
        "NVIDIA GeForce RTX 3080/PCIe/SSE2",
        "NVIDIA Corporation",
        4.2,
    ),
    (
        "AMD Radeon RX 580 Series (polaris10, LLVM 15.0.7, DRM 3.49, 6.1.0)",
        "AMD",
        1.3,
    ),
    ("Mesa Intel(R) UHD Graphics 630 (CML GT2)", "Intel", 0.35),
    ("Mesa Intel(R) Arc(tm) A770 Graphics (DG2)", "Intel", 2.1),
    (
        "NVIDIA GeForce GT 1030/PCIe/SSE2",
        "NVIDIA Corporation",
        0.5,
    ),
    ("virgl (NVIDIA GeForce RTX 2070)", "Mesa", 0.9),
    (
        "zink Vulkan 1.3(NVIDIA GeForce GTX 1060 6GB (NVIDIA_PROPRIETARY))",
        "Mesa",
        1.1,
    ),
    (
        "AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 16.0.6, DRM 3.54, 6.5.0)",
        "AMD",
        6.0,
    ),
];

/// [`seed`] plus two runs of each of [`MORE_GPUS`] in the new suite (FPS = GTX 480 × factor).
pub async fn seed_many(db: &Store) -> Seeded {
    let seeded = seed(db).await;
    let t0 = Utc::now() - Duration::days(3);
    for (i, (renderer, vendor, factor)) in MORE_GPUS.iter().enumerate() {
        for (j, f) in [0.95, 1.05].iter().enumerate() {
            let at = t0 + Duration::hours((i * 2 + j) as i64);
            insert(
                db,
                &run(
                    renderer,
                    vendor,
                    SUITE_NEW,
                    spread(GTX480_FPS, factor * f),
                    at,
                ),
            )
            .await;
        }
    }
    seeded
}

/// Number of GPUs with a measured median in `scene` of the newest suite.
pub async fn measured_gpus(db: &Store, scene: i64) -> usize {
    let n: i64 = glperf_server::with_pool!(db, p => sqlx::query_scalar(
        "SELECT COUNT(*) FROM gpu_scene_summary WHERE suite_version = $1 AND scene = $2
           AND median_fps IS NOT NULL",
    )
    .bind(SUITE_NEW)
    .bind(scene)
    .fetch_one(p)
    .await)
    .expect("count");
    usize::try_from(n).expect("count")
}
