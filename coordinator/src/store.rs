//! The queue's storage boundary. Every state change of a job happens here, atomically: a claim
//! hands a queued job to exactly one worker with a fresh lease token; heartbeat, complete and fail
//! are accepted only with the current token; an expired lease re-queues the job (attempt + 1,
//! back-off) or fails it after its last attempt. `sqlite` is the adapter; a PostgreSQL one would
//! implement the same trait (claiming with `FOR UPDATE SKIP LOCKED`).

pub mod sqlite;

use std::future::Future;

use phevlab_protocol::queue::{
    CampaignCreated, CampaignStatus, FailDisposition, JobKind, JobState, JobsPage, LeaseOutcome,
    LeasedJob,
};

/// One job of a planned campaign, as it enters the queue.
#[derive(Debug, Clone, PartialEq)]
pub struct NewJob {
    pub kind: JobKind,
    pub key: String,
    /// JSON text.
    pub payload: String,
    /// Its size (`JobSpec::work`, backward-stage equivalents; 1 for a trivial job): progress
    /// and ETA count it.
    pub work: u64,
}

/// A finished job: its payload and result as JSON text, in plan order.
#[derive(Debug, Clone, PartialEq)]
pub struct DoneJob {
    pub seq: i64,
    pub key: String,
    pub payload: String,
    pub result: String,
}

/// A campaign as stored: the spec, its format and every file it names.
pub type StoredSpec = phevlab_protocol::queue::CampaignBundle;

/// The identity of a submission: SHA-256 over its format, source, spec and files (each
/// length-prefixed, so no two different submissions encode alike).
pub fn digest(spec: &StoredSpec) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let mut put = |bytes: &[u8]| {
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    put(spec.format.as_str().as_bytes());
    put(spec.source.as_bytes());
    put(spec.spec.as_bytes());
    for (name, text) in &spec.files {
        put(name.as_bytes());
        put(text.as_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// What the API needs of a job to check a completion against it.
#[derive(Debug, Clone, PartialEq)]
pub struct JobInfo {
    pub campaign_id: i64,
    pub kind: JobKind,
    pub key: String,
    /// JSON text.
    pub payload: String,
}

/// Timing of the lease protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeasePolicy {
    /// A lease runs out this long after a claim or heartbeat.
    pub lease_ms: u64,
    /// Deliveries before a job fails for good.
    pub max_attempts: u32,
    /// Back-off after the n-th failed delivery: base · 2^(n-1), at most `backoff_max_ms`.
    pub backoff_base_ms: u64,
    pub backoff_max_ms: u64,
    /// A job that failed the same way (the same error, digits aside, or a lease that ran out)
    /// on this many different workers is failed for good: it would fail on the next one too.
    pub same_failure_workers: u32,
}

impl Default for LeasePolicy {
    fn default() -> Self {
        Self {
            lease_ms: 30_000,
            max_attempts: 3,
            backoff_base_ms: 1_000,
            backoff_max_ms: 60_000,
            same_failure_workers: 2,
        }
    }
}

/// Longest worker name stored, characters.
pub const MAX_WORKER_CHARS: usize = 200;

/// Longest error text stored per failure, bytes (longer ones keep their start and end).
pub const MAX_ERROR_BYTES: usize = 8 << 10;

/// Failures a campaign's status lists (with their errors), and in each row of the list.
pub const STATUS_FAILURES: u32 = 20;
pub const LIST_FAILURES: u32 = 3;
/// Characters of each error in a list row.
pub const LIST_ERROR_CHARS: u32 = 300;

/// `text` within `max` bytes (on a character boundary): longer text keeps its start and end
/// around a marker that says how long it was.
pub fn truncated(text: &str, max: usize) -> String {
    if text.len() <= max {
        return text.to_owned();
    }
    let marker = format!(" … [truncated: {} bytes in all] … ", text.len());
    let keep = max.saturating_sub(marker.len());
    let head_len = floor_char(text, keep * 3 / 4);
    let tail_start = ceil_char(text, text.len() - (keep - head_len));
    format!("{}{marker}{}", &text[..head_len], &text[tail_start..])
}

fn floor_char(text: &str, mut i: usize) -> usize {
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn ceil_char(text: &str, mut i: usize) -> usize {
    while i < text.len() && !text.is_char_boundary(i) {
        i += 1;
    }
    i
}

/// What two failures have in common when they failed the same way: the error without its
/// digits (sizes, times, worker numbers), at most 200 characters.
pub fn failure_signature(error: &str) -> String {
    error
        .chars()
        .filter(|c| !c.is_ascii_digit())
        .take(200)
        .collect()
}

/// A worker's memory as its heartbeat reports it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryReport {
    pub rss_bytes: Option<u64>,
    pub limit_bytes: Option<u64>,
}

impl LeasePolicy {
    /// Back-off after the `attempt`-th delivery failed (attempt ≥ 1).
    pub fn backoff_ms(&self, attempt: u32) -> u64 {
        let doublings = attempt.saturating_sub(1).min(20);
        self.backoff_base_ms
            .saturating_mul(1u64 << doublings)
            .min(self.backoff_max_ms)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("database migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("campaign {0} does not exist")]
    NoCampaign(i64),
    #[error("job {0} does not exist")]
    NoJob(i64),
    /// The token is not the job's current lease (it expired and the job was re-leased, the
    /// campaign was cancelled, or the token is wrong).
    #[error("job {job_id}: lease token is not current ({reason})")]
    StaleLease { job_id: i64, reason: String },
    #[error("the store's writer has stopped")]
    WriterGone,
    /// The request does not fit the campaign's state (retrying a cancelled campaign).
    #[error("campaign {campaign_id}: {reason}")]
    Conflict { campaign_id: i64, reason: String },
}

/// Queue depth for `/metrics`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct QueueGauges {
    pub queued: u64,
    pub running: u64,
    pub done: u64,
    pub failed: u64,
}

/// Storage of campaigns and their jobs. All methods are atomic.
pub trait Store: Send + Sync + 'static {
    /// Stores a campaign and its jobs, or, when the identical submission (spec, format, source
    /// and files: [`digest`]) exists and is not cancelled, returns that one (`resumed`) with
    /// its finished jobs kept. The jobs go in in chunks, each its own transaction, so other
    /// writes wait at most one chunk; they become claimable together once all are in.
    fn submit(
        &self,
        name: &str,
        spec: &StoredSpec,
        kind: JobKind,
        jobs: Vec<NewJob>,
    ) -> impl Future<Output = Result<CampaignCreated, StoreError>> + Send;

    /// One page of the campaigns (oldest first), each with at most [`LIST_FAILURES`] failures
    /// and their errors clipped, and how many campaigns there are in all.
    fn list(
        &self,
        offset: u64,
        limit: u64,
    ) -> impl Future<Output = Result<(Vec<CampaignStatus>, u64), StoreError>> + Send;

    fn status(
        &self,
        campaign_id: i64,
    ) -> impl Future<Output = Result<CampaignStatus, StoreError>> + Send;

    /// A page of a campaign's jobs in plan order, all of them or those in `state`.
    fn jobs(
        &self,
        campaign_id: i64,
        state: Option<JobState>,
        offset: u64,
        limit: u64,
    ) -> impl Future<Output = Result<JobsPage, StoreError>> + Send;

    /// The spec as posted, with its files.
    fn spec(&self, campaign_id: i64)
        -> impl Future<Output = Result<StoredSpec, StoreError>> + Send;

    /// The kind its spec was planned as.
    fn kind(&self, campaign_id: i64) -> impl Future<Output = Result<JobKind, StoreError>> + Send;

    /// A job's kind, key and payload.
    fn job(&self, job_id: i64) -> impl Future<Output = Result<JobInfo, StoreError>> + Send;

    /// Cancels every job not yet done; their leases stop being current.
    fn cancel(&self, campaign_id: i64) -> impl Future<Output = Result<(), StoreError>> + Send;

    /// Re-queues the failed jobs (each gets `max_attempts` more deliveries); returns how many.
    fn retry_failed(
        &self,
        campaign_id: i64,
    ) -> impl Future<Output = Result<u64, StoreError>> + Send;

    /// Leases the oldest claimable job to `worker`, or `None` when nothing is claimable now.
    fn claim(
        &self,
        worker: &str,
    ) -> impl Future<Output = Result<Option<LeasedJob>, StoreError>> + Send;

    fn heartbeat(
        &self,
        job_id: i64,
        lease_token: &str,
        memory: MemoryReport,
    ) -> impl Future<Output = Result<LeaseOutcome, StoreError>> + Send;

    fn complete(
        &self,
        job_id: i64,
        lease_token: &str,
        result: String,
        duration_s: f64,
    ) -> impl Future<Output = Result<LeaseOutcome, StoreError>> + Send;

    fn fail(
        &self,
        job_id: i64,
        lease_token: &str,
        error: &str,
        disposition: FailDisposition,
    ) -> impl Future<Output = Result<LeaseOutcome, StoreError>> + Send;

    /// Re-queues (or fails, after the last attempt) every job whose lease ran out; returns how
    /// many leases expired.
    fn reap_expired(&self) -> impl Future<Output = Result<u64, StoreError>> + Send;

    /// The finished jobs of a campaign in plan order.
    fn done_jobs(
        &self,
        campaign_id: i64,
    ) -> impl Future<Output = Result<Vec<DoneJob>, StoreError>> + Send;

    fn gauges(&self) -> impl Future<Output = Result<QueueGauges, StoreError>> + Send;
}

/// Milliseconds since the Unix epoch (leases must survive a coordinator restart).
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

/// A fresh, unguessable token: 128 bits from the operating system's CSPRNG (`getrandom`).
pub fn fresh_token() -> String {
    let mut bytes = [0u8; 16];
    // The OS's generator does not fail on a running Linux, macOS or Windows; if it ever did, a
    // token must not be predictable, so this is the one place that stops the process.
    #[allow(clippy::expect_used)]
    getrandom::fill(&mut bytes).expect("the operating system's random number generator");
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_off_doubles_from_the_base_and_stops_at_the_cap() {
        let p = LeasePolicy {
            backoff_base_ms: 1_000,
            backoff_max_ms: 5_000,
            ..LeasePolicy::default()
        };
        let got: Vec<u64> = (1..=5).map(|a| p.backoff_ms(a)).collect();
        assert_eq!(got, [1_000, 2_000, 4_000, 5_000, 5_000]);
    }

    #[test]
    fn long_text_keeps_its_start_and_end_within_the_limit_on_character_boundaries() {
        let text = "é".repeat(10_000);
        let t = truncated(&text, 1_000);
        assert!(t.len() <= 1_000, "{}", t.len());
        assert!(t.starts_with('é') && t.ends_with('é'));
        assert!(t.contains("[truncated: 20000 bytes in all]"), "{t}");
        assert_eq!(truncated("short", 1_000), "short");
        assert_eq!(
            failure_signature("needs 5000 MiB, budget 3000 MiB"),
            failure_signature("needs 5001 MiB, budget 2048 MiB")
        );
    }

    #[test]
    fn lease_tokens_are_fresh() {
        let tokens: std::collections::HashSet<String> = (0..1000).map(|_| fresh_token()).collect();
        assert_eq!(tokens.len(), 1000);
        assert!(tokens.iter().all(|t| t.len() == 32));
    }
}
