-- A scene's distinct frames per size, counted for its page (issue 12): ordered so that the
-- GROUP BY over a scene's GPU × driver rows streams through the index instead of sorting tens
-- of thousands of rows, and covering, so the table itself is never read. Comparisons are looked
-- up by their reference.
CREATE INDEX image_usage_frame ON image_usage (suite_version, scene, width, height, sha256, runs);
CREATE INDEX image_comparisons_reference ON image_comparisons (reference);
