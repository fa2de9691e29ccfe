//! The background lane: a Tokio runtime of its own whose threads run at a lower CPU priority,
//! for the work no reader waits on: decoding and checking submitted runs, the group commits of
//! both engines (and, on SQLite, the writer's own connection thread), WAL checkpoints and the
//! refresh of the derived figures.
//!
//! Why: on a machine with few cores a steady stream of submissions keeps the cores busy in
//! bursts, and a page or API answer that arrives during one waits for a core although it waits
//! on no lock. The operating system's scheduler resolves that contention if it knows which
//! work may wait. On Linux the lane's threads are in the idle scheduling class (`SCHED_IDLE`):
//! a reader that wakes up takes the core from a lane thread at once, and the lane still gets
//! every core the readers leave idle (a submission is answered a little later, never refused).
//! Their nice value is raised by [`NICE`] as well, which is what remains where the idle class
//! is refused, and all there is elsewhere. A read flood slows submissions down instead of the
//! reverse, more so in the idle class (a lane thread then gets well under a hundredth of a core
//! that readers keep busy, against about a tenth at nice +10); the per-address limits
//! ([`crate::limits`]) bound such a flood. Measured (docs/measurements.md, "Where the ingest's
//! CPU goes"): under 100 runs/s on two cores, the time from a reader thread's wake-up
//! to its running had a 99.9th percentile of 0.9–1.6 ms with the lane at nice +10 and
//! 0.16–0.20 ms in the idle class.
//!
//! Threads inherit their creator's nice value and scheduling class on Linux, so a SQLite
//! connection opened from the lane (sqlx gives each connection a thread of its own) runs at the
//! lane's priority too: [`run`] opens the writer's connections there. Elsewhere than Linux the
//! lane is an ordinary runtime of its own.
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

/// The lane's priority: the idle scheduling class (with the nice value [`NICE`] higher), or
/// the normal class with a nice value this much higher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Priority {
    /// Linux's `SCHED_IDLE`, and [`NICE`] (the default).
    Idle,
    /// The normal class, the nice value this much higher (0: the readers' priority).
    Nice(i32),
}

impl Priority {
    /// How much higher the lane's nice value is.
    pub fn nice_offset(self) -> i32 {
        match self {
            Priority::Idle => NICE,
            Priority::Nice(n) => n,
        }
    }
}

/// The variable that chooses another priority for the process, read when the lane starts:
/// `idle` (the default) or a nice offset from 0 to 19 in the normal class; 0 runs the lane at
/// the readers' priority, which is how the page bench shows what the lower priority buys.
pub const PRIORITY_VAR: &str = "GLPERF_LANE_PRIORITY";

/// [`PRIORITY_VAR`]'s value read; an error names a bad one.
pub fn parse_priority(value: &str) -> Result<Priority, String> {
    let value = value.trim();
    if value == "idle" {
        return Ok(Priority::Idle);
    }
    match value.parse::<i32>() {
        Ok(n) if (0..=19).contains(&n) => Ok(Priority::Nice(n)),
        _ => Err(format!(
            "{PRIORITY_VAR}={value:?}: expected `idle` or a nice offset from 0 to 19"
        )),
    }
}

fn chosen_priority() -> Priority {
    match std::env::var(PRIORITY_VAR) {
        Err(_) => Priority::Idle,
        Ok(v) => parse_priority(&v).unwrap_or_else(|e| {
            tracing::warn!("{e}; using the default");
            Priority::Idle
        }),
    }
}

/// The name of the lane's threads.
const THREAD_NAME: &str = "glperf-lane";

/// Whether the calling thread is one of the lane's (they carry its name, and the threads they
/// start do not): where a SQLite connection opened here gets its thread, at the lane's priority.
pub fn on_a_lane_thread() -> bool {
    std::thread::current().name() == Some(THREAD_NAME)
}

static LANE: OnceLock<Runtime> = OnceLock::new();
static PRIORITY: OnceLock<Priority> = OnceLock::new();

/// The lane's priority (chosen when it starts: [`Priority::Idle`] unless [`PRIORITY_VAR`] says
/// otherwise).
pub fn priority() -> Priority {
    *PRIORITY.get_or_init(chosen_priority)
}

fn lane() -> &'static Runtime {
    LANE.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(crate::images::work::cores())
            .thread_name(THREAD_NAME)
            .on_thread_start(lower_priority)
            .enable_all()
            .build()
            // Only at start-up, when the process cannot create threads at all.
            .unwrap_or_else(|e| panic!("cannot start the background runtime: {e}"))
    })
}

/// Lowers the calling (new) thread's priority to [`priority`]. On Linux the nice value and the
/// scheduling class belong to each thread (setpriority(2) on a thread id, sched_setscheduler(2)
/// with id 0), and a thread inherits both from the thread that creates it, which is what the
/// lane relies on.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    {
        let chosen = priority();
        let me = rustix::thread::gettid();
        let result = current_nice().and_then(|now| {
            rustix::process::setpriority_process(Some(me), (now + chosen.nice_offset()).min(19))
                .map_err(std::io::Error::from)
        });
        if let Err(e) = result {
            tracing::warn!(error = %e, "cannot lower the background lane's priority");
        }
        if chosen == Priority::Idle {
            if let Err(e) = enter_idle_class() {
                tracing::warn!(error = %e, "cannot put the background lane in the idle class");
            }
        }
    }
}

/// Moves the calling thread into Linux's idle scheduling class (`SCHED_IDLE`), which any
/// unprivileged thread may enter.
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn enter_idle_class() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid `sched_param` that outlives the call, which only reads it;
    // id 0 names the calling thread. No memory is shared or handed over.
    let done = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    if done == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Whether the calling thread is in the idle scheduling class (Linux; from `/proc`).
#[cfg(target_os = "linux")]
pub fn in_idle_class() -> std::io::Result<bool> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat")?;
    parse_thread_stat(&stat)
        .map(|(_, idle)| idle)
        .ok_or_else(|| std::io::Error::other(format!("unreadable thread stat: {stat:?}")))
}

/// A thread's nice value and whether it is in the idle class, from its `/proc/.../stat` line:
/// the fields after the name in parentheses, nice the 19th field of the line, `policy` the 41st
/// (5 for `SCHED_IDLE`). `None` when the line has fewer fields.
#[cfg(target_os = "linux")]
pub fn parse_thread_stat(stat: &str) -> Option<(i32, bool)> {
    let after = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    let nice = fields.get(16)?.parse().ok()?;
    Some((nice, *fields.get(38)? == "5"))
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

    /// Whether a thread with this nice value and class runs at the lane's priority.
    fn lowered((nice, idle): (i32, bool), base: i32) -> bool {
        nice == (base + priority().nice_offset()).min(19) && idle == (priority() == Priority::Idle)
    }

    fn mine() -> (i32, bool) {
        (
            current_nice().expect("nice"),
            in_idle_class().expect("policy"),
        )
    }

    #[tokio::test]
    async fn lane_threads_run_at_the_lower_priority_and_callers_keep_theirs() {
        let before = mine();
        let lane = compute(mine).await;
        assert!(
            lowered(lane, before.0),
            "lane thread: {lane:?}, caller {before:?}"
        );
        if std::env::var_os(PRIORITY_VAR).is_none() {
            assert_eq!(priority(), Priority::Idle);
            assert!(lane.1, "the default is the idle class");
        }
        assert_eq!(mine(), before, "caller untouched");
        assert!(!before.1, "the caller is in the normal class");
    }

    #[tokio::test]
    async fn a_thread_the_lane_starts_inherits_its_priority() {
        // What a SQLite connection opened on the lane relies on: sqlx starts its thread there.
        let base = current_nice().expect("nice");
        let child = compute(|| std::thread::spawn(mine).join().expect("joined")).await;
        assert!(lowered(child, base), "child: {child:?}, base {base}");
    }

    #[test]
    fn entering_the_idle_class_reports_what_happened() {
        // On a thread of its own, so that no other test's thread is moved.
        std::thread::spawn(|| {
            assert!(!in_idle_class().expect("policy"), "a new thread is normal");
            enter_idle_class().expect("any thread may enter the idle class");
            assert!(in_idle_class().expect("policy"));
        })
        .join()
        .expect("joined");
    }

    #[test]
    fn a_thread_stat_line_gives_its_nice_value_and_class() {
        // 52 fields as Linux writes them; the name may hold spaces and parentheses.
        let line = |nice: &str, policy: &str| {
            let mut f: Vec<String> = (3..=52).map(|n| n.to_string()).collect();
            f[19 - 3] = nice.to_owned();
            f[41 - 3] = policy.to_owned();
            format!("4242 (sqlx (x) w) {}", f.join(" "))
        };
        assert_eq!(parse_thread_stat(&line("10", "5")), Some((10, true)));
        assert_eq!(parse_thread_stat(&line("-3", "0")), Some((-3, false)));
        assert_eq!(parse_thread_stat("4242 (short) S 1 2"), None);
        assert_eq!(parse_thread_stat("no parenthesis"), None);
        let own = std::fs::read_to_string("/proc/thread-self/stat").expect("stat");
        assert_eq!(
            parse_thread_stat(&own).map(|(n, _)| n),
            Some(current_nice().expect("nice"))
        );
    }

    #[test]
    fn the_priority_variable_is_read_strictly() {
        assert_eq!(parse_priority("0"), Ok(Priority::Nice(0)));
        assert_eq!(parse_priority(" 7 "), Ok(Priority::Nice(7)));
        assert_eq!(parse_priority("19"), Ok(Priority::Nice(19)));
        assert_eq!(parse_priority("idle"), Ok(Priority::Idle));
        assert_eq!(parse_priority(" idle\n"), Ok(Priority::Idle));
        for bad in ["20", "-1", "", "IDLE", "1.5", "idle10"] {
            assert!(parse_priority(bad).is_err(), "{bad:?}");
        }
        assert_eq!(Priority::Idle.nice_offset(), NICE);
        assert_eq!(Priority::Nice(3).nice_offset(), 3);
    }

    #[tokio::test]
    async fn a_panic_on_the_lane_reaches_the_caller() {
        let caught = tokio::spawn(compute(|| panic!("boom"))).await;
        let payload = caught.expect_err("panicked").into_panic();
        // The lane's own panic, not another one made up on the way.
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"boom"));
    }
}
