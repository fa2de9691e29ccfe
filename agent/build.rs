//! Sets `GLPERF_GIT_COMMIT` for `--version` (`build-support/git_commit.rs`).

include!("../build-support/git_commit.rs");

fn main() {
    emit_git_commit();
}
