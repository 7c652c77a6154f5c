//! Runs one leased job. A job's result depends only on its payload (and its campaign's spec), so
//! running it twice gives the same result. Errors say whether trying again could help.

use std::sync::Arc;
use std::time::Duration;

use phevlab_protocol::queue::{JobKind, LeasedJob, TrivialJob, TrivialResult};

/// Why a job did not produce a result.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JobError {
    /// The job will fail the same way every time (an infeasible route, a bad payload).
    #[error("{0}")]
    Permanent(String),
    /// Something outside the job went wrong (the spec could not be fetched); try again later.
    #[error("{0}")]
    Transient(String),
    /// The job broke this worker (it panicked) or needs more than this worker has (memory):
    /// another worker may run it.
    #[error("{0}")]
    Elsewhere(String),
}

/// What a job kind needs besides its payload: its campaign as submitted (the spec and every
/// file it names), fetched once per campaign.
pub type SpecText = Arc<phevlab_protocol::queue::CampaignBundle>;

/// One kind of job as this worker runs it (`JobKind`: one runner per kind, chosen by
/// [`runner`]; nothing matches on the kind's name).
pub trait JobRunner: Sync {
    /// Whether a job of this kind needs its campaign's spec (fetched once per campaign).
    fn needs_spec(&self) -> bool;

    /// The job's result; a job whose estimated memory is over `max_job_bytes` is refused
    /// before it starts.
    fn run(
        &self,
        job: &LeasedJob,
        spec: Option<&SpecText>,
        max_job_bytes: u64,
    ) -> Result<serde_json::Value, JobError>;
}

/// The `trivial` kind: sleep, answer the index squared.
struct TrivialRunner;

impl JobRunner for TrivialRunner {
    fn needs_spec(&self) -> bool {
        false
    }

    fn run(
        &self,
        job: &LeasedJob,
        _spec: Option<&SpecText>,
        _max_job_bytes: u64,
    ) -> Result<serde_json::Value, JobError> {
        trivial(&job.payload)
    }
}

/// The `campaign` kind (`campaign_job`).
struct CampaignRunner;

impl JobRunner for CampaignRunner {
    fn needs_spec(&self) -> bool {
        true
    }

    fn run(
        &self,
        job: &LeasedJob,
        spec: Option<&SpecText>,
        max_job_bytes: u64,
    ) -> Result<serde_json::Value, JobError> {
        crate::campaign_job::run(job, spec, max_job_bytes)
    }
}

/// The runner of a kind.
pub fn runner(kind: JobKind) -> &'static dyn JobRunner {
    match kind {
        JobKind::Trivial => &TrivialRunner,
        JobKind::Campaign => &CampaignRunner,
    }
}

/// Runs `job` with its kind's runner.
pub fn execute(
    job: &LeasedJob,
    spec: Option<&SpecText>,
    max_job_bytes: u64,
) -> Result<serde_json::Value, JobError> {
    runner(job.kind).run(job, spec, max_job_bytes)
}

fn trivial(payload: &serde_json::Value) -> Result<serde_json::Value, JobError> {
    let job: TrivialJob = serde_json::from_value(payload.clone())
        .map_err(|e| JobError::Permanent(format!("trivial payload: {e}")))?;
    if job.work_ms > 0 {
        std::thread::sleep(Duration::from_millis(job.work_ms));
    }
    if job.fail {
        return Err(JobError::Permanent(format!(
            "trivial job {} is configured to fail",
            job.index
        )));
    }
    if job.panic {
        panic!("trivial job {} panics, as its spec asks", job.index);
    }
    let result = TrivialResult {
        index: job.index,
        value: job.index.wrapping_mul(job.index),
    };
    serde_json::to_value(result).map_err(|e| JobError::Permanent(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(kind: JobKind, payload: serde_json::Value) -> LeasedJob {
        LeasedJob {
            job_id: 1,
            campaign_id: 1,
            kind,
            key: "k".to_owned(),
            payload,
            attempt: 1,
            lease_token: "t".to_owned(),
            lease_ms: 1000,
        }
    }

    #[test]
    fn a_trivial_job_answers_its_square_or_fails_permanently_when_told() {
        let ok = execute(
            &job(
                JobKind::Trivial,
                serde_json::json!({"index": 12, "work_ms": 0, "fail": false}),
            ),
            None,
            u64::MAX,
        );
        assert_eq!(ok.unwrap(), serde_json::json!({"index": 12, "value": 144}));
        let bad = execute(
            &job(
                JobKind::Trivial,
                serde_json::json!({"index": 3, "work_ms": 0, "fail": true}),
            ),
            None,
            u64::MAX,
        );
        assert!(matches!(bad, Err(JobError::Permanent(m)) if m.contains("configured to fail")));
    }

    #[test]
    fn a_bad_payload_is_a_permanent_failure_and_a_missing_spec_a_transient_one() {
        assert!(matches!(
            execute(
                &job(JobKind::Trivial, serde_json::json!({"x": 1})),
                None,
                u64::MAX
            ),
            Err(JobError::Permanent(_))
        ));
        assert!(matches!(
            execute(
                &job(JobKind::Campaign, serde_json::json!({})),
                None,
                u64::MAX
            ),
            Err(JobError::Transient(_))
        ));
    }
}
