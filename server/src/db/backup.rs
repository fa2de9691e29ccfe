//! `glperf-server backup FILE`: a consistent copy of a live SQLite database.
//!
//! The source is opened read-only and never created or migrated: a mistyped `--database`
//! path is an error ("no database at PATH"), not a new empty database that gets backed up.
//! `VACUUM INTO` reads it in one read transaction (WAL: writers carry on meanwhile, the copy is
//! the state at its start) and writes a compacted, self-contained file with the migrations
//! table included, so the copy opens as a glperf database as it is. PostgreSQL has its own tool
//! for this, `pg_dump` (see the README).
//!
//! The copy appears whole or not at all: it is written to a temporary file in the target's
//! directory, fsynced, given the target's name (a hard link, which fails rather than replace a
//! file that appeared meanwhile; a rename where the file system has no hard links), and the
//! directory is fsynced. On any failure the temporary file is removed.

use anyhow::{bail, Context};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{ConnectOptions, Connection};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Writes a copy of the SQLite database `database` (a `sqlite://` URL, as `--database`) to
/// `file`, which must not exist yet.
pub async fn backup(database: &str, file: &Path) -> anyhow::Result<()> {
    if database.starts_with("postgres:") || database.starts_with("postgresql:") {
        bail!("backup copies SQLite databases; for PostgreSQL use pg_dump (see the README)");
    }
    if !database.starts_with("sqlite:") {
        bail!("backup copies SQLite databases: --database must be a sqlite:// URL");
    }
    let options = SqliteConnectOptions::from_str(database)
        .with_context(|| format!("bad database URL {database:?}"))?;
    let source = options.get_filename().to_owned();
    if source.as_os_str() == ":memory:" || !source.is_file() {
        bail!("no database at {}", source.display());
    }
    if file.symlink_metadata().is_ok() {
        bail!(
            "{} exists already; a backup never overwrites",
            file.display()
        );
    }
    let name = file
        .file_name()
        .with_context(|| format!("{} names no file", file.display()))?;
    let dir = match file.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        bail!("no directory {} to write the backup in", dir.display());
    }

    let mut conn = options
        .read_only(true)
        .create_if_missing(false)
        .connect()
        .await
        .with_context(|| format!("cannot open the database at {}", source.display()))?;
    let copied = async {
        let glperf: Option<String> = sqlx::query_scalar(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations'",
        )
        .fetch_optional(&mut conn)
        .await
        .with_context(|| format!("cannot read the database at {}", source.display()))?;
        if glperf.is_none() {
            bail!("{} is not a glperf database", source.display());
        }
        let temp = Temp(dir.join(format!(
            ".{}.{}.partial",
            name.to_string_lossy(),
            uuid::Uuid::new_v4().simple()
        )));
        let target = temp
            .0
            .to_str()
            .with_context(|| format!("{} is not valid UTF-8", temp.0.display()))?
            .to_owned();
        sqlx::query("VACUUM INTO $1")
            .bind(target)
            .execute(&mut conn)
            .await
            .with_context(|| format!("cannot write the backup in {}", dir.display()))?;
        Ok(temp)
    }
    .await;
    let closed = conn.close().await;
    let temp = copied?;
    closed.context("closing the source database")?;

    let (temp_path, file, dir) = (temp.0.clone(), file.to_owned(), dir.clone());
    tokio::task::spawn_blocking(move || -> anyhow::Result<()> {
        std::fs::File::open(&temp_path)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("cannot fsync {}", temp_path.display()))?;
        publish(&temp_path, &file)?;
        sync_dir(&dir)?;
        Ok(())
    })
    .await
    .context("the backup's file operations panicked")??;
    // Published: nothing left to remove (the name is gone after a rename, a link after unlink).
    drop(temp);
    Ok(())
}

/// Gives the finished copy `temp` the name `file`, never replacing a file there.
fn publish(temp: &Path, file: &Path) -> anyhow::Result<()> {
    match std::fs::hard_link(temp, file) {
        Ok(()) => {
            std::fs::remove_file(temp)
                .with_context(|| format!("cannot remove {}", temp.display()))?;
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => bail!(
            "{} exists already; a backup never overwrites",
            file.display()
        ),
        // A file system without hard links: rename, after checking again.
        Err(_) => {
            if file.symlink_metadata().is_ok() {
                bail!(
                    "{} exists already; a backup never overwrites",
                    file.display()
                );
            }
            std::fs::rename(temp, file)
                .with_context(|| format!("cannot rename {} to {}", temp.display(), file.display()))
        }
    }
}

/// Makes the directory entry of the new file durable.
fn sync_dir(dir: &Path) -> anyhow::Result<()> {
    #[cfg(unix)]
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("cannot fsync the directory {}", dir.display()))?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// A temporary file, removed on drop if it still exists.
struct Temp(PathBuf);

impl Drop for Temp {
    fn drop(&mut self) {
        if self.0.symlink_metadata().is_ok() {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}
