//! The constraints validation enforces, written into the OpenAPI document's schemas of the run
//! (lengths, ranges, list sizes, patterns), from the same constants `glperf_shared::validate`
//! checks against, so the document cannot drift from the server.
//!
//! The document is never stricter than the server: whatever it forbids, the server rejects (a
//! client or fuzzer that breaks a stated rule always gets a 4xx). The server checks a few more
//! things that a JSON Schema cannot say (statistics in order, scene ids unique, `started_at`
//! between 2000 and a day from now, pixel counts within the frame, a scene that is not `ok`
//! says why, byte lengths of logs); those are listed in the descriptions and answered 422.

use glperf_shared::validate::{
    GL_VERSION_PATTERN, MAX_CORE_CLOCK_MHZ, MAX_CPU_CORES, MAX_DRIFT_REL, MAX_ERROR_LOG_BYTES,
    MAX_ERROR_POINTS, MAX_FRAME_MS, MAX_GL_STRING, MAX_ITERATIONS, MAX_LAYERS, MAX_MEMORY_MB,
    MAX_PCI_ID, MAX_PCI_REVISION, MAX_PREVIOUS_RUNS, MAX_REL, MAX_REPORT_ITEMS, MAX_SHORT_STRING,
    MAX_SIZE, MAX_SUITE_VERSION, MAX_TIME_S, MAX_VRAM_MB,
};
use glperf_shared::SCHEMA_VERSION;
use utoipa::openapi::schema::{Object, Schema};
use utoipa::openapi::{OpenApi, RefOr};
use utoipa::Number;

/// No control character (Unicode category Cc, what `char::is_control` tests) anywhere.
const NO_CONTROL: &str = r"^[^\u0000-\u001F\u007F-\u009F]*$";
/// The same, and at least one character that is not white space.
const NOT_BLANK: &str = r"^[^\u0000-\u001F\u007F-\u009F]*[^\s\u0000-\u001F\u007F-\u009F][^\u0000-\u001F\u007F-\u009F]*$";

/// What one field must satisfy.
enum Rule {
    /// A one-line string of at most this many characters; `true`: also not blank.
    Line(usize, bool),
    /// A text of at most this many bytes: stated as that many characters, which it may not
    /// exceed either (a character is at least one byte).
    Log(usize),
    /// A number in [min, max] (either bound optional); `exclusive_min`: (min, max].
    Range {
        min: Option<f64>,
        max: Option<f64>,
        exclusive_min: bool,
    },
    /// An integer in [min, max].
    Int { min: i64, max: i64 },
    /// A list of at most (at least) this many items.
    Items { min: usize, max: usize },
    /// A string matching this pattern.
    Pattern(&'static str),
}

fn at_least(min: f64) -> Rule {
    Rule::Range {
        min: Some(min),
        max: None,
        exclusive_min: false,
    }
}

/// Every rule, by schema and property.
fn rules() -> Vec<(&'static str, &'static str, Rule)> {
    let gl = || Rule::Line(MAX_GL_STRING, true);
    let short = || Rule::Line(MAX_SHORT_STRING, false);
    let rel = || Rule::Range {
        min: Some(0.0),
        max: Some(MAX_REL),
        exclusive_min: false,
    };
    let size = || Rule::Int {
        min: 1,
        max: i64::from(MAX_SIZE),
    };
    let last = i64::from(glperf_shared::scenes::LAST_SCENE);
    let scene = || Rule::Int { min: 1, max: last };
    let non_negative = || at_least(0.0);
    let schema_version = i64::from(SCHEMA_VERSION);
    vec![
        (
            "Run",
            "schema_version",
            Rule::Int {
                min: schema_version,
                max: schema_version,
            },
        ),
        ("Run", "agent_version", Rule::Line(MAX_SHORT_STRING, true)),
        ("Run", "suite_version", Rule::Line(MAX_SUITE_VERSION, true)),
        (
            "Run",
            "scenes",
            Rule::Items {
                min: 1,
                max: glperf_shared::scenes::SCENE_COUNT,
            },
        ),
        ("Machine", "gl_vendor", gl()),
        ("Machine", "gl_renderer", gl()),
        ("Machine", "gl_version", gl()),
        ("Machine", "glsl_version", Rule::Line(MAX_GL_STRING, false)),
        ("Machine", "context", short()),
        ("Machine", "os", short()),
        ("Machine", "kernel", short()),
        ("Machine", "cpu", short()),
        (
            "Machine",
            "cpu_cores",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_CPU_CORES),
            },
        ),
        (
            "Machine",
            "memory_mb",
            Rule::Int {
                min: 0,
                max: MAX_MEMORY_MB as i64,
            },
        ),
        (
            "GpuFacts",
            "pci_vendor_id",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_PCI_ID),
            },
        ),
        (
            "GpuFacts",
            "pci_device_id",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_PCI_ID),
            },
        ),
        (
            "GpuFacts",
            "pci_revision",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_PCI_REVISION),
            },
        ),
        (
            "GpuFacts",
            "vram_mb",
            Rule::Int {
                min: 1,
                max: i64::from(MAX_VRAM_MB),
            },
        ),
        (
            "GpuFacts",
            "max_core_clock_mhz",
            Rule::Int {
                min: 1,
                max: i64::from(MAX_CORE_CLOCK_MHZ),
            },
        ),
        (
            "GpuFacts",
            "max_gl_version",
            Rule::Pattern(GL_VERSION_PATTERN),
        ),
        (
            "GpuFacts",
            "max_glsl_version",
            Rule::Pattern(GL_VERSION_PATTERN),
        ),
        ("Settings", "width", size()),
        ("Settings", "height", size()),
        (
            "Settings",
            "target_rel_error",
            Rule::Range {
                min: Some(0.0),
                max: Some(1.0),
                exclusive_min: true,
            },
        ),
        ("Settings", "min_time_s", non_negative()),
        (
            "Settings",
            "max_time_s",
            Rule::Range {
                min: Some(0.0),
                max: Some(MAX_TIME_S),
                exclusive_min: false,
            },
        ),
        ("SceneResult", "scene", scene()),
        ("SceneResult", "error", Rule::Log(MAX_ERROR_LOG_BYTES)),
        ("SceneResult", "measured_s", non_negative()),
        ("SceneResult", "fps", non_negative()),
        ("SceneResult", "ci95_ms", non_negative()),
        ("SceneResult", "rel_ci95", non_negative()),
        ("SceneResult", "effective_samples", non_negative()),
        ("SceneResult", "fps_1pct_low", non_negative()),
        ("SceneResult", "compile_ms", non_negative()),
        (
            "SceneResult",
            "error_vs_time",
            Rule::Items {
                min: 0,
                max: MAX_ERROR_POINTS,
            },
        ),
        ("FrameStats", "mean", non_negative()),
        ("FrameStats", "median", non_negative()),
        ("FrameStats", "p1", non_negative()),
        ("FrameStats", "p99", non_negative()),
        ("FrameStats", "min", non_negative()),
        ("FrameStats", "max", non_negative()),
        (
            "FrameStats",
            "stddev",
            Rule::Range {
                min: Some(0.0),
                max: Some(MAX_FRAME_MS),
                exclusive_min: false,
            },
        ),
        (
            "SceneDiagnostics",
            "drift_rel",
            Rule::Range {
                min: Some(-MAX_DRIFT_REL),
                max: Some(MAX_DRIFT_REL),
                exclusive_min: false,
            },
        ),
        (
            "RerunSpread",
            "previous_runs",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_PREVIOUS_RUNS),
            },
        ),
        ("RerunSpread", "between_sd_rel", rel()),
        ("RerunSpread", "within_rel_ci95", rel()),
        ("ErrorPoint", "t_s", non_negative()),
        ("ErrorPoint", "mean_ms", non_negative()),
        ("ErrorPoint", "rel_ci95", non_negative()),
        ("ImageInfo", "sha256", Rule::Pattern("^[0-9a-f]{64}$")),
        (
            "CheckReport",
            "cases",
            Rule::Items {
                min: 0,
                max: MAX_REPORT_ITEMS,
            },
        ),
        ("CheckCase", "case", Rule::Line(MAX_SHORT_STRING, true)),
        ("CheckCase", "scene", scene()),
        ("CheckCase", "width", size()),
        ("CheckCase", "height", size()),
        ("CheckCase", "max_offset_texels", non_negative()),
        (
            "CheckCase",
            "max_iterations",
            Rule::Int {
                min: 0,
                max: i64::from(MAX_ITERATIONS),
            },
        ),
        ("CheckCase", "detail", Rule::Log(MAX_ERROR_LOG_BYTES)),
        ("QualityReport", "width", size()),
        ("QualityReport", "height", size()),
        (
            "QualityReport",
            "reference",
            Rule::Line(MAX_SHORT_STRING, true),
        ),
        (
            "QualityReport",
            "points",
            Rule::Items {
                min: 0,
                max: MAX_REPORT_ITEMS,
            },
        ),
        ("QualityPoint", "scene", scene()),
        (
            "QualityPoint",
            "technique",
            Rule::Line(MAX_SHORT_STRING, true),
        ),
        (
            "QualityPoint",
            "layers",
            Rule::Int {
                min: 1,
                max: i64::from(MAX_LAYERS),
            },
        ),
        ("QualityPoint", "rmse", non_negative()),
        ("QualityPoint", "psnr_db", non_negative()),
        (
            "QualityPoint",
            "ssim",
            Rule::Range {
                min: Some(-1.0),
                max: Some(1.0),
                exclusive_min: false,
            },
        ),
        ("QualityPoint", "gpu_ms", non_negative()),
    ]
}

/// The rules the server checks beyond what a schema can state, for the `Run` description.
const CROSS_FIELD: &str = "\n\nBeyond the constraints stated on each field, the server answers \
    422 (listing every field at fault) when: a scene id appears twice; a scene with status `ok` \
    lacks frames, `measured_s`, `fps`, `frame_ms` or `image`, or has a frame time outside \
    (0, 60000] ms or statistics out of order (min ≤ p1 ≤ median ≤ p99 ≤ max, mean within \
    [min, max]); a scene that is not `ok` has no `error`; `error_vs_time` does not increase in \
    time or decreases in frames; `started_at` is before 2000 or more than 24 h ahead of the \
    server's clock; `min_time_s` exceeds `max_time_s`; a pixel count exceeds the frame's \
    pixels; a log is over 16 KiB in UTF-8; a check passes with a failed case.";

/// Writes every rule into `doc`. A rule whose schema or property is missing is an error: the
/// run's shape changed and the rules must follow.
pub fn apply(doc: &mut OpenApi) -> Result<(), String> {
    let components = doc
        .components
        .as_mut()
        .ok_or("the document has no components")?;
    for (schema, property, rule) in rules() {
        let object = match components.schemas.get_mut(schema) {
            Some(RefOr::T(Schema::Object(o))) => o,
            // A struct with a flattened part (SceneResult and its diagnostics) is an allOf of
            // objects: the rule goes to the one that holds the property.
            Some(RefOr::T(Schema::AllOf(all))) => all
                .items
                .iter_mut()
                .find_map(|item| match item {
                    RefOr::T(Schema::Object(o)) if o.properties.contains_key(property) => Some(o),
                    _ => None,
                })
                .ok_or_else(|| format!("{schema} has no property {property}"))?,
            _ => return Err(format!("no object schema {schema}")),
        };
        let field = object
            .properties
            .get_mut(property)
            .ok_or_else(|| format!("{schema} has no property {property}"))?;
        let target = match field {
            RefOr::T(s) => s,
            RefOr::Ref(_) => return Err(format!("{schema}.{property} is a reference")),
        };
        constrain(target, &rule).map_err(|e| format!("{schema}.{property}: {e}"))?;
    }
    if let Some(RefOr::T(Schema::Object(run))) = components.schemas.get_mut("Run") {
        let description = run.description.get_or_insert_with(String::new);
        description.push_str(CROSS_FIELD);
    }
    Ok(())
}

fn number(x: f64) -> Number {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        Number::Int(x as isize)
    } else {
        Number::Float(x)
    }
}

fn constrain(schema: &mut Schema, rule: &Rule) -> Result<(), String> {
    match (schema, rule) {
        (Schema::Array(a), Rule::Items { min, max }) => {
            a.min_items = (*min > 0).then_some(*min);
            a.max_items = Some(*max);
            Ok(())
        }
        (Schema::Object(o), rule) => {
            scalar(o, rule);
            Ok(())
        }
        _ => Err("not a schema this rule applies to".to_owned()),
    }
}

fn scalar(o: &mut Object, rule: &Rule) {
    match rule {
        Rule::Line(max, not_blank) => {
            o.max_length = Some(*max);
            if *not_blank {
                o.min_length = Some(1);
                o.pattern = Some(NOT_BLANK.to_owned());
            } else {
                o.pattern = Some(NO_CONTROL.to_owned());
            }
        }
        Rule::Log(max_bytes) => o.max_length = Some(*max_bytes),
        Rule::Range {
            min,
            max,
            exclusive_min,
        } => {
            if let Some(min) = min {
                if *exclusive_min {
                    o.exclusive_minimum = Some(number(*min));
                } else {
                    o.minimum = Some(number(*min));
                }
            }
            o.maximum = max.map(number);
        }
        Rule::Int { min, max } => {
            o.minimum = Some(Number::Int(*min as isize));
            o.maximum = Some(Number::Int(*max as isize));
        }
        Rule::Pattern(p) => o.pattern = Some((*p).to_owned()),
        Rule::Items { .. } => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn property<'a>(
        doc: &'a serde_json::Value,
        schema: &str,
        field: &str,
    ) -> &'a serde_json::Value {
        let s = &doc["components"]["schemas"][schema];
        match s["allOf"].as_array() {
            // A struct with a flattened part: the object that holds the field.
            Some(parts) => parts
                .iter()
                .map(|p| &p["properties"][field])
                .find(|v| !v.is_null())
                .unwrap_or(&serde_json::Value::Null),
            None => &s["properties"][field],
        }
    }

    #[test]
    fn the_document_states_the_validation_constants() {
        let doc = serde_json::to_value(crate::api::openapi()).expect("json");
        let renderer = property(&doc, "Machine", "gl_renderer");
        assert_eq!(renderer["maxLength"], MAX_GL_STRING);
        assert_eq!(renderer["minLength"], 1);
        assert_eq!(property(&doc, "Run", "agent_version")["minLength"], 1);
        assert_eq!(
            property(&doc, "Run", "suite_version")["maxLength"],
            MAX_SUITE_VERSION
        );
        assert_eq!(property(&doc, "Settings", "width")["maximum"], MAX_SIZE);
        assert_eq!(property(&doc, "Settings", "width")["minimum"], 1);
        assert_eq!(
            property(&doc, "Run", "scenes")["maxItems"],
            glperf_shared::scenes::SCENE_COUNT
        );
        assert_eq!(property(&doc, "Run", "scenes")["minItems"], 1);
        assert_eq!(
            property(&doc, "SceneResult", "error_vs_time")["maxItems"],
            MAX_ERROR_POINTS
        );
        assert_eq!(property(&doc, "SceneResult", "scene")["maximum"], 5);
        assert_eq!(
            property(&doc, "Settings", "target_rel_error")["exclusiveMinimum"],
            0
        );
        assert_eq!(property(&doc, "QualityPoint", "ssim")["minimum"], -1);
        assert_eq!(
            property(&doc, "GpuFacts", "pci_device_id")["maximum"],
            0xFFFF
        );
        assert_eq!(property(&doc, "GpuFacts", "vram_mb")["minimum"], 1);
        assert_eq!(
            property(&doc, "GpuFacts", "max_gl_version")["pattern"],
            GL_VERSION_PATTERN
        );
        assert!(doc["components"]["schemas"]["Run"]["description"]
            .as_str()
            .is_some_and(|d| d.contains("422")));
    }
}
