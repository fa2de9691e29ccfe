//! Sending a run's frames: content-addressed by their `image.sha256`, so a frame the server
//! already has (any earlier run that drew the same picture) costs one `HEAD` and no upload.
//!
//! Frames never decide a run's fate. They are spooled beside the run (`images/<sha256>.png` in
//! the spool) before anything is sent, uploaded after the server took the run, and whatever
//! cannot be sent now waits for `glperf-agent upload`. The server takes a frame only once a
//! stored run names it, so a frame that a run still waiting in the spool names is not sent at
//! all: it stays until that run is stored, and goes with the next pass after it. A frame the
//! server refuses (4xx: too large for it, a server without the images endpoint, or a frame no
//! stored run and no spooled run names: its run was refused or deleted) is dropped with a
//! warning: retrying cannot help.

use std::collections::HashSet;
use std::io;
use std::path::{Path, PathBuf};

use glperf_shared::image::{is_sha256_hex, MAX_IMAGE_BYTES};
use reqwest::StatusCode;

use super::{describe_transport_error, parse_error_body, Spool, Submitter, Token};
use crate::frame::Frame;

/// Folder of frames inside the spool.
pub const IMAGES: &str = "images";

/// Counts of one pass over the spooled frames.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ImageSummary {
    /// Uploaded (the server did not have them).
    pub sent: usize,
    /// Already on the server (HEAD said so): nothing uploaded.
    pub already_stored: usize,
    /// Refused by the server and dropped.
    pub refused: usize,
    /// Still spooled: the server could not be reached.
    pub kept: usize,
    /// Still spooled, not sent: a run still waiting in the spool names them, and the server
    /// takes a frame only after its run.
    pub waiting: usize,
    pub problems: Vec<String>,
}

impl Spool {
    fn images_dir(&self) -> PathBuf {
        self.dir().join(IMAGES)
    }

    /// Encodes `frames` as PNG into the spool (`images/<sha256>.png`) and returns their paths.
    /// A frame that cannot be encoded or written, or whose PNG the server would refuse as too
    /// large, is skipped with a warning: the run goes on without it.
    pub fn save_frames(&self, frames: &[&Frame]) -> Vec<PathBuf> {
        let mut saved = Vec::new();
        for frame in frames {
            let png = match frame.png() {
                Ok(png) if png.len() <= MAX_IMAGE_BYTES => png,
                Ok(png) => {
                    tracing::warn!(
                        scene = frame.scene,
                        "the frame's PNG is {} bytes, over the server's {MAX_IMAGE_BYTES}: not sent",
                        png.len()
                    );
                    continue;
                }
                Err(e) => {
                    tracing::warn!(scene = frame.scene, "cannot encode the frame: {e:#}");
                    continue;
                }
            };
            let path = self.images_dir().join(format!("{}.png", frame.sha256));
            let written = std::fs::create_dir_all(self.images_dir())
                .and_then(|()| super::write_atomic(&path, &png));
            match written {
                Ok(()) => saved.push(path),
                Err(e) => tracing::warn!(scene = frame.scene, "cannot spool the frame: {e}"),
            }
        }
        saved
    }

    /// Spooled frames, sorted by name; an absent folder is none.
    pub fn images(&self) -> io::Result<Vec<PathBuf>> {
        let entries = match std::fs::read_dir(self.images_dir()) {
            Ok(e) => e,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e),
        };
        let mut out = Vec::new();
        for entry in entries {
            let path = entry?.path();
            if path.is_file() && sha_of(&path).is_some() {
                out.push(path);
            }
        }
        out.sort();
        Ok(out)
    }
}

/// The frames (`scenes[].image.sha256`) the runs waiting in the spool name; a run file that
/// cannot be read or parsed names none (`upload` reports it).
fn named_by_spooled_runs(spool: &Spool) -> HashSet<String> {
    let mut named = HashSet::new();
    for path in spool.list().unwrap_or_default() {
        let Ok(body) = std::fs::read(&path) else {
            continue;
        };
        let Ok(run) = serde_json::from_slice::<serde_json::Value>(&body) else {
            continue;
        };
        for scene in run["scenes"].as_array().into_iter().flatten() {
            if let Some(sha) = scene["image"]["sha256"].as_str() {
                named.insert(sha.to_owned());
            }
        }
    }
    named
}

/// The sha256 a spooled frame is named by.
fn sha_of(path: &Path) -> Option<&str> {
    let name = path.file_name()?.to_str()?.strip_suffix(".png")?;
    is_sha256_hex(name).then_some(name)
}

/// What the server said about one frame.
enum Sent {
    Uploaded,
    AlreadyStored,
    Refused(String),
    /// No run stored on the server names it (and none in the spool does either).
    Unnamed(String),
}

/// The error code of a server that takes a frame only after a stored run names it.
const FRAME_NOT_NAMED: &str = "frame_not_named";

/// Why a frame could not be sent now (network, 5xx, 429): keep it for later.
struct Unreachable(String);

impl Submitter {
    fn image_url(&self, sha: &str) -> String {
        format!("{}/api/v1/images/{sha}", self.server())
    }

    /// `HEAD`, then `PUT` if the server lacks it. One attempt each: the server just took the
    /// run, and what fails now is kept for `upload`.
    fn send_image(&self, sha: &str, png: Vec<u8>) -> Result<Sent, Unreachable> {
        let head = self
            .client
            .head(self.image_url(sha))
            .send()
            .map_err(|e| Unreachable(describe_transport_error(&e)))?;
        if head.status() == StatusCode::OK {
            return Ok(Sent::AlreadyStored);
        }
        let mut put = self
            .client
            .put(self.image_url(sha))
            .header(reqwest::header::CONTENT_TYPE, "image/png");
        if let Some(Token(token)) = &self.config.token {
            put = put.bearer_auth(token);
        }
        let resp = put
            .body(png)
            .send()
            .map_err(|e| Unreachable(describe_transport_error(&e)))?;
        let status = resp.status();
        if status.is_success() {
            return Ok(Sent::Uploaded);
        }
        let (code, message, _) = parse_error_body(&resp.text().unwrap_or_default());
        let why = format!("HTTP {status}, {code}: {message}");
        if code == FRAME_NOT_NAMED {
            return Ok(Sent::Unnamed(why));
        }
        if status.is_server_error() || status == StatusCode::TOO_MANY_REQUESTS {
            Err(Unreachable(why))
        } else {
            Ok(Sent::Refused(why))
        }
    }
}

/// Sends every spooled frame that no spooled run names (those wait for their run); a frame is
/// deleted from the spool once the server has it (or refused it). Stops at the first
/// unreachable-server error and counts the rest as kept. Never fails: problems are counted and
/// described in the summary.
pub fn send_spooled_images(submitter: &Submitter, spool: &Spool) -> ImageSummary {
    let mut summary = ImageSummary::default();
    let waiting_for_run = named_by_spooled_runs(spool);
    let pending = match spool.images() {
        Ok(p) => p,
        Err(e) => {
            summary
                .problems
                .push(format!("cannot list the spooled frames: {e}"));
            return summary;
        }
    };
    let pending: Vec<&PathBuf> = pending
        .iter()
        .filter(|p| {
            let waits = sha_of(p).is_some_and(|sha| waiting_for_run.contains(sha));
            summary.waiting += usize::from(waits);
            !waits
        })
        .collect();
    for (i, path) in pending.iter().enumerate() {
        let Some(sha) = sha_of(path) else { continue };
        let png = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                summary.problems.push(format!("{}: {e}", path.display()));
                continue;
            }
        };
        match submitter.send_image(sha, png) {
            Ok(sent) => {
                match sent {
                    Sent::Uploaded => summary.sent += 1,
                    Sent::AlreadyStored => summary.already_stored += 1,
                    Sent::Refused(why) => {
                        summary.refused += 1;
                        summary
                            .problems
                            .push(format!("frame {sha} refused ({why}); dropped"));
                    }
                    Sent::Unnamed(why) => {
                        summary.refused += 1;
                        summary.problems.push(format!(
                            "frame {sha} dropped: neither a run on the server nor one in the \
                             spool names it ({why})"
                        ));
                    }
                }
                if let Err(e) = spool.remove(path) {
                    summary.problems.push(format!("{}: {e}", path.display()));
                }
            }
            Err(Unreachable(why)) => {
                summary.kept += pending.len() - i;
                summary.problems.push(format!(
                    "{} frames kept in the spool: {why}",
                    pending.len() - i
                ));
                break;
            }
        }
    }
    summary
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_spooled_by_their_hash() {
        let dir = tempfile::tempdir().expect("tempdir");
        let spool = Spool::new(dir.path());
        assert!(spool.images().expect("absent is empty").is_empty());
        let frame = Frame::new(2, 2, 1, vec![1, 2, 3, 255, 4, 5, 6, 255]);
        let saved = spool.save_frames(&[&frame, &frame]);
        assert_eq!(saved.len(), 2);
        let listed = spool.images().expect("list");
        assert_eq!(listed.len(), 1, "one file per distinct frame");
        assert_eq!(sha_of(&listed[0]), Some(frame.sha256.as_str()));
        // Runs and frames do not mix: the run list ignores the images folder.
        assert!(spool.list().expect("runs").is_empty());
        std::fs::write(dir.path().join(IMAGES).join("junk.png"), b"x").expect("junk");
        assert_eq!(spool.images().expect("list").len(), 1);
    }
}
