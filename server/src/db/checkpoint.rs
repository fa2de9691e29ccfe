//! SQLite's WAL checkpoints, moved off the commit path.
//!
//! Left to itself, SQLite checkpoints inside the commit that takes the WAL past 1,000 pages:
//! that commit copies the WAL into the database file and fsyncs it before it returns, and every
//! run of its group commit waits for it (the ingest bench compares both ways, see the README).
//! Here a background task checkpoints after commits instead, in PASSIVE mode
//! (it never waits for, or blocks, the writer or the readers), at most a few times a second.
//! SQLite's own checkpoint stays on as a safety net far above ([`SAFETY_NET_PAGES`]): writes
//! that bypass the writer (a delete, a rebuild, another process) keep the WAL bounded too.
//!
//! Durability is unchanged: a run is durable once its commit reached the WAL on disk, whether
//! or not a checkpoint has copied it since.

use std::time::Duration;

/// `wal_autocheckpoint` with background checkpoints: SQLite checkpoints by itself only when the
/// WAL passes this many pages (64 MB at 4 kB pages), which the background task never lets it.
pub const SAFETY_NET_PAGES: u32 = 16_384;

/// `journal_size_limit` of every connection, bytes: a checkpoint copies the WAL into the
/// database file but leaves the file as large as it ever grew (a burst of ingest, a rebuild);
/// with the limit, SQLite truncates it to this size each time the writer starts the WAL over
/// after a complete checkpoint, which the background checkpoints make happen between batches.
pub const WAL_SIZE_LIMIT: u64 = 8 << 20;

/// The shortest time between two background checkpoints: each one fsyncs the database file,
/// and the disk is shared with the commits it is meant to speed up.
const MIN_INTERVAL: Duration = Duration::from_millis(250);

/// Who checkpoints a SQLite database's WAL.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Checkpoints {
    /// A background task after commits; SQLite's own only as a safety net (the default).
    #[default]
    Background,
    /// SQLite's own, inside the commit that passes 1,000 pages (SQLite's default; the ingest
    /// bench compares both).
    Inline,
}

impl Checkpoints {
    /// The `wal_autocheckpoint` pragma's value for the pool's connections.
    pub(crate) fn autocheckpoint_pages(self) -> u32 {
        match self {
            Checkpoints::Background => SAFETY_NET_PAGES,
            Checkpoints::Inline => 1000,
        }
    }
}

/// The handle the writer pokes after each commit. The background task ends when every handle
/// is dropped (with the writer).
#[derive(Clone)]
pub(crate) struct Checkpointer {
    poke: Option<tokio::sync::mpsc::Sender<()>>,
}

impl Checkpointer {
    /// Starts the background task for `pool` on the background lane ([`crate::lane`]) (nothing for
    /// [`Checkpoints::Inline`]).
    pub(crate) fn start(pool: sqlx::SqlitePool, checkpoints: Checkpoints) -> Checkpointer {
        if checkpoints == Checkpoints::Inline {
            return Checkpointer { poke: None };
        }
        // One slot: pokes while a checkpoint runs fold into one more checkpoint after it.
        let (poke, mut poked) = tokio::sync::mpsc::channel::<()>(1);
        crate::lane::spawn(async move {
            while poked.recv().await.is_some() {
                // A store being closed pokes once more with its last commit; SQLite
                // checkpoints by itself when the last connection closes.
                if pool.is_closed() {
                    break;
                }
                match passive(&pool).await {
                    Ok(_) => {}
                    Err(sqlx::Error::PoolClosed) => break,
                    Err(e) => tracing::warn!(error = %e, "background WAL checkpoint failed"),
                }
                tokio::time::sleep(MIN_INTERVAL).await;
            }
        });
        Checkpointer { poke: Some(poke) }
    }

    /// Asks for a checkpoint soon; never waits.
    pub(crate) fn after_commit(&self) {
        if let Some(poke) = &self.poke {
            let _ = poke.try_send(());
        }
    }
}

/// A TRUNCATE checkpoint: copies the whole WAL into the database file and truncates the WAL to
/// zero bytes, waiting (busy timeout) for the writer and readers. For shutdown, when nothing
/// else writes: a WAL is deleted when the last connection closes, but not while another
/// process (a backup, a second reader) still has the file open.
pub(crate) async fn truncate(pool: &sqlx::SqlitePool) -> Result<(), sqlx::Error> {
    let (busy, _, _): (i64, i64, i64) = sqlx::query_as("PRAGMA wal_checkpoint(TRUNCATE)")
        .fetch_one(pool)
        .await?;
    if busy != 0 {
        tracing::warn!("the WAL could not be truncated: another connection holds it");
    }
    Ok(())
}

/// One PASSIVE checkpoint: copies what it can of the WAL into the database file without
/// waiting for any lock. Returns the WAL's size and how much of it is now in the database
/// file, in pages.
pub(crate) async fn passive(pool: &sqlx::SqlitePool) -> Result<(i64, i64), sqlx::Error> {
    let (_busy, log, done): (i64, i64, i64) = sqlx::query_as("PRAGMA wal_checkpoint(PASSIVE)")
        .fetch_one(pool)
        .await?;
    Ok((log, done))
}
