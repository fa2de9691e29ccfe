//! Scene frames: content-addressed upload (`PUT`/`HEAD`/`GET /api/v1/images/{sha256}`), what
//! bad uploads are answered (and that nothing is stored then), the counts of which GPU × driver
//! drew which frame (kept through run deletion), the comparison against the reference frame,
//! and the frames on the scene, run and GPU pages. Every test runs on SQLite and PostgreSQL.

mod api_support;
mod engines;

use api_support::*;
use axum::body::Body;
use axum::http::{header, Method, Request, StatusCode};
use glperf_server::auth::Tokens;
use glperf_server::db::Store;
use glperf_server::images::png::encode;
use glperf_server::images::store;
use glperf_server::Options;
use glperf_shared::image::pixels_sha256;
use glperf_shared::{ImageInfo, Run};
use image::{ImageEncoder, Rgba, RgbaImage};

const SIZE: u32 = 48;
const ADMIN: &str = "admin-token-9876543210";
const SUBMIT: &str = "submit-token-0123456789";

/// A smooth picture; `shift` moves it sideways by that many pixels (a changed parallax offset
/// in miniature), `noise` adds one level to every seventh pixel (another driver's rounding).
fn picture(shift: u32, noise: bool) -> RgbaImage {
    RgbaImage::from_fn(SIZE, SIZE, |x, y| {
        let x = (x + shift).min(SIZE - 1);
        let mut p = Rgba([(x * 5) as u8, (y * 5) as u8, ((x + y) * 2) as u8, 255]);
        if noise && (x + y * SIZE).is_multiple_of(7) {
            p[1] = p[1].saturating_add(1);
        }
        p
    })
}

struct Upload {
    sha: String,
    png: Vec<u8>,
}

fn upload_of(img: &RgbaImage) -> Upload {
    Upload {
        sha: pixels_sha256(img.as_raw()),
        png: encode(img).expect("png"),
    }
}

async fn put(app: &axum::Router, uri: &str, body: Vec<u8>, token: Option<&str>) -> Reply {
    let mut r = Request::builder()
        .method(Method::PUT)
        .uri(uri)
        .header(header::CONTENT_TYPE, "image/png");
    if let Some(t) = token {
        r = r.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    send(app, r.body(Body::from(body)).expect("request")).await
}

async fn head(app: &axum::Router, sha: &str) -> StatusCode {
    let r = Request::builder()
        .method(Method::HEAD)
        .uri(format!("/api/v1/images/{sha}"))
        .body(Body::empty())
        .expect("request");
    send(app, r).await.status
}

async fn images_stored(db: &Store) -> i64 {
    store::size(db).await.expect("size").images
}

/// A run of `renderer` at SIZE×SIZE whose scene 2 names `sha` (the other scenes name frames
/// of their own that are never uploaded).
fn run_drawing(renderer: &str, sha: &str) -> Run {
    let mut run = run_fps(renderer, SUITE_A, [25.0, 2800.0, 1900.0, 1800.0, 280.0]);
    run.settings.width = SIZE;
    run.settings.height = SIZE;
    for s in &mut run.scenes {
        let sha = if s.scene == 2 {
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

both_engines!(
    upload_is_content_addressed_and_idempotent,
    bad_uploads_are_refused_and_store_nothing,
    uploads_follow_the_submit_token_rules,
    shifted_frames_are_flagged_identical_ones_are_not,
    usage_follows_runs_through_deletion,
    pages_show_the_frames,
    many_frames_are_listed_one_window_at_a_time,
);

/// Posts one run per frame in `shas`, each naming it in scene 2: the server takes a frame's
/// upload only once a stored run names it.
async fn name_frames(app: &axum::Router, shas: &[&str]) {
    for sha in shas {
        let r = post_run(app, &run_drawing(LLVMPIPE, sha)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
}

async fn upload_is_content_addressed_and_idempotent(db: Store) {
    let app = router(&db);
    let u = upload_of(&picture(0, false));
    let uri = format!("/api/v1/images/{}", u.sha);
    assert_eq!(head(&app, &u.sha).await, StatusCode::NOT_FOUND);
    // No stored run names it yet: refused with a code of its own, nothing stored.
    let early = put(&app, &uri, u.png.clone(), None).await;
    assert_eq!(early.status, StatusCode::NOT_FOUND, "{}", early.text);
    assert_eq!(early.json["error"]["code"], "frame_not_named");
    assert!(
        early.json["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("no stored run names")),
        "{}",
        early.text
    );
    assert_eq!(images_stored(&db).await, 0);
    name_frames(&app, &[&u.sha]).await;
    let first = put(
        &app,
        &format!("{uri}?width={SIZE}&height={SIZE}"),
        u.png.clone(),
        None,
    )
    .await;
    assert_eq!(first.status, StatusCode::CREATED, "{}", first.text);
    assert_eq!(first.json["created"], true);
    assert_eq!(first.json["width"], SIZE);
    assert_eq!(head(&app, &u.sha).await, StatusCode::OK);

    // Again, and the same pixels compressed differently: one row, 200.
    let again = put(&app, &uri, u.png.clone(), None).await;
    assert_eq!(
        (again.status, again.json["created"].clone()),
        (StatusCode::OK, false.into())
    );
    let mut other_encoding = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut other_encoding,
        image::codecs::png::CompressionType::Best,
        image::codecs::png::FilterType::NoFilter,
    )
    .write_image(
        picture(0, false).as_raw(),
        SIZE,
        SIZE,
        image::ExtendedColorType::Rgba8,
    )
    .expect("png");
    assert_ne!(other_encoding, u.png);
    assert_eq!(
        put(&app, &uri, other_encoding, None).await.status,
        StatusCode::OK
    );
    assert_eq!(images_stored(&db).await, 1);

    let got = get(&app, &uri).await;
    assert_eq!(got.status, StatusCode::OK);
    assert_eq!(got.headers[header::CONTENT_TYPE], "image/png");
    let size = get(&app, "/api/v1/images").await;
    assert_eq!(size.json["images"], 1);
    assert_eq!(size.json["bytes"], u.png.len());

    // Documented.
    let doc = get(&app, "/api/openapi.json").await.json;
    let item = &doc["paths"]["/api/v1/images/{sha256}"];
    for method in ["put", "head", "get"] {
        assert!(item[method].is_object(), "{method} missing: {item}");
    }
    assert!(item["put"]["responses"]["413"].is_object());
    assert!(doc["paths"]["/api/v1/scenes/{n}/images"]["get"].is_object());
    assert!(doc["components"]["schemas"]["SceneImages"].is_object());
}

async fn bad_uploads_are_refused_and_store_nothing(db: Store) {
    let app = router(&db);
    let u = upload_of(&picture(0, false));
    let giant_sha = pixels_sha256(RgbaImage::new(4096, 4097).as_raw());
    name_frames(
        &app,
        &[&u.sha, &upload_of(&picture(3, false)).sha, &giant_sha],
    )
    .await;
    let cases: Vec<(String, Vec<u8>, u16, &str)> = vec![
        // Wrong hash: the pixels of another picture.
        (
            format!("/api/v1/images/{}", upload_of(&picture(3, false)).sha),
            u.png.clone(),
            422,
            "sha256",
        ),
        // Not a hash at all.
        (
            "/api/v1/images/not-a-hash".to_owned(),
            u.png.clone(),
            422,
            "sha256",
        ),
        // Not a PNG.
        (
            format!("/api/v1/images/{}", u.sha),
            b"GIF89a...".to_vec(),
            400,
            "",
        ),
        // Wrong dimensions for what the run says.
        (
            format!("/api/v1/images/{}?width=700&height={SIZE}", u.sha),
            u.png.clone(),
            422,
            "width",
        ),
        // Larger than the limit (a 700×700 frame fits: 1.9 MB even uncompressed).
        (
            format!("/api/v1/images/{}", u.sha),
            vec![0u8; glperf_shared::image::MAX_IMAGE_BYTES + 1],
            413,
            "",
        ),
    ];
    for (uri, body, status, field) in cases {
        let r = put(&app, &uri, body, None).await;
        assert_eq!(r.status.as_u16(), status, "{uri}: {}", r.text);
        assert!(
            r.json["error"]["code"].is_string(),
            "{uri}: JSON error {}",
            r.text
        );
        if !field.is_empty() {
            assert_eq!(r.json["error"]["field"], field, "{uri}: {}", r.text);
        }
    }
    // A frame with too many pixels (compresses to almost nothing, would inflate to 64 MiB).
    let giant = encode(&RgbaImage::new(4096, 4097)).expect("png");
    let r = put(&app, &format!("/api/v1/images/{giant_sha}"), giant, None).await;
    assert_eq!(r.status.as_u16(), 422, "{}", r.text);
    assert_eq!(
        images_stored(&db).await,
        0,
        "nothing stored by a refused upload"
    );
    assert_eq!(head(&app, &u.sha).await, StatusCode::NOT_FOUND);
}

async fn uploads_follow_the_submit_token_rules(db: Store) {
    let app = router_with(
        &db,
        &Options {
            tokens: Tokens {
                submit: vec![SUBMIT.parse().expect("token")],
                admin: Some(ADMIN.parse().expect("token")),
            },
            ..Options::default()
        },
    );
    let u = upload_of(&picture(0, false));
    let uri = format!("/api/v1/images/{}", u.sha);
    let mut run = run_drawing(LLVMPIPE, &u.sha);
    run.id = uuid::Uuid::new_v4();
    let r = send(
        &app,
        Request::builder()
            .method(Method::POST)
            .uri("/api/v1/runs")
            .header(header::CONTENT_TYPE, "application/json")
            .header(header::AUTHORIZATION, format!("Bearer {SUBMIT}"))
            .body(Body::from(serde_json::to_vec(&run).expect("json")))
            .expect("request"),
    )
    .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    assert_eq!(
        put(&app, &uri, u.png.clone(), None).await.status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        put(&app, &uri, u.png.clone(), Some("unknown-token-0000000"))
            .await
            .status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(images_stored(&db).await, 0);
    assert_eq!(
        put(&app, &uri, u.png.clone(), Some(SUBMIT)).await.status,
        StatusCode::CREATED
    );
    // Reading needs no token, like the pages.
    assert_eq!(head(&app, &u.sha).await, StatusCode::OK);
}

/// `GET uri` (a scene's images) once every frame is compared: a request compares for a short
/// time itself and leaves the rest to the background.
async fn compared(app: &axum::Router, uri: &str) -> Reply {
    for _ in 0..200 {
        let r = get(app, uri).await;
        let settled = r.json["sizes"]
            .as_array()
            .is_some_and(|s| s.iter().all(|g| g["uncompared"] == 0));
        if settled || r.status != StatusCode::OK {
            return r;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    panic!("the frames of {uri} were not compared within 10 s");
}

async fn shifted_frames_are_flagged_identical_ones_are_not(db: Store) {
    let app = router(&db);
    let reference = upload_of(&picture(0, false));
    let noisy = upload_of(&picture(0, true));
    let shifted = upload_of(&picture(3, false));
    // Two runs of one driver and one of another GPU draw the reference; a third GPU's driver
    // rounds differently; a fourth draws the parallax offset shifted.
    for (renderer, sha) in [
        (LLVMPIPE, &reference.sha),
        (LLVMPIPE, &reference.sha),
        (GTX480, &reference.sha),
        ("Mesa Intel(R) UHD Graphics 620 (KBL GT2)", &noisy.sha),
        (
            "AMD Radeon RX 6600 (radeonsi, navi23, LLVM 17.0.6, DRM 3.54)",
            &shifted.sha,
        ),
    ] {
        let r = post_run(&app, &run_drawing(renderer, sha)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
    for u in [&reference, &noisy, &shifted] {
        let r = put(
            &app,
            &format!("/api/v1/images/{}", u.sha),
            u.png.clone(),
            None,
        )
        .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
    let v = compared(&app, "/api/v1/scenes/2/images").await;
    assert_eq!(v.status, StatusCode::OK, "{}", v.text);
    let g = &v.json["sizes"][0];
    assert_eq!(
        (g["width"].clone(), g["runs"].clone()),
        (SIZE.into(), 5.into()),
        "{}",
        v.text
    );
    assert_eq!(g["reference"]["sha256"], reference.sha.as_str());
    assert_eq!(g["reference"]["chosen_by"], "most_common");
    let flagged = g["visibly_different"].as_array().expect("list");
    assert_eq!(flagged.len(), 1, "{}", v.text);
    assert_eq!(flagged[0]["sha256"], shifted.sha.as_str());
    assert!(flagged[0]["psnr_db"].as_f64().expect("psnr") < 40.0);
    assert!(flagged[0]["diff_pixels"].as_u64().expect("count") > 100);

    let images = g["images"].as_array().expect("images");
    let of = |sha: &str| {
        images
            .iter()
            .find(|e| e["sha256"] == sha)
            .expect("listed")
            .clone()
    };
    let r = of(&reference.sha);
    assert_eq!(
        (r["identical"].clone(), r["runs"].clone()),
        (true.into(), 3.into())
    );
    assert_eq!(
        r["drivers"].as_array().expect("drivers").len(),
        2,
        "llvmpipe (2 runs) and GTX 480"
    );
    let n = of(&noisy.sha);
    assert_eq!(
        n["visibly_different"], false,
        "rounding noise is not a visible difference"
    );
    assert!(n["comparison"]["psnr_db"].as_f64().expect("finite") > 50.0);
    assert_eq!(n["comparison"]["max_diff"], 1);
    // The comparisons are stored: a second request computes nothing and answers the same.
    let again = get(&app, "/api/v1/scenes/2/images").await;
    assert_eq!(again.json, v.json);

    // A chosen reference GPU: the shifted driver's frame is then the reference, and every other
    // frame differs from it.
    let slug = flagged[0]["gpu"].as_str().expect("slug").to_owned();
    let v = compared(&app, &format!("/api/v1/scenes/2/images?reference={slug}")).await;
    let g = &v.json["sizes"][0];
    assert_eq!(g["reference"]["sha256"], shifted.sha.as_str(), "{}", v.text);
    assert_eq!(g["reference"]["chosen_by"], "gpu");
    assert_eq!(
        g["visibly_different"].as_array().expect("list").len(),
        3,
        "{}",
        v.text
    );

    assert_eq!(
        get(&app, "/api/v1/scenes/9/images").await.status,
        StatusCode::NOT_FOUND
    );
}

/// The scene's distinct frames as `store::scene_frames` gives them (on SQLite from the
/// trigger-kept `image_frames`) equal the usage rows grouped here: runs summed, pairs counted.
async fn assert_frames_match_usage(db: &Store, suite: &str, scene: u8) {
    let usage = store::scene_usage(db, suite, scene).await.expect("usage");
    let mut grouped: std::collections::BTreeMap<(i64, i64, String), (i64, i64)> =
        std::collections::BTreeMap::new();
    for u in &usage {
        let e = grouped
            .entry((u.width, u.height, u.sha256.clone()))
            .or_default();
        e.0 += u.runs;
        e.1 += 1;
    }
    let frames: std::collections::BTreeMap<(i64, i64, String), (i64, i64)> =
        store::scene_frames(db, suite, scene)
            .await
            .expect("frames")
            .into_iter()
            .map(|f| ((f.width, f.height, f.sha256), (f.runs, f.pairs)))
            .collect();
    assert_eq!(
        frames, grouped,
        "scene {scene}'s frame counts against its usage rows"
    );
}

async fn usage_follows_runs_through_deletion(db: Store) {
    let app = router_with(
        &db,
        &Options {
            tokens: Tokens {
                submit: Vec::new(),
                admin: Some(ADMIN.parse().expect("token")),
            },
            ..Options::default()
        },
    );
    let a = upload_of(&picture(0, false));
    let b = upload_of(&picture(2, false));
    let runs = [
        run_drawing(LLVMPIPE, &a.sha),
        run_drawing(LLVMPIPE, &a.sha),
        run_drawing(LLVMPIPE, &b.sha),
        // Another GPU drawing the same frame: one frame, two GPU × driver pairs.
        run_drawing(GTX480, &a.sha),
    ];
    for run in &runs {
        assert_eq!(post_run(&app, run).await.status, StatusCode::CREATED);
    }
    // A retry of a stored run counts nothing twice.
    assert_eq!(post_run(&app, &runs[0]).await.status, StatusCode::OK);
    let suite = format!("{SUITE_A}@{SIZE}x{SIZE}");
    let runs_of = |u: &[store::Usage], sha: &str| -> i64 {
        u.iter().filter(|x| x.sha256 == sha).map(|x| x.runs).sum()
    };
    let u = store::scene_usage(&db, &suite, 2).await.expect("usage");
    assert_eq!((runs_of(&u, &a.sha), runs_of(&u, &b.sha)), (3, 1), "{u:?}");
    assert!(u.iter().all(|x| !x.stored), "no PNG uploaded yet");
    let frames = store::scene_frames(&db, &suite, 2).await.expect("frames");
    let a_frame = frames.iter().find(|f| f.sha256 == a.sha).expect("frame a");
    assert_eq!((a_frame.runs, a_frame.pairs), (3, 2), "{frames:?}");
    for scene in [1, 2, 3] {
        assert_frames_match_usage(&db, &suite, scene).await;
    }

    for run in &runs[1..] {
        let r = send(
            &app,
            Request::builder()
                .method(Method::DELETE)
                .uri(format!("/api/v1/runs/{}", run.id))
                .header(header::AUTHORIZATION, format!("Bearer {ADMIN}"))
                .body(Body::empty())
                .expect("request"),
        )
        .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text);
    }
    let u = store::scene_usage(&db, &suite, 2).await.expect("usage");
    assert_eq!(u.len(), 1, "the frame no run names any more is gone: {u:?}");
    assert_eq!((u[0].sha256.as_str(), u[0].runs), (a.sha.as_str(), 1));
    for scene in [1, 2, 3] {
        assert_frames_match_usage(&db, &suite, scene).await;
    }

    // A stored run regrouped (another driver, as a migration re-keying runs would): its frame
    // moves with it.
    glperf_server::with_writer!(&db, pool => {
        sqlx::query("UPDATE runs SET driver_version = '99.1' WHERE id = $1")
            .bind(runs[0].id.to_string())
            .execute(pool)
            .await
            .map(|_| ())
    })
    .expect("update");
    let u = store::scene_usage(&db, &suite, 2).await.expect("usage");
    assert_eq!(u.len(), 1, "{u:?}");
    assert_eq!((u[0].driver_version.as_str(), u[0].runs), ("99.1", 1));
    for scene in [1, 2, 3] {
        assert_frames_match_usage(&db, &suite, scene).await;
    }
}

async fn pages_show_the_frames(db: Store) {
    let app = router(&db);
    let a = upload_of(&picture(0, false));
    let shifted = upload_of(&picture(3, false));
    let run = run_drawing(LLVMPIPE, &a.sha);
    for r in [
        &run,
        &run_drawing(GTX480, &a.sha),
        &run_drawing(LLVMPIPE, &shifted.sha),
    ] {
        assert_eq!(post_run(&app, r).await.status, StatusCode::CREATED);
    }
    for u in [&a, &shifted] {
        let r = put(
            &app,
            &format!("/api/v1/images/{}", u.sha),
            u.png.clone(),
            None,
        )
        .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }

    compared(&app, "/api/v1/scenes/2/images").await;
    let scene = get(&app, "/scenes/2").await;
    assert_eq!(scene.status, StatusCode::OK);
    assert!(
        scene.text.contains("spec-with-frame"),
        "the picture sits beside the scene's row of the design table"
    );
    assert!(scene.text.contains(&format!("/images/{}/thumb", a.sha)));
    assert!(scene
        .text
        .contains(&format!("/images/{}/diff/{}", shifted.sha, a.sha)));

    let page = get(&app, &format!("/runs/{}", run.id)).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(
        page.text.contains(&format!("/images/{}/thumb", a.sha)),
        "the run's frame"
    );
    assert_eq!(
        page.text.matches("frame not uploaded").count(),
        4,
        "scenes 1, 3, 4, 5 name frames the server lacks"
    );

    // The llvmpipe page: its two drivers' frames... one GPU, one driver, two frames here.
    let slug = get(&app, "/api/v1/gpus").await.json["gpus"]
        .as_array()
        .expect("gpus")
        .iter()
        .find(|g| g["name"].as_str().is_some_and(|n| n.contains("llvmpipe")))
        .map(|g| g["slug"].as_str().expect("slug").to_owned())
        .expect("llvmpipe listed");
    let gpu = get(&app, &format!("/gpus/{slug}")).await;
    assert!(gpu.text.contains("frame-groups"), "{}", gpu.text);
    assert!(gpu.text.contains(&format!("/images/{}/thumb", shifted.sha)));

    // Thumbnails: made once, then served from the cache.
    for _ in 0..2 {
        let t = get(&app, &format!("/images/{}/thumb", a.sha)).await;
        assert_eq!(t.status, StatusCode::OK);
        assert_eq!(t.headers[header::CONTENT_TYPE], "image/png");
    }
    // The cache row is written in the background (a read never waits for the writer).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while store::size(&db).await.expect("size").thumbnails != 1 {
        assert!(
            std::time::Instant::now() < deadline,
            "the thumbnail was never cached"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert_eq!(store::size(&db).await.expect("size").thumbnails, 1);
    let missing = get(&app, &format!("/images/{}/thumb", "0".repeat(64))).await;
    assert_eq!(missing.status, StatusCode::NOT_FOUND);
}

/// A scene of a large site has thousands of distinct frames: the API and the page list one
/// window of them and say how many there are; bad windows are refused.
async fn many_frames_are_listed_one_window_at_a_time(db: Store) {
    let app = router(&db);
    for i in 0..25 {
        let sha = pixels_sha256(format!("frame {i}").as_bytes());
        let r = post_run(&app, &run_drawing(LLVMPIPE, &sha)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text);
    }
    let v = get(&app, "/api/v1/scenes/2/images").await;
    assert_eq!(v.status, StatusCode::OK, "{}", v.text);
    let g = &v.json["sizes"][0];
    assert_eq!(g["distinct_images"], 25, "{}", v.text);
    assert_eq!(g["offset"], 0);
    assert_eq!(
        g["images"].as_array().expect("images").len(),
        20,
        "default window"
    );
    assert_eq!(g["uncompared"], 24, "nothing uploaded, so nothing compared");
    let first = g["images"][0]["sha256"].clone();
    assert_eq!(first, g["reference"]["sha256"], "the reference comes first");

    let v = get(&app, "/api/v1/scenes/2/images?limit=10&offset=20").await;
    let g = &v.json["sizes"][0];
    assert_eq!(
        (g["offset"].clone(), g["distinct_images"].clone()),
        (20.into(), 25.into())
    );
    let rest = g["images"].as_array().expect("images");
    assert_eq!(rest.len(), 5, "{}", v.text);
    assert!(rest.iter().all(|e| e["sha256"] != first));
    for bad in ["limit=0", "limit=501", "offset=-1", "offset=x"] {
        let r = get(&app, &format!("/api/v1/scenes/2/images?{bad}")).await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{bad}: {}",
            r.text
        );
    }

    let page = get(&app, "/scenes/2").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(
        page.text.contains("25 distinct frames in 25 runs"),
        "{}",
        page.text
    );
    assert!(page.text.contains("frames 1–20 of 25"));
    assert_eq!(page.text.matches("data-frame=").count(), 20);
    assert!(page.text.contains("frame_page=2#frames"));
    let page = get(&app, "/scenes/2?frame_page=2").await;
    assert!(page.text.contains("frames 21–25 of 25"));
    assert_eq!(page.text.matches("data-frame=").count(), 5);
}

/// SQLite stores `bytes` after the PNG in each row of `images`, behind the PNG's overflow
/// pages: summing it over the table reads the whole store. The store's size
/// (`GET /api/v1/images`) must come from the index of migration 0012 instead.
#[tokio::test]
async fn the_store_size_is_summed_from_an_index_on_sqlite() {
    let db = engines::sqlite().await;
    let app = router(&db.store);
    let u = upload_of(&picture(0, false));
    name_frames(&app, &[&u.sha]).await;
    let uri = format!("/api/v1/images/{}?width={SIZE}&height={SIZE}", u.sha);
    let stored = put(&app, &uri, u.png.clone(), None).await;
    assert_eq!(stored.status, StatusCode::CREATED, "{}", stored.text);
    use sqlx::Row;
    let glperf_server::db::PoolRef::Sqlite(pool) = db.store.readers() else {
        panic!("engines::sqlite() opened another engine");
    };
    let rows = sqlx::query(
        "EXPLAIN QUERY PLAN SELECT CAST(COALESCE(SUM(bytes), 0) AS BIGINT) FROM images",
    )
    .fetch_all(pool)
    .await
    .expect("plan");
    let plan: Vec<String> = rows
        .iter()
        .map(|r| r.try_get::<String, _>("detail").expect("detail"))
        .collect();
    assert!(
        plan.iter()
            .any(|d| d.contains("COVERING INDEX images_bytes")),
        "{plan:?}"
    );
    let size = get(&app, "/api/v1/images").await;
    assert_eq!(size.json["images"], 1);
    assert_eq!(size.json["bytes"], u.png.len());
    db.finish().await;
}
