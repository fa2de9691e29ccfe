//! `glperf-agent`: parse the command line, set up logging, run, map the outcome to an exit code.
//! The work lives in the library (`glperf_agent`) and in [`cli`].

mod cli;
mod error;

use std::process::ExitCode;

/// Environment variables that turn a driver's on-disk shader cache off, with the value that
/// does it: Mesa's, and NVIDIA's. With the cache on, every compile after a machine's first run
/// is a cache hit, and `compile_ms` would time reading the cache instead of compiling.
const SHADER_CACHE_OFF: [(&str, &str); 2] = [
    ("MESA_SHADER_CACHE_DISABLE", "true"),
    ("__GL_SHADER_DISK_CACHE", "0"),
];

fn main() -> ExitCode {
    // Before anything else, while the process has one thread (`set_var` is not thread-safe),
    // and never over a value the user set: `compile_ms` measures a cold compile.
    for (name, off) in SHADER_CACHE_OFF {
        if std::env::var_os(name).is_none() {
            std::env::set_var(name, off);
        }
    }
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
