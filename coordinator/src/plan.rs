//! From a posted spec to queue jobs, and from finished jobs back to what users query. A spec is
//! checked in two steps so the status says which fault it is: text that is not YAML/JSON at all
//! is `Malformed` (400, with line and column); a document with an unknown field or a value out of
//! range is `Invalid` (422, naming the field path and the allowed range).
//!
//! Two kinds of spec: a phevlab campaign (the campaign domain of `shared::campaign`), and the
//! `trivial:` spec, whose jobs do no physics (the queue's load test and fault tests use it).

use std::sync::Arc;
use std::time::Duration;

use serde::de::IgnoredAny;
use serde::Deserialize;

use phevlab_campaign::{Campaign, PlanBudget};

pub use phevlab_protocol::queue::SpecFormat;
use phevlab_protocol::queue::{TrivialJob, TrivialResult};

use crate::error::AppError;
use crate::store::{DoneJob, NewJob, StoredSpec};

/// The job kind of a trivial spec.
pub const TRIVIAL_KIND: &str = "trivial";

/// Allowed ranges of the trivial spec.
const TRIVIAL_JOBS_MAX: u64 = 1_000_000;
const TRIVIAL_WORK_MS_MAX: u64 = 600_000;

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

/// What a submission is, parsed once: the coordinator keeps it per campaign (reads, result
/// checks and assembly never parse a spec again).
#[derive(Debug)]
pub enum Domain {
    /// A `trivial:` spec (jobs that sleep and square a number).
    Trivial,
    Campaign(Arc<Campaign>),
}

/// A planned campaign.
#[derive(Debug)]
pub struct Planned {
    pub name: String,
    pub jobs: Vec<NewJob>,
    /// Kernel evaluations planned (0 for trivial specs).
    pub work: u64,
    /// The parsed campaign (none for trivial specs).
    pub campaign: Option<Arc<Campaign>>,
}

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

/// Which kind of spec a document is: only the key matters here, every other field is left to
/// the typed parse (a non-mapping document is neither, and the typed parse says why).
#[derive(Debug, Deserialize)]
struct Probe {
    #[serde(default)]
    trivial: Option<IgnoredAny>,
}

/// Checks the syntax alone (400 with the position when it is not YAML/JSON at all); values are
/// not interpreted, so `1e999` or `.nan` reach the typed parse, which names their field (422).
fn check_syntax(spec: &str, format: SpecFormat) -> Result<bool, AppError> {
    match format {
        SpecFormat::Json => {
            serde_json::from_str::<IgnoredAny>(spec).map_err(|e| AppError::Malformed {
                message: format!("malformed JSON: {e}"),
                line: Some(e.line() as u64),
                column: Some(e.column() as u64),
            })?;
            Ok(serde_json::from_str::<Probe>(spec).is_ok_and(|p| p.trivial.is_some()))
        }
        SpecFormat::Yaml => {
            // Values are the typed parse's business: a non-finite float is syntax here.
            let mut options = serde_saphyr::Options::default();
            options.non_finite_float_policy = serde_saphyr::NonFiniteFloatPolicy::PassThrough;
            serde_saphyr::from_str_with_options::<IgnoredAny>(spec, options).map_err(|e| {
                let message = e.to_string();
                let (line, column) = yaml_position(&message).unzip();
                AppError::Malformed {
                    message: format!("malformed YAML: {message}"),
                    line,
                    column,
                }
            })?;
            Ok(serde_saphyr::from_str::<Probe>(spec).is_ok_and(|p| p.trivial.is_some()))
        }
    }
}

/// (line, column) of the first `line L column C` in a YAML error message.
fn yaml_position(message: &str) -> Option<(u64, u64)> {
    let start = message.find("line ")? + 5;
    let rest = &message[start..];
    let line_len = rest.chars().take_while(char::is_ascii_digit).count();
    let after = rest[line_len..].strip_prefix(" column ")?;
    let column_len = after.chars().take_while(char::is_ascii_digit).count();
    Some((
        rest[..line_len].parse().ok()?,
        after[..column_len].parse().ok()?,
    ))
}

/// Expands a submission into its jobs within `budget`; the files it names come from the
/// submission alone.
pub fn plan(
    spec: &StoredSpec,
    limits: &PlanLimits,
    budget: &PlanBudget,
) -> Result<Planned, AppError> {
    if check_syntax(&spec.spec, spec.format)? {
        if !limits.test_jobs {
            return Err(AppError::invalid(
                "trivial",
                "the `trivial` test job kind is disabled on this coordinator (it is enabled \
                 only by `phevlab serve --test-jobs`)",
            ));
        }
        return plan_trivial(spec);
    }
    crate::domain::plan(spec, limits, budget)
}

/// What a stored submission is (parsed again within `budget`: a campaign the cache lost).
pub fn domain_of(spec: &StoredSpec, budget: &PlanBudget) -> Result<Domain, AppError> {
    if check_syntax(&spec.spec, spec.format)? {
        return Ok(Domain::Trivial);
    }
    Ok(Domain::Campaign(Arc::new(crate::domain::campaign(
        spec, budget,
    )?)))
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

fn plan_trivial(stored: &StoredSpec) -> Result<Planned, AppError> {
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
            kind: TRIVIAL_KIND.to_owned(),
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
        jobs,
        work: 0,
        campaign: None,
    })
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

/// Assembles what the finished jobs of a submission give.
pub fn assemble(domain: &Domain, done: &[DoneJob]) -> Result<Assembled, AppError> {
    match domain {
        Domain::Trivial => assemble_trivial(done),
        Domain::Campaign(c) => crate::domain::assemble(c, done),
    }
}

/// The summary's cells known so far from the finished jobs (a trivial spec has none).
pub fn summary_so_far(
    domain: &Domain,
    done: &[DoneJob],
) -> Result<phevlab_protocol::campaign::SummarySoFar, AppError> {
    match domain {
        Domain::Trivial => Ok(phevlab_protocol::campaign::SummarySoFar {
            complete: true,
            cells: Vec::new(),
            pending: Vec::new(),
        }),
        Domain::Campaign(c) => crate::domain::summary_so_far(c, done),
    }
}

/// Checks a completion's result against its job before anything is stored: the result must
/// be what the job's kind returns, for this very job (400 otherwise). Returns the JSON to
/// store: the result re-encoded from its type.
pub fn check_result(
    domain: &Domain,
    kind: &str,
    key: &str,
    payload: &str,
    result: &serde_json::Value,
) -> Result<String, AppError> {
    let bad = |m: String| AppError::BadRequest(format!("result of a `{kind}` job: {m}"));
    match (kind, domain) {
        (TRIVIAL_KIND, _) => {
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
        (crate::domain::CAMPAIGN_KIND, Domain::Campaign(campaign)) => {
            crate::domain::check_result(campaign, key, payload, result).map_err(|m| match m {
                AppError::BadRequest(m) => bad(m),
                other => other,
            })
        }
        (other, _) => Err(AppError::Internal(format!(
            "job {key} has kind `{other}`, which its campaign does not plan"
        ))),
    }
}

fn assemble_trivial(done: &[DoneJob]) -> Result<Assembled, AppError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn stored(spec: &str, format: SpecFormat) -> StoredSpec {
        StoredSpec {
            spec: spec.to_owned(),
            format,
            source: "t.yaml".to_owned(),
            files: Default::default(),
        }
    }

    fn testing() -> PlanLimits {
        PlanLimits {
            test_jobs: true,
            ..PlanLimits::default()
        }
    }

    #[test]
    fn broken_yaml_is_malformed_with_its_position() {
        let err = plan(
            &stored("trivial:\n  name: [unclosed\n  jobs: 3\n", SpecFormat::Yaml),
            &testing(),
            &PlanBudget::unlimited(),
        )
        .unwrap_err();
        let AppError::Malformed { line, column, .. } = err else {
            panic!("expected Malformed, got {err:?}");
        };
        assert!(line.is_some() && column.is_some(), "{line:?} {column:?}");
    }

    #[test]
    fn an_unknown_field_or_a_range_is_invalid_naming_it() {
        let err = plan(
            &stored(
                "trivial:\n  name: x\n  jobs: 3\n  colour: red\n",
                SpecFormat::Yaml,
            ),
            &testing(),
            &PlanBudget::unlimited(),
        )
        .unwrap_err();
        assert!(
            matches!(&err, AppError::Invalid { message, .. } if message.contains("colour")),
            "{err:?}"
        );
        let err = plan(
            &stored("trivial:\n  name: x\n  jobs: 0\n", SpecFormat::Yaml),
            &testing(),
            &PlanBudget::unlimited(),
        )
        .unwrap_err();
        assert!(
            matches!(&err, AppError::Invalid { field: Some(f), message } if f == "trivial.jobs" && message.contains("1..=")),
            "{err:?}"
        );
    }

    #[test]
    fn a_trivial_spec_gives_one_job_per_index_only_when_test_jobs_are_on() {
        let spec = stored(
            r#"{"trivial": {"name": "t", "jobs": 4, "fail": [2]}}"#,
            SpecFormat::Json,
        );
        let planned = plan(&spec, &testing(), &PlanBudget::unlimited()).unwrap();
        assert_eq!(planned.jobs.len(), 4);
        assert!(planned.jobs[2].payload.contains("\"fail\":true"));
        let err = plan(&spec, &PlanLimits::default(), &PlanBudget::unlimited()).unwrap_err();
        assert!(
            matches!(&err, AppError::Invalid { field: Some(f), .. } if f == "trivial"),
            "{err:?}"
        );
    }

    #[test]
    fn numbers_no_float_holds_reach_the_typed_parse_and_name_their_field() {
        for value in [
            "1e999",
            "-1e999",
            ".nan",
            ".inf",
            "2^64",
            "18446744073709551616",
        ] {
            let text = format!("name: x\ngamma: {value}\nweek: {{routes: representative, days: 1}}\ncharging: {{seed: 1, extended: {{frequencies: [1, 1], variations: 1}}}}\n");
            let err = plan(
                &stored(&text, SpecFormat::Yaml),
                &PlanLimits::default(),
                &PlanBudget::unlimited(),
            )
            .unwrap_err();
            assert!(
                matches!(&err, AppError::Invalid { .. }),
                "gamma: {value}: expected 422, got {err:?}"
            );
            assert!(err.to_string().contains("gamma"), "gamma: {value}: {err}");
        }
    }

    #[test]
    fn a_garbage_result_is_refused_for_its_kind() {
        let payload = r#"{"index": 3, "work_ms": 0, "fail": false}"#;
        assert!(check_result(
            &Domain::Trivial,
            TRIVIAL_KIND,
            "k",
            payload,
            &serde_json::json!({"index": 3, "value": 9})
        )
        .is_ok());
        for bad in [
            serde_json::json!({"garbage": true}),
            serde_json::json!({"index": 3, "value": 10}),
            serde_json::json!(null),
        ] {
            let err = check_result(&Domain::Trivial, TRIVIAL_KIND, "k", payload, &bad).unwrap_err();
            assert!(matches!(err, AppError::BadRequest(_)), "{bad}: {err:?}");
        }
    }
}
