//! The `trivial:` kind: jobs that sleep and square their number, so the queue's load and fault
//! tests run without physics. Off unless the operator starts the coordinator with `--test-jobs`.

use std::sync::Arc;

use serde::Deserialize;

use phevlab_protocol::campaign::SummarySoFar;
use phevlab_protocol::queue::{JobKind, TrivialJob, TrivialResult};

use crate::error::AppError;
use crate::kind::{Assembled, JobDomain, Planned};
use crate::store::{DoneJob, NewJob, StoredSpec};
use phevlab_protocol::queue::SpecFormat;

/// Allowed ranges of the trivial spec.
const TRIVIAL_JOBS_MAX: u64 = 1_000_000;
const TRIVIAL_WORK_MS_MAX: u64 = 600_000;

/// `trivial: {name, jobs, work_ms, fail, panic}`: `jobs` jobs numbered from 0, each sleeping
/// `work_ms` and answering its number squared; the numbers in `fail` fail permanently with a
/// reason, those in `panic` panic in the worker.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrivialFile {
    trivial: TrivialSpec,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrivialSpec {
    name: String,
    jobs: u64,
    #[serde(default)]
    work_ms: u64,
    #[serde(default)]
    fail: Vec<u64>,
    #[serde(default)]
    panic: Vec<u64>,
}

fn parse_trivial(spec: &StoredSpec) -> Result<TrivialSpec, AppError> {
    let file: TrivialFile = match spec.format {
        SpecFormat::Json => serde_json::from_str(&spec.spec).map_err(|e| e.to_string()),
        SpecFormat::Yaml => serde_saphyr::from_str(&spec.spec).map_err(|e| e.to_string()),
    }
    .map_err(|e| AppError::Invalid {
        field: Some("trivial".into()),
        message: format!("trivial: {e}"),
    })?;
    Ok(file.trivial)
}

pub(crate) fn plan(stored: &StoredSpec) -> Result<Planned, AppError> {
    let spec = parse_trivial(stored)?;
    if !(1..=TRIVIAL_JOBS_MAX).contains(&spec.jobs) {
        return Err(AppError::invalid(
            "trivial.jobs",
            format!(
                "trivial.jobs = {} is outside the allowed range 1..={TRIVIAL_JOBS_MAX}",
                spec.jobs
            ),
        ));
    }
    if spec.work_ms > TRIVIAL_WORK_MS_MAX {
        return Err(AppError::invalid(
            "trivial.work_ms",
            format!(
                "trivial.work_ms = {} is outside the allowed range 0..={TRIVIAL_WORK_MS_MAX}",
                spec.work_ms
            ),
        ));
    }
    for (field, list) in [("trivial.fail", &spec.fail), ("trivial.panic", &spec.panic)] {
        if list.len() > 10_000 {
            return Err(AppError::invalid(
                field,
                format!("{} entries; at most 10000", list.len()),
            ));
        }
    }
    let jobs = (0..spec.jobs)
        .map(|index| NewJob {
            kind: JobKind::Trivial,
            key: format!("trivial-{index}-{}", spec.work_ms),
            payload: serde_json::to_string(&TrivialJob {
                index,
                work_ms: spec.work_ms,
                fail: spec.fail.contains(&index),
                panic: spec.panic.contains(&index),
            })
            .unwrap_or_default(),
            work: 1,
        })
        .collect();
    Ok(Planned {
        name: spec.name,
        kind: JobKind::Trivial,
        jobs,
        work: 0,
        domain: Arc::new(Trivial),
    })
}

/// The trivial kind's domain: nothing to parse.
#[derive(Debug)]
pub struct Trivial;

impl JobDomain for Trivial {
    fn kind(&self) -> JobKind {
        JobKind::Trivial
    }

    fn check_result(
        &self,
        key: &str,
        payload: &str,
        result: &serde_json::Value,
    ) -> Result<String, AppError> {
        let bad = |m: String| AppError::BadRequest(format!("result of a `trivial` job: {m}"));
        let job: TrivialJob = serde_json::from_str(payload)
            .map_err(|e| AppError::Internal(format!("stored payload of {key}: {e}")))?;
        let r = TrivialResult::deserialize(result).map_err(|e| bad(e.to_string()))?;
        if r.index != job.index || r.value != job.index.wrapping_mul(job.index) {
            return Err(bad(format!(
                "index {} value {} do not answer job {} (index², {})",
                r.index,
                r.value,
                job.index,
                job.index.wrapping_mul(job.index)
            )));
        }
        serde_json::to_string(&r).map_err(|e| AppError::Internal(e.to_string()))
    }

    fn assemble(&self, done: &[DoneJob]) -> Result<Assembled, AppError> {
        assemble(done)
    }

    fn summary_so_far(&self, _done: &[DoneJob]) -> Result<SummarySoFar, AppError> {
        Ok(SummarySoFar {
            complete: true,
            cells: Vec::new(),
            pending: Vec::new(),
        })
    }
}

fn assemble(done: &[DoneJob]) -> Result<Assembled, AppError> {
    let mut csv = String::from("index,value\n");
    let mut sum: u128 = 0;
    for job in done {
        let TrivialResult { index, value } = serde_json::from_str(&job.result)
            .map_err(|e| AppError::Internal(format!("stored result of {}: {e}", job.key)))?;
        sum += u128::from(value);
        csv.push_str(&format!("{index},{value}\n"));
    }
    let summary = serde_json::json!({ "jobs_done": done.len(), "sum_of_values": sum.to_string() });
    let files = vec![
        (
            "summary.json".to_owned(),
            format!("{summary:#}\n").into_bytes(),
        ),
        ("results.csv".to_owned(), csv.clone().into_bytes()),
    ];
    Ok(Assembled {
        summary,
        variations: Vec::new(),
        results_csv: csv,
        figures: Vec::new(),
        files,
    })
}
