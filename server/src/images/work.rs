//! Where the CPU-heavy image work runs: decoding an upload, encoding its canonical PNG,
//! thumbnails, comparisons and difference images. Each job runs on Tokio's blocking threads
//! (never on an async worker, where it would stall every request scheduled there) and only
//! with a permit of one semaphore sized to the machine's cores: a burst of uploads waits for a
//! core instead of decoding hundreds of 40 MiB frames at once, and the pages keep their
//! threads.

use crate::error::Error;
use std::sync::LazyLock;
use tokio::sync::Semaphore;

/// The cores this process may use: the number of image jobs that run at once.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

static PERMITS: LazyLock<Semaphore> = LazyLock::new(|| Semaphore::new(cores()));

/// Runs `job` on a blocking thread once a core is free; its panic is an internal error.
pub async fn blocking<T, F>(job: F) -> Result<T, Error>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let _permit = PERMITS
        .acquire()
        .await
        .map_err(|_| anyhow::anyhow!("the image work semaphore is closed"))?;
    tokio::task::spawn_blocking(job)
        .await
        .map_err(|e| anyhow::anyhow!("image work panicked: {e}").into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn no_more_jobs_run_at_once_than_there_are_cores() {
        let running = Arc::new(AtomicUsize::new(0));
        let most = Arc::new(AtomicUsize::new(0));
        let jobs: Vec<_> = (0..4 * cores() + 2)
            .map(|_| {
                let (running, most) = (running.clone(), most.clone());
                tokio::spawn(blocking(move || {
                    let now = running.fetch_add(1, Ordering::SeqCst) + 1;
                    most.fetch_max(now, Ordering::SeqCst);
                    std::thread::sleep(Duration::from_millis(20));
                    running.fetch_sub(1, Ordering::SeqCst);
                }))
            })
            .collect();
        for job in jobs {
            job.await.expect("joined").expect("ran");
        }
        let most = most.load(Ordering::SeqCst);
        assert!(most <= cores(), "{most} jobs at once on {} cores", cores());
        assert!(most >= 1);
    }
}
