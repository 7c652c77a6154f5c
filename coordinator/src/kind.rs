//! What every job kind shares: what planning may spend (`PlanLimits`), what it gives (`Planned`),
//! what users read (`Assembled`), and the trait each kind implements (`JobDomain`), so that
//! result checks, reads and assembly never ask which kind a campaign is. A kind is fixed when
//! its spec is planned and stored with the campaign (`phevlab_protocol::queue::JobKind`).

use std::sync::Arc;
use std::time::Duration;

use phevlab_protocol::campaign::SummarySoFar;
use phevlab_protocol::queue::JobKind;

use crate::error::AppError;
use crate::store::{DoneJob, NewJob};

/// Most jobs a phevlab campaign may plan (the thesis's whole study plans a few hundred).
pub const CAMPAIGN_JOBS_MAX: usize = 100_000;

/// What the operator allows a submission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanLimits {
    /// Accept `trivial:` specs (the queue's load and fault tests); off in production.
    pub test_jobs: bool,
    /// Most work one campaign may plan, in kernel evaluations (`phevlab_campaign::JobResources`:
    /// every state × control pair of every backward stage, and the forward passes, weighted by
    /// measured cost).
    pub max_work: u64,
    /// Most memory one job may need (`JobResources::memory_bytes`), bytes.
    pub max_job_bytes: u64,
    /// How long planning one submission may take before it is refused.
    pub plan_time: Duration,
}

/// The default total-work budget, kernel evaluations: about 14 CPU-hours at the reference
/// machine's 1 ns an evaluation, some 30 times the thesis's whole study on its own grid.
pub const DEFAULT_MAX_WORK: u64 = 50_000_000_000_000;

/// The default per-job memory budget, bytes (the thesis grid's whole-week job needs about 1.3 GB
/// by the estimate, an upper bound).
pub const DEFAULT_MAX_JOB_BYTES: u64 = 4 << 30;

/// The default planning time budget.
pub const DEFAULT_PLAN_TIME: Duration = Duration::from_secs(30);

impl Default for PlanLimits {
    fn default() -> Self {
        Self {
            test_jobs: false,
            max_work: DEFAULT_MAX_WORK,
            max_job_bytes: DEFAULT_MAX_JOB_BYTES,
            plan_time: DEFAULT_PLAN_TIME,
        }
    }
}

/// One kind of spec once parsed: kept per campaign by the coordinator for every result check
/// and read, so nothing parses a spec twice.
pub trait JobDomain: Send + Sync + std::fmt::Debug {
    fn kind(&self) -> JobKind;

    /// The JSON to store for `result`, a completion of the job (`key`, stored `payload`), once
    /// it is checked to answer that job; a 400 naming the fault otherwise.
    fn check_result(
        &self,
        key: &str,
        payload: &str,
        result: &serde_json::Value,
    ) -> Result<String, AppError>;

    /// What users query, from the finished jobs in plan order.
    fn assemble(&self, done: &[DoneJob]) -> Result<Assembled, AppError>;

    /// The summary's cells whose weeks the finished jobs cover.
    fn summary_so_far(&self, done: &[DoneJob]) -> Result<SummarySoFar, AppError>;
}

/// A planned submission.
#[derive(Debug)]
pub struct Planned {
    pub name: String,
    pub kind: JobKind,
    pub jobs: Vec<NewJob>,
    /// Kernel evaluations planned (0 for trivial specs).
    pub work: u64,
    /// The parsed spec, for the reads and checks that follow.
    pub domain: Arc<dyn JobDomain>,
}

/// What users query about a campaign, assembled from its finished jobs.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembled {
    /// `summary.json`.
    pub summary: serde_json::Value,
    /// Per-variation documents (with their per-region tables), by variation index.
    pub variations: Vec<serde_json::Value>,
    pub results_csv: String,
    /// (file name, SVG text).
    pub figures: Vec<(String, String)>,
    /// Every output file (relative path, bytes), as the in-process run writes them.
    pub files: Vec<(String, Vec<u8>)>,
}
