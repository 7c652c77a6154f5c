//! From a posted spec to queue jobs, and from finished jobs back to what users query. A spec is
//! checked in two steps so the status says which fault it is: text that is not YAML/JSON at all
//! is `Malformed` (400, with line and column); a document with an unknown field or a value out of
//! range is `Invalid` (422, naming the field path and the allowed range).
//!
//! Two kinds of spec: a phevlab campaign (the campaign domain of `shared::campaign`), and the
//! `trivial:` spec, whose jobs do no physics (the queue's load test and fault tests use it).

use serde::Deserialize;

use shared::protocol::queue::{TrivialJob, TrivialResult};

use crate::error::AppError;
use crate::store::{DoneJob, NewJob};

/// The job kind of a trivial spec.
pub const TRIVIAL_KIND: &str = "trivial";

/// Allowed ranges of the trivial spec.
const TRIVIAL_JOBS_MAX: u64 = 1_000_000;
const TRIVIAL_WORK_MS_MAX: u64 = 600_000;

/// A planned campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub name: String,
    pub jobs: Vec<NewJob>,
}

/// How the body was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecFormat {
    Yaml,
    Json,
}

/// `trivial: {name, jobs, work_ms, fail}`: `jobs` jobs numbered from 0, each sleeping `work_ms`
/// and answering its number squared; the numbers in `fail` fail permanently with a reason.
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
}

/// Parses a spec into a generic document first: only real syntax faults are `Malformed`.
fn parse_document(spec: &str, format: SpecFormat) -> Result<serde_json::Value, AppError> {
    match format {
        SpecFormat::Json => serde_json::from_str(spec).map_err(|e| AppError::Malformed {
            message: format!("malformed JSON: {e}"),
            line: Some(e.line() as u64),
            column: Some(e.column() as u64),
        }),
        SpecFormat::Yaml => serde_saphyr::from_str(spec).map_err(|e| {
            let message = e.to_string();
            let (line, column) = yaml_position(&message).unzip();
            AppError::Malformed {
                message: format!("malformed YAML: {message}"),
                line,
                column,
            }
        }),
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

/// Expands a spec into its jobs; `source` is the file name its relative paths resolve against.
pub fn plan(spec: &str, format: SpecFormat, source: &str) -> Result<Planned, AppError> {
    let document = parse_document(spec, format)?;
    if document.get("trivial").is_some() {
        return plan_trivial(document);
    }
    crate::domain::plan(spec, source)
}

fn plan_trivial(document: serde_json::Value) -> Result<Planned, AppError> {
    let file: TrivialFile =
        serde_json::from_value(document).map_err(|e| AppError::Invalid(format!("trivial: {e}")))?;
    let spec = file.trivial;
    if !(1..=TRIVIAL_JOBS_MAX).contains(&spec.jobs) {
        return Err(AppError::Invalid(format!(
            "trivial.jobs = {} is outside the allowed range 1..={TRIVIAL_JOBS_MAX}",
            spec.jobs
        )));
    }
    if spec.work_ms > TRIVIAL_WORK_MS_MAX {
        return Err(AppError::Invalid(format!(
            "trivial.work_ms = {} is outside the allowed range 0..={TRIVIAL_WORK_MS_MAX}",
            spec.work_ms
        )));
    }
    let jobs = (0..spec.jobs)
        .map(|index| NewJob {
            kind: TRIVIAL_KIND.to_owned(),
            key: format!("trivial-{index}-{}", spec.work_ms),
            payload: serde_json::to_string(&TrivialJob {
                index,
                work_ms: spec.work_ms,
                fail: spec.fail.contains(&index),
            })
            .unwrap_or_default(),
        })
        .collect();
    Ok(Planned {
        name: spec.name,
        jobs,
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

/// Assembles what the finished jobs of a spec give.
pub fn assemble(spec: &str, source: &str, done: &[DoneJob]) -> Result<Assembled, AppError> {
    let format = if spec.trim_start().starts_with('{') {
        SpecFormat::Json
    } else {
        SpecFormat::Yaml
    };
    let document = parse_document(spec, format)?;
    if document.get("trivial").is_some() {
        return assemble_trivial(done);
    }
    crate::domain::assemble(spec, source, done)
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

    #[test]
    fn broken_yaml_is_malformed_with_its_position() {
        let err = plan(
            "trivial:\n  name: [unclosed\n  jobs: 3\n",
            SpecFormat::Yaml,
            "t.yaml",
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
            "trivial:\n  name: x\n  jobs: 3\n  colour: red\n",
            SpecFormat::Yaml,
            "t.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(&err, AppError::Invalid(m) if m.contains("colour")),
            "{err:?}"
        );
        let err = plan(
            "trivial:\n  name: x\n  jobs: 0\n",
            SpecFormat::Yaml,
            "t.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(&err, AppError::Invalid(m) if m.contains("trivial.jobs") && m.contains("1..=")),
            "{err:?}"
        );
    }

    #[test]
    fn a_trivial_spec_gives_one_job_per_index() {
        let planned = plan(
            r#"{"trivial": {"name": "t", "jobs": 4, "fail": [2]}}"#,
            SpecFormat::Json,
            "t.yaml",
        )
        .unwrap();
        assert_eq!(planned.jobs.len(), 4);
        assert!(planned.jobs[2].payload.contains("\"fail\":true"));
    }
}
