//! Every check the server applies to a run before storing it (and the agent before sending it).
//!
//! Serde already guarantees the *shape* of a run; this module checks its *values*. It never stops
//! at the first problem: [`validate`] returns every field at fault with its JSON path
//! (`scenes[2].frame_ms.p99`, `machine.gl_renderer`, `check.cases[0].case`), so the 422 answer
//! tells an agent author everything to fix in one round trip.
//!
//! The rules, and why:
//! - `schema_version` must be [`SCHEMA_VERSION`]: an older or newer layout would be misread.
//! - No number is non-finite or negative (SSIM, which is defined on [-1, 1], is the only signed
//!   number). Such values break aggregates and charts long after the run was accepted.
//! - A scene measured `ok` has frames, a frame-time distribution whose statistics are in order
//!   (min ≤ p1 ≤ median ≤ p99 ≤ max, mean within [min, max]) and within (0, 60 000] ms, a
//!   positive FPS and an image. A scene that is not `ok` says why (`error`).
//! - Scene ids are those of the catalogue ([`crate::scenes`]), each at most once, and there is at least one scene.
//! - Strings are bounded so one run cannot bloat the database or the pages: GL strings
//!   ≤ [`MAX_GL_STRING`] characters, error logs ≤ [`MAX_ERROR_LOG_BYTES`], suite version
//!   ≤ [`MAX_SUITE_VERSION`]; one-line strings carry no control characters.
//! - `error_vs_time` has ≤ [`MAX_ERROR_POINTS`] points, strictly increasing in time.
//! - `started_at` lies between 2000 and 24 h from now (clocks drift; a year-3000 date is a bug).
//! - Settings and the optional check and quality reports stay within sane bounds.
//! - `machine.gpu`, when present: PCI ids ≤ 0xFFFF, revision ≤ 0xFF, `vram_mb` in
//!   1..=[`MAX_VRAM_MB`], `max_core_clock_mhz` in 1..=[`MAX_CORE_CLOCK_MHZ`], versions
//!   `major.minor` of one or two digits each (`4.6`, `4.60`).

use chrono::{DateTime, TimeZone, Utc};
use serde::{Deserialize, Serialize};

use crate::run::{
    CheckReport, ErrorPoint, FrameStats, GpuFacts, Machine, QualityReport, Run, SceneDiagnostics,
    SceneResult, SceneStatus, Settings, SCHEMA_VERSION,
};

/// Longest GL vendor/renderer/version/GLSL string, in characters.
pub const MAX_GL_STRING: usize = 256;
/// Longest one-line string that is not a GL string (OS, CPU, context, names), in characters.
pub const MAX_SHORT_STRING: usize = 256;
/// Longest `suite_version`, in characters.
pub const MAX_SUITE_VERSION: usize = 128;
/// Longest error log (a driver's shader info log can be long), in bytes.
pub const MAX_ERROR_LOG_BYTES: usize = 16 * 1024;
/// Most points in one scene's `error_vs_time`.
pub const MAX_ERROR_POINTS: usize = 64;
/// Largest |drift_rel| a scene may report (frames 100× slower at the end than at the start).
pub const MAX_DRIFT_REL: f64 = 100.0;
/// Most earlier runs a scene's between-run spread may rest on.
pub const MAX_PREVIOUS_RUNS: u32 = 1000;
/// Largest relative error or spread a scene may report (100× its mean).
pub const MAX_REL: f64 = 100.0;
/// Longest note about the clocks, in characters.
pub const MAX_NOTE: usize = 512;
/// Most cases in a check report, or points in a quality report.
pub const MAX_REPORT_ITEMS: usize = 4096;
/// Longest plausible frame, ms: a minute per frame is a hung GPU, not a measurement.
pub const MAX_FRAME_MS: f64 = 60_000.0;
/// Largest render width or height, pixels (GL_MAX_TEXTURE_SIZE of current hardware).
pub const MAX_SIZE: u32 = 16_384;
/// Longest per-scene time cap, seconds.
pub const MAX_TIME_S: f64 = 3_600.0;
/// Most CPU cores a machine may report.
pub const MAX_CPU_CORES: u32 = 65_536;
/// Most memory a machine may report, MiB (1 PiB).
pub const MAX_MEMORY_MB: u64 = 1 << 30;
/// Most loop iterations a check case may report for one fragment.
pub const MAX_ITERATIONS: u32 = 1 << 20;
/// Most layers (or shadow steps) a quality point may use.
pub const MAX_LAYERS: u32 = 4096;
/// Largest PCI vendor or device id (16 bits).
pub const MAX_PCI_ID: u32 = 0xFFFF;
/// Largest PCI revision id (8 bits).
pub const MAX_PCI_REVISION: u32 = 0xFF;
/// Most video memory a GPU may report, MiB (1 TiB).
pub const MAX_VRAM_MB: u32 = 1_048_576;
/// Highest core clock a GPU may report, MHz.
pub const MAX_CORE_CLOCK_MHZ: u32 = 10_000;
/// What `machine.gpu.max_gl_version` and `max_glsl_version` look like (the OpenAPI pattern).
pub const GL_VERSION_PATTERN: &str = r"^[0-9]{1,2}\.[0-9]{1,2}$";
/// How far in the future `started_at` may lie (agent clocks drift).
pub const MAX_FUTURE: chrono::TimeDelta = chrono::TimeDelta::hours(24);

/// One field at fault.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FieldError {
    /// JSON path of the field, e.g. `scenes[2].frame_ms.p99`.
    pub field: String,
    /// What is wrong with it, in words.
    pub message: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Every problem found in a run, in document order. Never empty when returned as an error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ValidationErrors(pub Vec<FieldError>);

impl ValidationErrors {
    pub fn errors(&self) -> &[FieldError] {
        &self.0
    }

    /// True when some problem is reported at exactly `field`.
    pub fn has(&self, field: &str) -> bool {
        self.0.iter().any(|e| e.field == field)
    }
}

impl std::fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.0.len();
        write!(f, "{n} invalid field{}", if n == 1 { "" } else { "s" })?;
        for (i, e) in self.0.iter().enumerate() {
            let sep = if i == 0 { ": " } else { "; " };
            write!(f, "{sep}{}: {}", e.field, e.message)?;
        }
        Ok(())
    }
}

impl IntoIterator for ValidationErrors {
    type Item = FieldError;
    type IntoIter = std::vec::IntoIter<FieldError>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

/// Checks every value of `run` against the current time. See the module doc for the rules.
pub fn validate(run: &Run) -> Result<(), ValidationErrors> {
    validate_at(run, Utc::now())
}

/// [`validate`] with an explicit "now", so tests and replays of old runs are reproducible.
pub fn validate_at(run: &Run, now: DateTime<Utc>) -> Result<(), ValidationErrors> {
    let mut v = Validator::default();
    if run.schema_version != SCHEMA_VERSION {
        v.push(
            "schema_version",
            format!(
                "is {}, this server understands {SCHEMA_VERSION}",
                run.schema_version
            ),
        );
    }
    v.line("agent_version", &run.agent_version, MAX_SHORT_STRING, true);
    v.line("suite_version", &run.suite_version, MAX_SUITE_VERSION, true);
    started_at(&mut v, run.started_at, now);
    machine(&mut v, &run.machine);
    settings(&mut v, &run.settings);
    scenes(&mut v, run);
    if let Some(check) = &run.check {
        check_report(&mut v, check);
    }
    if let Some(quality) = &run.quality {
        quality_report(&mut v, quality);
    }
    if v.errors.is_empty() {
        Ok(())
    } else {
        Err(ValidationErrors(v.errors))
    }
}

#[derive(Default)]
struct Validator {
    errors: Vec<FieldError>,
}

impl Validator {
    fn push(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.errors.push(FieldError::new(field, message));
    }

    /// A number that must be finite and ≥ 0. Returns whether it was.
    fn num(&mut self, field: &str, x: f64) -> bool {
        if !x.is_finite() {
            self.push(field, "must be a finite number");
            false
        } else if x < 0.0 {
            self.push(field, format!("must not be negative (is {x})"));
            false
        } else {
            true
        }
    }

    /// A number that must be finite and within `[lo, hi]` (or `(lo, hi]` when `open_lo`).
    fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64, open_lo: bool) {
        if !self.num_signed(field, x) {
            return;
        }
        let below = if open_lo { x <= lo } else { x < lo };
        if below || x > hi {
            let open = if open_lo { "(" } else { "[" };
            self.push(field, format!("must be in {open}{lo}, {hi}] (is {x})"));
        }
    }

    fn num_signed(&mut self, field: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.push(field, "must be a finite number");
            false
        }
    }

    /// A one-line string: at most `max` characters, no control characters, and non-empty when
    /// `required`.
    fn line(&mut self, field: &str, s: &str, max: usize, required: bool) {
        let chars = s.chars().count();
        if required && s.trim().is_empty() {
            self.push(field, "must not be empty");
        } else if chars > max {
            self.push(
                field,
                format!("is {chars} characters long, at most {max} allowed"),
            );
        } else if s.chars().any(char::is_control) {
            self.push(field, "must not contain control characters");
        }
    }

    /// A multi-line text such as a driver log: at most [`MAX_ERROR_LOG_BYTES`] bytes.
    fn log(&mut self, field: &str, s: &str) {
        if s.len() > MAX_ERROR_LOG_BYTES {
            self.push(
                field,
                format!(
                    "is {} bytes long, at most {MAX_ERROR_LOG_BYTES} allowed",
                    s.len()
                ),
            );
        }
    }

    /// A value with an upper bound only.
    fn at_most<T: Copy + PartialOrd + std::fmt::Display>(&mut self, field: &str, x: T, max: T) {
        if x > max {
            self.push(field, format!("must be at most {max} (is {x})"));
        }
    }

    /// A list of `len` `items` that may hold at most `max`. Returns whether it does; callers
    /// skip the per-item checks of a list that does not.
    fn list_len(&mut self, field: &str, len: usize, max: usize, items: &str) -> bool {
        if len > max {
            self.push(field, format!("has {len} {items}, at most {max} allowed"));
            false
        } else {
            true
        }
    }

    /// A count of pixels that cannot exceed the `pixels` of the image it was taken over
    /// (`of`: "frame", "case").
    fn pixel_count(&mut self, field: String, count: u64, pixels: u64, of: &str) {
        if count > pixels {
            self.push(field, format!("exceeds the {pixels} pixels of the {of}"));
        }
    }

    fn size(&mut self, field: &str, x: u32) {
        if !(1..=MAX_SIZE).contains(&x) {
            self.push(field, format!("must be in 1..={MAX_SIZE} (is {x})"));
        }
    }

    fn scene_id(&mut self, field: &str, n: u8) -> bool {
        if crate::scenes::is_scene(i64::from(n)) {
            true
        } else {
            let last = crate::scenes::LAST_SCENE;
            self.push(field, format!("must be a scene id 1..={last} (is {n})"));
            false
        }
    }
}

fn started_at(v: &mut Validator, at: DateTime<Utc>, now: DateTime<Utc>) {
    let earliest = Utc.with_ymd_and_hms(2000, 1, 1, 0, 0, 0).single();
    if earliest.is_some_and(|e| at < e) {
        v.push("started_at", format!("{at} is before the year 2000"));
    } else if at > now + MAX_FUTURE {
        v.push(
            "started_at",
            format!("{at} is more than 24 h in the future (server time {now})"),
        );
    }
}

fn machine(v: &mut Validator, m: &Machine) {
    v.line("machine.gl_vendor", &m.gl_vendor, MAX_GL_STRING, true);
    v.line("machine.gl_renderer", &m.gl_renderer, MAX_GL_STRING, true);
    v.line("machine.gl_version", &m.gl_version, MAX_GL_STRING, true);
    v.line(
        "machine.glsl_version",
        &m.glsl_version,
        MAX_GL_STRING,
        false,
    );
    v.line("machine.context", &m.context, MAX_SHORT_STRING, false);
    v.line("machine.os", &m.os, MAX_SHORT_STRING, false);
    v.line("machine.kernel", &m.kernel, MAX_SHORT_STRING, false);
    v.line("machine.cpu", &m.cpu, MAX_SHORT_STRING, false);
    v.at_most("machine.cpu_cores", m.cpu_cores, MAX_CPU_CORES);
    v.at_most("machine.memory_mb", m.memory_mb, MAX_MEMORY_MB);
    if let Some(g) = &m.gpu {
        gpu_facts(v, g);
    }
}

/// `major.minor`, one or two ASCII digits each: what [`GL_VERSION_PATTERN`] matches.
pub fn is_gl_version(s: &str) -> bool {
    let digits = |p: &str| (1..=2).contains(&p.len()) && p.bytes().all(|b| b.is_ascii_digit());
    s.split_once('.')
        .is_some_and(|(major, minor)| digits(major) && digits(minor))
}

fn gpu_facts(v: &mut Validator, g: &GpuFacts) {
    let p = "machine.gpu";
    let mut within = |field: &str, x: Option<u32>, lo: u32, hi: u32| {
        if let Some(x) = x.filter(|x| !(lo..=hi).contains(x)) {
            v.push(
                format!("{p}.{field}"),
                format!("must be in {lo}..={hi} (is {x})"),
            );
        }
    };
    within("pci_vendor_id", g.pci_vendor_id, 0, MAX_PCI_ID);
    within("pci_device_id", g.pci_device_id, 0, MAX_PCI_ID);
    within("pci_revision", g.pci_revision, 0, MAX_PCI_REVISION);
    within("vram_mb", g.vram_mb, 1, MAX_VRAM_MB);
    within(
        "max_core_clock_mhz",
        g.max_core_clock_mhz,
        1,
        MAX_CORE_CLOCK_MHZ,
    );
    for (field, s) in [
        ("max_gl_version", &g.max_gl_version),
        ("max_glsl_version", &g.max_glsl_version),
    ] {
        if let Some(s) = s.as_deref().filter(|s| !is_gl_version(s)) {
            let shown: String = s.chars().take(32).collect();
            v.push(
                format!("{p}.{field}"),
                format!("must be major.minor with one or two digits each, e.g. 4.6 (is {shown:?})"),
            );
        }
    }
}

fn settings(v: &mut Validator, s: &Settings) {
    v.size("settings.width", s.width);
    v.size("settings.height", s.height);
    v.range(
        "settings.target_rel_error",
        s.target_rel_error,
        0.0,
        1.0,
        true,
    );
    let min_ok = v.num("settings.min_time_s", s.min_time_s);
    let max_ok = v.num("settings.max_time_s", s.max_time_s);
    if max_ok && s.max_time_s > MAX_TIME_S {
        v.push(
            "settings.max_time_s",
            format!("must be at most {MAX_TIME_S} s (is {})", s.max_time_s),
        );
    }
    if min_ok && max_ok && s.min_time_s > s.max_time_s {
        v.push(
            "settings.min_time_s",
            format!(
                "must not exceed max_time_s ({} > {})",
                s.min_time_s, s.max_time_s
            ),
        );
    }
}

fn scenes(v: &mut Validator, run: &Run) {
    if run.scenes.is_empty() {
        v.push("scenes", "must hold at least one scene");
    }
    let mut first_at: [Option<usize>; crate::scenes::SCENE_COUNT + 1] =
        [None; crate::scenes::SCENE_COUNT + 1];
    let pixels = u64::from(run.settings.width) * u64::from(run.settings.height);
    for (i, scene) in run.scenes.iter().enumerate() {
        let p = format!("scenes[{i}]");
        let id_field = format!("{p}.scene");
        if v.scene_id(&id_field, scene.scene) {
            let slot = &mut first_at[usize::from(scene.scene)];
            match slot {
                Some(first) => v.push(
                    id_field,
                    format!("scene {} repeated (first at scenes[{first}])", scene.scene),
                ),
                None => *slot = Some(i),
            }
        }
        scene_result(v, &p, scene, pixels);
    }
}

fn scene_result(v: &mut Validator, p: &str, s: &SceneResult, pixels: u64) {
    let ok = s.status == SceneStatus::Ok;
    if let Some(e) = &s.error {
        v.log(&format!("{p}.error"), e);
    }
    if !ok && s.error.as_deref().is_none_or(|e| e.trim().is_empty()) {
        v.push(
            format!("{p}.error"),
            format!(
                "must say why a scene is {} (driver log or reason)",
                s.status.as_str()
            ),
        );
    }
    let measured_ok = v.num(&format!("{p}.measured_s"), s.measured_s);
    let fps_ok = v.num(&format!("{p}.fps"), s.fps);
    v.num(&format!("{p}.ci95_ms"), s.ci95_ms);
    v.num(&format!("{p}.rel_ci95"), s.rel_ci95);
    v.num(&format!("{p}.effective_samples"), s.effective_samples);
    v.num(&format!("{p}.fps_1pct_low"), s.fps_1pct_low);
    v.num(&format!("{p}.compile_ms"), s.compile_ms);
    if ok {
        if s.frames == 0 {
            v.push(format!("{p}.frames"), "must be > 0 for a scene measured ok");
        }
        if measured_ok && s.measured_s == 0.0 {
            v.push(
                format!("{p}.measured_s"),
                "must be > 0 for a scene measured ok",
            );
        }
        if fps_ok && s.fps == 0.0 {
            v.push(format!("{p}.fps"), "must be > 0 for a scene measured ok");
        }
        if s.frame_ms.is_none() {
            v.push(
                format!("{p}.frame_ms"),
                "must be present for a scene measured ok",
            );
        }
        if s.image.is_none() {
            v.push(
                format!("{p}.image"),
                "must be present for a scene measured ok",
            );
        }
    }
    if let Some(stats) = &s.frame_ms {
        frame_stats(v, &format!("{p}.frame_ms"), stats, ok);
    }
    error_vs_time(v, &format!("{p}.error_vs_time"), &s.error_vs_time);
    diagnostics(v, p, &s.diagnostics);
    if let Some(image) = &s.image {
        let sha = &image.sha256;
        if !crate::image::is_sha256_hex(sha) {
            v.push(
                format!("{p}.image.sha256"),
                "must be 64 lower-case hex digits",
            );
        }
        v.pixel_count(
            format!("{p}.image.nonfinite_pixels"),
            image.nonfinite_pixels,
            pixels,
            "frame",
        );
    }
}

/// The measurement's own description: counts and fractions in range, clock totals finite.
fn diagnostics(v: &mut Validator, p: &str, d: &SceneDiagnostics) {
    if d.rounds == Some(0) {
        v.push(format!("{p}.rounds"), "must be at least 1 when present");
    }
    if let Some(x) = d.drift_rel {
        v.range(
            &format!("{p}.drift_rel"),
            x,
            -MAX_DRIFT_REL,
            MAX_DRIFT_REL,
            false,
        );
    }
    if let Some(r) = &d.reruns {
        if r.previous_runs > MAX_PREVIOUS_RUNS {
            v.push(
                format!("{p}.reruns.previous_runs"),
                format!("must be at most {MAX_PREVIOUS_RUNS}"),
            );
        }
        for (name, x) in [
            ("between_sd_rel", r.between_sd_rel),
            ("within_rel_ci95", r.within_rel_ci95),
        ] {
            v.range(&format!("{p}.reruns.{name}"), x, 0.0, MAX_REL, false);
        }
    }
    if let Some(c) = &d.clocks {
        v.num(&format!("{p}.clocks.wall_s"), c.wall_s);
        v.num(&format!("{p}.clocks.submit_s"), c.submit_s);
        if let Some(g) = c.gpu_s {
            v.num(&format!("{p}.clocks.gpu_s"), g);
        }
        if let Some(n) = &c.note {
            v.line(&format!("{p}.clocks.note"), n, MAX_NOTE, false);
        }
    }
    if let Some(l) = &d.load {
        let q = format!("{p}.load");
        for (name, x) in [
            ("steal_frac", l.steal_frac),
            ("other_busy_frac", l.other_busy_frac),
        ] {
            if let Some(x) = x {
                v.range(&format!("{q}.{name}"), x, 0.0, 1.0, false);
            }
        }
        for (name, x) in [
            ("loadavg_1m", l.loadavg_1m),
            ("cpu_mhz_min", l.cpu_mhz_min),
            ("cpu_mhz_max", l.cpu_mhz_max),
        ] {
            if let Some(x) = x {
                v.num(&format!("{q}.{name}"), x);
            }
        }
    }
}

fn frame_stats(v: &mut Validator, p: &str, f: &FrameStats, ok: bool) {
    let named = [
        ("min", f.min),
        ("p1", f.p1),
        ("median", f.median),
        ("p99", f.p99),
        ("max", f.max),
        ("mean", f.mean),
    ];
    let mut all_finite = true;
    for (name, x) in named {
        let field = format!("{p}.{name}");
        if !v.num(&field, x) {
            all_finite = false;
        } else if ok && (x <= 0.0 || x > MAX_FRAME_MS) {
            v.push(
                field,
                format!("frame time must be in (0, {MAX_FRAME_MS}] ms (is {x})"),
            );
        }
    }
    if v.num(&format!("{p}.stddev"), f.stddev) && f.stddev > MAX_FRAME_MS {
        v.push(
            format!("{p}.stddev"),
            format!("must be at most {MAX_FRAME_MS} ms (is {})", f.stddev),
        );
    }
    if !ok || !all_finite {
        return;
    }
    // The first five of `named` are the order statistics, in order; each is reported at the
    // first place the order breaks.
    for pair in named[..5].windows(2) {
        let [(lo_name, lo), (hi_name, hi)] = [pair[0], pair[1]];
        if lo > hi {
            v.push(
                format!("{p}.{hi_name}"),
                format!("must be ≥ {lo_name} ({hi} < {lo}): min ≤ p1 ≤ median ≤ p99 ≤ max"),
            );
        }
    }
    if f.mean < f.min || f.mean > f.max {
        v.push(
            format!("{p}.mean"),
            format!("must lie within [min, max] = [{}, {}]", f.min, f.max),
        );
    }
}

fn error_vs_time(v: &mut Validator, p: &str, points: &[ErrorPoint]) {
    if !v.list_len(p, points.len(), MAX_ERROR_POINTS, "points") {
        return;
    }
    let mut prev: Option<&ErrorPoint> = None;
    for (i, pt) in points.iter().enumerate() {
        let q = format!("{p}[{i}]");
        let t_ok = v.num(&format!("{q}.t_s"), pt.t_s);
        v.num(&format!("{q}.mean_ms"), pt.mean_ms);
        v.num(&format!("{q}.rel_ci95"), pt.rel_ci95);
        if let Some(prev) = prev {
            if t_ok && prev.t_s.is_finite() && pt.t_s <= prev.t_s {
                v.push(
                    format!("{q}.t_s"),
                    format!("must increase ({} after {})", pt.t_s, prev.t_s),
                );
            }
            if pt.frames < prev.frames {
                v.push(
                    format!("{q}.frames"),
                    format!("must not decrease ({} after {})", pt.frames, prev.frames),
                );
            }
        }
        prev = Some(pt);
    }
}

fn check_report(v: &mut Validator, c: &CheckReport) {
    if !v.list_len("check.cases", c.cases.len(), MAX_REPORT_ITEMS, "cases") {
        return;
    }
    for (i, case) in c.cases.iter().enumerate() {
        let p = format!("check.cases[{i}]");
        v.line(&format!("{p}.case"), &case.case, MAX_SHORT_STRING, true);
        v.scene_id(&format!("{p}.scene"), case.scene);
        v.size(&format!("{p}.width"), case.width);
        v.size(&format!("{p}.height"), case.height);
        let pixels = u64::from(case.width) * u64::from(case.height);
        v.pixel_count(
            format!("{p}.nonfinite_pixels"),
            case.nonfinite_pixels,
            pixels,
            "case",
        );
        v.pixel_count(
            format!("{p}.out_of_range_pixels"),
            case.out_of_range_pixels,
            pixels,
            "case",
        );
        v.num(&format!("{p}.max_offset_texels"), case.max_offset_texels);
        v.at_most(
            &format!("{p}.max_iterations"),
            case.max_iterations,
            MAX_ITERATIONS,
        );
        if case.passed && case.nonfinite_pixels > 0 {
            v.push(
                format!("{p}.passed"),
                "a case with non-finite pixels cannot pass",
            );
        }
        if let Some(detail) = &case.detail {
            v.log(&format!("{p}.detail"), detail);
        }
    }
    if c.passed && c.cases.iter().any(|case| !case.passed) {
        v.push("check.passed", "is true although some case failed");
    }
}

fn quality_report(v: &mut Validator, q: &QualityReport) {
    v.size("quality.width", q.width);
    v.size("quality.height", q.height);
    v.line("quality.reference", &q.reference, MAX_SHORT_STRING, true);
    if !v.list_len("quality.points", q.points.len(), MAX_REPORT_ITEMS, "points") {
        return;
    }
    for (i, pt) in q.points.iter().enumerate() {
        let p = format!("quality.points[{i}]");
        v.scene_id(&format!("{p}.scene"), pt.scene);
        v.line(
            &format!("{p}.technique"),
            &pt.technique,
            MAX_SHORT_STRING,
            true,
        );
        if let Some(layers) = pt.layers {
            if !(1..=MAX_LAYERS).contains(&layers) {
                v.push(
                    format!("{p}.layers"),
                    format!("must be in 1..={MAX_LAYERS} (is {layers})"),
                );
            }
        }
        v.num(&format!("{p}.rmse"), pt.rmse);
        v.num(&format!("{p}.psnr_db"), pt.psnr_db);
        v.range(&format!("{p}.ssim"), pt.ssim, -1.0, 1.0, false);
        v.num(&format!("{p}.gpu_ms"), pt.gpu_ms);
        if let Some(ci) = pt.gpu_ms_ci95 {
            v.num(&format!("{p}.gpu_ms_ci95"), ci);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{CheckCase, ImageInfo, QualityPoint};

    const SAMPLE: &str = include_str!("../tests/samples/run_v1.json");

    fn valid() -> Run {
        serde_json::from_str(SAMPLE).expect("the v1 sample parses")
    }

    fn now() -> DateTime<Utc> {
        // A day after the sample's started_at.
        valid().started_at + chrono::TimeDelta::days(1)
    }

    fn errors(run: &Run) -> ValidationErrors {
        validate_at(run, now()).expect_err("the mutated run must be rejected")
    }

    /// Applies `mutate` to a valid run and asserts that exactly `fields` are reported.
    fn rejects(mutate: impl FnOnce(&mut Run), fields: &[&str]) {
        let mut run = valid();
        mutate(&mut run);
        let errs = errors(&run);
        let got: Vec<&str> = errs.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(got, fields, "{errs}");
    }

    fn ok_scene(run: &mut Run) -> &mut SceneResult {
        run.scenes
            .iter_mut()
            .find(|s| s.status == SceneStatus::Ok)
            .expect("the sample has an ok scene")
    }

    #[test]
    fn the_sample_is_valid() {
        let run = valid();
        assert_eq!(validate_at(&run, now()), Ok(()));
        assert!(run.check.is_some() && run.quality.is_some());
        assert!(run.scenes.iter().any(|s| s.status != SceneStatus::Ok));
    }

    #[test]
    fn schema_version_must_match() {
        rejects(|r| r.schema_version = 2, &["schema_version"]);
        rejects(|r| r.schema_version = 0, &["schema_version"]);
    }

    #[test]
    fn non_finite_and_negative_numbers_are_rejected() {
        rejects(|r| r.scenes[0].fps = f64::NAN, &["scenes[0].fps"]);
        rejects(|r| r.scenes[0].ci95_ms = -0.1, &["scenes[0].ci95_ms"]);
        rejects(
            |r| r.scenes[0].compile_ms = f64::INFINITY,
            &["scenes[0].compile_ms"],
        );
        rejects(
            |r| r.scenes[1].effective_samples = -1.0,
            &["scenes[1].effective_samples"],
        );
        rejects(
            |r| r.scenes[0].error_vs_time[0].rel_ci95 = f64::NAN,
            &["scenes[0].error_vs_time[0].rel_ci95"],
        );
        rejects(|r| r.settings.min_time_s = -1.0, &["settings.min_time_s"]);
        rejects(
            |r| r.quality.as_mut().expect("quality").points[0].rmse = -0.5,
            &["quality.points[0].rmse"],
        );
        rejects(
            |r| r.check.as_mut().expect("check").cases[0].max_offset_texels = f64::NAN,
            &["check.cases[0].max_offset_texels"],
        );
    }

    #[test]
    fn frame_times_must_be_in_range() {
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.max = 60_000.5;
                }
            },
            &["scenes[0].frame_ms.max"],
        );
        // A zero minimum is out of range and also breaks nothing else.
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.min = 0.0;
                }
            },
            &["scenes[0].frame_ms.min"],
        );
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.stddev = f64::NAN;
                }
            },
            &["scenes[0].frame_ms.stddev"],
        );
    }

    #[test]
    fn percentiles_must_be_ordered() {
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.p99 = f.median * 0.5;
                }
            },
            // Only the broken adjacent pair (median, p99) is reported, at p99.
            &["scenes[0].frame_ms.p99"],
        );
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.p1 = f.median + 0.001;
                }
            },
            &["scenes[0].frame_ms.median"],
        );
        rejects(
            |r| {
                if let Some(f) = r.scenes[0].frame_ms.as_mut() {
                    f.mean = f.max * 2.0;
                }
            },
            &["scenes[0].frame_ms.mean"],
        );
    }

    #[test]
    fn an_ok_scene_needs_frames_stats_fps_and_image() {
        rejects(
            |r| ok_scene(r).diagnostics.drift_rel = Some(f64::NAN),
            &["scenes[0].drift_rel"],
        );
        rejects(
            |r| ok_scene(r).diagnostics.rounds = Some(0),
            &["scenes[0].rounds"],
        );
        rejects(
            |r| {
                ok_scene(r).diagnostics.reruns = Some(crate::run::RerunSpread {
                    previous_runs: MAX_PREVIOUS_RUNS + 1,
                    between_sd_rel: -0.1,
                    within_rel_ci95: f64::INFINITY,
                })
            },
            &[
                "scenes[0].reruns.previous_runs",
                "scenes[0].reruns.between_sd_rel",
                "scenes[0].reruns.within_rel_ci95",
            ],
        );
        rejects(
            |r| {
                ok_scene(r).diagnostics.load = Some(crate::run::LoadInfo {
                    steal_frac: Some(1.5),
                    other_busy_frac: Some(-0.1),
                    loadavg_1m: None,
                    cpu_mhz_min: None,
                    cpu_mhz_max: None,
                    busy: false,
                })
            },
            &[
                "scenes[0].load.steal_frac",
                "scenes[0].load.other_busy_frac",
            ],
        );
        rejects(
            |r| {
                ok_scene(r).diagnostics.clocks = Some(crate::run::ClockTotals {
                    wall_s: -1.0,
                    gpu_s: Some(f64::INFINITY),
                    submit_s: 0.0,
                    note: Some("x".repeat(MAX_NOTE + 1)),
                })
            },
            &[
                "scenes[0].clocks.wall_s",
                "scenes[0].clocks.gpu_s",
                "scenes[0].clocks.note",
            ],
        );
        rejects(|r| ok_scene(r).frames = 0, &["scenes[0].frames"]);
        rejects(|r| ok_scene(r).fps = 0.0, &["scenes[0].fps"]);
        rejects(|r| ok_scene(r).measured_s = 0.0, &["scenes[0].measured_s"]);
        rejects(|r| ok_scene(r).frame_ms = None, &["scenes[0].frame_ms"]);
        rejects(|r| ok_scene(r).image = None, &["scenes[0].image"]);
        rejects(
            |r| {
                ok_scene(r).image = Some(ImageInfo {
                    sha256: "XYZ".into(),
                    nonfinite_pixels: 0,
                })
            },
            &["scenes[0].image.sha256"],
        );
        rejects(
            |r| {
                if let Some(i) = ok_scene(r).image.as_mut() {
                    i.nonfinite_pixels = 700 * 700 + 1;
                }
            },
            &["scenes[0].image.nonfinite_pixels"],
        );
    }

    #[test]
    fn a_failed_scene_must_say_why() {
        let failed = valid()
            .scenes
            .iter()
            .position(|s| s.status != SceneStatus::Ok)
            .expect("the sample has a failed scene");
        let field = format!("scenes[{failed}].error");
        rejects(|r| r.scenes[failed].error = None, &[&field]);
        rejects(|r| r.scenes[failed].error = Some("  ".into()), &[&field]);
        rejects(
            |r| r.scenes[failed].error = Some("x".repeat(MAX_ERROR_LOG_BYTES + 1)),
            &[&field],
        );
        // Up to the limit it is fine, newlines included (driver logs have many).
        let mut run = valid();
        run.scenes[failed].error = Some("0:1(2): error\n".repeat(1000));
        assert_eq!(validate_at(&run, now()), Ok(()));
        // A failed scene with zero frames and no stats is what the agent sends.
        assert_eq!(run.scenes[failed].frames, 0);
        assert!(run.scenes[failed].frame_ms.is_none());
    }

    #[test]
    fn scene_ids_are_1_to_5_and_unique() {
        rejects(|r| r.scenes[0].scene = 0, &["scenes[0].scene"]);
        rejects(|r| r.scenes[0].scene = 6, &["scenes[0].scene"]);
        rejects(
            |r| r.scenes[3].scene = r.scenes[1].scene,
            &["scenes[3].scene"],
        );
        let mut run = valid();
        run.scenes[4].scene = run.scenes[0].scene;
        let errs = errors(&run);
        assert!(errs.0[0].message.contains("first at scenes[0]"), "{errs}");
        rejects(|r| r.scenes.clear(), &["scenes"]);
    }

    #[test]
    fn strings_are_bounded() {
        rejects(
            |r| r.machine.gl_renderer = "R".repeat(MAX_GL_STRING + 1),
            &["machine.gl_renderer"],
        );
        rejects(
            |r| r.machine.gl_renderer = " ".into(),
            &["machine.gl_renderer"],
        );
        rejects(
            |r| r.machine.gl_vendor = "NVIDIA\nCorporation".into(),
            &["machine.gl_vendor"],
        );
        rejects(
            |r| r.suite_version = "s".repeat(MAX_SUITE_VERSION + 1),
            &["suite_version"],
        );
        rejects(|r| r.suite_version.clear(), &["suite_version"]);
        rejects(
            |r| r.machine.cpu = "c".repeat(MAX_SHORT_STRING + 1),
            &["machine.cpu"],
        );
        // 256 multi-byte characters are 256 characters, not 768 bytes.
        let mut run = valid();
        run.machine.gl_renderer = "€".repeat(MAX_GL_STRING);
        assert_eq!(validate_at(&run, now()), Ok(()));
    }

    #[test]
    fn error_vs_time_is_bounded_and_increasing() {
        rejects(
            |r| {
                let p = r.scenes[0].error_vs_time[0];
                r.scenes[0].error_vs_time = vec![p; MAX_ERROR_POINTS + 1];
            },
            &["scenes[0].error_vs_time"],
        );
        rejects(
            |r| {
                let pts = &mut r.scenes[0].error_vs_time;
                pts[1].t_s = pts[0].t_s;
            },
            &["scenes[0].error_vs_time[1].t_s"],
        );
        rejects(
            |r| {
                let pts = &mut r.scenes[0].error_vs_time;
                pts[2].frames = pts[1].frames - 1;
            },
            &["scenes[0].error_vs_time[2].frames"],
        );
    }

    #[test]
    fn started_at_is_not_far_in_the_future_nor_before_2000() {
        rejects(
            |r| r.started_at = now() + chrono::TimeDelta::hours(25),
            &["started_at"],
        );
        rejects(
            |r| r.started_at = Utc.with_ymd_and_hms(1999, 12, 31, 23, 59, 59).unwrap(),
            &["started_at"],
        );
        // A clock a few hours fast is tolerated.
        let mut run = valid();
        run.started_at = now() + chrono::TimeDelta::hours(23);
        assert_eq!(validate_at(&run, now()), Ok(()));
    }

    #[test]
    fn settings_are_bounded() {
        rejects(|r| r.settings.width = 0, &["settings.width"]);
        rejects(|r| r.settings.height = MAX_SIZE + 1, &["settings.height"]);
        rejects(
            |r| r.settings.target_rel_error = 0.0,
            &["settings.target_rel_error"],
        );
        rejects(
            |r| r.settings.target_rel_error = 1.5,
            &["settings.target_rel_error"],
        );
        rejects(
            |r| {
                r.settings.min_time_s = 10.0;
                r.settings.max_time_s = 5.0;
            },
            &["settings.min_time_s"],
        );
        rejects(|r| r.settings.max_time_s = 3600.5, &["settings.max_time_s"]);
        let mut run = valid();
        run.settings.target_rel_error = 1.0;
        run.settings.min_time_s = 0.0;
        run.settings.max_time_s = 3600.0;
        assert_eq!(validate_at(&run, now()), Ok(()));
    }

    fn case(run: &mut Run) -> &mut CheckCase {
        &mut run.check.as_mut().expect("check").cases[0]
    }

    #[test]
    fn check_report_is_validated() {
        rejects(|r| case(r).scene = 9, &["check.cases[0].scene"]);
        rejects(|r| case(r).case.clear(), &["check.cases[0].case"]);
        rejects(|r| case(r).width = 0, &["check.cases[0].width"]);
        rejects(
            |r| case(r).out_of_range_pixels = u64::MAX,
            &["check.cases[0].out_of_range_pixels"],
        );
        rejects(
            |r| case(r).max_iterations = MAX_ITERATIONS + 1,
            &["check.cases[0].max_iterations"],
        );
        rejects(
            |r| case(r).detail = Some("d".repeat(MAX_ERROR_LOG_BYTES + 1)),
            &["check.cases[0].detail"],
        );
        // A passing case with NaN pixels, and a passing report with a failing case.
        rejects(|r| case(r).nonfinite_pixels = 3, &["check.cases[0].passed"]);
        rejects(
            |r| {
                let c = r.check.as_mut().expect("check");
                c.passed = true;
                c.cases[0].passed = false;
            },
            &["check.passed"],
        );
        rejects(
            |r| {
                let c = r.check.as_mut().expect("check");
                let first = c.cases[0].clone();
                c.cases = vec![first; MAX_REPORT_ITEMS + 1];
            },
            &["check.cases"],
        );
    }

    fn point(run: &mut Run) -> &mut QualityPoint {
        &mut run.quality.as_mut().expect("quality").points[0]
    }

    #[test]
    fn quality_report_is_validated() {
        rejects(|r| point(r).scene = 0, &["quality.points[0].scene"]);
        rejects(
            |r| point(r).technique.clear(),
            &["quality.points[0].technique"],
        );
        rejects(|r| point(r).layers = Some(0), &["quality.points[0].layers"]);
        rejects(|r| point(r).ssim = 1.2, &["quality.points[0].ssim"]);
        rejects(
            |r| point(r).gpu_ms = f64::NAN,
            &["quality.points[0].gpu_ms"],
        );
        rejects(
            |r| r.quality.as_mut().expect("quality").reference.clear(),
            &["quality.reference"],
        );
        rejects(
            |r| r.quality.as_mut().expect("quality").width = 0,
            &["quality.width"],
        );
        // SSIM may be slightly negative for very different images.
        let mut run = valid();
        point(&mut run).ssim = -0.05;
        assert_eq!(validate_at(&run, now()), Ok(()));
    }

    #[test]
    fn every_problem_is_reported_in_one_answer() {
        let mut run = valid();
        run.schema_version = 7;
        run.machine.gl_renderer = "x".repeat(300);
        run.scenes[2].frame_ms = None;
        run.scenes[2].status = SceneStatus::Ok;
        run.scenes[2].error = None;
        run.scenes[4].scene = 12;
        if let Some(f) = run.scenes[0].frame_ms.as_mut() {
            f.p99 = f64::NAN;
        }
        let errs = errors(&run);
        for field in [
            "schema_version",
            "machine.gl_renderer",
            "scenes[0].frame_ms.p99",
            "scenes[4].scene",
        ] {
            assert!(errs.has(field), "{field} missing from {errs}");
        }
        assert!(errs.0.len() >= 5, "{errs}");
        let text = errs.to_string();
        assert!(text.starts_with(&format!("{} invalid fields: ", errs.0.len())));
        assert!(text.contains("machine.gl_renderer: is 300 characters long"));
        let json = serde_json::to_value(&errs.0[0]).expect("serialises");
        assert_eq!(json["field"], "schema_version");
        assert!(json["message"].as_str().is_some_and(|m| !m.is_empty()));
    }

    fn gpu(run: &mut Run) -> &mut GpuFacts {
        run.machine.gpu.get_or_insert_with(GpuFacts::default)
    }

    #[test]
    fn gpu_facts_are_bounded() {
        // The sample carries every fact, at the bounds' inside.
        let run = valid();
        let facts = run
            .machine
            .gpu
            .as_ref()
            .expect("the sample has machine.gpu");
        assert!(facts.pci_vendor_id.is_some() && facts.max_glsl_version.is_some());
        // Absent, empty or at the limits: fine.
        let mut run = valid();
        run.machine.gpu = None;
        assert_eq!(validate_at(&run, now()), Ok(()));
        run.machine.gpu = Some(GpuFacts::default());
        assert_eq!(validate_at(&run, now()), Ok(()));
        run.machine.gpu = Some(GpuFacts {
            pci_vendor_id: Some(0),
            pci_device_id: Some(MAX_PCI_ID),
            pci_revision: Some(MAX_PCI_REVISION),
            vram_mb: Some(MAX_VRAM_MB),
            max_core_clock_mhz: Some(1),
            max_gl_version: Some("10.10".into()),
            max_glsl_version: Some("4.60".into()),
        });
        assert_eq!(validate_at(&run, now()), Ok(()));

        rejects(
            |r| gpu(r).pci_vendor_id = Some(0x1_0000),
            &["machine.gpu.pci_vendor_id"],
        );
        rejects(
            |r| gpu(r).pci_device_id = Some(MAX_PCI_ID + 1),
            &["machine.gpu.pci_device_id"],
        );
        rejects(
            |r| gpu(r).pci_revision = Some(0x100),
            &["machine.gpu.pci_revision"],
        );
        rejects(|r| gpu(r).vram_mb = Some(0), &["machine.gpu.vram_mb"]);
        rejects(
            |r| gpu(r).vram_mb = Some(MAX_VRAM_MB + 1),
            &["machine.gpu.vram_mb"],
        );
        rejects(
            |r| gpu(r).max_core_clock_mhz = Some(0),
            &["machine.gpu.max_core_clock_mhz"],
        );
        rejects(
            |r| gpu(r).max_core_clock_mhz = Some(10_001),
            &["machine.gpu.max_core_clock_mhz"],
        );
        for bad in [
            "4", "4.", ".6", "4.6.0", "100.1", "4.600", "4,6", "v4.6", "", "4.6 ",
        ] {
            rejects(
                |r| gpu(r).max_gl_version = Some(bad.into()),
                &["machine.gpu.max_gl_version"],
            );
        }
        rejects(
            |r| gpu(r).max_glsl_version = Some("4.60 NVIDIA".into()),
            &["machine.gpu.max_glsl_version"],
        );
        // Unicode digits are not digits here.
        assert!(!is_gl_version("٤.٦"));
        assert!(is_gl_version("3.3") && is_gl_version("4.60") && is_gl_version("10.0"));

        // Every fact at fault at once, each with its own path.
        let mut run = valid();
        run.machine.gpu = Some(GpuFacts {
            pci_vendor_id: Some(u32::MAX),
            pci_device_id: Some(u32::MAX),
            pci_revision: Some(u32::MAX),
            vram_mb: Some(0),
            max_core_clock_mhz: Some(u32::MAX),
            max_gl_version: Some("x".repeat(300)),
            max_glsl_version: Some("4".into()),
        });
        let errs = errors(&run);
        let got: Vec<&str> = errs.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(
            got,
            [
                "machine.gpu.pci_vendor_id",
                "machine.gpu.pci_device_id",
                "machine.gpu.pci_revision",
                "machine.gpu.vram_mb",
                "machine.gpu.max_core_clock_mhz",
                "machine.gpu.max_gl_version",
                "machine.gpu.max_glsl_version",
            ],
            "{errs}"
        );
        // A long bad value is not echoed whole.
        assert!(errs.0[5].message.len() < 120, "{}", errs.0[5].message);
    }
}
