//! The plan: the distinct regions a campaign needs, grouped into jobs (one per grouped region
//! end, one for every route-by-route chain, each cut by start where `max_job_percent` asks),
//! and the content keys that identify their results.
//!
//! Guarantees: every region of every variation (and of the sample) is answered by exactly one
//! job; a split changes which job answers a region, never its result; jobs are sorted by size,
//! largest first (ties by key), so the plan is deterministic.

use std::collections::{BTreeMap, BTreeSet};

use sha2::{Digest, Sha256};

use super::{Campaign, CampaignError, ChargeVariation, JobSpec, Mode, PlanBudget, RegionSpec};
use crate::dp::{Course, Scenario};

/// Bumped whenever what a key's content means changes (solver semantics, result fields).
const KEY_SCHEMA: &str = "phevlab-campaign-v1";

fn hex(hasher: Sha256) -> String {
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Everything a result depends on besides the routes: the scenario (resolved vehicle models,
/// grids, ds, the cost settings with the P_aux the problems use) and the full SoC. `Debug` of
/// the resolved values prints every f64 in its shortest round-trip form, so equal text means
/// equal values.
pub(super) fn settings_key(scenario: &Scenario, soc_full: f64, refine: usize) -> String {
    let (vehicle, grid, cost) = (scenario.vehicle(), scenario.grid(), scenario.cost());
    let mut h = Sha256::new();
    h.update(KEY_SCHEMA);
    h.update(env!("CARGO_PKG_VERSION"));
    // The vehicle's name and provenance copy of its file are left out: only the resolved models
    // matter.
    let v = vehicle;
    let text = format!("{:?}", (&v.body, &v.engine, &v.battery, &v.mga, &v.mgb));
    h.update(text);
    h.update(format!(
        "{:?}",
        (&v.transmission, v.aux_power_w, &v.ev_split)
    ));
    h.update(format!("{:?}|{:?}|{soc_full:?}", grid, cost));
    // Refinement 1 hashes as before it existed, so plain results already cached stay valid.
    if refine > 1 {
        h.update(format!("|refine {refine}"));
    }
    hex(h)
}

/// A route's stages (limits and grades, ds): what its problems depend on.
pub(super) fn course_key(course: &Course) -> String {
    let mut h = Sha256::new();
    h.update(format!(
        "{:?}|{:?}|{:?}",
        course.ds_m, course.limit_mps, course.grade_rad
    ));
    hex(h)
}

impl Campaign {
    /// Key of a region's result.
    pub fn region_key(&self, mode: Mode, start: usize, end: usize, trace: bool) -> String {
        let mut h = Sha256::new();
        h.update(&self.settings_key);
        h.update(mode.as_str());
        h.update(if trace { "trace" } else { "totals" });
        for k in &self.route_keys[start..end] {
            h.update(k);
        }
        hex(h)
    }

    /// Every variation a result is needed for: the variations, then the sample.
    pub fn all_variations(&self) -> impl Iterator<Item = &ChargeVariation> {
        self.variations.iter().chain(self.sample.iter())
    }

    /// The distinct regions of a mode, and whether each needs its trace (the sample's do).
    pub fn regions_needed(&self) -> BTreeMap<(usize, usize), bool> {
        self.regions_needed_budgeted(&PlanBudget::unlimited())
            .expect("an unlimited budget never runs out")
    }

    /// [`Campaign::regions_needed`] within a planning budget and [`super::MAX_REGIONS`].
    pub fn regions_needed_budgeted(
        &self,
        budget: &PlanBudget,
    ) -> Result<BTreeMap<(usize, usize), bool>, CampaignError> {
        let mut need: BTreeMap<(usize, usize), bool> = BTreeMap::new();
        for v in self.all_variations() {
            budget.check(&self.source, "charging", "listing the variations' regions")?;
            let traced = v.kind == super::VariationKind::Sample;
            for region in v.regions() {
                *need.entry(region).or_default() |= traced;
            }
            if need.len() > super::MAX_REGIONS {
                return Err(super::budget::too_many(
                    &self.source,
                    "charging",
                    format!("more than {}", super::MAX_REGIONS),
                    super::MAX_REGIONS,
                    "distinct regions between charges",
                ));
            }
        }
        Ok(need)
    }

    /// The distinct work: one grouped job per region end, one route-by-route job for all chains,
    /// each split further where the campaign's `max_job_percent` asks for it.
    pub fn plan(&self) -> Vec<JobSpec> {
        self.plan_excluding(&std::collections::HashSet::new())
    }

    /// The plan of the regions whose keys are not in `known` (results a cache already holds):
    /// a grouped job then starts its backward pass at its earliest unknown start, a chain at its
    /// furthest unknown end.
    pub fn plan_excluding(&self, known: &std::collections::HashSet<String>) -> Vec<JobSpec> {
        self.plan_split(known, self.file.max_job_percent)
    }

    /// [`Campaign::plan_excluding`] with `max_job_percent` in place of the file's (the dry
    /// run's comparison of splits).
    pub fn plan_split(
        &self,
        known: &std::collections::HashSet<String>,
        max_job_percent: Option<f64>,
    ) -> Vec<JobSpec> {
        self.plan_budgeted(known, max_job_percent, &PlanBudget::unlimited())
            .expect("an unlimited budget never runs out")
    }

    /// [`Campaign::plan_split`] within a planning budget (the coordinator's).
    pub fn plan_budgeted(
        &self,
        known: &std::collections::HashSet<String>,
        max_job_percent: Option<f64>,
        budget: &PlanBudget,
    ) -> Result<Vec<JobSpec>, CampaignError> {
        let whole = self.whole_jobs(known, budget)?;
        let mut jobs = match max_job_percent {
            None => whole,
            Some(percent) => {
                let total: u64 = whole.iter().map(JobSpec::work).sum();
                // Rounded down, and never below one stage, so the cap is a whole number of work.
                let cap = ((total as f64 * percent / 100.0) as u64).max(1);
                let mut parts = Vec::new();
                for job in whole {
                    parts.extend(self.split(job, cap, budget)?);
                }
                parts
            }
        };
        jobs.sort_by(|a, b| {
            b.backward_stages
                .cmp(&a.backward_stages)
                .then_with(|| a.key.cmp(&b.key))
        });
        Ok(jobs)
    }

    /// One grouped job per region end, one route-by-route job for every chain.
    fn whole_jobs(
        &self,
        known: &std::collections::HashSet<String>,
        budget: &PlanBudget,
    ) -> Result<Vec<JobSpec>, CampaignError> {
        let need = self.regions_needed_budgeted(budget)?;
        let spec = |mode: Mode, (s, e): (usize, usize), trace: bool| RegionSpec {
            start: s,
            end: e,
            key: self.region_key(mode, s, e, trace),
            trace,
        };
        let mut jobs = Vec::new();
        if self.modes().contains(&Mode::Grouped) {
            let mut by_end: BTreeMap<usize, Vec<RegionSpec>> = BTreeMap::new();
            for (&(s, e), &trace) in &need {
                budget.check(&self.source, "charging", "keying the grouped regions")?;
                let region = spec(Mode::Grouped, (s, e), trace);
                if !known.contains(&region.key) {
                    by_end.entry(e).or_default().push(region);
                }
            }
            jobs.extend(
                by_end
                    .into_values()
                    .map(|regions| self.job(Mode::Grouped, regions)),
            );
        }
        if self.modes().contains(&Mode::RouteByRoute) {
            let mut regions: Vec<RegionSpec> = Vec::new();
            for (&r, &trace) in &need {
                budget.check(
                    &self.source,
                    "charging",
                    "keying the route-by-route regions",
                )?;
                let region = spec(Mode::RouteByRoute, r, trace);
                if !known.contains(&region.key) {
                    regions.push(region);
                }
            }
            if !regions.is_empty() {
                jobs.push(self.job(Mode::RouteByRoute, regions));
            }
        }
        Ok(jobs)
    }

    /// `job` cut into jobs of at most `cap` work where that is possible without changing a
    /// result: a grouped job's regions (one end) are cut by start, each part running its own
    /// backward pass from its earliest start (the region solved inside a shorter backward pass
    /// is the same problem, bit for bit); a route-by-route job's chains are cut by start, each
    /// part solving the backward passes of the routes its chains drive. Of the cuts into runs of
    /// consecutive starts that keep every part within `cap`, the one with the least total work
    /// (the least recomputation) is taken. A single region (or chain) larger than `cap` stays
    /// whole: one backward pass over it is the floor of any exact split.
    fn split(
        &self,
        job: JobSpec,
        cap: u64,
        budget: &PlanBudget,
    ) -> Result<Vec<JobSpec>, CampaignError> {
        if job.work() <= cap {
            return Ok(vec![job]);
        }
        // Units that must stay together: a grouped region, or a route-by-route chain (its
        // regions share one start and one forward pass).
        let mode = job.mode;
        let mut units: Vec<Vec<RegionSpec>> = Vec::new();
        for r in job.regions {
            match units.last_mut() {
                Some(u) if mode == Mode::RouteByRoute && u[0].start == r.start => u.push(r),
                _ => units.push(vec![r]),
            }
        }
        let n = units.len();
        let work = |i: usize, j: usize| {
            let regions: Vec<&RegionSpec> = units[i..j].iter().flatten().collect();
            let (b, f) = self.sizes(mode, &regions);
            JobSpec::work_of(b, f)
        };
        // least[i]: the least total work of units i.. cut into parts within the cap (a lone
        // unit is always allowed), and where its first part ends.
        let mut least = vec![(0u64, n); n + 1];
        for i in (0..n).rev() {
            budget.check(
                &self.source,
                "max_job_percent",
                "cutting jobs to max_job_percent",
            )?;
            least[i] = (u64::MAX, i + 1);
            for j in i + 1..=n {
                let w = work(i, j);
                if j > i + 1 && w > cap {
                    break;
                }
                let total = w.saturating_add(least[j].0);
                if total < least[i].0 {
                    least[i] = (total, j);
                }
            }
        }
        let mut parts = Vec::new();
        let mut units = units.into_iter();
        let mut i = 0;
        while i < n {
            let j = least[i].1;
            let regions: Vec<RegionSpec> = units.by_ref().take(j - i).flatten().collect();
            parts.push(self.job(mode, regions));
            i = j;
        }
        Ok(parts)
    }

    /// Backward and forward stages of a job over `regions` (sorted by start, then end), band
    /// refinement included: grouped, one backward pass from the earliest start to the shared
    /// end and a forward pass per region; route by route, every route a chain drives solved
    /// once and a forward pass per chain (a start, to its furthest end).
    fn sizes(&self, mode: Mode, regions: &[&RegionSpec]) -> (u64, u64) {
        let (backward_stages, forward_stages) = match mode {
            Mode::Grouped => {
                let end = regions[0].end;
                let first = regions.iter().map(|r| r.start).min().expect("one region");
                let forward = regions.iter().map(|r| self.stages(r.start, end)).sum();
                (self.stages(first, end), forward)
            }
            Mode::RouteByRoute => {
                let routes: BTreeSet<usize> = regions.iter().flat_map(|r| r.start..r.end).collect();
                let backward = routes.iter().map(|&r| self.stages(r, r + 1)).sum();
                let mut chain_end: BTreeMap<usize, usize> = BTreeMap::new();
                for r in regions {
                    let e = chain_end.entry(r.start).or_default();
                    *e = (*e).max(r.end);
                }
                let forward = chain_end.iter().map(|(&s, &e)| self.stages(s, e)).sum();
                (backward, forward)
            }
        };
        // Band refinement re-solves every leg on a grid `refine` times finer over at most the
        // whole SoC range: an upper bound of `refine` backward stages per forward stage.
        let refine = self.file.refine as u64;
        if refine > 1 {
            (backward_stages + refine * forward_stages, forward_stages)
        } else {
            (backward_stages, forward_stages)
        }
    }

    /// A job over `regions` (sorted by start, then end), with its stage counts.
    fn job(&self, mode: Mode, regions: Vec<RegionSpec>) -> JobSpec {
        let (backward_stages, forward_stages) =
            self.sizes(mode, &regions.iter().collect::<Vec<_>>());
        let mut h = Sha256::new();
        h.update(&self.settings_key);
        h.update(mode.as_str());
        for r in &regions {
            h.update(&r.key);
            // Where a region starts and ends within the job matters to the work, not to the
            // result: the keys of the regions already say which routes they cover.
        }
        JobSpec {
            key: hex(h),
            mode,
            regions,
            backward_stages,
            forward_stages,
        }
    }

    /// Backward and forward stages a plain solve would need: every variation, every mode, every
    /// region solved on its own.
    pub fn plain_stages(&self) -> (u64, u64) {
        let per_variation: u64 = self
            .all_variations()
            .map(|v| {
                v.regions()
                    .iter()
                    .map(|&(s, e)| self.stages(s, e))
                    .sum::<u64>()
            })
            .sum();
        let modes = self.modes().len() as u64;
        (per_variation * modes, per_variation * modes)
    }
}
