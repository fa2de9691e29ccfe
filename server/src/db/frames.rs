//! The image tables: `images` (each distinct frame's PNG, once), `image_thumbs` (the thumbnail
//! cache), `image_usage` (which GPU × driver drew which frame, kept by triggers on `runs`) and
//! `image_comparisons` (each frame against a reference, computed once: both are immutable).
//!
//! The PNGs live in the database, not in files beside it: `glperf-server backup` then copies
//! them with the runs in one consistent snapshot, PostgreSQL sites share them between server
//! processes, and a frame and its row can never disagree.

use crate::db::{Engine, Store};
use crate::error::Error;
use crate::images::diff::Comparison;
use crate::{with_pool, with_writer};
use chrono::{SecondsFormat, Utc};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

/// How much the image store holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StoreSize {
    /// Distinct frames stored.
    pub images: i64,
    /// Their PNGs, bytes.
    pub bytes: i64,
    /// Cached thumbnails and their bytes.
    pub thumbnails: i64,
    pub thumbnail_bytes: i64,
}

/// Holds SQLite's writer lock for a write outside ingest (see `SqliteStore::write_lock`):
/// writers queue here instead of in SQLite's busy handler.
async fn write_guard(
    db: &Store,
) -> Option<tokio::sync::MutexGuard<'_, crate::db::summary_cache::SummaryCache>> {
    match db {
        Store::Sqlite(s) => Some(s.write_lock.lock().await),
        Store::Postgres(_) => None,
    }
}

/// SQL for "`col` is one of the strings of the JSON array bound at `param`".
fn in_strings(db: &Store, param: &str) -> String {
    match db.engine() {
        Engine::Sqlite => format!("IN (SELECT value FROM json_each({param}))"),
        Engine::Postgres => format!("IN (SELECT jsonb_array_elements_text({param}::jsonb))"),
    }
}

pub async fn exists(db: &Store, sha: &str) -> sqlx::Result<bool> {
    let found: Option<i64> = with_pool!(db, pool => {
        sqlx::query_scalar("SELECT width FROM images WHERE sha256 = $1")
            .bind(sha)
            .fetch_optional(pool)
            .await
    })?;
    Ok(found.is_some())
}

/// The sizes (width, height) at which stored runs name frame `sha`: empty when no stored run
/// names it, and then its upload is refused (the server hosts only frames of its runs).
pub async fn named_sizes(db: &Store, sha: &str) -> sqlx::Result<Vec<(i64, i64)>> {
    with_pool!(db, pool => {
        sqlx::query_as(
            "SELECT DISTINCT width, height FROM image_usage WHERE sha256 = $1
             ORDER BY width, height",
        )
        .bind(sha)
        .fetch_all(pool)
        .await
    })
}

/// Stores a verified frame. `Ok(true)` when it is new, `Ok(false)` when it was already stored
/// (an idempotent retry, or another run's identical frame); 409 when the same pixel bytes were
/// stored with other dimensions (the hash does not cover the shape).
pub async fn put(
    db: &Store,
    sha: &str,
    width: u32,
    height: u32,
    png: &[u8],
) -> Result<bool, Error> {
    let now = Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true);
    let inserted = {
        let _guard = write_guard(db).await;
        with_writer!(db, pool => {
            sqlx::query(
                "INSERT INTO images (sha256, width, height, png, bytes, created)
                 VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (sha256) DO NOTHING",
            )
            .bind(sha)
            .bind(i64::from(width))
            .bind(i64::from(height))
            .bind(png)
            .bind(png.len() as i64)
            .bind(&now)
            .execute(pool)
            .await
            .map(|r| r.rows_affected())
        })?
    };
    if inserted == 1 {
        return Ok(true);
    }
    let stored: Option<(i64, i64)> = with_pool!(db, pool => {
        sqlx::query_as("SELECT width, height FROM images WHERE sha256 = $1")
            .bind(sha)
            .fetch_optional(pool)
            .await
    })?;
    match stored {
        Some((w, h)) if (w, h) == (i64::from(width), i64::from(height)) => Ok(false),
        Some((w, h)) => Err(Error::Conflict(format!(
            "image {sha} is stored as {w}×{h}, not {width}×{height}"
        ))),
        None => Err(anyhow::anyhow!("image {sha} neither inserted nor found").into()),
    }
}

/// The PNG of a stored frame.
pub async fn png(db: &Store, sha: &str) -> sqlx::Result<Option<Vec<u8>>> {
    with_pool!(db, pool => {
        sqlx::query_scalar("SELECT png FROM images WHERE sha256 = $1")
            .bind(sha)
            .fetch_optional(pool)
            .await
    })
}

/// Which of `shas` are stored.
pub async fn stored(db: &Store, shas: &[&str]) -> sqlx::Result<HashSet<String>> {
    if shas.is_empty() {
        return Ok(HashSet::new());
    }
    let list = serde_json::to_string(shas).unwrap_or_else(|_| "[]".to_owned());
    let sql = format!(
        "SELECT sha256 FROM images WHERE sha256 {}",
        in_strings(db, "$1")
    );
    let rows: Vec<String> = with_pool!(db, pool => {
        sqlx::query_scalar(&sql).bind(&list).fetch_all(pool).await
    })?;
    Ok(rows.into_iter().collect())
}

/// The thumbnail of a stored frame, made and cached on first request; `None` when the frame
/// is not stored.
pub async fn thumbnail(db: &Store, sha: &str, side: u32) -> Result<Option<Vec<u8>>, Error> {
    let cached: Option<Vec<u8>> = with_pool!(db, pool => {
        sqlx::query_scalar("SELECT png FROM image_thumbs WHERE sha256 = $1 AND side = $2")
            .bind(sha)
            .bind(i64::from(side))
            .fetch_optional(pool)
            .await
    })?;
    if let Some(t) = cached {
        return Ok(Some(t));
    }
    let Some(full) = png(db, sha).await? else {
        return Ok(None);
    };
    let thumb =
        crate::images::work::blocking(move || crate::images::thumb::make(&full, side)).await??;
    cache_in_background(db, "thumbnail", {
        let (sha, thumb) = (sha.to_owned(), thumb.clone());
        move |db| async move {
            with_writer!(&db, pool => {
                sqlx::query(
                    "INSERT INTO image_thumbs (sha256, side, png) VALUES ($1, $2, $3)
                     ON CONFLICT (sha256, side) DO NOTHING",
                )
                .bind(&sha)
                .bind(i64::from(side))
                .bind(&thumb)
                .execute(pool)
                .await
                .map(|_| ())
            })
        }
    });
    Ok(Some(thumb))
}

/// Stores what a read computed for the next reader (a thumbnail, a comparison) in a task of its
/// own, so that the read never waits for SQLite's writer: its answer is already made, and a
/// cache row that is lost (the server stopped first) is made again by the next reader.
fn cache_in_background<F, Fut>(db: &Store, what: &'static str, write: F)
where
    F: FnOnce(Store) -> Fut + Send + 'static,
    Fut: std::future::Future<Output = sqlx::Result<()>> + Send,
{
    let db = db.clone();
    crate::lane::spawn(async move {
        let _guard = write_guard(&db).await;
        if let Err(e) = write(db.clone()).await {
            tracing::warn!(error = %e, what, "caching a computed frame result failed");
        }
    });
}

/// Size of the image store and its thumbnail cache.
pub async fn size(db: &Store) -> sqlx::Result<StoreSize> {
    let (images, bytes, thumbnails, thumbnail_bytes): (i64, i64, i64, i64) = with_pool!(db, pool => {
        sqlx::query_as(
            "SELECT (SELECT COUNT(*) FROM images),
                        (SELECT CAST(COALESCE(SUM(bytes), 0) AS BIGINT) FROM images),
                        (SELECT COUNT(*) FROM image_thumbs),
                        (SELECT CAST(COALESCE(SUM(length(png)), 0) AS BIGINT) FROM image_thumbs)",
        )
        .fetch_one(pool)
        .await
    })?;
    Ok(StoreSize {
        images,
        bytes,
        thumbnails,
        thumbnail_bytes,
    })
}

/// One row of `image_usage` with its GPU's name: this GPU × driver drew this frame in `runs`
/// runs.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct Usage {
    pub scene: i64,
    pub width: i64,
    pub height: i64,
    pub gpu_id: i64,
    pub slug: String,
    pub name: String,
    /// `''` in the table: no driver version could be parsed from `GL_VERSION`.
    pub driver_version: String,
    pub sha256: String,
    pub runs: i64,
    /// Whether the PNG has been uploaded.
    pub stored: bool,
}

const USAGE_SELECT: &str = "SELECT u.scene, u.width, u.height, u.gpu_id, g.slug, g.name,
        u.driver_version, u.sha256, u.runs, (i.sha256 IS NOT NULL) AS stored
    FROM image_usage u
    JOIN gpus g ON g.id = u.gpu_id
    LEFT JOIN images i ON i.sha256 = u.sha256";

/// Every GPU × driver × frame of scene `scene` in `suite`.
pub async fn scene_usage(db: &Store, suite: &str, scene: u8) -> sqlx::Result<Vec<Usage>> {
    let sql = format!(
        "{USAGE_SELECT} WHERE u.suite_version = $1 AND u.scene = $2
         ORDER BY u.width, u.height, u.sha256, g.slug, u.driver_version"
    );
    with_pool!(db, pool => {
        sqlx::query_as(&sql).bind(suite).bind(i64::from(scene)).fetch_all(pool).await
    })
}

/// One distinct frame of a scene at one size, counted over every GPU × driver that drew it.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct FrameCount {
    pub width: i64,
    pub height: i64,
    pub sha256: String,
    pub runs: i64,
    /// GPU × driver pairs that drew it.
    pub pairs: i64,
    pub stored: bool,
    /// The most common frame of its size, which the comparison columns are against.
    pub reference: String,
    /// Against `reference`, if compared (`max_diff` is `NULL` if not).
    pub psnr_db: Option<f64>,
    pub max_diff: Option<i64>,
    pub diff_pixels: Option<i64>,
    pub pixels: Option<i64>,
}

impl FrameCount {
    /// Its stored comparison with the most common frame of its size, if there is one.
    pub fn comparison(&self) -> Option<Comparison> {
        Some(Comparison {
            psnr_db: self.psnr_db,
            max_diff: u8::try_from(self.max_diff?).unwrap_or(u8::MAX),
            diff_pixels: u64::try_from(self.diff_pixels?).unwrap_or(0),
            pixels: u64::try_from(self.pixels?).unwrap_or(0),
        })
    }
}

/// Every distinct frame of scene `scene` in `suite`, per size, with the most common frame of
/// its size (most runs, then smallest sha256) and its stored comparison with that frame.
///
/// PostgreSQL counts the frames of each size by grouping the scene's usage rows (`f`) and ranks
/// them to find each size's reference (`r`). On SQLite that grouping was most of a scene page's
/// time, so its counts come from `image_frames`, kept by triggers (migration 0006); each size's
/// reference is the first entry of its index, the frames are read per size (SQLite's planner
/// otherwise scans a ranked list once per frame), and the rows come packed as JSON (sqlx's
/// SQLite driver costs microseconds per column, and a scene of a large site has thousands).
pub async fn scene_frames(db: &Store, suite: &str, scene: u8) -> sqlx::Result<Vec<FrameCount>> {
    match db {
        Store::Sqlite(s) => scene_frames_sqlite(&s.pool, suite, scene).await,
        Store::Postgres(crate::db::postgres::PostgresStore { pool, .. }) => {
            sqlx::query_as(
                "WITH f AS (
                     SELECT width, height, sha256, CAST(SUM(runs) AS BIGINT) AS runs,
                            COUNT(*) AS pairs
                     FROM image_usage WHERE suite_version = $1 AND scene = $2
                     GROUP BY width, height, sha256),
                 r AS (
                     SELECT width, height, sha256 FROM (
                         SELECT width, height, sha256, ROW_NUMBER() OVER (
                             PARTITION BY width, height ORDER BY runs DESC, sha256) AS k
                         FROM f) AS ranked
                     WHERE k = 1)
                 SELECT f.width, f.height, f.sha256, f.runs, f.pairs,
                        (i.sha256 IS NOT NULL) AS stored, r.sha256 AS reference,
                        c.psnr_db, c.max_diff, c.diff_pixels, c.pixels
                 FROM f JOIN r ON r.width = f.width AND r.height = f.height
                 LEFT JOIN images i ON i.sha256 = f.sha256
                 LEFT JOIN image_comparisons c ON c.sha256 = f.sha256 AND c.reference = r.sha256",
            )
            .bind(suite)
            .bind(i64::from(scene))
            .fetch_all(pool)
            .await
        }
    }
}

async fn scene_frames_sqlite(
    pool: &sqlx::SqlitePool,
    suite: &str,
    scene: u8,
) -> sqlx::Result<Vec<FrameCount>> {
    use crate::db::pages::{decode_error, exact_real, exact_value};
    let json: String = sqlx::query_scalar(&format!(
        "WITH sizes AS (
             SELECT DISTINCT width, height FROM image_frames
             WHERE suite_version = $1 AND scene = $2),
         r AS (
             SELECT width, height,
                    (SELECT sha256 FROM image_frames x
                     WHERE x.suite_version = $1 AND x.scene = $2 AND x.width = sizes.width
                       AND x.height = sizes.height
                     ORDER BY x.runs DESC, x.sha256 LIMIT 1) AS sha256
             FROM sizes)
         SELECT json_group_array(json_array(f.width, f.height, f.sha256, f.runs, f.pairs,
                    i.sha256 IS NOT NULL, r.sha256, {}, c.max_diff, c.diff_pixels, c.pixels))
         FROM r CROSS JOIN image_frames f
             ON f.suite_version = $1 AND f.scene = $2 AND f.width = r.width
            AND f.height = r.height
         LEFT JOIN images i ON i.sha256 = f.sha256
         LEFT JOIN image_comparisons c ON c.sha256 = f.sha256 AND c.reference = r.sha256",
        exact_real("c.psnr_db")
    ))
    .bind(suite)
    .bind(i64::from(scene))
    .fetch_one(pool)
    .await?;
    type Packed = (
        i64,
        i64,
        String,
        i64,
        i64,
        i64,
        String,
        Option<String>,
        Option<i64>,
        Option<i64>,
        Option<i64>,
    );
    let packed: Vec<Packed> = serde_json::from_str(&json).map_err(decode_error)?;
    packed
        .into_iter()
        .map(|p| {
            Ok(FrameCount {
                width: p.0,
                height: p.1,
                sha256: p.2,
                runs: p.3,
                pairs: p.4,
                stored: p.5 != 0,
                reference: p.6,
                psnr_db: exact_value(p.7)?,
                max_diff: p.8,
                diff_pixels: p.9,
                pixels: p.10,
            })
        })
        .collect()
}

/// The GPU × driver rows of scene `scene` in `suite` at one size that drew one of `shas`
/// (index `image_usage_frame`: the size narrows the seek to the listed frames).
pub async fn scene_usage_of(
    db: &Store,
    suite: &str,
    scene: u8,
    (width, height): (i64, i64),
    shas: &[&str],
) -> sqlx::Result<Vec<Usage>> {
    if shas.is_empty() {
        return Ok(Vec::new());
    }
    let list = serde_json::to_string(shas).unwrap_or_else(|_| "[]".to_owned());
    let sql = format!(
        "{USAGE_SELECT} WHERE u.suite_version = $1 AND u.scene = $2 AND u.width = $3
           AND u.height = $4 AND u.sha256 {}
         ORDER BY u.sha256, g.slug, u.driver_version",
        in_strings(db, "$5")
    );
    with_pool!(db, pool => {
        sqlx::query_as(&sql)
            .bind(suite)
            .bind(i64::from(scene))
            .bind(width)
            .bind(height)
            .bind(&list)
            .fetch_all(pool)
            .await
    })
}

/// The rows of scene `scene` in `suite` drawn by the GPU `slug` (and driver `driver`).
pub async fn scene_usage_by(
    db: &Store,
    suite: &str,
    scene: u8,
    slug: &str,
    driver: Option<&str>,
) -> sqlx::Result<Vec<Usage>> {
    let sql = format!(
        "{USAGE_SELECT} WHERE u.suite_version = $1 AND u.scene = $2 AND g.slug = $3
           AND (CAST($4 AS TEXT) IS NULL OR u.driver_version = CAST($4 AS TEXT))"
    );
    with_pool!(db, pool => {
        sqlx::query_as(&sql).bind(suite).bind(i64::from(scene)).bind(slug).bind(driver)
            .fetch_all(pool).await
    })
}

/// Every frame one GPU drew in `suite`, per scene and driver.
///
/// SQLite is told to use `image_usage_gpu`: its planner prefers the primary key, whose first
/// column (the suite version) also matches and whose order matches the ORDER BY, and then reads
/// every GPU's rows of the suite (80,000 at 1,000 GPUs: 190 ms of a GPU page instead of 1).
pub async fn gpu_usage(db: &Store, gpu_id: i64, suite: &str) -> sqlx::Result<Vec<Usage>> {
    let select = match db.engine() {
        Engine::Sqlite => USAGE_SELECT.replacen(
            "FROM image_usage u",
            "FROM image_usage u INDEXED BY image_usage_gpu",
            1,
        ),
        Engine::Postgres => USAGE_SELECT.to_owned(),
    };
    let sql = format!(
        "{select} WHERE u.gpu_id = $1 AND u.suite_version = $2
         ORDER BY u.scene, u.width, u.height, u.sha256, u.driver_version"
    );
    with_pool!(db, pool => {
        sqlx::query_as(&sql).bind(gpu_id).bind(suite).fetch_all(pool).await
    })
}

/// Every stored comparison against `reference`, by the compared frame's sha256.
pub async fn comparisons_with(
    db: &Store,
    reference: &str,
) -> sqlx::Result<HashMap<String, Comparison>> {
    let rows: Vec<(String, Option<f64>, i64, i64, i64)> = with_pool!(db, pool => {
        sqlx::query_as(
            "SELECT sha256, psnr_db, max_diff, diff_pixels, pixels FROM image_comparisons
             WHERE reference = $1",
        )
        .bind(reference)
        .fetch_all(pool)
        .await
    })?;
    Ok(rows
        .into_iter()
        .map(|(sha, psnr_db, max_diff, diff_pixels, pixels)| {
            let c = Comparison {
                psnr_db,
                max_diff: u8::try_from(max_diff).unwrap_or(u8::MAX),
                diff_pixels: u64::try_from(diff_pixels).unwrap_or(0),
                pixels: u64::try_from(pixels).unwrap_or(0),
            };
            (sha, c)
        })
        .collect())
}

pub fn save_comparison(db: &Store, sha: &str, reference: &str, c: &Comparison) {
    let (sha, reference, c) = (sha.to_owned(), reference.to_owned(), *c);
    cache_in_background(db, "comparison", move |db| async move {
        with_writer!(&db, pool => {
            sqlx::query(
                "INSERT INTO image_comparisons (sha256, reference, psnr_db, max_diff, diff_pixels,
                                                pixels)
                 VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (sha256, reference) DO NOTHING",
            )
            .bind(&sha)
            .bind(&reference)
            .bind(c.psnr_db)
            .bind(i64::from(c.max_diff))
            .bind(i64::try_from(c.diff_pixels).unwrap_or(i64::MAX))
            .bind(i64::try_from(c.pixels).unwrap_or(i64::MAX))
            .execute(pool)
            .await
            .map(|_| ())
        })
    });
}
