//! The saved samples in `tests/samples/` pin the wire format: outside tools read these field
//! names (docs/design.md, "Fixed interfaces"), so renaming, dropping or adding a field must fail
//! here and be a deliberate protocol change (a new `schema_version` and a new sample).

use std::collections::BTreeSet;

use glperf_shared::scenes;
use glperf_shared::validate::validate;
use glperf_shared::{Run, SceneStatus, SCHEMA_VERSION};
use serde_json::Value;

const FULL: &str = include_str!("samples/run_v1.json");
const MINIMAL: &str = include_str!("samples/run_v1_minimal.json");
/// A real run recorded by `glperf-agent --no-submit --output` on llvmpipe at 700×700.
const RECORDED: &str = include_str!("samples/recorded_llvmpipe_700x700.json");

fn parse(text: &str) -> (Run, Value) {
    let run: Run = serde_json::from_str(text).expect("sample deserialises into Run");
    let value: Value = serde_json::from_str(text).expect("sample is JSON");
    (run, value)
}

#[test]
fn samples_round_trip_to_the_same_json() {
    for (name, text) in [
        ("run_v1.json", FULL),
        ("run_v1_minimal.json", MINIMAL),
        ("recorded_llvmpipe_700x700.json", RECORDED),
    ] {
        let (run, value) = parse(text);
        let back = serde_json::to_value(&run).expect("serialises");
        assert_eq!(back, value, "{name} changes when re-serialised");
        // And the canonical text parses back to the same run.
        let again: Run = serde_json::from_str(&run.canonical_json()).expect("canonical parses");
        assert_eq!(again, run, "{name}");
        assert_eq!(again.body_sha256(), run.body_sha256());
    }
}

#[test]
fn samples_validate() {
    for (name, text) in [
        ("run_v1.json", FULL),
        ("run_v1_minimal.json", MINIMAL),
        ("recorded_llvmpipe_700x700.json", RECORDED),
    ] {
        let (run, _) = parse(text);
        assert_eq!(run.schema_version, SCHEMA_VERSION, "{name}");
        if let Err(e) = validate(&run) {
            panic!("{name} does not validate: {e}");
        }
    }
}

#[test]
fn the_full_sample_covers_every_part_of_the_format() {
    let (run, _) = parse(FULL);
    let ids: Vec<u8> = run.scenes.iter().map(|s| s.scene).collect();
    assert_eq!(ids, scenes::ids().collect::<Vec<_>>());
    assert_eq!(
        run.scenes
            .iter()
            .filter(|s| s.status == SceneStatus::CompileFailed)
            .count(),
        1
    );
    assert!(run.check.as_ref().is_some_and(|c| !c.cases.is_empty()));
    assert!(run.quality.as_ref().is_some_and(|q| !q.points.is_empty()));
    let (minimal, _) = parse(MINIMAL);
    assert!(minimal.check.is_none() && minimal.quality.is_none());
}

fn keys(v: &Value) -> BTreeSet<&str> {
    v.as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect()
}

fn set<'a>(names: &[&'a str]) -> BTreeSet<&'a str> {
    names.iter().copied().collect()
}

/// The elements of a JSON array; `what` names it when it is not one.
fn array<'a>(v: &'a Value, what: &str) -> &'a [Value] {
    v.as_array()
        .unwrap_or_else(|| panic!("{what} is not an array"))
}

const RUN_KEYS: &[&str] = &[
    "schema_version",
    "id",
    "agent_version",
    "suite_version",
    "started_at",
    "machine",
    "settings",
    "scenes",
];
const MACHINE_KEYS: &[&str] = &[
    "gl_vendor",
    "gl_renderer",
    "gl_version",
    "glsl_version",
    "context",
    "os",
    "kernel",
    "cpu",
    "cpu_cores",
    "memory_mb",
];
/// `machine.gpu`: optional (absent in runs of older agents and the minimal sample), and each of
/// its fields is left out when the agent had no answer; the full sample has them all.
const GPU_KEYS: &[&str] = &[
    "pci_vendor_id",
    "pci_device_id",
    "pci_revision",
    "vram_mb",
    "max_core_clock_mhz",
    "max_gl_version",
    "max_glsl_version",
];
const SETTINGS_KEYS: &[&str] = &[
    "width",
    "height",
    "target_rel_error",
    "min_time_s",
    "max_time_s",
];
const SCENE_KEYS: &[&str] = &[
    "scene",
    "status",
    "error",
    "frames",
    "measured_s",
    "fps",
    "timing_source",
    "frame_ms",
    "ci95_ms",
    "rel_ci95",
    "effective_samples",
    "fps_1pct_low",
    "compile_ms",
    "error_vs_time",
    "image",
];
const FRAME_MS_KEYS: &[&str] = &["mean", "median", "p1", "p99", "min", "max", "stddev"];
const ERROR_POINT_KEYS: &[&str] = &["t_s", "frames", "mean_ms", "rel_ci95"];
const IMAGE_KEYS: &[&str] = &["sha256", "nonfinite_pixels"];
const CHECK_KEYS: &[&str] = &["passed", "cases"];
const CASE_KEYS: &[&str] = &[
    "case",
    "scene",
    "width",
    "height",
    "nonfinite_pixels",
    "out_of_range_pixels",
    "max_offset_texels",
    "max_iterations",
    "passed",
];
const QUALITY_KEYS: &[&str] = &["width", "height", "reference", "points"];
const POINT_KEYS: &[&str] = &[
    "scene",
    "technique",
    "layers",
    "rmse",
    "psnr_db",
    "ssim",
    "gpu_ms",
];

/// Checks the key set of every object in a serialised run.
fn assert_key_sets(v: &Value, with_reports: bool) {
    let mut run_keys = set(RUN_KEYS);
    if with_reports {
        run_keys.extend(["check", "quality"]);
    }
    assert_eq!(keys(v), run_keys, "run");
    let mut machine_keys = set(MACHINE_KEYS);
    if with_reports {
        machine_keys.insert("gpu");
        assert_eq!(keys(&v["machine"]["gpu"]), set(GPU_KEYS), "machine.gpu");
    }
    assert_eq!(keys(&v["machine"]), machine_keys, "machine");
    assert_eq!(keys(&v["settings"]), set(SETTINGS_KEYS), "settings");
    let scenes = array(&v["scenes"], "scenes");
    for (i, s) in scenes.iter().enumerate() {
        assert_eq!(keys(s), set(SCENE_KEYS), "scenes[{i}]");
        if !s["frame_ms"].is_null() {
            assert_eq!(
                keys(&s["frame_ms"]),
                set(FRAME_MS_KEYS),
                "scenes[{i}].frame_ms"
            );
        }
        if !s["image"].is_null() {
            assert_eq!(keys(&s["image"]), set(IMAGE_KEYS), "scenes[{i}].image");
        }
        for (j, p) in array(&s["error_vs_time"], "error_vs_time")
            .iter()
            .enumerate()
        {
            assert_eq!(
                keys(p),
                set(ERROR_POINT_KEYS),
                "scenes[{i}].error_vs_time[{j}]"
            );
        }
    }
    if with_reports {
        assert_eq!(keys(&v["check"]), set(CHECK_KEYS), "check");
        for (i, c) in array(&v["check"]["cases"], "check.cases")
            .iter()
            .enumerate()
        {
            // `detail` is optional and left out when absent.
            let mut expected = set(CASE_KEYS);
            if c.get("detail").is_some() {
                expected.insert("detail");
            }
            assert_eq!(keys(c), expected, "check.cases[{i}]");
        }
        assert_eq!(keys(&v["quality"]), set(QUALITY_KEYS), "quality");
        for (i, p) in array(&v["quality"]["points"], "quality.points")
            .iter()
            .enumerate()
        {
            assert_eq!(keys(p), set(POINT_KEYS), "quality.points[{i}]");
        }
    }
}

#[test]
fn every_object_has_exactly_the_expected_keys() {
    // On what the types *write*, so a renamed or added field in run.rs fails here even though
    // the sample text itself did not change.
    let (full, full_value) = parse(FULL);
    assert_key_sets(&serde_json::to_value(&full).expect("serialises"), true);
    assert_key_sets(&full_value, true);
    let (minimal, minimal_value) = parse(MINIMAL);
    assert_key_sets(&serde_json::to_value(&minimal).expect("serialises"), false);
    assert_key_sets(&minimal_value, false);

    // The sample exercises both forms of the optional `detail` and of nullable fields.
    let cases = array(&full_value["check"]["cases"], "check.cases");
    assert!(cases.iter().any(|c| c.get("detail").is_some()));
    assert!(cases.iter().any(|c| c.get("detail").is_none()));
    let scenes = array(&full_value["scenes"], "scenes");
    assert!(scenes
        .iter()
        .any(|s| s["frame_ms"].is_null() && s["image"].is_null()));
    let points = array(&full_value["quality"]["points"], "quality.points");
    assert!(points.iter().any(|p| p["layers"].is_null()));
}

#[test]
fn enum_spellings_are_fixed() {
    let (full, value) = parse(FULL);
    let statuses: BTreeSet<&str> = array(&value["scenes"], "scenes")
        .iter()
        .filter_map(|s| s["status"].as_str())
        .collect();
    assert_eq!(statuses, set(&["ok", "compile_failed"]));
    assert_eq!(
        serde_json::to_value(SceneStatus::Failed).expect("serialises"),
        "failed"
    );
    for s in &full.scenes {
        assert_eq!(
            serde_json::to_value(s.timing_source).expect("serialises"),
            s.timing_source.as_str()
        );
        assert_eq!(
            serde_json::to_value(s.status).expect("serialises"),
            s.status.as_str()
        );
    }
    let (minimal, _) = parse(MINIMAL);
    assert_eq!(minimal.scenes[0].timing_source.as_str(), "cpu_finish");
}

#[test]
fn unknown_fields_are_ignored_for_forward_compatibility() {
    let mut value: Value = serde_json::from_str(MINIMAL).expect("JSON");
    value["added_by_a_newer_agent"] = Value::from(1);
    value["scenes"][0]["also_new"] = Value::from("x");
    let run: Run = serde_json::from_value(value).expect("still parses");
    let (minimal, _) = parse(MINIMAL);
    assert_eq!(run, minimal);
}

#[test]
fn the_recorded_run_is_a_complete_measured_run() {
    let (run, _) = parse(RECORDED);
    assert!(run.machine.gl_renderer.starts_with("llvmpipe"));
    assert_eq!((run.settings.width, run.settings.height), (700, 700));
    let ids: Vec<u8> = run.scenes.iter().map(|s| s.scene).collect();
    assert_eq!(ids, scenes::ids().collect::<Vec<_>>());
    for s in &run.scenes {
        assert_eq!(s.status, SceneStatus::Ok, "scene {}", s.scene);
        assert!(
            s.frames > 0 && !s.error_vs_time.is_empty(),
            "scene {}",
            s.scene
        );
        // fps is frames over measured wall time, never an average of per-frame FPS.
        let fps = s.frames as f64 / s.measured_s;
        assert!((s.fps - fps).abs() <= 1e-9 * fps, "scene {}", s.scene);
    }
    assert!(run.check.as_ref().is_some_and(|c| c.passed));
}

#[test]
fn gpu_facts_are_optional_field_by_field() {
    // Old runs (and old agents) have no machine.gpu: it parses as None and stays absent.
    let (minimal, _) = parse(MINIMAL);
    assert!(minimal.machine.gpu.is_none());
    let (recorded, _) = parse(RECORDED);
    assert!(recorded.machine.gpu.is_none());
    // The full sample's facts, as the thesis listed them.
    let (full, _) = parse(FULL);
    let g = full.machine.gpu.expect("the full sample has machine.gpu");
    assert_eq!(
        (g.pci_vendor_id, g.pci_device_id),
        (Some(0x10de), Some(0x06c0))
    );
    assert_eq!(g.max_gl_version.as_deref(), Some("4.6"));
    assert_eq!(g.max_glsl_version.as_deref(), Some("4.60"));
    // A run with only some facts (llvmpipe: no PCI device) writes only those.
    let mut value: Value = serde_json::from_str(MINIMAL).expect("JSON");
    value["machine"]["gpu"] =
        serde_json::json!({"max_gl_version": "4.5", "max_glsl_version": "4.50"});
    let run: Run = serde_json::from_value(value.clone()).expect("parses");
    let gpu = run.machine.gpu.as_ref().expect("gpu");
    assert_eq!(gpu.vram_mb, None);
    let back = serde_json::to_value(&run).expect("serialises");
    assert_eq!(back["machine"]["gpu"], value["machine"]["gpu"]);
    assert_eq!(
        keys(&back["machine"]["gpu"]),
        set(&["max_gl_version", "max_glsl_version"])
    );
    if let Err(e) = validate(&run) {
        panic!("partial facts do not validate: {e}");
    }
}
