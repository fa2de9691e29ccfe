//! The moderation trail and the frames it keeps: runs record the label of the token that sent
//! them, every delete is an admin-only entry (what, when, which token, from which address)
//! that keeps the deleted run's body and the frames that left with it, and a restore puts
//! everything back. Stored frames are the server's own encoding of the checked pixels: an
//! upload's text chunks and animation never come back. Every test runs on SQLite and
//! PostgreSQL, over real sockets where the peer address matters.

mod api_support;
mod engines;

use api_support::*;
use glperf_server::auth::{Secret, Tokens};
use glperf_server::db::Store;
use glperf_server::images::png::encode;
use glperf_server::Options;
use glperf_shared::image::pixels_sha256;
use glperf_shared::{ImageInfo, Run};
use image::{Rgba, RgbaImage};
use reqwest::StatusCode;
use serde_json::Value;

const SUBMIT_LABELLED: &str = "lab-one:submit-token-0123456789";
const SUBMIT_BARE: &str = "submit-token-abcdefabcdef";
const ADMIN: &str = "admin-token-9876543210";
const SIZE: u32 = 32;

fn options() -> Options {
    Options {
        tokens: Tokens {
            submit: vec![
                SUBMIT_LABELLED.parse().expect("token"),
                SUBMIT_BARE.parse().expect("token"),
            ],
            admin: Some(format!("ops:{ADMIN}").parse().expect("token")),
        },
        ..Options::default()
    }
}

/// The token part of `label:token`.
fn token(t: &str) -> &str {
    t.split_once(':').map_or(t, |(_, t)| t)
}

fn picture(seed: u8) -> RgbaImage {
    RgbaImage::from_fn(SIZE, SIZE, |x, y| {
        Rgba([x as u8 * 7 + seed, y as u8 * 7, seed.wrapping_mul(31), 255])
    })
}

/// A run at SIZE×SIZE whose scene 1 names `sha` (the others frames never uploaded).
fn run_naming(renderer: &str, sha: &str) -> Run {
    let mut run = run_fps(renderer, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]);
    (run.settings.width, run.settings.height) = (SIZE, SIZE);
    for s in &mut run.scenes {
        let sha = if s.scene == 1 {
            sha.to_owned()
        } else {
            pixels_sha256(format!("scene {}", s.scene).as_bytes())
        };
        s.image = Some(ImageInfo {
            sha256: sha,
            nonfinite_pixels: 0,
        });
    }
    run.id = uuid::Uuid::new_v4();
    run
}

struct Client {
    http: reqwest::Client,
    base: String,
}

impl Client {
    async fn send(
        &self,
        method: reqwest::Method,
        path: &str,
        auth: Option<&str>,
        body: Option<(&str, Vec<u8>)>,
    ) -> (StatusCode, Vec<u8>) {
        let mut r = self.http.request(method, format!("{}{path}", self.base));
        if let Some(t) = auth {
            r = r.bearer_auth(token(t));
        }
        if let Some((content_type, bytes)) = body {
            r = r.header("content-type", content_type).body(bytes);
        }
        let resp = r.send().await.expect("request");
        let status = resp.status();
        (status, resp.bytes().await.expect("body").to_vec())
    }

    async fn json(
        &self,
        method: reqwest::Method,
        path: &str,
        auth: Option<&str>,
        body: Option<(&str, Vec<u8>)>,
    ) -> (StatusCode, Value) {
        let (status, bytes) = self.send(method, path, auth, body).await;
        let v = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        (status, v)
    }

    async fn post_run(&self, run: &Run, auth: &str) -> StatusCode {
        let body = serde_json::to_vec(run).expect("json");
        let (status, v) = self
            .json(
                reqwest::Method::POST,
                "/api/v1/runs",
                Some(auth),
                Some(("application/json", body)),
            )
            .await;
        assert!(status.is_success(), "{status}: {v}");
        status
    }

    async fn put_png(&self, sha: &str, png: Vec<u8>) -> (StatusCode, Value) {
        self.json(
            reqwest::Method::PUT,
            &format!("/api/v1/images/{sha}"),
            Some(SUBMIT_BARE),
            Some(("image/png", png)),
        )
        .await
    }

    async fn trail(&self) -> Vec<Value> {
        let (status, v) = self
            .json(
                reqwest::Method::GET,
                "/api/v1/moderation",
                Some(ADMIN),
                None,
            )
            .await;
        assert_eq!(status, StatusCode::OK, "{v}");
        v.as_array().expect("entries").clone()
    }
}

async fn submitted_by(db: &Store, id: &str) -> Option<String> {
    glperf_server::with_pool!(db, pool => {
        sqlx::query_scalar::<_, Option<String>>("SELECT submitted_by FROM runs WHERE id = $1")
            .bind(id)
            .fetch_one(pool)
            .await
    })
    .expect("run stored")
}

/// The chunk types of a PNG, in order.
fn chunks(png: &[u8]) -> Vec<String> {
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    let mut at = 8;
    let mut out = Vec::new();
    while at + 8 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().expect("4 bytes")) as usize;
        out.push(String::from_utf8_lossy(&png[at + 4..at + 8]).into_owned());
        at += 12 + len;
    }
    out
}

/// `img` as a PNG carrying a `tEXt` chunk.
fn png_with_text(img: &RgbaImage) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, img.width(), img.height());
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.add_text_chunk("Comment".to_owned(), "visit example.invalid".to_owned())
        .expect("text");
    let mut w = enc.write_header().expect("header");
    w.write_image_data(img.as_raw()).expect("data");
    w.finish().expect("finish");
    out
}

/// An APNG whose default image is `first`, then `second` as a second frame.
fn apng(first: &RgbaImage, second: &RgbaImage) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, first.width(), first.height());
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_animated(2, 0).expect("animated");
    let mut w = enc.write_header().expect("header");
    w.write_image_data(first.as_raw()).expect("frame 1");
    w.write_image_data(second.as_raw()).expect("frame 2");
    w.finish().expect("finish");
    out
}

both_engines!(
    runs_record_their_submitter_and_a_delete_can_be_undone,
    stored_frames_are_canonical_and_leave_with_their_last_run,
);

async fn runs_record_their_submitter_and_a_delete_can_be_undone(db: Store) {
    let server = TcpServer::start_with(&db, options()).await;
    let c = Client {
        http: reqwest::Client::new(),
        base: server.base.clone(),
    };
    let a = run_fps(GTX480, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]);
    let b = run_fps(GTX480, SUITE_A, [99.0, 9000.0, 5000.0, 4000.0, 900.0]);
    c.post_run(&a, SUBMIT_LABELLED).await;
    c.post_run(&b, SUBMIT_BARE).await;
    assert_eq!(
        submitted_by(&db, &a.id.to_string()).await.as_deref(),
        Some("lab-one")
    );
    let bare_label = Secret::new(SUBMIT_BARE).label().to_owned();
    assert!(
        bare_label.starts_with("token-") && bare_label.len() == 14,
        "{bare_label}"
    );
    assert_eq!(
        submitted_by(&db, &b.id.to_string()).await,
        Some(bare_label.clone())
    );

    let slug = glperf_server::db::gpu_identity(&b.machine).slug;
    let scenes_path = format!("/api/v1/gpus/{slug}/scenes");
    let (_, before) = c.json(reqwest::Method::GET, &scenes_path, None, None).await;
    let counts_before = counts(&db).await;

    // Only the admin token reads the trail.
    for (auth, status) in [
        (None, StatusCode::UNAUTHORIZED),
        (Some(SUBMIT_BARE), StatusCode::FORBIDDEN),
    ] {
        let (got, _) = c
            .json(reqwest::Method::GET, "/api/v1/moderation", auth, None)
            .await;
        assert_eq!(got, status, "{auth:?}");
    }
    assert!(c.trail().await.is_empty());

    let (status, deleted) = c
        .json(
            reqwest::Method::DELETE,
            &format!("/api/v1/runs/{}", b.id),
            Some(ADMIN),
            None,
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{deleted}");
    let entry = deleted["moderation_entry"].as_i64().expect("entry id");
    assert_eq!(
        counts(&db).await[0],
        counts_before[0] - 1,
        "the run left runs"
    );
    let (status, _) = c
        .json(
            reqwest::Method::GET,
            &format!("/api/v1/runs/{}", b.id),
            None,
            None,
        )
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (_, without) = c.json(reqwest::Method::GET, &scenes_path, None, None).await;
    assert_ne!(without, before, "the summaries no longer hold it");

    let trail = c.trail().await;
    assert_eq!(trail.len(), 1, "{trail:?}");
    let e = &trail[0];
    assert_eq!(e["id"], entry);
    assert_eq!(e["action"], "delete_run");
    assert_eq!(e["target"], b.id.to_string());
    assert_eq!(e["token_label"], "ops");
    assert_eq!(e["submitted_by"], bare_label.as_str());
    assert!(
        e["peer"]
            .as_str()
            .is_some_and(|p| p.starts_with("127.0.0.1:")),
        "{e}"
    );
    assert!(e["at"].as_str().is_some_and(|t| t.contains('T')), "{e}");
    assert_eq!(e["run"]["id"], b.id.to_string(), "the body is kept");
    assert!(e["restored_by"].is_null());

    // Only the admin token restores; then the run is back as it was, submitter included.
    let restore = format!("/api/v1/moderation/{entry}/restore");
    let (status, _) = c
        .json(reqwest::Method::POST, &restore, Some(SUBMIT_BARE), None)
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, restored) = c
        .json(reqwest::Method::POST, &restore, Some(ADMIN), None)
        .await;
    assert_eq!(status, StatusCode::OK, "{restored}");
    assert_eq!(restored["run"], b.id.to_string());
    assert_eq!(counts(&db).await, counts_before);
    assert_eq!(submitted_by(&db, &b.id.to_string()).await, Some(bare_label));
    db.refresh_derived().await.expect("refresh");
    let (_, after) = c.json(reqwest::Method::GET, &scenes_path, None, None).await;
    assert_eq!(
        after, before,
        "the aggregates are what they were before the delete"
    );

    // Once only; the restore is in the trail and marks the delete.
    let (status, again) = c
        .json(reqwest::Method::POST, &restore, Some(ADMIN), None)
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "{again}");
    let trail = c.trail().await;
    assert_eq!(trail.len(), 2, "{trail:?}");
    assert_eq!(trail[0]["action"], "restore");
    assert_eq!(trail[0]["target"], entry.to_string());
    assert_eq!(trail[1]["restored_by"], trail[0]["id"]);
    let (status, _) = c
        .json(
            reqwest::Method::POST,
            &format!("/api/v1/moderation/{}/restore", trail[0]["id"]),
            Some(ADMIN),
            None,
        )
        .await;
    assert_eq!(
        status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "a restore is not a delete"
    );
    let (status, _) = c
        .json(
            reqwest::Method::POST,
            "/api/v1/moderation/999999/restore",
            Some(ADMIN),
            None,
        )
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    server.stop().await;
}

async fn stored_frames_are_canonical_and_leave_with_their_last_run(db: Store) {
    let server = TcpServer::start_with(&db, options()).await;
    let c = Client {
        http: reqwest::Client::new(),
        base: server.base.clone(),
    };
    let (shared, text, animated) = (picture(1), picture(2), picture(3));
    let sha = |img: &RgbaImage| pixels_sha256(img.as_raw());

    // Nobody names the frame yet: 404, nothing stored.
    let (status, v) = c.put_png(&sha(&text), png_with_text(&text)).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{v}");
    assert_eq!(v["error"]["code"], "frame_not_named");

    let runs = [
        run_naming(LLVMPIPE, &sha(&shared)),
        run_naming(GTX480, &sha(&shared)),
        run_naming(LLVMPIPE, &sha(&text)),
        run_naming(LLVMPIPE, &sha(&animated)),
    ];
    for run in &runs {
        c.post_run(run, SUBMIT_BARE).await;
    }

    // A text chunk and an animation never come back: the stored PNG is the server's own.
    let (status, v) = c.put_png(&sha(&text), png_with_text(&text)).await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let moving = apng(&animated, &picture(9));
    assert!(
        chunks(&moving).contains(&"acTL".to_owned()),
        "the upload is animated"
    );
    let (status, v) = c.put_png(&sha(&animated), moving).await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    for img in [&text, &animated] {
        let (status, png) = c
            .send(
                reqwest::Method::GET,
                &format!("/api/v1/images/{}", sha(img)),
                None,
                None,
            )
            .await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(chunks(&png), ["IHDR", "IDAT", "IEND"]);
        let back = image::load_from_memory(&png).expect("decodes").to_rgba8();
        assert_eq!(&back, img, "the checked pixels");
    }

    // The same pixel bytes in another shape hash the same: refused, as no run drew that size.
    let reshaped =
        RgbaImage::from_raw(SIZE / 2, SIZE * 2, shared.as_raw().clone()).expect("same bytes");
    let (status, v) = c
        .put_png(&sha(&shared), encode(&reshaped).expect("png"))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    let (status, v) = c
        .put_png(&sha(&shared), encode(&shared).expect("png"))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");

    // The admin removes a frame: gone, not uploadable again, until restored.
    let text_url = format!("/api/v1/images/{}", sha(&text));
    let (status, _) = c
        .json(reqwest::Method::DELETE, &text_url, Some(SUBMIT_BARE), None)
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, removed) = c
        .json(reqwest::Method::DELETE, &text_url, Some(ADMIN), None)
        .await;
    assert_eq!(status, StatusCode::OK, "{removed}");
    let (status, _) = c.send(reqwest::Method::GET, &text_url, None, None).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, v) = c.put_png(&sha(&text), png_with_text(&text)).await;
    assert_eq!(status, StatusCode::GONE, "{v}");
    let entry = removed["entry"].as_i64().expect("entry");
    let (status, v) = c
        .json(
            reqwest::Method::POST,
            &format!("/api/v1/moderation/{entry}/restore"),
            Some(ADMIN),
            None,
        )
        .await;
    assert_eq!(
        (status, v["frames"].clone()),
        (StatusCode::OK, 1.into()),
        "{v}"
    );
    let (status, _) = c.send(reqwest::Method::GET, &text_url, None, None).await;
    assert_eq!(status, StatusCode::OK);

    // A frame leaves the store with its last run, and only then; a restore brings it back.
    let stored = || async {
        glperf_server::images::store::size(&db)
            .await
            .expect("size")
            .images
    };
    assert_eq!(stored().await, 3);
    let delete = |id: uuid::Uuid| {
        let c = &c;
        async move {
            let (status, v) = c
                .json(
                    reqwest::Method::DELETE,
                    &format!("/api/v1/runs/{id}"),
                    Some(ADMIN),
                    None,
                )
                .await;
            assert_eq!(status, StatusCode::OK, "{v}");
            v["moderation_entry"].as_i64().expect("entry")
        }
    };
    delete(runs[0].id).await;
    assert_eq!(
        stored().await,
        3,
        "another run still names the shared frame"
    );
    let last = delete(runs[1].id).await;
    assert_eq!(
        stored().await,
        2,
        "its last run is gone, and so is the shared frame"
    );
    let shared_url = format!("/api/v1/images/{}", sha(&shared));
    assert_eq!(
        c.send(reqwest::Method::GET, &shared_url, None, None)
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    let (status, v) = c
        .json(
            reqwest::Method::POST,
            &format!("/api/v1/moderation/{last}/restore"),
            Some(ADMIN),
            None,
        )
        .await;
    assert_eq!(
        (status, v["frames"].clone()),
        (StatusCode::OK, 1.into()),
        "{v}"
    );
    assert_eq!(
        c.send(reqwest::Method::GET, &shared_url, None, None)
            .await
            .0,
        StatusCode::OK
    );
    server.stop().await;
}
