-- Per-driver results, changes between driver versions and the error-bar audits, and the
-- regrouping of software renderers by CPU.
--
-- driver_summary and driver_changes are caches of a per-GPU computation over the stored runs
-- (server/src/db/derived.rs): refreshed for one GPU whenever its run count differs from the one
-- in derived_state, so ingest (db/ingest.rs) never writes them. Pages of one GPU compute the
-- same figures from its runs on read; pages across GPUs (/changes, /scenes/{n}) read these.

CREATE TABLE driver_summary (
    gpu_id          INTEGER NOT NULL,
    suite_version   TEXT    NOT NULL,
    scene           INTEGER NOT NULL,
    driver_version  TEXT    NOT NULL,          -- '' when GL_VERSION names none
    runs            INTEGER NOT NULL,          -- runs with this scene measured ok
    median_fps      REAL,
    q1_fps          REAL,
    q3_fps          REAL,
    first_seq       INTEGER NOT NULL,          -- first run of this driver (arrival order)
    audit_runs      INTEGER,                   -- error-bar audit, null below 5 runs
    audit_holding   INTEGER,
    PRIMARY KEY (gpu_id, suite_version, scene, driver_version)
);
CREATE INDEX driver_summary_scene ON driver_summary (suite_version, scene);

CREATE TABLE driver_changes (
    gpu_id          INTEGER NOT NULL,
    suite_version   TEXT    NOT NULL,
    scene           INTEGER NOT NULL,
    from_driver     TEXT    NOT NULL,
    to_driver       TEXT    NOT NULL,
    from_runs       INTEGER NOT NULL,
    to_runs         INTEGER NOT NULL,
    ratio           REAL    NOT NULL,          -- to / from, geometric means of the runs' FPS
    ci_low          REAL    NOT NULL,          -- 95% interval of the ratio (Welch, log FPS)
    ci_high         REAL    NOT NULL,
    to_first_seq    INTEGER NOT NULL,          -- newest first: when the new driver arrived
    to_first_seen   TEXT    NOT NULL,
    PRIMARY KEY (gpu_id, suite_version, scene, to_driver)
);
CREATE INDEX driver_changes_newest ON driver_changes (to_first_seq);

-- The run count of each GPU when its rows above were computed.
CREATE TABLE derived_state (
    gpu_id  INTEGER PRIMARY KEY,
    runs    INTEGER NOT NULL
);

-- Per-driver reads of one GPU.
CREATE INDEX runs_gpu_driver ON runs (gpu_id, driver_version, seq);

-- One-off tasks the server runs in Rust at start-up, then deletes (db/regroup.rs). Software
-- renderers are now keyed by CPU model and thread count as well (shared/src/gpu.rs,
-- identify_machine); the runs already stored are moved to their new GPU rows and the summaries
-- rebuilt. Done in Rust because the slug rule lives there and must not be copied into SQL.
CREATE TABLE maintenance (
    task  TEXT PRIMARY KEY
);
INSERT INTO maintenance (task) VALUES ('regroup_software_by_cpu');
