//! The campaign domain behind the queue: phevlab campaign specs planned into jobs by
//! `shared::campaign`, and their finished jobs assembled into the campaign outputs.

use crate::error::AppError;
use crate::plan::{Assembled, Planned};
use crate::store::DoneJob;

/// The job kind of a phevlab campaign job.
pub const CAMPAIGN_KIND: &str = "campaign";

pub fn plan(_spec: &str) -> Result<Planned, AppError> {
    Err(AppError::Invalid(
        "not a trivial spec, and this build has no campaign domain yet".to_owned(),
    ))
}

pub fn assemble(_spec: &str, _done: &[DoneJob]) -> Result<Assembled, AppError> {
    Err(AppError::Invalid(
        "not a trivial spec, and this build has no campaign domain yet".to_owned(),
    ))
}
