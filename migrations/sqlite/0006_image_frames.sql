-- Each scene's distinct frames per size with their run and GPU × driver counts, kept by
-- triggers on `image_usage` (itself kept by triggers on `runs`), so a scene page reads its
-- frames instead of grouping them. At 1,000 GPUs × 10 drivers a scene has about 16,000 usage
-- rows; SQLite's GROUP BY over their 64-character keys and the ranking over the groups took
-- about 35 ms of each scene page, reading 2,000 rows from here takes a few. (PostgreSQL keeps
-- the GROUP BY: its hash aggregate is fast, and counters shared by every GPU that draws the
-- same frame would make concurrent writers from several servers wait on each other.)
CREATE TABLE image_frames (
    suite_version   TEXT    NOT NULL,
    scene           INTEGER NOT NULL,
    width           INTEGER NOT NULL,
    height          INTEGER NOT NULL,
    sha256          TEXT    NOT NULL,
    runs            INTEGER NOT NULL,          -- SUM(image_usage.runs)
    pairs           INTEGER NOT NULL,          -- COUNT(*) of image_usage rows: GPU × driver pairs
    PRIMARY KEY (suite_version, scene, width, height, sha256)
);
-- Each size's most common frame (the reference of its comparisons) is the first entry of its
-- size here: an index seek, not a sort of the scene's frames.
CREATE INDEX image_frames_most_runs ON image_frames (suite_version, scene, width, height,
                                                     runs DESC, sha256);

CREATE TRIGGER image_frames_on_usage_insert AFTER INSERT ON image_usage
BEGIN
    INSERT INTO image_frames (suite_version, scene, width, height, sha256, runs, pairs)
    VALUES (NEW.suite_version, NEW.scene, NEW.width, NEW.height, NEW.sha256, NEW.runs, 1)
    ON CONFLICT (suite_version, scene, width, height, sha256)
    DO UPDATE SET runs = image_frames.runs + excluded.runs, pairs = image_frames.pairs + 1;
END;

-- Every change to a usage row moves its counts from the old key to the new one (the triggers
-- on `runs` change only `runs`, but a key change must not leave the counts behind either).
CREATE TRIGGER image_frames_on_usage_update AFTER UPDATE ON image_usage
BEGIN
    UPDATE image_frames SET runs = runs - OLD.runs, pairs = pairs - 1
    WHERE suite_version = OLD.suite_version AND scene = OLD.scene AND width = OLD.width
      AND height = OLD.height AND sha256 = OLD.sha256;
    INSERT INTO image_frames (suite_version, scene, width, height, sha256, runs, pairs)
    VALUES (NEW.suite_version, NEW.scene, NEW.width, NEW.height, NEW.sha256, NEW.runs, 1)
    ON CONFLICT (suite_version, scene, width, height, sha256)
    DO UPDATE SET runs = image_frames.runs + excluded.runs, pairs = image_frames.pairs + 1;
    DELETE FROM image_frames
    WHERE suite_version = OLD.suite_version AND scene = OLD.scene AND width = OLD.width
      AND height = OLD.height AND sha256 = OLD.sha256 AND pairs <= 0;
END;

CREATE TRIGGER image_frames_on_usage_delete AFTER DELETE ON image_usage
BEGIN
    UPDATE image_frames SET runs = runs - OLD.runs, pairs = pairs - 1
    WHERE suite_version = OLD.suite_version AND scene = OLD.scene AND width = OLD.width
      AND height = OLD.height AND sha256 = OLD.sha256;
    DELETE FROM image_frames
    WHERE suite_version = OLD.suite_version AND scene = OLD.scene AND width = OLD.width
      AND height = OLD.height AND sha256 = OLD.sha256 AND pairs <= 0;
END;

-- Frames stored before this migration.
INSERT INTO image_frames (suite_version, scene, width, height, sha256, runs, pairs)
SELECT suite_version, scene, width, height, sha256, SUM(runs), COUNT(*)
FROM image_usage
GROUP BY suite_version, scene, width, height, sha256;
