//! "Error bars hold for 9 of 10 runs": the self-audit of the agents' intervals
//! ([`glperf_shared::audit`]) as a page shows it.

use super::format::count;
use crate::db::derived::AuditTotal;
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

/// One GPU's audits over its driver versions in one cell (each group against its own median):
/// scene pages list a thousand GPUs, so the cell stays one short line.
pub fn audit_over_drivers(a: &AuditTotal) -> Markup {
    let total = a.audit();
    let low = total.fraction() <= LOW_FRACTION;
    html! {
        span.audit.audit-low[low] title="Summed over the GPU's driver versions with at least 5 runs each; per version on the GPU page." {
            (total.sentence())
            @if a.drivers > 1 { " (" (count(a.drivers, "driver")) ")" }
        }
    }
}
