//! Command line: the flags of docs/design.md's "Fixed interfaces" and the subcommands. The main
//! run's work is the library's ([`glperf_agent::run::run_suite`]); here its flags become
//! [`run::SuiteOptions`], and its result is printed, written and submitted.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::error::ErrorKind;
use clap::{Args, CommandFactory, Parser, Subcommand};
use glperf_agent::frame::Frame;
use glperf_agent::gl::context::list_devices;
use glperf_agent::measure::{DEFAULT_MAX_TIME_S, DEFAULT_MIN_TIME_S, DEFAULT_TARGET_REL_ERROR};
use glperf_agent::report;
use glperf_agent::submit::{self, Spool, SubmitConfig, SubmitOutcome, Submitter, DEFAULT_SERVER};
use glperf_agent::{quality, run, scene, stability};
use glperf_shared::SceneStatus;

use crate::error::{EXIT_FATAL, EXIT_OK, EXIT_SCENE_FAILED};

/// Largest accepted `--size` side (and GL implementations rarely allow more).
const MAX_SIDE: u32 = 16384;

/// Renders the five glperf OpenGL scenes headless, measures them and submits the run.
///
/// Exit status: 0 every scene measured; 2 some scene failed (the others are still reported);
/// 1 fatal error (bad arguments, no OpenGL context, run refused by the server).
#[derive(Debug, Parser)]
#[command(
    name = "glperf-agent",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("GLPERF_GIT_COMMIT"), ")"),
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Send every run waiting in the spool (runs the server could not take earlier).
    Upload(UploadArgs),
    /// Numerical-stability check: render extreme cases into float targets and verify every
    /// pixel is finite and bounded.
    Check(stability::CheckArgs),
    /// Image quality of each parallax technique and layer count against its GPU time.
    Quality(quality::QualityArgs),
}

/// The main run (no subcommand).
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Server to submit the run to.
    #[arg(long, env = "GLPERF_SERVER", default_value = DEFAULT_SERVER, value_name = "URL")]
    pub server: String,
    /// Submit token, for servers that only take runs from token holders.
    #[arg(
        long,
        env = "GLPERF_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// Measure and report, but do not submit.
    #[arg(long)]
    pub no_submit: bool,
    /// Write the run JSON (exactly the body that is, or would be, POSTed) to FILE.
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Also write each scene's frame (the one `image.sha256` hashes) to DIR as
    /// `scene-N-SHA256.png`.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Scenes to run, comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',',
          default_value = glperf_shared::scenes::default_scene_list(),
          value_parser = clap::value_parser!(u8).range(1..=i64::from(glperf_shared::scenes::LAST_SCENE)))]
    pub scenes: Vec<u8>,
    /// Render size, width x height in pixels.
    #[arg(long, value_name = "WxH", default_value = "700x700", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Target of the 95% CI of a scene's mean frame time (drift within the run included), as a
    /// fraction of the mean: a scene that meets it after at least 8 interleaved rounds runs as
    /// many rounds again and reports the widest interval since. The spread between reruns is
    /// then added to the reported ± (measuring longer cannot shrink it).
    #[arg(long, value_name = "REL", default_value_t = DEFAULT_TARGET_REL_ERROR,
          value_parser = parse_target, allow_negative_numbers = true)]
    pub target_error: f64,
    /// Measure each scene at least this long, seconds (after a warm-up of 1-3 s that is not
    /// counted); lowered to --max-time when that is shorter.
    #[arg(long, value_name = "S", default_value_t = DEFAULT_MIN_TIME_S, value_parser = parse_seconds, allow_negative_numbers = true)]
    pub min_time: f64,
    /// Measure each scene at most this long, seconds; a scene that hits it reports the error it
    /// reached.
    #[arg(long, value_name = "S", default_value_t = DEFAULT_MAX_TIME_S, value_parser = parse_seconds, allow_negative_numbers = true)]
    pub max_time: f64,
    /// EGL device to use (see --list-devices); default: the first hardware device, else the
    /// software one.
    #[arg(long, value_name = "N")]
    pub device: Option<usize>,
    /// List the EGL devices and exit.
    #[arg(long)]
    pub list_devices: bool,
    /// Where runs wait when the server cannot be reached
    /// [default: $XDG_DATA_HOME/glperf/spool or ~/.local/share/glperf/spool].
    #[arg(long, env = "GLPERF_SPOOL_DIR", value_name = "DIR")]
    pub spool_dir: Option<PathBuf>,
    /// Skip the quick numerical-stability check that is otherwise part of the run.
    #[arg(long)]
    pub no_check: bool,
    /// Local history of results, from which each scene's ± learns how far reruns on this
    /// machine scatter [default: $XDG_DATA_HOME/glperf/history.jsonl or
    /// ~/.local/share/glperf/history.jsonl].
    #[arg(long, env = "GLPERF_HISTORY", value_name = "FILE")]
    pub history: Option<PathBuf>,
    /// Neither read nor write the history: the ± then includes the assumed spread between
    /// reruns (2 %) instead of the measured one.
    #[arg(long)]
    pub no_history: bool,
    /// Also run the image-quality sweep and include it in the run.
    #[arg(long)]
    pub quality: bool,
    /// No progress bars or status lines (the table and errors are still printed).
    #[arg(long, short)]
    pub quiet: bool,
    /// Testing aid: make the shader of these scenes fail to compile (`#error`), to walk the
    /// compile-failure path (status `compile_failed`, exit 2) on any driver.
    #[arg(long, value_name = "LIST", value_delimiter = ',', hide = true,
          value_parser = clap::value_parser!(u8).range(1..=i64::from(glperf_shared::scenes::LAST_SCENE)))]
    pub force_compile_error: Vec<u8>,
    /// Testing aid: multiply every scene's parallax height scale by F, so its frames differ
    /// from the suite's (the server's image comparison then flags them).
    #[arg(long, value_name = "F", hide = true)]
    pub height_scale_factor: Option<f32>,
}

#[derive(Debug, Args)]
pub struct UploadArgs {
    /// Server to send the spooled runs to.
    #[arg(long, env = "GLPERF_SERVER", default_value = DEFAULT_SERVER, value_name = "URL")]
    pub server: String,
    /// Submit token, for servers that only take runs from token holders.
    #[arg(
        long,
        env = "GLPERF_TOKEN",
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// Spool folder [default: $XDG_DATA_HOME/glperf/spool or ~/.local/share/glperf/spool].
    #[arg(long, env = "GLPERF_SPOOL_DIR", value_name = "DIR")]
    pub spool_dir: Option<PathBuf>,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 700x700"))?;
    let side = |v: &str| -> Result<u32, String> {
        let n: u32 = v
            .trim()
            .parse()
            .map_err(|_| format!("`{v}` in `{s}` is not a whole number"))?;
        if (1..=MAX_SIDE).contains(&n) {
            Ok(n)
        } else {
            Err(format!("each side must be 1 to {MAX_SIDE} pixels, got {n}"))
        }
    };
    Ok((side(w)?, side(h)?))
}

fn parse_target(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!(
            "must be a fraction between 0 and 1 (0.01 means ±1%), got {s}"
        ))
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && (0.0..=3600.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be 0 to 3600 seconds, got {s}"))
    }
}

/// What `--version` prints after the name: the package version, the commit it was built from
/// (`unknown` outside a git checkout) and the suite version its scenes measure, e.g.
/// `0.1.0 (commit 0123456789ab, suite 0123456789abcdef)`.
pub fn version() -> String {
    format!(
        "{} (commit {}, suite {})",
        env!("CARGO_PKG_VERSION"),
        env!("GLPERF_GIT_COMMIT"),
        scene::suite_version()
    )
}

impl Cli {
    /// Parses the process's arguments like [`Parser::try_parse`], with [`version`] (computed
    /// at start-up: the suite version hashes the embedded shaders and textures) as `--version`.
    pub fn try_parse_with_version() -> Result<Cli, clap::Error> {
        // clap keeps `&'static str`s; one small string per process.
        let version: &'static str = Box::leak(version().into_boxed_str());
        let mut matches = Cli::command().version(version).try_get_matches()?;
        <Cli as clap::FromArgMatches>::from_arg_matches_mut(&mut matches)
    }

    /// Checks that need more than one flag; errors look like clap's own.
    pub fn validate(&self) -> Result<(), clap::Error> {
        let r = &self.run;
        if self.command.is_none() && r.max_time <= 0.0 {
            return Err(
                Cli::command().error(ErrorKind::InvalidValue, "--max-time must be greater than 0")
            );
        }
        Ok(())
    }
}

/// Runs what the command line asked for.
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        None => run_benchmark(&cli.run),
        Some(Command::Upload(args)) => upload(&args),
        Some(Command::Check(args)) => stability::run_check_command(&args),
        Some(Command::Quality(args)) => quality::run_quality_command(&args),
    }
}

fn spool_of(dir: Option<&PathBuf>) -> Spool {
    Spool::new(dir.cloned().unwrap_or_else(Spool::default_dir))
}

fn upload(args: &UploadArgs) -> anyhow::Result<ExitCode> {
    let spool = spool_of(args.spool_dir.as_ref());
    let config = SubmitConfig::new(&args.server).with_token(args.token.as_deref());
    let submitter = Submitter::new(config)?;
    let s = submit::upload_spool(&submitter, &spool)?;
    for url in &s.urls {
        println!("sent: {url}");
    }
    for p in &s.problems {
        eprintln!("{p}");
    }
    println!(
        "{} sent, {} rejected, {} kept in {}",
        s.sent,
        s.rejected,
        s.kept,
        spool.dir().display()
    );
    // Frames go after the runs, and whether they arrive never changes the exit status.
    report_images(&submit::send_spooled_images(&submitter, &spool), false);
    Ok(ExitCode::from(if s.rejected == 0 && s.kept == 0 {
        EXIT_OK
    } else {
        EXIT_FATAL
    }))
}

/// One line about the frames sent, and their problems (warnings: frames never fail a run).
fn report_images(s: &submit::ImageSummary, quiet: bool) {
    for p in &s.problems {
        eprintln!("warning: {p}");
    }
    if !quiet && s.sent + s.already_stored + s.refused + s.kept + s.waiting > 0 {
        eprintln!(
            "frames: {} uploaded, {} already on the server, {} refused, {} kept in the spool, \
             {} waiting there for their run",
            s.sent, s.already_stored, s.refused, s.kept, s.waiting
        );
    }
}

/// `--frames DIR`: each frame as `scene-N-SHA256.png`.
fn write_frames(dir: &std::path::Path, frames: &[Frame]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for f in frames {
        let path = dir.join(format!("scene-{}-{}.png", f.scene, f.sha256));
        submit::write_atomic(&path, &f.png()?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn print_devices() -> anyhow::Result<ExitCode> {
    let devices = list_devices()?;
    for d in &devices {
        println!(
            "{}: {}{}",
            d.index,
            d.name,
            if d.software { " (software)" } else { "" }
        );
    }
    if devices.is_empty() {
        println!("no EGL devices");
    }
    Ok(ExitCode::from(EXIT_OK))
}

fn run_benchmark(args: &RunArgs) -> anyhow::Result<ExitCode> {
    if args.list_devices {
        return print_devices();
    }
    let suite = run::run_suite(&suite_options(args))?;
    let run = &suite.run;
    print!(
        "{}",
        report::table(run, &|n| scene::scene(n)
            .map_or_else(|| "?".to_owned(), |d| d.technique.to_string()))
    );
    if let Some(path) = &args.output {
        submit::write_atomic(path, &suite.body)
            .with_context(|| format!("writing the run to {}", path.display()))?;
        if !args.quiet {
            eprintln!("run written to {}", path.display());
        }
    }

    if let Some(dir) = &args.frames {
        // A frame never costs the run: the measurement is still reported and submitted.
        if let Err(e) = write_frames(dir, &suite.frames) {
            eprintln!("warning: the frames were not written: {e:#}");
        }
    }

    let all_ok = run.scenes.iter().all(|s| s.status == SceneStatus::Ok);
    let scene_code = if all_ok { EXIT_OK } else { EXIT_SCENE_FAILED };
    if args.no_submit {
        return Ok(ExitCode::from(scene_code));
    }
    submit_suite(args, &suite, scene_code)
}

/// The flags of the main run as [`run::SuiteOptions`].
fn suite_options(args: &RunArgs) -> run::SuiteOptions {
    run::SuiteOptions {
        scenes: args.scenes.clone(),
        width: args.size.0,
        height: args.size.1,
        device: args.device,
        target_rel_error: args.target_error,
        min_time_s: args.min_time,
        max_time_s: args.max_time,
        history: match (&args.history, args.no_history) {
            (_, true) => run::HistoryChoice::Off,
            (Some(path), false) => run::HistoryChoice::File(path.clone()),
            (None, false) => run::HistoryChoice::Default,
        },
        check: !args.no_check,
        quality: args.quality,
        quiet: args.quiet,
        force_compile_error: args.force_compile_error.clone(),
        height_scale_factor: args.height_scale_factor,
    }
}

/// Submits the run and then its frames; the exit code is `scene_code` unless the server
/// refused the run.
fn submit_suite(args: &RunArgs, suite: &run::SuiteRun, scene_code: u8) -> anyhow::Result<ExitCode> {
    let spool = spool_of(args.spool_dir.as_ref());
    let config = SubmitConfig::new(&args.server).with_token(args.token.as_deref());
    let submitter = Submitter::new(config)?;
    // Spooled first, like the run: a crash or a lost server keeps them for `upload`.
    let spooled_frames = spool.save_frames(&suite.frames.iter().collect::<Vec<_>>());
    match submit::submit_run(&submitter, &spool, suite.run.id, &suite.body)? {
        SubmitOutcome::Sent(accepted) => {
            println!("submitted: {}", accepted.url);
            report_images(&submit::send_spooled_images(&submitter, &spool), args.quiet);
            Ok(ExitCode::from(scene_code))
        }
        SubmitOutcome::Spooled { path, error } => {
            eprintln!(
                "not submitted: {error}\nthe run is saved in {}; send it later with \
                 `glperf-agent upload`",
                path.display()
            );
            Ok(ExitCode::from(scene_code))
        }
        SubmitOutcome::Rejected { path, error } => {
            // The frames of a refused run would only fill the spool.
            for frame in &spooled_frames {
                let _ = spool.remove(frame);
            }
            eprintln!(
                "not submitted: {error}\nthe run is kept in {}",
                path.display()
            );
            Ok(ExitCode::from(EXIT_FATAL))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_say_why() {
        assert_eq!(parse_size("700x700"), Ok((700, 700)));
        assert_eq!(parse_size("48X32"), Ok((48, 32)));
        assert!(parse_size("0x5").unwrap_err().contains("1 to 16384"));
        assert!(parse_size("700").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_size("ax5").unwrap_err().contains("whole number"));
    }

    #[test]
    fn targets_and_seconds_are_bounded() {
        assert_eq!(parse_target("0.01"), Ok(0.01));
        assert!(parse_target("-1").is_err());
        assert!(parse_target("0").is_err());
        assert!(parse_target("NaN").is_err());
        assert_eq!(parse_seconds("2.5"), Ok(2.5));
        assert!(parse_seconds("-0.1").is_err());
        assert!(parse_seconds("inf").is_err());
    }

    #[test]
    fn defaults_and_cross_checks() {
        let cli = Cli::try_parse_from(["glperf-agent"]).expect("defaults parse");
        assert_eq!(
            cli.run.scenes,
            glperf_shared::scenes::ids().collect::<Vec<_>>()
        );
        assert_eq!(cli.run.size, (700, 700));
        assert_eq!(cli.run.target_error, 0.01);
        assert!(cli.validate().is_ok());
        // --max-time below --min-time lowers the minimum (MeasureOptions::normalized).
        let cli = Cli::try_parse_from(["glperf-agent", "--min-time", "5", "--max-time", "1"])
            .expect("parses");
        assert!(cli.validate().is_ok());
        assert!(Cli::try_parse_from(["glperf-agent", "--scenes", "7"]).is_err());
        Cli::command().debug_assert();
    }
}
