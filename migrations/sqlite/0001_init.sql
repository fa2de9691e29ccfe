-- glperf schema. Raw submitted JSON is kept whole in runs.body; the other tables are indexes
-- and summaries derived from it on ingest, so pages never have to load every run.

CREATE TABLE gpus (
    id          INTEGER PRIMARY KEY,
    slug        TEXT    NOT NULL UNIQUE,
    name        TEXT    NOT NULL,
    vendor      TEXT    NOT NULL,
    software    INTEGER NOT NULL,          -- 1 for software renderers (llvmpipe, softpipe, swrast)
    first_seen  TEXT    NOT NULL,          -- RFC 3339
    runs        INTEGER NOT NULL DEFAULT 0
);

CREATE TABLE runs (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,   -- pagination cursor, ingest order
    id              TEXT    NOT NULL UNIQUE,             -- uuid made by the agent
    gpu_id          INTEGER NOT NULL REFERENCES gpus(id),
    suite_version   TEXT    NOT NULL,
    agent_version   TEXT    NOT NULL,
    started_at      TEXT    NOT NULL,
    received_at     TEXT    NOT NULL,
    gl_vendor       TEXT    NOT NULL,
    gl_renderer     TEXT    NOT NULL,
    gl_version      TEXT    NOT NULL,
    driver_version  TEXT,
    check_passed    INTEGER,                             -- null when no check ran
    body_sha256     TEXT    NOT NULL,                    -- of the canonical JSON, for idempotency
    body            TEXT    NOT NULL                     -- canonical JSON of the run
);
CREATE INDEX runs_gpu_seq ON runs (gpu_id, seq);
CREATE INDEX runs_suite ON runs (suite_version, seq);

CREATE TABLE scene_results (
    run_seq        INTEGER NOT NULL REFERENCES runs(seq) ON DELETE CASCADE,
    gpu_id         INTEGER NOT NULL REFERENCES gpus(id),
    suite_version  TEXT    NOT NULL,
    scene          INTEGER NOT NULL,
    status         TEXT    NOT NULL,                     -- ok | compile_failed | failed
    error          TEXT,
    frames         INTEGER NOT NULL,
    fps            REAL    NOT NULL,
    mean_ms        REAL,
    median_ms      REAL,
    p1_ms          REAL,
    p99_ms         REAL,
    ci95_ms        REAL    NOT NULL,
    rel_ci95       REAL    NOT NULL,
    timing_source  TEXT    NOT NULL,
    PRIMARY KEY (run_seq, scene)
);
-- Order statistics of a group (median, quartiles, best) are read from these indexes: ordered by
-- (value, run_seq), a total order, so a quantile can be found from its previous position with a
-- few O(log n) neighbour look-ups (see db/ingest.rs), and small groups by LIMIT/OFFSET.
CREATE INDEX scene_results_group ON scene_results (gpu_id, suite_version, scene, status, fps, run_seq);
CREATE INDEX scene_results_frame_ms ON scene_results (gpu_id, suite_version, scene, status, median_ms, run_seq);
CREATE INDEX scene_results_scene ON scene_results (suite_version, scene);

-- One row per (GPU, suite version, scene), recomputed from scene_results of that group in the
-- same transaction as each ingested run. Only status = 'ok' results count.
CREATE TABLE gpu_scene_summary (
    gpu_id          INTEGER NOT NULL REFERENCES gpus(id),
    suite_version   TEXT    NOT NULL,
    scene           INTEGER NOT NULL,
    runs            INTEGER NOT NULL,
    failed_runs     INTEGER NOT NULL,
    median_fps      REAL,
    q1_fps          REAL,
    q3_fps          REAL,
    best_fps        REAL,
    best_run_id     TEXT,
    median_frame_ms REAL,
    -- Bookkeeping of the incremental quantiles: runs with a frame-time median, and the run_seq of
    -- the result at rank floor((n - 1) p) of each quantile (q1, median, q3 of FPS; median of
    -- frame ms). Null until the group has an ok result.
    frame_ms_runs   INTEGER NOT NULL DEFAULT 0,
    q1_seq          INTEGER,
    median_seq      INTEGER,
    q3_seq          INTEGER,
    frame_ms_seq    INTEGER,
    PRIMARY KEY (gpu_id, suite_version, scene)
);
CREATE INDEX gpu_scene_summary_scene ON gpu_scene_summary (suite_version, scene, median_fps);

-- "Newest suite" is the one whose first run arrived last (largest first_run_seq): received_at
-- strings can tie, the sequence cannot.
CREATE TABLE suites (
    suite_version  TEXT PRIMARY KEY,
    first_seen     TEXT    NOT NULL,
    last_seen      TEXT    NOT NULL,
    runs           INTEGER NOT NULL,
    first_run_seq  INTEGER NOT NULL
);
CREATE INDEX suites_newest ON suites (first_run_seq);
