//! A campaign run in this process: every job on a pool running `jobs_at_once` jobs at a time,
//! taken in plan order (largest first) as the coordinator hands them out (each job uses rayon
//! inside as well), then assembled together with region results found
//! elsewhere (a cache). `phevlab run --in-process` and the Python binding's `run_campaign` both
//! call [`Campaign::run_in_process`], so they write the same files byte for byte.
//!
//! Guarantee: the outputs do not depend on the order in which jobs finish (assembly matches
//! regions by key); the first job that fails stops the run with its error.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use rayon::prelude::*;

use super::{Campaign, CampaignError, JobResult, JobSpec, Outputs, RegionResult, WorkSummary};

/// Jobs run at once when the caller does not say (`phevlab run --in-process`).
pub const DEFAULT_JOBS_AT_ONCE: usize = 2;

impl Campaign {
    /// Runs `jobs` (usually [`Campaign::plan_excluding`] the keys of `cached`) on a pool of
    /// `jobs_at_once` jobs, calling `on_done` from the pool as each job finishes (progress, a
    /// cache), and assembles every result with `cached` into the campaign's outputs.
    pub fn run_in_process<E>(
        &self,
        jobs: &[JobSpec],
        cached: &[RegionResult],
        jobs_at_once: usize,
        on_done: impl Fn(&JobSpec, &JobResult) -> Result<(), E> + Sync,
    ) -> Result<Outputs, E>
    where
        E: From<CampaignError> + Send,
    {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs_at_once.max(1))
            .build()
            .map_err(|e| CampaignError::Solve(format!("starting the job pool: {e}")))?;
        let results: Mutex<Vec<JobResult>> = Mutex::new(Vec::with_capacity(jobs.len()));
        // `jobs_at_once` lanes take the next job in plan order (largest first) when free, as
        // the coordinator hands jobs to workers, so both runners meet the same job mix at once.
        let next = AtomicUsize::new(0);
        let failed = AtomicBool::new(false);
        pool.install(|| {
            (0..jobs_at_once.max(1))
                .into_par_iter()
                .with_max_len(1)
                .try_for_each(|_lane| -> Result<(), E> {
                    while !failed.load(Ordering::Relaxed) {
                        let Some(job) = jobs.get(next.fetch_add(1, Ordering::Relaxed)) else {
                            break;
                        };
                        let done = super::execute(self, job)
                            .map_err(E::from)
                            .and_then(|result| on_done(job, &result).map(|()| result));
                        match done {
                            Ok(result) => results.lock().expect("no job panics").push(result),
                            Err(e) => {
                                failed.store(true, Ordering::Relaxed);
                                return Err(e);
                            }
                        }
                    }
                    Ok(())
                })
        })?;
        let results = results.into_inner().expect("no job panics");
        let (plain_backward, plain_forward) = self.plain_stages();
        let work = WorkSummary {
            jobs: results.len(),
            backward_stages_solved: results.iter().map(|r| r.stats.backward_stages).sum(),
            forward_stages_solved: results.iter().map(|r| r.stats.forward_stages).sum(),
            backward_stages_plain: plain_backward,
            forward_stages_plain: plain_forward,
        };
        let regions: Vec<&RegionResult> = results
            .iter()
            .flat_map(|r| r.regions.iter())
            .chain(cached.iter())
            .collect();
        Ok(self.assemble_regions(&regions, work)?)
    }
}
