-- Faults that lose no cause (issue 25): every failed delivery of a job is kept with the worker
-- that had it and what it said (or that its lease ran out), so a job that fails the same way on
-- several workers is failed for good with the reason, instead of spending one worker per
-- attempt; and the last memory a worker reported for a job, so a lease that ran out says
-- whether the worker was near its memory limit.
CREATE TABLE job_failures (
    id          INTEGER PRIMARY KEY,
    job_id      INTEGER NOT NULL REFERENCES jobs (id),
    attempt     INTEGER NOT NULL,
    worker      TEXT,
    -- The error with its digits removed: two failures with equal signatures failed the same way.
    signature   TEXT    NOT NULL,
    error       TEXT    NOT NULL,
    at_ms       INTEGER NOT NULL
);
CREATE INDEX job_failures_job ON job_failures (job_id, signature);
ALTER TABLE jobs ADD COLUMN rss_bytes INTEGER;
ALTER TABLE jobs ADD COLUMN memory_limit_bytes INTEGER;
-- The kind of spec a campaign was planned as (issue 26: `JobKind`), so the coordinator never
-- guesses it again from the spec's text.
ALTER TABLE campaigns ADD COLUMN kind TEXT NOT NULL DEFAULT 'campaign';
UPDATE campaigns SET kind = 'trivial'
    WHERE id IN (SELECT campaign_id FROM jobs WHERE kind = 'trivial');
