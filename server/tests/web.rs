//! The HTML pages on the real router, each test on its own seeded SQLite database.

mod common_web;
mod engines;

use axum::body::Body;
use axum::http::{header, HeaderMap, Request, StatusCode};
use common_web::*;
use glperf_server::db::Store;
use glperf_server::with_pool;
use glperf_server::{app, AppState};
use http_body_util::BodyExt;
use tower::ServiceExt;

async fn get(db: &Store, uri: &str) -> (StatusCode, HeaderMap, String) {
    let res = app(AppState { db: db.clone() })
        .oneshot(Request::get(uri).body(Body::empty()).expect("request"))
        .await
        .expect("response");
    let status = res.status();
    let headers = res.headers().clone();
    let body = res.into_body().collect().await.expect("body").to_bytes();
    (
        status,
        headers,
        String::from_utf8(body.to_vec()).expect("UTF-8 body"),
    )
}

async fn page(db: &Store, uri: &str) -> String {
    let (status, headers, body) = get(db, uri).await;
    assert_eq!(status, StatusCode::OK, "{uri}: {body}");
    assert!(
        headers[header::CONTENT_TYPE]
            .to_str()
            .expect("content type")
            .starts_with("text/html"),
        "{uri}"
    );
    assert_csp(&headers);
    body
}

fn assert_csp(headers: &HeaderMap) {
    let csp = headers
        .get(header::CONTENT_SECURITY_POLICY)
        .expect("Content-Security-Policy header")
        .to_str()
        .expect("ASCII header");
    assert!(csp.contains("script-src 'self'"), "{csp}");
    assert!(!csp.contains("unsafe-inline"), "{csp}");
}

/// The SVG element with this id.
fn svg<'a>(html: &'a str, id: &str) -> &'a str {
    let needle = format!("id=\"{id}\"");
    let at = html
        .find(&needle)
        .unwrap_or_else(|| panic!("no element {id}"));
    let start = html[..at].rfind("<svg").expect("inside an svg");
    let end = at + html[at..].find("</svg>").expect("svg closed");
    &html[start..end]
}

fn bar_count(svg: &str) -> usize {
    svg.matches("<rect class=\"bar").count()
}

/// `data-fps` of the bar of GPU `slug`.
fn bar_fps(svg: &str, slug: &str) -> Option<f64> {
    let needle = format!("data-gpu=\"{slug}\" data-fps=\"");
    let at = svg.find(&needle)? + needle.len();
    svg[at..].split('"').next()?.parse().ok()
}

fn rows(html: &str) -> usize {
    html.matches("<tr data-gpu=").count()
}

both_engines!(index_has_one_row_and_one_bar_per_gpu_with_the_stored_medians);
async fn index_has_one_row_and_one_bar_per_gpu_with_the_stored_medians(db: Store) {
    seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let rx = slug_of(&db, RX6800).await;
    let llvm = slug_of(&db, LLVMPIPE).await;
    let html = page(&db, "/").await;
    assert_eq!(rows(&html), 4, "one row per GPU of the newest suite");
    for n in 1..=glperf_shared::scenes::SCENE_COUNT {
        let chart = svg(&html, &format!("chart-scene-{n}"));
        // llvmpipe never compiled scene 3: no bar for it there.
        let expected = if n == 3 { 3 } else { 4 };
        assert_eq!(bar_count(chart), expected, "scene {n}");
        assert_eq!(bar_fps(chart, &gtx), Some(GTX480_FPS[n - 1]), "scene {n}");
        assert_eq!(bar_fps(chart, &rx), Some(RX6800_FPS[n - 1]), "scene {n}");
        // The fastest GPU of every scene is the RX 6800, and only it is marked.
        assert_eq!(chart.matches("class=\"bar marked\"").count(), 1);
        let marked_at = chart
            .find("<rect class=\"bar marked\"")
            .expect("present in the test data");
        assert!(chart[marked_at..].contains(&format!("data-gpu=\"{rx}\"")));
        // Bars are sorted: the fastest first.
        let first = chart
            .find("<rect class=\"bar")
            .expect("present in the test data");
        assert_eq!(first, marked_at);
        // Error bars and the ms label beside the FPS.
        assert!(chart.contains("class=\"errbar\""));
        let ms = 1000.0 / RX6800_FPS[n - 1];
        assert!(
            chart.contains(&format!("{} ms", glperf_server::web::charts::fmt_sig(ms))),
            "scene {n}"
        );
    }
    assert_eq!(bar_fps(svg(&html, "chart-scene-3"), &llvm), None);
    // The table marks the compile failure and links to the GPU's failures.
    assert!(html.contains(&format!("href=\"/gpus/{llvm}#failures\"")));
    assert!(html.contains("failed ×2"));
    // The fastest cell is marked in the table too.
    assert_eq!(html.matches("class=\"num fastest\"").count(), 5);
}

both_engines!(only_one_suite_is_compared_and_the_newest_is_the_default);
async fn only_one_suite_is_compared_and_the_newest_is_the_default(db: Store) {
    seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let html = page(&db, "/").await;
    // The selector lists both suites, the new one selected.
    assert!(html.contains(&format!("<option value=\"{SUITE_NEW}\" selected")));
    assert!(html.contains(&format!("<option value=\"{SUITE_OLD}\">")));
    let old = page(&db, &format!("/?suite={SUITE_OLD}")).await;
    assert_eq!(rows(&old), 1, "only the GTX 480 ran the old suite");
    let chart = svg(&old, "chart-scene-2");
    assert_eq!(bar_count(chart), 1);
    assert_eq!(bar_fps(chart, &gtx), Some(GTX480_OLD_FPS[1]));
    assert!(old.contains(&format!("<option value=\"{SUITE_OLD}\" selected")));
    // An unknown suite falls back to the newest.
    assert_eq!(rows(&page(&db, "/?suite=nope").await), 4);
}

both_engines!(filters_by_vendor_and_renderer_kind);
async fn filters_by_vendor_and_renderer_kind(db: Store) {
    seed(&db).await;
    let llvm = slug_of(&db, LLVMPIPE).await;
    let soft = page(&db, "/?renderer=software").await;
    assert_eq!(rows(&soft), 1);
    assert!(soft.contains(&format!("<tr data-gpu=\"{llvm}\"")));
    assert_eq!(bar_count(svg(&soft, "chart-scene-1")), 1);
    assert_eq!(rows(&page(&db, "/?renderer=hardware").await), 3);
    let amd = page(&db, "/?vendor=AMD").await;
    assert_eq!(rows(&amd), 1);
    assert!(amd.contains("<option value=\"AMD\" selected"));
    let none = page(&db, "/?vendor=AMD&renderer=software").await;
    assert_eq!(rows(&none), 0);
    assert!(none.contains("No GPU matches these filters"));
}

both_engines!(sorting_links_order_the_table_without_javascript);
async fn sorting_links_order_the_table_without_javascript(db: Store) {
    seed(&db).await;
    let rx = slug_of(&db, RX6800).await;
    let llvm = slug_of(&db, LLVMPIPE).await;
    let order = |html: &str| -> Vec<String> {
        html.match_indices("<tr data-gpu=\"")
            .map(|(i, m)| {
                html[i + m.len()..]
                    .split('"')
                    .next()
                    .expect("present in the test data")
                    .to_owned()
            })
            .collect()
    };
    let desc = order(&page(&db, "/?sort=s2&dir=desc").await);
    assert_eq!(desc.first(), Some(&rx));
    assert_eq!(desc.last(), Some(&llvm));
    let asc = order(&page(&db, "/?sort=s2&dir=asc").await);
    assert_eq!(asc.first(), Some(&llvm));
    // Scene 3: llvmpipe has no result and sorts last in both directions.
    assert_eq!(
        order(&page(&db, "/?sort=s3&dir=asc").await).last(),
        Some(&llvm)
    );
    assert_eq!(
        order(&page(&db, "/?sort=s3&dir=desc").await).last(),
        Some(&llvm)
    );
}

both_engines!(submitted_strings_are_shown_as_text);
async fn submitted_strings_are_shown_as_text(db: Store) {
    let seeded = seed(&db).await;
    let evil = slug_of(&db, EVIL).await;
    let pages = [
        "/".to_owned(),
        "/scenes/1".to_owned(),
        format!("/gpus/{evil}"),
        format!("/runs/{}", seeded.evil_run.id),
        format!("/compare?gpu={evil}&gpu={}", slug_of(&db, GTX480).await),
        format!("/gpus/{}", slug_of(&db, LLVMPIPE).await),
    ];
    for uri in &pages {
        let html = page(&db, uri).await;
        assert!(!html.contains("<script>alert(1)"), "{uri} runs the script");
        assert!(!html.contains("<b>Corp</b>"), "{uri}");
        // The only script element is the page's own.
        assert_eq!(html.matches("<script").count(), 1, "{uri}");
    }
    let gpu = page(&db, &format!("/gpus/{evil}")).await;
    assert!(gpu.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    assert!(gpu.contains("Evil &lt;b&gt;Corp&lt;/b&gt;"));
    let failed = page(&db, &format!("/gpus/{}", slug_of(&db, LLVMPIPE).await)).await;
    assert!(failed.contains("unexpected '&lt;' in"));
}

both_engines!(unknown_gpu_run_and_scene_are_html_404s);
async fn unknown_gpu_run_and_scene_are_html_404s(db: Store) {
    seed(&db).await;
    for uri in [
        "/gpus/no-such-gpu",
        "/runs/no-such-run",
        "/runs/6b0e7c1a-3f2d-4b8e-9a55-0f5d7c3e2a11",
        "/scenes/0",
        "/scenes/6",
        "/scenes/one",
        "/compare?gpu=no-such-gpu&gpu=other",
        "/no/such/page",
    ] {
        let (status, headers, body) = get(&db, uri).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{uri}");
        assert!(
            headers[header::CONTENT_TYPE]
                .to_str()
                .expect("present in the test data")
                .starts_with("text/html"),
            "{uri}"
        );
        assert_csp(&headers);
        assert!(body.starts_with("<!DOCTYPE html>"), "{uri}");
        assert!(body.contains("Not found"), "{uri}");
        assert!(serde_json::from_str::<serde_json::Value>(&body).is_err());
    }
}

both_engines!(scene_page_shows_what_it_uses_and_the_error_against_time);
async fn scene_page_shows_what_it_uses_and_the_error_against_time(db: Store) {
    seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let html = page(&db, "/scenes/3").await;
    assert!(html.contains("steep parallax (30 layers)"));
    let chart = svg(&html, "chart-scene-3");
    assert_eq!(bar_count(chart), 3);
    assert_eq!(bar_fps(chart, &gtx), Some(GTX480_FPS[2]));
    let err = svg(&html, "chart-error");
    // One line per measured GPU plus the 1/√t guide, on log axes.
    assert_eq!(err.matches("<path class=\"line\"").count(), 4);
    assert!(err.contains("1/√t guide"));
    assert!(err.contains("log scale"));
    assert_eq!(err.matches("<circle class=\"pt\"").count(), 3 * 5);
    // The scene 1 row of the scene table (docs/design.md, "The five scenes").
    let one = page(&db, "/scenes/1").await;
    assert!(one.contains("ray-marched toward each light"));
    assert!(one.contains("yes (Blinn-Phong)"));
    // Choosing GPUs for the error chart.
    let chosen = page(&db, &format!("/scenes/1?gpu={gtx}")).await;
    assert_eq!(
        svg(&chosen, "chart-error")
            .matches("<path class=\"line\"")
            .count(),
        2
    );
}

both_engines!(gpu_page_shows_strings_spread_history_failures_check_and_quality);
async fn gpu_page_shows_strings_spread_history_failures_check_and_quality(db: Store) {
    seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let html = page(&db, &format!("/gpus/{gtx}")).await;
    assert!(html.contains(GTX480), "raw renderer string");
    assert!(html.contains("NVIDIA Corporation"));
    // Per-scene results of the newest suite: 3 runs each, median as stored (the table before
    // the per-driver section, whose rows carry the driver as well).
    let per_scene = &html[..html.find("id=\"drivers\"").expect("per-driver section")];
    assert_eq!(per_scene.matches("<tr data-scene=").count(), 5);
    let drivers = &html[html.find("id=\"drivers\"").expect("per-driver section")
        ..html.find("id=\"frames\"").expect("frames section")];
    assert_eq!(
        drivers.matches("<tr data-scene=").count(),
        5,
        "one driver × 5 scenes"
    );
    assert!(html.contains("<strong>2800</strong>"));
    // History: 3 runs in the new suite, one point per run and scene.
    let hist = svg(&html, "chart-history");
    assert_eq!(hist.matches("<circle class=\"pt\"").count(), 15);
    // The check report: the failed case is listed as failed.
    assert!(html.contains("1 of 3 cases failed"));
    assert!(html.contains("<tr class=\"failed-row\"><td><code>grazing_89_9</code>"));
    assert!(html.contains("NaN where E.z = 0"));
    // The old suite is one selection away.
    let old = page(&db, &format!("/gpus/{gtx}?suite={SUITE_OLD}")).await;
    assert!(old.contains("<strong>2000</strong>"));

    let llvm = page(&db, &format!("/gpus/{}", slug_of(&db, LLVMPIPE).await)).await;
    assert!(llvm.contains("id=\"failures\""));
    assert_eq!(llvm.matches("<details class=\"failure\"").count(), 2);
    assert!(llvm.contains("compile failed"));
    assert!(llvm.contains("No stability check submitted yet"));

    let rx = page(&db, &format!("/gpus/{}", slug_of(&db, RX6800).await)).await;
    let q = svg(&rx, "chart-quality-4");
    assert_eq!(
        q.matches("data-series=\"pareto\" data-x").count(),
        PARETO_POINTS,
        "ringed Pareto points"
    );
    // 7 settings, each drawn once in its technique's series.
    assert_eq!(q.matches("<circle class=\"pt\"").count(), 7 + PARETO_POINTS);
    assert!(q.contains("pom 30: 1.60 ms"));
    assert!(rx.contains("Every scene of every run compiled and ran."));
}

both_engines!(run_page_shows_everything_of_one_run);
async fn run_page_shows_everything_of_one_run(db: Store) {
    let seeded = seed(&db).await;
    let html = page(&db, &format!("/runs/{}", seeded.rx_run.id)).await;
    assert!(html.contains(RX6800.split(' ').next().expect("present in the test data")));
    assert_eq!(html.matches("<tr data-scene=").count(), 5);
    assert!(html.contains("gpu timer"));
    assert!(html.contains("AMD Ryzen 7 5800X"));
    assert!(html.contains("700×700"));
    let err = svg(&html, "chart-error");
    assert_eq!(
        err.matches("<path class=\"line\"").count(),
        6,
        "5 scenes and the guide"
    );
    assert!(html.contains("chart-quality-4"));

    let failed = page(&db, &format!("/runs/{}", seeded.failed_run.id)).await;
    assert!(failed.contains("compile failed"));
    assert!(failed.contains("unexpected '&lt;'"));
    let err = svg(&failed, "chart-error");
    assert_eq!(
        err.matches("<path class=\"line\"").count(),
        5,
        "4 scenes and the guide"
    );
}

both_engines!(compare_puts_gpus_side_by_side_with_ratios);
async fn compare_puts_gpus_side_by_side_with_ratios(db: Store) {
    seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let rx = slug_of(&db, RX6800).await;
    let llvm = slug_of(&db, LLVMPIPE).await;
    let html = page(&db, &format!("/compare?gpu={gtx}&gpu={rx}&gpu={llvm}")).await;
    for n in 1..=glperf_shared::scenes::SCENE_COUNT {
        let chart = svg(&html, &format!("chart-scene-{n}"));
        assert_eq!(bar_count(chart), if n == 3 { 2 } else { 3 });
        assert_eq!(bar_fps(chart, &rx), Some(RX6800_FPS[n - 1]));
    }
    // RX 6800 / GTX 480 in scene 2: 5000 / 2800.
    assert!(html.contains("×1.79"));
    // Bars keep the order asked for (baseline first), not sorted by speed.
    let chart = svg(&html, "chart-scene-1");
    assert!(chart.find(&format!("data-gpu=\"{gtx}\"")) < chart.find(&format!("data-gpu=\"{rx}\"")));
    // Without GPUs: a chooser listing every GPU.
    let chooser = page(&db, "/compare").await;
    assert_eq!(chooser.matches("<option value=").count(), 4);
    let (status, _, _) = get(&db, &format!("/compare?gpu={gtx}&gpu=nope")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

both_engines!(thesis_page_reproduces_the_2012_table_and_charts_apart_from_live_data);
async fn thesis_page_reproduces_the_2012_table_and_charts_apart_from_live_data(db: Store) {
    seed(&db).await;
    let html = page(&db, "/reference/thesis-2012").await;
    assert!(html.contains("Measured in 2012 by the original application, FPS only."));
    assert_eq!(html.matches("<tr><td class=\"gpu-name\">").count(), 13);
    // The transcription's notes are footnotes.
    assert_eq!(html.matches("<li id=\"note-").count(), 2);
    for n in 1..=5 {
        let chart = svg(&html, &format!("chart-thesis-{n}"));
        // 13 rows, one of which printed no values.
        assert_eq!(bar_count(chart), 12, "scene {n}");
        assert!(chart.contains("measured in 2012"));
    }
    assert_eq!(
        bar_fps(svg(&html, "chart-thesis-2"), "geforce-gtx-480"),
        Some(2800.0)
    );
    // Nothing live on it.
    assert!(!html.contains("RX 6800"));
    assert!(!html.contains("error bars") || html.contains("no error bars"));
}

both_engines!(exports_parse_and_match_the_tables);
async fn exports_parse_and_match_the_tables(db: Store) {
    let seeded = seed(&db).await;
    let gtx = slug_of(&db, GTX480).await;
    let rx = slug_of(&db, RX6800).await;

    let (status, headers, csv) = get(&db, "/?format=csv").await;
    assert_eq!(status, StatusCode::OK);
    assert!(headers[header::CONTENT_TYPE]
        .to_str()
        .expect("present in the test data")
        .starts_with("text/csv"));
    let table = glperf_server::web::table::parse_csv(&csv);
    assert_eq!(table.len(), 1 + 4);
    let col = |name: &str| {
        table[0]
            .iter()
            .position(|c| c == name)
            .expect("present in the test data")
    };
    let gtx_row = table
        .iter()
        .find(|r| r[col("slug")] == gtx)
        .expect("present in the test data");
    assert_eq!(
        gtx_row[col("scene2_median_fps")]
            .parse::<f64>()
            .expect("present in the test data"),
        2800.0
    );
    assert_eq!(gtx_row[col("scene2_runs")], "3");
    assert_eq!(gtx_row[col("suite_version")], SUITE_NEW);

    let (_, headers, json) = get(&db, "/?format=json&renderer=hardware").await;
    assert!(headers[header::CONTENT_TYPE]
        .to_str()
        .expect("present in the test data")
        .starts_with("application/json"));
    let v: serde_json::Value = serde_json::from_str(&json).expect("present in the test data");
    assert_eq!(v.as_array().expect("present in the test data").len(), 3);

    let (_, _, json) = get(&db, "/scenes/3?format=json").await;
    let v: serde_json::Value = serde_json::from_str(&json).expect("present in the test data");
    let rows = v.as_array().expect("present in the test data");
    assert_eq!(
        rows.len(),
        4,
        "every GPU with a summary, the failed one too"
    );
    assert_eq!(rows[0]["slug"], rx.as_str(), "fastest first");
    let llvm = rows
        .iter()
        .find(|r| r["failed_runs"] == 2)
        .expect("present in the test data");
    assert_eq!(llvm["median_fps"], serde_json::Value::Null);

    let (_, _, csv) = get(&db, &format!("/gpus/{gtx}?format=csv")).await;
    assert_eq!(glperf_server::web::table::parse_csv(&csv).len(), 1 + 5);

    let (_, _, csv) = get(&db, &format!("/runs/{}?format=csv", seeded.failed_run.id)).await;
    let t = glperf_server::web::table::parse_csv(&csv);
    assert_eq!(t.len(), 1 + 5);
    assert!(t.iter().any(|r| r.iter().any(|c| c == COMPILE_LOG)));

    let (_, _, json) = get(&db, &format!("/compare?gpu={gtx}&gpu={rx}&format=json")).await;
    let v: serde_json::Value = serde_json::from_str(&json).expect("present in the test data");
    let r = v
        .as_array()
        .expect("present in the test data")
        .iter()
        .find(|r| r["scene"] == 2 && r["slug"] == rx.as_str())
        .expect("present in the test data");
    assert!(
        (r["ratio_to_first"]
            .as_f64()
            .expect("present in the test data")
            - 5000.0 / 2800.0)
            .abs()
            < 1e-9
    );

    let (_, _, csv) = get(&db, "/reference/thesis-2012?format=csv").await;
    assert_eq!(glperf_server::web::table::parse_csv(&csv).len(), 1 + 13);

    // The pages link to their exports.
    let html = page(&db, "/").await;
    assert!(html.contains("href=\"/?format=csv\""));
    assert!(html.contains("href=\"/?format=json\""));
}

both_engines!(empty_server_says_how_to_submit);
async fn empty_server_says_how_to_submit(db: Store) {
    let html = page(&db, "/").await;
    assert!(html.contains("No results yet"));
    assert!(html.contains("glperf-agent --server http://HOST:PORT"));
    assert_eq!(rows(&html), 0);
    let scene = page(&db, "/scenes/2").await;
    assert!(scene.contains("glperf-agent --server http://HOST:PORT"));
    let (status, _, json) = get(&db, "/?format=json").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(json, "[]");
    assert!(page(&db, "/compare").await.contains("No results yet"));
}

both_engines!(static_files_are_served_with_their_types);
async fn static_files_are_served_with_their_types(db: Store) {
    for (uri, ty) in [
        ("/static/app.css", "text/css"),
        ("/static/app.js", "text/javascript"),
        ("/static/favicon.svg", "image/svg+xml"),
    ] {
        let (status, headers, body) = get(&db, uri).await;
        assert_eq!(status, StatusCode::OK, "{uri}");
        assert!(headers[header::CONTENT_TYPE]
            .to_str()
            .expect("present in the test data")
            .starts_with(ty));
        assert!(!body.is_empty());
    }
    // The page references them, and nothing from another origin.
    seed(&db).await;
    let html = page(&db, "/").await;
    assert!(html.contains("<script src=\"/static/app.js\" defer></script>"));
    assert!(html.contains("href=\"/static/app.css\""));
    assert!(!html.contains("http://") || !html.contains("src=\"http"));
    assert!(
        !html.contains(" style=\""),
        "inline styles are blocked by the CSP"
    );
}

both_engines!(every_page_renders_for_realistic_fixture_runs);
async fn every_page_renders_for_realistic_fixture_runs(db: Store) {
    let runs = glperf_shared::fixture::realistic_runs(200, 7);
    for r in &runs {
        insert(&db, r).await;
    }
    let newest: String = with_pool!(&db, p => sqlx::query_scalar(
        "SELECT suite_version FROM suites ORDER BY first_run_seq DESC LIMIT 1"
    )
    .fetch_one(p)
    .await)
    .expect("present in the test data");
    let count = |sql: &'static str, scene: Option<i64>| {
        let db = db.clone();
        let newest = newest.clone();
        async move {
            with_pool!(&db, p => {
                let q = sqlx::query_scalar::<_, i64>(sql).bind(newest);
                let q = match scene {
                    Some(s) => q.bind(s),
                    None => q,
                };
                q.fetch_one(p).await.expect("present in the test data") as usize
            })
        }
    };
    let html = page(&db, "/").await;
    let gpus = count(
        "SELECT COUNT(DISTINCT gpu_id) FROM gpu_scene_summary WHERE suite_version = $1",
        None,
    )
    .await;
    assert!(gpus >= 10, "{gpus}");
    assert_eq!(rows(&html), gpus);
    for n in glperf_shared::scenes::ids().map(i64::from) {
        let expected = count(
            "SELECT COUNT(*) FROM gpu_scene_summary WHERE suite_version = $1 AND scene = $2
               AND median_fps IS NOT NULL",
            Some(n),
        )
        .await;
        assert_eq!(bar_count(svg(&html, &format!("chart-scene-{n}"))), expected);
        let scene = page(&db, &format!("/scenes/{n}")).await;
        assert_eq!(
            bar_count(svg(&scene, &format!("chart-scene-{n}"))),
            expected
        );
    }
    // Every GPU page and a sample of run pages render.
    let slugs: Vec<String> =
        with_pool!(&db, p => sqlx::query_scalar("SELECT slug FROM gpus").fetch_all(p).await)
            .expect("present in the test data");
    for s in &slugs {
        page(&db, &format!("/gpus/{s}")).await;
    }
    for r in runs.iter().step_by(17) {
        page(&db, &format!("/runs/{}", r.id)).await;
    }
    // Runs with check and quality reports show them.
    let with_quality = runs
        .iter()
        .find(|r| r.quality.is_some())
        .expect("a quality run");
    let html = page(&db, &format!("/runs/{}", with_quality.id)).await;
    assert!(html.contains("chart-quality-"));
    let with_check = runs
        .iter()
        .find(|r| r.check.is_some())
        .expect("a check run");
    let html = page(&db, &format!("/runs/{}", with_check.id)).await;
    assert!(html.contains("Stability on extreme cases"));
    let compare = format!("/compare?gpu={}&gpu={}", slugs[0], slugs[1]);
    page(&db, &compare).await;
}

both_engines!(packed_suite_summary_equals_the_plain_rows);
async fn packed_suite_summary_equals_the_plain_rows(db: Store) {
    use glperf_server::db::pages::{suite_summary, SummaryRow};
    for r in &glperf_shared::fixture::realistic_runs(120, 3) {
        insert(&db, r).await;
    }
    for suite in glperf_shared::fixture::SUITE_VERSIONS {
        let packed = suite_summary(&db, suite).await.expect("packed");
        // The table's rows as sqlx decodes them, not through the pages' reader (which packs
        // them on SQLite): the two must agree to the last bit.
        let plain: Vec<SummaryRow> = glperf_server::with_pool!(&db, p => sqlx::query_as(
            "SELECT g.id AS gpu_id, g.slug, g.name, g.vendor, g.software, s.suite_version,
                    s.scene, s.runs, s.failed_runs, s.median_fps, s.q1_fps, s.q3_fps,
                    s.best_fps, s.best_run_id, s.median_frame_ms
             FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
             WHERE s.suite_version = $1",
        )
        .bind(suite)
        .fetch_all(p)
        .await)
        .expect("plain");
        assert_eq!(packed.len(), plain.len());
        assert!(!packed.is_empty());
        for p in &plain {
            let q = packed
                .iter()
                .find(|q| q.gpu_id == p.gpu_id && q.summary.scene == p.summary.scene)
                .expect("same cell");
            assert_eq!(
                (
                    &q.slug,
                    &q.name,
                    &q.vendor,
                    q.software,
                    q.summary.runs,
                    q.summary.failed_runs
                ),
                (
                    &p.slug,
                    &p.name,
                    &p.vendor,
                    p.software,
                    p.summary.runs,
                    p.summary.failed_runs
                )
            );
            assert_eq!(q.summary.best_run_id, p.summary.best_run_id);
            // SQLite writes JSON numbers with enough digits to read back the same double.
            assert_eq!(q.summary.median_fps, p.summary.median_fps);
            assert_eq!(q.summary.q1_fps, p.summary.q1_fps);
            assert_eq!(q.summary.q3_fps, p.summary.q3_fps);
            assert_eq!(q.summary.best_fps, p.summary.best_fps);
            assert_eq!(q.summary.median_frame_ms, p.summary.median_frame_ms);
        }
    }
}

both_engines!(scene_page_draws_one_technique_across_gpus);
async fn scene_page_draws_one_technique_across_gpus(db: Store) {
    seed(&db).await;
    let rx = slug_of(&db, RX6800).await;
    let html = page(&db, "/scenes/4").await;
    let chart = svg(&html, "chart-quality-gpus");
    // The RX 6800's POM at 8, 30 and 64 layers.
    assert_eq!(chart.matches("<path class=\"line\"").count(), 1);
    assert_eq!(
        chart
            .matches(&format!("data-series=\"{rx}\" data-x"))
            .count(),
        3
    );
    let steep = page(&db, "/scenes/4?technique=steep").await;
    assert_eq!(
        svg(&steep, "chart-quality-gpus")
            .matches("<circle class=\"pt\"")
            .count(),
        2
    );
    assert!(steep.contains("href=\"/scenes/4?technique=pom\""));
    // Scene 1 has no quality points.
    assert!(page(&db, "/scenes/1")
        .await
        .contains("has submitted a quality sweep"));
}

both_engines!(counts_of_one_are_singular_and_the_gpu_page_says_which_ms_is_which);
async fn counts_of_one_are_singular_and_the_gpu_page_says_which_ms_is_which(db: Store) {
    let seeded = seed(&db).await;
    // The escaping test GPU has exactly one run.
    let evil = slug_of(&db, EVIL).await;
    let gtx = slug_of(&db, GTX480).await;
    let gpu = page(&db, &format!("/gpus/{evil}")).await;
    assert!(gpu.contains(" · 1 run since "), "no \"1 run since\"");
    assert!(
        gpu.contains("(1 driver version)"),
        "no \"1 driver version\""
    );
    // Two different ms figures, each saying what it is.
    assert!(gpu.contains("median frame time (ms)"));
    let drivers = svg(&gpu, "chart-drivers");
    assert!(drivers.contains(" FPS · 1000 / FPS = "), "{drivers}");
    let uris = [
        "/".to_owned(),
        format!("/gpus/{evil}"),
        format!("/gpus/{gtx}"),
        format!("/compare?gpu={evil}&gpu={gtx}"),
        format!("/runs/{}", seeded.evil_run.id),
        "/scenes/2".to_owned(),
        "/changes".to_owned(),
    ];
    for uri in &uris {
        let html = page(&db, uri).await;
        for noun in ["run", "GPU", "case", "frame", "driver", "driver version"] {
            for before in [" ", ">", "("] {
                let wrong = format!("{before}1 {noun}s");
                assert!(!html.contains(&wrong), "{uri}: {wrong:?}");
            }
        }
    }
}
