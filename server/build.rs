//! Rebuilds the server when a migration is added or changed: `sqlx::migrate!` embeds the
//! `migrations/` folders at compile time, and cargo does not watch them otherwise. Also sets
//! `GLPERF_GIT_COMMIT` for `--version` (`build-support/git_commit.rs`).

include!("../build-support/git_commit.rs");

fn main() {
    println!("cargo:rerun-if-changed=../migrations");
    emit_git_commit();
}
