-- `run_frames` (0003_images.sql) parsed the run body as JSON once per use of `body::jsonb`:
-- twice per scene plus once, about 11 parses of a 10 kB body for every run stored, deleted or
-- moved, which made the insert of runs the costliest statement of a group commit. The body is
-- parsed once here; `OFFSET 0` keeps the planner from pulling the subquery up and copying the
-- cast back into every reference. The rows are the same.
CREATE OR REPLACE FUNCTION run_frames(body TEXT)
RETURNS TABLE (scene BIGINT, width BIGINT, height BIGINT, sha256 TEXT)
LANGUAGE SQL IMMUTABLE AS $$
    SELECT (s->>'scene')::BIGINT,
           (b.j->'settings'->>'width')::BIGINT,
           (b.j->'settings'->>'height')::BIGINT,
           s->'image'->>'sha256'
    FROM (SELECT body::jsonb AS j OFFSET 0) AS b
    CROSS JOIN LATERAL jsonb_array_elements(b.j->'scenes') AS s
    WHERE s->'image'->>'sha256' IS NOT NULL
    ORDER BY 1
$$;
