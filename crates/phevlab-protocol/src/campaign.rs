//! The charging-campaign wire formats (thesis ch. 4-5): the campaign spec a user writes (YAML,
//! `deny_unknown_fields`), the unit of distinct work a runner hands out ([`JobSpec`]), what a job
//! returns ([`JobResult`]), and the output rows (`summary.json`, `variations.csv`, `regions.csv`,
//! `sample.csv`).
//!
//! Stability: the runner service stores `JobSpec`/`JobResult` as JSON and matches identical work
//! by [`JobSpec::key`]; field names are part of the contract. Units are in the names (SI inside,
//! report units `_mj`, `_kwh`, `_km`, `_g` where a reader looks at them).
//!
//! ```yaml
//! name: quick
//! gamma: 0.3                       # γ of Eq. (3.4), [0, 1]
//! soc_full_percent: 70             # a charge restores this SoC (§4.4)
//! soc_terminal_percent: 26         # SoC_T of Eq. (3.6)
//! week: {routes: representative, days: 3}   # the built-in week of Table 4.1, first 3 days
//! charging:
//!   seed: 20240
//!   realistic: {frequencies: [1, 3], variations_per_frequency: 4}
//!   extended: {frequencies: [7, 9], variations: 6}
//! modes: [route_by_route, grouped]
//! ```

use serde::{Deserialize, Serialize};

use super::grid_file::GridFile;

/// A campaign spec (`campaigns/*.yaml`, or posted to the runner service).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// `builtin` (the default vehicle) or a vehicle YAML path, relative to the campaign file.
    #[serde(default = "builtin")]
    pub vehicle: String,
    /// The DP grids and ds (schema of `campaigns/grids/*.yaml`); absent = the thesis's §3.2 grid.
    #[serde(default)]
    pub grid: Option<GridFile>,
    /// γ of Eq. (3.4); the thesis's study uses 0.3 (§5.2).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// The SoC a charge restores and the week starts at, % (70 in §4.4).
    #[serde(default = "default_soc_full")]
    pub soc_full_percent: f64,
    /// SoC_T of Eq. (3.6), %: every optimisation ends at or above it.
    #[serde(default = "default_soc_terminal")]
    pub soc_terminal_percent: f64,
    pub week: WeekFile,
    pub charging: ChargingFile,
    /// Which runs (§4.3); default both.
    #[serde(default = "both_modes")]
    pub modes: Vec<Mode>,
    /// Band refinement of every region's plan, as `phevlab solve --refine N` does
    /// (`dp::refine::refine_in_band`): each plan re-solved on a SoC grid N times finer over the
    /// band it lives in, kept when cheaper. 1 (the default) is the plain solve, the thesis's own
    /// method; N > 1 costs up to N more backward stages per forward stage.
    #[serde(default = "one")]
    pub refine: usize,
    /// The largest job's share of the campaign's work the plan aims for, % (absent: one job per
    /// grouped region end and one route-by-route job, the least work). Larger jobs are cut by
    /// start, each part re-solving the backward pass its regions need: every result is the same
    /// bit for bit, the campaign costs that recomputation more, and more workers can share it.
    /// A single region's backward pass is the floor.
    #[serde(default)]
    pub max_job_percent: Option<f64>,
    #[serde(default)]
    pub outputs: OutputsFile,
}

fn builtin() -> String {
    "builtin".into()
}
fn default_gamma() -> f64 {
    0.3
}
fn default_soc_full() -> f64 {
    70.0
}
fn default_soc_terminal() -> f64 {
    26.0
}
fn both_modes() -> Vec<Mode> {
    vec![Mode::RouteByRoute, Mode::Grouped]
}
fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}

/// The week driven.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeekFile {
    /// `representative` (the committed week of Table 4.1, `campaigns/week/`) or a week manifest
    /// path (`week.yaml` listing days and route files), relative to the campaign file.
    pub routes: String,
    /// Drive only the first `days` days (1-7); absent = the whole week.
    #[serde(default)]
    pub days: Option<usize>,
}

/// The charging generator (§4.2.2, Algorithm 4.1, and the extended study of §5.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChargingFile {
    /// Seed of every random draw: the same seed gives the same variations.
    pub seed: u64,
    /// Algorithm 4.1 with Table 4.2's probabilities.
    #[serde(default)]
    pub realistic: Option<RealisticFile>,
    /// Charges placed uniformly at random among the route ends.
    #[serde(default)]
    pub extended: Option<ExtendedFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealisticFile {
    /// Inclusive range of charges a week, within [1, 2·days] (two charges a day at most).
    pub frequencies: [usize; 2],
    pub variations_per_frequency: usize,
    #[serde(default)]
    pub probabilities: ProbabilitiesFile,
}

/// Table 4.2. Each day type's probabilities sum to 1 (one charge a day picks one location).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbabilitiesFile {
    pub weekday_home: f64,
    pub weekday_work: f64,
    pub weekend_home: f64,
    pub weekend_public: f64,
}

impl Default for ProbabilitiesFile {
    fn default() -> Self {
        ProbabilitiesFile {
            weekday_home: 0.53,
            weekday_work: 0.47,
            weekend_home: 0.83,
            weekend_public: 0.17,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtendedFile {
    /// Inclusive range of charges a week, within [1, number of routes].
    pub frequencies: [usize; 2],
    /// Variations in all, spread evenly over the frequencies (the first frequencies get one more
    /// when it does not divide).
    pub variations: usize,
}

/// Route by route (each route its own optimisation) or grouped (the routes between two charges
/// solved as one), §4.3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    RouteByRoute,
    Grouped,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::RouteByRoute => "route_by_route",
            Mode::Grouped => "grouped",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputsFile {
    /// Figures 4.4/4.5, 5.1-5.13 and B.1-B.3 as SVG and PNG.
    #[serde(default = "yes")]
    pub figures: bool,
    /// The three-day sample of Table 4.3 (charges at work on Monday and at home on Tuesday).
    #[serde(default = "yes")]
    pub sample: bool,
}

impl Default for OutputsFile {
    fn default() -> Self {
        OutputsFile {
            figures: true,
            sample: true,
        }
    }
}

/// One region of a job: the routes `start..end` (indices into the week's route list), driven
/// from the full SoC at `start`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct RegionSpec {
    pub start: usize,
    pub end: usize,
    /// Content key of this region's result (settings, mode, the routes' content, `trace`): equal
    /// keys, equal results, across campaigns.
    pub key: String,
    /// Return the per-stage trace (SoC, speed, cumulative energy) too (the sample's figures).
    pub trace: bool,
}

/// One unit of distinct work.
///
/// - `grouped`: one backward pass over the routes `min(starts)..end` ending at SoC_T, and a
///   forward pass from the full SoC at every start (a region's grouped result depends only on
///   its first and last route, and all regions ending at one charge share the backward pass).
/// - `route_by_route`: one chain per start — each route solved on its own (its backward pass
///   does not depend on its start SoC), the next route starting at the previous one's end SoC —
///   read off at every region end in `regions`; the chains advance together, route by route, so
///   each route's backward pass is solved once for all chains of the job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// Content key of the work (settings, mode, routes, starts, ends): identical work, equal key.
    pub key: String,
    pub mode: Mode,
    /// Every region this job answers, sorted by (start, end).
    pub regions: Vec<RegionSpec>,
    /// Backward stages this job solves (its size, for scheduling and ETA).
    pub backward_stages: u64,
    /// Forward stages it reconstructs.
    pub forward_stages: u64,
}

/// Forward stages that cost one backward stage (see [`JobSpec::work`]).
pub const FORWARD_STAGES_PER_BACKWARD: u64 = 7;

impl JobSpec {
    /// The job's size for progress, ETA and `max_job_percent`, in backward-stage equivalents: a
    /// forward stage (one continuous-state step: every control at the actual state, then the
    /// engine power refined) counts as 1/7 of a backward stage (every node of the stage). A
    /// least-squares fit of the thesis campaign's 37 per-job times gives 0.146-0.149 (three runs
    /// on this project's 2-core machine); until then a tenth was assumed.
    pub fn work(&self) -> u64 {
        Self::work_of(self.backward_stages, self.forward_stages)
    }

    /// [`JobSpec::work`] of a job with these stage counts.
    pub fn work_of(backward_stages: u64, forward_stages: u64) -> u64 {
        backward_stages + forward_stages / FORWARD_STAGES_PER_BACKWARD
    }
}

/// One route of a region as driven.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LegResult {
    /// Index in the week's route list.
    pub route: usize,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub distance_m: f64,
    pub soc_end: f64,
}

/// One region's result (a region is driven from the full SoC to the next charge).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionResult {
    pub key: String,
    pub mode: Mode,
    pub start: usize,
    pub end: usize,
    /// Eq. (2.37): fuel·LHV + battery energy, J.
    pub energy_j: f64,
    /// Eq. (2.34), g.
    pub fuel_g: f64,
    /// Eq. (2.36), kWh, positive when drawn from the pack.
    pub battery_kwh: f64,
    pub soc_end: f64,
    /// Σ dt over the stages (stops take no time, as in the DP of ch. 3), s.
    pub travel_time_s: f64,
    pub distance_m: f64,
    /// J of Eq. (3.4) along the driven trajectory, s.
    pub cost: f64,
    /// The backward pass's value at the region's start (grouped), or the sum of each route's
    /// value at its own start (route by route), s; |cost − backward_value| is the plan's
    /// certified optimality gap (the DP's interpolation error).
    pub backward_value: f64,
    /// Distance driven before SoC first falls to SoC_T + 0.5 pp (charge-depleting distance), m.
    pub cd_distance_m: f64,
    pub legs: Vec<LegResult>,
    /// Per stage, when the region asked for it; else empty.
    pub trace: Vec<TracePoint>,
}

/// Counters of a job.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JobStats {
    pub backward_stages: u64,
    pub forward_stages: u64,
    pub wall_s: f64,
}

/// What a job returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    /// The job's key.
    pub key: String,
    /// In the order of the job's `regions`.
    pub regions: Vec<RegionResult>,
    pub stats: JobStats,
}

/// Min, quartiles, median, max, mean and count of one metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub count: usize,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
    pub mean: f64,
}

/// One (frequency, mode) cell of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryCell {
    pub frequency: usize,
    pub mode: Mode,
    pub energy_mj: Stats,
    /// Route by route less grouped, MJ (Fig. 5.2); in both modes' cells.
    pub energy_savings_mj: Stats,
    pub fuel_g: Stats,
    pub battery_kwh: Stats,
    pub mpg: Stats,
    pub mpge: Stats,
    /// Eq. (5.3), %; in both modes' cells.
    pub mpge_gain_percent: Stats,
    pub utility_factor: Stats,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub campaign: String,
    pub variations: usize,
    pub routes: usize,
    pub week_distance_km: f64,
    pub cells: Vec<SummaryCell>,
    /// Stages solved against a plain per-variation solve.
    pub work: WorkSummary,
}

/// The summary while a campaign runs (`GET /v1/campaigns/{id}/summary-so-far`): the cells
/// whose weeks are all solved, each equal to its cell in `summary.json` once the campaign is
/// done, and the cells still waiting for results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummarySoFar {
    /// Every week of every variation (the sample's too) is solved.
    pub complete: bool,
    pub cells: Vec<SummaryCell>,
    pub pending: Vec<PendingCell>,
}

/// A (frequency, mode) cell of the summary still waiting for results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PendingCell {
    pub frequency: usize,
    pub mode: Mode,
    /// Weeks of this cell solved (with their week in the other mode), and in all.
    pub weeks_known: usize,
    pub weeks: usize,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WorkSummary {
    pub jobs: usize,
    pub backward_stages_solved: u64,
    pub forward_stages_solved: u64,
    pub backward_stages_plain: u64,
    pub forward_stages_plain: u64,
}

/// One row of `variations.csv` (one variation, one mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariationRow {
    pub frequency: usize,
    pub variation: usize,
    pub mode: Mode,
    /// Route indices after which a charge happens, `;`-separated (a charge after route i: 1-based
    /// route numbers as in the week's list).
    pub charge_points: String,
    pub energy_mj: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub distance_km: f64,
    pub mpg: f64,
    pub mpge: f64,
    pub utility_factor: f64,
    pub cost: f64,
    pub mean_distance_between_charges_km: f64,
    pub std_distance_between_charges_km: f64,
}

/// One row of `regions.csv` (the layout of Tables A.1/A.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionRow {
    pub frequency: usize,
    pub variation: usize,
    pub mode: Mode,
    /// 0 = from the start of the week to charge 1.
    pub region: usize,
    /// "From Start of Week to Charge 1", "From Charge 1 to Charge 2", ...
    pub label: String,
    pub first_route: String,
    pub last_route: String,
    pub energy_mj: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub distance_km: f64,
    pub soc_end_percent: f64,
    pub mpge: f64,
    pub utility_factor: f64,
    pub cost: f64,
}

/// One row of `sample.csv` (Table 4.3: one route of the three-day sample, both modes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRow {
    pub route: String,
    pub distance_m: f64,
    pub fuel_g_route_by_route: f64,
    pub fuel_g_grouped: f64,
    pub battery_kwh_route_by_route: f64,
    pub battery_kwh_grouped: f64,
    pub travel_time_s_route_by_route: f64,
    pub travel_time_s_grouped: f64,
    pub soc_end_route_by_route: f64,
    pub soc_end_grouped: f64,
}

/// A week manifest (`campaigns/week/week.yaml`): days in order, each a list of trips; a trip's
/// route file is relative to the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeekManifest {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub days: Vec<DayFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayFile {
    pub name: String,
    /// Table 4.2's weekend column applies (public charging instead of work).
    pub weekend: bool,
    pub trips: Vec<TripFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TripFile {
    /// Short name as in Table 4.3 (`H2W1`: the first Home-to-Work occurrence).
    pub label: String,
    pub route: String,
    /// The place the trip ends at (`work`, `park`, ...).
    pub to: String,
    /// What kind of charging that place offers (Table 4.2).
    pub to_kind: LocationKind,
}

/// Where a charge can happen (Table 4.2): home, work, public places, or nowhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocationKind {
    Home,
    Work,
    Public,
    Other,
}

/// One point of a region's trace (Figs. 4.4/4.5): per stage, position from the region's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    pub s_m: f64,
    pub v_mps: f64,
    pub soc: f64,
    /// Eq. (2.37) accumulated from the region's start, J.
    pub energy_j: f64,
}
