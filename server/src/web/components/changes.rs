//! The table of changes between driver versions, on `/changes` and on a GPU page.

use super::format::{change_text, ci_text, day, fmt_sig};
use crate::db::derived::ChangeRow;
use crate::stats::RatioCi;
use crate::web::layout;
use maud::{html, Markup};

/// The table of changes; `with_gpu` adds the GPU column (the GPU page leaves it out).
pub fn changes_table(changes: &[ChangeRow], with_gpu: bool) -> Markup {
    html! {
        div.table-wrap { table.results.changes {
            thead { tr {
                @if with_gpu { th { "GPU" } }
                th { "scene" } th { "from driver" } th { "to driver" } th.num { "runs" }
                th.num { "change" } th.num { "ratio (95% CI)" } th { "suite" } th { "first run of new driver" }
            } }
            tbody {
                @for c in changes {
                    @let r = RatioCi { ratio: c.ratio, low: c.ci_low, high: c.ci_high };
                    tr data-gpu=(c.gpu.slug) data-scene=(c.scene) data-ratio=(c.ratio) {
                        @if with_gpu { td { a href={ "/gpus/" (c.gpu.slug) } { (c.gpu.name) } } }
                        td { a href={ "/scenes/" (c.scene) } { (c.scene) } }
                        td { (c.from_driver) }
                        td { (c.to_driver) }
                        td.num { (c.from_runs) " → " (c.to_runs) }
                        td.num { strong.faster[c.ratio > 1.0].slower[c.ratio < 1.0] { (change_text(c.ratio)) } }
                        td.num { "×" (fmt_sig(c.ratio)) br; span.spread { (ci_text(&r)) } }
                        td { code { (layout::short_suite(&c.suite_version)) } }
                        td { (day(&c.to_first_seen)) }
                    }
                }
            }
        } }
    }
}
