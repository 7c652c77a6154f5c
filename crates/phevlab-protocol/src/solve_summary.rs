//! The JSON summary `phevlab solve --json` prints (and `phevlab.solve(...).summary` holds): the
//! plan's totals, its cost J, the backward value, the gap it certifies, the band refinement and
//! the solver's statistics. Scripts read these names; keep them stable. The command prints it as
//! a `serde_json::Value`, whose keys are sorted, as it printed before this type existed.
//! Plain data: it is built beside the solver (`dp::refine`).

use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveSummary {
    /// Eq. (2.36), kWh, positive when drawn from the pack.
    pub battery_kwh: f64,
    /// Wall time of the backward pass, s.
    pub backward_s: f64,
    /// The backward pass's cost-to-go interpolated at the initial state, s.
    pub backward_value: f64,
    /// |J − backward value| / J: the gap the solve certifies by itself.
    pub certified_gap: f64,
    /// `--check-gap N`: the plan against the optimum on an N× finer SoC grid.
    pub check_gap: Option<GapCheckSummary>,
    /// The plan's cost on the grid as given (equal to `cost` when the refinement was not kept), s.
    pub coarse_cost: f64,
    /// J of Eq. (3.4) summed along the trajectory driven (the forward pass), s.
    pub cost: f64,
    /// Memory of the stored cost-to-go tables, MiB.
    pub cost_to_go_mib: f64,
    pub distance_m: f64,
    pub distinct_conditions: usize,
    pub engine_on_stages: usize,
    pub forward_backtracks: usize,
    /// Wall time of the forward pass, s.
    pub forward_s: f64,
    /// Eq. (2.34), g.
    pub fuel_g: f64,
    /// γ of Eq. (3.4).
    pub gamma: f64,
    /// The lowest SoC along the plan (a fraction).
    pub min_soc: f64,
    /// The band-refined SoC grid the plan was solved on, when that plan was kept.
    pub refined_soc_grid: Option<SocGridSummary>,
    pub route: String,
    pub soc_final: f64,
    pub soc_initial: f64,
    /// Wall time of the whole solve (refinement included), s.
    pub solve_s: f64,
    pub stages: usize,
    /// Eq. (2.37), MJ.
    pub total_mj: f64,
    /// Σ dt over the stages (the DP's stops take no time), s.
    pub travel_time_s: f64,
}

/// A SoC grid: fractions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SocGridSummary {
    pub max: f64,
    pub min: f64,
    pub step: f64,
}

/// The gap check against a uniformly finer SoC grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GapCheckSummary {
    pub fine_backward_value: f64,
    pub fine_cost: f64,
    /// (J − fine J) / fine J.
    pub plan_excess: f64,
    pub refinement: usize,
    pub soc_step: f64,
}
