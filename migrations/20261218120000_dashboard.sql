-- The dashboard (issue 18): when a lease was taken and last renewed, so a person can see which
-- worker holds what and whether it is alive; when a job failed and a campaign was cancelled, so
-- a campaign's end time is known whatever way it ended.
ALTER TABLE jobs ADD COLUMN claimed_ms INTEGER;
ALTER TABLE jobs ADD COLUMN heartbeat_ms INTEGER;
ALTER TABLE jobs ADD COLUMN failed_ms INTEGER;
ALTER TABLE campaigns ADD COLUMN cancelled_ms INTEGER;
