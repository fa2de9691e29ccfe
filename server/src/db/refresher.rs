//! The background task that keeps the cached per-driver figures ([`super::derived`]) fresh, so
//! that no reader ever computes them or waits for the writer.
//!
//! Every write that changes a GPU's runs raises the GPU's generation in its own transaction
//! (triggers of migration `0007_gpu_generation` on SQLite, `0006` on PostgreSQL), which makes the
//! GPU's cached rows stale. Writers then [`Refresher::wake`] this task, which recomputes every
//! stale GPU once, however many readers come, and however many commits woke it meanwhile
//! (wakes while it works fold into one more pass). Readers read the cache as it stands: for the
//! moments between a commit and the refresh after it, figures across GPUs (the changes list,
//! a scene's audits) may lag the newest runs; a delete is refreshed before it is answered.

use super::Store;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Notify;

/// After a failed pass (the database away, say), how long the task waits before it tries again.
const RETRY_AFTER: Duration = Duration::from_secs(1);

/// How long the task lets writes gather after a wake before it passes: under steady ingest a
/// GPU's figures are recomputed a few times a second at most, not after every group commit,
/// and the figures lag a commit by about this much.
const GATHER: Duration = Duration::from_millis(200);

/// The handle writers wake the task with. Cheap to clone.
#[derive(Clone, Default)]
pub(crate) struct Refresher {
    wake: Arc<Notify>,
    closed: Arc<AtomicBool>,
    task: Arc<std::sync::Mutex<Option<tokio::task::JoinHandle<()>>>>,
}

impl Refresher {
    /// Asks for a pass over the stale GPUs; returns at once.
    pub(crate) fn wake(&self) {
        self.wake.notify_one();
    }

    /// Starts the task for `store` (whose refresher this is) on the background lane
    /// ([`crate::lane`]), with
    /// one pass at once for whatever went stale before the server started.
    pub(crate) fn start(&self, store: Store) {
        let this = self.clone();
        let task = crate::lane::spawn(async move {
            loop {
                if this.closed.load(Ordering::Acquire) {
                    break;
                }
                match super::derived::refresh_stale(&store).await {
                    Ok(n) if n > 0 => tracing::debug!(gpus = n, "derived figures refreshed"),
                    Ok(_) => {}
                    Err(sqlx::Error::PoolClosed) => break,
                    Err(e) => {
                        tracing::warn!(error = %e, "refreshing derived figures failed");
                        tokio::time::sleep(RETRY_AFTER).await;
                        this.wake.notify_one();
                    }
                }
                this.wake.notified().await;
                tokio::time::sleep(GATHER).await;
            }
        });
        *self.task.lock().unwrap_or_else(|e| e.into_inner()) = Some(task);
    }

    /// Ends the task and waits for it: a pass under way finishes first, so that closing the
    /// pools after this never cuts a transaction of the task off midway (PostgreSQL would
    /// then roll it back after the client has moved on, still holding its locks).
    pub(crate) async fn stop(&self) {
        self.closed.store(true, Ordering::Release);
        self.wake.notify_one();
        let task = self.task.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(task) = task {
            let _ = task.await;
        }
    }
}
