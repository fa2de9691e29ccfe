-- The runs that carry a quality report, per GPU; see migrations/sqlite/0005_quality_runs_index.sql.
CREATE INDEX runs_quality ON runs (gpu_id, seq) WHERE strpos(body, '"quality":') > 0;
