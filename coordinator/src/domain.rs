//! The campaign domain behind the queue: a phevlab campaign spec is planned by
//! `shared::campaign` into its distinct work (one job per `JobSpec`, keyed by its content key),
//! and the finished jobs are assembled by the same `Campaign::assemble` and written by the same
//! `Outputs::write` as the in-process run, so the files served are the files `phevlab run` writes.
//!
//! A campaign's named files (`vehicle`, `week.routes`, the routes and maps those name) come from
//! the files sent with it (`phevlab_model::files::Bundle`), by logical path relative to its `source`'s
//! folder: nothing here opens a path a client wrote, and a file edited after submission changes
//! nothing. A spec naming only built-in inputs needs no files.

use phevlab_campaign::{Campaign, CampaignError, JobResult, JobSpec, PlanBudget, SummarySoFar};
use phevlab_model::files::Bundle;
use serde::Deserialize as _;

use std::sync::Arc;

use phevlab_protocol::queue::JobKind;

use crate::error::AppError;
use crate::kind::{Assembled, JobDomain, PlanLimits, Planned, CAMPAIGN_JOBS_MAX};
use crate::store::{DoneJob, NewJob, StoredSpec};

/// A phevlab campaign as the coordinator keeps it: parsed once, at submission.
#[derive(Debug)]
pub struct CampaignDomain(pub Arc<Campaign>);

impl JobDomain for CampaignDomain {
    fn kind(&self) -> JobKind {
        JobKind::Campaign
    }

    fn check_result(
        &self,
        key: &str,
        payload: &str,
        result: &serde_json::Value,
    ) -> Result<String, AppError> {
        check_result(&self.0, key, payload, result).map_err(|m| match m {
            AppError::BadRequest(m) => {
                AppError::BadRequest(format!("result of a `campaign` job: {m}"))
            }
            other => other,
        })
    }

    fn assemble(&self, done: &[DoneJob]) -> Result<Assembled, AppError> {
        assemble(&self.0, done)
    }

    fn summary_so_far(&self, done: &[DoneJob]) -> Result<SummarySoFar, AppError> {
        summary_so_far(&self.0, done)
    }
}

pub(crate) fn to_app_error(e: CampaignError) -> AppError {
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

/// The campaign of a submission, built from its text and its files only, within `budget`.
pub fn campaign(spec: &StoredSpec, budget: &PlanBudget) -> Result<Campaign, AppError> {
    let files = Bundle::new(spec.files.clone());
    Campaign::from_yaml_budgeted(&spec.spec, &spec.source, &files, budget).map_err(to_app_error)
}

/// The grid's fields a job's memory and work grow with, and their values, for messages.
fn grid_fields(campaign: &Campaign) -> String {
    let g = campaign.scenario.grid();
    format!(
        "grid.ds_m = {} m, grid.soc: {} nodes, grid.speed: {} nodes, grid.accel: {} values, \
         grid.engine_power.points = {}",
        g.ds_m,
        g.grid.soc.n,
        g.grid.speed_mps.len(),
        g.grid.accel_mps2.len(),
        g.grid.engine_power_w.len()
    )
}

pub fn plan(
    spec: &StoredSpec,
    limits: &PlanLimits,
    budget: &PlanBudget,
) -> Result<Planned, AppError> {
    let campaign = campaign(spec, budget)?;
    let planned = campaign
        .plan_budgeted(
            &std::collections::HashSet::new(),
            campaign.file.max_job_percent,
            budget,
        )
        .map_err(to_app_error)?;
    if planned.len() > CAMPAIGN_JOBS_MAX {
        return Err(AppError::invalid(
            "charging",
            format!(
                "the campaign plans {} jobs; at most {CAMPAIGN_JOBS_MAX} (fewer variations or routes)",
                planned.len()
            ),
        ));
    }
    let mut work = 0u64;
    let mut largest: Option<(u64, &phevlab_campaign::JobSpec)> = None;
    for job in &planned {
        let needs = campaign.resources(job);
        work = work.saturating_add(needs.work);
        if largest.is_none_or(|(bytes, _)| needs.memory_bytes > bytes) {
            largest = Some((needs.memory_bytes, job));
        }
    }
    if work > limits.max_work {
        return Err(AppError::invalid(
            "grid",
            format!(
                "the campaign plans {work:.3e} kernel evaluations (every state × control pair of \
                 every backward stage, and the forward passes, weighted as measured: about {:.1} \
                 CPU-hours); this coordinator allows at most {:.3e} per campaign (--max-work). It \
                 grows with {} and with the days and variations: coarsen the grid or plan less, \
                 or ask the operator for a larger --max-work",
                work as f64 * NS_PER_EVALUATION / 3.6e12,
                limits.max_work as f64,
                grid_fields(&campaign)
            ),
        ));
    }
    if let Some((bytes, job)) = largest {
        if bytes > limits.max_job_bytes {
            let mib = |b: u64| b.div_ceil(1 << 20);
            return Err(AppError::invalid(
                "grid",
                format!(
                    "its largest job ({} regions, {} backward stages) needs {} MiB; this \
                     coordinator allows {} MiB per job (--max-job-mib). A job's memory grows with \
                     the states of a stage and the stages of its longest pass ({}); coarsen the \
                     grid or plan shorter weeks",
                    job.regions.len(),
                    job.backward_stages,
                    mib(bytes),
                    mib(limits.max_job_bytes),
                    grid_fields(&campaign)
                ),
            ));
        }
    }
    let jobs = planned
        .into_iter()
        .map(|job| {
            Ok(NewJob {
                kind: JobKind::Campaign,
                key: job.key.clone(),
                work: job.work(),
                payload: serde_json::to_string(&job)
                    .map_err(|e| AppError::Internal(format!("job spec: {e}")))?,
            })
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    Ok(Planned {
        name: campaign.file.name.clone(),
        kind: JobKind::Campaign,
        jobs,
        work,
        domain: Arc::new(CampaignDomain(Arc::new(campaign))),
    })
}

/// Nanoseconds one kernel evaluation takes on one core of the 2-core machine the weights were
/// measured on (0.4-1.3 ns over eleven grids): for the hours a refusal names.
pub const NS_PER_EVALUATION: f64 = 1.0;

/// A campaign job's result must answer this job (`Campaign::check_result`: its key, its
/// regions in order, one leg per route with the route's length, SoC within the grid, energies
/// and times finite and physically possible); what is stored is the result re-encoded from its
/// type, so nothing a worker added travels on.
fn check_result(
    campaign: &Campaign,
    key: &str,
    payload: &str,
    result: &serde_json::Value,
) -> Result<String, AppError> {
    let bad = AppError::BadRequest;
    let job: JobSpec = serde_json::from_str(payload)
        .map_err(|e| AppError::Internal(format!("stored payload of {key}: {e}")))?;
    let r = JobResult::deserialize(result).map_err(|e| bad(e.to_string()))?;
    campaign.check_result(&job, &r).map_err(bad)?;
    serde_json::to_string(&r).map_err(|e| AppError::Internal(format!("result of {key}: {e}")))
}

/// The finished jobs' specs and results, decoded from their stored JSON and checked again
/// against the campaign (a database written by an older coordinator may hold what this one
/// would refuse): assembly then never meets a result that does not fit its job, and a fault
/// names the job.
fn job_results(
    campaign: &Campaign,
    done: &[DoneJob],
) -> Result<Vec<(JobSpec, JobResult)>, AppError> {
    done.iter()
        .map(|d| {
            let stored = |m: String| {
                AppError::Internal(format!(
                    "the stored result of job {} (seq {}) does not fit its job: {m}",
                    d.key, d.seq
                ))
            };
            let job: JobSpec =
                serde_json::from_str(&d.payload).map_err(|e| stored(format!("payload: {e}")))?;
            let result: JobResult =
                serde_json::from_str(&d.result).map_err(|e| stored(e.to_string()))?;
            campaign.check_result(&job, &result).map_err(stored)?;
            Ok((job, result))
        })
        .collect()
}

/// The summary's cells whose weeks the finished jobs cover (the dashboard's table while a
/// campaign runs; each cell equals its cell in `summary.json`).
fn summary_so_far(campaign: &Campaign, done: &[DoneJob]) -> Result<SummarySoFar, AppError> {
    Ok(campaign.summary_so_far(&job_results(campaign, done)?))
}

fn assemble(campaign: &Campaign, done: &[DoneJob]) -> Result<Assembled, AppError> {
    let pairs = job_results(campaign, done)?;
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
