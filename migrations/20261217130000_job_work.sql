-- Progress by work (issue 16): each job's size in DP stages (backward + forward; 1 for a trivial
-- job), so a campaign's percent done and ETA count work, not jobs.
ALTER TABLE jobs ADD COLUMN work INTEGER NOT NULL DEFAULT 1;
