//! "Error bars hold for 9 of 10 runs": the self-audit of the agents' intervals
//! ([`glperf_shared::audit`]) as a page shows it.

use glperf_shared::audit::CiAudit;
use maud::{html, Markup};

/// At or below this fraction of holding intervals the audit is flagged: honest 95% intervals
/// hold for about 19 of 20 runs, and 8 of 10 or fewer happens to them less than one time in ten.
pub const LOW_FRACTION: f64 = 0.8;

/// The audit sentence, flagged when the intervals hold too rarely.
pub fn audit_badge(a: &CiAudit) -> Markup {
    let low = a.fraction() <= LOW_FRACTION;
    html! {
        span.audit.audit-low[low] title="Runs whose 95% interval of the mean frame time contains the median of the group (GPU × driver × scene, at least 5 runs). Honest intervals hold for about 19 of 20." {
            (a.sentence())
        }
    }
}

/// One GPU's audits over its drivers in one cell: the runs of every audited driver group
/// together (each group against its own median), with the per-driver figures in the tooltip.
/// Scene pages list a thousand GPUs, so the cell stays one short line.
pub fn audit_over_drivers(audits: &[(&str, CiAudit)]) -> Markup {
    let total = CiAudit {
        runs: audits.iter().map(|(_, a)| a.runs).sum(),
        holding: audits.iter().map(|(_, a)| a.holding).sum(),
    };
    let low = total.fraction() <= LOW_FRACTION;
    let detail = audits
        .iter()
        .map(|(d, a)| format!("{d}: {} of {}", a.holding, a.runs))
        .collect::<Vec<_>>()
        .join("; ");
    html! {
        @if !audits.is_empty() {
            span.audit.audit-low[low] title=(detail) {
                (total.sentence())
                @if audits.len() > 1 { " (" (audits.len()) " drivers)" }
            }
        }
    }
}
