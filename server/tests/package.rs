//! What the Debian package (`cargo xtask dist`, `packaging/`) relies on: `--version` names the
//! package version and the commit, and `packaging/server.env` documents every flag's variable.

use clap::CommandFactory;
use glperf_server::config::Config;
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

/// Each variable of `server.env` is one `VAR=value` line, commented out (`#VAR=DEFAULT`, the
/// built-in default, or `#VAR=` where there is none) or set (then its comment names the
/// built-in default), under a comment that starts with the flag.
#[test]
fn server_env_documents_every_flag_with_its_default() {
    let env_file = include_str!("../../packaging/server.env");
    let paragraphs: Vec<Vec<&str>> = env_file
        .split("\n\n")
        .map(|p| p.lines().collect())
        .collect();
    let mut documented = vec!["RUST_LOG".to_owned()];
    for arg in Config::command().get_arguments() {
        let Some(var) = arg.get_env().and_then(|v| v.to_str()) else {
            continue;
        };
        let flag = format!("--{}", arg.get_long().expect("a long flag"));
        let default: Vec<String> = arg
            .get_default_values()
            .iter()
            .map(|v| v.to_string_lossy().into_owned())
            .collect();
        let default = default.join(",");
        let para = paragraphs
            .iter()
            .find(|p| {
                p.iter()
                    .any(|l| l.trim_start_matches('#').starts_with(&format!("{var}=")))
            })
            .unwrap_or_else(|| panic!("{var} ({flag}) is not in packaging/server.env"));
        assert!(
            para[0].starts_with(&format!("# {flag}: ")),
            "{var}: its comment should start with `# {flag}: `"
        );
        let line = para.last().expect("a line");
        // The comment as one line of words.
        let text = para[..para.len() - 1]
            .iter()
            .map(|l| l.trim_start_matches('#').trim())
            .collect::<Vec<_>>()
            .join(" ");
        if let Some(value) = line.strip_prefix('#') {
            assert_eq!(
                value,
                format!("{var}={default}"),
                "{var}: a commented-out line shows the built-in default"
            );
            if !default.is_empty() {
                assert!(text.contains(&format!("Default {default}.")), "{var}");
            } else {
                assert!(text.contains("Default: none"), "{var}");
            }
        } else {
            let value = line
                .strip_prefix(&format!("{var}="))
                .unwrap_or_else(|| panic!("{var}: the variable ends its paragraph"));
            assert!(
                value == default || text.contains(&format!("built-in default is {default}")),
                "{var}: set to something else, so the comment names the built-in default \
                 ({default})"
            );
        }
        documented.push(var.to_owned());
    }
    // And nothing else: every variable the file sets or shows is one the server reads.
    for line in env_file.lines() {
        let line = line.trim_start_matches('#');
        if let Some((var, _)) = line.split_once('=') {
            if !var.is_empty() && var.bytes().all(|b| b.is_ascii_uppercase() || b == b'_') {
                assert!(
                    documented.iter().any(|d| d == var),
                    "{var} in server.env is no flag's variable"
                );
            }
        }
    }
}
