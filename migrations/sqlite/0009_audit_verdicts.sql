-- Error bars with a verdict (issue "Numbers that mean what they say"): the audit of each
-- GPU × driver × scene now checks each run against the median of the *other* runs, leaves busy
-- runs out, and says whether the bars hold, are too narrow, too wide, or the runs too few
-- (glperf_shared::audit). Every group gets a row's audit now, `too_few` ones included.
--
-- audit_busy:    runs of the group measured on a busy machine, left out of the audit.
-- audit_verdict: holds | too_narrow | too_wide | too_few; NULL in rows cached before this
--                migration, which the scene-wide queries leave out.
ALTER TABLE driver_summary ADD COLUMN audit_busy INTEGER;
ALTER TABLE driver_summary ADD COLUMN audit_verdict TEXT;

-- The cached audits were counted by the old rule: every GPU is made stale, so the refresh at
-- start (db/refresher.rs) recomputes them all (NULL generation: stale, as after 0007).
UPDATE derived_state SET generation = NULL;
