//! The `campaign` job kind: one unit of a phevlab campaign's distinct work, run by
//! `shared::campaign::execute` against the campaign's spec.

use shared::protocol::queue::LeasedJob;

use crate::execute::{JobError, SpecText};

pub fn run(_job: &LeasedJob, _spec: Option<&SpecText>) -> Result<serde_json::Value, JobError> {
    Err(JobError::Permanent(
        "this worker was built without the campaign domain".to_owned(),
    ))
}
