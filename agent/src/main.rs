//! `glperf-agent`: parse the command line, set up logging, run, map the outcome to an exit code.
//! The work lives in the library (`glperf_agent`) and in [`cli`].

mod cli;
mod error;

use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match cli::Cli::try_parse_with_version().and_then(|c| c.validate().map(|()| c)) {
        Ok(cli) => cli,
        Err(e) => return ExitCode::from(error::clap_exit(&e)),
    };
    let default_level = if cli.run.quiet { "error" } else { "warn" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    match cli::dispatch(cli) {
        Ok(code) => code,
        Err(e) => ExitCode::from(error::report_fatal(&e)),
    }
}
