-- Scene frames as pictures (issue 12); the same tables and triggers as
-- migrations/sqlite/0003_images.sql, which explains them.

CREATE TABLE images (
    sha256   TEXT    PRIMARY KEY,
    width    BIGINT NOT NULL,
    height   BIGINT NOT NULL,
    png      BYTEA   NOT NULL,
    bytes    BIGINT  NOT NULL,
    created  TEXT    NOT NULL
);

CREATE TABLE image_thumbs (
    sha256   TEXT    NOT NULL REFERENCES images(sha256) ON DELETE CASCADE,
    side     BIGINT NOT NULL,
    png      BYTEA   NOT NULL,
    PRIMARY KEY (sha256, side)
);

CREATE TABLE image_usage (
    suite_version   TEXT    NOT NULL,
    scene           BIGINT NOT NULL,
    width           BIGINT NOT NULL,
    height          BIGINT NOT NULL,
    gpu_id          BIGINT  NOT NULL,
    driver_version  TEXT    NOT NULL,
    sha256          TEXT    NOT NULL,
    runs            BIGINT  NOT NULL,
    PRIMARY KEY (suite_version, scene, width, height, gpu_id, driver_version, sha256)
);
CREATE INDEX image_usage_gpu ON image_usage (gpu_id, suite_version, scene);

CREATE TABLE image_comparisons (
    sha256          TEXT    NOT NULL,
    reference       TEXT    NOT NULL,
    psnr_db         DOUBLE PRECISION,
    max_diff        BIGINT NOT NULL,
    diff_pixels     BIGINT  NOT NULL,
    pixels          BIGINT  NOT NULL,
    PRIMARY KEY (sha256, reference)
);

-- The frames of a run body, one row per scene that has an image, in scene order (the order
-- every writer takes the usage rows' locks in).
CREATE FUNCTION run_frames(body TEXT)
RETURNS TABLE (scene BIGINT, width BIGINT, height BIGINT, sha256 TEXT)
LANGUAGE SQL IMMUTABLE AS $$
    SELECT (s->>'scene')::BIGINT,
           (body::jsonb->'settings'->>'width')::BIGINT,
           (body::jsonb->'settings'->>'height')::BIGINT,
           s->'image'->>'sha256'
    FROM jsonb_array_elements(body::jsonb->'scenes') AS s
    WHERE s->'image'->>'sha256' IS NOT NULL
    ORDER BY 1
$$;

CREATE FUNCTION image_usage_on_insert() RETURNS TRIGGER LANGUAGE plpgsql AS $$
BEGIN
    INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version,
                             sha256, runs)
    SELECT NEW.suite_version, f.scene, f.width, f.height, NEW.gpu_id,
           COALESCE(NEW.driver_version, ''), f.sha256, 1
    FROM run_frames(NEW.body) AS f
    ON CONFLICT (suite_version, scene, width, height, gpu_id, driver_version, sha256)
    DO UPDATE SET runs = image_usage.runs + 1;
    RETURN NULL;
END $$;

-- Takes run `gone`'s frames out of the counts.
CREATE FUNCTION image_usage_on_delete_of(gone runs) RETURNS VOID LANGUAGE plpgsql AS $$
BEGIN
    UPDATE image_usage u SET runs = u.runs - 1
    FROM run_frames(gone.body) AS f
    WHERE u.suite_version = gone.suite_version AND u.gpu_id = gone.gpu_id
      AND u.driver_version = COALESCE(gone.driver_version, '')
      AND u.scene = f.scene AND u.width = f.width AND u.height = f.height
      AND u.sha256 = f.sha256;
    DELETE FROM image_usage u WHERE u.runs <= 0 AND u.gpu_id = gone.gpu_id;
END $$;

CREATE FUNCTION image_usage_on_delete() RETURNS TRIGGER LANGUAGE plpgsql AS $$
BEGIN
    PERFORM image_usage_on_delete_of(OLD);
    RETURN NULL;
END $$;

-- A run moved to another GPU row, driver or comparison set: its frames move with it.
CREATE FUNCTION image_usage_on_update() RETURNS TRIGGER LANGUAGE plpgsql AS $$
BEGIN
    IF (OLD.gpu_id, COALESCE(OLD.driver_version, ''), OLD.suite_version)
       IS NOT DISTINCT FROM (NEW.gpu_id, COALESCE(NEW.driver_version, ''), NEW.suite_version)
    THEN
        RETURN NULL;
    END IF;
    PERFORM image_usage_on_delete_of(OLD);
    INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version,
                             sha256, runs)
    SELECT NEW.suite_version, f.scene, f.width, f.height, NEW.gpu_id,
           COALESCE(NEW.driver_version, ''), f.sha256, 1
    FROM run_frames(NEW.body) AS f
    ON CONFLICT (suite_version, scene, width, height, gpu_id, driver_version, sha256)
    DO UPDATE SET runs = image_usage.runs + 1;
    RETURN NULL;
END $$;

CREATE TRIGGER image_usage_on_insert AFTER INSERT ON runs
    FOR EACH ROW EXECUTE FUNCTION image_usage_on_insert();
CREATE TRIGGER image_usage_on_delete AFTER DELETE ON runs
    FOR EACH ROW EXECUTE FUNCTION image_usage_on_delete();
CREATE TRIGGER image_usage_on_update AFTER UPDATE OF gpu_id, driver_version, suite_version ON runs
    FOR EACH ROW EXECUTE FUNCTION image_usage_on_update();

INSERT INTO image_usage (suite_version, scene, width, height, gpu_id, driver_version, sha256,
                         runs)
SELECT r.suite_version, f.scene, f.width, f.height, r.gpu_id, COALESCE(r.driver_version, ''),
       f.sha256, COUNT(*)
FROM runs AS r, LATERAL run_frames(r.body) AS f
GROUP BY 1, 2, 3, 4, 5, 6, 7;
