//! The page shell shared by every page, and the selectors and links around a page's content
//! (suite selector, export links). Pieces of content live in [`super::components`].

use super::components::format::{count, day};
use super::params::Params;
use crate::db::pages::Suite;
use maud::{html, Markup, DOCTYPE};

/// Which navigation entry is highlighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nav {
    Results,
    Scene(u8),
    Compare,
    Changes,
    Reference,
    None,
}

/// A whole HTML page. CSS and JS come from `/static/` (the CSP allows nothing inline).
pub fn page(title: &str, nav: Nav, content: &Markup) -> Markup {
    html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                title { (title) " · glperf" }
                link rel="stylesheet" href="/static/app.css";
                link rel="icon" href="/static/favicon.svg" type="image/svg+xml";
                script src="/static/app.js" defer {}
            }
            body {
                header.site {
                    a.brand href="/" { "glperf" }
                    nav {
                        a href="/" aria-current=[(nav == Nav::Results).then_some("page")] { "All results" }
                        @for n in glperf_shared::scenes::ids() {
                            a href={ "/scenes/" (n) } aria-current=[(nav == Nav::Scene(n)).then_some("page")] { "Scene " (n) }
                        }
                        a href="/compare" aria-current=[(nav == Nav::Compare).then_some("page")] { "Compare" }
                        a href="/changes" aria-current=[(nav == Nav::Changes).then_some("page")] { "Driver changes" }
                        a href="/reference/thesis-2012" aria-current=[(nav == Nav::Reference).then_some("page")] { "Thesis 2012" }
                        a href="/api/openapi.json" { "API" }
                    }
                }
                main { (content) }
                footer.site {
                    "glperf — OpenGL parallax-mapping benchmark results. "
                    "Submit your own: " code { "glperf-agent --server http://HOST:PORT" }
                }
            }
        }
    }
}

/// The suite version to show: the one asked for if it exists, else the newest of `suites`.
pub fn pick_suite<'a>(suites: &'a [Suite], asked: Option<&str>) -> Option<&'a Suite> {
    asked
        .and_then(|a| suites.iter().find(|s| s.suite_version == a))
        .or_else(|| suites.first())
}

/// Short form of a suite hash for labels; a comparison set's `@WxH` render size is kept.
pub fn short_suite(v: &str) -> String {
    let (hash, size) = v.split_once('@').map_or((v, None), |(h, s)| (h, Some(s)));
    let short = match hash.char_indices().nth(12) {
        Some((i, _)) => &hash[..i],
        None => hash,
    };
    match size {
        Some(size) => format!("{short}@{size}"),
        None => short.to_owned(),
    }
}

/// A `<select name="suite">` listing suites newest first, `current` selected. Only one suite is
/// ever compared at a time: runs of different shader code do not compare.
pub fn suite_select(suites: &[Suite], current: &str) -> Markup {
    html! {
        label {
            "Suite version "
            select name="suite" {
                @for (i, s) in suites.iter().enumerate() {
                    option value=(s.suite_version) selected[s.suite_version == current] {
                        (short_suite(&s.suite_version))
                        " (" (count(s.runs, "run")) ", last " (day(&s.last_seen)) ")"
                        @if i == 0 { " — newest" }
                    }
                }
            }
        }
    }
}

/// Links to the CSV and JSON export of the page's table (same parameters).
pub fn export_links(path: &str, params: &Params) -> Markup {
    html! {
        p.exports {
            "Download this table: "
            a href={ (path) (params.with("format", Some("csv"))) } download { "CSV" }
            " · "
            a href={ (path) (params.with("format", Some("json"))) } { "JSON" }
        }
    }
}

/// One line saying what a scene is, for chart titles (from the scene catalogue).
pub fn scene_title(n: u8) -> String {
    match glperf_shared::scenes::spec(n) {
        Some(s) => s.title(),
        None => format!("Scene {n}"),
    }
}

/// The empty state: how to get the first results onto this server.
pub fn how_to_submit() -> Markup {
    html! {
        section.empty-state {
            h2 { "No results yet" }
            p { "Run the benchmark agent on any machine with OpenGL and point it at this server:" }
            pre { code { "glperf-agent --server http://HOST:PORT" } }
            p {
                "Replace " code { "HOST:PORT" } " with the address this server listens on "
                "(default " code { "127.0.0.1:8080" } "). The agent renders the suite's scenes "
                "headless, measures them and submits the run; it appears here at once."
            }
        }
    }
}
