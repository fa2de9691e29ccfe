//! Scene frames as pictures: stored once per distinct picture, shown on the pages, and compared
//! across drivers.
//!
//! A run's scene results name their frame by `image.sha256`, the SHA-256 of its RGBA8 pixels
//! ([`glperf_shared::image`]). The agent sends the PNG separately (`PUT /api/v1/images/{sha256}`,
//! after `HEAD` says the server lacks it), so a run's body does not grow by its pictures and a
//! picture a thousand runs drew is stored once.
//!
//! - [`png`]: checking an uploaded PNG against its hash and the size limits.
//! - [`diff`]: PSNR, the max-difference count and the difference image, and the threshold
//!   above which a frame counts as drawn visibly differently.
//! - [`thumb`]: thumbnails (made here, cached in the database).
//! - [`work`]: the semaphore and blocking threads every decode, encode and comparison runs on;
//!   [`diff_cache`]: difference images kept in memory, bounded by bytes.
//! - [`store`]: the tables (`images`, `image_thumbs`, `image_usage`, `image_comparisons`),
//!   whose SQL lives with the rest in [`crate::db::frames`].
//! - [`view`]: per scene, each distinct picture against the reference picture, and which
//!   GPUs × drivers drew which; what the scene page and `GET /api/v1/scenes/{n}/images` show.
//!
//! Which runs drew which picture is counted in `image_usage` by database triggers on `runs`
//! (`migrations/*/0003_images.sql`), in the transaction of every insert and delete, so ingest
//! needs no code of its own for it and the counts cannot drift from the runs.

pub mod diff;
pub mod diff_cache;
pub mod png;
pub use crate::db::frames as store;
pub mod thumb;
pub mod view;
pub mod work;
