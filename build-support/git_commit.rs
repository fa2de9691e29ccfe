// Shared by `agent/build.rs` and `server/build.rs` (each `include!`s this file and calls
// `emit_git_commit()` from its `main`): sets `GLPERF_GIT_COMMIT` for `--version` to the first 12 hex digits of the commit being built, or
// `unknown` outside a git checkout (a source tarball, no `git` on PATH).
//
// A `GLPERF_GIT_COMMIT` already in the environment wins (a build from an exported tree can say
// where it came from). Otherwise the script re-runs only when HEAD moves: it watches `HEAD`,
// the branch file HEAD names (or the folder it will appear in) and `packed-refs`, not the
// work tree, so an ordinary edit-build cycle never re-runs it. That is also why there is no
// `-dirty` mark: it would be stale after the first edit.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .current_dir(dir)
        .args(args)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_owned();
    (!s.is_empty()).then_some(s)
}

/// The files whose change means HEAD may name another commit.
fn watched(dir: &Path) -> Vec<PathBuf> {
    let git_path = |p: &str| git(dir, &["rev-parse", "--git-path", p]).map(|p| dir.join(p));
    let mut files: Vec<PathBuf> = ["HEAD", "packed-refs"]
        .iter()
        .filter_map(|p| git_path(p))
        .collect();
    if let Some(branch) = git(dir, &["symbolic-ref", "-q", "HEAD"]).and_then(|r| git_path(&r)) {
        // A branch kept only in packed-refs has no file yet; its first commit creates one in
        // this folder.
        match branch.parent() {
            Some(parent) if !branch.exists() => files.push(parent.to_path_buf()),
            _ => files.push(branch),
        }
    }
    // A path that does not exist would make cargo re-run the script on every build.
    files.retain(|f| f.exists());
    files
}

fn commit(dir: &Path) -> String {
    println!("cargo:rerun-if-env-changed=GLPERF_GIT_COMMIT");
    if let Some(c) = std::env::var("GLPERF_GIT_COMMIT")
        .ok()
        .filter(|c| !c.trim().is_empty())
    {
        return c.trim().to_owned();
    }
    let Some(head) = git(dir, &["rev-parse", "--verify", "--quiet", "HEAD"]) else {
        return "unknown".to_owned();
    };
    for f in watched(dir) {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    match head.get(..12) {
        Some(short) if head.bytes().all(|b| b.is_ascii_hexdigit()) => short.to_owned(),
        _ => "unknown".to_owned(),
    }
}

/// Prints the `cargo:` lines. Without any rerun-if line cargo would re-run the script whenever
/// any file of the package changes; these keep it to the script itself and HEAD.
fn emit_git_commit() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../build-support/git_commit.rs");
    let dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    println!("cargo:rustc-env=GLPERF_GIT_COMMIT={}", commit(&dir));
}
