//! Summary cell → bar, and the choice between a linear and a log value axis.

use crate::db::api::SceneSummary;
use crate::web::charts::{fps_note, Bar, BarChart, LOG_SPAN};
use crate::web::params::Params;
use maud::{html, Markup};

/// The bar of one GPU's summary cell: median FPS, whiskers at the quartiles, linked to the GPU's
/// page. `None` when the scene was never measured there.
pub fn summary_bar(name: &str, slug: &str, s: &SceneSummary, marked: bool) -> Option<Bar> {
    let fps = s.median_fps?;
    Some(Bar {
        label: name.to_owned(),
        key: slug.to_owned(),
        href: Some(format!("/gpus/{slug}")),
        value: fps,
        low: s.q1_fps,
        high: s.q3_fps,
        marked,
        note: fps_note(fps),
    })
}

/// The value axis a page's bar charts use: log with `?scale=log`, else linear (the thesis's
/// charts were linear, and a linear bar reads as "how many times faster" at a glance).
pub fn log_scale(params: &Params) -> bool {
    params.get("scale") == Some("log")
}

/// Links to switch the bar charts of the page at `path` between a linear and a log axis, saying
/// which one is shown; nothing when no chart of the page spans more than [`LOG_SPAN`].
pub fn scale_switch(path: &str, params: &Params, charts: &[&[Bar]]) -> Markup {
    let span = charts
        .iter()
        .map(|bars| BarChart::span(bars))
        .fold(1.0f64, f64::max);
    if span <= LOG_SPAN && !log_scale(params) {
        return html! {};
    }
    let log = log_scale(params);
    html! {
        p.scale-switch {
            "Value axis: "
            @if log {
                a href={ (path) (params.with("scale", None)) } { "linear" } " · " strong { "log (shown)" }
            } @else {
                strong { "linear (shown)" } " · " a href={ (path) (params.with("scale", Some("log"))) } { "log" }
            }
            " — the values span " (format!("{span:.0}")) "×; on a linear axis the slowest bars are hard to see."
        }
    }
}
