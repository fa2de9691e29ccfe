//! `glperf-agent quality`: the image error of each parallax technique and layer count, and of
//! both shadow methods, against an accurate reference rendered on the same GPU, together with
//! what each costs per frame.
//!
//! - Parallax: scene 4 (the room, POM, no shadow) is rendered with its technique swapped for
//!   plain bump mapping, simple parallax, and steep and occlusion parallax at each layer count.
//!   The reference is the same scene intersected with [`QualityOptions::reference_layers`]
//!   (2048) POM layers: the layer step is then 1/2048 of the relief, and POM's interpolation
//!   takes the remaining error below what 8-bit output can show. (`agent/tests/reference.rs`
//!   checks that more layers converge on the f64 exact intersection.)
//! - Shadows: scene 1 with its ray march at each step count, and scene 5's height-map soft
//!   shadow, each against its own scene with the ray march at
//!   [`QualityOptions::reference_shadow_steps`] (256) steps (parallax unchanged, so only the
//!   shadow differs). Not more: the march starts one step above the surface and rises one step
//!   per sample, and once two steps are less than one 8-bit height level (n > 510) a filtered
//!   height one level up — llvmpipe filters 8-bit textures in 8-bit fixed point — blocks the ray
//!   at its first sample. Measured on llvmpipe against a 2048-step march: RMSE 0.034 for every
//!   step count from 4 (0.039) through 200 to 400, then 0.017 at 512 and 0.008 at 1024 — acne
//!   that only marches above 510 steps share. Against 256 steps, 128 steps are off by 0.004.
//! - Error: RMSE and PSNR over RGB, and SSIM (Gaussian 11×11, σ 1.5) of the luma
//!   ([`metrics`]), on the frames rendered into a float target (channels in `[0, 1]`, as the
//!   shaders clamp): an 8-bit target would round away every error below half a level (RMSE
//!   ≈ 0.002), where POM already is at a few layers, and the sweep could not rank those points.
//! - Cost: measured exactly as the benchmark measures its scenes ([`crate::measure`]): every
//!   point's RGBA8 renderer is warmed up, then all points are timed in interleaved rounds
//!   (so that a noisy moment of the shared machine spreads over all of them instead of
//!   favouring whichever ran while it was quiet), with the clock verified against the wall
//!   clock and a 95% interval that covers drift. [`QualityOptions::time_budget_s`] is split
//!   evenly between the points.
//!   Each point gets at least [`estimate::MIN_ROUNDS_FOR_DRIFT`] rounds, what the drift tests
//!   of its interval (trend, step, long memory) need to be able to fire.
//! - The Pareto front is computed **per scene** on those intervals ([`front_per_scene`],
//!   [`glperf_shared::quality`]), as the pages draw it: a point leaves it only when another
//!   point of its own scene has a lower image error and is faster beyond both intervals (the
//!   upper end of its 95 % cost interval below the lower end of the other's). Points of
//!   different scenes are errors against different references and costs of different rooms;
//!   one front over all of them let scene 4's cheap POM points push scene 1's shadow points
//!   and scene 5's only point off it.

pub mod metrics;

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use glperf_shared::{QualityPoint, QualityReport};

use crate::gl::context::GlContext;
use crate::measure::{
    self, estimate, MeasureOptions, NoProgress, Normalized, ProgressSink, SceneJob,
};
use crate::scene::{self, Overrides, Parallax, SceneRenderer, Shadow, TargetFormat};
use metrics::Rgb;

/// Layer counts of the sweep: the 4, 8, 16, 30, 64, 128, and 15 for the thesis's claim
/// that POM at 15 layers looks better than steep at 30.
pub const LAYERS: [u32; 7] = [4, 8, 15, 16, 30, 64, 128];

/// The scene whose parallax technique is swapped (POM, no shadow, no extra objects).
pub const PARALLAX_SCENE: u8 = 4;

/// What [`run_quality`] renders.
#[derive(Debug, Clone, PartialEq)]
pub struct QualityOptions {
    pub width: u32,
    pub height: u32,
    pub layers: Vec<u32>,
    /// Layers of the POM reference.
    pub reference_layers: u32,
    /// Steps of the ray-marched shadow reference.
    pub reference_shadow_steps: u32,
    /// Frame indices (camera and lights) the error is averaged over.
    pub frames: Vec<u64>,
    /// Seconds of timed frames for all points together (split evenly between them); 0 skips
    /// the timing (costs are then 0 with no interval).
    pub time_budget_s: f64,
    /// Include the shadow points (scenes 1 and 5).
    pub shadows: bool,
}

impl Default for QualityOptions {
    fn default() -> Self {
        Self {
            width: 128,
            height: 128,
            layers: LAYERS.to_vec(),
            reference_layers: 2048,
            reference_shadow_steps: 256,
            frames: vec![0],
            time_budget_s: 25.0,
            shadows: true,
        }
    }
}

/// One configuration's frames.
struct Rendered {
    images: Vec<Rgb>,
}

fn render(
    ctx: &GlContext,
    scene_id: u8,
    ov: &Overrides,
    opts: &QualityOptions,
) -> anyhow::Result<Rendered> {
    let desc = scene::scene(scene_id).with_context(|| format!("no scene {scene_id}"))?;
    let (w, h) = (opts.width, opts.height);
    let mut r = SceneRenderer::new(ctx, desc, w, h, TargetFormat::Rgba32f, ov)
        .with_context(|| format!("scene {scene_id}"))?;
    let mut images = Vec::with_capacity(opts.frames.len());
    for &f in &opts.frames {
        r.draw(f);
        r.finish();
        images.push(Rgb::from_rgba32f(w, h, &r.read_rgba32f())?);
    }
    Ok(Rendered { images })
}

/// Times every point's configuration in interleaved rounds, as the benchmark times scenes:
/// (mean ms, 95% half-width ms) per job.
fn measure_costs(
    ctx: &GlContext,
    jobs: &[SceneJob],
    opts: &QualityOptions,
    progress: &dyn ProgressSink,
) -> anyhow::Result<Vec<(f64, f64)>> {
    if jobs.is_empty() || opts.time_budget_s <= 0.0 {
        return Ok(vec![(0.0, 0.0); jobs.len()]);
    }
    let m = cost_options(opts.time_budget_s / jobs.len() as f64);
    let results = measure::measure_scenes(ctx, jobs, opts.width, opts.height, &m, progress);
    results
        .iter()
        .map(|r| {
            let res = &r.result;
            match res.frame_ms {
                Some(f) => Ok((f.mean, res.ci95_ms)),
                // Too few frames for an interval in this point's share of the budget (a very
                // slow point or a very busy machine): the wall time per frame, with the
                // interval as wide as the value itself, so that the front cannot rank it.
                None if res.frames > 0 && res.measured_s > 0.0 => {
                    let ms = res.measured_s * 1e3 / res.frames as f64;
                    Ok((ms, ms))
                }
                None => anyhow::bail!(
                    "timing scene {} for the quality sweep failed: {}",
                    res.scene,
                    res.error.as_deref().unwrap_or("no frames")
                ),
            }
        })
        .collect()
}

/// How one point's cost is measured with `per_point` seconds: every point runs to its share
/// of the budget (equal time, comparable intervals) in at least
/// [`estimate::MIN_ROUNDS_FOR_DRIFT`] rounds.
pub fn cost_options(per_point: f64) -> Normalized {
    MeasureOptions {
        target_rel_error: 1e-9,
        min_time_s: per_point,
        max_time_s: per_point,
        min_rounds: estimate::MIN_ROUNDS_FOR_DRIFT,
        planned_rounds: estimate::MIN_ROUNDS_FOR_DRIFT,
        warmup_min_s: 0.1,
        warmup_min_frames: 3,
        warmup_max_s: 0.3,
    }
    .normalized()
}

/// For each point, whether it is on the interval front of its own scene (see the module
/// documentation); the order of `points` is kept.
pub fn front_per_scene(points: &[QualityPoint]) -> Vec<bool> {
    let mut on = vec![false; points.len()];
    let mut scenes: Vec<u8> = points.iter().map(|p| p.scene).collect();
    scenes.sort_unstable();
    scenes.dedup();
    for scene in scenes {
        let idx: Vec<usize> = (0..points.len())
            .filter(|&i| points[i].scene == scene)
            .collect();
        let group: Vec<QualityPoint> = idx.iter().map(|&i| points[i].clone()).collect();
        for (i, f) in idx
            .into_iter()
            .zip(glperf_shared::quality::interval_front(&group))
        {
            on[i] = f;
        }
    }
    on
}

/// RMSE, PSNR and SSIM of `test` against `reference`, averaged over the frames (PSNR from the
/// mean squared error of all frames together).
fn compare(test: &Rendered, reference: &Rendered) -> anyhow::Result<(f64, f64, f64)> {
    let n = reference.images.len().max(1) as f64;
    let (mut mse, mut ssim) = (0.0, 0.0);
    for (t, r) in test.images.iter().zip(&reference.images) {
        mse += metrics::rmse(t, r)?.powi(2);
        ssim += metrics::ssim(t, r)?;
    }
    let rmse = (mse / n).sqrt();
    Ok((rmse, metrics::psnr_db(rmse), ssim / n))
}

fn point(
    scene: u8,
    technique: &str,
    layers: Option<u32>,
    test: &Rendered,
    reference: &Rendered,
) -> anyhow::Result<QualityPoint> {
    let (rmse, psnr_db, ssim) = compare(test, reference)?;
    Ok(QualityPoint {
        scene,
        technique: technique.to_owned(),
        layers,
        rmse,
        psnr_db,
        ssim,
        gpu_ms: 0.0,
        gpu_ms_ci95: None,
        on_front: None,
    })
}

/// The sweep of [`QualityOptions`].
pub fn run_quality(ctx: &GlContext, opts: &QualityOptions) -> anyhow::Result<QualityReport> {
    run_quality_with(ctx, opts, &NoProgress)
}

/// [`run_quality`] reporting the cost measurement's rounds to `progress`.
pub fn run_quality_with(
    ctx: &GlContext,
    opts: &QualityOptions,
    progress: &dyn ProgressSink,
) -> anyhow::Result<QualityReport> {
    anyhow::ensure!(!opts.frames.is_empty(), "no frames to compare");
    let mut points = Vec::new();
    // The configuration each point's cost is measured with, in the order of `points`.
    let mut jobs: Vec<SceneJob> = Vec::new();
    let sc = PARALLAX_SCENE;
    let with = |parallax: Parallax, layers: Option<u32>| Overrides {
        parallax: Some(parallax),
        layers,
        ..Overrides::default()
    };
    let job = |scene_id: u8, overrides: Overrides| -> anyhow::Result<SceneJob> {
        Ok(SceneJob {
            desc: scene::scene(scene_id).with_context(|| format!("no scene {scene_id}"))?,
            overrides,
            image: false,
        })
    };
    let reference = render(
        ctx,
        sc,
        &with(Parallax::Occlusion, Some(opts.reference_layers)),
        opts,
    )?;
    let mut configs: Vec<(u8, &str, Option<u32>, Overrides)> = vec![
        (sc, "bump", None, with(Parallax::None, None)),
        (sc, "simple", None, with(Parallax::Simple, None)),
    ];
    for (name, technique) in [("steep", Parallax::Steep), ("pom", Parallax::Occlusion)] {
        for &n in &opts.layers {
            configs.push((sc, name, Some(n), with(technique, Some(n))));
        }
    }
    for (scene_id, name, layers, ov) in configs {
        let r = render(ctx, scene_id, &ov, opts)?;
        points.push(point(scene_id, name, layers, &r, &reference)?);
        jobs.push(job(scene_id, ov)?);
    }
    if opts.shadows {
        let march = |steps: u32| Overrides {
            shadow: Some(Shadow::RayMarch),
            shadow_steps: Some(steps),
            ..Overrides::default()
        };
        let reference_1 = render(ctx, 1, &march(opts.reference_shadow_steps), opts)?;
        for &n in &opts.layers {
            let r = render(ctx, 1, &march(n), opts)?;
            points.push(point(1, "shadow_raymarch", Some(n), &r, &reference_1)?);
            jobs.push(job(1, march(n))?);
        }
        let reference_5 = render(ctx, 5, &march(opts.reference_shadow_steps), opts)?;
        let soft = render(ctx, 5, &Overrides::default(), opts)?;
        points.push(point(5, "shadow_soft", None, &soft, &reference_5)?);
        jobs.push(job(5, Overrides::default())?);
    }
    let costs = measure_costs(ctx, &jobs, opts, progress)?;
    for (p, (ms, ci)) in points.iter_mut().zip(costs) {
        p.gpu_ms = ms;
        p.gpu_ms_ci95 = (opts.time_budget_s > 0.0).then_some(ci);
    }
    let front = front_per_scene(&points);
    for (p, on) in points.iter_mut().zip(front) {
        p.on_front = Some(on);
    }
    Ok(QualityReport {
        width: opts.width,
        height: opts.height,
        reference: format!(
            "same GPU: POM with {} layers (scene {sc}); ray-marched shadow with {} steps \
             (scenes 1 and 5); frames {:?}",
            opts.reference_layers, opts.reference_shadow_steps, opts.frames
        ),
        points,
    })
}

/// How much the guards change what a scene looks like at its own camera: RMSE and the share of
/// pixels that differ at all between the guarded and the unguarded (thesis) program, on the
/// displayed 8-bit frame `frame` at `width`×`height`. The guards should only act on the extreme
/// cases, so at the scenes' own cameras this should be (nearly) zero.
pub fn guard_effect(
    ctx: &GlContext,
    scene_id: u8,
    width: u32,
    height: u32,
    frame: u64,
) -> anyhow::Result<(f64, f64)> {
    let desc = scene::scene(scene_id).with_context(|| format!("no scene {scene_id}"))?;
    let mut frames = Vec::with_capacity(2);
    for safe_math in [true, false] {
        let ov = Overrides {
            safe_math,
            ..Overrides::default()
        };
        let mut r = SceneRenderer::new(ctx, desc, width, height, TargetFormat::Rgba8, &ov)?;
        r.draw(frame);
        r.finish();
        frames.push(r.read_rgba8());
    }
    let a = Rgb::from_rgba8(width, height, &frames[0])?;
    let b = Rgb::from_rgba8(width, height, &frames[1])?;
    let differing = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .filter(|(p, q)| p != q)
        .count();
    Ok((
        metrics::rmse(&a, &b)?,
        differing as f64 / a.pixels.len().max(1) as f64,
    ))
}

/// The thesis's claim, "POM at 15 layers looks better than steep parallax at 30", as the
/// numbers decide it: `Some(true)` when POM@15 has both the lower RMSE and the higher SSIM,
/// `Some(false)` when it has neither, `None` when the metrics disagree or a point is missing.
pub fn thesis_claim(report: &QualityReport) -> Option<bool> {
    let find = |t: &str, n: u32| {
        report
            .points
            .iter()
            .find(|p| p.technique == t && p.layers == Some(n))
    };
    let (pom, steep) = (find("pom", 15)?, find("steep", 30)?);
    let rmse = pom.rmse < steep.rmse;
    let ssim = pom.ssim > steep.ssim;
    (rmse == ssim).then_some(rmse)
}

/// The report as a text table.
pub fn table(report: &QualityReport) -> String {
    let mut s = format!(
        "{}x{}, reference: {}\n{:>2} {:<16} {:>6} {:>9} {:>8} {:>7} {:>9} {:>8} {:>6}\n",
        report.width,
        report.height,
        report.reference,
        "sc",
        "technique",
        "layers",
        "rmse",
        "psnr dB",
        "ssim",
        "ms/frame",
        "± ms",
        "front"
    );
    for p in &report.points {
        s.push_str(&format!(
            "{:>2} {:<16} {:>6} {:>9.5} {:>8.2} {:>7.4} {:>9.3} {:>8} {:>6}\n",
            p.scene,
            p.technique,
            p.layers.map_or("-".to_owned(), |n| n.to_string()),
            p.rmse,
            p.psnr_db,
            p.ssim,
            p.gpu_ms,
            p.gpu_ms_ci95.map_or("-".to_owned(), |c| format!("{c:.3}")),
            match p.on_front {
                Some(true) => "*",
                _ => "",
            }
        ));
    }
    s.push_str(
        "front (*): no other point of the same scene has a lower RMSE and a cost interval \
         wholly below this one's\n",
    );
    s.push_str(match thesis_claim(report) {
        Some(true) => "thesis claim (POM@15 better than steep@30): confirmed\n",
        Some(false) => "thesis claim (POM@15 better than steep@30): refuted\n",
        None => "thesis claim (POM@15 better than steep@30): undecided (RMSE and SSIM disagree)\n",
    });
    s
}

/// Flags of `glperf-agent quality`.
#[derive(clap::Args, Debug, Clone)]
pub struct QualityArgs {
    /// Render size, width x height.
    #[arg(long, value_name = "WxH", default_value = "128x128",
          value_parser = crate::stability::parse_size)]
    pub size: (u32, u32),
    /// Layer (and shadow step) counts, comma-separated.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        default_value = "4,8,15,16,30,64,128"
    )]
    pub layers: Vec<u32>,
    /// Layers of the POM reference.
    #[arg(long, value_name = "N", default_value_t = 2048)]
    pub reference_layers: u32,
    /// Steps of the ray-marched shadow reference (see the module doc for why not more).
    #[arg(long, value_name = "N", default_value_t = 256)]
    pub reference_shadow_steps: u32,
    /// Frame indices to compare, comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "0")]
    pub frames: Vec<u64>,
    /// Leave out the shadow points.
    #[arg(long)]
    pub no_shadows: bool,
    /// Seconds of timed frames for all points together (split evenly, measured in interleaved
    /// rounds); more gives narrower cost intervals.
    #[arg(long, value_name = "S", default_value_t = 25.0)]
    pub time_budget: f64,
    /// Write the report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// EGL device to use (default: the first hardware device, else the software one).
    #[arg(long, value_name = "N")]
    pub device: Option<usize>,
}

/// Runs `glperf-agent quality`: prints the table and writes `--output`.
pub fn run_quality_command(args: &QualityArgs) -> anyhow::Result<ExitCode> {
    let ctx = GlContext::headless(args.device).context("creating the OpenGL context")?;
    let info = ctx.info();
    let opts = QualityOptions {
        width: args.size.0,
        height: args.size.1,
        layers: args.layers.clone(),
        reference_layers: args.reference_layers,
        reference_shadow_steps: args.reference_shadow_steps,
        frames: args.frames.clone(),
        shadows: !args.no_shadows,
        time_budget_s: args.time_budget,
    };
    anyhow::ensure!(
        opts.time_budget_s.is_finite() && (0.0..=3600.0).contains(&opts.time_budget_s),
        "--time-budget must be 0 to 3600 seconds, got {}",
        opts.time_budget_s
    );
    println!("{} / {}", info.renderer, info.version);
    let start = Instant::now();
    eprintln!(
        "rendering {} configurations and their references, then timing them for {:.0} s ...",
        opts.layers.len() * if opts.shadows { 3 } else { 2 } + 2 + usize::from(opts.shadows),
        opts.time_budget_s
    );
    let progress = crate::report::RunProgressBar::start(false);
    let report = run_quality_with(&ctx, &opts, &progress);
    progress.finish();
    let report = report?;
    let mut out = std::io::stdout().lock();
    write!(out, "{}", table(&report))?;
    writeln!(
        out,
        "quality sweep took {:.1} s",
        start.elapsed().as_secs_f64()
    )?;
    if let Some(path) = &args.output {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(technique: &str, layers: u32, rmse: f64, ssim: f64) -> QualityPoint {
        QualityPoint {
            scene: 4,
            technique: technique.to_owned(),
            layers: Some(layers),
            rmse,
            psnr_db: metrics::psnr_db(rmse),
            ssim,
            gpu_ms: 1.0,
            gpu_ms_ci95: None,
            on_front: None,
        }
    }

    fn costed(scene: u8, technique: &str, rmse: f64, ms: f64, ci: f64) -> QualityPoint {
        QualityPoint {
            scene,
            gpu_ms: ms,
            gpu_ms_ci95: Some(ci),
            ..p(technique, 8, rmse, 0.9)
        }
    }

    #[test]
    fn the_front_is_computed_per_scene() {
        let points = vec![
            // Scene 4: a cheap accurate POM point that dominates the shadow points of other
            // scenes if they are mixed in.
            costed(4, "pom", 0.001, 1.0, 0.05),
            costed(4, "steep", 0.01, 2.0, 0.05),
            // Scene 1: two shadow points, the second worse and slower beyond both intervals.
            costed(1, "shadow_raymarch", 0.02, 5.0, 0.1),
            costed(1, "shadow_raymarch", 0.03, 6.0, 0.1),
            // Scene 5: its only point.
            costed(5, "shadow_soft", 0.05, 8.0, 0.1),
        ];
        assert_eq!(
            front_per_scene(&points),
            vec![true, false, true, false, true]
        );
        // One front over all of them (the old way) would drop scene 1's best and scene 5's
        // only point.
        let mixed = glperf_shared::quality::interval_front(&points);
        assert_eq!(mixed, vec![true, false, false, false, false]);
        // Overlapping intervals cannot be told apart: both stay.
        let close = vec![
            costed(4, "pom", 0.001, 1.0, 0.3),
            costed(4, "steep", 0.01, 1.5, 0.3),
        ];
        assert_eq!(front_per_scene(&close), vec![true, true]);
    }

    #[test]
    fn every_cost_gets_the_rounds_the_drift_tests_need() {
        for budget in [0.05, 1.0, 25.0 / 24.0, 10.0] {
            let o = cost_options(budget);
            assert!(o.min_rounds >= estimate::MIN_ROUNDS_FOR_DRIFT);
            // The stretch fits the rounds into the point's time: it is not stopped by its cap
            // before its rounds are done.
            let rounds = (o.max_time_s / o.stretch_s() + 1e-9).floor() as usize;
            assert!(
                rounds >= estimate::MIN_ROUNDS_FOR_DRIFT,
                "{budget} s: {rounds} rounds"
            );
        }
    }

    #[test]
    fn thesis_claim_needs_both_metrics() {
        let mut r = QualityReport {
            width: 1,
            height: 1,
            reference: String::new(),
            points: vec![p("pom", 15, 0.01, 0.99), p("steep", 30, 0.02, 0.98)],
        };
        assert_eq!(thesis_claim(&r), Some(true));
        r.points[0].rmse = 0.03;
        assert_eq!(thesis_claim(&r), None);
        r.points[0].ssim = 0.9;
        assert_eq!(thesis_claim(&r), Some(false));
        r.points.pop();
        assert_eq!(thesis_claim(&r), None);
        assert!(table(&r).contains("undecided"));
    }
}
