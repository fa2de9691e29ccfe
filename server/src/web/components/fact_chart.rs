//! A scene's FPS against one fact of the GPUs (`/scenes/{n}?fact=vram`, `?fact=clock`): one
//! point per GPU that reported the fact, coloured by vendor; the GPUs that did not are counted
//! under the chart, never placed on it.

use crate::db::facts::GpuFactsEntry;
use crate::db::pages::SummaryRow;
use crate::web::charts::{fmt_sig, xy_chart, Axis, Mark, Series, XyChart};
use crate::web::params::Params;
use maud::{html, Markup};
use std::collections::{BTreeMap, HashMap};

/// A fact the chart can put on its x axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fact {
    Vram,
    Clock,
}

impl Fact {
    pub const ALL: [Fact; 2] = [Fact::Vram, Fact::Clock];

    /// The `?fact=` value.
    pub fn key(self) -> &'static str {
        match self {
            Fact::Vram => "vram",
            Fact::Clock => "clock",
        }
    }

    /// What `?fact=` names, if it names a fact.
    pub fn parse(s: &str) -> Option<Fact> {
        Fact::ALL.into_iter().find(|f| f.key() == s)
    }

    fn words(self) -> &'static str {
        match self {
            Fact::Vram => "video memory",
            Fact::Clock => "core clock",
        }
    }

    fn axis(self) -> Axis<'static> {
        match self {
            // In GiB, so the log axis ticks fall on 1, 2, 5, 10, 20 GB.
            Fact::Vram => Axis::log("dedicated video memory (GB, log scale)"),
            Fact::Clock => Axis::linear("highest core clock (MHz)"),
        }
    }

    /// The fact of one GPU where the chart places it (VRAM in GiB, clock in MHz), and as the
    /// tooltip says it; `None` when no run reported it.
    pub fn of(self, entry: Option<&GpuFactsEntry>) -> Option<(f64, String)> {
        let f = entry?.facts.as_ref()?;
        match self {
            Fact::Vram => {
                let mb = f.vram_mb.filter(|v| *v > 0)?;
                Some((mb as f64 / 1024.0, format!("{mb} MB")))
            }
            Fact::Clock => {
                let mhz = f.max_core_clock_mhz.filter(|v| *v > 0)?;
                Some((mhz as f64, format!("{mhz} MHz")))
            }
        }
    }
}

/// The points of the chart: per vendor, (fact, median FPS) of each measured GPU that reported
/// the fact; and how many measured GPUs did not.
pub fn points(
    rows: &[SummaryRow],
    facts: &HashMap<i64, GpuFactsEntry>,
    fact: Fact,
) -> (Vec<Series>, usize) {
    let mut by_vendor: BTreeMap<&str, Series> = BTreeMap::new();
    let mut left_out = 0;
    for r in rows {
        let Some(fps) = r.summary.median_fps.filter(|f| *f > 0.0) else {
            continue;
        };
        let Some((x, said)) = fact.of(facts.get(&r.gpu_id)) else {
            left_out += 1;
            continue;
        };
        let s = by_vendor
            .entry(r.vendor.as_str())
            .or_insert_with(|| Series::new(r.vendor.clone(), r.vendor.clone(), Mark::Points));
        s.points.push((x, fps));
        s.labels.push(format!(
            "{}: {said}, {} FPS (n={})",
            r.name,
            fmt_sig(fps),
            r.summary.runs
        ));
    }
    (by_vendor.into_values().collect(), left_out)
}

/// The links that choose the fact (the chosen one in bold) and, when one is chosen, the chart
/// and how many GPUs it leaves out.
pub fn section(
    n: u8,
    params: &Params,
    rows: &[SummaryRow],
    facts: &HashMap<i64, GpuFactsEntry>,
) -> Markup {
    let chosen = params.get("fact").and_then(Fact::parse);
    let link = |f: Fact| params.with_many(&[("fact", Some(f.key())), ("format", None)]);
    html! {
        p.note.fact-links {
            "FPS against: "
            @for (i, f) in Fact::ALL.into_iter().enumerate() {
                @if i > 0 { " · " }
                @if chosen == Some(f) { strong { (f.words()) } }
                @else { a href={ "/scenes/" (n) (link(f)) } { (f.words()) } }
            }
            @if chosen.is_some() {
                " · " a href={ "/scenes/" (n) (params.with_many(&[("fact", None), ("format", None)])) } { "no chart" }
            }
        }
        @if let Some(fact) = chosen {
            (chart(n, fact, rows, facts))
        }
    }
}

fn chart(n: u8, fact: Fact, rows: &[SummaryRow], facts: &HashMap<i64, GpuFactsEntry>) -> Markup {
    let (series, left_out) = points(rows, facts, fact);
    let plotted: usize = series.iter().map(|s| s.points.len()).sum();
    let note = format!(
        "{plotted} GPU{} plotted; {left_out} measured GPU{} left out because no run of {} reported its {}.",
        if plotted == 1 { "" } else { "s" },
        if left_out == 1 { "" } else { "s" },
        if left_out == 1 { "it" } else { "them" },
        fact.words()
    );
    html! {
        @if plotted == 0 {
            p.empty.fact-left-out { "No GPU that measured this scene reported its " (fact.words()) "; " (left_out) " left out." }
        } @else {
            (xy_chart(&XyChart {
                id: format!("chart-fact-{}", fact.key()),
                title: format!("Scene {n}: median FPS against {}", fact.words()),
                x: fact.axis(),
                y: Axis::log("median frames per second (log scale)"),
                series,
                caption: Some(format!(
                    "One point per GPU: the median FPS of its runs against the {} its newest run \
                     reported. {note}",
                    fact.words()
                )),
            }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::api::SceneSummary;
    use crate::db::facts::StoredGpuFacts;

    fn row(id: i64, vendor: &str, fps: Option<f64>) -> SummaryRow {
        SummaryRow {
            gpu_id: id,
            slug: format!("gpu-{id}"),
            name: format!("GPU {id}"),
            vendor: vendor.into(),
            software: false,
            suite_version: "s".into(),
            summary: SceneSummary {
                scene: 1,
                runs: 3,
                failed_runs: 0,
                median_fps: fps,
                q1_fps: fps,
                q3_fps: fps,
                best_fps: fps,
                best_run_id: None,
                median_frame_ms: None,
            },
        }
    }

    #[test]
    fn only_gpus_with_the_fact_are_plotted_and_the_rest_counted() {
        let rows = vec![
            row(1, "NVIDIA", Some(300.0)),
            row(2, "AMD", Some(200.0)),
            row(3, "NVIDIA", Some(100.0)),
            row(4, "Intel", None),
        ];
        let facts: HashMap<i64, GpuFactsEntry> = [
            (1, Some(1536), Some(700)),
            (2, Some(16368), None),
            (3, None, None),
        ]
        .into_iter()
        .map(|(id, vram, clock)| {
            (
                id,
                GpuFactsEntry {
                    first_seen: "2026-01-01T00:00:00Z".into(),
                    facts: Some(StoredGpuFacts {
                        vram_mb: vram,
                        max_core_clock_mhz: clock,
                        ..StoredGpuFacts::default()
                    }),
                },
            )
        })
        .collect();
        let (series, left_out) = points(&rows, &facts, Fact::Vram);
        assert_eq!(left_out, 1);
        let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["AMD", "NVIDIA"]);
        assert_eq!(series[1].points, [(1.5, 300.0)]);
        assert_eq!(series[1].labels, ["GPU 1: 1536 MB, 300 FPS (n=3)"]);
        let (series, left_out) = points(&rows, &facts, Fact::Clock);
        assert_eq!((series.len(), left_out), (1, 2));

        let html = chart(1, Fact::Vram, &rows, &facts).into_string();
        assert!(
            html.contains("2 GPUs plotted; 1 measured GPU left out"),
            "{html}"
        );
        assert!(html.contains("<svg"), "{html}");
        let html = chart(1, Fact::Clock, &[row(4, "Intel", Some(5.0))], &facts).into_string();
        assert!(html.contains("No GPU that measured this scene reported its core clock"));
        assert_eq!(Fact::parse("vram"), Some(Fact::Vram));
        assert_eq!(Fact::parse("gl"), None);
    }
}
