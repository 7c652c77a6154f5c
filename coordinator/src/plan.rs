//! From a posted spec to queue jobs, and from finished jobs back to what users query. A spec is
//! checked in two steps so the status says which fault it is: text that is not YAML/JSON at all
//! is `Malformed` (400, with line and column); a document with an unknown field or a value out of
//! range is `Invalid` (422, naming the field path and the allowed range).
//!
//! Two kinds of spec (`JobKind`): a phevlab campaign (`domain`, on `phevlab_campaign`) and the
//! `trivial:` spec, whose jobs do no physics (`trivial`: the queue's load and fault tests). The
//! kind is decided here once, at submission, and stored with the campaign; each kind implements
//! `kind::JobDomain`, so nothing downstream asks again.

use std::sync::Arc;

use serde::de::IgnoredAny;
use serde::Deserialize;

use phevlab_campaign::PlanBudget;

use phevlab_protocol::queue::JobKind;
pub use phevlab_protocol::queue::SpecFormat;

use crate::error::AppError;
pub use crate::kind::{
    Assembled, JobDomain, PlanLimits, Planned, CAMPAIGN_JOBS_MAX, DEFAULT_MAX_JOB_BYTES,
    DEFAULT_MAX_WORK, DEFAULT_PLAN_TIME,
};
use crate::store::StoredSpec;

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
    match kind_of(spec)? {
        JobKind::Trivial if !limits.test_jobs => Err(AppError::invalid(
            "trivial",
            "the `trivial` test job kind is disabled on this coordinator (it is enabled \
             only by `phevlab serve --test-jobs`)",
        )),
        JobKind::Trivial => crate::trivial::plan(spec),
        JobKind::Campaign => crate::domain::plan(spec, limits, budget),
    }
}

/// The kind of a spec: a `trivial:` document, or a campaign (syntax checked first: 400 with the
/// position when it is not YAML/JSON at all).
pub fn kind_of(spec: &StoredSpec) -> Result<JobKind, AppError> {
    Ok(if check_syntax(&spec.spec, spec.format)? {
        JobKind::Trivial
    } else {
        JobKind::Campaign
    })
}

/// A stored submission of a known kind, parsed again within `budget` (a campaign the
/// coordinator's cache lost).
pub fn domain_of(
    kind: JobKind,
    spec: &StoredSpec,
    budget: &PlanBudget,
) -> Result<Arc<dyn JobDomain>, AppError> {
    Ok(match kind {
        JobKind::Trivial => Arc::new(crate::trivial::Trivial),
        JobKind::Campaign => Arc::new(crate::domain::CampaignDomain(Arc::new(
            crate::domain::campaign(spec, budget)?,
        ))),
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
        let trivial = crate::trivial::Trivial;
        assert!(trivial
            .check_result("k", payload, &serde_json::json!({"index": 3, "value": 9}))
            .is_ok());
        for bad in [
            serde_json::json!({"garbage": true}),
            serde_json::json!({"index": 3, "value": 10}),
            serde_json::json!(null),
        ] {
            let err = trivial.check_result("k", payload, &bad).unwrap_err();
            assert!(matches!(err, AppError::BadRequest(_)), "{bad}: {err:?}");
        }
    }
}
