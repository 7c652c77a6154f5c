-- The campaign queue: campaigns as posted, and their jobs with fenced leases (SQS-style).
CREATE TABLE campaigns (
    id          INTEGER PRIMARY KEY,
    name        TEXT    NOT NULL,
    -- The spec exactly as posted (YAML or JSON); an identical re-post resumes this campaign.
    spec        TEXT    NOT NULL,
    -- The spec's file name as the submitter gave it: relative paths inside resolve against its
    -- folder, on the coordinator and on the workers.
    source      TEXT    NOT NULL,
    cancelled   INTEGER NOT NULL DEFAULT 0 CHECK (cancelled IN (0, 1)),
    created_ms  INTEGER NOT NULL
);
CREATE INDEX campaigns_spec ON campaigns (spec);

CREATE TABLE jobs (
    id               INTEGER PRIMARY KEY,
    campaign_id      INTEGER NOT NULL REFERENCES campaigns (id),
    -- Position in the campaign's plan.
    seq              INTEGER NOT NULL,
    kind             TEXT    NOT NULL,
    key              TEXT    NOT NULL,
    payload          TEXT    NOT NULL,
    state            TEXT    NOT NULL
        CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    -- Deliveries so far (a release hands one back).
    attempt          INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL,
    -- Not claimable before this time (back-off after an expiry or a retryable failure).
    available_ms     INTEGER NOT NULL,
    -- The current delivery's fence; kept once done so a repeated completion is recognised.
    lease_token      TEXT,
    lease_expires_ms INTEGER,
    worker           TEXT,
    error            TEXT,
    result           TEXT,
    duration_s       REAL,
    done_ms          INTEGER,
    UNIQUE (campaign_id, seq)
);
CREATE INDEX jobs_claimable ON jobs (state, id);
CREATE INDEX jobs_leases ON jobs (state, lease_expires_ms);
CREATE INDEX jobs_campaign ON jobs (campaign_id, state);
