//! What planning a campaign may spend. Reading a week, drawing its variations and planning its
//! jobs are bounded twice: by size limits checked before anything of that size is allocated
//! (trips, stages, segments, variations, regions: the constants here), and by a time budget and
//! a cancel flag checked inside every loop whose length a spec sets, so a coordinator stops
//! planning when its `--max-plan-s` is spent or the client that asked has gone away.
//!
//! The command line plans with [`PlanBudget::unlimited`] (a user's own machine, a user's own
//! wait); the size limits hold everywhere.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::CampaignError;

/// Most trips (route occurrences) one week may list: a representative week has 36, a busy
/// driver's fortnight a few hundred.
pub const MAX_WEEK_TRIPS: usize = 2_000;

/// Most stages the week's course may have once cut at the grid's `ds_m` (10,000 km at 10 m):
/// the solver's own limit, checked here from the routes' lengths before the course is cut.
pub const MAX_COURSE_STAGES: u64 = crate::dp::problem::MAX_STAGES as u64;

/// Most speed-limit segments, stops and grade points the week's routes hold together (each trip
/// counts its route's), so the week's concatenation is never larger.
pub const MAX_WEEK_POINTS: usize = 5_000_000;

/// Most charges drawn over all variations together (each variation holds its charges).
pub const MAX_CHARGES_DRAWN: u64 = 20_000_000;

/// Most distinct regions (start, end) a campaign may need; each becomes a result to store.
pub const MAX_REGIONS: usize = 200_000;

/// A deadline and a cancel flag for one planning.
#[derive(Debug, Clone, Default)]
pub struct PlanBudget {
    deadline: Option<(Instant, Duration)>,
    cancelled: Option<Arc<AtomicBool>>,
}

impl PlanBudget {
    /// No deadline, no cancel flag: the command line's.
    pub fn unlimited() -> PlanBudget {
        PlanBudget::default()
    }

    /// Stops after `limit` from now, or as soon as `cancelled` holds true.
    pub fn new(limit: Duration, cancelled: Arc<AtomicBool>) -> PlanBudget {
        PlanBudget {
            deadline: Some((Instant::now() + limit, limit)),
            cancelled: Some(cancelled),
        }
    }

    /// `Ok` while the budget lasts; otherwise the 422 of `field` (the part of the spec whose
    /// size made planning long) saying what was being done.
    pub fn check(&self, file: &str, field: &str, during: &str) -> Result<(), CampaignError> {
        if self
            .cancelled
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
        {
            return Err(CampaignError::Invalid {
                file: file.to_owned(),
                field: field.to_owned(),
                message: format!("planning cancelled while {during}: the client went away"),
            });
        }
        match self.deadline {
            Some((at, limit)) if Instant::now() >= at => Err(CampaignError::Invalid {
                file: file.to_owned(),
                field: field.to_owned(),
                message: format!(
                    "planning stopped while {during}: it took this coordinator's whole planning \
                     budget of {:.0} s (--max-plan-s); plan a smaller week, fewer variations or \
                     a coarser grid, or ask the operator for a larger budget",
                    limit.as_secs_f64()
                ),
            }),
            _ => Ok(()),
        }
    }
}

/// The 422 of a size limit: `field` has `count` of `what`, at most `max`.
pub(super) fn too_many(
    file: &str,
    field: &str,
    count: impl std::fmt::Display,
    max: impl std::fmt::Display,
    what: &str,
) -> CampaignError {
    CampaignError::Invalid {
        file: file.to_owned(),
        field: field.to_owned(),
        message: format!("{count} {what}; a campaign may have at most {max}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_budget_runs_out_at_its_deadline_or_when_cancelled_and_names_the_field() {
        assert!(PlanBudget::unlimited().check("f", "week", "x").is_ok());
        let flag = Arc::new(AtomicBool::new(false));
        let budget = PlanBudget::new(Duration::from_secs(60), Arc::clone(&flag));
        assert!(budget.check("f", "week", "reading").is_ok());
        flag.store(true, Ordering::Relaxed);
        let err = budget.check("f", "week", "reading").unwrap_err();
        assert!(err.to_string().contains("client went away"), "{err}");
        let spent = PlanBudget::new(Duration::ZERO, Arc::new(AtomicBool::new(false)));
        let err = spent.check("f", "charging", "drawing").unwrap_err();
        assert!(
            matches!(&err, CampaignError::Invalid { field, message, .. }
                if field == "charging" && message.contains("--max-plan-s")),
            "{err}"
        );
    }
}
