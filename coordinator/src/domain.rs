//! The campaign domain behind the queue: a phevlab campaign spec is planned by
//! `shared::campaign` into its distinct work (one job per `JobSpec`, keyed by its content key),
//! and the finished jobs are assembled by the same `Campaign::assemble` and written by the same
//! `Outputs::write` as the in-process run, so the files served are the files `phevlab run` writes.
//!
//! A campaign's named files (`vehicle`, `week.routes`, the routes and maps those name) come from
//! the files sent with it (`shared::files::Bundle`), by logical path relative to its `source`'s
//! folder: nothing here opens a path a client wrote, and a file edited after submission changes
//! nothing. A spec naming only built-in inputs needs no files.

use serde::Deserialize as _;
use shared::campaign::{Campaign, CampaignError, JobResult, JobSpec, SummarySoFar};
use shared::files::Bundle;

use crate::error::AppError;
use crate::plan::{Assembled, PlanLimits, Planned, CAMPAIGN_JOBS_MAX};
use crate::store::{DoneJob, NewJob, StoredSpec};

/// The job kind of a phevlab campaign job.
pub const CAMPAIGN_KIND: &str = "campaign";

fn to_app_error(e: CampaignError) -> AppError {
    match e {
        CampaignError::Invalid { ref field, .. } => AppError::Invalid {
            field: Some(field.clone()),
            message: e.to_string(),
        },
        CampaignError::Parse { .. }
        | CampaignError::Io { .. }
        | CampaignError::Infeasible { .. } => AppError::Invalid {
            field: None,
            message: e.to_string(),
        },
        CampaignError::Results(_) => AppError::Conflict(e.to_string()),
        CampaignError::Solve(_) | CampaignError::Write { .. } => AppError::Internal(e.to_string()),
    }
}

/// The campaign of a submission, built from its text and its files only.
pub fn campaign(spec: &StoredSpec) -> Result<Campaign, AppError> {
    let files = Bundle::new(spec.files.clone());
    Campaign::from_yaml_in(&spec.spec, &spec.source, &files).map_err(to_app_error)
}

pub fn plan(spec: &StoredSpec, limits: &PlanLimits) -> Result<Planned, AppError> {
    let campaign = campaign(spec)?;
    let planned = campaign.plan();
    if planned.len() > CAMPAIGN_JOBS_MAX {
        return Err(AppError::invalid(
            "charging",
            format!(
                "the campaign plans {} jobs; at most {CAMPAIGN_JOBS_MAX} (fewer variations or routes)",
                planned.len()
            ),
        ));
    }
    let grid = &campaign.scenario.grid().grid;
    let states = (grid.soc.n as u64).saturating_mul(grid.speed_mps.len() as u64);
    let work = planned.iter().fold(0u64, |sum, job| {
        sum.saturating_add(
            (job.backward_stages.saturating_add(job.forward_stages)).saturating_mul(states),
        )
    });
    if work > limits.max_work {
        return Err(AppError::invalid(
            "grid",
            format!(
                "the campaign plans {work} stage-states (DP stages × SoC × speed nodes); this \
                 coordinator allows at most {} per campaign (a coarser grid, a larger ds_m, fewer \
                 days, or ask the operator for a larger --max-work)",
                limits.max_work
            ),
        ));
    }
    let jobs = planned
        .into_iter()
        .map(|job| {
            Ok(NewJob {
                kind: CAMPAIGN_KIND.to_owned(),
                key: job.key.clone(),
                work: job.work(),
                payload: serde_json::to_string(&job)
                    .map_err(|e| AppError::Internal(format!("job spec: {e}")))?,
            })
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    Ok(Planned {
        name: campaign.file.name.clone(),
        jobs,
        work,
    })
}

/// A campaign job's result must be a `JobResult` for this job: its key, one region result per
/// region in the payload's order with the same keys, every number finite.
pub fn check_result(key: &str, payload: &str, result: &serde_json::Value) -> Result<(), AppError> {
    let bad = AppError::BadRequest;
    let job: JobSpec = serde_json::from_str(payload)
        .map_err(|e| AppError::Internal(format!("stored payload of {key}: {e}")))?;
    let r = JobResult::deserialize(result).map_err(|e| bad(e.to_string()))?;
    if r.key != job.key {
        return Err(bad(format!(
            "key `{}` is not this job's `{}`",
            r.key, job.key
        )));
    }
    if r.regions.len() != job.regions.len() {
        return Err(bad(format!(
            "{} region results for the job's {} regions",
            r.regions.len(),
            job.regions.len()
        )));
    }
    for (i, (got, want)) in r.regions.iter().zip(&job.regions).enumerate() {
        if got.key != want.key || got.start != want.start || got.end != want.end {
            return Err(bad(format!(
                "regions[{i}] answers region {} ({}..{}), the job asked for {} ({}..{})",
                got.key, got.start, got.end, want.key, want.start, want.end
            )));
        }
        let numbers = [
            got.energy_j,
            got.fuel_g,
            got.battery_kwh,
            got.soc_end,
            got.travel_time_s,
            got.distance_m,
            got.cost,
            got.backward_value,
            got.cd_distance_m,
        ];
        if numbers.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("regions[{i}] has a number that is not finite")));
        }
    }
    Ok(())
}

/// The finished jobs' specs and results, decoded from their stored JSON.
fn job_results(done: &[DoneJob]) -> Result<Vec<(JobSpec, JobResult)>, AppError> {
    done.iter()
        .map(|d| {
            let job: JobSpec = serde_json::from_str(&d.payload)
                .map_err(|e| AppError::Internal(format!("stored job {}: {e}", d.key)))?;
            let result: JobResult = serde_json::from_str(&d.result)
                .map_err(|e| AppError::Internal(format!("stored result {}: {e}", d.key)))?;
            Ok((job, result))
        })
        .collect()
}

/// The summary's cells whose weeks the finished jobs cover (the dashboard's table while a
/// campaign runs; each cell equals its cell in `summary.json`).
pub fn summary_so_far(spec: &StoredSpec, done: &[DoneJob]) -> Result<SummarySoFar, AppError> {
    Ok(campaign(spec)?.summary_so_far(&job_results(done)?))
}

pub fn assemble(spec: &StoredSpec, done: &[DoneJob]) -> Result<Assembled, AppError> {
    let campaign = campaign(spec)?;
    let pairs = job_results(done)?;
    let outputs = campaign.assemble(&pairs).map_err(to_app_error)?;
    // The files exactly as the in-process run writes them, assembled in memory.
    let files = outputs.files().map_err(to_app_error);
    let mut files = files?;
    files.sort_by(|a, b| a.0.cmp(&b.0));
    let summary = serde_json::to_value(&outputs.summary)
        .map_err(|e| AppError::Internal(format!("summary: {e}")))?;
    // Variation n of the campaign: the n-th distinct (frequency, variation) of variations.csv.
    let mut order: Vec<(usize, usize)> = Vec::new();
    for v in &outputs.variations {
        if !order.contains(&(v.frequency, v.variation)) {
            order.push((v.frequency, v.variation));
        }
    }
    let variations = order
        .iter()
        .enumerate()
        .map(|(n, &(frequency, variation))| {
            let rows: Vec<_> = outputs
                .variations
                .iter()
                .filter(|v| (v.frequency, v.variation) == (frequency, variation))
                .collect();
            let regions: Vec<_> = outputs
                .regions
                .iter()
                .filter(|r| (r.frequency, r.variation) == (frequency, variation))
                .collect();
            serde_json::json!({
                "index": n,
                "frequency": frequency,
                "variation": variation,
                "modes": rows,
                "regions": regions,
            })
        })
        .collect();
    let results_csv = files
        .iter()
        .find(|(name, _)| name == "variations.csv")
        .map(|(_, bytes)| String::from_utf8_lossy(bytes).into_owned())
        .unwrap_or_default();
    let figures = outputs
        .figures
        .iter()
        .map(|f| (format!("{}.svg", f.name), f.svg.clone()))
        .collect();
    Ok(Assembled {
        summary,
        variations,
        results_csv,
        figures,
        files,
    })
}
