//! The stability-check section (`glperf-agent check`): which extreme cases a run's shaders
//! failed, shown on the GPU page (its newest checked run) and on the run page.

use super::format::{count, day};
use crate::db::pages::StoredRun;
use crate::web::charts::fmt_sig;
use glperf_shared::CheckReport;
use maud::{html, Markup};

/// The check report of `run`, or how to get one.
pub fn check_section(run: Option<&StoredRun>) -> Markup {
    let Some(stored) = run else {
        return html! {
            p.note {
                "No stability check submitted yet. Run " code { "glperf-agent check" }
                " on this GPU to test the shaders on extreme cases."
            }
        };
    };
    let Some(report): Option<&CheckReport> = stored.run.check.as_ref() else {
        return html! {};
    };
    let failed: Vec<_> = report.cases.iter().filter(|c| !c.passed).collect();
    html! {
        p {
            "From run " a href={ "/runs/" (stored.run.id) } { (stored.run.id) }
            " of " (day(&stored.run.started_at.to_rfc3339())) ": "
            @if report.passed && failed.is_empty() {
                strong.pass { "every case finite and bounded" }
                " (" (count(report.cases.len(), "case")) ")."
            } @else {
                strong.fail { (failed.len()) " of " (count(report.cases.len(), "case")) " failed" } "."
            }
        }
        @if !failed.is_empty() {
            (cases_table(&failed))
        }
        details {
            summary { "All " (count(report.cases.len(), "case")) }
            (cases_table(&report.cases.iter().collect::<Vec<_>>()))
        }
    }
}

fn cases_table(cases: &[&glperf_shared::CheckCase]) -> Markup {
    html! {
        div.table-wrap { table.cases {
            thead { tr {
                th { "case" } th.num { "scene" } th.num { "size" } th.num { "non-finite px" }
                th.num { "out-of-range px" } th.num { "max offset (texels)" }
                th.num { "max iterations" } th { "result" } th { "detail" }
            } }
            tbody {
                @for c in cases {
                    tr.failed-row[!c.passed] {
                        td { code { (c.case) } }
                        td.num { (c.scene) }
                        td.num { (c.width) "×" (c.height) }
                        td.num { (c.nonfinite_pixels) }
                        td.num { (c.out_of_range_pixels) }
                        td.num { (fmt_sig(c.max_offset_texels)) }
                        td.num { (c.max_iterations) }
                        td { @if c.passed { "passed" } @else { strong.fail { "failed" } } }
                        td { (c.detail.as_deref().unwrap_or("")) }
                    }
                }
            }
        } }
    }
}
