-- A GPU's generation: a counter raised, in the same transaction, by every change to the set of
-- its runs (a run stored, deleted, or moved to another GPU row by a regroup). The cached
-- per-driver figures (`driver_summary`, `driver_changes`) record the generation they were
-- computed from in `derived_state.generation`; they are fresh exactly when it equals the GPU's.
-- Run counts could not tell: a delete lowers the count and the next insert raises it back, and
-- figures that still held the deleted run counted as fresh.
--
-- A trigger on `runs` raises it, so no write path can forget to. Every path that changes a
-- GPU's runs has already locked its `gpus` row (the upsert of ingest, the count update of
-- delete and regroup), so the trigger takes no lock that was not held.
ALTER TABLE gpus ADD COLUMN generation BIGINT NOT NULL DEFAULT 0;

-- NULL for rows computed before generations existed: stale, recomputed on first refresh.
ALTER TABLE derived_state ADD COLUMN generation BIGINT;

CREATE FUNCTION gpus_generation_bump() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP = 'INSERT' OR TG_OP = 'UPDATE' THEN
        UPDATE gpus SET generation = generation + 1 WHERE id = NEW.gpu_id;
    END IF;
    IF TG_OP = 'DELETE' OR (TG_OP = 'UPDATE' AND OLD.gpu_id IS DISTINCT FROM NEW.gpu_id) THEN
        UPDATE gpus SET generation = generation + 1 WHERE id = OLD.gpu_id;
    END IF;
    RETURN NULL;
END $$;

CREATE TRIGGER gpus_generation_on_runs AFTER INSERT OR DELETE OR UPDATE OF gpu_id ON runs
    FOR EACH ROW EXECUTE FUNCTION gpus_generation_bump();

-- A GPU row that goes takes its cached figures with it: a new GPU given the same id later must
-- start without figures, never with the old GPU's.
CREATE FUNCTION derived_rows_drop() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    DELETE FROM driver_summary WHERE gpu_id = OLD.id;
    DELETE FROM driver_changes WHERE gpu_id = OLD.id;
    DELETE FROM derived_state WHERE gpu_id = OLD.id;
    RETURN NULL;
END $$;

CREATE TRIGGER derived_rows_on_gpu_delete AFTER DELETE ON gpus
    FOR EACH ROW EXECUTE FUNCTION derived_rows_drop();
