-- The runs that carry a quality report (`glperf-agent --quality`), per GPU, newest last: the
-- scene and GPU pages show each GPU's newest one. Few runs have one, so without this index the
-- search read every run body of a GPU (100 bodies of 24 KB for each of a scene page's GPUs)
-- to find none. The condition is the first test of `db::pages::latest_quality_run`, so the
-- planner uses the index for it.
CREATE INDEX runs_quality ON runs (gpu_id, seq) WHERE instr(body, '"quality":') > 0;
