//! "Error bars hold for 9 of 10 runs": the self-audit of the agents' intervals
//! ([`glperf_shared::audit`]) as a page shows it, with its verdict.

use super::format::count;
use crate::db::derived::AuditTotal;
use glperf_shared::audit::{CiAudit, Verdict};
use maud::{html, Markup};

/// What the verdict means, for the badge's tooltip.
fn explain(v: Verdict) -> &'static str {
    match v {
        Verdict::Holds => "As many intervals hold as honest 95% intervals would.",
        Verdict::TooNarrow => "Fewer intervals hold than honest 95% intervals give in 95% of groups this size: the bars are too narrow (or the runs come from machines that are not alike).",
        Verdict::TooWide => "The median half-width is over 3 × 1.96 × the spread of the runs' means: the bars are wider than the runs need.",
        Verdict::TooFew => "Fewer than 5 runs measured on a machine that was not busy: no verdict.",
    }
}

/// The audit sentence with its verdict: flagged (`audit-low`) when the bars are too narrow,
/// marked `audit-wide` when too wide, `audit-few` when the runs are too few.
pub fn audit_badge(a: &CiAudit) -> Markup {
    let title = format!(
        "Runs whose 95% interval of the mean frame time contains the median of the other runs of the group (GPU × driver × scene; runs on a busy machine left out). Honest intervals hold for a little under 19 of 20. {}",
        explain(a.verdict)
    );
    html! {
        span.audit.audit-low[a.verdict == Verdict::TooNarrow]
            .audit-wide[a.verdict == Verdict::TooWide]
            .audit-few[a.verdict == Verdict::TooFew]
            data-verdict=(a.verdict.as_str()) title=(title) {
            (a.sentence())
        }
    }
}

/// One GPU's audits over its audited driver versions in one cell (each group against its own
/// medians), with the worst verdict: scene pages list a thousand GPUs, so the cell stays one
/// short line.
pub fn audit_over_drivers(a: &AuditTotal) -> Markup {
    let total = a.audit();
    let v = total.verdict;
    html! {
        span.audit.audit-low[v == Verdict::TooNarrow] .audit-wide[v == Verdict::TooWide]
            data-verdict=(v.as_str())
            title="Summed over the GPU's driver versions with at least 5 runs each (runs on a busy machine left out), with the worst verdict of them; per version on the GPU page." {
            (total.sentence())
            @if a.drivers > 1 {
                " (" (count(a.drivers, "driver"))
                @if a.too_narrow > 0 { ", " (a.too_narrow) " too narrow" }
                @if a.too_wide > 0 { ", " (a.too_wide) " too wide" }
                ")"
            }
        }
    }
}
