//! Command-line flags, each with an environment fallback (SPEC: `GLPERF_LISTEN`, `DATABASE_URL`).

use clap::Parser;

#[derive(Debug, Clone, Parser)]
#[command(name = "glperf-server", version, about)]
pub struct Config {
    /// Address to listen on.
    #[arg(long, env = "GLPERF_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,

    /// SQLite database URL; the file is created and migrated at start-up.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://glperf.db")]
    pub database: String,
}
