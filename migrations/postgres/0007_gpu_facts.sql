-- What each GPU is, beside how fast it is: the `machine.gpu` facts of its newest run (by seq)
-- that had any, with the driver version and arrival time of that run. Kept by a trigger on
-- `runs` in the same transaction as every insert, delete or move of a run; the same rules as
-- SQLite's migration 0008:
-- - newest wins whole; a run without facts changes nothing;
-- - when the run that supplied a GPU's facts is deleted or moved away, the GPU takes those of
--   its newest remaining run that has any (a walk down `runs_gpu_seq`), or none;
-- - no backfill: bodies stored before this migration were re-serialised by a server that did
--   not know `machine.gpu`;
-- - a GPU row that goes takes its facts with it.
-- Every path that changes a GPU's runs has already locked its `gpus` row (see 0006), so two
-- writers never race on one GPU's facts row.
CREATE TABLE gpu_facts (
    gpu_id              BIGINT  PRIMARY KEY,
    run_seq             BIGINT  NOT NULL,      -- the run that reported them
    driver_version      TEXT,                  -- that run's driver, NULL when not parsed
    reported_at         TEXT    NOT NULL,      -- that run's received_at
    pci_vendor_id       BIGINT,
    pci_device_id       BIGINT,
    pci_revision        BIGINT,
    vram_mb             BIGINT,
    max_core_clock_mhz  BIGINT,
    max_gl_version      TEXT,
    max_glsl_version    TEXT
);

-- The `machine.gpu` object of a run body, NULL when it has none (or an empty one). `strpos`
-- first: a body without the key is not parsed (canonical JSON has no spaces, and `"gpu":{`
-- can only be a key: quotes inside strings are escaped).
CREATE FUNCTION run_gpu_facts(body TEXT) RETURNS jsonb LANGUAGE SQL IMMUTABLE AS $$
    SELECT CASE WHEN f IS NOT NULL AND jsonb_typeof(f) = 'object' AND f <> '{}'::jsonb
                THEN f END
    FROM (SELECT CASE WHEN strpos(body, '"gpu":{') > 0
                      THEN body::jsonb -> 'machine' -> 'gpu' END AS f) AS x
$$;

-- Offers run `r_seq`'s facts to GPU `gpu`: taken when the GPU has none or older ones.
CREATE FUNCTION gpu_facts_offer(gpu BIGINT, r_seq BIGINT, driver TEXT, at TEXT, body TEXT)
RETURNS BOOLEAN LANGUAGE plpgsql AS $$
DECLARE
    f jsonb := run_gpu_facts(body);
BEGIN
    IF f IS NULL THEN
        RETURN FALSE;
    END IF;
    INSERT INTO gpu_facts (gpu_id, run_seq, driver_version, reported_at, pci_vendor_id,
                           pci_device_id, pci_revision, vram_mb, max_core_clock_mhz,
                           max_gl_version, max_glsl_version)
    VALUES (gpu, r_seq, driver, at, (f ->> 'pci_vendor_id')::BIGINT,
            (f ->> 'pci_device_id')::BIGINT, (f ->> 'pci_revision')::BIGINT,
            (f ->> 'vram_mb')::BIGINT, (f ->> 'max_core_clock_mhz')::BIGINT,
            f ->> 'max_gl_version', f ->> 'max_glsl_version')
    ON CONFLICT (gpu_id) DO UPDATE SET
        run_seq = excluded.run_seq, driver_version = excluded.driver_version,
        reported_at = excluded.reported_at, pci_vendor_id = excluded.pci_vendor_id,
        pci_device_id = excluded.pci_device_id, pci_revision = excluded.pci_revision,
        vram_mb = excluded.vram_mb, max_core_clock_mhz = excluded.max_core_clock_mhz,
        max_gl_version = excluded.max_gl_version, max_glsl_version = excluded.max_glsl_version
    WHERE gpu_facts.run_seq < excluded.run_seq;
    RETURN TRUE;
END $$;

-- GPU `gpu`'s facts from its newest run that has any.
CREATE FUNCTION gpu_facts_recompute(gpu BIGINT) RETURNS VOID LANGUAGE plpgsql AS $$
DECLARE
    r RECORD;
BEGIN
    DELETE FROM gpu_facts WHERE gpu_id = gpu;
    FOR r IN SELECT seq, driver_version, received_at, body FROM runs
             WHERE gpu_id = gpu AND strpos(body, '"gpu":{') > 0
             ORDER BY seq DESC
    LOOP
        EXIT WHEN gpu_facts_offer(gpu, r.seq, r.driver_version, r.received_at, r.body);
    END LOOP;
END $$;

CREATE FUNCTION gpu_facts_on_runs() RETURNS TRIGGER LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP = 'UPDATE'
       AND OLD.gpu_id IS NOT DISTINCT FROM NEW.gpu_id
       AND OLD.driver_version IS NOT DISTINCT FROM NEW.driver_version THEN
        RETURN NULL;
    END IF;
    IF TG_OP IN ('DELETE', 'UPDATE')
       AND EXISTS (SELECT 1 FROM gpu_facts WHERE gpu_id = OLD.gpu_id AND run_seq = OLD.seq) THEN
        PERFORM gpu_facts_recompute(OLD.gpu_id);
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') THEN
        PERFORM gpu_facts_offer(NEW.gpu_id, NEW.seq, NEW.driver_version, NEW.received_at,
                                NEW.body);
    END IF;
    RETURN NULL;
END $$;

CREATE TRIGGER gpu_facts_on_runs AFTER INSERT OR DELETE OR UPDATE OF gpu_id, driver_version
    ON runs FOR EACH ROW EXECUTE FUNCTION gpu_facts_on_runs();

CREATE FUNCTION gpu_facts_drop() RETURNS TRIGGER LANGUAGE plpgsql AS $$
BEGIN
    DELETE FROM gpu_facts WHERE gpu_id = OLD.id;
    RETURN NULL;
END $$;

CREATE TRIGGER gpu_facts_on_gpu_delete AFTER DELETE ON gpus
    FOR EACH ROW EXECUTE FUNCTION gpu_facts_drop();
