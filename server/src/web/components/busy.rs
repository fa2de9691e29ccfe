//! The warning a run page shows when the machine was busy while scenes were measured.

use crate::web::charts::fmt_sig;
use glperf_shared::{LoadInfo, Run};
use maud::{html, Markup};

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_owned(), |f| format!("{}%", fmt_sig(f * 100.0)))
}

/// What was measured of the machine's load during one scene.
pub fn load_text(l: &LoadInfo) -> String {
    let mhz = match (l.cpu_mhz_min, l.cpu_mhz_max) {
        (Some(a), Some(b)) => format!(", CPU clock {}–{} MHz", fmt_sig(a), fmt_sig(b)),
        _ => String::new(),
    };
    format!(
        "other processes {} of the CPUs, hypervisor steal {}, load average {}{mhz}",
        pct(l.other_busy_frac),
        pct(l.steal_frac),
        l.loadavg_1m.map_or_else(|| "–".to_owned(), fmt_sig),
    )
}

/// A warning naming the scenes measured on a busy machine and what was measured; nothing when
/// the machine was quiet (or the agent did not record its load).
pub fn busy_warning(run: &Run) -> Markup {
    let busy: Vec<(u8, &LoadInfo)> = run
        .scenes
        .iter()
        .filter_map(|s| {
            s.diagnostics
                .load
                .as_ref()
                .filter(|l| l.busy)
                .map(|l| (s.scene, l))
        })
        .collect();
    if busy.is_empty() {
        return html! {};
    }
    let names: Vec<String> = busy.iter().map(|(n, _)| n.to_string()).collect();
    html! {
        section.warning.busy-warning role="alert" {
            strong { "The machine was busy" }
            " while scene" @if busy.len() > 1 { "s" } " " (names.join(", ")) " "
            @if busy.len() > 1 { "were" } @else { "was" } " measured: other work took enough of it to make these numbers slower or noisier than the hardware is. The API flags this run "
            code { "busy: true" } "."
            ul {
                @for (n, l) in &busy {
                    li { "Scene " (n) ": " (load_text(l)) "." }
                }
            }
        }
    }
}
