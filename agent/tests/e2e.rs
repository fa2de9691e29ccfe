//! The real binary on whatever EGL device this machine has (llvmpipe in CI): every scene renders,
//! the JSON it writes is a valid run, and a real server stores exactly that run.

mod common;

use std::process::Command;

use common::server::Server;
use glperf_shared::{Run, SceneStatus};

fn agent() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glperf-agent"));
    c.env_remove("GLPERF_SERVER").env_remove("GLPERF_SPOOL_DIR");
    // Tests never read or extend the user's history of results.
    c.env(
        "GLPERF_HISTORY",
        std::env::temp_dir().join(format!("glperf-test-history-{}.jsonl", std::process::id())),
    );
    c
}

/// `fps`, `frame_ms.mean` and `ci95_ms` describe one wall-clock estimate: the mean is exactly
/// 1000 / fps (a mean taken from another clock, e.g. the GPU timer's, would be off by the
/// clocks' difference), and the run records the clocks, the rounds and the bound.
fn one_estimate(s: &glperf_shared::SceneResult) {
    let f = s.frame_ms.expect("frame stats");
    assert!(
        (f.mean * s.fps / 1000.0 - 1.0).abs() < 1e-9,
        "scene {}: mean {} ms against 1000/fps {} ms ({})",
        s.scene,
        f.mean,
        1000.0 / s.fps,
        s.timing_source.as_str()
    );
    assert!((s.ci95_ms - s.rel_ci95 * f.mean).abs() <= 1e-9 * f.mean);
    let d = &s.diagnostics;
    assert!(d.rounds.is_some_and(|r| r >= 2), "scene {}: {d:?}", s.scene);
    let clocks = d.clocks.as_ref().expect("clock totals");
    assert!((clocks.wall_s - s.measured_s).abs() < 1e-9);
    assert!(d.bound.is_some(), "scene {}: no bound", s.scene);
    assert!(d.stationary.is_some() && d.drift_rel.is_some());
}

/// `effective_samples` recomputed from what the run reports: frames × naive variance of the
/// mean ÷ the variance the run's own interval implies (before the between-run part), clamped
/// to [1, N].
fn effective_samples_match(s: &glperf_shared::SceneResult) {
    let f = s.frame_ms.expect("frame stats");
    let n = s.frames as f64;
    let own = s
        .diagnostics
        .reruns
        .as_ref()
        .map_or(s.rel_ci95, |r| r.within_rel_ci95);
    let rounds = u64::from(s.diagnostics.rounds.expect("rounds"));
    let t = glperf_agent::measure::stats::t_975(rounds - 1);
    let reported_var = (own * f.mean / t).powi(2);
    let want = (f.stddev.powi(2) / reported_var).clamp(1.0, n);
    assert!(
        (s.effective_samples / want - 1.0).abs() < 1e-6,
        "scene {}: {} against {want}",
        s.scene,
        s.effective_samples
    );
}

#[test]
fn at_128_pixels_the_headline_clock_matches_the_wall_clock_and_max_time_lowers_min_time() {
    // llvmpipe's timer looked right in the warm-up at this size in some runs and not in
    // others (timer / wall 0.43-0.54 around the 0.5 the warm-up asks for): a software
    // rasterizer is now never timed by it, so every scene is finished frame by frame.
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run.json");
    let status = agent()
        .args(["--size", "128x128", "--max-time", "1", "--no-check"])
        .args(["--no-submit", "--quiet", "--output"])
        .arg(&out)
        .output()
        .expect("the agent runs");
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert_eq!(status.status.code(), Some(0), "stderr:\n{stderr}");
    let run: Run =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("output")).expect("a run");
    // --max-time 1 below the default --min-time 2: the minimum was lowered, not refused.
    assert_eq!(run.settings.min_time_s, 1.0);
    for s in &run.scenes {
        assert_eq!(
            s.status,
            SceneStatus::Ok,
            "scene {}: {:?}",
            s.scene,
            s.error
        );
        one_estimate(s);
        timer_label_is_earned(s);
        if glperf_agent::measure::history::is_software_renderer(&run.machine.gl_renderer) {
            let clocks = s.diagnostics.clocks.as_ref().expect("clocks");
            assert_eq!(s.timing_source, glperf_shared::TimingSource::CpuFinish);
            assert_eq!(clocks.gpu_s, None, "scene {}: a timer total", s.scene);
        }
    }
}

/// A result labelled `gpu_timer` has a timer total within the run's own interval of the wall
/// time (allowing each stretch's first submission, which no timer can see, at most all of
/// `submit_s`); a dropped timer never labels a result and leaves no total behind.
fn timer_label_is_earned(s: &glperf_shared::SceneResult) {
    let clocks = s.diagnostics.clocks.as_ref().expect("clocks");
    let own = s
        .diagnostics
        .reruns
        .as_ref()
        .map_or(s.rel_ci95, |r| r.within_rel_ci95);
    if s.timing_source == glperf_shared::TimingSource::GpuTimer {
        let gpu = clocks.gpu_s.expect("a labelled result has its timer total");
        assert!(
            (gpu - clocks.wall_s).abs() <= own * clocks.wall_s + clocks.submit_s,
            "scene {}: timer {gpu} s against wall {} s, interval ±{own}",
            s.scene,
            clocks.wall_s
        );
    }
    if clocks
        .note
        .as_deref()
        .is_some_and(|n| n.contains("dropped"))
    {
        assert_eq!(s.timing_source, glperf_shared::TimingSource::CpuFinish);
        assert_eq!(clocks.gpu_s, None, "scene {}", s.scene);
    }
}

#[test]
fn every_scene_measures_at_a_small_size_and_the_json_validates() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run.json");
    let status = agent()
        .args(["--size", "48x48", "--min-time", "0.3", "--max-time", "1"])
        .args(["--no-submit", "--quiet", "--output"])
        .arg(&out)
        .output()
        .expect("the agent runs");
    let stdout = String::from_utf8_lossy(&status.stdout);
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert_eq!(
        status.status.code(),
        Some(0),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );

    let text = std::fs::read_to_string(&out).expect("output written");
    let run: Run = serde_json::from_str(&text).expect("a run");
    glperf_shared::validate::validate(&run).expect("the run validates");
    // The file is the canonical body (what is POSTed), not a pretty-printed variant.
    assert_eq!(text, run.canonical_json());
    assert_eq!((run.settings.width, run.settings.height), (48, 48));
    assert_eq!(run.settings.max_time_s, 1.0);
    assert_eq!(
        run.scenes.iter().map(|s| s.scene).collect::<Vec<_>>(),
        glperf_shared::scenes::ids().collect::<Vec<_>>()
    );
    for s in &run.scenes {
        assert_eq!(
            s.status,
            SceneStatus::Ok,
            "scene {}: {:?}",
            s.scene,
            s.error
        );
        assert!(s.frames >= 4 && s.fps > 0.0, "scene {}", s.scene);
        assert!((s.fps - s.frames as f64 / s.measured_s).abs() < 1e-6 * s.fps);
        assert!(
            s.measured_s >= 0.3 && s.measured_s < 2.0,
            "scene {}: {}",
            s.scene,
            s.measured_s
        );
        let f = s.frame_ms.expect("frame stats");
        assert!(f.min <= f.p1 && f.p1 <= f.median && f.median <= f.p99 && f.p99 <= f.max);
        assert!(s.rel_ci95 > 0.0 && s.rel_ci95.is_finite());
        effective_samples_match(s);
        timer_label_is_earned(s);
        let last = s.error_vs_time.last().expect("error against time");
        assert!((last.t_s - s.measured_s).abs() < 1e-9);
        let image = s.image.as_ref().expect("image");
        assert_eq!(image.sha256.len(), 64);
        assert_eq!(image.nonfinite_pixels, 0, "scene {}", s.scene);
        one_estimate(s);
    }
    // The quick stability check is part of a default run.
    let check = run.check.as_ref().expect("the run carries the quick check");
    assert!(!check.cases.is_empty());
    assert!(stdout.contains("Stability check:"), "{stdout}");
    // The table went to stdout.
    assert!(stdout.contains("GL renderer:"), "{stdout}");
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.trim_end().ends_with(" ok"))
            .count(),
        5,
        "{stdout}"
    );
}

#[test]
fn an_unknown_scene_is_a_clear_fatal_error() {
    let out = agent()
        .args(["--scenes", "9", "--no-submit"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let range = format!("9 is not in 1..={}", glperf_shared::scenes::LAST_SCENE);
    assert!(stderr.contains(&range), "{stderr}");
}

#[test]
fn a_real_server_stores_exactly_the_run_written_to_output() {
    let server = Server::start();
    let url = server.url();
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run.json");
    let spool = dir.path().join("spool");
    let res = agent()
        .args([
            "--scenes",
            "2",
            "--size",
            "32x32",
            "--min-time",
            "0.2",
            "--max-time",
            "0.5",
        ])
        .args(["--no-check", "--quiet", "--server", &url, "--output"])
        .arg(&out)
        .arg("--spool-dir")
        .arg(&spool)
        .output()
        .expect("the agent runs");
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert_eq!(
        res.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let run: Run = serde_json::from_slice(&std::fs::read(&out).expect("output")).expect("run");
    assert!(run.check.is_none());
    let page = format!("{url}/runs/{}", run.id);
    assert!(stdout.contains(&format!("submitted: {page}")), "{stdout}");

    assert_eq!(server.stored_run(run.id).body_sha256(), run.body_sha256());
    // Acknowledged, so no run is left in the spool (its frames' folder may stay, empty).
    let left: Vec<_> = walk(&spool).into_iter().filter(|p| p.is_file()).collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn a_scene_that_does_not_compile_is_reported_and_the_others_still_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run.json");
    let res = agent()
        .args([
            "--scenes",
            "2,3",
            "--size",
            "32x32",
            "--min-time",
            "0.2",
            "--max-time",
            "0.4",
        ])
        .args([
            "--no-check",
            "--no-submit",
            "--quiet",
            "--force-compile-error",
            "2",
        ])
        .arg("--output")
        .arg(&out)
        .output()
        .expect("the agent runs");
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert_eq!(res.status.code(), Some(2), "{stdout}");
    let run: Run = serde_json::from_slice(&std::fs::read(&out).expect("output")).expect("run");
    glperf_shared::validate::validate(&run).expect("a run with a failed scene still validates");
    let (two, three) = (&run.scenes[0], &run.scenes[1]);
    assert_eq!(two.status, SceneStatus::CompileFailed);
    let log = two.error.as_deref().expect("the driver's log");
    assert!(log.contains("forced compile error"), "{log}");
    assert!(two.frame_ms.is_none() && two.image.is_none() && two.frames == 0);
    assert_eq!(three.status, SceneStatus::Ok);
    assert!(three.frames > 0);
    // The table shows the status and the first lines of the log under it.
    assert!(stdout.contains("scene 2 compile_failed:"), "{stdout}");
    assert!(stdout.contains("forced compile error"), "{stdout}");
}

/// Every path under `dir`, recursively (nothing when it does not exist).
fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        }
        out.push(p);
    }
    out
}
