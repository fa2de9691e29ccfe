//! `glperf-server [--listen ADDR] [--database URL] ...` and `glperf-server backup FILE`: see
//! [`glperf_server::config::Config`].

use anyhow::Context;
use clap::Parser;
use glperf_server::config::{Command, Config, LogFormat, VERSION};
use glperf_server::db::postgres::redact;
use glperf_server::{auth, serve_with, AppState, Options};
use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let config = Config::parse();
    // Before anything opens it: a URL that does not parse is named without its password.
    glperf_server::config::check_database_url(&config.database)?;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let logs = tracing_subscriber::fmt().with_env_filter(filter);
    match config.log_format {
        LogFormat::Json => logs.json().init(),
        LogFormat::Text => logs.with_ansi(std::io::stdout().is_terminal()).init(),
    }

    if let Some(Command::Backup { file }) = &config.command {
        // Read-only: the source is never created or migrated (see db::backup).
        glperf_server::db::backup::backup(&config.database, file).await?;
        tracing::info!(file = %file.display(), "backup written");
        return Ok(());
    }

    glperf_server::pci_ids::install(&config.pci_ids);
    let options = Options {
        tokens: auth::Tokens {
            submit: config.all_submit_tokens()?,
            admin: config.admin_token.clone(),
        },
        limits: config.limits()?,
    };
    let db = glperf_server::db::open_database_with(&config.database, config.pg_timeouts()?).await?;
    let listener = tokio::net::TcpListener::bind(&config.listen)
        .await
        .with_context(|| format!("cannot listen on {}", config.listen))?;
    tracing::info!(
        version = VERSION,
        addr = %listener.local_addr()?,
        database = %redact(&config.database),
        submit_tokens = options.tokens.submit.len(),
        admin_token = options.tokens.admin.is_some(),
        "listening"
    );

    serve_with(
        listener,
        AppState { db: db.clone() },
        options,
        shutdown_signal(),
    )
    .await?;
    // Closing the pool checkpoints SQLite's WAL into the main file.
    db.close().await;
    tracing::info!("stopped");
    Ok(())
}

/// Resolves on Ctrl-C or SIGTERM (what `docker stop` and systemd send).
async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "cannot listen for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
    tracing::info!("shutting down");
}
