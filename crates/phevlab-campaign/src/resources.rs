//! What a job will cost before it runs: its CPU work and its peak memory, estimated from the
//! campaign's grid and the job's stage counts alone (no table is built), so a coordinator can
//! refuse a campaign at planning and a worker can refuse a job it cannot hold, each with the
//! reason, instead of aborting for memory half-way.
//!
//! **Work** is counted in *kernel evaluations*: one (state, control) pair of a backward stage
//! (SoC node × speed node × acceleration slot × engine power), plus what a stage costs besides
//! (its SoC slices per (v, a), its arcs, its fixed part) and the forward pass's controls,
//! converted into evaluations by weights fitted to measured single-thread times on eleven grids
//! (SoC 0.25-10 %, speed 0.5-5 m/s, 11-11,000 controls; the fit and its spread are in the
//! closing note of issue 25 and re-measured by `tests/it/hostile.rs`). Equal counts then mean
//! equal CPU within about 3×, where counting SoC × speed nodes alone differed 125×. One
//! evaluation is about 0.4-1.3 ns of one core of this project's 2-core machine.
//!
//! **Memory** is an upper bound: the cost-to-go tables the job keeps (every table, or the
//! checkpoints `exec` switches to beyond [`super::exec::KEEP_ALL_TABLES_BYTES`]), the stage
//! transition tables a pass caches (at most 512, each at most every arc feasible), the forward
//! trajectories held at once, and the results.

use std::mem::size_of;

use super::{Campaign, JobSpec, Mode};
use crate::dp::problem::DpGrid;
use crate::dp::TrajectoryPoint;
use crate::protocol::campaign::{LegResult, RegionResult, TracePoint};

/// Weight of a stage's SoC slices (per speed node, acceleration slot and SoC node).
const SLICE_WEIGHT: u64 = 5;
/// Weight of a stage's arcs (per speed node and control).
const ARC_WEIGHT: u64 = 4;
/// A backward stage's fixed part, evaluations.
const BACKWARD_STAGE_FIXED: u64 = 60_000;
/// A forward stage per control, and its fixed part, evaluations.
const FORWARD_PER_CONTROL: u64 = 400;
const FORWARD_STAGE_FIXED: u64 = 45_000;

/// Stage transition tables one backward pass caches at most (`dp::solver`'s `TableCache`).
const TABLES_CACHED: u64 = 512;
/// Bytes of one feasible arc of a stage table (`dp::table::Entry`: seven f64).
const ENTRY_BYTES: u64 = 56;
/// Forward passes a job holds at once, at most (its regions run on the worker's threads).
const FORWARD_AT_ONCE: u64 = 16;
/// Memory of the process besides the job (code, the campaign, buffers), bytes.
const BASE_BYTES: u64 = 64 << 20;

/// What one job costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobResources {
    /// Kernel evaluations (see the module docs).
    pub work: u64,
    /// Peak memory, bytes (an upper bound).
    pub memory_bytes: u64,
}

/// Sizes of a grid that its costs scale with.
#[derive(Debug, Clone, Copy)]
struct GridSize {
    soc: u64,
    speed: u64,
    /// Acceleration slots (the grid's accelerations and the exact stop).
    slots: u64,
    powers: u64,
}

impl GridSize {
    fn of(grid: &DpGrid) -> GridSize {
        GridSize {
            soc: grid.soc.n as u64,
            speed: grid.speed_mps.len() as u64,
            slots: grid.accel_mps2.len() as u64 + 1,
            powers: grid.engine_power_w.len() as u64,
        }
    }

    fn states(&self) -> u64 {
        self.soc.saturating_mul(self.speed)
    }

    fn controls(&self) -> u64 {
        self.slots.saturating_mul(self.powers)
    }

    fn backward_stage(&self) -> u64 {
        let (s, c) = (self.states(), self.controls());
        s.saturating_mul(c)
            .saturating_add(SLICE_WEIGHT.saturating_mul(s).saturating_mul(self.slots))
            .saturating_add(ARC_WEIGHT.saturating_mul(self.speed).saturating_mul(c))
            .saturating_add(BACKWARD_STAGE_FIXED)
    }

    fn forward_stage(&self) -> u64 {
        FORWARD_PER_CONTROL
            .saturating_mul(self.controls())
            .saturating_add(FORWARD_STAGE_FIXED)
    }

    /// One stored cost-to-go table (values and the speed rows' boundaries), bytes.
    fn table_bytes(&self) -> u64 {
        self.states().saturating_add(self.speed).saturating_mul(8)
    }

    /// One stage transition table with every arc feasible, bytes.
    fn stage_table_bytes(&self) -> u64 {
        let slots = self.speed.saturating_mul(self.slots);
        slots
            .saturating_mul(self.powers)
            .saturating_mul(ENTRY_BYTES)
            .saturating_add(slots.saturating_mul(4 + 8 + 1 + 4))
    }

    /// A backward pass over `stages` stages: the tables it keeps and caches, bytes, and
    /// whether it keeps checkpoints only (then its forward passes recompute one more pass).
    fn backward_pass_bytes(&self, stages: u64) -> (u64, bool) {
        let table = self.table_bytes();
        let all = stages.saturating_add(1).saturating_mul(table);
        let keep_all = all <= super::exec::KEEP_ALL_TABLES_BYTES as u64;
        let kept = if keep_all {
            all
        } else {
            // `Storage::within`: every √n-th table, and one segment of √n recomputed at a time.
            let every = ((stages as f64 + 1.0).sqrt().ceil() as u64).max(2);
            (stages / every + every + 2).saturating_mul(table)
        };
        let cached = stages
            .min(TABLES_CACHED)
            .saturating_mul(self.stage_table_bytes());
        // Scratch of the kernel: a few rows of the cost-to-go per thread.
        let scratch = 8u64.saturating_mul(table);
        (
            kept.saturating_add(cached).saturating_add(scratch),
            !keep_all,
        )
    }
}

impl Campaign {
    /// Work and peak memory of `job` (a job of this campaign's plan).
    pub fn resources(&self, job: &JobSpec) -> JobResources {
        let size = GridSize::of(&self.scenario.grid().grid);
        let point = size_of::<TrajectoryPoint>() as u64;
        // The longest backward pass the job runs at once, and the trajectories it holds.
        let (longest_pass, held_points) = match job.mode {
            Mode::Grouped => {
                let end = job.regions.iter().map(|r| r.end).max().unwrap_or(0);
                let first = job.regions.iter().map(|r| r.start).min().unwrap_or(0);
                let pass = self.stages_between(first, end);
                let at_once = (job.regions.len() as u64).min(FORWARD_AT_ONCE);
                (pass, at_once.saturating_mul(pass.saturating_add(1)))
            }
            Mode::RouteByRoute => {
                let first = job.regions.iter().map(|r| r.start).min().unwrap_or(0);
                let last = job.regions.iter().map(|r| r.end).max().unwrap_or(0);
                let pass = (first..last)
                    .map(|r| self.stages_between(r, r + 1))
                    .max()
                    .unwrap_or(0);
                // Every chain keeps what it drove until the job ends.
                let mut chains: Vec<(usize, usize)> = Vec::new();
                for r in &job.regions {
                    match chains.iter_mut().find(|c| c.0 == r.start) {
                        Some(c) => c.1 = c.1.max(r.end),
                        None => chains.push((r.start, r.end)),
                    }
                }
                let held = chains
                    .iter()
                    .map(|&(s, e)| self.stages_between(s, e) + 1)
                    .sum();
                (pass, held)
            }
        };
        let (pass_bytes, checkpointed) = size.backward_pass_bytes(longest_pass);
        let results: u64 = job
            .regions
            .iter()
            .map(|r| {
                let legs = (r.end - r.start) as u64 * size_of::<LegResult>() as u64;
                let trace = if r.trace {
                    (self.stages_between(r.start, r.end) + 1) * size_of::<TracePoint>() as u64
                } else {
                    0
                };
                size_of::<RegionResult>() as u64 + legs + trace
            })
            .sum();
        let memory_bytes = BASE_BYTES
            .saturating_add(pass_bytes)
            .saturating_add(held_points.saturating_mul(point))
            // The result once more as JSON text (about 3× its binary size).
            .saturating_add(results.saturating_mul(4));
        let recompute = if checkpointed { 2 } else { 1 };
        let work = job
            .backward_stages
            .saturating_mul(recompute)
            .saturating_mul(size.backward_stage())
            .saturating_add(job.forward_stages.saturating_mul(size.forward_stage()));
        JobResources { work, memory_bytes }
    }

    fn stages_between(&self, start: usize, end: usize) -> u64 {
        match (self.joins.get(start), self.joins.get(end)) {
            (Some(a), Some(b)) if b >= a => (b - a) as u64,
            _ => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_counts_controls_so_a_grid_of_few_controls_counts_less_than_one_of_many() {
        let thesis = GridSize {
            soc: 57,
            speed: 31,
            slots: 29,
            powers: 20,
        };
        let few = GridSize {
            soc: 57,
            speed: 31,
            slots: 12,
            powers: 1,
        };
        // Measured single-thread backward stages on route 19: 0.70 ms and 0.082 ms (8.5×).
        let ratio = thesis.backward_stage() as f64 / few.backward_stage() as f64;
        assert!((4.0..20.0).contains(&ratio), "{ratio}");
        // Nodes alone would have said 1×.
        assert_eq!(thesis.states(), few.states());
    }

    #[test]
    fn memory_switches_to_checkpoints_beyond_the_kept_tables_limit() {
        let fine = GridSize {
            soc: 1401,
            speed: 301,
            slots: 29,
            powers: 20,
        };
        let (bytes, checkpointed) = fine.backward_pass_bytes(196_500);
        assert!(checkpointed);
        // √n checkpoints of 3.4 MB each, and 512 stage tables of 9.8 MB each at most.
        assert!(bytes > 4 << 30 && bytes < 16 << 30, "{bytes}");
        let thesis = GridSize {
            soc: 57,
            speed: 31,
            slots: 29,
            powers: 20,
        };
        let (bytes, checkpointed) = thesis.backward_pass_bytes(39_300);
        assert!(!checkpointed);
        assert!(bytes > 500 << 20 && bytes < 1200 << 20, "{bytes}");
    }
}
