//! Realistic synthetic runs for the server's tests and benchmarks (cargo feature `fixtures`).
//!
//! The runs look like what the agent sends: real GL strings of a handful of GPUs, the five
//! scenes with the thesis's cost profile (scenes 1 and 5 an order of magnitude slower than 2–4;
//! GTX 480 ≈ 25 / 2800 / 1900 / 1800 / 280 FPS), frame-time statistics that are consistent with
//! each other, and an `error_vs_time` that falls like 1/√t until the stopping rule is met. They
//! are deterministic in their seed, and every one passes [`crate::validate::validate`].
//!
//! ```
//! use glperf_shared::fixture::{realistic_runs, RunBuilder};
//! use glperf_shared::SceneStatus;
//! let run = RunBuilder::new()
//!     .gpu("Mesa", "llvmpipe (LLVM 15.0.6, 256 bits)", "4.5 (Core Profile) Mesa 23.2.1")
//!     .seed(7)
//!     .scene_status(3, SceneStatus::CompileFailed, Some("0:1(10): error: syntax error"))
//!     .fps(2, 55.0)
//!     .build();
//! assert_eq!(run.scenes.len(), glperf_shared::scenes::SCENE_COUNT);
//! assert_eq!(realistic_runs(20, 1).len(), 20);
//! ```

use chrono::{DateTime, TimeDelta, TimeZone, Utc};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::run::{
    CheckCase, CheckReport, ErrorPoint, FrameStats, ImageInfo, Machine, QualityPoint,
    QualityReport, Run, SceneResult, SceneStatus, Settings, TimingSource, SCHEMA_VERSION,
};
use crate::scenes::{self, LAST_SCENE, SCENE_COUNT};

/// The two suite versions fixtures are spread over (runs of different suites never compare).
pub const SUITE_VERSIONS: [&str; 2] = ["3f9a1c0d2b7e4f60", "8b21e7c4d5a69f03"];

/// A GPU of the fixtures: its GL strings and its FPS in scenes 1–5 at 700×700.
struct SampleGpu {
    vendor: &'static str,
    renderer: &'static str,
    version: &'static str,
    fps: [f64; SCENE_COUNT],
}

#[rustfmt::skip]
const GPUS: &[SampleGpu] = &[
    // The three GPUs of the thesis, with its measured FPS.
    SampleGpu { vendor: "NVIDIA Corporation", renderer: "NVIDIA GeForce GTX 480/PCIe/SSE2", version: "4.6.0 NVIDIA 390.157",
                fps: [25.0, 2800.0, 1900.0, 1800.0, 280.0] },
    SampleGpu { vendor: "ATI Technologies Inc.", renderer: "ATI Radeon HD 6750", version: "4.1.10750 Compatibility Profile Context",
                fps: [16.0, 1200.0, 700.0, 650.0, 80.0] },
    SampleGpu { vendor: "ATI Technologies Inc.", renderer: "ATI Mobility Radeon HD 3650", version: "3.3.10237 Compatibility Profile Context",
                fps: [7.0, 80.0, 47.0, 45.0, 8.0] },
    // Current hardware, scaled from the GTX 480 by typical shader throughput.
    SampleGpu { vendor: "NVIDIA Corporation", renderer: "NVIDIA GeForce RTX 3080/PCIe/SSE2", version: "4.6.0 NVIDIA 535.183.01",
                fps: [210.0, 21000.0, 15000.0, 14000.0, 2300.0] },
    SampleGpu { vendor: "AMD", renderer: "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)", version: "4.6 (Core Profile) Mesa 23.1.9",
                fps: [180.0, 18000.0, 13000.0, 12000.0, 2000.0] },
    SampleGpu { vendor: "ATI Technologies Inc.", renderer: "AMD Radeon RX 580 Series", version: "4.6.14761 Compatibility Profile Context 21.30.44.01",
                fps: [70.0, 7500.0, 5200.0, 4900.0, 780.0] },
    SampleGpu { vendor: "Intel", renderer: "Mesa Intel(R) UHD Graphics 620 (KBL GT2)", version: "4.6 (Core Profile) Mesa 23.2.1-1~bpo12+rc2",
                fps: [4.0, 420.0, 260.0, 250.0, 38.0] },
    SampleGpu { vendor: "nouveau", renderer: "NV124", version: "4.3 (Core Profile) Mesa 22.3.6",
                fps: [12.0, 1400.0, 950.0, 900.0, 140.0] },
    SampleGpu { vendor: "Apple", renderer: "Apple M1", version: "4.1 Metal - 76.3",
                fps: [60.0, 6000.0, 4100.0, 3900.0, 620.0] },
    SampleGpu { vendor: "Mesa", renderer: "llvmpipe (LLVM 15.0.6, 256 bits)", version: "4.5 (Core Profile) Mesa 23.2.1-1~bpo12+rc2",
                fps: [0.6, 55.0, 30.0, 28.0, 4.5] },
];

/// (GL_VENDOR, GL_RENDERER, GL_VERSION) of the fixtures' GPUs, as their drivers report them.
pub fn sample_gpus() -> Vec<(&'static str, &'static str, &'static str)> {
    GPUS.iter()
        .map(|g| (g.vendor, g.renderer, g.version))
        .collect()
}

/// `n` runs spread round-robin over [`sample_gpus`] and both [`SUITE_VERSIONS`] (every GPU gets
/// runs of both suites once `n ≥ 2 × GPUs`), five scenes each, a few with a failed scene and
/// some with check or quality reports, at increasing times in the past.
pub fn realistic_runs(n: usize, seed: u64) -> Vec<Run> {
    let mut rng = StdRng::seed_from_u64(seed);
    let base = Utc
        .with_ymd_and_hms(2024, 1, 1, 0, 0, 0)
        .single()
        .unwrap_or(DateTime::UNIX_EPOCH);
    (0..n)
        .map(|i| {
            let gpu = &GPUS[i % GPUS.len()];
            let suite = SUITE_VERSIONS[(i / GPUS.len()) % SUITE_VERSIONS.len()];
            // Five minutes apart: a million runs still end before 2034.
            let at = base + TimeDelta::seconds(i as i64 * 300 + rng.gen_range(0..240));
            let mut b = RunBuilder::new()
                .gpu(gpu.vendor, gpu.renderer, gpu.version)
                .suite(suite)
                .seed(rng.gen())
                .started_at(at);
            if rng.gen_bool(0.05) {
                let scene = rng.gen_range(1..=LAST_SCENE);
                b = b.scene_status(scene, SceneStatus::CompileFailed, None);
            } else if rng.gen_bool(0.02) {
                let scene = rng.gen_range(1..=LAST_SCENE);
                b = b.scene_status(scene, SceneStatus::Failed, None);
            }
            if rng.gen_bool(0.1) {
                b = b.with_check();
            }
            if rng.gen_bool(0.05) {
                b = b.with_quality();
            }
            b.build()
        })
        .collect()
}

/// Fluent builder of one realistic run. Defaults: the GTX 480 of the thesis, the first suite
/// version, seed 0, all five scenes measured ok at 700×700, no check or quality report.
#[derive(Debug, Clone)]
pub struct RunBuilder {
    vendor: String,
    renderer: String,
    version: String,
    suite: String,
    seed: u64,
    started_at: DateTime<Utc>,
    scenes: Vec<u8>,
    status: [(SceneStatus, Option<String>); SCENE_COUNT],
    fps: [Option<f64>; SCENE_COUNT],
    size: (u32, u32),
    check: bool,
    quality: bool,
}

impl Default for RunBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl RunBuilder {
    pub fn new() -> Self {
        let g = &GPUS[0];
        Self {
            vendor: g.vendor.to_owned(),
            renderer: g.renderer.to_owned(),
            version: g.version.to_owned(),
            suite: SUITE_VERSIONS[0].to_owned(),
            seed: 0,
            started_at: Utc
                .with_ymd_and_hms(2025, 11, 1, 12, 0, 0)
                .single()
                .unwrap_or(DateTime::UNIX_EPOCH),
            scenes: scenes::ids().collect(),
            status: std::array::from_fn(|_| (SceneStatus::Ok, None)),
            fps: [None; SCENE_COUNT],
            size: (700, 700),
            check: false,
            quality: false,
        }
    }

    /// The GL strings. FPS defaults to the matching sample GPU's profile, or the GTX 480's
    /// scaled by a factor hashed from the renderer string for an unknown GPU.
    pub fn gpu(mut self, vendor: &str, renderer: &str, version: &str) -> Self {
        vendor.clone_into(&mut self.vendor);
        renderer.clone_into(&mut self.renderer);
        version.clone_into(&mut self.version);
        self
    }

    pub fn suite(mut self, suite_version: &str) -> Self {
        suite_version.clone_into(&mut self.suite);
        self
    }

    /// Seed of everything random in the run: its id, noise of the numbers, image hashes.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    pub fn started_at(mut self, at: DateTime<Utc>) -> Self {
        self.started_at = at;
        self
    }

    /// Which scenes the run holds, in this order (default 1–5). Ids outside 1–5 are kept as
    /// they are, so tests can build invalid runs.
    pub fn scenes(mut self, ids: &[u8]) -> Self {
        self.scenes = ids.to_vec();
        self
    }

    /// Status of scene `n` (1–5). A non-ok scene gets zeros and nulls as the agent sends them,
    /// and `error` (or a driver-like message when `None`).
    pub fn scene_status(mut self, n: u8, status: SceneStatus, error: Option<&str>) -> Self {
        if let Some(slot) = scene_index(n).and_then(|i| self.status.get_mut(i)) {
            *slot = (status, error.map(str::to_owned));
        }
        self
    }

    /// Mean FPS of scene `n` (1–5); the measured FPS lands within a frame of it.
    pub fn fps(mut self, n: u8, fps: f64) -> Self {
        if let Some(slot) = scene_index(n).and_then(|i| self.fps.get_mut(i)) {
            *slot = Some(fps);
        }
        self
    }

    /// Render size of the run (default 700×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Adds a passing `check` report.
    pub fn with_check(mut self) -> Self {
        self.check = true;
        self
    }

    /// Adds a `quality` report.
    pub fn with_quality(mut self) -> Self {
        self.quality = true;
        self
    }

    pub fn build(self) -> Run {
        let mut rng = StdRng::seed_from_u64(self.seed);
        let id = uuid::Builder::from_random_bytes(rng.gen()).into_uuid();
        let profile = self.profile();
        let software = self.renderer.contains("llvmpipe") || self.renderer.contains("softpipe");
        let settings = Settings {
            width: self.size.0,
            height: self.size.1,
            target_rel_error: 0.01,
            min_time_s: 2.0,
            max_time_s: 30.0,
        };
        let timing_source = if software {
            TimingSource::CpuFinish
        } else {
            TimingSource::GpuTimer
        };
        // One run-wide speed jitter (clocks, thermals) and per-scene noise on top.
        let run_speed = rng.gen_range(0.96..1.04);
        let scenes = self
            .scenes
            .iter()
            .map(|&n| {
                let i = scene_index(n).unwrap_or(0);
                let (status, error) = self
                    .status
                    .get(i)
                    .cloned()
                    .unwrap_or((SceneStatus::Ok, None));
                let fps = self.fps.get(i).copied().flatten().unwrap_or_else(|| {
                    profile.get(i).copied().unwrap_or(100.0) * run_speed * rng.gen_range(0.98..1.02)
                });
                match status {
                    SceneStatus::Ok => ok_scene(&mut rng, n, fps, &settings, timing_source),
                    _ => failed_scene(&mut rng, n, status, error, timing_source),
                }
            })
            .collect();
        let check = self.check.then(|| check_report(&mut rng));
        let quality = self.quality.then(|| quality_report(&mut rng, &profile));
        Run {
            schema_version: SCHEMA_VERSION,
            id,
            agent_version: env!("CARGO_PKG_VERSION").to_owned(),
            suite_version: self.suite.clone(),
            started_at: self.started_at,
            machine: machine(&mut rng, &self, software),
            settings,
            scenes,
            check,
            quality,
        }
    }

    fn profile(&self) -> [f64; SCENE_COUNT] {
        if let Some(g) = GPUS.iter().find(|g| g.renderer == self.renderer) {
            return g.fps;
        }
        // An unknown GPU: the GTX 480's profile scaled by 0.1–10×, fixed per renderer string.
        let h = self
            .renderer
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
        let factor = 10f64.powf((h % 2001) as f64 / 1000.0 - 1.0);
        GPUS[0].fps.map(|f| f * factor)
    }
}

fn scene_index(n: u8) -> Option<usize> {
    scenes::index(i64::from(n))
}

fn machine(rng: &mut StdRng, b: &RunBuilder, software: bool) -> Machine {
    const HOSTS: [(&str, &str, &str, u32, u64); 4] = [
        (
            "Debian GNU/Linux 12 (bookworm)",
            "6.1.0-28-amd64",
            "AMD Ryzen 7 5800X 8-Core Processor",
            16,
            32_016,
        ),
        (
            "Ubuntu 22.04.4 LTS",
            "6.5.0-41-generic",
            "Intel(R) Core(TM) i7-8550U CPU @ 1.80GHz",
            8,
            15_872,
        ),
        (
            "Fedora Linux 40 (Workstation Edition)",
            "6.9.7-200.fc40.x86_64",
            "Intel(R) Core(TM) i5-2500K CPU @ 3.30GHz",
            4,
            7_936,
        ),
        ("macOS 14.5", "Darwin 23.5.0", "Apple M1", 8, 16_384),
    ];
    let host = if b.renderer.starts_with("Apple") {
        HOSTS[3]
    } else {
        HOSTS[rng.gen_range(0..3)]
    };
    // GLSL version as drivers spell it: GL 4.6 → "4.60".
    let mut gl = b.version.split_whitespace().next().unwrap_or("").split('.');
    let glsl = match (gl.next(), gl.next()) {
        (Some(major), Some(minor)) if !major.is_empty() => format!("{major}.{minor}0"),
        _ => String::new(),
    };
    Machine {
        gl_vendor: b.vendor.clone(),
        gl_renderer: b.renderer.clone(),
        gl_version: b.version.clone(),
        glsl_version: if glsl.is_empty() {
            "3.30".to_owned()
        } else {
            glsl
        },
        context: if software {
            "egl-device surfaceless (software), GL 3.3 core".to_owned()
        } else {
            "egl-device surfaceless, GL 3.3 core".to_owned()
        },
        os: host.0.to_owned(),
        kernel: host.1.to_owned(),
        cpu: host.2.to_owned(),
        cpu_cores: host.3,
        memory_mb: host.4,
        gpu: None,
    }
}

/// A scene measured like the agent does: run until the 95% CI of the mean frame time is within
/// the target (after the minimum time), or the time cap.
fn ok_scene(
    rng: &mut StdRng,
    n: u8,
    fps: f64,
    settings: &Settings,
    timing_source: TimingSource,
) -> SceneResult {
    let fps = fps.clamp(0.02, 1.0e6);
    let mean = 1000.0 / fps;
    // Spread of frame times and their correlation (integrated autocorrelation time, frames).
    let cv: f64 = rng.gen_range(0.02..0.10);
    let tau: f64 = rng.gen_range(1.0..5.0);
    let rel_at = |frames: f64| 1.96 * cv * (tau / frames.max(1.0)).sqrt();
    let needed_s =
        (1.96 * cv / settings.target_rel_error).powi(2) * tau / fps * rng.gen_range(1.0..1.1);
    let measured_s = needed_s.clamp(settings.min_time_s, settings.max_time_s);
    let frames = ((measured_s * fps).round() as u64).max(1);
    let measured_s = round_to(measured_s, 1e-4);
    let rel = rel_at(frames as f64);

    let spread = |rng: &mut StdRng, lo: f64, hi: f64| mean * cv * rng.gen_range(lo..hi);
    let median = mean - spread(rng, 0.0, 0.3);
    let p1 = mean - spread(rng, 1.6, 2.2);
    let min = p1 - spread(rng, 0.2, 0.6);
    let p99 = mean + spread(rng, 2.4, 3.2);
    let max = p99 + spread(rng, 0.5, 3.0);
    let frame_ms = FrameStats {
        mean,
        median,
        p1,
        p99,
        min,
        max,
        stddev: mean * cv,
    };

    // Doubling checkpoints up to the end of the run, once there are frames to estimate from.
    let mut error_vs_time = Vec::new();
    let mut t = 0.25;
    while t <= measured_s + 1e-9 && error_vs_time.len() < 64 {
        let at_frames = (t * fps).round() as u64;
        if at_frames >= 2 {
            let r = rel_at(at_frames as f64);
            error_vs_time.push(ErrorPoint {
                t_s: t,
                frames: at_frames,
                mean_ms: mean * (1.0 + r * rng.gen_range(-0.5..0.5)),
                rel_ci95: r,
            });
        }
        t *= 2.0;
    }

    let mut sha = [0u8; 32];
    rng.fill(&mut sha);
    SceneResult {
        scene: n,
        status: SceneStatus::Ok,
        error: None,
        frames,
        measured_s,
        fps: frames as f64 / measured_s,
        timing_source,
        frame_ms: Some(frame_ms),
        ci95_ms: rel * mean,
        rel_ci95: rel,
        effective_samples: frames as f64 / tau,
        fps_1pct_low: 1000.0 / p99,
        compile_ms: rng.gen_range(5.0..80.0),
        error_vs_time,
        image: Some(ImageInfo {
            sha256: hex::encode(sha),
            nonfinite_pixels: 0,
        }),
        diagnostics: Default::default(),
    }
}

fn failed_scene(
    rng: &mut StdRng,
    n: u8,
    status: SceneStatus,
    error: Option<String>,
    timing_source: TimingSource,
) -> SceneResult {
    let error = error.unwrap_or_else(|| match status {
        SceneStatus::CompileFailed => format!(
            "0:{}(12): error: `v_eye_tangent' undeclared\n0:{}(5): error: type mismatch\n",
            rng.gen_range(20..200),
            rng.gen_range(20..200)
        ),
        _ => "glReadPixels: GL_OUT_OF_MEMORY after 3 frames".to_owned(),
    });
    SceneResult {
        scene: n,
        status,
        error: Some(error),
        frames: 0,
        measured_s: 0.0,
        fps: 0.0,
        timing_source,
        frame_ms: None,
        ci95_ms: 0.0,
        rel_ci95: 0.0,
        effective_samples: 0.0,
        fps_1pct_low: 0.0,
        compile_ms: if status == SceneStatus::CompileFailed {
            rng.gen_range(2.0..40.0)
        } else {
            0.0
        },
        error_vs_time: Vec::new(),
        image: None,
        diagnostics: Default::default(),
    }
}

fn check_report(rng: &mut StdRng) -> CheckReport {
    const CASES: [(&str, u8); 8] = [
        ("grazing_89_9", 4),
        ("grazing_89_9", 3),
        ("light_below_horizon", 1),
        ("light_at_distance_0", 5),
        ("height_all_zero", 4),
        ("height_all_one", 4),
        ("height_spiky", 1),
        ("uv_outside_unit", 2),
    ];
    let cases: Vec<CheckCase> = CASES
        .iter()
        .map(|&(case, scene)| CheckCase {
            case: case.to_owned(),
            scene,
            width: 128,
            height: 128,
            nonfinite_pixels: 0,
            out_of_range_pixels: 0,
            max_offset_texels: rng.gen_range(0.0..12.0),
            max_iterations: if scene == 2 { 1 } else { 30 },
            passed: true,
            detail: None,
        })
        .collect();
    CheckReport {
        passed: cases.iter().all(|c| c.passed),
        cases,
    }
}

fn quality_report(rng: &mut StdRng, profile: &[f64; SCENE_COUNT]) -> QualityReport {
    let mut points = Vec::new();
    let mut push = |scene: u8, technique: &str, layers: Option<u32>, rmse: f64, cost: f64| {
        let gpu_ms = 1000.0 / profile[usize::from(scene) - 1] * cost;
        points.push(QualityPoint {
            scene,
            technique: technique.to_owned(),
            layers,
            rmse,
            psnr_db: -20.0 * rmse.log10(),
            ssim: (1.0 - 2.5 * rmse).clamp(0.0, 1.0),
            gpu_ms,
            gpu_ms_ci95: None,
            on_front: None,
        });
    };
    let noise = rng.gen_range(0.9..1.1);
    push(2, "bump", None, 0.071 * noise, 0.9);
    push(2, "simple", None, 0.042 * noise, 1.0);
    for layers in [8, 15, 30, 60] {
        let l = f64::from(layers);
        push(
            3,
            "steep",
            Some(layers),
            0.18 / l.sqrt() * noise,
            0.5 + l / 60.0,
        );
        push(4, "pom", Some(layers), 0.09 / l * noise, 0.5 + l / 55.0);
    }
    push(1, "shadow_raymarch", Some(30), 0.011 * noise, 1.0);
    push(5, "shadow_soft", None, 0.030 * noise, 1.0);
    QualityReport {
        width: 256,
        height: 256,
        reference: "2048 linear steps + 8 binary refinements".to_owned(),
        points,
    }
}

fn round_to(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::validate;
    use uuid::Uuid;

    #[test]
    fn five_hundred_runs_all_validate() {
        let runs = realistic_runs(500, 42);
        assert_eq!(runs.len(), 500);
        for (i, run) in runs.iter().enumerate() {
            if let Err(e) = validate(run) {
                panic!("run {i} ({}) is invalid: {e}", run.machine.gl_renderer);
            }
        }
        // Spread over every GPU, both suites, with some failures and reports.
        let renderers: std::collections::BTreeSet<_> = runs
            .iter()
            .map(|r| r.machine.gl_renderer.as_str())
            .collect();
        assert_eq!(renderers.len(), GPUS.len());
        let suites: std::collections::BTreeSet<_> =
            runs.iter().map(|r| r.suite_version.as_str()).collect();
        assert_eq!(suites.len(), 2);
        assert!(runs
            .iter()
            .any(|r| r.scenes.iter().any(|s| s.status != SceneStatus::Ok)));
        assert!(runs.iter().any(|r| r.check.is_some()));
        assert!(runs.iter().any(|r| r.quality.is_some()));
        let ids: std::collections::HashSet<Uuid> = runs.iter().map(|r| r.id).collect();
        assert_eq!(ids.len(), 500);
        assert!(runs.windows(2).all(|w| w[0].started_at < w[1].started_at));
    }

    #[test]
    fn runs_are_deterministic_in_their_seed() {
        assert_eq!(realistic_runs(30, 9), realistic_runs(30, 9));
        assert_ne!(realistic_runs(3, 9), realistic_runs(3, 10));
        let a = RunBuilder::new().seed(5).build();
        assert_eq!(a, RunBuilder::new().seed(5).build());
        assert_eq!(a.id.get_version_num(), 4);
    }

    #[test]
    fn scenes_follow_the_thesis_cost_profile() {
        // Scene 1 is 6-100x slower than scenes 2-4 on every GPU of the thesis, scene 5 3-10x.
        for run in realistic_runs(50, 3) {
            let fps: Vec<f64> = run.scenes.iter().map(|s| s.fps).collect();
            if fps.contains(&0.0) {
                continue; // a failed scene
            }
            let light = fps[1].min(fps[2]).min(fps[3]);
            assert!(fps[0] * 5.0 < light, "{fps:?}");
            assert!(fps[4] * 2.0 < light, "{fps:?}");
        }
        let gtx = RunBuilder::new().build();
        let fps: Vec<f64> = gtx.scenes.iter().map(|s| s.fps).collect();
        for (got, want) in fps.iter().zip([25.0, 2800.0, 1900.0, 1800.0, 280.0]) {
            assert!((got / want - 1.0).abs() < 0.08, "{got} vs {want}");
        }
    }

    #[test]
    fn statistics_are_consistent() {
        for run in realistic_runs(100, 11) {
            for s in run.scenes.iter().filter(|s| s.status == SceneStatus::Ok) {
                let f = s.frame_ms.expect("ok scenes have stats");
                assert!(f.min <= f.p1 && f.p1 <= f.median && f.median <= f.p99 && f.p99 <= f.max);
                assert!((s.ci95_ms / f.mean - s.rel_ci95).abs() < 1e-12);
                assert!((s.fps - s.frames as f64 / s.measured_s).abs() < 1e-9);
                assert!((s.fps_1pct_low - 1000.0 / f.p99).abs() < 1e-9);
                // Stopped at the target error after the minimum time, or at the cap.
                let target = run.settings.target_rel_error;
                assert!(
                    s.rel_ci95 <= target * 1.05 || s.measured_s >= run.settings.max_time_s - 1e-3,
                    "rel {} after {} s",
                    s.rel_ci95,
                    s.measured_s
                );
                assert!(s.measured_s >= run.settings.min_time_s - 1e-3);
                // Error falls like 1/sqrt(t): doubling the time divides it by about sqrt(2).
                for w in s.error_vs_time.windows(2) {
                    assert_eq!(w[1].t_s, w[0].t_s * 2.0);
                    let ratio = w[0].rel_ci95 / w[1].rel_ci95;
                    let expected = (w[1].frames as f64 / w[0].frames as f64).sqrt();
                    assert!((ratio - expected).abs() < 1e-9, "{ratio} vs {expected}");
                    assert!((ratio - 2f64.sqrt()).abs() < 0.25, "{ratio}");
                }
            }
        }
    }

    #[test]
    fn builder_options_take_effect() {
        let run = RunBuilder::new()
            .gpu(
                "Mesa",
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                "4.5 (Core Profile) Mesa 23.2.1",
            )
            .suite("abc")
            .seed(1)
            .scene_status(
                3,
                SceneStatus::CompileFailed,
                Some("0:1(10): error: syntax error"),
            )
            .scene_status(5, SceneStatus::Failed, None)
            .fps(2, 123.0)
            .with_check()
            .with_quality()
            .build();
        assert_eq!(validate(&run), Ok(()));
        assert_eq!(run.suite_version, "abc");
        assert_eq!(run.machine.gl_vendor, "Mesa");
        assert_eq!(run.scenes[2].status, SceneStatus::CompileFailed);
        assert_eq!(
            run.scenes[2].error.as_deref(),
            Some("0:1(10): error: syntax error")
        );
        assert!(run.scenes[2].frame_ms.is_none() && run.scenes[2].image.is_none());
        assert_eq!(run.scenes[4].status, SceneStatus::Failed);
        assert!(run.scenes[4]
            .error
            .as_deref()
            .is_some_and(|e| !e.is_empty()));
        assert!(
            (run.scenes[1].fps / 123.0 - 1.0).abs() < 0.01,
            "{}",
            run.scenes[1].fps
        );
        assert_eq!(run.scenes[1].timing_source, TimingSource::CpuFinish);
        assert!(run.check.as_ref().is_some_and(|c| c.passed));
        assert!(run.quality.is_some());

        let partial = RunBuilder::new().scenes(&[2, 4]).build();
        let ids: Vec<u8> = partial.scenes.iter().map(|s| s.scene).collect();
        assert_eq!(ids, [2, 4]);
        let invalid = RunBuilder::new().scenes(&[1, 1]).build();
        assert!(validate(&invalid).is_err());
    }

    #[test]
    fn sample_gpus_are_real_and_distinct() {
        let gpus = sample_gpus();
        assert!(gpus.len() >= 8);
        let slugs: std::collections::BTreeSet<String> = gpus
            .iter()
            .map(|(v, r, ver)| crate::gpu::identify(v, r, ver).slug)
            .collect();
        assert_eq!(slugs.len(), gpus.len());
    }
}
