//! `glperf-server backup FILE`: a consistent copy of a live SQLite database.
//!
//! `VACUUM INTO` reads the database in one read transaction (WAL: writers carry on meanwhile,
//! the copy is the state at its start) and writes a compacted, self-contained file with the
//! migrations table included, so the copy opens as a glperf database as it is. PostgreSQL has
//! its own tool for this, `pg_dump` (see the README).

use super::Store;
use anyhow::{bail, Context};
use std::path::Path;

/// Writes a copy of `store`'s SQLite database to `file`, which must not exist yet.
pub async fn backup(store: &Store, file: &Path) -> anyhow::Result<()> {
    let Some(pool) = store.as_sqlite() else {
        bail!("backup copies SQLite databases; for PostgreSQL use pg_dump (see the README)");
    };
    if file.exists() {
        bail!(
            "{} exists already; a backup never overwrites",
            file.display()
        );
    }
    let target = file
        .to_str()
        .with_context(|| format!("{} is not valid UTF-8", file.display()))?;
    sqlx::query("VACUUM INTO $1")
        .bind(target)
        .execute(pool)
        .await
        .with_context(|| format!("cannot write the backup to {}", file.display()))?;
    Ok(())
}
