//! The campaign domain behind the queue: a phevlab campaign spec is planned by
//! `shared::campaign` into its distinct work (one job per `JobSpec`, keyed by its content key),
//! and the finished jobs are assembled by the same `Campaign::assemble` and written by the same
//! `Outputs::write` as the in-process run, so the files served are the files `phevlab run` writes.
//!
//! Relative paths in a posted spec (`vehicle`, `week.routes`) resolve against the folder of the
//! `source` file name the submitter gave (`?source=`; default `campaign.yaml`, i.e. the working
//! folder), on the coordinator and on every worker; a spec naming only built-in inputs is
//! self-contained.

use shared::campaign::{Campaign, CampaignError, JobResult, JobSpec};

use crate::error::AppError;
use crate::plan::{Assembled, Planned};
use crate::store::{DoneJob, NewJob};

/// The job kind of a phevlab campaign job.
pub const CAMPAIGN_KIND: &str = "campaign";

fn to_app_error(e: CampaignError) -> AppError {
    match e {
        CampaignError::Parse { .. }
        | CampaignError::Invalid { .. }
        | CampaignError::Io { .. }
        | CampaignError::Infeasible { .. } => AppError::Invalid(e.to_string()),
        CampaignError::Results(_) => AppError::Conflict(e.to_string()),
        CampaignError::Solve(_) | CampaignError::Write { .. } => AppError::Internal(e.to_string()),
    }
}

pub fn plan(spec: &str, source: &str) -> Result<Planned, AppError> {
    let campaign = Campaign::from_yaml_str(spec, source).map_err(to_app_error)?;
    let jobs = campaign
        .plan()
        .into_iter()
        .map(|job| {
            Ok(NewJob {
                kind: CAMPAIGN_KIND.to_owned(),
                key: job.key.clone(),
                payload: serde_json::to_string(&job)
                    .map_err(|e| AppError::Internal(format!("job spec: {e}")))?,
            })
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    Ok(Planned {
        name: campaign.file.name.clone(),
        jobs,
    })
}

pub fn assemble(spec: &str, source: &str, done: &[DoneJob]) -> Result<Assembled, AppError> {
    let campaign = Campaign::from_yaml_str(spec, source).map_err(to_app_error)?;
    let pairs = done
        .iter()
        .map(|d| {
            let job: JobSpec = serde_json::from_str(&d.payload)
                .map_err(|e| AppError::Internal(format!("stored job {}: {e}", d.key)))?;
            let result: JobResult = serde_json::from_str(&d.result)
                .map_err(|e| AppError::Internal(format!("stored result {}: {e}", d.key)))?;
            Ok((job, result))
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    let outputs = campaign.assemble(&pairs).map_err(to_app_error)?;
    // The files exactly as the in-process run writes them, read back from a scratch folder.
    let scratch = std::env::temp_dir().join(format!(
        "phevlab-assemble-{}-{}",
        std::process::id(),
        crate::store::fresh_token()
    ));
    let written = outputs.write(&scratch).map_err(to_app_error);
    let files = written.and_then(|()| {
        read_tree(&scratch, &scratch)
            .map_err(|e| AppError::Internal(format!("reading outputs: {e}")))
    });
    let _ = std::fs::remove_dir_all(&scratch);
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

/// Every file under `dir`, as (path relative to `root` with `/`, bytes).
fn read_tree(
    root: &std::path::Path,
    dir: &std::path::Path,
) -> std::io::Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            out.extend(read_tree(root, &path)?);
        } else {
            let relative = path
                .strip_prefix(root)
                .map_err(std::io::Error::other)?
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            out.push((relative, std::fs::read(&path)?));
        }
    }
    Ok(out)
}
