//! The spool: one `<id>.json` file per run not yet acknowledged by the server, written
//! atomically (temporary file in the same folder, fsync, rename) so that a crash or a full disk
//! never leaves half a run behind. Runs the server refused move to `rejected/` with the
//! server's error in `<id>.error.txt` beside them, so `upload` does not send them again and a
//! user can still see what was wrong.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use uuid::Uuid;

/// Folder of refused runs, inside the spool.
pub const REJECTED: &str = "rejected";

/// A spool folder (created on first write).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Spool {
    dir: PathBuf,
}

impl Spool {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// `spool` in [`crate::sysinfo::data_dir`] (`$XDG_DATA_HOME/glperf/spool`, else
    /// `~/.local/share/glperf/spool`), else `./glperf-spool`.
    pub fn default_dir() -> PathBuf {
        crate::sysinfo::data_dir()
            .map_or_else(|| PathBuf::from("glperf-spool"), |d| d.join("spool"))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes `<id>.json` atomically and returns its path.
    pub fn save(&self, id: Uuid, body: &[u8]) -> io::Result<PathBuf> {
        fs::create_dir_all(&self.dir)?;
        let path = self.dir.join(format!("{id}.json"));
        write_atomic(&path, body)?;
        Ok(path)
    }

    pub fn remove(&self, path: &Path) -> io::Result<()> {
        match fs::remove_file(path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
            other => other,
        }
    }

    /// Spooled runs (`*.json` directly in the folder), sorted by name. An absent folder is an
    /// empty spool.
    pub fn list(&self) -> io::Result<Vec<PathBuf>> {
        let entries = match fs::read_dir(&self.dir) {
            Ok(e) => e,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e),
        };
        let mut runs = Vec::new();
        for entry in entries {
            let path = entry?.path();
            if path.is_file() && path.extension().is_some_and(|x| x == "json") {
                runs.push(path);
            }
        }
        runs.sort();
        Ok(runs)
    }

    /// Moves a spooled run to `rejected/` and writes `reason` beside it; returns the new path.
    pub fn reject(&self, path: &Path, reason: &str) -> io::Result<PathBuf> {
        let dir = self.dir.join(REJECTED);
        fs::create_dir_all(&dir)?;
        let name = path
            .file_name()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "spool path has no name"))?;
        let target = dir.join(name);
        fs::rename(path, &target)?;
        write_atomic(
            &target.with_extension("error.txt"),
            format!("{reason}\n").as_bytes(),
        )?;
        Ok(target)
    }

    /// Runs in `rejected/`.
    pub fn rejected(&self) -> io::Result<Vec<PathBuf>> {
        Spool::new(self.dir.join(REJECTED)).list()
    }
}

/// The run id of a spooled file: its `id` field, else its file name.
pub fn id_of(path: &Path, body: &[u8]) -> Option<Uuid> {
    #[derive(serde::Deserialize)]
    struct IdOnly {
        id: Uuid,
    }
    serde_json::from_slice::<IdOnly>(body)
        .map(|r| r.id)
        .ok()
        .or_else(|| path.file_stem()?.to_str()?.parse().ok())
}

/// Writes `bytes` to `path` so that readers see either the old file or the complete new one:
/// a temporary file in the same folder, flushed to disk, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_list_reject_remove() {
        let dir = tempfile::tempdir().expect("tempdir");
        let spool = Spool::new(dir.path().join("spool"));
        assert!(spool.list().expect("absent is empty").is_empty());
        let id = Uuid::new_v4();
        let path = spool.save(id, br#"{"id":"x"}"#).expect("saved");
        assert_eq!(spool.list().expect("list"), vec![path.clone()]);
        assert_eq!(id_of(&path, b"not json"), Some(id));

        let moved = spool.reject(&path, "HTTP 422").expect("rejected");
        assert!(spool.list().expect("list").is_empty());
        assert_eq!(spool.rejected().expect("list"), vec![moved.clone()]);
        let reason = fs::read_to_string(moved.with_extension("error.txt")).expect("reason");
        assert_eq!(reason, "HTTP 422\n");
        spool.remove(&moved).expect("removed");
        spool.remove(&moved).expect("removing twice is fine");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("run.json");
        write_atomic(&path, b"one").expect("write");
        write_atomic(&path, b"two").expect("overwrite");
        assert_eq!(fs::read(&path).expect("read"), b"two");
        let names: Vec<_> = fs::read_dir(dir.path()).expect("dir").collect();
        assert_eq!(names.len(), 1);
        assert!(write_atomic(&dir.path().join("missing/run.json"), b"x").is_err());
    }
}
