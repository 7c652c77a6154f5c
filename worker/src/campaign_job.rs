//! The `campaign` job kind: one unit of a phevlab campaign's distinct work (`JobSpec`), run by
//! `phevlab_campaign::execute` against its campaign, rebuilt from the submission the coordinator
//! serves (the spec and the files it names: the worker reads nothing from its own disk). Parsed
//! campaigns are cached by that content (a miss only costs the parse), so correctness never
//! depends on the cache.

use std::sync::{Arc, Mutex};

use phevlab_campaign::{execute, Campaign, CampaignError, JobSpec};
use phevlab_protocol::queue::LeasedJob;

use crate::execute::{JobError, SpecText};

/// Campaigns kept parsed (a worker rarely serves more than a few at once).
const CACHE_CAMPAIGNS: usize = 4;

static CACHE: Mutex<Vec<(SpecText, Arc<Campaign>)>> = Mutex::new(Vec::new());

fn campaign_for(spec: &SpecText) -> Result<Arc<Campaign>, JobError> {
    let mut cache = CACHE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, c)) = cache.iter().find(|(text, _)| text == spec) {
        return Ok(Arc::clone(c));
    }
    let campaign = Arc::new(
        Campaign::from_yaml_in(
            &spec.spec,
            &spec.source,
            &phevlab_model::files::Bundle::new(spec.files.clone()),
        )
        .map_err(|e| JobError::Permanent(format!("campaign spec: {e}")))?,
    );
    if cache.len() >= CACHE_CAMPAIGNS {
        cache.remove(0);
    }
    cache.push((spec.clone(), Arc::clone(&campaign)));
    Ok(campaign)
}

/// Runs a campaign job, unless its estimated memory is over `max_job_bytes`: then it is handed
/// back for a worker with more, with both numbers.
pub fn run(
    job: &LeasedJob,
    spec: Option<&SpecText>,
    max_job_bytes: u64,
) -> Result<serde_json::Value, JobError> {
    let spec =
        spec.ok_or_else(|| JobError::Transient("the campaign spec was not fetched".into()))?;
    let campaign = campaign_for(spec)?;
    let job_spec: JobSpec = serde_json::from_value(job.payload.clone())
        .map_err(|e| JobError::Permanent(format!("job payload: {e}")))?;
    campaign
        .check_job(&job_spec)
        .map_err(|e| JobError::Permanent(e.to_string()))?;
    let needs = campaign.resources(&job_spec).memory_bytes;
    if needs > max_job_bytes {
        use crate::memory::mib;
        return Err(JobError::Elsewhere(format!(
            "needs {} MiB, budget {} MiB (this worker's --max-job-mib, by default 80 % of the \
             memory it found free); a worker with more memory may run it",
            mib(needs),
            mib(max_job_bytes)
        )));
    }
    // Every campaign error is deterministic: the same job fails the same way on every worker.
    let result = execute(&campaign, &job_spec)
        .map_err(|e: CampaignError| JobError::Permanent(e.to_string()))?;
    serde_json::to_value(result).map_err(|e| JobError::Permanent(format!("job result: {e}")))
}
