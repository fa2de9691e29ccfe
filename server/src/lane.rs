//! The background lane: a Tokio runtime of its own whose threads run at a lower CPU priority,
//! for the work no reader waits on: decoding and checking submitted runs, the group commits of
//! both engines (and, on SQLite, the writer's own connection thread), WAL checkpoints and the
//! refresh of the derived figures.
//!
//! Why: on a machine with few cores a steady stream of submissions keeps the cores busy in
//! bursts, and a page or API answer that arrives during one waits for a core although it waits
//! on no lock. The operating system's scheduler resolves that contention if it knows which
//! work may wait: the lane's threads have a nice value [`NICE`] higher, so a reader that wakes
//! up is given a core before them, and they still get every core the readers leave idle (a
//! submission is answered a little later, never refused). Measured with the page bench on two
//! cores under 100 runs/s: with the lane at the readers' priority the pages' medians rose
//! 30–100 %, with it at +10 they stayed within 0–45 % of idle (docs/measurements.md). A read
//! flood slows submissions down instead of the reverse; the per-address limits
//! ([`crate::limits`]) bound such a flood.
//!
//! Threads inherit their creator's nice value on Linux, so a SQLite connection opened from the
//! lane (sqlx gives each connection a thread of its own) runs at the lane's priority too:
//! [`run`] opens the writer's connections there. Elsewhere than Linux the lane is an ordinary
//! runtime of its own.
//!
//! One lane for the process, started on first use and never shut down: stores opened and
//! closed by tests share it, and no runtime is dropped inside another.

use std::future::Future;
use std::sync::OnceLock;
use tokio::runtime::{Handle, Runtime};

/// How much higher the lane's nice value is than the thread that starts it (nice values run
/// from -20 to 19, the highest the lowest priority; 19 at most). 10 gives a lane thread about
/// a tenth of a core that a reader also wants (the scheduler weighs nice 10 at 110 against
/// 1024 for nice 0) and every core no reader wants. Relative, so that a server started under
/// `nice` keeps its lane below its readers (and an unprivileged one is never refused).
pub const NICE: i32 = 10;

// Linux's `SCHED_IDLE` was tried instead of a nice value: no reader's p99 was better than at
// nice +10, so the simpler nice value stays (docs/measurements.md).

/// The variable that chooses another nice offset for the process (0 to 19), read when the
/// lane starts: 0 runs the lane at the readers' priority, which is how the page bench shows
/// what the lower priority buys.
pub const PRIORITY_VAR: &str = "GLPERF_LANE_PRIORITY";

/// [`PRIORITY_VAR`]'s value read; an error names a bad one.
pub fn parse_priority(value: &str) -> Result<i32, String> {
    match value.trim().parse::<i32>() {
        Ok(n) if (0..=19).contains(&n) => Ok(n),
        _ => Err(format!(
            "{PRIORITY_VAR}={value:?}: expected a nice offset from 0 to 19"
        )),
    }
}

fn chosen_priority() -> i32 {
    match std::env::var(PRIORITY_VAR) {
        Err(_) => NICE,
        Ok(v) => parse_priority(&v).unwrap_or_else(|e| {
            tracing::warn!("{e}; using the default");
            NICE
        }),
    }
}

static LANE: OnceLock<Runtime> = OnceLock::new();
static PRIORITY: OnceLock<i32> = OnceLock::new();

/// How much higher the lane's nice value is than the rest of the process (chosen when it
/// starts: [`NICE`] unless [`PRIORITY_VAR`] says otherwise).
pub fn priority() -> i32 {
    *PRIORITY.get_or_init(chosen_priority)
}

fn lane() -> &'static Runtime {
    LANE.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(crate::images::work::cores())
            .thread_name("glperf-lane")
            .on_thread_start(lower_priority)
            .enable_all()
            .build()
            // Only at start-up, when the process cannot create threads at all.
            .unwrap_or_else(|e| panic!("cannot start the background runtime: {e}"))
    })
}

/// Lowers the calling (new) thread's priority to [`priority`]. On Linux the nice value belongs
/// to each thread (setpriority(2) on a thread id), and a thread inherits it from the thread
/// that creates it, which is what the lane relies on.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    {
        let offset = priority();
        let me = rustix::thread::gettid();
        let result = current_nice().and_then(|now| {
            rustix::process::setpriority_process(Some(me), (now + offset).min(19))
                .map_err(std::io::Error::from)
        });
        if let Err(e) = result {
            tracing::warn!(error = %e, "cannot lower the background lane's priority");
        }
    }
}

/// The lane's runtime, to spawn on.
pub fn handle() -> &'static Handle {
    lane().handle()
}

/// Starts `task` on the lane; it runs whether or not anyone awaits the handle.
pub fn spawn<F>(task: F) -> tokio::task::JoinHandle<F::Output>
where
    F: Future + Send + 'static,
    F::Output: Send + 'static,
{
    handle().spawn(task)
}

/// Runs `task` on the lane and waits for its output; a panic in it panics here.
pub async fn run<F>(task: F) -> F::Output
where
    F: Future + Send + 'static,
    F::Output: Send + 'static,
{
    match spawn(task)
        .await
        .map_err(tokio::task::JoinError::try_into_panic)
    {
        Ok(out) => out,
        Err(Ok(panic)) => std::panic::resume_unwind(panic),
        // The lane is never shut down, and nobody aborts this task.
        Err(Err(e)) => panic!("a background task was cancelled: {e}"),
    }
}

/// Runs the CPU work `job` on the lane and waits for its result.
pub async fn compute<T, F>(job: F) -> T
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    run(async move { job() }).await
}

/// The calling thread's nice value (Linux).
#[cfg(target_os = "linux")]
pub fn current_nice() -> std::io::Result<i32> {
    let me = rustix::thread::gettid();
    rustix::process::getpriority_process(Some(me)).map_err(std::io::Error::from)
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// Whether a thread with this nice value runs at the lane's priority.
    fn lowered(nice: i32, base: i32) -> bool {
        nice == (base + priority()).min(19)
    }

    #[tokio::test]
    async fn lane_threads_run_at_the_lower_priority_and_callers_keep_theirs() {
        let before = current_nice().expect("nice");
        let nice = compute(|| current_nice().expect("nice")).await;
        assert!(
            lowered(nice, before),
            "lane thread: nice {nice}, base {before}"
        );
        if std::env::var_os(PRIORITY_VAR).is_none() {
            assert_eq!(priority(), NICE);
        }
        assert_eq!(current_nice().expect("nice"), before, "caller untouched");
    }

    #[tokio::test]
    async fn a_thread_the_lane_starts_inherits_its_priority() {
        // What a SQLite connection opened on the lane relies on: sqlx starts its thread there.
        let base = current_nice().expect("nice");
        let nice = compute(|| {
            std::thread::spawn(|| current_nice().expect("nice"))
                .join()
                .expect("joined")
        })
        .await;
        assert!(lowered(nice, base), "child: nice {nice}, base {base}");
    }

    #[test]
    fn the_priority_variable_is_read_strictly() {
        assert_eq!(parse_priority("0"), Ok(0));
        assert_eq!(parse_priority(" 7 "), Ok(7));
        assert_eq!(parse_priority("19"), Ok(19));
        for bad in ["20", "-1", "", "idle", "1.5"] {
            assert!(parse_priority(bad).is_err(), "{bad:?}");
        }
    }

    #[tokio::test]
    async fn a_panic_on_the_lane_reaches_the_caller() {
        let caught = tokio::spawn(compute(|| panic!("boom"))).await;
        let payload = caught.expect_err("panicked").into_panic();
        // The lane's own panic, not another one made up on the way.
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"boom"));
    }
}
