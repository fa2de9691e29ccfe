//! What each GPU is, in the thesis's style ("GPU clock: 600 MHz, OpenGL 3.2"): clock, video
//! memory, highest GL version, PCI device and first-seen date, as table columns, a GPU page
//! section and export columns. Whatever no run reported is "—", never guessed.

use crate::db::facts::{GpuFactsEntry, StoredGpuFacts};
use crate::web::components::format::day;
use crate::web::table::Cell;
use maud::{html, Markup};

/// What an unknown fact shows.
pub const UNKNOWN: &str = "—";

/// The export columns of the facts, after a row's other columns: the run's `machine.gpu`
/// names, the driver that reported them, the PCI ID database's names and the GPU's first-seen
/// date.
pub const EXPORT_COLUMNS: [&str; 11] = [
    "pci_vendor_id",
    "pci_device_id",
    "pci_revision",
    "vram_mb",
    "max_core_clock_mhz",
    "max_gl_version",
    "max_glsl_version",
    "driver_version",
    "pci_vendor_name",
    "pci_device_name",
    "first_seen",
];

fn int(v: Option<i64>) -> Cell {
    v.map_or(Cell::Num(None), Cell::Int)
}

fn text(v: Option<&str>) -> Cell {
    Cell::Text(v.unwrap_or_default().to_owned())
}

/// The values of [`EXPORT_COLUMNS`] for one GPU (empty or `null` where unknown).
pub fn export_cells(entry: Option<&GpuFactsEntry>) -> [Cell; 11] {
    let f = entry.and_then(|e| e.facts.as_ref());
    [
        int(f.and_then(|f| f.pci_vendor_id)),
        int(f.and_then(|f| f.pci_device_id)),
        int(f.and_then(|f| f.pci_revision)),
        int(f.and_then(|f| f.vram_mb)),
        int(f.and_then(|f| f.max_core_clock_mhz)),
        text(f.and_then(|f| f.max_gl_version.as_deref())),
        text(f.and_then(|f| f.max_glsl_version.as_deref())),
        text(f.and_then(|f| f.driver_version.as_deref())),
        text(f.and_then(|f| f.pci_vendor_name.as_deref())),
        text(f.and_then(|f| f.pci_device_name.as_deref())),
        text(entry.map(|e| e.first_seen.as_str())),
    ]
}

/// `700 MHz`.
pub fn clock(f: Option<&StoredGpuFacts>) -> String {
    f.and_then(|f| f.max_core_clock_mhz)
        .map_or_else(|| UNKNOWN.to_owned(), |mhz| format!("{mhz} MHz"))
}

/// `512 MB`, `1.5 GB`, `24 GB`.
pub fn vram(f: Option<&StoredGpuFacts>) -> String {
    match f.and_then(|f| f.vram_mb) {
        None => UNKNOWN.to_owned(),
        Some(mb) if mb < 1024 => format!("{mb} MB"),
        Some(mb) if mb % 1024 == 0 => format!("{} GB", mb / 1024),
        Some(mb) => format!("{:.1} GB", mb as f64 / 1024.0),
    }
}

/// `4.6`.
pub fn max_gl(f: Option<&StoredGpuFacts>) -> String {
    f.and_then(|f| f.max_gl_version.clone())
        .unwrap_or_else(|| UNKNOWN.to_owned())
}

/// `10de:06c0`, with ` rev a3` when the revision is known; `None` without both ids.
pub fn pci_ids(f: &StoredGpuFacts) -> Option<String> {
    let (v, d) = (f.pci_vendor_id?, f.pci_device_id?);
    let mut s = format!("{v:04x}:{d:04x}");
    if let Some(r) = f.pci_revision {
        s.push_str(&format!(" rev {r:02x}"));
    }
    Some(s)
}

/// The chip of a PCI ID database device name: `GF100` of `GF100 [GeForce GTX 480]` (the
/// bracket holds the marketing names, often several, which the GPU column already says).
pub fn chip(device_name: &str) -> &str {
    match device_name.split_once(" [") {
        Some((chip, _)) if !chip.trim().is_empty() => chip.trim(),
        _ => device_name,
    }
}

/// The PCI device in a table cell: its chip from the PCI ID database (the whole name on hover)
/// over its ids, or the ids alone.
pub fn pci_device(f: Option<&StoredGpuFacts>) -> Markup {
    let Some(f) = f else {
        return html! { (UNKNOWN) };
    };
    match (pci_ids(f), &f.pci_device_name) {
        (None, _) => html! { (UNKNOWN) },
        (Some(ids), Some(name)) => {
            let full = match &f.pci_vendor_name {
                Some(v) => format!("{v} {name}"),
                None => name.clone(),
            };
            html! {
                span.pci-name title=(full) { (chip(name)) }
                br; span.pci-ids { (ids) }
            }
        }
        (Some(ids), None) => html! { span.pci-ids { (ids) } },
    }
}

/// A version as a number that sorts: `4.6` → 4.06, `10.1` → 10.01.
fn version_key(v: &str) -> Option<f64> {
    let (major, minor) = v.split_once('.')?;
    Some(major.parse::<f64>().ok()? + minor.parse::<f64>().ok()? / 100.0)
}

/// The sort keys of the fact columns (`?sort=`), their headings and units.
pub const SORT_KEYS: [(&str, &str); 5] = [
    ("clock", "Clock"),
    ("vram", "VRAM"),
    ("gl", "Max GL"),
    ("pci", "PCI device"),
    ("first_seen", "First seen"),
];

/// The value fact column `key` sorts by; `None` sorts last in either direction.
pub fn sort_value(key: &str, entry: Option<&GpuFactsEntry>) -> Option<f64> {
    let f = entry.and_then(|e| e.facts.as_ref());
    match key {
        "clock" => f?.max_core_clock_mhz.map(|v| v as f64),
        "vram" => f?.vram_mb.map(|v| v as f64),
        "gl" => version_key(f?.max_gl_version.as_deref()?),
        "pci" => {
            let f = f?;
            Some((f.pci_vendor_id? * 0x10000 + f.pci_device_id?) as f64)
        }
        "first_seen" => chrono::DateTime::parse_from_rfc3339(&entry?.first_seen)
            .ok()
            .map(|t| t.timestamp_millis() as f64),
        _ => None,
    }
}

/// Sorts `items` by fact column `key` when it is one (returns whether it was): GPUs whose fact
/// is unknown last whatever the direction, by name among themselves.
pub fn sort_by_fact<T>(
    items: &mut [T],
    key: &str,
    desc: bool,
    entry: impl Fn(&T) -> Option<&GpuFactsEntry>,
    name: impl Fn(&T) -> &str,
) -> bool {
    use std::cmp::Ordering;
    if !SORT_KEYS.iter().any(|(k, _)| *k == key) {
        return false;
    }
    items.sort_by(|a, b| {
        match (sort_value(key, entry(a)), sort_value(key, entry(b))) {
            (Some(x), Some(y)) => {
                let o = x.total_cmp(&y);
                if desc {
                    o.reverse()
                } else {
                    o
                }
            }
            (Some(_), None) => Ordering::Less,
            (None, Some(_)) => Ordering::Greater,
            (None, None) => Ordering::Equal,
        }
        .then_with(|| name(a).to_lowercase().cmp(&name(b).to_lowercase()))
    });
    true
}

/// The `<td>`s of the fact columns, in [`SORT_KEYS`] order, each with the `data-value` the
/// page's sorting script reads (empty when unknown).
pub fn cells(entry: Option<&GpuFactsEntry>) -> Markup {
    let f = entry.and_then(|e| e.facts.as_ref());
    let value = |key: &str| sort_value(key, entry).map_or_else(String::new, |v| v.to_string());
    let glsl = f.and_then(|f| f.max_glsl_version.as_deref());
    html! {
        td.num.fact data-value=(value("clock")) { (clock(f)) }
        td.num.fact data-value=(value("vram")) { (vram(f)) }
        td.num.fact data-value=(value("gl")) title=[glsl.map(|g| format!("GLSL {g}"))] { (max_gl(f)) }
        td.fact data-value=(value("pci")) { (pci_device(f)) }
        td.fact data-value=(value("first_seen")) {
            @match entry { Some(e) => { (day(&e.first_seen)) } None => { (UNKNOWN) } }
        }
    }
}

/// The GPU page's "What it is" list: every fact, who reported it, and the first-seen date.
pub fn gpu_section(entry: Option<&GpuFactsEntry>) -> Markup {
    let f = entry.and_then(|e| e.facts.as_ref());
    let glsl = f.and_then(|f| f.max_glsl_version.as_deref());
    html! {
        dl.facts {
            dt { "GPU clock" } dd.fact-clock { (clock(f)) }
            dt { "Video memory" } dd.fact-vram { (vram(f)) }
            dt { "OpenGL" } dd.fact-gl {
                @if f.and_then(|f| f.max_gl_version.as_ref()).is_some() {
                    (max_gl(f)) " core" @if let Some(g) = glsl { " (GLSL " (g) ")" }
                } @else { (UNKNOWN) }
            }
            dt { "PCI device" } dd.fact-pci {
                @match f.and_then(|f| pci_ids(f).map(|ids| (f, ids))) {
                    Some((f, ids)) => {
                        @if let Some(v) = &f.pci_vendor_name { (v) " " }
                        @if let Some(d) = &f.pci_device_name { (d) " " }
                        "(" code { (ids) } ")"
                    }
                    None => { (UNKNOWN) }
                }
            }
            dt { "First seen" } dd.fact-first-seen {
                @match entry { Some(e) => { (day(&e.first_seen)) } None => { (UNKNOWN) } }
            }
        }
        @match f {
            Some(f) => p.note {
                "As reported by the newest run that reported any, on "
                (day(&f.reported_at))
                @if let Some(d) = &f.driver_version { " with driver " (d) }
                ". “—”: not reported."
            },
            None => p.note {
                "No run of this GPU reported what it is (agents before this feature did not, and a "
                "software renderer has no PCI device)."
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(f: Option<StoredGpuFacts>) -> GpuFactsEntry {
        GpuFactsEntry {
            first_seen: "2026-12-14T18:36:00.000Z".into(),
            facts: f,
        }
    }

    fn gtx480() -> StoredGpuFacts {
        StoredGpuFacts {
            pci_vendor_id: Some(0x10de),
            pci_device_id: Some(0x06c0),
            pci_revision: Some(0xa3),
            vram_mb: Some(1536),
            max_core_clock_mhz: Some(700),
            max_gl_version: Some("4.6".into()),
            max_glsl_version: Some("4.60".into()),
            driver_version: Some("390.157".into()),
            reported_at: "2026-12-15T00:00:00Z".into(),
            pci_vendor_name: Some("NVIDIA Corporation".into()),
            pci_device_name: Some("GF100 [GeForce GTX 480]".into()),
        }
    }

    #[test]
    fn facts_read_like_the_thesis_and_unknown_is_a_dash() {
        let f = gtx480();
        assert_eq!(clock(Some(&f)), "700 MHz");
        assert_eq!(vram(Some(&f)), "1.5 GB");
        assert_eq!(max_gl(Some(&f)), "4.6");
        assert_eq!(pci_ids(&f).as_deref(), Some("10de:06c0 rev a3"));
        let cell = pci_device(Some(&f)).into_string();
        assert!(cell.contains(">GF100<"), "{cell}");
        assert!(cell.contains(r#"title="NVIDIA Corporation GF100 [GeForce GTX 480]""#));
        assert_eq!(
            chip("TigerLake-LP GT2 [Iris Xe Graphics]"),
            "TigerLake-LP GT2"
        );
        assert_eq!(chip("GH100[H100 SXM5 80GB]"), "GH100[H100 SXM5 80GB]");
        assert_eq!(chip("[Radeon]"), "[Radeon]");
        let small = StoredGpuFacts {
            vram_mb: Some(512),
            ..StoredGpuFacts::default()
        };
        assert_eq!(vram(Some(&small)), "512 MB");
        let big = StoredGpuFacts {
            vram_mb: Some(24576),
            ..StoredGpuFacts::default()
        };
        assert_eq!(vram(Some(&big)), "24 GB");
        for s in [clock(None), vram(None), max_gl(None), clock(Some(&small))] {
            assert_eq!(s, UNKNOWN);
        }
        assert_eq!(pci_device(None).into_string(), UNKNOWN);
        assert_eq!(pci_device(Some(&small)).into_string(), UNKNOWN);
        let html = cells(Some(&entry(None))).into_string();
        assert_eq!(html.matches(UNKNOWN).count(), 4, "{html}");
        assert!(html.contains("2026-12-14"), "{html}");
    }

    #[test]
    fn fact_sorting_puts_unknown_last_both_ways() {
        let mut items = vec![
            ("b", entry(None)),
            ("a", entry(Some(gtx480()))),
            (
                "c",
                entry(Some(StoredGpuFacts {
                    max_core_clock_mhz: Some(2100),
                    max_gl_version: Some("4.5".into()),
                    ..StoredGpuFacts::default()
                })),
            ),
        ];
        let names = |v: &[(&str, GpuFactsEntry)]| v.iter().map(|x| x.0).collect::<String>();
        assert!(sort_by_fact(
            &mut items,
            "clock",
            true,
            |x| Some(&x.1),
            |x| x.0
        ));
        assert_eq!(names(&items), "cab");
        assert!(sort_by_fact(
            &mut items,
            "clock",
            false,
            |x| Some(&x.1),
            |x| x.0
        ));
        assert_eq!(names(&items), "acb");
        assert!(sort_by_fact(
            &mut items,
            "gl",
            true,
            |x| Some(&x.1),
            |x| x.0
        ));
        assert_eq!(names(&items), "acb");
        assert!(sort_by_fact(
            &mut items,
            "vram",
            false,
            |x| Some(&x.1),
            |x| x.0
        ));
        assert_eq!(names(&items), "abc");
        assert!(!sort_by_fact(
            &mut items,
            "name",
            false,
            |x| Some(&x.1),
            |x| x.0
        ));
        assert_eq!(version_key("4.10"), Some(4.1));
        assert!(version_key("4.6") < version_key("4.10"));
    }

    #[test]
    fn exports_one_column_per_fact() {
        let cells = export_cells(Some(&entry(Some(gtx480()))));
        assert_eq!(cells[0], Cell::Int(0x10de));
        assert_eq!(cells[3], Cell::Int(1536));
        assert_eq!(cells[5], Cell::Text("4.6".into()));
        assert_eq!(cells[7], Cell::Text("390.157".into()));
        let none = export_cells(None);
        assert_eq!(none[0], Cell::Num(None));
        assert_eq!(none[10], Cell::Text(String::new()));
    }
}
