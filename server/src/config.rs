//! Command-line flags, each with an environment fallback (SPEC: `GLPERF_LISTEN`, `DATABASE_URL`).

use clap::{Parser, ValueEnum};

#[derive(Debug, Clone, Parser)]
#[command(name = "glperf-server", version, about)]
pub struct Config {
    /// Address to listen on.
    #[arg(long, env = "GLPERF_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,

    /// SQLite database URL; the file is created and migrated at start-up.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://glperf.db")]
    pub database: String,

    /// Log format: `text` for people, `json` (one object per line) for log collectors. The
    /// level comes from `RUST_LOG` (default `info`).
    #[arg(long, env = "GLPERF_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_override_defaults() {
        let c = Config::try_parse_from([
            "glperf-server",
            "--listen",
            "0.0.0.0:9000",
            "--database",
            "sqlite:///var/lib/glperf/runs.db",
            "--log-format",
            "json",
        ])
        .expect("parses");
        assert_eq!(c.listen, "0.0.0.0:9000");
        assert_eq!(c.database, "sqlite:///var/lib/glperf/runs.db");
        assert_eq!(c.log_format, LogFormat::Json);
        assert!(Config::try_parse_from(["glperf-server", "--log-format", "xml"]).is_err());
    }
}
