//! The campaign runner's wire format: what users and workers exchange with the coordinator over
//! HTTP (`/v1/campaigns/...`, `/v1/jobs/...`). The queue is generic: a job is a kind, a content key
//! and a JSON payload, a result is JSON, so these types do not depend on the campaign domain.

use serde::{Deserialize, Serialize};

/// How many jobs of a campaign are in each state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobCounts {
    pub queued: u64,
    pub running: u64,
    pub done: u64,
    pub failed: u64,
}

impl JobCounts {
    /// Every job that is not cancelled.
    pub fn total(&self) -> u64 {
        self.queued + self.running + self.done + self.failed
    }
}

/// `POST /v1/campaigns` → 201 (new) or 200 (the same spec was posted before: `resumed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignCreated {
    pub id: i64,
    pub name: String,
    /// True when an identical spec already existed and its finished jobs are kept.
    pub resumed: bool,
    pub jobs: JobCounts,
}

/// A campaign's state as `GET /v1/campaigns/{id}` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CampaignState {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

/// `GET /v1/campaigns/{id}` and each row of `GET /v1/campaigns`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignStatus {
    pub id: i64,
    pub name: String,
    pub state: CampaignState,
    pub jobs: JobCounts,
    /// Seconds until the last job is done: the work left at the rate the finished jobs were
    /// solved (work per second of job time), over the running workers; absent until a job has
    /// finished.
    pub eta_s: Option<f64>,
    /// Work done and planned, in backward-stage equivalents (`JobSpec::work`; 1 per trivial
    /// job); cancelled jobs not counted.
    #[serde(default)]
    pub work: WorkCounts,
    /// Wall seconds since the campaign was first submitted.
    pub elapsed_s: f64,
    /// When its jobs were all in the queue (ms since the Unix epoch).
    #[serde(default)]
    pub submitted_ms: i64,
    /// When it ended (done, failed or cancelled; ms since the Unix epoch); absent while jobs
    /// are queued or running.
    #[serde(default)]
    pub finished_ms: Option<i64>,
    /// Sum of the finished jobs' solve times as the workers measured them.
    pub job_time_s: f64,
    /// The failed jobs with their last error.
    pub failures: Vec<JobFailure>,
}

/// A campaign's work in backward-stage equivalents, done and in all.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorkCounts {
    pub done: u64,
    pub total: u64,
}

impl WorkCounts {
    /// Percent done (0 for an empty campaign).
    pub fn percent(&self) -> f64 {
        100.0 * self.done as f64 / self.total.max(1) as f64
    }
}

/// A failed job and the error its last attempt reported (or the lease expiry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobFailure {
    pub job_id: i64,
    pub key: String,
    pub attempts: u32,
    pub error: String,
}

/// A job's state in the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum JobState {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

impl JobState {
    pub const ALL: [JobState; 5] = [
        JobState::Queued,
        JobState::Running,
        JobState::Done,
        JobState::Failed,
        JobState::Cancelled,
    ];

    /// The name used on the wire and in the database.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

/// One job as `GET /v1/campaigns/{id}/jobs` lists it. Times are ms since the Unix epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRow {
    pub job_id: i64,
    /// Position in the campaign's plan.
    pub seq: i64,
    /// Content key: equal keys mean equal work.
    pub key: String,
    pub state: JobState,
    /// Deliveries so far, and how many it may have.
    pub attempts: u32,
    pub max_attempts: u32,
    /// Its size in backward-stage equivalents (`JobSpec::work`).
    pub work: u64,
    /// The worker that holds (running) or held (done, failed) its lease.
    pub worker: Option<String>,
    /// When the current or last lease was taken, and last renewed by a heartbeat.
    pub claimed_ms: Option<i64>,
    pub heartbeat_ms: Option<i64>,
    /// When a running job's lease runs out unless renewed.
    pub lease_expires_ms: Option<i64>,
    pub done_ms: Option<i64>,
    pub failed_ms: Option<i64>,
    /// The worker's own measurement of its compute time (done jobs).
    pub duration_s: Option<f64>,
    /// The last error reported (failed jobs, and queued ones that failed before).
    pub error: Option<String>,
}

/// `GET /v1/campaigns/{id}/jobs`: one page of a campaign's jobs in plan order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobsPage {
    /// Jobs matching the filter, in all.
    pub total: u64,
    pub offset: u64,
    pub jobs: Vec<JobRow>,
}

/// `GET /v1/changes`: the coordinator's change counter, bumped by every submission, claim,
/// completion, failure, cancellation, retry and lease expiry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Changes {
    pub version: u64,
}

/// What a user's token may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AccessRole {
    /// Submit, cancel and retry campaigns, and read everything about them.
    Submit,
    /// Read campaigns, their jobs and results; nothing that changes them.
    Read,
}

/// `GET /v1/role`: the role of the token sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoleAnswer {
    pub role: AccessRole,
}

/// `POST /v1/jobs/claim`: long-poll for a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ClaimRequest {
    /// A name for logs and `/metrics` (host:pid).
    pub worker: String,
    /// How long to wait for a job before answering 204, in ms (0..=30000).
    #[serde(default)]
    pub wait_ms: u64,
}

/// What a job is, and so which code plans, runs, checks and assembles it: one value per kind
/// of spec the coordinator takes, fixed when the spec is planned and stored with the campaign
/// and its jobs. Nothing downstream matches on text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    /// A `trivial:` spec's job: sleep, answer the index squared (the queue's load and fault tests).
    Trivial,
    /// One unit of a phevlab campaign's distinct work (`phevlab_campaign::JobSpec`).
    Campaign,
}

impl JobKind {
    pub const ALL: [JobKind; 2] = [JobKind::Trivial, JobKind::Campaign];

    /// The name on the wire and in the database.
    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Trivial => "trivial",
            JobKind::Campaign => "campaign",
        }
    }

    pub fn parse(name: &str) -> Option<JobKind> {
        JobKind::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

/// A job leased to one worker: the fresh `lease_token` fences every later call about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeasedJob {
    pub job_id: i64,
    pub campaign_id: i64,
    pub kind: JobKind,
    /// Content key: equal keys mean equal work (and equal results).
    pub key: String,
    pub payload: serde_json::Value,
    /// 1 on the first delivery.
    pub attempt: u32,
    pub lease_token: String,
    /// The lease runs out this many ms after the claim unless a heartbeat extends it.
    pub lease_ms: u64,
}

/// `POST /v1/jobs/{id}/heartbeat`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct HeartbeatRequest {
    pub lease_token: String,
    /// The worker process's resident memory now, bytes: kept with the job, so a lease that runs
    /// out says whether the worker was near its memory limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rss_bytes: Option<u64>,
    /// The memory the worker allows a job (its `--max-job-mib`), bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_limit_bytes: Option<u64>,
}

/// `POST /v1/jobs/{id}/complete`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CompleteRequest {
    pub lease_token: String,
    /// What the job's kind returns (checked against the job: 400 otherwise).
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub result: serde_json::Value,
    /// The worker's own measurement of the job's compute time.
    #[cfg_attr(feature = "openapi", schema(minimum = 0.0))]
    pub duration_s: f64,
}

/// `POST /v1/jobs/{id}/fail`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FailRequest {
    pub lease_token: String,
    pub error: String,
    /// `Retry`: a transient fault outside the job (the spec could not be fetched), re-queue
    /// with back-off while attempts remain. `RetryElsewhere`: the job broke this worker (it
    /// panicked, or needs more memory than this worker has): re-queue for another worker, and
    /// fail it for good once it failed the same way on the coordinator's
    /// `same_failure_workers` workers. `Permanent`: the job is deterministic and will fail
    /// again (an infeasible route), fail it now. `Release`: the worker is stopping and hands
    /// the job back without spending an attempt.
    pub disposition: FailDisposition,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum FailDisposition {
    Retry,
    RetryElsewhere,
    Permanent,
    Release,
}

/// What the coordinator did with a completion, heartbeat or failure report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LeaseOutcome {
    /// Recorded.
    Accepted,
    /// The same delivery already completed this job: nothing changed.
    Duplicate,
}

/// Every error body the coordinator sends, as `application/problem+json` (RFC 9457): the
/// standard members, and where the fault points (`field` path and `allowed` range for a 422,
/// `line`/`column` for a body that does not parse). `error` repeats `detail` for older clients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ApiErrorBody {
    /// `about:blank`: the status says what kind of fault it is.
    #[serde(rename = "type", default = "about_blank")]
    pub kind: String,
    /// The status's reason phrase.
    #[serde(default)]
    pub title: String,
    #[serde(default)]
    pub status: u16,
    /// What was wrong, for a person.
    pub detail: String,
    #[serde(default)]
    pub error: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub column: Option<u64>,
}

fn about_blank() -> String {
    "about:blank".to_owned()
}

/// The media type of a [`CampaignBundle`].
pub const BUNDLE_MEDIA_TYPE: &str = "application/vnd.phevlab.campaign+json";

/// The format a spec was written in, recorded at submission (never guessed later).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum SpecFormat {
    #[default]
    Yaml,
    Json,
}

impl SpecFormat {
    pub fn as_str(self) -> &'static str {
        match self {
            SpecFormat::Yaml => "yaml",
            SpecFormat::Json => "json",
        }
    }
}

/// A campaign as submitted and as served to workers (`GET /v1/campaigns/{id}/spec`): the spec
/// and every file it names, by the logical path the spec's readers ask for (relative to the
/// spec's folder; `shared::files`). The coordinator and the workers read nothing else: a
/// campaign is self-contained, and a file edited after submission changes nothing.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CampaignBundle {
    /// The spec's text.
    pub spec: String,
    #[serde(default)]
    pub format: SpecFormat,
    /// The spec's file name, for messages and as the folder its relative names start from.
    #[serde(default = "default_source")]
    pub source: String,
    /// Logical path → text.
    #[serde(default)]
    pub files: std::collections::BTreeMap<String, String>,
}

fn default_source() -> String {
    "campaign.yaml".to_owned()
}

/// The payload of a `trivial` job (the queue's load and fault tests): sleep `work_ms`, answer
/// `index²`, fail permanently when `fail`, or panic in the worker when `panic`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrivialJob {
    pub index: u64,
    pub work_ms: u64,
    pub fail: bool,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub panic: bool,
}

/// The result of a `trivial` job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrivialResult {
    pub index: u64,
    pub value: u64,
}

/// The answer to a heartbeat, completion or failure report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeaseAnswer {
    pub outcome: LeaseOutcome,
}

/// The answer to `POST /v1/campaigns/{id}/retry`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RetryAnswer {
    pub requeued: u64,
}
