-- Whether each scene result was measured on a busy machine (the scene's `load.busy` in the run
-- body), as a column: the error-bar audit leaves busy results out, and the background refresh
-- of derived figures (server/src/db/derived.rs) used to find them by scanning every run's JSON
-- body on each refresh. Ingest now writes the flag; existing rows get it from their bodies here.
ALTER TABLE scene_results ADD COLUMN busy INTEGER NOT NULL DEFAULT 0;

UPDATE scene_results SET busy = 1
WHERE run_seq IN (SELECT seq FROM runs WHERE instr(body, '"busy":true') > 0)
  AND EXISTS (
    SELECT 1 FROM runs r, json_each(r.body, '$.scenes') s
    WHERE r.seq = scene_results.run_seq
      AND json_extract(s.value, '$.scene') = scene_results.scene
      AND json_extract(s.value, '$.load.busy') = 1);
