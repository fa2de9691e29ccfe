//! `glperf-server --version` names the package version and the commit it was built from.

use std::process::Command;

#[test]
fn version_names_the_package_and_the_commit() {
    for flag in ["--version", "-V"] {
        let out = Command::new(env!("CARGO_BIN_EXE_glperf-server"))
            .arg(flag)
            .env_remove("DATABASE_URL")
            .output()
            .expect("the server runs");
        assert!(out.status.success(), "{flag}: {out:?}");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let line = stdout.trim();
        let commit = line
            .strip_prefix(&format!(
                "glperf-server {} (commit ",
                env!("CARGO_PKG_VERSION")
            ))
            .and_then(|r| r.strip_suffix(')'))
            .unwrap_or_else(|| panic!("{flag}: not `glperf-server VERSION (commit C)`: {line:?}"));
        assert!(
            commit == "unknown"
                || (commit.len() == 12 && commit.bytes().all(|b| b.is_ascii_hexdigit())),
            "{flag}: commit {commit:?}"
        );
        assert_eq!(
            line,
            format!("glperf-server {}", glperf_server::config::VERSION)
        );
    }
}
