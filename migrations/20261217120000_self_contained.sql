-- Self-contained campaigns (issue 14): a campaign carries every file its spec names, so neither
-- the coordinator nor a worker opens a path a client wrote; the spec's format is recorded at
-- submission instead of guessed; a campaign's jobs are inserted in chunks (so a huge plan never
-- holds the writer) and become claimable only once all of them are in (`ready`).
ALTER TABLE campaigns ADD COLUMN format TEXT NOT NULL DEFAULT 'yaml';
-- JSON object: logical path (relative to the spec's folder) -> file text.
ALTER TABLE campaigns ADD COLUMN files TEXT NOT NULL DEFAULT '{}';
-- SHA-256 of (format, source, spec, files): an identical submission resumes its campaign.
ALTER TABLE campaigns ADD COLUMN digest TEXT NOT NULL DEFAULT '';
-- 0 while its jobs are being inserted; such a campaign is invisible and, after a crash, removed.
ALTER TABLE campaigns ADD COLUMN ready INTEGER NOT NULL DEFAULT 1;
CREATE INDEX campaigns_digest ON campaigns (digest);
