-- Progress by work (issue 16): each job's size in backward-stage equivalents (`JobSpec::work`: a
-- forward stage counts a tenth; 1 for a trivial job), so a campaign's percent done and ETA count work, not jobs.
ALTER TABLE jobs ADD COLUMN work INTEGER NOT NULL DEFAULT 1;
