//! Exit codes (docs/design.md, "Fixed interfaces") and how a fatal error reaches the user.
//!
//! clap exits with 2 on a usage error, but 2 means "some scene failed" here, so usage errors
//! are mapped to [`EXIT_FATAL`] (`--help` and `--version` still exit 0).

/// Every scene was measured.
pub const EXIT_OK: u8 = 0;
/// Fatal: bad arguments, no OpenGL context, run refused by the server.
pub const EXIT_FATAL: u8 = 1;
/// Some scene failed (compile/link error, GL error); the others are still reported.
pub const EXIT_SCENE_FAILED: u8 = 2;

/// Prints a clap error (usage, help or version) and returns the exit code to use.
pub fn clap_exit(e: &clap::Error) -> u8 {
    let _ = e.print();
    if e.use_stderr() {
        EXIT_FATAL
    } else {
        EXIT_OK
    }
}

/// Prints a fatal error with its chain of causes.
pub fn report_fatal(e: &anyhow::Error) -> u8 {
    eprintln!("glperf-agent: error: {e:#}");
    EXIT_FATAL
}
