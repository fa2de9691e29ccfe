-- Scene frames as pictures (issue 12). A run's scenes name their frame by image.sha256 (the
-- SHA-256 of its RGBA8 pixels); the PNGs arrive separately (PUT /api/v1/images/{sha256}) and
-- are stored once per distinct picture however many runs drew it. Runs never reference images
-- by foreign key: a frame may arrive before its run, after it, or never.

CREATE TABLE images (
    sha256   TEXT    PRIMARY KEY,          -- of the decoded RGBA8 pixels, rows top to bottom
    width    INTEGER NOT NULL,
    height   INTEGER NOT NULL,
    png      BLOB    NOT NULL,             -- as uploaded (verified: decodes to sha256)
    bytes    INTEGER NOT NULL,             -- length(png), so the store's size is one SUM
    created  TEXT    NOT NULL              -- RFC 3339
);

-- Thumbnails, made on first request and kept: one per image and side, so the cache is bounded
-- by the image store (a fraction of it) and survives restarts.
CREATE TABLE image_thumbs (
    sha256   TEXT    NOT NULL REFERENCES images(sha256) ON DELETE CASCADE,
    side     INTEGER NOT NULL,
    png      BLOB    NOT NULL,
    PRIMARY KEY (sha256, side)
);

-- Which picture each GPU × driver drew, counted over its runs: one row per (suite, scene,
-- size, GPU, driver, image), kept by the triggers below in the same transaction as every insert
-- into or delete from runs, so the scene and GPU pages read a few hundred rows instead of
-- parsing 100,000 run bodies. driver_version '' stands for "not parsed".
CREATE TABLE image_usage (
    suite_version   TEXT    NOT NULL,
    scene           INTEGER NOT NULL,
    width           INTEGER NOT NULL,
    height          INTEGER NOT NULL,
    gpu_id          INTEGER NOT NULL,          -- gpus.id (no foreign key: deleting a GPU row
                                           -- must not depend on this index being exact)
    driver_version  TEXT    NOT NULL,
    sha256          TEXT    NOT NULL,
    runs            INTEGER NOT NULL,
    PRIMARY KEY (suite_version, scene, width, height, gpu_id, driver_version, sha256)
);
CREATE INDEX image_usage_gpu ON image_usage (gpu_id, suite_version, scene);

-- Comparison of an image with a reference image of the same size (both immutable, so a result
-- never goes stale). psnr_db over R, G, B; NULL when the pixels are equal (infinite PSNR).
CREATE TABLE image_comparisons (
    sha256          TEXT    NOT NULL,
    reference       TEXT    NOT NULL,
    psnr_db         REAL,
    max_diff        INTEGER NOT NULL,      -- largest |difference| of one channel, 0..255
    diff_pixels     INTEGER NOT NULL,      -- pixels with any channel differing by more than 8
    pixels          INTEGER NOT NULL,
    PRIMARY KEY (sha256, reference)
);

CREATE TRIGGER image_usage_on_insert AFTER INSERT ON runs
BEGIN
    INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version,
                             sha256, runs)
    SELECT NEW.suite_version,
           json_extract(s.value, '$.scene'),
           json_extract(NEW.body, '$.settings.width'),
           json_extract(NEW.body, '$.settings.height'),
           NEW.gpu_id,
           COALESCE(NEW.driver_version, ''),
           json_extract(s.value, '$.image.sha256'),
           1
    FROM json_each(NEW.body, '$.scenes') AS s
    WHERE json_extract(s.value, '$.image.sha256') IS NOT NULL
    ON CONFLICT (suite_version, scene, width, height, gpu_id, driver_version, sha256)
    DO UPDATE SET runs = image_usage.runs + 1;
END;

CREATE TRIGGER image_usage_on_delete AFTER DELETE ON runs
BEGIN
    UPDATE image_usage SET runs = runs - 1
    WHERE suite_version = OLD.suite_version
      AND gpu_id = OLD.gpu_id
      AND driver_version = COALESCE(OLD.driver_version, '')
      AND width = json_extract(OLD.body, '$.settings.width')
      AND height = json_extract(OLD.body, '$.settings.height')
      AND (scene, sha256) IN (
          SELECT json_extract(s.value, '$.scene'), json_extract(s.value, '$.image.sha256')
          FROM json_each(OLD.body, '$.scenes') AS s);
    DELETE FROM image_usage WHERE runs <= 0;
END;

-- A run moved to another GPU row, driver or comparison set (a regrouping of stored runs, such
-- as keying software renderers by CPU): its frames move with it.
CREATE TRIGGER image_usage_on_update AFTER UPDATE OF gpu_id, driver_version, suite_version ON runs
BEGIN
    UPDATE image_usage SET runs = runs - 1
    WHERE suite_version = OLD.suite_version
      AND gpu_id = OLD.gpu_id
      AND driver_version = COALESCE(OLD.driver_version, '')
      AND width = json_extract(OLD.body, '$.settings.width')
      AND height = json_extract(OLD.body, '$.settings.height')
      AND (scene, sha256) IN (
          SELECT json_extract(s.value, '$.scene'), json_extract(s.value, '$.image.sha256')
          FROM json_each(OLD.body, '$.scenes') AS s);
    DELETE FROM image_usage WHERE runs <= 0;
    INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version,
                             sha256, runs)
    SELECT NEW.suite_version,
           json_extract(s.value, '$.scene'),
           json_extract(NEW.body, '$.settings.width'),
           json_extract(NEW.body, '$.settings.height'),
           NEW.gpu_id,
           COALESCE(NEW.driver_version, ''),
           json_extract(s.value, '$.image.sha256'),
           1
    FROM json_each(NEW.body, '$.scenes') AS s
    WHERE json_extract(s.value, '$.image.sha256') IS NOT NULL
    ON CONFLICT (suite_version, scene, width, height, gpu_id, driver_version, sha256)
    DO UPDATE SET runs = image_usage.runs + 1;
END;

-- Runs stored before this migration.
INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version, sha256,
                         runs)
SELECT r.suite_version,
       json_extract(s.value, '$.scene'),
       json_extract(r.body, '$.settings.width'),
       json_extract(r.body, '$.settings.height'),
       r.gpu_id,
       COALESCE(r.driver_version, ''),
       json_extract(s.value, '$.image.sha256'),
       COUNT(*)
FROM runs AS r, json_each(r.body, '$.scenes') AS s
WHERE json_extract(s.value, '$.image.sha256') IS NOT NULL
GROUP BY 1, 2, 3, 4, 5, 6, 7;
