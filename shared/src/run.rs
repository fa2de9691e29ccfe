//! Serde types of a run. Field names are fixed (docs/design.md, "Fixed interfaces"): outside tools
//! read them, so renaming one is a protocol change (the saved samples in `tests/samples/` fail).
//!
//! Unknown fields are ignored on input so that a newer agent can add fields without breaking an
//! older server; the server stores the canonical re-serialisation of what it understood.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

/// Version of this document's layout. Bumped on any incompatible change.
pub const SCHEMA_VERSION: u32 = 1;

/// One run of the suite on one machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Run {
    pub schema_version: u32,
    /// Made by the agent; makes a retried submission idempotent.
    pub id: Uuid,
    pub agent_version: String,
    /// Hash of the shader sources and scene parameters: only runs of one suite compare.
    pub suite_version: String,
    pub started_at: DateTime<Utc>,
    pub machine: Machine,
    pub settings: Settings,
    pub scenes: Vec<SceneResult>,
    /// Result of `glperf-agent check` (numerical stability on extreme cases), when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check: Option<CheckReport>,
    /// Result of `glperf-agent quality` (image error against cost), when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<QualityReport>,
}

/// What the agent learnt about the machine and its GL implementation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Machine {
    pub gl_vendor: String,
    pub gl_renderer: String,
    pub gl_version: String,
    pub glsl_version: String,
    /// How the context was made, e.g. `egl-device surfaceless, GL 3.3 core`.
    pub context: String,
    pub os: String,
    pub kernel: String,
    pub cpu: String,
    pub cpu_cores: u32,
    pub memory_mb: u64,
    /// What the GPU is, beside how fast it is: PCI ids, memory, clock and the highest GL
    /// version its driver offers. Absent from runs of older agents, and where the agent could
    /// learn nothing (a software renderer has no PCI device).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gpu: Option<GpuFacts>,
}

/// Facts about the GPU the run was measured on, each read from one source (the DRM node's
/// sysfs files, a GL extension, NVML, the contexts the driver creates) and absent (left out of
/// the JSON) where that source had no answer. Never guessed.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct GpuFacts {
    /// PCI vendor id, e.g. 4318 (0x10de, NVIDIA).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pci_vendor_id: Option<u32>,
    /// PCI device id, e.g. 1728 (0x06c0, GeForce GTX 480).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pci_device_id: Option<u32>,
    /// PCI revision id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pci_revision: Option<u32>,
    /// Dedicated video memory, MiB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vram_mb: Option<u32>,
    /// Highest core (graphics) clock the GPU runs at, MHz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_core_clock_mhz: Option<u32>,
    /// Highest core-profile OpenGL version the driver creates a context for, e.g. `4.6`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_gl_version: Option<String>,
    /// `GL_SHADING_LANGUAGE_VERSION` of that context, as `major.minor`, e.g. `4.60`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_glsl_version: Option<String>,
}

impl GpuFacts {
    /// True when no field is known (the agent then leaves `machine.gpu` out).
    pub fn is_empty(&self) -> bool {
        *self == GpuFacts::default()
    }
}

/// The settings the run was measured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Settings {
    pub width: u32,
    pub height: u32,
    pub target_rel_error: f64,
    pub min_time_s: f64,
    pub max_time_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum SceneStatus {
    /// Measured.
    Ok,
    /// The scene's shader program did not compile or link; `error` holds the driver's log.
    CompileFailed,
    /// Anything else went wrong (GL error, non-finite image, ...); `error` says what.
    Failed,
}

impl SceneStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            SceneStatus::Ok => "ok",
            SceneStatus::CompileFailed => "compile_failed",
            SceneStatus::Failed => "failed",
        }
    }
}

/// Which clock per-frame times came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum TimingSource {
    /// The wall-clock result of a GPU-bound scene whose `GL_TIME_ELAPSED` queries (read back a
    /// few frames after they were issued) agreed with the wall clock within the run's own
    /// interval: the headline is still frames over wall time.
    GpuTimer,
    /// The wall clock alone: frames finished one by one with `glFinish` where the timer was
    /// dropped or is unreliable (e.g. llvmpipe), or pipelined frames whose timer did not
    /// confirm them.
    CpuFinish,
}

impl TimingSource {
    pub fn as_str(self) -> &'static str {
        match self {
            TimingSource::GpuTimer => "gpu_timer",
            TimingSource::CpuFinish => "cpu_finish",
        }
    }
}

/// Frame-time distribution of a scene, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FrameStats {
    pub mean: f64,
    pub median: f64,
    pub p1: f64,
    pub p99: f64,
    pub min: f64,
    pub max: f64,
    pub stddev: f64,
}

/// The error estimate at one checkpoint of a scene's run (0.25 s, 0.5 s, 1 s, ...).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ErrorPoint {
    pub t_s: f64,
    pub frames: u64,
    pub mean_ms: f64,
    pub rel_ci95: f64,
}

/// The scene's frame at the agent's fixed frame index (`IMAGE_FRAME`, not the last frame
/// drawn), so every run of the suite on any machine hashes the same frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ImageInfo {
    /// SHA-256 (lowercase hex) of the frame's RGBA8 pixels, rows top to bottom, as a PNG of it
    /// decodes to (see [`crate::image`]); the PNG itself is `PUT /api/v1/images/{sha256}`.
    pub sha256: String,
    pub nonfinite_pixels: u64,
}

/// One scene's result. For a scene whose status is not `ok`, the numbers are 0 and
/// `frame_ms` and `image` are null.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SceneResult {
    pub scene: u8,
    pub status: SceneStatus,
    pub error: Option<String>,
    pub frames: u64,
    pub measured_s: f64,
    /// Frames divided by measured wall time (never an average of per-frame FPS).
    pub fps: f64,
    pub timing_source: TimingSource,
    pub frame_ms: Option<FrameStats>,
    /// Half-width of the 95% confidence interval of the mean frame time, ms: from the spread
    /// of the interleaved rounds and the batch means within them, widened for drift.
    pub ci95_ms: f64,
    /// `ci95_ms / frame_ms.mean`.
    pub rel_ci95: f64,
    /// Number of effectively independent samples behind the CI (frames / integrated
    /// autocorrelation time).
    pub effective_samples: f64,
    /// 1% low: frames per second at the 99th percentile of frame time (1000 / p99).
    pub fps_1pct_low: f64,
    /// Compile and link time of the scene's program(s), ms: a cold compile, because the agent
    /// turns the driver's on-disk shader cache off (`MESA_SHADER_CACHE_DISABLE=true`,
    /// `__GL_SHADER_DISK_CACHE=0`) unless the user set those variables.
    pub compile_ms: f64,
    pub error_vs_time: Vec<ErrorPoint>,
    pub image: Option<ImageInfo>,
    /// How the measurement went: rounds, drift, clocks, bound, machine load. Empty (and absent
    /// from the JSON) in runs of agents that did not record it.
    #[serde(flatten)]
    pub diagnostics: SceneDiagnostics,
}

/// The fields of a scene result that describe the measurement itself rather than the frames.
/// Flattened into the scene object: the JSON names are `bound`, `rounds`, `drift_rel`,
/// `stationary`, `clocks`, `load`, `reruns`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SceneDiagnostics {
    /// What limited the frame rate, where it could be told: `gpu` when the GPU (or a software
    /// rasteriser) took the frame time, `cpu` when submitting the frame did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound: Option<Bound>,
    /// Interleaved rounds this scene was measured in (each a stretch of frames between the
    /// other scenes' stretches); the CI rests on the spread between them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rounds: Option<u32>,
    /// Linear trend of the round means across the run, as a fraction of the mean
    /// (+0.10: frames got 10% slower from the first round to the last).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift_rel: Option<f64>,
    /// False when the round means show a trend or a step beyond their noise; the CI was then
    /// widened to cover it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stationary: Option<bool>,
    /// Both clocks' totals over the timed part, so a reader can check the headline clock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clocks: Option<ClockTotals>,
    /// What else used the machine while this scene was measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load: Option<LoadInfo>,
    /// The spread between reruns on this machine that `ci95_ms` includes beyond the run's own
    /// interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reruns: Option<RerunSpread>,
}

/// The part of a scene's interval that only reruns show: how far the means of earlier runs of
/// the same scene (same renderer, driver, size and suite) on this machine scattered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RerunSpread {
    /// Earlier runs the estimate rests on (0: the agent's prior alone).
    pub previous_runs: u32,
    /// Relative standard deviation between runs' means as used: the agent's prior (2 %) with
    /// fewer than two earlier runs, else the upper confidence bound of their spread, never
    /// below the prior.
    pub between_sd_rel: f64,
    /// This run's own relative 95 % half-width, before the between-run part was added.
    pub within_rel_ci95: f64,
}

impl SceneDiagnostics {
    /// True when the machine was busy while the scene was measured.
    pub fn busy(&self) -> bool {
        self.load.as_ref().is_some_and(|l| l.busy)
    }
}

/// What limited a scene's frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    Gpu,
    Cpu,
}

impl Bound {
    pub fn as_str(self) -> &'static str {
        match self {
            Bound::Gpu => "gpu",
            Bound::Cpu => "cpu",
        }
    }
}

/// Totals of the clocks over a scene's timed frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ClockTotals {
    /// Wall time of the timed stretches, seconds.
    pub wall_s: f64,
    /// Σ GPU timer results over the frames timed with the GPU timer, seconds; null when the
    /// timer was not used.
    pub gpu_s: Option<f64>,
    /// CPU time spent issuing the frames' GL commands, seconds.
    pub submit_s: f64,
    /// Why the headline clock is what it is, when the GPU timer was available but not used
    /// (e.g. it disagreed with the wall clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The machine's own noise over a scene's timed stretches (Linux `/proc`; null where unreadable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LoadInfo {
    /// Fraction of all CPUs' time stolen by the hypervisor.
    pub steal_frac: Option<f64>,
    /// Fraction of all CPUs' time used by other processes than the agent.
    pub other_busy_frac: Option<f64>,
    /// Highest 1-minute load average seen.
    pub loadavg_1m: Option<f64>,
    /// Lowest and highest CPU clock seen, MHz.
    pub cpu_mhz_min: Option<f64>,
    pub cpu_mhz_max: Option<f64>,
    /// True when other processes or the hypervisor took enough of the machine to move the
    /// result (see the agent's thresholds); the table and the run page warn.
    pub busy: bool,
}

/// Result of the numerical-stability check (`glperf-agent check`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CheckReport {
    /// True when every case of every scene was finite and bounded.
    pub passed: bool,
    pub cases: Vec<CheckCase>,
}

/// One extreme case rendered with one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CheckCase {
    /// Case name, e.g. `grazing_89_9`, `light_below_horizon`, `height_checker`.
    pub case: String,
    pub scene: u8,
    pub width: u32,
    pub height: u32,
    pub nonfinite_pixels: u64,
    pub out_of_range_pixels: u64,
    /// Largest parallax texture-coordinate offset seen, in texels of the height map.
    pub max_offset_texels: f64,
    /// Largest number of iterations any loop of the shader ran for one fragment.
    pub max_iterations: u32,
    pub passed: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// Result of the image-quality sweep (`glperf-agent quality`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct QualityReport {
    pub width: u32,
    pub height: u32,
    /// How the reference images were made, e.g. `2048 linear steps + 8 binary refinements`.
    pub reference: String,
    pub points: Vec<QualityPoint>,
}

/// One technique at one layer count: its image error against the reference and its cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct QualityPoint {
    pub scene: u8,
    /// `bump`, `simple`, `steep`, `pom`, `shadow_raymarch` or `shadow_soft`.
    pub technique: String,
    /// Layer (or shadow step) count; null for techniques without layers.
    pub layers: Option<u32>,
    pub rmse: f64,
    pub psnr_db: f64,
    pub ssim: f64,
    /// Frame time, ms, measured as the benchmark measures a scene: the wall clock's mean frame
    /// time (interleaved rounds, drift-aware error); the GPU timer is only a cross-check, as in
    /// [`TimingSource`]. The name is the wire's.
    pub gpu_ms: f64,
    /// Half-width of the 95% interval of `gpu_ms`, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gpu_ms_ci95: Option<f64>,
    /// On the Pareto front computed on the intervals: no other point has a lower image error
    /// and is faster beyond both intervals ([`crate::quality::interval_front`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on_front: Option<bool>,
}

impl Run {
    /// True when some scene was measured while the machine was busy.
    pub fn busy(&self) -> bool {
        self.scenes.iter().any(|s| s.diagnostics.busy())
    }

    /// Canonical JSON of the run (what the server stores and hashes for idempotency).
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(self).expect("a Run always serialises")
    }

    /// SHA-256 (hex) of [`Run::canonical_json`]: equal for equal runs, whatever the key order
    /// or whitespace of the body that was sent.
    pub fn body_sha256(&self) -> String {
        use sha2::{Digest, Sha256};
        hex::encode(Sha256::digest(self.canonical_json().as_bytes()))
    }
}
