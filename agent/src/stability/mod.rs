//! `glperf-agent check`: every scene rendered at the extreme cases of [`cases`] into a float
//! (RGBA32F) target with the debug outputs on, and each result judged by [`eval`]: no NaN/Inf in
//! any channel, colour in `[0, COLOR_MAX]`, every parallax offset within the bound the guarded
//! formulas promise for that fragment's eye vector, every loop within its hard cap, and — where
//! every light is at or below the horizon — no light reaching a self-shadowing scene's surface.
//!
//! The same matrix with `--unguarded` (the thesis's formulas, `SAFE_MATH 0`) shows which guard
//! each failing case needs. On llvmpipe (Mesa 22.3.6, 64×64):
//!
//! | guard | cases that fail without it |
//! |---|---|
//! | `E.z ≥ EZ_MIN` | `view_89_9`, `view_89_9_deep` in scenes 1, 3, 4, 5: offsets up to 9.6× (32× with the flat-0 map and ×10 scale) the bound, 4,000 and 135,000 texels |
//! | `L.z ≤ 0 → shadow` | `light_at_horizon`, `light_below_horizon` in scenes 1 and 5: the wall lit through itself |
//! | soft shadow `≥ 0` | `view_89`, `view_89_9`, `light_at_horizon`, `light_below_horizon` in scene 5: negative colour |
//!
//! No case needed the others on this driver: the thesis's loops end by themselves (`height`
//! moves by `step` each iteration, and a NaN comparison is false), no fragment lands exactly on
//! a light or the eye (an interpolated vector is exactly zero only at a vertex), the
//! attenuation's constant term is 1, and a search that ended normally has `h_cur ≥ 0 > h_prev`,
//! so the POM weight's denominator is positive and `w` already lies in `[0, 1]`. Those guards stay for drivers that differ; the check reports them
//! when they do. Simple parallax (scene 2) divides by nothing and never fails.

pub mod cases;
pub mod eval;

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use glperf_shared::{CheckCase, CheckReport};

use crate::gl::context::GlContext;
use crate::scene::{self, SceneRenderer, TargetFormat};
pub use cases::Case;
pub use eval::{Limits, Stats, COLOR_MAX};

/// Frame index every case renders (lights and camera of frame 0 unless a case fixes them).
pub const FRAME: u64 = 0;

/// What [`run_check`] renders.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckOptions {
    pub width: u32,
    pub height: u32,
    pub scenes: Vec<u8>,
    /// `false` renders the thesis's unguarded formulas (`SAFE_MATH 0`).
    pub safe_math: bool,
    /// Include the 4096×4096 target.
    pub large: bool,
    /// Testing aid: render targets needing more bytes than this fail as if the driver ran out
    /// of memory ([`crate::scene::Overrides::target_memory_cap`]), so their cases are skipped.
    pub target_memory_cap: Option<u64>,
}

impl Default for CheckOptions {
    /// The full check: 64×64 plus the 1×1 and 4096×4096 targets, every scene, guarded.
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            scenes: glperf_shared::scenes::ids().collect(),
            safe_math: true,
            large: true,
            target_memory_cap: None,
        }
    }
}

impl CheckOptions {
    /// Small enough to be part of every main run (a few seconds on llvmpipe): 32×32, no 4096².
    pub fn quick() -> Self {
        Self {
            width: 32,
            height: 32,
            large: false,
            ..Self::default()
        }
    }
}

/// One rendered case with its timing and limits, before it becomes a wire [`CheckCase`].
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub case: CheckCase,
    pub limits: Limits,
    pub stats: Stats,
    pub elapsed_ms: f64,
    /// Not rendered: the driver could not allocate its targets. The wire case then passes,
    /// with [`SKIPPED_NO_MEMORY`] as its detail (the full check's 4096×4096 float targets need
    /// about 0.9 GB of GPU memory, and the read-back as much again).
    pub skipped: bool,
}

/// The detail of a case skipped because its targets did not fit in memory.
pub const SKIPPED_NO_MEMORY: &str = "skipped: not enough memory";

/// Renders `case` with scene `scene_id` and judges it.
pub fn run_case(
    ctx: &GlContext,
    scene_id: u8,
    case: &Case,
    safe_math: bool,
) -> anyhow::Result<CaseResult> {
    let desc = scene::scene(scene_id).with_context(|| format!("no scene {scene_id}"))?;
    let mut ov = case.overrides.clone();
    ov.safe_math = safe_math;
    ov.debug_outputs = true;
    let texture_size = ov
        .height_map
        .as_ref()
        .map_or(crate::assets::TEXTURE_SIZE, |m| m.width());
    let height_scale = f64::from(ov.height_scale.unwrap_or(scene::params::HEIGHT_SCALE));
    let start = Instant::now();
    let mut r = match SceneRenderer::new(
        ctx,
        desc,
        case.width,
        case.height,
        TargetFormat::Rgba32f,
        &ov,
    ) {
        Ok(r) => r,
        Err(e) if e.is_out_of_memory() => {
            tracing::warn!(scene = scene_id, case = %case.name, "case skipped: {e}");
            let features = scene::renderer::effective_features(desc, &ov);
            let limits = Limits::new(&features, height_scale, texture_size);
            return Ok(skipped(scene_id, case, limits, start));
        }
        Err(e) => {
            return Err(
                anyhow::Error::new(e).context(format!("scene {scene_id}, case {}", case.name))
            )
        }
    };
    r.draw(FRAME);
    r.finish();
    let color = r.read_rgba32f();
    let (uv, eye) = r
        .read_debug()
        .context("the renderer returned no debug outputs")?;
    let elapsed_ms = start.elapsed().as_secs_f64() * 1e3;
    let limits = Limits::new(&r.features(), height_scale, texture_size);
    let mut stats = eval::evaluate(&color, &uv, &eye, &limits);
    if case.expect_dark && r.features().shadow != scene::Shadow::None {
        stats.lit_below_horizon = eval::lit_pixels(&color, &eye);
    }
    let passed = stats.passed(&limits);
    let case = CheckCase {
        case: case.name.clone(),
        scene: scene_id,
        width: case.width,
        height: case.height,
        nonfinite_pixels: stats.nonfinite,
        out_of_range_pixels: stats.out_of_range,
        max_offset_texels: stats.max_offset_texels,
        max_iterations: stats.max_iterations,
        passed,
        detail: stats.failure(&limits),
    };
    Ok(CaseResult {
        case,
        limits,
        stats,
        elapsed_ms,
        skipped: false,
    })
}

/// The result of a case whose targets did not fit in memory: nothing measured, passed, and
/// [`SKIPPED_NO_MEMORY`] as the detail.
fn skipped(scene_id: u8, case: &Case, limits: Limits, start: Instant) -> CaseResult {
    CaseResult {
        case: CheckCase {
            case: case.name.clone(),
            scene: scene_id,
            width: case.width,
            height: case.height,
            nonfinite_pixels: 0,
            out_of_range_pixels: 0,
            max_offset_texels: 0.0,
            max_iterations: 0,
            passed: true,
            detail: Some(SKIPPED_NO_MEMORY.to_owned()),
        },
        limits,
        stats: Stats::default(),
        elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
        skipped: true,
    }
}

/// Every case of `opts` with every scene of `opts`, in scene order.
pub fn run_all(ctx: &GlContext, opts: &CheckOptions) -> anyhow::Result<Vec<CaseResult>> {
    let mut list = cases::all(opts.width, opts.height, opts.large);
    for case in &mut list {
        case.overrides.target_memory_cap = opts.target_memory_cap;
    }
    let mut out = Vec::with_capacity(list.len() * opts.scenes.len());
    for &id in &opts.scenes {
        for case in &list {
            out.push(run_case(ctx, id, case, opts.safe_math)?);
        }
    }
    Ok(out)
}

/// The check as it is stored with a run.
pub fn run_check(ctx: &GlContext, opts: &CheckOptions) -> anyhow::Result<CheckReport> {
    Ok(report(&run_all(ctx, opts)?))
}

/// The wire report of a set of results.
pub fn report(results: &[CaseResult]) -> CheckReport {
    let cases: Vec<CheckCase> = results.iter().map(|r| r.case.clone()).collect();
    CheckReport {
        passed: cases.iter().all(|c| c.passed),
        cases,
    }
}

/// The results as a text table, one line per case and scene.
pub fn table(results: &[CaseResult]) -> String {
    let mut s = format!(
        "{:<20} {:>2} {:>9} {:>7} {:>7} {:>8} {:>10} {:>9} {:>5} {:>4} {:>8}  result\n",
        "case",
        "sc",
        "size",
        "nonfin",
        "range",
        "min E.z",
        "offset/tx",
        "bound/tx",
        "iter",
        "cap",
        "ms"
    );
    for r in results {
        let c = &r.case;
        s.push_str(&format!(
            "{:<20} {:>2} {:>9} {:>7} {:>7} {:>8.5} {:>10.2} {:>9.1} {:>5} {:>4} {:>8.1}  {}\n",
            c.case,
            c.scene,
            format!("{}x{}", c.width, c.height),
            c.nonfinite_pixels,
            c.out_of_range_pixels,
            r.stats.min_eye_z,
            c.max_offset_texels,
            r.limits.offset_bound_texels(),
            c.max_iterations,
            r.limits.iteration_cap,
            r.elapsed_ms,
            match &c.detail {
                _ if r.skipped => SKIPPED_NO_MEMORY.to_owned(),
                None => "ok".to_owned(),
                Some(why) => format!("FAIL: {why}"),
            }
        ));
    }
    let failed = results.iter().filter(|r| !r.case.passed).count();
    let skipped = results.iter().filter(|r| r.skipped).count();
    s.push_str(&format!(
        "{} of {} cases passed",
        results.len() - failed - skipped,
        results.len()
    ));
    if skipped > 0 {
        s.push_str(&format!(", {skipped} {SKIPPED_NO_MEMORY}"));
    }
    s.push('\n');
    s
}

/// Flags of `glperf-agent check`.
#[derive(clap::Args, Debug, Clone)]
pub struct CheckArgs {
    /// Size of the regular cases, width x height (1×1 and 4096×4096 are added).
    #[arg(long, value_name = "WxH", default_value = "64x64", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Scenes to check, comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',',
          default_value = glperf_shared::scenes::default_scene_list(),
          value_parser = clap::value_parser!(u8).range(1..=i64::from(glperf_shared::scenes::LAST_SCENE)))]
    pub scenes: Vec<u8>,
    /// Render the thesis's formulas without the guards (SAFE_MATH 0), to see what each guard
    /// prevents; the exit status then says whether the unguarded shaders passed.
    #[arg(long)]
    pub unguarded: bool,
    /// Leave out the 4096×4096 case.
    #[arg(long)]
    pub no_large: bool,
    /// Write the report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// EGL device to use (default: the first hardware device, else the software one).
    #[arg(long, value_name = "N")]
    pub device: Option<usize>,
}

/// `WIDTHxHEIGHT`, each side 1 to 16384.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 64x64"))?;
    let side = |v: &str| match v.trim().parse::<u32>() {
        Ok(n) if (1..=16384).contains(&n) => Ok(n),
        _ => Err(format!("`{v}` in `{s}` is not a side of 1 to 16384 pixels")),
    };
    Ok((side(w)?, side(h)?))
}

/// Runs `glperf-agent check`: prints the table, writes `--output`, exits 0 only if every case
/// of every scene was finite and bounded (2 otherwise; errors are the caller's exit 1).
pub fn run_check_command(args: &CheckArgs) -> anyhow::Result<ExitCode> {
    let ctx = GlContext::headless(args.device).context("creating the OpenGL context")?;
    let info = ctx.info();
    let opts = CheckOptions {
        width: args.size.0,
        height: args.size.1,
        scenes: args.scenes.clone(),
        safe_math: !args.unguarded,
        large: !args.no_large,
        target_memory_cap: None,
    };
    println!(
        "{} / {} — {} shaders",
        info.renderer,
        info.version,
        if opts.safe_math {
            "guarded"
        } else {
            "UNGUARDED (thesis formulas)"
        }
    );
    let start = Instant::now();
    let results = run_all(&ctx, &opts)?;
    let report = report(&results);
    let mut out = std::io::stdout().lock();
    write!(out, "{}", table(&results))?;
    writeln!(out, "check took {:.1} s", start.elapsed().as_secs_f64())?;
    // Informative (not part of the exit status): how closely this GPU's texture coordinates
    // follow the f64 reference, against the bounds stated in `reference::agreement`.
    if opts.safe_math {
        writeln!(
            out,
            "GPU vs f64 reference, parallax-corrected texture coordinates (128x128):"
        )?;
        for (deg, a) in crate::reference::agreement::compare_all(&ctx, 128, 128)? {
            let verdict = match a.parallax.map(|p| a.within_bounds(p)) {
                Some(Ok(())) => "within bounds".to_owned(),
                Some(Err(why)) => format!("OUT OF BOUNDS: {why}"),
                None => "no technique".to_owned(),
            };
            writeln!(
                out,
                "  scene {} at {deg:>2}°: {} — {verdict}",
                a.scene,
                crate::reference::agreement::describe(&a)
            )?;
        }
    }
    if let Some(path) = &args.output {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(if report.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("64x32"), Ok((64, 32)));
        assert!(parse_size("0x4").is_err() && parse_size("64").is_err());
    }
}
