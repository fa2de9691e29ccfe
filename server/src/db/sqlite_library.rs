//! Process-wide settings of the SQLite library, made once before the first connection opens.
//!
//! **Memory statistics off.** SQLite counts every allocation it makes in process-wide
//! statistics (`SQLITE_CONFIG_MEMSTATUS`, on by default), behind one mutex that every
//! connection's every `malloc` and `free` takes. sqlx's SQLite driver copies each value of a
//! row on the connection's own thread and frees it on the thread that reads the row, so one
//! query's rows alone make two threads take turns at that mutex, and every other connection
//! (the group-commit writer, the refresher) takes it too. Worse, those run in the background
//! lane's idle scheduling class ([`crate::lane`]): a reader that finds the mutex held by one of
//! them waits until the idle thread gets a core back. Measured with the page bench on the 2-core
//! VM, one binary, four runs with the statistics and four without, alternated
//! (docs/measurements.md, "SQLite's memory statistics"): the median of `/changes` (500 rows)
//! idle 3.9–4.9 ms with them, 2.4–3.0 ms without; `/api/v1/changes` 0.77–0.98 → 0.41–0.60 ms.
//! The server never reads those statistics (nor sets a heap limit, which needs them).

use std::sync::OnceLock;

/// What [`configure`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Configured {
    /// The settings were made.
    Done,
    /// SQLite was already initialized in this process (a connection was opened before the
    /// store was), so it keeps its defaults; correct, only slower.
    TooLate,
}

/// Makes the settings the first time it is called in the process (before any connection opens
/// is the only time SQLite accepts them) and returns what the first call found.
pub fn configure() -> Configured {
    static DONE: OnceLock<Configured> = OnceLock::new();
    *DONE.get_or_init(|| {
        let found = memory_statistics_off();
        if found == Configured::TooLate {
            tracing::warn!(
                "SQLite was initialized before the store configured it; its memory statistics \
                 stay on (a global mutex on every allocation)"
            );
        }
        found
    })
}

/// `sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0)`, which SQLite refuses (`SQLITE_MISUSE`) once it
/// is initialized.
#[allow(unsafe_code)]
fn memory_statistics_off() -> Configured {
    // SAFETY: sqlite3_config takes this option with one int argument; SQLite checks itself that
    // it is not yet initialized (and answers SQLITE_MISUSE otherwise), and the OnceLock of
    // `configure` keeps two threads of this process from calling it at once.
    let rc = unsafe {
        libsqlite3_sys::sqlite3_config(
            libsqlite3_sys::SQLITE_CONFIG_MEMSTATUS,
            0 as std::os::raw::c_int,
        )
    };
    if rc == libsqlite3_sys::SQLITE_OK {
        Configured::Done
    } else {
        Configured::TooLate
    }
}

/// Whether SQLite keeps its memory statistics in this process: with them off, the bytes it
/// reports in use stay 0 however many connections are open.
#[allow(unsafe_code)]
pub fn memory_statistics_on() -> bool {
    // SAFETY: sqlite3_memory_used takes no argument and only reads a counter.
    unsafe { libsqlite3_sys::sqlite3_memory_used() > 0 }
}
