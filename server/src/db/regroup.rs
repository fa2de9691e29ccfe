//! One-off data migrations that need Rust, run at start-up right after the SQL migrations.
//!
//! `migrations/*/0002_driver_cpu_identity.sql` queues the task `regroup_software_by_cpu` in the
//! `maintenance` table: software renderers are now one GPU per CPU model and thread count
//! ([`glperf_shared::gpu::identify_machine`]), so every run stored under a software renderer is
//! given the identity its own machine description yields today, its GPU row created where
//! needed, emptied GPU rows removed and the summaries rebuilt. Done here rather than in SQL
//! because the slug rule lives in `shared/src/gpu.rs` and a second copy in SQL would drift.
//!
//! Each step is idempotent and the task is deleted only after the last one, so a crash half way
//! just runs it again at the next start.

use crate::db::ingest::rebuild_summaries;
use crate::db::{gpu_identity, Store};
use crate::with_writer;
use anyhow::Context;
use glperf_shared::Run;

/// The task that moves software renderers' runs to their per-CPU GPU rows.
pub const REGROUP_SOFTWARE: &str = "regroup_software_by_cpu";

/// Runs every queued task.
pub async fn run_pending(store: &Store) -> anyhow::Result<()> {
    let pending: Vec<String> = with_writer!(store, pool => {
        sqlx::query_scalar("SELECT task FROM maintenance ORDER BY task")
            .fetch_all(pool)
            .await
    })?;
    for task in pending {
        match task.as_str() {
            REGROUP_SOFTWARE => {
                let moved = regroup_software(store).await?;
                if moved > 0 {
                    rebuild_summaries(store)
                        .await
                        .context("rebuilding summaries after regrouping")?;
                }
                tracing::info!(moved, "software renderers regrouped by CPU");
            }
            other => anyhow::bail!("unknown maintenance task {other:?}"),
        }
        with_writer!(store, pool => {
            sqlx::query("DELETE FROM maintenance WHERE task = $1")
                .bind(&task)
                .execute(pool)
                .await
                .map(|_| ())
        })?;
    }
    Ok(())
}

/// A stored run of a software renderer, where it is and what it says.
#[derive(sqlx::FromRow)]
struct Stored {
    seq: i64,
    gpu_id: i64,
    slug: String,
    received_at: String,
    body: String,
}

/// Moves every run of a software renderer whose identity changed to its new GPU row; returns
/// how many moved. One transaction.
async fn regroup_software(store: &Store) -> anyhow::Result<usize> {
    let _guard = match store {
        Store::Sqlite(s) => Some(s.write_lock.lock().await),
        Store::Postgres(_) => None,
    };
    with_writer!(store, pool => {
        let mut tx = pool.begin().await?;
        if store.as_postgres().is_some() {
            // Several servers may start at once: one regroups, the others wait and find nothing.
            sqlx::query("SELECT pg_advisory_xact_lock(hashtextextended('glperf:regroup', 0))")
                .execute(&mut *tx)
                .await?;
        }
        let runs: Vec<Stored> = sqlx::query_as(
            "SELECT r.seq, r.gpu_id, g.slug, r.received_at, r.body
             FROM runs r JOIN gpus g ON g.id = r.gpu_id WHERE g.software ORDER BY r.seq",
        )
        .fetch_all(&mut *tx)
        .await?;
        let mut moved = 0;
        for r in runs {
            let run: Run = serde_json::from_str(&r.body)
                .with_context(|| format!("stored run {} does not parse", r.seq))?;
            let id = gpu_identity(&run.machine);
            if id.slug == r.slug {
                continue;
            }
            let existing: Option<i64> = sqlx::query_scalar("SELECT id FROM gpus WHERE slug = $1")
                .bind(&id.slug)
                .fetch_optional(&mut *tx)
                .await?;
            let to = match existing {
                Some(to) => to,
                None => {
                    sqlx::query_scalar(
                        "INSERT INTO gpus (slug, name, vendor, software, first_seen, runs)
                         VALUES ($1, $2, $3, $4, $5, 0) RETURNING id",
                    )
                    .bind(&id.slug)
                    .bind(&id.name)
                    .bind(&id.vendor)
                    .bind(id.software)
                    .bind(&r.received_at)
                    .fetch_one(&mut *tx)
                    .await?
                }
            };
            sqlx::query("UPDATE runs SET gpu_id = $1 WHERE seq = $2")
                .bind(to)
                .bind(r.seq)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE scene_results SET gpu_id = $1 WHERE run_seq = $2")
                .bind(to)
                .bind(r.seq)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE gpus SET runs = runs + 1 WHERE id = $1")
                .bind(to)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE gpus SET runs = runs - 1 WHERE id = $1")
                .bind(r.gpu_id)
                .execute(&mut *tx)
                .await?;
            moved += 1;
        }
        if moved > 0 {
            // The first run of each regrouped GPU row decides when it was first seen.
            sqlx::query(
                "UPDATE gpus SET first_seen = (SELECT MIN(received_at) FROM runs
                                               WHERE runs.gpu_id = gpus.id)
                 WHERE software AND runs > 0",
            )
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "DELETE FROM gpu_scene_summary
                 WHERE gpu_id IN (SELECT id FROM gpus WHERE runs <= 0)",
            )
            .execute(&mut *tx)
            .await?;
            sqlx::query("DELETE FROM gpus WHERE runs <= 0")
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok::<usize, anyhow::Error>(moved)
    })
}
