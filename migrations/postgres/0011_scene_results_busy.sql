-- Whether each scene result was measured on a busy machine (the scene's `load.busy` in the run
-- body), as a column: the error-bar audit leaves busy results out, and the background refresh
-- of derived figures (server/src/db/derived.rs) used to find them by parsing run bodies on each
-- refresh. Ingest now writes the flag; existing rows get it from their bodies here.
ALTER TABLE scene_results ADD COLUMN busy BOOLEAN NOT NULL DEFAULT false;

UPDATE scene_results sr SET busy = true
FROM runs r, jsonb_array_elements(r.body::jsonb -> 'scenes') s
WHERE r.seq = sr.run_seq
  AND strpos(r.body, '"busy":true') > 0
  AND (s ->> 'scene')::bigint = sr.scene
  AND (s -> 'load' ->> 'busy') = 'true';
