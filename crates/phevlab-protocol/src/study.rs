//! What the chapter-3 studies print as JSON (`phevlab pareto`, `study table31`, `compare`):
//! Pareto points, the Table 3.1 cells, and the Table 3.2 comparison. Scripts read these names;
//! keep them stable. SI units plus the report units named in each field (g, kWh, MJ, %).

use serde::Serialize;

/// One DP optimum of a γ sweep (one point of Figs. 3.7/3.12/3.17, one cell of Table 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ParetoPoint {
    /// γ of Eq. (3.4).
    pub gamma: f64,
    pub soc0: f64,
    /// Σ dt over the stages (the DP's stops take no time).
    pub travel_time_s: f64,
    /// Eq. (2.34).
    pub fuel_g: f64,
    /// Eq. (2.36), positive when drawn from the pack.
    pub battery_kwh: f64,
    /// Eq. (2.37): fuel·LHV + battery energy.
    pub total_mj: f64,
    pub soc_final: f64,
    /// J of Eq. (3.4) along the trajectory, s.
    pub cost: f64,
    /// Stages driven with the engine on.
    pub engine_on_stages: usize,
}

/// The γ sweep from one initial SoC: one Pareto front.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Front {
    pub soc0: f64,
    /// In the order of the γ's asked for.
    pub points: Vec<ParetoPoint>,
}

/// What `phevlab pareto --json` prints (and `phevlab.pareto(...)` returns): the fronts, every
/// point in one list, and the cost settings they were solved under. The command prints it as a
/// `serde_json::Value` (keys sorted), as it printed before this type existed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParetoReport {
    /// P_aux, W.
    pub aux_w: f64,
    pub fronts: Vec<Front>,
    /// ṁ_norm of Eq. (3.4), g/s.
    pub fuel_norm_gps: f64,
    pub gammas: Vec<f64>,
    /// Every front's points, front after front.
    pub points: Vec<ParetoPoint>,
    pub route: String,
    /// SoC_T of Eq. (3.6), a fraction.
    pub soc_terminal: f64,
}

/// One cell of the thesis's Table 3.1, for its surveyed Route 19 (not our reconstruction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThesisCell {
    pub gamma: f64,
    pub soc0: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub soc_final_percent: f64,
}

/// One row of `phevlab study table31 --json`: our optimum beside the thesis's value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Table31Cell {
    pub ours: ParetoPoint,
    /// The thesis's Table 3.1 value for the same γ and SoC0, on the thesis's route.
    pub thesis_reference: ThesisCell,
}

/// Energy and time of one run, in the units of Table 3.2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunTotals {
    /// From start to rest at the end, standstill at stops included.
    pub travel_time_s: f64,
    /// Travel time less the time stood still (the DP's stops take no time, so both agree for it).
    pub moving_time_s: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub total_mj: f64,
    pub soc_final: f64,
}

/// Relative change of the DP against the baseline, % (negative: the DP uses less). `None` where
/// the baseline's value is not a positive consumption (no fuel burnt; a battery that ended
/// charged), as the thesis leaves those cells without a percentage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Savings {
    pub fuel_pct: Option<f64>,
    pub battery_pct: Option<f64>,
    pub total_pct: Option<f64>,
}

/// How the γ bisection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reach {
    /// The DP's travel time is within the tolerance of the target.
    Matched,
    /// The target is faster than the DP's fastest legal driving (γ = 0): γ clamped to 0.
    ClampedFastest,
    /// The target is slower than the DP's optimum at γ = 1: γ clamped to 1.
    ClampedSlowest,
    /// The target falls in a jump of the DP's travel time over γ (the discretised optimum
    /// switches between two trajectories): the closer side is taken.
    Closest,
}

/// One row of Table 3.2: a simulated baseline drive against the DP at the γ that matches its
/// travel time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub route: String,
    pub driver: String,
    pub soc0: f64,
    /// `moving` or `total`: which baseline time the DP is matched to and J is summed over.
    pub time_basis: String,
    /// `route` (the route's limits) or `driver_desired` (scaled by the driver's desired-speed factor).
    pub dp_limits: String,
    /// Δt of the simulated baseline drive, s.
    pub baseline_dt_s: f64,
    pub target_travel_time_s: f64,
    pub baseline: RunTotals,
    pub dp: RunTotals,
    pub gamma: f64,
    pub reach: Reach,
    /// DP travel time − target, s.
    pub travel_time_miss_s: f64,
    pub savings: Savings,
    /// J of Eq. (3.4) under `gamma` for the baseline run, s.
    pub baseline_cost: f64,
    /// J of Eq. (3.4) under `gamma` along the DP's trajectory, s.
    pub dp_cost: f64,
    /// DP solves the bisection took.
    pub solves: usize,
}
