-- What each GPU is, beside how fast it is (issue "What each GPU is"): the `machine.gpu` facts
-- of its newest run (by seq) that had any, with the driver version and arrival time of that
-- run. Kept by triggers on `runs`, like `image_usage`, in the same transaction as every insert,
-- delete or move of a run, so no write path (group commit, per-run path, delete, regroup) has
-- to know about it and pages read one row per GPU.
--
-- Decisions:
-- - Newest wins whole: a newer run's facts replace the older ones even where it knows fewer
--   fields (a new agent, a new driver: what it says now is what the GPU is now). A run without
--   facts (an older agent) changes nothing.
-- - Delete (and a run moved to another GPU row by a regroup) recomputes: when the run that
--   supplied a GPU's facts goes, the GPU takes the facts of its newest remaining run that has
--   any (a walk down `runs_gpu_seq` that stops at the first such run), or none. So a deleted
--   run never leaves its facts behind, and the facts never depend on the order of deletes.
-- - No backfill: every body stored before this migration is the canonical re-serialisation by
--   a server that did not know `machine.gpu`, so none of them holds it.
-- - No foreign key to gpus (as image_usage): a GPU row that goes takes its facts with it by the
--   trigger below, so an id SQLite hands out again never inherits them.
CREATE TABLE gpu_facts (
    gpu_id              INTEGER PRIMARY KEY,
    run_seq             INTEGER NOT NULL,      -- the run that reported them
    driver_version      TEXT,                  -- that run's driver, NULL when not parsed
    reported_at         TEXT    NOT NULL,      -- that run's received_at
    pci_vendor_id       INTEGER,
    pci_device_id       INTEGER,
    pci_revision        INTEGER,
    vram_mb             INTEGER,
    max_core_clock_mhz  INTEGER,
    max_gl_version      TEXT,
    max_glsl_version    TEXT
);

-- The facts of every run that has any, one row per run (`facts` is the `machine.gpu` object).
-- `instr` first: a body without the key is skipped without being parsed (canonical JSON has
-- no spaces, and `"gpu":{` can only be a key: quotes inside strings are escaped).
CREATE VIEW run_gpu_facts AS
SELECT seq AS run_seq, gpu_id, driver_version, received_at AS reported_at,
       json_extract(facts, '$.pci_vendor_id') AS pci_vendor_id,
       json_extract(facts, '$.pci_device_id') AS pci_device_id,
       json_extract(facts, '$.pci_revision') AS pci_revision,
       json_extract(facts, '$.vram_mb') AS vram_mb,
       json_extract(facts, '$.max_core_clock_mhz') AS max_core_clock_mhz,
       json_extract(facts, '$.max_gl_version') AS max_gl_version,
       json_extract(facts, '$.max_glsl_version') AS max_glsl_version
FROM (SELECT seq, gpu_id, driver_version, received_at,
             CASE WHEN instr(body, '"gpu":{') > 0
                  THEN json_extract(body, '$.machine.gpu') END AS facts
      FROM runs)
WHERE json_type(facts) = 'object' AND facts <> '{}';

CREATE TRIGGER gpu_facts_on_insert AFTER INSERT ON runs
WHEN instr(NEW.body, '"gpu":{') > 0
BEGIN
    INSERT INTO gpu_facts (gpu_id, run_seq, driver_version, reported_at, pci_vendor_id,
                           pci_device_id, pci_revision, vram_mb, max_core_clock_mhz,
                           max_gl_version, max_glsl_version)
    SELECT gpu_id, run_seq, driver_version, reported_at, pci_vendor_id, pci_device_id,
           pci_revision, vram_mb, max_core_clock_mhz, max_gl_version, max_glsl_version
    FROM run_gpu_facts WHERE run_seq = NEW.seq
    ON CONFLICT (gpu_id) DO UPDATE SET
        run_seq = excluded.run_seq, driver_version = excluded.driver_version,
        reported_at = excluded.reported_at, pci_vendor_id = excluded.pci_vendor_id,
        pci_device_id = excluded.pci_device_id, pci_revision = excluded.pci_revision,
        vram_mb = excluded.vram_mb, max_core_clock_mhz = excluded.max_core_clock_mhz,
        max_gl_version = excluded.max_gl_version, max_glsl_version = excluded.max_glsl_version
    WHERE excluded.run_seq > gpu_facts.run_seq;
END;

-- The run that supplied a GPU's facts went: the newest remaining run with facts supplies them.
CREATE TRIGGER gpu_facts_on_delete AFTER DELETE ON runs
WHEN EXISTS (SELECT 1 FROM gpu_facts WHERE gpu_id = OLD.gpu_id AND run_seq = OLD.seq)
BEGIN
    DELETE FROM gpu_facts WHERE gpu_id = OLD.gpu_id;
    INSERT INTO gpu_facts (gpu_id, run_seq, driver_version, reported_at, pci_vendor_id,
                           pci_device_id, pci_revision, vram_mb, max_core_clock_mhz,
                           max_gl_version, max_glsl_version)
    SELECT gpu_id, run_seq, driver_version, reported_at, pci_vendor_id, pci_device_id,
           pci_revision, vram_mb, max_core_clock_mhz, max_gl_version, max_glsl_version
    FROM run_gpu_facts WHERE gpu_id = OLD.gpu_id
    ORDER BY run_seq DESC LIMIT 1;
END;

-- A run moved to another GPU row (a regrouping) or given another driver version: recomputed
-- for the GPU it left when it supplied its facts, and offered to the one it is in now, as a
-- delete and an insert would.
CREATE TRIGGER gpu_facts_on_move AFTER UPDATE OF gpu_id, driver_version ON runs
WHEN OLD.gpu_id IS NOT NEW.gpu_id OR OLD.driver_version IS NOT NEW.driver_version
BEGIN
    DELETE FROM gpu_facts WHERE gpu_id = OLD.gpu_id AND run_seq = OLD.seq;
    INSERT INTO gpu_facts (gpu_id, run_seq, driver_version, reported_at, pci_vendor_id,
                           pci_device_id, pci_revision, vram_mb, max_core_clock_mhz,
                           max_gl_version, max_glsl_version)
    SELECT gpu_id, run_seq, driver_version, reported_at, pci_vendor_id, pci_device_id,
           pci_revision, vram_mb, max_core_clock_mhz, max_gl_version, max_glsl_version
    FROM run_gpu_facts
    WHERE gpu_id = OLD.gpu_id AND NOT EXISTS (SELECT 1 FROM gpu_facts WHERE gpu_id = OLD.gpu_id)
    ORDER BY run_seq DESC LIMIT 1;
    INSERT INTO gpu_facts (gpu_id, run_seq, driver_version, reported_at, pci_vendor_id,
                           pci_device_id, pci_revision, vram_mb, max_core_clock_mhz,
                           max_gl_version, max_glsl_version)
    SELECT gpu_id, run_seq, driver_version, reported_at, pci_vendor_id, pci_device_id,
           pci_revision, vram_mb, max_core_clock_mhz, max_gl_version, max_glsl_version
    FROM run_gpu_facts WHERE run_seq = NEW.seq
    ON CONFLICT (gpu_id) DO UPDATE SET
        run_seq = excluded.run_seq, driver_version = excluded.driver_version,
        reported_at = excluded.reported_at, pci_vendor_id = excluded.pci_vendor_id,
        pci_device_id = excluded.pci_device_id, pci_revision = excluded.pci_revision,
        vram_mb = excluded.vram_mb, max_core_clock_mhz = excluded.max_core_clock_mhz,
        max_gl_version = excluded.max_gl_version, max_glsl_version = excluded.max_glsl_version
    WHERE excluded.run_seq > gpu_facts.run_seq;
END;

-- A GPU row that goes (its last run deleted or moved) takes its facts with it.
CREATE TRIGGER gpu_facts_on_gpu_delete AFTER DELETE ON gpus
BEGIN
    DELETE FROM gpu_facts WHERE gpu_id = OLD.id;
END;
