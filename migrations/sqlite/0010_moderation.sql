-- Moderation leaves a trail (issue 20). Each run records the label of the token that submitted
-- it (NULL: submitted without a token, or before this migration). Every moderation action is
-- a row of `moderation_log`; a deleted run's canonical body is kept there, and the frames that
-- left the image store with it in `moderation_frames`, so that the delete can be undone
-- (`POST /api/v1/moderation/{id}/restore`). Neither table is read by any page or public API
-- answer: a deleted run leaves every results table and summary.
ALTER TABLE runs ADD COLUMN submitted_by TEXT;

CREATE TABLE moderation_log (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    at            TEXT    NOT NULL,            -- RFC 3339
    action        TEXT    NOT NULL,            -- delete_run | delete_image | restore
    target        TEXT    NOT NULL,            -- run id, image sha256, or the entry restored
    token_label   TEXT    NOT NULL,            -- label of the admin token that did it
    peer          TEXT,                        -- client address, when known
    run_body      TEXT,                        -- delete_run: the run's canonical JSON
    submitted_by  TEXT,                        -- delete_run: the run's submitter label
    received_at   TEXT,                        -- delete_run: when it had been stored
    restored_by   INTEGER REFERENCES moderation_log(id)   -- the restore entry that undid it
);
CREATE INDEX moderation_log_target ON moderation_log (target, id);

-- The PNGs a delete took out of `images`: the frames of a deleted run that no other run names,
-- or the one frame of an image delete.
CREATE TABLE moderation_frames (
    entry    INTEGER NOT NULL REFERENCES moderation_log(id),
    sha256   TEXT    NOT NULL,
    width    INTEGER NOT NULL,
    height   INTEGER NOT NULL,
    png      BLOB    NOT NULL,
    PRIMARY KEY (entry, sha256)
);

-- An upload is taken only for a frame some stored run names: one index seek per PUT, and per
-- deleted run's frame to know whether another run still names it.
CREATE INDEX image_usage_sha256 ON image_usage (sha256);
