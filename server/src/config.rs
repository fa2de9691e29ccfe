//! Command-line flags, each with an environment fallback (docs/design.md, "Fixed interfaces":
//! `GLPERF_LISTEN`, `DATABASE_URL`).

use crate::auth::{Secret, SecretParser};
use crate::db::postgres::redact;
use crate::db::postgres::SessionTimeouts;
use crate::limits::{Limits, ProxyHeader, TrustedProxies};
use clap::{Parser, Subcommand, ValueEnum};
use ipnet::IpNet;
use std::net::IpAddr;
use std::path::PathBuf;
use std::time::Duration;

/// What `--version` prints after the name: the package version and the commit it was built
/// from (`unknown` outside a git checkout), e.g. `0.1.0 (commit 0123456789ab)`.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("GLPERF_GIT_COMMIT"),
    ")"
);

#[derive(Debug, Clone, Parser)]
#[command(name = "glperf-server", version = VERSION, about)]
pub struct Config {
    #[command(subcommand)]
    pub command: Option<Command>,

    /// Address to listen on.
    #[arg(long, env = "GLPERF_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,

    /// Database URL: `sqlite://FILE` (created and migrated at start-up) or
    /// `postgres://USER:PASSWORD@HOST:PORT/DB` (migrated at start-up; several servers may share
    /// one).
    #[arg(
        long,
        env = "DATABASE_URL",
        default_value = "sqlite://glperf.db",
        global = true
    )]
    pub database: String,

    /// A token that may submit runs (`Authorization: Bearer TOKEN`), as `TOKEN` or
    /// `LABEL:TOKEN` (the label is what runs and the moderation trail record; a bare token's is
    /// `token-` and 8 hex digits of its SHA-256); repeat the flag, or separate tokens by commas
    /// in the variable. When none is given (here or in `--submit-tokens-file`) anyone may
    /// submit.
    #[arg(
        long = "submit-token",
        env = "GLPERF_SUBMIT_TOKENS",
        value_delimiter = ',',
        hide_env_values = true,
        value_parser = SecretParser
    )]
    pub submit_tokens: Vec<Secret>,

    /// A file of submit tokens, one `TOKEN` or `LABEL:TOKEN` per line (`#` starts a comment
    /// line): keeps them off the command line, where other users of the machine can read them.
    #[arg(long, env = "GLPERF_SUBMIT_TOKENS_FILE")]
    pub submit_tokens_file: Option<PathBuf>,

    /// The token that may moderate (delete runs and frames, restore them), as `TOKEN` or
    /// `LABEL:TOKEN`. Without it nobody can.
    #[arg(
        long,
        env = "GLPERF_ADMIN_TOKEN",
        hide_env_values = true,
        value_parser = SecretParser
    )]
    pub admin_token: Option<Secret>,

    /// PostgreSQL: seconds one statement may run before the database cancels it (answered
    /// 503), so a request that timed out does not leave its backend working.
    #[arg(long, env = "GLPERF_PG_STATEMENT_TIMEOUT", default_value_t = 20.0)]
    pub pg_statement_timeout: f64,

    /// PostgreSQL: seconds a statement may wait for a lock (another process's transaction,
    /// `VACUUM FULL`, a migration) before it fails (answered 503).
    #[arg(long, env = "GLPERF_PG_LOCK_TIMEOUT", default_value_t = 5.0)]
    pub pg_lock_timeout: f64,

    /// PostgreSQL: seconds a session may sit idle inside an open transaction before the
    /// database ends it, releasing its locks.
    #[arg(
        long,
        env = "GLPERF_PG_IDLE_IN_TRANSACTION_TIMEOUT",
        default_value_t = 30.0
    )]
    pub pg_idle_in_transaction_timeout: f64,

    /// Seconds a request may take, body upload included, before it is answered 503.
    #[arg(long, env = "GLPERF_REQUEST_TIMEOUT", default_value_t = 30.0)]
    pub request_timeout: f64,

    /// Seconds a connection may take to send a request head (or sit idle between requests).
    #[arg(long, env = "GLPERF_HEADER_TIMEOUT", default_value_t = 10.0)]
    pub header_timeout: f64,

    /// Seconds a request body may send nothing before it is answered 408.
    #[arg(long, env = "GLPERF_BODY_TIMEOUT", default_value_t = 5.0)]
    pub body_timeout: f64,

    /// Seconds a client may take no byte of an answer before its connection is closed.
    #[arg(long, env = "GLPERF_WRITE_TIMEOUT", default_value_t = 10.0)]
    pub write_timeout: f64,

    /// Reads (GET, HEAD) handled at once; more are answered 503 at once.
    #[arg(long, env = "GLPERF_MAX_IN_FLIGHT", default_value_t = 512)]
    pub max_in_flight: usize,

    /// Writes (POST, PUT, DELETE) handled at once, a budget apart from the reads'; more are
    /// answered 503 at once.
    #[arg(long, env = "GLPERF_MAX_UPLOADS_IN_FLIGHT", default_value_t = 128)]
    pub max_uploads_in_flight: usize,

    /// Requests of one client address (an IPv6 /64) handled at once; more are answered 429.
    #[arg(long, env = "GLPERF_MAX_IN_FLIGHT_PER_CLIENT", default_value_t = 32)]
    pub max_in_flight_per_client: usize,

    /// Connections open at once; no more are accepted until one closes.
    #[arg(long, env = "GLPERF_MAX_CONNECTIONS", default_value_t = 1024)]
    pub max_connections: usize,

    /// Connections open at once from one peer address (an IPv6 /64; trusted proxies
    /// excepted); more are closed as soon as they are accepted.
    #[arg(long, env = "GLPERF_MAX_CONNECTIONS_PER_ADDRESS", default_value_t = 64)]
    pub max_connections_per_address: usize,

    /// Sustained writes (POST, PUT, DELETE) per second per submit token, or per client
    /// address without a valid token (0: no limit); beyond it 429.
    #[arg(long, env = "GLPERF_POST_RATE", default_value_t = 50.0)]
    pub post_rate: f64,

    /// Writes a token or client may send in a burst before `--post-rate` applies.
    #[arg(long, env = "GLPERF_POST_BURST", default_value_t = 500.0)]
    pub post_burst: f64,

    /// Sustained failed authentications (401, 403) per second per client address (0: no
    /// limit); beyond it such requests are answered 429 unchecked.
    #[arg(long, env = "GLPERF_AUTH_FAILURE_RATE", default_value_t = 1.0)]
    pub auth_failure_rate: f64,

    /// Failed authentications a client address may have in a burst before
    /// `--auth-failure-rate` applies.
    #[arg(long, env = "GLPERF_AUTH_FAILURE_BURST", default_value_t = 20.0)]
    pub auth_failure_burst: f64,

    /// A reverse proxy (CIDR network or address) whose `--proxy-header` names the client;
    /// repeat the flag, or separate networks by commas in the variable. From anyone else the
    /// header is ignored.
    #[arg(
        long = "trusted-proxy",
        env = "GLPERF_TRUSTED_PROXIES",
        value_name = "CIDR",
        value_delimiter = ',',
        value_parser = parse_network
    )]
    pub trusted_proxies: Vec<IpNet>,

    /// The header the trusted proxies write the client's address to.
    #[arg(long, env = "GLPERF_PROXY_HEADER", value_enum, default_value_t = ProxyHeader::XForwardedFor)]
    pub proxy_header: ProxyHeader,

    /// Log format: `text` for people, `json` (one object per line) for log collectors. The
    /// level comes from `RUST_LOG` (default `info`).
    #[arg(long, env = "GLPERF_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,

    /// The PCI ID database the GPUs' PCI vendor and device names come from (Debian's `hwdata`
    /// package); without it the pages show the ids alone.
    #[arg(long, env = "GLPERF_PCI_IDS", default_value = crate::pci_ids::DEFAULT_PATH)]
    pub pci_ids: PathBuf,
}

#[derive(Debug, Clone, Subcommand)]
pub enum Command {
    /// Serve (what runs without a command).
    Serve,
    /// Write a consistent copy of the live SQLite database (`--database`, opened read-only and
    /// never created) to FILE, which must not exist; the copy appears whole or not at all and
    /// opens as a glperf database. For PostgreSQL use `pg_dump`.
    Backup { file: PathBuf },
}

impl Config {
    /// The limits the flags ask for.
    pub fn limits(&self) -> anyhow::Result<Limits> {
        let seconds = |v: f64, flag: &str| {
            Duration::try_from_secs_f64(v)
                .ok()
                .filter(|d| !d.is_zero())
                .ok_or_else(|| anyhow::anyhow!("{flag} must be a positive number of seconds"))
        };
        anyhow::ensure!(
            self.post_rate.is_finite()
                && (self.post_rate == 0.0 || self.post_rate >= MIN_POST_RATE),
            "--post-rate must be 0 (no limit) or at least {MIN_POST_RATE} POSTs per second"
        );
        anyhow::ensure!(
            self.post_burst.is_finite() && self.post_burst >= 1.0,
            "--post-burst must be 1 or more"
        );
        anyhow::ensure!(
            self.auth_failure_rate.is_finite()
                && (self.auth_failure_rate == 0.0 || self.auth_failure_rate >= MIN_POST_RATE),
            "--auth-failure-rate must be 0 (no limit) or at least {MIN_POST_RATE} per second"
        );
        anyhow::ensure!(
            self.auth_failure_burst.is_finite() && self.auth_failure_burst >= 1.0,
            "--auth-failure-burst must be 1 or more"
        );
        for (value, flag) in [
            (self.max_in_flight, "--max-in-flight"),
            (self.max_uploads_in_flight, "--max-uploads-in-flight"),
            (self.max_in_flight_per_client, "--max-in-flight-per-client"),
            (self.max_connections, "--max-connections"),
            (
                self.max_connections_per_address,
                "--max-connections-per-address",
            ),
        ] {
            anyhow::ensure!(value >= 1, "{flag} must be 1 or more");
        }
        Ok(Limits {
            request_timeout: seconds(self.request_timeout, "--request-timeout")?,
            header_read_timeout: seconds(self.header_timeout, "--header-timeout")?,
            body_chunk_timeout: seconds(self.body_timeout, "--body-timeout")?,
            write_timeout: seconds(self.write_timeout, "--write-timeout")?,
            max_in_flight: self.max_in_flight,
            max_uploads_in_flight: self.max_uploads_in_flight,
            max_in_flight_per_client: self.max_in_flight_per_client,
            max_connections: self.max_connections,
            max_connections_per_address: self.max_connections_per_address,
            post_rate: self.post_rate,
            post_burst: self.post_burst,
            auth_failure_rate: self.auth_failure_rate,
            auth_failure_burst: self.auth_failure_burst,
            proxies: TrustedProxies {
                nets: self.trusted_proxies.clone(),
                header: self.proxy_header,
            },
        })
    }
}

impl Config {
    /// Every submit token: the flags' and the tokens file's.
    pub fn all_submit_tokens(&self) -> anyhow::Result<Vec<Secret>> {
        let mut tokens = self.submit_tokens.clone();
        if let Some(path) = &self.submit_tokens_file {
            tokens.extend(crate::auth::read_tokens_file(path)?);
        }
        Ok(tokens)
    }

    /// The PostgreSQL session timeouts the flags ask for.
    pub fn pg_timeouts(&self) -> anyhow::Result<SessionTimeouts> {
        let seconds = |v: f64, flag: &str| {
            Duration::try_from_secs_f64(v)
                .ok()
                .filter(|d| *d >= Duration::from_millis(1))
                .ok_or_else(|| anyhow::anyhow!("{flag} must be a positive number of seconds"))
        };
        Ok(SessionTimeouts {
            statement: seconds(self.pg_statement_timeout, "--pg-statement-timeout")?,
            lock: seconds(self.pg_lock_timeout, "--pg-lock-timeout")?,
            idle_in_transaction: seconds(
                self.pg_idle_in_transaction_timeout,
                "--pg-idle-in-transaction-timeout",
            )?,
        })
    }
}

/// A `--trusted-proxy` value: a CIDR network (`10.0.0.0/8`, `2001:db8::/32`) or a single
/// address.
fn parse_network(value: &str) -> Result<IpNet, String> {
    let value = value.trim();
    value
        .parse::<IpNet>()
        .or_else(|_| value.parse::<IpAddr>().map(IpNet::from))
        .map(|net| net.trunc())
        .map_err(|_| format!("{value:?} is not a CIDR network (10.0.0.0/8) or an address"))
}

/// The smallest `--post-rate` above 0 (one POST per 1000 s per client): smaller rates are
/// refused at start-up, not turned into waits too long to represent.
pub const MIN_POST_RATE: f64 = 0.001;

/// Checks that a PostgreSQL `--database` URL parses, with an error that never shows its
/// password (the URL is shown redacted). SQLite URLs are checked when opened.
pub fn check_database_url(url: &str) -> anyhow::Result<()> {
    if url.starts_with("postgres:") || url.starts_with("postgresql:") {
        if let Err(e) = <sqlx::postgres::PgConnectOptions as std::str::FromStr>::from_str(url) {
            anyhow::bail!("bad database URL {}: {e}", redact(url));
        }
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;
    use std::sync::{Mutex, MutexGuard};

    /// Parsing reads the process environment: every test that parses holds this, so the
    /// variables one test sets are never seen by another.
    static ENV: Mutex<()> = Mutex::new(());

    fn env_lock() -> MutexGuard<'static, ()> {
        ENV.lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    #[test]
    fn flags_override_defaults() {
        let _env = env_lock();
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

    #[test]
    fn tokens_limits_and_backup_parse() {
        let _env = env_lock();
        let c = Config::try_parse_from([
            "glperf-server",
            "--submit-token",
            "aaaaaaaaaaaaaaaa1,bbbbbbbbbbbbbbbb2",
            "--submit-token",
            "cccccccccccccccc3",
            "--admin-token",
            "dddddddddddddddd4",
            "--post-rate",
            "0",
        ])
        .expect("parses");
        assert_eq!(c.submit_tokens.len(), 3);
        assert!(c.admin_token.is_some());
        assert!(!format!("{c:?}").contains("aaaaaaaaaaaaaaaa1"));
        assert_eq!(c.limits().expect("limits").post_rate, 0.0);
        assert!(Config::try_parse_from(["glperf-server", "--submit-token", "short"]).is_err());
        let bad =
            Config::try_parse_from(["glperf-server", "--request-timeout", "0"]).expect("parses");
        assert!(bad.limits().is_err());
        for tiny in ["1e-300", "0.0001", "-1", "NaN"] {
            let flag = format!("--post-rate={tiny}");
            let c = Config::try_parse_from(["glperf-server", flag.as_str()]).expect("parses");
            let err = c.limits().expect_err(tiny).to_string();
            assert!(err.contains("--post-rate"), "{err}");
        }
        let c = Config::try_parse_from(["glperf-server", "--post-rate", "0.001"]).expect("parses");
        assert_eq!(c.limits().expect("limits").post_rate, 0.001);

        let b = Config::try_parse_from([
            "glperf-server",
            "backup",
            "/tmp/copy.db",
            "--database",
            "sqlite://x.db",
        ])
        .expect("parses");
        assert!(
            matches!(b.command, Some(Command::Backup { ref file }) if file.ends_with("copy.db"))
        );
        assert_eq!(b.database, "sqlite://x.db");
    }

    #[test]
    fn a_rejected_token_is_never_echoed() {
        for args in [
            ["glperf-server", "--submit-token", "short-secret-x"],
            ["glperf-server", "--admin-token", "short-secret-x"],
            ["glperf-server", "--submit-token", "lab:short-secret-x"],
        ] {
            let err = Config::try_parse_from(args)
                .expect_err("too short")
                .to_string();
            assert!(err.contains("at least 16 characters"), "{err}");
            assert!(
                err.contains(&format!("invalid value for {}", args[1])),
                "{err}"
            );
            assert!(!err.contains("short-secret"), "{err}");
        }
        let c = Config::try_parse_from([
            "glperf-server",
            "--submit-token",
            "lab:submit-token-aaaaaaaa",
        ])
        .expect("parses");
        assert_eq!(c.submit_tokens[0].label(), "lab");
    }

    #[test]
    fn tokens_come_from_the_flags_and_the_tokens_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = dir.path().join("tokens");
        std::fs::write(&file, "# one per line\nfile:submit-token-ffffffff\n").expect("write");
        let c = Config::try_parse_from([
            "glperf-server",
            "--submit-token",
            "flag:submit-token-aaaaaaaa",
            "--submit-tokens-file",
            file.to_str().expect("utf-8"),
        ])
        .expect("parses");
        let labels: Vec<String> = c
            .all_submit_tokens()
            .expect("tokens")
            .iter()
            .map(|t| t.label().to_owned())
            .collect();
        assert_eq!(labels, ["flag", "file"]);
    }

    #[test]
    fn postgres_session_timeouts_have_defaults_and_refuse_nonsense() {
        let c = Config::try_parse_from(["glperf-server"]).expect("parses");
        assert_eq!(
            c.pg_timeouts().expect("defaults"),
            SessionTimeouts::default()
        );
        let c =
            Config::try_parse_from(["glperf-server", "--pg-lock-timeout", "0.25"]).expect("parses");
        assert_eq!(
            c.pg_timeouts().expect("timeouts").lock,
            Duration::from_millis(250)
        );
        for bad in ["0", "-1", "NaN"] {
            let flag = format!("--pg-statement-timeout={bad}");
            let c = Config::try_parse_from(["glperf-server", flag.as_str()]).expect("parses");
            let err = c.pg_timeouts().expect_err(bad).to_string();
            assert!(err.contains("--pg-statement-timeout"), "{err}");
        }
    }

    #[test]
    fn the_flags_defaults_are_the_limits_defaults() {
        let _env = env_lock();
        let c = Config::try_parse_from(["glperf-server"]).expect("parses");
        let limits = c.limits().expect("limits");
        assert_eq!(format!("{limits:?}"), format!("{:?}", Limits::default()));
    }

    #[test]
    fn limit_flags_parse_and_bad_values_are_refused() {
        let _env = env_lock();
        let c = Config::try_parse_from([
            "glperf-server",
            "--trusted-proxy",
            "10.0.0.0/8",
            "--trusted-proxy=192.0.2.1,2001:db8::7/48",
            "--proxy-header",
            "forwarded",
            "--max-connections",
            "10",
            "--max-connections-per-address",
            "2",
            "--max-in-flight-per-client",
            "3",
            "--max-uploads-in-flight",
            "4",
            "--body-timeout",
            "0.5",
            "--write-timeout",
            "1.5",
            "--auth-failure-rate",
            "0",
        ])
        .expect("parses");
        let l = c.limits().expect("limits");
        let nets: Vec<String> = l.proxies.nets.iter().map(ToString::to_string).collect();
        // Host bits are dropped: the network is what is trusted.
        assert_eq!(nets, ["10.0.0.0/8", "192.0.2.1/32", "2001:db8::/48"]);
        assert_eq!(l.proxies.header, ProxyHeader::Forwarded);
        assert_eq!(
            (
                l.max_connections,
                l.max_connections_per_address,
                l.max_in_flight_per_client,
                l.max_uploads_in_flight
            ),
            (10, 2, 3, 4)
        );
        assert_eq!(l.body_chunk_timeout, Duration::from_millis(500));
        assert_eq!(l.write_timeout, Duration::from_millis(1500));
        assert_eq!(l.auth_failure_rate, 0.0);
        let err = Config::try_parse_from(["glperf-server", "--trusted-proxy", "10.0.0.0/33"])
            .expect_err("bad prefix")
            .to_string();
        assert!(err.contains("not a CIDR network"), "{err}");
        assert!(Config::try_parse_from(["glperf-server", "--proxy-header", "x-real-ip"]).is_err());
        for bad in [
            ["--max-connections", "0"],
            ["--max-connections-per-address", "0"],
            ["--max-in-flight-per-client", "0"],
            ["--max-uploads-in-flight", "0"],
            ["--body-timeout", "0"],
            ["--write-timeout", "-1"],
            ["--auth-failure-rate", "1e-9"],
            ["--auth-failure-burst", "0.5"],
        ] {
            let flag = format!("{}={}", bad[0], bad[1]);
            let c = Config::try_parse_from(["glperf-server", flag.as_str()]).expect("parses");
            let err = c.limits().expect_err(bad[0]).to_string();
            assert!(err.contains(bad[0]), "{err}");
        }
    }

    #[test]
    fn every_limit_variable_parses_and_is_shown_in_help() {
        let _env = env_lock();
        let vars = [
            ("GLPERF_BODY_TIMEOUT", "2.5"),
            ("GLPERF_WRITE_TIMEOUT", "3"),
            ("GLPERF_MAX_UPLOADS_IN_FLIGHT", "7"),
            ("GLPERF_MAX_IN_FLIGHT_PER_CLIENT", "6"),
            ("GLPERF_MAX_CONNECTIONS", "99"),
            ("GLPERF_MAX_CONNECTIONS_PER_ADDRESS", "5"),
            ("GLPERF_AUTH_FAILURE_RATE", "0.5"),
            ("GLPERF_AUTH_FAILURE_BURST", "4"),
            ("GLPERF_TRUSTED_PROXIES", "10.0.0.0/8,2001:db8::1"),
            ("GLPERF_PROXY_HEADER", "forwarded"),
        ];
        for (name, value) in vars {
            std::env::set_var(name, value);
        }
        let parsed = Config::try_parse_from(["glperf-server"]);
        for (name, _) in vars {
            std::env::remove_var(name);
        }
        let l = parsed.expect("parses").limits().expect("limits");
        assert_eq!(l.body_chunk_timeout, Duration::from_millis(2500));
        assert_eq!(l.write_timeout, Duration::from_secs(3));
        assert_eq!(
            (
                l.max_uploads_in_flight,
                l.max_in_flight_per_client,
                l.max_connections,
                l.max_connections_per_address
            ),
            (7, 6, 99, 5)
        );
        assert_eq!((l.auth_failure_rate, l.auth_failure_burst), (0.5, 4.0));
        let nets: Vec<String> = l.proxies.nets.iter().map(ToString::to_string).collect();
        assert_eq!(nets, ["10.0.0.0/8", "2001:db8::1/128"]);
        assert_eq!(l.proxies.header, ProxyHeader::Forwarded);
        let help = Config::command().render_long_help().to_string();
        for (name, _) in vars {
            assert!(
                help.contains(&format!("env: {name}")),
                "{name} not in --help"
            );
        }
    }

    #[test]
    fn a_bad_postgres_url_never_shows_its_password() {
        for url in [
            "postgres://glperf:s3cret-pw@db:99999999/glperf",
            "postgres://glperf@db:not-a-port/glperf?password=s3cret-pw",
            "postgresql://glperf:s3cret-pw@db/glperf?sslmode=sometimes",
        ] {
            let err = format!("{:#}", check_database_url(url).expect_err(url));
            assert!(err.contains("bad database URL"), "{err}");
            assert!(!err.contains("s3cret"), "{err}");
        }
        assert!(check_database_url("postgres://glperf:s3cret-pw@db:5432/glperf").is_ok());
        assert!(check_database_url("sqlite://glperf.db").is_ok());
    }
}
