//! Every API answer (JSON, PNG, the OpenAPI document, errors) carries
//! `X-Content-Type-Options: nosniff` and a `Content-Security-Policy` that loads nothing and
//! allows no framing; the pages keep their own policy.

mod api_support;
mod engines;

use api_support::*;
use axum::body::Body;
use axum::http::{header, Method, Request, StatusCode};
use glperf_server::images::png::encode;
use glperf_server::NOT_A_PAGE_CSP;
use glperf_shared::image::pixels_sha256;
use image::{Rgba, RgbaImage};

fn assert_locked_down(what: &str, reply: &Reply) {
    assert_eq!(
        reply
            .headers
            .get(header::X_CONTENT_TYPE_OPTIONS)
            .map(|v| v.as_bytes()),
        Some(&b"nosniff"[..]),
        "{what}: {:?}",
        reply.headers
    );
    assert_eq!(
        reply
            .headers
            .get(header::CONTENT_SECURITY_POLICY)
            .map(|v| v.as_bytes()),
        Some(NOT_A_PAGE_CSP.as_bytes()),
        "{what}: {:?}",
        reply.headers
    );
}

#[tokio::test]
async fn api_answers_are_never_sniffed_or_framed() {
    assert_eq!(NOT_A_PAGE_CSP, "default-src 'none'; frame-ancestors 'none'");
    let db = engines::sqlite().await;
    let app = router(&db.store);
    // A run that names the frame uploaded below (the server hosts only its runs' frames).
    let img = RgbaImage::from_fn(16, 16, |x, y| Rgba([x as u8 * 9, y as u8 * 9, 7, 255]));
    let sha = pixels_sha256(img.as_raw());
    let mut run = sample_run();
    (run.settings.width, run.settings.height) = (16, 16);
    run.scenes[0].image = Some(glperf_shared::ImageInfo {
        sha256: sha.clone(),
        nonfinite_pixels: 0,
    });
    let created = post_run(&app, &run).await;
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.text);
    assert_locked_down("POST /api/v1/runs", &created);

    let uri = format!("/api/v1/images/{sha}");
    let put = send(
        &app,
        Request::builder()
            .method(Method::PUT)
            .uri(&uri)
            .header(header::CONTENT_TYPE, "image/png")
            .body(Body::from(encode(&img).expect("png")))
            .expect("request"),
    )
    .await;
    assert_eq!(put.status, StatusCode::CREATED, "{}", put.text);
    assert_locked_down("PUT image", &put);
    let png = get(&app, &uri).await;
    assert_eq!(png.status, StatusCode::OK);
    assert_eq!(png.headers[header::CONTENT_TYPE], "image/png");
    assert_locked_down("GET image (PNG)", &png);

    for path in [
        "/api/v1/runs".to_owned(),
        format!("/api/v1/runs/{}", run.id),
        "/api/v1/gpus".to_owned(),
        "/api/v1/scenes/1/results".to_owned(),
        "/api/openapi.json".to_owned(),
        "/healthz".to_owned(),
        "/api/v1/no-such-thing".to_owned(),
        "/api/v1/scenes/9/results".to_owned(),
    ] {
        assert_locked_down(&path, &get(&app, &path).await);
    }

    // A page keeps the pages' policy (scripts and styles of its own), nosniff too.
    let page = get(&app, "/").await;
    assert_eq!(page.status, StatusCode::OK);
    let csp = page.headers[header::CONTENT_SECURITY_POLICY]
        .to_str()
        .expect("ASCII");
    assert_ne!(csp, NOT_A_PAGE_CSP);
    assert!(csp.contains("script-src 'self'"), "{csp}");
    assert_eq!(page.headers[header::X_CONTENT_TYPE_OPTIONS], "nosniff");
    db.finish().await;
}
