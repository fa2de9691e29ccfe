//! The command line of the real binary: bad input is a clear message and exit status 1
//! (clap's own usage status 2 would mean "a scene failed" here); --help exits 0.

use std::process::Command;

fn agent(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_glperf-agent"))
        .args(args)
        .env_remove("GLPERF_SERVER")
        .env_remove("GLPERF_SPOOL_DIR")
        .output()
        .expect("the agent runs");
    (
        out.status.code().expect("exited"),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_values_exit_1_with_a_message() {
    let last = glperf_shared::scenes::LAST_SCENE;
    let past = (last + 2).to_string();
    let past_msg = format!("{past} is not in 1..={last}");
    let cases: &[(&[&str], &str)] = &[
        (
            &["--size", "0x5"],
            "each side must be 1 to 16384 pixels, got 0",
        ),
        (&["--size", "700"], "is not WIDTHxHEIGHT"),
        (&["--scenes", &past], &past_msg),
        (&["--scenes", "1,x"], "invalid value 'x'"),
        (
            &["--target-error", "-1"],
            "must be a fraction between 0 and 1",
        ),
        (&["--min-time", "-3"], "must be 0 to 3600 seconds"),
        (&["--max-time", "0"], "--max-time must be greater than 0"),
        (&["--bogus"], "unexpected argument '--bogus'"),
        (&["--size", "8x8", "upload"], "cannot be used with"),
    ];
    for (args, needle) in cases {
        let (code, stdout, stderr) = agent(args);
        assert_eq!(code, 1, "{args:?}: stdout {stdout:?} stderr {stderr:?}");
        assert!(
            stderr.contains(needle),
            "{args:?}: {needle:?} not in {stderr:?}"
        );
    }
}

#[test]
fn help_and_version_exit_0_and_help_shows_the_defaults() {
    let (code, stdout, _) = agent(&["--help"]);
    assert_eq!(code, 0);
    let scenes = format!("[default: {}]", glperf_shared::scenes::default_scene_list());
    for needle in [
        "--server <URL>",
        "[default: http://127.0.0.1:8080]",
        "[default: 700x700]",
        &scenes,
        "[default: 0.01]",
        "--min-time <S>",
        "[default: 2]",
        "[default: 20]",
        "--no-submit",
        "--output <FILE>",
        "--spool-dir <DIR>",
        "--list-devices",
        "--no-check",
        "--quality",
        "upload",
        "check",
        "Exit status: 0 every scene measured; 2 some scene failed",
    ] {
        assert!(
            stdout.contains(needle),
            "{needle:?} not in --help:\n{stdout}"
        );
    }
    for flag in ["--version", "-V"] {
        let (code, stdout, _) = agent(&[flag]);
        assert_eq!(code, 0, "{flag}");
        check_version_line(stdout.trim());
    }
}

/// `glperf-agent 0.1.0 (commit 0123456789ab, suite 0123456789abcdef)`: the package version,
/// 12 hex digits of the commit (or `unknown` when built outside a git checkout) and the suite.
fn check_version_line(line: &str) {
    let hex = |s: &str, n: usize| s.len() == n && s.bytes().all(|b| b.is_ascii_hexdigit());
    let rest = line
        .strip_prefix(&format!(
            "glperf-agent {} (commit ",
            env!("CARGO_PKG_VERSION")
        ))
        .unwrap_or_else(|| panic!("no name and version in {line:?}"));
    let (commit, rest) = rest
        .split_once(", suite ")
        .unwrap_or_else(|| panic!("no suite in {line:?}"));
    assert!(commit == "unknown" || hex(commit, 12), "commit {commit:?}");
    let suite = rest
        .strip_suffix(')')
        .unwrap_or_else(|| panic!("no `)` in {line:?}"));
    assert!(hex(suite, 16), "suite {suite:?}");
    assert_eq!(suite, glperf_agent::scene::suite_version());
}

#[test]
fn upload_with_an_empty_spool_sends_nothing_and_succeeds() {
    let dir = tempfile::tempdir().expect("tempdir");
    let spool = dir.path().join("spool");
    let spool = spool.to_str().expect("utf-8 path");
    // Nothing listens on port 9 of localhost (discard), and nothing needs to be sent.
    let (code, stdout, stderr) = agent(&[
        "upload",
        "--server",
        "http://127.0.0.1:9",
        "--spool-dir",
        spool,
    ]);
    assert_eq!(code, 0, "{stdout} {stderr}");
    assert!(stdout.contains("0 sent, 0 rejected, 0 kept"), "{stdout}");
}

/// `compile_ms` is a cold compile: the agent turns Mesa's on-disk shader cache off unless the
/// user set `MESA_SHADER_CACHE_DISABLE`, so a check leaves an empty cache folder empty; with
/// the variable set to `false` by the user, Mesa fills it.
#[test]
fn the_shader_disk_cache_is_off_unless_the_user_set_it() {
    let check = |cache_off: Option<&str>| {
        let dir = tempfile::tempdir().expect("temp dir");
        let cache = dir.path().join("cache");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_glperf-agent"));
        cmd.args(["check", "--scenes", "2", "--size", "4x4", "--no-large"])
            .env_remove("MESA_SHADER_CACHE_DISABLE")
            .env_remove("__GL_SHADER_DISK_CACHE")
            .env("XDG_CACHE_HOME", &cache)
            .env("HOME", dir.path());
        if let Some(v) = cache_off {
            cmd.env("MESA_SHADER_CACHE_DISABLE", v);
        }
        let out = cmd.output().expect("the agent runs");
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let files = std::fs::read_dir(&cache).map_or(0, |d| d.count());
        (stdout, files)
    };
    let (stdout, files) = check(None);
    assert_eq!(files, 0, "the shader cache was written:\n{stdout}");
    if stdout.lines().next().is_some_and(|l| l.contains("Mesa")) {
        let (_, files) = check(Some("false"));
        assert!(
            files > 0,
            "Mesa wrote no cache with MESA_SHADER_CACHE_DISABLE=false"
        );
    }
}
