-- glperf schema for PostgreSQL: the same tables, columns, keys and indexes as
-- migrations/sqlite/0001_init.sql, in PostgreSQL's types. Integers are BIGINT (the server reads
-- them as i64), flags BOOLEAN, timestamps RFC 3339 TEXT as on SQLite so both engines answer
-- byte for byte the same. Text that is sorted or paginated on is COLLATE "C": byte order, as
-- SQLite sorts, whatever locale the cluster was created with.

CREATE TABLE gpus (
    id          BIGSERIAL PRIMARY KEY,
    slug        TEXT COLLATE "C" NOT NULL UNIQUE,
    name        TEXT COLLATE "C" NOT NULL,
    vendor      TEXT COLLATE "C" NOT NULL,
    software    BOOLEAN NOT NULL,          -- true for software renderers (llvmpipe, softpipe, swrast)
    first_seen  TEXT    NOT NULL,          -- RFC 3339
    runs        BIGINT  NOT NULL DEFAULT 0
);

CREATE TABLE runs (
    seq             BIGSERIAL PRIMARY KEY,              -- pagination cursor, ingest order
    id              TEXT COLLATE "C" NOT NULL UNIQUE,            -- uuid made by the agent
    gpu_id          BIGINT  NOT NULL REFERENCES gpus(id),
    suite_version   TEXT COLLATE "C" NOT NULL,
    agent_version   TEXT    NOT NULL,
    started_at      TEXT    NOT NULL,
    received_at     TEXT    NOT NULL,
    gl_vendor       TEXT    NOT NULL,
    gl_renderer     TEXT    NOT NULL,
    gl_version      TEXT    NOT NULL,
    driver_version  TEXT,
    check_passed    BOOLEAN,                            -- null when no check ran
    body_sha256     TEXT    NOT NULL,                   -- of the canonical JSON, for idempotency
    body            TEXT    NOT NULL                    -- canonical JSON of the run
);
CREATE INDEX runs_gpu_seq ON runs (gpu_id, seq);
CREATE INDEX runs_suite ON runs (suite_version, seq);

CREATE TABLE scene_results (
    run_seq        BIGINT  NOT NULL REFERENCES runs(seq) ON DELETE CASCADE,
    gpu_id         BIGINT  NOT NULL REFERENCES gpus(id),
    suite_version  TEXT COLLATE "C" NOT NULL,
    scene          BIGINT  NOT NULL,
    status         TEXT    NOT NULL,                    -- ok | compile_failed | failed
    error          TEXT,
    frames         BIGINT  NOT NULL,
    fps            DOUBLE PRECISION NOT NULL,
    mean_ms        DOUBLE PRECISION,
    median_ms      DOUBLE PRECISION,
    p1_ms          DOUBLE PRECISION,
    p99_ms         DOUBLE PRECISION,
    ci95_ms        DOUBLE PRECISION NOT NULL,
    rel_ci95       DOUBLE PRECISION NOT NULL,
    timing_source  TEXT    NOT NULL,
    PRIMARY KEY (run_seq, scene)
);
-- Order statistics of a group, as on SQLite (see db/ingest.rs).
CREATE INDEX scene_results_group ON scene_results (gpu_id, suite_version, scene, status, fps, run_seq);
CREATE INDEX scene_results_frame_ms ON scene_results (gpu_id, suite_version, scene, status, median_ms, run_seq);
CREATE INDEX scene_results_scene ON scene_results (suite_version, scene);

CREATE TABLE gpu_scene_summary (
    gpu_id          BIGINT  NOT NULL REFERENCES gpus(id),
    suite_version   TEXT COLLATE "C" NOT NULL,
    scene           BIGINT  NOT NULL,
    runs            BIGINT  NOT NULL,
    failed_runs     BIGINT  NOT NULL,
    median_fps      DOUBLE PRECISION,
    q1_fps          DOUBLE PRECISION,
    q3_fps          DOUBLE PRECISION,
    best_fps        DOUBLE PRECISION,
    best_run_id     TEXT,
    median_frame_ms DOUBLE PRECISION,
    frame_ms_runs   BIGINT  NOT NULL DEFAULT 0,
    q1_seq          BIGINT,
    median_seq      BIGINT,
    q3_seq          BIGINT,
    frame_ms_seq    BIGINT,
    PRIMARY KEY (gpu_id, suite_version, scene)
);
CREATE INDEX gpu_scene_summary_scene ON gpu_scene_summary (suite_version, scene, median_fps);

CREATE TABLE suites (
    suite_version  TEXT COLLATE "C" PRIMARY KEY,
    first_seen     TEXT    NOT NULL,
    last_seen      TEXT    NOT NULL,
    runs           BIGINT  NOT NULL,
    first_run_seq  BIGINT  NOT NULL
);
CREATE INDEX suites_newest ON suites (first_run_seq);
