-- A GPU's generation: a counter raised, in the same transaction, by every change to the set of
-- its runs (a run stored, deleted, or moved to another GPU row by a regroup). The cached
-- per-driver figures (`driver_summary`, `driver_changes`) record the generation they were
-- computed from in `derived_state.generation`; they are fresh exactly when it equals the GPU's.
-- Run counts could not tell: a delete lowers the count and the next insert raises it back, and
-- figures that still held the deleted run counted as fresh.
--
-- Triggers on `runs` raise it, so no write path (the group commit, the per-run path, delete,
-- regroup, or one added later) can forget to.
ALTER TABLE gpus ADD COLUMN generation INTEGER NOT NULL DEFAULT 0;

-- NULL for rows computed before generations existed: stale, recomputed on first refresh.
ALTER TABLE derived_state ADD COLUMN generation INTEGER;

CREATE TRIGGER gpus_generation_on_run_insert AFTER INSERT ON runs
BEGIN
    UPDATE gpus SET generation = generation + 1 WHERE id = NEW.gpu_id;
END;

CREATE TRIGGER gpus_generation_on_run_delete AFTER DELETE ON runs
BEGIN
    UPDATE gpus SET generation = generation + 1 WHERE id = OLD.gpu_id;
END;

CREATE TRIGGER gpus_generation_on_run_move AFTER UPDATE OF gpu_id ON runs
BEGIN
    UPDATE gpus SET generation = generation + 1 WHERE id IN (OLD.gpu_id, NEW.gpu_id);
END;

-- A GPU row that goes (its last run deleted or moved) takes its cached figures with it: a new
-- GPU given the same id later must start without figures, never with the old GPU's.
CREATE TRIGGER derived_rows_on_gpu_delete AFTER DELETE ON gpus
BEGIN
    DELETE FROM driver_summary WHERE gpu_id = OLD.id;
    DELETE FROM driver_changes WHERE gpu_id = OLD.id;
    DELETE FROM derived_state WHERE gpu_id = OLD.id;
END;
