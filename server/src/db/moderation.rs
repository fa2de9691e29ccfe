//! The moderation trail: `moderation_log` (one row per delete and per restore: what, when,
//! which admin token's label, from which address) and `moderation_frames` (the PNGs a delete
//! took out of the image store). A deleted run's canonical body is kept in its log row, so a
//! wrong delete can be undone ([`restore`]): the run is stored again through the ordinary
//! ingest path, with the label of the token that first submitted it, and its frames come back.
//!
//! Nothing here is read by a page or by a public API answer: a deleted run leaves every results
//! table and summary, and only the admin token can list the trail.

use crate::db::ingest::{insert_run_by, Inserted};
use crate::db::tx::{on_tx, Tx};
use crate::db::Store;
use crate::error::Error;
use crate::with_pool;
use chrono::{SecondsFormat, Utc};
use glperf_shared::Run;
use serde::{Deserialize, Serialize};

/// Runs `$body` (a `Result<_, Error>`, with `$tx` a `&mut Tx`) in a write transaction of
/// `$db`, committed when it is `Ok`: on SQLite under the writer's lock, `BEGIN IMMEDIATE`.
macro_rules! in_write_tx {
    ($db:expr, $tx:ident => $body:expr) => {
        match $db {
            Store::Sqlite(s) => {
                let _writer = s.write_lock.lock().await;
                let mut t = s.writer.begin_with("BEGIN IMMEDIATE").await?;
                let out = {
                    let $tx = &mut Tx::Sqlite(&mut t);
                    $body
                }?;
                t.commit().await?;
                out
            }
            Store::Postgres(p) => {
                let mut t = p.pool.begin().await?;
                let out = {
                    let $tx = &mut Tx::Postgres(&mut t);
                    $body
                }?;
                t.commit().await?;
                out
            }
        }
    };
}

/// Who did a moderation action, as the trail records it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Actor {
    /// The admin token's label (never the token).
    pub label: String,
    /// The client's address, when known.
    pub peer: Option<String>,
}

impl Actor {
    /// The admin token of a request.
    pub fn admin(label: &str, peer: Option<String>) -> Actor {
        Actor {
            label: label.to_owned(),
            peer,
        }
    }

    /// The server itself (a tool or test calling the storage functions directly).
    pub fn internal() -> Actor {
        Actor {
            label: "server".to_owned(),
            peer: None,
        }
    }
}

/// What a run delete has written to the trail so far: its entry, and the frames its run named.
pub(crate) struct RunTrail {
    entry: i64,
    frames: Vec<String>,
}

fn now() -> String {
    Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true)
}

/// The distinct frames (`scenes[].image.sha256`) a canonical run body names, sorted.
fn frames_of(body: &str) -> Vec<String> {
    let Ok(run) = serde_json::from_str::<serde_json::Value>(body) else {
        return Vec::new();
    };
    let mut shas: Vec<String> = run["scenes"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|s| s["image"]["sha256"].as_str().map(str::to_owned))
        .collect();
    shas.sort();
    shas.dedup();
    shas
}

/// First step of a moderated run delete, in its transaction: the run's body, submitter and
/// arrival go into a new trail entry. `None` (nothing written) when no such run is stored.
pub(crate) async fn before_run_delete(
    tx: &mut Tx<'_, '_>,
    id: &str,
    actor: &Actor,
) -> Result<Option<RunTrail>, Error> {
    let found: Option<(String, Option<String>, String)> = on_tx!(tx, c => sqlx::query_as(
        "SELECT body, submitted_by, received_at FROM runs WHERE id = $1",
    )
    .bind(id)
    .fetch_optional(&mut *c)
    .await)?;
    let Some((body, submitted_by, received_at)) = found else {
        return Ok(None);
    };
    let entry: i64 = on_tx!(tx, c => sqlx::query_scalar(
        "INSERT INTO moderation_log (at, action, target, token_label, peer, run_body,
                                     submitted_by, received_at)
         VALUES ($1, 'delete_run', $2, $3, $4, $5, $6, $7) RETURNING id",
    )
    .bind(now())
    .bind(id)
    .bind(&actor.label)
    .bind(actor.peer.as_deref())
    .bind(&body)
    .bind(submitted_by.as_deref())
    .bind(&received_at)
    .fetch_one(&mut *c)
    .await)?;
    Ok(Some(RunTrail {
        entry,
        frames: frames_of(&body),
    }))
}

/// Last step of a moderated run delete, after the run's rows are gone (and with them, by the
/// triggers on `runs`, its `image_usage` rows): each of its frames that no run names any more
/// moves from the image store into the trail, with its thumbnails and comparisons dropped.
/// Returns the trail entry.
pub(crate) async fn after_run_delete(tx: &mut Tx<'_, '_>, trail: &RunTrail) -> Result<i64, Error> {
    for sha in &trail.frames {
        move_unnamed_frame(tx, trail.entry, sha).await?;
    }
    Ok(trail.entry)
}

/// Moves frame `sha` into the trail under `entry` unless some run still names it.
async fn move_unnamed_frame(tx: &mut Tx<'_, '_>, entry: i64, sha: &str) -> Result<(), Error> {
    const UNNAMED: &str = "NOT EXISTS (SELECT 1 FROM image_usage u WHERE u.sha256 = $1)";
    on_tx!(tx, c => sqlx::query(&format!(
        "INSERT INTO moderation_frames (entry, sha256, width, height, png)
         SELECT $2, sha256, width, height, png FROM images WHERE sha256 = $1 AND {UNNAMED}"
    ))
    .bind(sha)
    .bind(entry)
    .execute(&mut *c)
    .await.map(|_| ()))?;
    remove_frame(tx, sha, Some(UNNAMED)).await
}

/// Deletes frame `sha` from the image store (its thumbnails go by the foreign key), and every
/// comparison it is in, when `condition` (SQL over `$1`, the sha256) holds.
async fn remove_frame(
    tx: &mut Tx<'_, '_>,
    sha: &str,
    condition: Option<&str>,
) -> Result<(), Error> {
    let condition = condition.map_or_else(String::new, |c| format!(" AND {c}"));
    for sql in [
        format!("DELETE FROM image_comparisons WHERE (sha256 = $1 OR reference = $1){condition}"),
        format!("DELETE FROM image_thumbs WHERE sha256 = $1{condition}"),
        format!("DELETE FROM images WHERE sha256 = $1{condition}"),
    ] {
        on_tx!(tx, c => sqlx::query(&sql).bind(sha).execute(&mut *c).await.map(|_| ()))?;
    }
    Ok(())
}

/// Removes a stored frame by moderation: the PNG leaves the image store for the trail, and
/// uploads of it are refused (410) until it is restored. `None` when it is not stored.
pub async fn delete_image(db: &Store, sha: &str, actor: &Actor) -> Result<Option<i64>, Error> {
    Ok(in_write_tx!(db, tx => async {
        let stored: Option<i64> = on_tx!(tx, c => sqlx::query_scalar(
            "SELECT width FROM images WHERE sha256 = $1",
        )
        .bind(sha)
        .fetch_optional(&mut *c)
        .await)?;
        if stored.is_none() {
            return Ok::<_, Error>(None);
        }
        let entry: i64 = on_tx!(tx, c => sqlx::query_scalar(
            "INSERT INTO moderation_log (at, action, target, token_label, peer)
             VALUES ($1, 'delete_image', $2, $3, $4) RETURNING id",
        )
        .bind(now())
        .bind(sha)
        .bind(&actor.label)
        .bind(actor.peer.as_deref())
        .fetch_one(&mut *c)
        .await)?;
        on_tx!(tx, c => sqlx::query(
            "INSERT INTO moderation_frames (entry, sha256, width, height, png)
             SELECT $2, sha256, width, height, png FROM images WHERE sha256 = $1",
        )
        .bind(sha)
        .bind(entry)
        .execute(&mut *c)
        .await.map(|_| ()))?;
        remove_frame(tx, sha, None).await?;
        Ok(Some(entry))
    }
    .await))
}

/// Whether frame `sha` was removed by moderation and not restored since: its upload is
/// refused, or anyone could put it back.
pub async fn is_removed(db: &Store, sha: &str) -> sqlx::Result<bool> {
    let found: Option<i64> = with_pool!(db, pool => {
        sqlx::query_scalar(
            "SELECT id FROM moderation_log
             WHERE target = $1 AND action = 'delete_image' AND restored_by IS NULL LIMIT 1",
        )
        .bind(sha)
        .fetch_optional(pool)
        .await
    })?;
    Ok(found.is_some())
}

/// One entry of the moderation trail.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Entry {
    pub id: i64,
    /// When (RFC 3339).
    pub at: String,
    /// `delete_run`, `delete_image` or `restore`.
    pub action: String,
    /// The run id, the frame's sha256, or (for `restore`) the id of the entry undone.
    pub target: String,
    /// The label of the admin token that did it.
    pub token_label: String,
    /// The client's address, when known.
    pub peer: Option<String>,
    /// `delete_run`: the label of the token that had submitted the run (none: no token).
    pub submitted_by: Option<String>,
    /// `delete_run`: when the run had been stored.
    pub received_at: Option<String>,
    /// The `restore` entry that undid this one, if any.
    pub restored_by: Option<i64>,
    /// Frames this delete took out of the image store (kept for a restore).
    pub frames: i64,
    /// `delete_run`: the deleted run, as it was stored.
    pub run: Option<Run>,
}

type EntryRow = (
    i64,
    String,
    String,
    String,
    String,
    Option<String>,
    Option<String>,
    Option<String>,
    Option<i64>,
    i64,
    Option<String>,
);

const ENTRY_SELECT: &str = "SELECT l.id, l.at, l.action, l.target, l.token_label, l.peer,
        l.submitted_by, l.received_at, l.restored_by,
        (SELECT COUNT(*) FROM moderation_frames f WHERE f.entry = l.id), l.run_body
    FROM moderation_log l";

fn entry_of(r: EntryRow) -> Result<Entry, Error> {
    let run = r
        .10
        .map(|body| serde_json::from_str::<Run>(&body))
        .transpose()
        .map_err(|e| anyhow::anyhow!("moderation entry {}: stored body unreadable: {e}", r.0))?;
    Ok(Entry {
        id: r.0,
        at: r.1,
        action: r.2,
        target: r.3,
        token_label: r.4,
        peer: r.5,
        submitted_by: r.6,
        received_at: r.7,
        restored_by: r.8,
        frames: r.9,
        run,
    })
}

/// The newest `limit` entries, older than entry `before` when given, newest first.
pub async fn entries(db: &Store, limit: i64, before: Option<i64>) -> Result<Vec<Entry>, Error> {
    let sql = format!(
        "{ENTRY_SELECT} WHERE CAST($1 AS BIGINT) IS NULL OR l.id < CAST($1 AS BIGINT)
         ORDER BY l.id DESC LIMIT $2"
    );
    let rows: Vec<EntryRow> = with_pool!(db, pool => {
        sqlx::query_as(&sql).bind(before).bind(limit).fetch_all(pool).await
    })?;
    rows.into_iter().map(entry_of).collect()
}

/// Entry `id`, if there is one.
pub async fn entry(db: &Store, id: i64) -> Result<Option<Entry>, Error> {
    let sql = format!("{ENTRY_SELECT} WHERE l.id = $1");
    let row: Option<EntryRow> = with_pool!(db, pool => {
        sqlx::query_as(&sql).bind(id).fetch_optional(pool).await
    })?;
    row.map(entry_of).transpose()
}

/// What [`restore`] did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Restored {
    /// The entry undone.
    pub entry: i64,
    /// The new `restore` entry.
    pub restore_entry: i64,
    /// The run stored again (`delete_run`).
    pub run: Option<String>,
    /// Frames put back into the image store.
    pub frames: u64,
}

/// Undoes delete entry `id`: a deleted run is stored again (its canonical body, id and
/// submitter as they were; it arrives anew, so its `received_at` is now) and the frames the
/// delete removed are put back; a removed frame is put back and may be uploaded again. 404 for
/// no such entry, 409 when it was already restored (or another run now holds the id), 422 for
/// an entry that is not a delete.
pub async fn restore(db: &Store, id: i64, actor: &Actor) -> Result<Restored, Error> {
    let e = entry(db, id)
        .await?
        .ok_or_else(|| Error::NotFound(format!("no moderation entry {id}")))?;
    if let Some(by) = e.restored_by {
        return Err(Error::Conflict(format!(
            "entry {id} was already restored (entry {by})"
        )));
    }
    let run = match (e.action.as_str(), &e.run) {
        ("delete_run", Some(run)) => {
            let inserted = insert_run_by(db, run, e.submitted_by.as_deref()).await?;
            if inserted == Inserted::Unchanged {
                tracing::info!(run = %run.id, "restored run was already stored again");
            }
            Some(run.id.to_string())
        }
        ("delete_image", _) => None,
        _ => {
            return Err(Error::invalid(
                "id",
                format!(
                    "entry {id} is a {:?}, not a delete: nothing to restore",
                    e.action
                ),
            ))
        }
    };
    let (restore_entry, frames) = in_write_tx!(db, tx => async {
        let frames = on_tx!(tx, c => sqlx::query(
            "INSERT INTO images (sha256, width, height, png, bytes, created)
             SELECT sha256, width, height, png, length(png), $2 FROM moderation_frames
             WHERE entry = $1
             ON CONFLICT (sha256) DO NOTHING",
        )
        .bind(id)
        .bind(now())
        .execute(&mut *c)
        .await.map(|r| r.rows_affected()))?;
        let restore_entry: i64 = on_tx!(tx, c => sqlx::query_scalar(
            "INSERT INTO moderation_log (at, action, target, token_label, peer)
             VALUES ($1, 'restore', $2, $3, $4) RETURNING id",
        )
        .bind(now())
        .bind(id.to_string())
        .bind(&actor.label)
        .bind(actor.peer.as_deref())
        .fetch_one(&mut *c)
        .await)?;
        let marked = on_tx!(tx, c => sqlx::query(
            "UPDATE moderation_log SET restored_by = $1 WHERE id = $2 AND restored_by IS NULL",
        )
        .bind(restore_entry)
        .bind(id)
        .execute(&mut *c)
        .await.map(|r| r.rows_affected()))?;
        if marked != 1 {
            // Another restore of the same entry committed first: this one writes nothing.
            return Err(Error::Conflict(format!("entry {id} was already restored")));
        }
        Ok::<_, Error>((restore_entry, frames))
    }
    .await);
    Ok(Restored {
        entry: id,
        restore_entry,
        run,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bodys_frames_are_listed_once_each() {
        let a = "a".repeat(64);
        let b = "b".repeat(64);
        let body = format!(
            r#"{{"scenes":[{{"image":{{"sha256":"{b}"}}}},{{"image":null}},{{"image":{{"sha256":"{a}"}}}},{{"image":{{"sha256":"{b}"}}}}]}}"#
        );
        assert_eq!(frames_of(&body), vec![a, b]);
        assert!(frames_of("not json").is_empty());
    }
}
