//! Developer tasks, run as `cargo xtask <task>` (an alias in `.cargo/config.toml`).
//!
//! `demo` is the one-command tour for a new user: it builds everything in release mode, starts
//! `glperf-server` on its embedded SQLite default, runs `glperf-agent` once against it and leaves
//! the results page up until Ctrl-C. `dist` builds the release packages ([`dist`]).

mod dist;

use anyhow::{bail, Context, Result};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const USAGE: &str = "\
usage: cargo xtask <task>

tasks:
  dist [--no-build]
        build in release mode and write to target/dist/ the Debian packages
        glperf-agent_VERSION-1_ARCH.deb and glperf-server_VERSION-1_ARCH.deb,
        a .tar.gz of each binary (with README and licences) and SHA256SUMS.
        Needs dpkg-deb, dpkg-shlibdeps (dpkg-dev), objcopy, tar and gzip.
        --no-build packages the release binaries already in target/release/.
  demo [--listen ADDR] [--database URL] [AGENT FLAGS...]
        build in release mode, start glperf-server (default 127.0.0.1:8080,
        sqlite://glperf.db), run glperf-agent once against it, keep the server
        running until Ctrl-C. Flags after the known ones go to the agent,
        e.g. `cargo xtask demo --size 350x350 --max-time 5`.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("demo") => demo(&args[1..]),
        Some("dist") => {
            let root = workspace_root();
            dist::dist(&args[1..], &root, &target_dir(&root))
        }
        Some("-h" | "--help" | "help") | None => {
            println!("{USAGE}");
            Ok(())
        }
        Some(other) => Err(anyhow::anyhow!("unknown task `{other}`\n\n{USAGE}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The demo's server, where the signal handler can reach it.
static SERVER: Mutex<Option<Child>> = Mutex::new(None);

/// Kills the server when the demo ends, however it ends: returning or failing (drop), or a
/// SIGINT, SIGTERM or SIGHUP sent to xtask alone (the handler [`demo`] installs), which would
/// otherwise leave the server running on its own.
struct Server;

impl Server {
    fn start(cmd: &mut Command) -> Result<Server> {
        let child = cmd.spawn().context("starting glperf-server")?;
        *lock_server() = Some(child);
        Ok(Server)
    }

    /// Until the server exits (Ctrl-C in the terminal reaches it too) or a signal stops it.
    fn wait(&self) {
        loop {
            match lock_server().as_mut().map(Child::try_wait) {
                Some(Ok(None)) => {}
                _ => return,
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        stop_server();
    }
}

fn lock_server() -> std::sync::MutexGuard<'static, Option<Child>> {
    SERVER
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn stop_server() {
    if let Some(mut child) = lock_server().take() {
        let _ = child.kill();
        let _ = child.wait();
    }
}

fn demo(args: &[String]) -> Result<()> {
    let mut listen = "127.0.0.1:8080".to_string();
    let mut database = "sqlite://glperf.db".to_string();
    let mut agent_args = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--listen" => listen = it.next().context("--listen needs ADDR")?.clone(),
            "--database" => database = it.next().context("--database needs URL")?.clone(),
            _ => agent_args.push(a.clone()),
        }
    }
    let addr: SocketAddr = listen
        .parse()
        .with_context(|| format!("--listen `{listen}` is not an address like 127.0.0.1:8080"))?;

    check_egl();
    let root = workspace_root();
    println!("==> building glperf-server and glperf-agent (release)");
    let status = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args([
            "build",
            "--release",
            "-p",
            "glperf-server",
            "-p",
            "glperf-agent",
        ])
        .status()
        .context("running cargo build")?;
    if !status.success() {
        bail!("cargo build failed");
    }
    let bin = target_dir(&root).join("release");

    if TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok() {
        bail!("something already listens on {addr}; pass --listen 127.0.0.1:PORT");
    }
    println!("==> starting glperf-server on http://{addr} ({database})");
    ctrlc::set_handler(|| {
        stop_server();
        std::process::exit(130);
    })
    .context("installing the signal handler")?;
    let server = Server::start(
        Command::new(bin.join("glperf-server"))
            .current_dir(&root)
            .args(["--listen", &listen, "--database", &database]),
    )?;
    wait_for_port(addr, Duration::from_secs(30))?;

    let url = format!("http://{addr}");
    println!(
        "==> running glperf-agent --server {url} {}",
        agent_args.join(" ")
    );
    let status = Command::new(bin.join("glperf-agent"))
        .current_dir(&root)
        .arg("--server")
        .arg(&url)
        .args(&agent_args)
        .status()
        .context("starting glperf-agent")?;
    match status.code() {
        Some(0) => println!("==> agent finished: every scene measured"),
        Some(2) => println!("==> agent finished: some scenes failed (see its table)"),
        _ => println!("==> agent failed ({status}); the server stays up anyway"),
    }
    println!("\n    results: {url}/\n    press Ctrl-C to stop the server\n");
    // The server child shares our process group, so Ctrl-C reaches it too; wait for it.
    server.wait();
    Ok(())
}

/// Warns early, with the package names, when Mesa's EGL is missing: the agent needs it.
fn check_egl() {
    let found = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
    ]
    .iter()
    .any(|d| Path::new(d).join("libEGL.so.1").exists());
    if !found {
        eprintln!(
            "warning: libEGL.so.1 not found; the agent renders through EGL. On Debian/Ubuntu:\n  \
             sudo apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri"
        );
    }
}

fn wait_for_port(addr: SocketAddr, limit: Duration) -> Result<()> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    bail!("glperf-server did not start listening on {addr} within {limit:?}")
}

/// Where cargo puts what it builds: `CARGO_TARGET_DIR` when the user set one (relative to the
/// workspace, as cargo reads it), else `target/`.
fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map_or_else(|| root.join("target"), |t| root.join(t))
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}
