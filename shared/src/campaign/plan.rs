//! The plan: the distinct regions a campaign needs, grouped into jobs (one per grouped region
//! end, one for every route-by-route chain), and the content keys that identify their results.
//!
//! Guarantees: every region of every variation (and of the sample) is answered by exactly one
//! job; jobs are sorted by size, largest first (ties by key), so the plan is deterministic.

use std::collections::{BTreeMap, BTreeSet};

use sha2::{Digest, Sha256};

use super::{Campaign, ChargeVariation, JobSpec, Mode, RegionSpec};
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
        let mut need: BTreeMap<(usize, usize), bool> = BTreeMap::new();
        for v in self.all_variations() {
            let traced = v.kind == super::VariationKind::Sample;
            for region in v.regions() {
                *need.entry(region).or_default() |= traced;
            }
        }
        need
    }

    /// The distinct work: one grouped job per region end, one route-by-route job for all chains.
    pub fn plan(&self) -> Vec<JobSpec> {
        self.plan_excluding(&std::collections::HashSet::new())
    }

    /// The plan of the regions whose keys are not in `known` (results a cache already holds):
    /// a grouped job then starts its backward pass at its earliest unknown start, a chain at its
    /// furthest unknown end.
    pub fn plan_excluding(&self, known: &std::collections::HashSet<String>) -> Vec<JobSpec> {
        let need = self.regions_needed();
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
                let region = spec(Mode::Grouped, (s, e), trace);
                if !known.contains(&region.key) {
                    by_end.entry(e).or_default().push(region);
                }
            }
            for (e, regions) in by_end {
                let first = regions.iter().map(|r| r.start).min().expect("one region");
                let forward = regions.iter().map(|r| self.stages(r.start, e)).sum();
                jobs.push(self.job(Mode::Grouped, regions, self.stages(first, e), forward));
            }
        }
        if self.modes().contains(&Mode::RouteByRoute) {
            let regions: Vec<RegionSpec> = need
                .iter()
                .map(|(&r, &trace)| spec(Mode::RouteByRoute, r, trace))
                .filter(|r| !known.contains(&r.key))
                .collect();
            if !regions.is_empty() {
                let routes: BTreeSet<usize> = regions.iter().flat_map(|r| r.start..r.end).collect();
                let backward = routes.iter().map(|&r| self.stages(r, r + 1)).sum();
                let mut chain_end: BTreeMap<usize, usize> = BTreeMap::new();
                for r in &regions {
                    let e = chain_end.entry(r.start).or_default();
                    *e = (*e).max(r.end);
                }
                let forward = chain_end.iter().map(|(&s, &e)| self.stages(s, e)).sum();
                jobs.push(self.job(Mode::RouteByRoute, regions, backward, forward));
            }
        }
        jobs.sort_by(|a, b| {
            b.backward_stages
                .cmp(&a.backward_stages)
                .then_with(|| a.key.cmp(&b.key))
        });
        jobs
    }

    fn job(
        &self,
        mode: Mode,
        regions: Vec<RegionSpec>,
        backward_stages: u64,
        forward_stages: u64,
    ) -> JobSpec {
        // Band refinement re-solves every leg on a grid `refine` times finer over at most the
        // whole SoC range: an upper bound of `refine` backward stages per forward stage.
        let refine = self.file.refine as u64;
        let backward_stages = if refine > 1 {
            backward_stages + refine * forward_stages
        } else {
            backward_stages
        };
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
