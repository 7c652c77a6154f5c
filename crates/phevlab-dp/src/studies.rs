//! The studies of thesis §3.3 on top of the DP solver: γ sweeps (the Pareto fronts of Figs. 3.7,
//! 3.12 and 3.17), the γ × SoC0 grid of Table 3.1, the cost J of Eqs. (3.4)-(3.5) of a simulated
//! baseline drive, and the γ bisection to a target travel time behind Table 3.2.
//!
//! Guarantees: every function solves on a copy of the template problem with only γ changed (the
//! vehicle, course, grid, ṁ_norm, SoC_T and P_aux stay the template's), so results of one study
//! are comparable with each other and with a baseline costed by [`baseline_cost`] under the same
//! problem. γ's are solved one after another: each solve already runs in parallel over states.
//!
//! Boundary: pure computation; the baseline drive comes from [`crate::sim`] with the template's
//! vehicle and P_aux.

use crate::protocol::study::{Comparison, Reach, RunTotals, Savings, ThesisCell};
use crate::route::Route;
use crate::sim::{simulate_route, DriverStyle, SimConfig, SimError, SimResult, Strategy};

use super::{Problem, SolveError, Storage, Trajectory};

pub use crate::protocol::study::{Front, ParetoPoint, ParetoReport, Table31Cell};

/// Memory the studies give each solve for stored cost-to-go tables (beyond it the forward pass
/// recomputes from checkpoints; Route 19 on the thesis grid needs about 12 MiB).
pub const STUDY_MEMORY_BYTES: usize = 1 << 30;

/// γ's of Figs. 3.7/3.12/3.17: 0.1 to 0.9 every 0.1.
pub const FIGURE_GAMMAS: [f64; 9] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
/// γ's of Table 3.1: aggressive, normal, relaxed.
pub const TABLE31_GAMMAS: [f64; 3] = [0.1, 0.4, 0.7];
/// SoC0's of Table 3.1: CD, CD-CS, CS.
pub const TABLE31_SOC0: [f64; 3] = [0.70, 0.35, 0.26];

/// Thesis Table 3.1, for the thesis's surveyed Route 19 (not our reconstruction of it): rows in
/// the order of [`TABLE31_SOC0`], columns in the order of [`TABLE31_GAMMAS`].
pub const THESIS_TABLE31: [[ThesisCell; 3]; 3] = {
    const fn c(
        soc0: f64,
        gamma: f64,
        fuel_g: f64,
        battery_kwh: f64,
        travel_time_s: f64,
        soc_final_percent: f64,
    ) -> ThesisCell {
        ThesisCell {
            gamma,
            soc0,
            fuel_g,
            battery_kwh,
            travel_time_s,
            soc_final_percent,
        }
    }
    [
        [
            c(0.70, 0.1, 12.3, 1.79, 582.9, 58.98),
            c(0.70, 0.4, 0.0, 1.80, 583.9, 58.91),
            c(0.70, 0.7, 0.0, 1.77, 587.2, 59.14),
        ],
        [
            c(0.35, 0.1, 201.7, 1.23, 582.0, 26.88),
            c(0.35, 0.4, 128.6, 1.36, 593.3, 26.15),
            c(0.35, 0.7, 27.0, 1.38, 642.8, 26.24),
        ],
        [
            c(0.26, 0.1, 694.2, -0.17, 581.9, 26.70),
            c(0.26, 0.4, 625.5, -0.05, 592.7, 26.08),
            c(0.26, 0.7, 524.4, -0.03, 640.9, 26.04),
        ],
    ]
};

/// What can go wrong in a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("γ = {gamma}, SoC0 = {soc0}: {source}")]
    Solve {
        gamma: f64,
        soc0: f64,
        #[source]
        source: SolveError,
    },
    #[error("settings: {0}")]
    Settings(String),
    #[error(transparent)]
    Range(#[from] crate::limits::OutOfRange),
    #[error("baseline drive: {0}")]
    Baseline(#[from] SimError),
}

/// The template with γ replaced (the range is checked by [`Problem::with_gamma`]).
pub fn with_gamma(template: &Problem, gamma: f64) -> Result<Problem, StudyError> {
    Ok(template.with_gamma(gamma)?)
}

/// Solves the template at γ from `soc0`.
pub fn solve_at(template: &Problem, soc0: f64, gamma: f64) -> Result<Trajectory, StudyError> {
    solve_refined_at(template, soc0, gamma, 1)
}

/// Solves the template at γ from `soc0` as `phevlab solve --refine refinement` does
/// ([`super::refine::solve_refined`]; 1 = the plain solve).
pub fn solve_refined_at(
    template: &Problem,
    soc0: f64,
    gamma: f64,
    refinement: usize,
) -> Result<Trajectory, StudyError> {
    let problem = with_gamma(template, gamma)?;
    let storage = Storage::within(&problem, STUDY_MEMORY_BYTES);
    let solution =
        super::refine::solve_refined(&problem, soc0, refinement, storage).map_err(|source| {
            StudyError::Solve {
                gamma,
                soc0,
                source,
            }
        })?;
    Ok(solution.trajectory)
}

/// The point of a trajectory solved at γ from `soc0` under `template`'s vehicle.
pub fn pareto_point(
    template: &Problem,
    soc0: f64,
    gamma: f64,
    trajectory: &Trajectory,
) -> ParetoPoint {
    let totals = trajectory.totals(template.vehicle.engine.fuel_lhv_jpg);
    ParetoPoint {
        gamma,
        soc0,
        travel_time_s: totals.travel_time_s,
        fuel_g: totals.fuel_g,
        battery_kwh: totals.battery_kwh,
        total_mj: totals.total_mj,
        soc_final: totals.soc_final,
        cost: trajectory.cost,
        engine_on_stages: totals.engine_on_stages,
    }
}

/// One DP optimum per γ from `soc0`, in the order given.
pub fn gamma_sweep(
    template: &Problem,
    soc0: f64,
    gammas: &[f64],
) -> Result<Vec<ParetoPoint>, StudyError> {
    gammas
        .iter()
        .map(|&gamma| {
            Ok(pareto_point(
                template,
                soc0,
                gamma,
                &solve_at(template, soc0, gamma)?,
            ))
        })
        .collect()
}

/// One front per initial SoC (Figs. 3.7/3.12/3.17 with several SoC0's; Table 3.1 with
/// [`TABLE31_SOC0`] × [`TABLE31_GAMMAS`]).
pub fn gamma_soc_grid(
    template: &Problem,
    soc0s: &[f64],
    gammas: &[f64],
) -> Result<Vec<Front>, StudyError> {
    soc0s
        .iter()
        .map(|&soc0| {
            Ok(Front {
                soc0,
                points: gamma_sweep(template, soc0, gammas)?,
            })
        })
        .collect()
}

/// The γ's of a Pareto sweep when none are given (`phevlab pareto`, `phevlab.pareto`).
pub const PARETO_GAMMAS: [f64; 9] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];

/// The report of `fronts` swept over `gammas` under `template`'s cost settings.
pub fn pareto_report(template: &Problem, gammas: &[f64], fronts: Vec<Front>) -> ParetoReport {
    ParetoReport {
        aux_w: template.cost.aux_power_w,
        points: fronts
            .iter()
            .flat_map(|f| f.points.iter().copied())
            .collect(),
        fronts,
        fuel_norm_gps: template.cost.fuel_norm_gps,
        gammas: gammas.to_vec(),
        route: template.course.name.clone(),
        soc_terminal: template.cost.soc_terminal,
    }
}

/// Table 3.1: [`TABLE31_SOC0`] × [`TABLE31_GAMMAS`], each cell beside the thesis's value, each
/// solved as `phevlab solve --refine refinement` solves it (so both report the same plan).
pub fn table31(template: &Problem, refinement: usize) -> Result<Vec<Table31Cell>, StudyError> {
    let rows = TABLE31_SOC0
        .iter()
        .map(|&soc0| {
            TABLE31_GAMMAS
                .iter()
                .map(|&gamma| {
                    let t = solve_refined_at(template, soc0, gamma, refinement)?;
                    Ok(pareto_point(template, soc0, gamma, &t))
                })
                .collect::<Result<Vec<_>, StudyError>>()
        })
        .collect::<Result<Vec<_>, StudyError>>()?;
    Ok(rows
        .iter()
        .zip(THESIS_TABLE31.iter())
        .flat_map(|(points, row)| {
            points
                .iter()
                .zip(row.iter())
                .map(|(ours, thesis)| Table31Cell {
                    ours: *ours,
                    thesis_reference: *thesis,
                })
        })
        .collect())
}

/// Which part of a baseline drive's time is compared with the DP's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeBasis {
    /// The time the van moves: the DP's stops take no time (it only has to pass them at
    /// v = 0), so the simulated driver's standstill at stop lines is left out of the target
    /// travel time and out of the baseline's J. The default.
    Moving,
    /// Every step of the drive, standstill included.
    Total,
}

impl TimeBasis {
    pub fn name(self) -> &'static str {
        match self {
            TimeBasis::Moving => "moving",
            TimeBasis::Total => "total",
        }
    }
}

/// The steps of a drive with the time each lasts and whether the van moves in it (covers some
/// distance; a step that starts at rest and pulls away moves).
fn steps(run: &SimResult) -> impl Iterator<Item = (usize, f64, bool)> + '_ {
    let s = &run.series;
    let n = s.len();
    (0..n).map(move |i| {
        let (t_next, d_next) = if i + 1 < n {
            (s.time_s[i + 1], s.distance_m[i + 1])
        } else {
            (run.final_state.time_s, run.final_state.distance_m)
        };
        (i, t_next - s.time_s[i], d_next - s.distance_m[i] > 1e-9)
    })
}

/// The drive's moving time: travel time less the steps stood still, s.
pub fn moving_time_s(run: &SimResult) -> f64 {
    steps(run)
        .filter(|(_, _, moves)| *moves)
        .map(|(_, dt, _)| dt)
        .sum()
}

/// J of Eqs. (3.4)-(3.5) of a simulated drive under `problem`'s γ and ṁ_norm:
/// Σ (γ·(ṁ_f + P_batt/LHV)/ṁ_norm + (1 − γ))·dt over the simulator's steps (P_batt is the
/// battery's terminal power, auxiliaries included, as in the DP's stage model), summed over the
/// steps that [`TimeBasis`] counts. Seconds-equivalent, like [`Trajectory::cost`].
pub fn baseline_cost(problem: &Problem, run: &SimResult, basis: TimeBasis) -> f64 {
    let s = &run.series;
    steps(run)
        .filter(|(_, _, moves)| basis == TimeBasis::Total || *moves)
        .map(|(i, dt, _)| problem.stage_cost(s.fuel_rate_gps[i], s.battery_power_w[i], dt))
        .sum()
}

/// The outcome of [`gamma_for_travel_time`].
#[derive(Debug, Clone)]
pub struct GammaMatch {
    pub gamma: f64,
    pub trajectory: Trajectory,
    pub travel_time_s: f64,
    pub reach: Reach,
    /// DP solves made.
    pub solves: usize,
}

/// Most bisection steps after the two ends (γ's closer than 1e-4 are not told apart anyway).
const MAX_BISECTION_STEPS: usize = 24;
/// Narrowest γ bracket the bisection splits.
const MIN_GAMMA_BRACKET: f64 = 1e-4;

/// The γ ∈ [0, 1] whose DP optimum from `soc0` takes `target_s` (within `tol_s`), by a bracketing
/// search on γ: the optimum's travel time does not decrease with γ (a weighted-sum scalarisation,
/// up to the grid's interpolation error).
///
/// Steps alternate between regula falsi (interpolating the bracket's travel times) and plain
/// bisection, so the bracket at least halves every two solves. If the target lies outside what
/// the DP reaches — faster than its optimum at γ = 0 (the fastest legal driving on the grid) or
/// slower than at γ = 1 — γ is clamped to that end and [`Reach::ClampedFastest`] /
/// [`Reach::ClampedSlowest`] is reported. If the travel time jumps over the target (two
/// discretised optima trade places), the closer side is returned with [`Reach::Closest`].
pub fn gamma_for_travel_time(
    template: &Problem,
    soc0: f64,
    target_s: f64,
    tol_s: f64,
) -> Result<GammaMatch, StudyError> {
    if !(target_s.is_finite() && target_s > 0.0) {
        return Err(StudyError::Settings(format!(
            "target travel time must be a positive number of seconds, got {target_s}"
        )));
    }
    if !(tol_s.is_finite() && tol_s > 0.0) {
        return Err(StudyError::Settings(format!(
            "travel-time tolerance must be positive, got {tol_s} s"
        )));
    }
    let lhv = template.vehicle.engine.fuel_lhv_jpg;
    let mut solves = 0usize;
    let mut eval = |gamma: f64| -> Result<(f64, Trajectory), StudyError> {
        solves += 1;
        let trajectory = solve_at(template, soc0, gamma)?;
        Ok((trajectory.totals(lhv).travel_time_s, trajectory))
    };
    let done = |gamma: f64, (time, trajectory): (f64, Trajectory), reach: Reach, solves: usize| {
        GammaMatch {
            gamma,
            trajectory,
            travel_time_s: time,
            reach,
            solves,
        }
    };

    let (mut lo, mut hi) = (0.0, 1.0);
    let lo_run = eval(lo)?;
    if (lo_run.0 - target_s).abs() <= tol_s {
        return Ok(done(lo, lo_run, Reach::Matched, solves));
    }
    if lo_run.0 > target_s {
        return Ok(done(lo, lo_run, Reach::ClampedFastest, solves));
    }
    let hi_run = eval(hi)?;
    if (hi_run.0 - target_s).abs() <= tol_s {
        return Ok(done(hi, hi_run, Reach::Matched, solves));
    }
    if hi_run.0 < target_s {
        return Ok(done(hi, hi_run, Reach::ClampedSlowest, solves));
    }
    let (mut lo_run, mut hi_run) = (lo_run, hi_run);
    for step in 0..MAX_BISECTION_STEPS {
        if hi - lo < MIN_GAMMA_BRACKET {
            break;
        }
        let width = hi - lo;
        let mid = if step % 2 == 0 && hi_run.0 > lo_run.0 {
            let w = ((target_s - lo_run.0) / (hi_run.0 - lo_run.0)).clamp(0.05, 0.95);
            lo + w * width
        } else {
            lo + 0.5 * width
        };
        let run = eval(mid)?;
        if (run.0 - target_s).abs() <= tol_s {
            return Ok(done(mid, run, Reach::Matched, solves));
        }
        if run.0 < target_s {
            lo = mid;
            lo_run = run;
        } else {
            hi = mid;
            hi_run = run;
        }
    }
    Ok(if target_s - lo_run.0 <= hi_run.0 - target_s {
        done(lo, lo_run, Reach::Closest, solves)
    } else {
        done(hi, hi_run, Reach::Closest, solves)
    })
}

/// Totals of a baseline drive.
pub fn run_totals(run: &SimResult) -> RunTotals {
    let m = &run.metrics;
    RunTotals {
        travel_time_s: m.travel_time_s,
        moving_time_s: moving_time_s(run),
        fuel_g: m.fuel_g,
        battery_kwh: m.battery_kwh,
        total_mj: m.total_mj,
        soc_final: m.soc_final,
    }
}

/// Totals of a DP trajectory (its travel time is all moving time).
pub fn trajectory_totals(template: &Problem, trajectory: &Trajectory) -> RunTotals {
    let t = trajectory.totals(template.vehicle.engine.fuel_lhv_jpg);
    RunTotals {
        travel_time_s: t.travel_time_s,
        moving_time_s: t.travel_time_s,
        fuel_g: t.fuel_g,
        battery_kwh: t.battery_kwh,
        total_mj: t.total_mj,
        soc_final: t.soc_final,
    }
}

/// (DP − baseline)/baseline in %, where the baseline consumed something.
fn change_pct(baseline: f64, dp: f64) -> Option<f64> {
    (baseline > 1e-9).then(|| 100.0 * (dp - baseline) / baseline)
}

/// Default Δt of the baseline drive, s. Since the plant evaluates the machines at the step's
/// mean speed (see `sim::step`), 1 s and 0.1 s agree on energy to 0.5 % on Route 19; the route
/// driver's travel time still moves by a few seconds with the step (680 s at 1 s, 676 s at 0.1 s)
/// and the DP's own speed profile replayed at 0.1 s matches the DP's energy to 0.3 % (0.7 % at
/// 1 s), so the baseline is driven at 0.1 s, the closer of the two.
pub const DEFAULT_BASELINE_DT_S: f64 = 0.1;

/// The baseline drive of a comparison: the simulator with the production-like CD-CS strategy and
/// the IDM route driver of `driver`, steps of `dt_s`, with the template's vehicle and P_aux.
pub fn baseline_drive(
    template: &Problem,
    route: &Route,
    soc0: f64,
    driver: DriverStyle,
    dt_s: f64,
) -> Result<SimResult, StudyError> {
    let config = SimConfig {
        dt_s,
        aux_power_w: template.cost.aux_power_w,
        strategy: Strategy::CdCs,
        driver,
    };
    Ok(simulate_route(&template.vehicle, route, soc0, &config)?)
}

/// Which speed limits the DP obeys in a comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DpLimits {
    /// The route's limits, as the thesis's DP (the default).
    Route,
    /// The route's limits scaled by the baseline driver's desired-speed factor (aggressive 1.08,
    /// relaxed 0.92): the DP may drive as fast as the baseline's driver means to, so that a
    /// driver faster than the legal limits allow can still be matched in travel time.
    DriverDesired,
}

impl DpLimits {
    pub fn name(self) -> &'static str {
        match self {
            DpLimits::Route => "route",
            DpLimits::DriverDesired => "driver_desired",
        }
    }
}

/// The template with its course's speed limits multiplied by `factor` (stops stay at 0).
pub fn with_limits_scaled(template: &Problem, factor: f64) -> Result<Problem, StudyError> {
    let v_max = template.grid.speed_mps.last();
    if !(factor > 0.0 && factor.is_finite()) {
        return Err(StudyError::Settings(format!(
            "speed-limit factor must be positive, got {factor}"
        )));
    }
    let mut problem = template.clone();
    for v in &mut problem.course.limit_mps {
        *v *= factor;
    }
    if let Some(v) = problem.course.limit_mps.iter().find(|v| **v > v_max + 1e-9) {
        return Err(StudyError::Settings(format!(
            "scaled speed limit {v:.2} m/s exceeds the grid's top speed {v_max} m/s"
        )));
    }
    Ok(problem)
}

/// How a Table 3.2 comparison is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompareSettings {
    pub driver: DriverStyle,
    pub basis: TimeBasis,
    pub limits: DpLimits,
    /// Δt of the baseline drive, s.
    pub baseline_dt_s: f64,
    /// Travel-time tolerance of the γ search, s.
    pub tol_s: f64,
}

impl CompareSettings {
    /// Moving time, the route's limits, Δt = [`DEFAULT_BASELINE_DT_S`], 1 s tolerance.
    pub fn new(driver: DriverStyle) -> CompareSettings {
        CompareSettings {
            driver,
            basis: TimeBasis::Moving,
            limits: DpLimits::Route,
            baseline_dt_s: DEFAULT_BASELINE_DT_S,
            tol_s: 1.0,
        }
    }
}

/// One row of Table 3.2: drives `route` with the baseline, finds the γ at which the DP's travel
/// time matches the baseline's (on `settings.basis`, within `settings.tol_s`), and costs both
/// under that γ. `template` must be the problem of the same route.
pub fn compare_with_baseline(
    template: &Problem,
    route: &Route,
    soc0: f64,
    settings: &CompareSettings,
) -> Result<Comparison, StudyError> {
    let CompareSettings {
        driver,
        basis,
        limits,
        baseline_dt_s,
        tol_s,
    } = *settings;
    let scaled;
    let template = match limits {
        DpLimits::Route => template,
        DpLimits::DriverDesired => {
            scaled = with_limits_scaled(template, driver.parameters().desired_speed_factor)?;
            &scaled
        }
    };
    let run = baseline_drive(template, route, soc0, driver, baseline_dt_s)?;
    let baseline = run_totals(&run);
    let target_s = match basis {
        TimeBasis::Moving => baseline.moving_time_s,
        TimeBasis::Total => baseline.travel_time_s,
    };
    let matched = gamma_for_travel_time(template, soc0, target_s, tol_s)?;
    let problem = with_gamma(template, matched.gamma)?;
    let dp = trajectory_totals(template, &matched.trajectory);
    Ok(Comparison {
        route: route.name.clone(),
        driver: driver.name().to_owned(),
        soc0,
        time_basis: basis.name().to_owned(),
        dp_limits: limits.name().to_owned(),
        baseline_dt_s,
        target_travel_time_s: target_s,
        baseline,
        dp,
        gamma: matched.gamma,
        reach: matched.reach,
        travel_time_miss_s: matched.travel_time_s - target_s,
        savings: Savings {
            fuel_pct: change_pct(baseline.fuel_g, dp.fuel_g),
            battery_pct: change_pct(baseline.battery_kwh, dp.battery_kwh),
            total_pct: change_pct(baseline.total_mj, dp.total_mj),
        },
        baseline_cost: baseline_cost(&problem, &run, basis),
        dp_cost: matched.trajectory.cost,
        solves: matched.solves,
    })
}

#[cfg(test)]
mod tests;
