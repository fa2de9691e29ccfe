//! Do the error bars hold when the run is repeated? Runs back to back on this machine, in two
//! parts:
//!
//! - the first `--learn` runs are the agent's **history**: each is widened by the spread
//!   between the runs before it, as the agent does, and added to the history;
//! - every later run is **held out**: widened by the history of the learning runs only (held-out
//!   runs never enter it), and scored against the median of the *other held-out runs* — runs
//!   it learned nothing from. A run that scored against runs its own between-run part was
//!   fitted to would be judged by the data that set its width.
//!
//! Per scene, over the held-out runs: their means, spread, the median reported ±, the
//! **coverage** (runs whose 95 % interval holds the others' median) with its Clopper–Pearson
//! 95 % interval, and the **calibration ratio** (median reported half-width ÷ 1.96 × the
//! between-run SD: 1 is exact, below 1 the bars are too narrow, far above 1 they are honest only
//! by being wide). For comparison the same figures for the run's own interval (rounds, before
//! the spread between reruns is added) and for the within-run batch means alone. Runs measured
//! while other processes used the machine stay in the table and are counted in its `busy`
//! column; a second table shows the quiet runs alone.
//!
//! `cargo run --release -p glperf-agent --bin glperf-repro-bench -- --runs 25 --learn 5 --size 256x256 --scenes 2,4 --max-time 4`

use std::io::Write;
use std::time::Instant;

use anyhow::Context as _;
use clap::Parser;
use glperf_agent::gl::context::GlContext;
use glperf_agent::measure::binomial::clopper_pearson;
use glperf_agent::measure::history::{self, History};
use glperf_agent::measure::stats::quantile_sorted;
use glperf_agent::measure::{
    self, MeasureOptions, NoProgress, Normalized, SceneJob, SceneMeasurement,
};
use glperf_agent::scene;

#[derive(Debug, Parser)]
#[command(name = "glperf-repro-bench")]
struct Args {
    /// Runs back to back, the learning runs included.
    #[arg(long, default_value_t = 25)]
    runs: usize,
    /// Runs at the start that form the history (not scored); the rest are held out.
    #[arg(long, default_value_t = 5)]
    learn: usize,
    /// Render size, WxH.
    #[arg(long, default_value = "256x256")]
    size: String,
    /// Scenes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,3,4")]
    scenes: Vec<u8>,
    /// Per-scene time cap, seconds (default: the agent's).
    #[arg(long)]
    max_time: Option<f64>,
    /// Target relative error (default: the agent's).
    #[arg(long)]
    target_error: Option<f64>,
    /// Also write every round of every run as CSV (run, scene, round, t_mid_s, frames,
    /// mean_ms), to study how the spread between rounds compares with the spread between runs.
    #[arg(long)]
    rounds_csv: Option<std::path::PathBuf>,
    /// History of results to read and extend with the learning runs (default: a fresh one in
    /// memory).
    #[arg(long)]
    history: Option<std::path::PathBuf>,
}

/// One run's figures for one scene: mean frame time, reported half-width, batch-means
/// half-width, whether it was stationary, rounds.
#[derive(Debug, Clone, Copy)]
struct Obs {
    mean: f64,
    half: f64,
    run_half: f64,
    within_half: f64,
    stationary: bool,
    rounds: u32,
    busy: bool,
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    quantile_sorted(&v, 0.5)
}

fn sd(xs: &[f64]) -> f64 {
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1).max(1) as f64).sqrt()
}

/// Runs whose interval (`half` of each) holds the median of the other runs, and how many
/// runs were scored.
fn coverage(obs: &[Obs], half: impl Fn(&Obs) -> f64) -> (u64, u64) {
    let hits = (0..obs.len())
        .filter(|&i| {
            let others: Vec<f64> = obs
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, o)| o.mean)
                .collect();
            (obs[i].mean - median(&others)).abs() <= half(&obs[i])
        })
        .count();
    (hits as u64, obs.len() as u64)
}

/// `85% [62-97]`: the coverage and its Clopper–Pearson 95 % interval.
fn coverage_cell((hits, n): (u64, u64)) -> String {
    match clopper_pearson(hits, n) {
        Some((lo, hi)) => format!(
            "{:.0}% [{:.0}-{:.0}]",
            hits as f64 / n as f64 * 100.0,
            lo * 100.0,
            hi * 100.0
        ),
        None => "-".to_owned(),
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    anyhow::ensure!(
        args.runs >= args.learn + 3,
        "--runs must exceed --learn by at least 3 (held-out runs are scored against each other)"
    );
    let (w, h) = args
        .size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("--size must be WxH, got {}", args.size))?;
    let opts = options(&args);
    let jobs: Vec<SceneJob> = args
        .scenes
        .iter()
        .map(|&id| {
            Ok(SceneJob::new(
                scene::scene(id).with_context(|| format!("no scene {id}"))?,
            ))
        })
        .collect::<anyhow::Result<_>>()?;

    let ctx = GlContext::headless(None)?;
    let info = ctx.info();
    println!("renderer: {} | {}", info.renderer, info.version);
    println!(
        "{} runs back to back ({} learning, {} held out), {w}x{h}, scenes {:?}, target ±{}%, \
         {}–{} s per scene",
        args.runs,
        args.learn,
        args.runs - args.learn,
        args.scenes,
        opts.target_rel_error * 100.0,
        opts.min_time_s,
        opts.max_time_s
    );
    let start = Instant::now();
    let mut csv = open_rounds_csv(args.rounds_csv.as_deref())?;
    let mut history = args
        .history
        .as_deref()
        .map_or_else(History::in_memory, History::open);
    let suite = scene::suite_version();
    let prior = history::Prior::for_renderer(&info.renderer);
    println!(
        "between-run prior: SD {:.1}% worth {} runs ({})",
        prior.sd_rel * 100.0,
        prior.dof,
        if history::is_software_renderer(&info.renderer) {
            "software rasterizer"
        } else {
            "hardware GPU"
        }
    );
    let mut obs: Vec<Vec<Obs>> = vec![Vec::new(); jobs.len()];
    for run in 0..args.runs {
        let t = Instant::now();
        let mut ms = measure::measure_scenes(&ctx, &jobs, w, h, &opts, &NoProgress);
        let new = history::apply(
            &mut ms,
            &history,
            prior,
            |scene| history::key(&info.renderer, &info.version, w, h, &suite, scene),
            chrono::Utc::now(),
        );
        let held_out = run >= args.learn;
        if !held_out {
            history.append(new).context("cannot write the history")?;
        }
        let mut line = format!(
            "run {:>2} {}: {:>5.1} s",
            run + 1,
            if held_out { "held-out" } else { "learning" },
            t.elapsed().as_secs_f64()
        );
        for (k, m) in ms.iter().enumerate() {
            let o = observe(m);
            line.push_str(&scene_summary(m, &o));
            if held_out {
                obs[k].push(o);
            }
            if let Some(f) = csv.as_mut() {
                write_rounds(f, run, m)?;
            }
        }
        println!("{line}");
    }
    if let Some(mut f) = csv {
        f.flush()?;
    }
    println!("total {:.1} s\n", start.elapsed().as_secs_f64());
    print_summary(&args, &obs);
    Ok(())
}

/// The agent's measurement options with `--max-time` and `--target-error` applied.
fn options(args: &Args) -> Normalized {
    let mut opts = MeasureOptions::default();
    if let Some(m) = args.max_time {
        opts.max_time_s = m;
    }
    if let Some(t) = args.target_error {
        opts.target_rel_error = t;
    }
    opts.normalized()
}

/// `--rounds-csv FILE`, created with its header line.
fn open_rounds_csv(
    path: Option<&std::path::Path>,
) -> anyhow::Result<Option<std::io::BufWriter<std::fs::File>>> {
    let Some(path) = path else { return Ok(None) };
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    );
    writeln!(f, "run,scene,round,t_mid_s,frames,mean_ms")?;
    Ok(Some(f))
}

/// One run's figures of one scene.
fn observe(m: &SceneMeasurement) -> Obs {
    let r = &m.result;
    let mean = r.frame_ms.map_or(f64::NAN, |f| f.mean);
    let within = r.frame_ms.map(|_| m.within_rel * mean).unwrap_or(f64::NAN);
    let own = r
        .diagnostics
        .reruns
        .as_ref()
        .map_or(r.rel_ci95, |x| x.within_rel_ci95);
    Obs {
        mean,
        half: r.ci95_ms,
        run_half: own * mean,
        within_half: within,
        stationary: r.diagnostics.stationary.unwrap_or(true),
        rounds: r.diagnostics.rounds.unwrap_or(0),
        busy: r.diagnostics.busy(),
    }
}

/// A scene's part of a run's line: `  s2 1.234 ms ±0.80%`, with ` drift` and ` busy` flags.
fn scene_summary(m: &SceneMeasurement, o: &Obs) -> String {
    let r = &m.result;
    // Which clock the run's result came from, as the result's clocks say: the timer's total
    // where it timed the frames (pipelined), the note where it was dropped and the scene
    // restarted finished; reruns of one scene that used different methods are not alike.
    let clocks = r.diagnostics.clocks.as_ref();
    let timer = if clocks.is_some_and(|c| c.gpu_s.is_some()) {
        " timer"
    } else if clocks
        .and_then(|c| c.note.as_deref())
        .is_some_and(|n| n.contains("dropped"))
    {
        " timer-dropped"
    } else {
        ""
    };
    format!(
        "  s{} {:.3} ms ±{:.2}%{}{}{} (warm-up ratio {:.2})",
        r.scene,
        o.mean,
        r.rel_ci95 * 100.0,
        if o.stationary { "" } else { " drift" },
        if o.busy { " busy" } else { "" },
        timer,
        m.gpu_cpu_ratio
    )
}

/// The rounds of one scene of run `run` (0-based) as CSV lines.
fn write_rounds(f: &mut impl Write, run: usize, m: &SceneMeasurement) -> std::io::Result<()> {
    for (i, rt) in m.round_totals.iter().enumerate() {
        writeln!(
            f,
            "{},{},{},{:.3},{},{:.6}",
            run + 1,
            m.result.scene,
            i + 1,
            rt.t_mid_s,
            rt.frames,
            rt.total_ms / rt.frames.max(1) as f64
        )?;
    }
    Ok(())
}

/// The table of every held-out run (busy ones counted, not dropped), then of the quiet ones
/// alone when some were busy, then the goal.
fn print_summary(args: &Args, obs: &[Vec<Obs>]) {
    println!("held-out runs, busy ones included:");
    print_table(&args.scenes, obs);
    let quiet: Vec<Vec<Obs>> = obs
        .iter()
        .map(|o| o.iter().copied().filter(|x| !x.busy).collect())
        .collect();
    if quiet.iter().zip(obs).any(|(q, o)| q.len() < o.len()) {
        println!("\nthe quiet held-out runs alone (for comparison only):");
        if quiet.iter().all(|q| q.len() >= 3) {
            print_table(&args.scenes, &quiet);
        } else {
            println!("  fewer than 3 quiet runs of some scene");
        }
    }
    println!(
        "\ngoal: held-out coverage >= 85% for every scene over >= 20 runs, calibration 0.7-2.0; \
         [a-b] = Clopper-Pearson 95% interval of the coverage; run = the run's own interval \
         (before the spread between reruns); bm = batch means alone"
    );
}

/// The per-scene table of `obs` (one list of runs per scene).
fn print_table(scenes: &[u8], obs: &[Vec<Obs>]) {
    println!(
        "{:>5} {:>4} {:>4} {:>9} {:>9} {:>9} {:>6} {:>9} {:>14} {:>6} {:>7} {:>14} {:>6} {:>7} {:>14} {:>6} {:>6}",
        "scene",
        "runs",
        "busy",
        "min ms",
        "median",
        "max ms",
        "CV %",
        "median ±%",
        "coverage",
        "calib",
        "run ±%",
        "run cover",
        "calib",
        "bm ±%",
        "bm cover",
        "calib",
        "rounds"
    );
    for (k, o) in obs.iter().enumerate() {
        let means: Vec<f64> = o.iter().map(|x| x.mean).collect();
        let med = median(&means);
        let spread = sd(&means);
        let halves: Vec<f64> = o.iter().map(|x| x.half).collect();
        let within: Vec<f64> = o.iter().map(|x| x.within_half).collect();
        let own: Vec<f64> = o.iter().map(|x| x.run_half).collect();
        let rounds: Vec<f64> = o.iter().map(|x| f64::from(x.rounds)).collect();
        let min = means.iter().copied().fold(f64::INFINITY, f64::min);
        let max = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "{:>5} {:>4} {:>4} {:>9.3} {:>9.3} {:>9.3} {:>6.2} {:>9.2} {:>14} {:>6.2} {:>7.2} {:>14} {:>6.2} {:>7.2} {:>14} {:>6.2} {:>6.0}",
            scenes[k],
            o.len(),
            o.iter().filter(|x| x.busy).count(),
            min,
            med,
            max,
            spread / med * 100.0,
            median(&halves) / med * 100.0,
            coverage_cell(coverage(o, |x| x.half)),
            median(&halves) / (1.96 * spread),
            median(&own) / med * 100.0,
            coverage_cell(coverage(o, |x| x.run_half)),
            median(&own) / (1.96 * spread),
            median(&within) / med * 100.0,
            coverage_cell(coverage(o, |x| x.within_half)),
            median(&within) / (1.96 * spread),
            median(&rounds)
        );
    }
}
