//! Solving policy on top of the plain solve: the band refinement (the same problem re-solved on a
//! finer SoC grid over the band the plan lives in, kept when cheaper) and the gap check against
//! a uniformly finer grid. One library function per use, so `solve`, the studies and campaigns
//! that opt in report the same plan for the same problem.
//!
//! Guarantee: a refined plan is a plan of the original problem — the band's grid is a
//! subdivision of the original's over [floor, top] and the plan is kept only when it stays at
//! least one coarse step below the band's top (or the band reaches the grid's own top), so the
//! band's ceiling is inactive — and it is kept only when its cost is lower.

use super::problem::SocAxis;
use super::{solve, CostToGo, Problem, SolveError, Storage, Trajectory};
use crate::protocol::solve_summary::{GapCheckSummary, SocGridSummary, SolveSummary};

/// The band refinement `phevlab solve` (and `phevlab.solve`) applies unless told otherwise.
pub const DEFAULT_REFINEMENT: usize = 10;
/// The memory `phevlab solve` (and `phevlab.solve`) lets the stored cost-to-go tables take
/// unless told otherwise, MiB; beyond it the forward pass recomputes from checkpoints.
pub const DEFAULT_MEMORY_MIB: usize = 1024;

/// The plan a solve reports, and the problem it was solved on.
#[derive(Debug)]
pub struct Solution {
    /// The problem whose backward pass gave `cost_to_go`: the original, or its band-refined
    /// version when that plan was kept.
    pub problem: Problem,
    pub cost_to_go: CostToGo,
    pub trajectory: Trajectory,
    /// The cost of the plan on the original grid (equal to `trajectory.cost` when not refined).
    pub coarse_cost: f64,
    /// Whether the band-refined plan was kept.
    pub refined: bool,
}

/// `dp::solve`, then, with `refinement` > 1, the band refinement ([`refine_in_band`]), keeping
/// the cheaper plan. `refinement` ≤ 1 is the plain solve.
pub fn solve_refined(
    problem: &Problem,
    soc0: f64,
    refinement: usize,
    storage: Storage,
) -> Result<Solution, SolveError> {
    let (cost_to_go, trajectory) = solve(problem, soc0, storage)?;
    let coarse_cost = trajectory.cost;
    if refinement > 1 {
        if let Some((fine, ctg, t)) = refine_in_band(problem, soc0, refinement, &trajectory)? {
            if t.cost < trajectory.cost {
                return Ok(Solution {
                    problem: fine,
                    cost_to_go: ctg,
                    trajectory: t,
                    coarse_cost,
                    refined: true,
                });
            }
        }
    }
    Ok(Solution {
        problem: problem.clone(),
        cost_to_go,
        trajectory,
        coarse_cost,
        refined: false,
    })
}

/// The problem re-solved on a SoC grid `refinement` times finer over the band the plan lives in:
/// from the window's floor (a node of the finer grid at or below it) to the plan's highest SoC
/// plus two coarse steps. Returned only when the plan found stays below the band's top by at
/// least one coarse step (or the band reaches the grid's own top): the band's ceiling is then
/// inactive and the plan is one of the original problem. `None` also where the band is too
/// narrow or its problem has no feasible plan (the original plan then stands).
pub fn refine_in_band(
    problem: &Problem,
    soc0: f64,
    refinement: usize,
    plan: &Trajectory,
) -> Result<Option<(Problem, CostToGo, Trajectory)>, SolveError> {
    let g = &problem.grid.soc;
    let step = g.step / refinement.max(1) as f64;
    let (floor, _) = problem.soc_window();
    let highest = plan.points.iter().map(|p| p.soc).fold(soc0, f64::max);
    let lo_i = ((floor - g.min) / step + 1e-9).floor().max(0.0);
    let hi_i = ((highest + 2.0 * g.step - g.min) / step - 1e-9).ceil();
    let max_i = ((g.max() - g.min) / step).round();
    let hi_i = hi_i.min(max_i);
    if hi_i - lo_i < 2.0 {
        return Ok(None);
    }
    let (lo, hi) = (g.min + lo_i * step, g.min + hi_i * step);
    let soc = SocAxis::new(lo, hi, step)?;
    let Ok(fine) = problem.with_soc_axis(soc) else {
        return Ok(None);
    };
    let storage = Storage::within(&fine, 1 << 30);
    let Ok((ctg, t)) = solve(&fine, soc0, storage) else {
        return Ok(None);
    };
    let top = t.points.iter().map(|p| p.soc).fold(soc0, f64::max);
    let clear = hi_i == max_i || top <= hi - g.step;
    Ok(clear.then_some((fine, ctg, t)))
}

/// The same problem solved on a SoC grid `refinement` times finer over the same range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapCheck {
    pub soc_step: f64,
    pub fine_cost: f64,
    pub fine_backward_value: f64,
}

/// Solves `problem` on a SoC grid `refinement` times finer (same range): the convergence check
/// of the optimality gap. `storage` chooses between keeping every table and checkpoints (the
/// finer problem's checkpoints are sized for 1 GiB).
pub fn check_gap(
    problem: &Problem,
    soc0: f64,
    refinement: usize,
    storage: Storage,
) -> Result<GapCheck, SolveError> {
    let g = &problem.grid.soc;
    let step = g.step / refinement.max(1) as f64;
    let fine = problem.with_soc_axis(SocAxis::new(g.min, g.max(), step)?)?;
    let storage = match storage {
        Storage::All => Storage::All,
        Storage::Checkpoints { .. } => Storage::within(&fine, 1 << 30),
    };
    let (_, t) = solve(&fine, soc0, storage)?;
    Ok(GapCheck {
        soc_step: step,
        fine_cost: t.cost,
        fine_backward_value: t.backward_value,
    })
}

/// The summary of `solution`, solved from `problem` (the problem as given: its route name,
/// γ and stage count are reported) in `solve_s` seconds, with the gap check of
/// `check` = (refinement, result) when one was made.
pub fn solve_summary(
    problem: &Problem,
    solution: &Solution,
    check: Option<(usize, &GapCheck)>,
    solve_s: f64,
) -> SolveSummary {
    let (ctg, trajectory) = (&solution.cost_to_go, &solution.trajectory);
    let totals = trajectory.totals(problem.vehicle.engine.fuel_lhv_jpg);
    let refined = solution.refined.then_some(&solution.problem.grid.soc);
    SolveSummary {
        battery_kwh: totals.battery_kwh,
        backward_value: trajectory.backward_value,
        backward_s: ctg.stats.wall_s,
        certified_gap: certified_gap(trajectory),
        check_gap: check.map(|(refinement, c)| GapCheckSummary {
            fine_backward_value: c.fine_backward_value,
            fine_cost: c.fine_cost,
            plan_excess: (trajectory.cost - c.fine_cost) / c.fine_cost,
            refinement,
            soc_step: c.soc_step,
        }),
        coarse_cost: solution.coarse_cost,
        cost: trajectory.cost,
        cost_to_go_mib: ctg.bytes() as f64 / (1u64 << 20) as f64,
        distance_m: totals.distance_m,
        distinct_conditions: ctg.stats.distinct_conditions,
        engine_on_stages: totals.engine_on_stages,
        forward_backtracks: trajectory.backtracks,
        forward_s: trajectory.forward_wall_s,
        fuel_g: totals.fuel_g,
        gamma: problem.cost.gamma,
        min_soc: trajectory
            .points
            .iter()
            .map(|p| p.soc)
            .fold(f64::INFINITY, f64::min),
        refined_soc_grid: refined.map(|g| SocGridSummary {
            max: g.max(),
            min: g.min,
            step: g.step,
        }),
        route: problem.course.name.clone(),
        soc_final: totals.soc_final,
        soc_initial: totals.soc_initial,
        solve_s,
        stages: problem.course.n_stages(),
        total_mj: totals.total_mj,
        travel_time_s: totals.travel_time_s,
    }
}

/// The gap a solve certifies by itself: the plan's cost (exact dynamics, forward) against the
/// backward pass's interpolated value at the start, |J − backward value| / J.
pub fn certified_gap(trajectory: &Trajectory) -> f64 {
    (trajectory.cost - trajectory.backward_value).abs() / trajectory.cost
}

#[cfg(test)]
mod tests;
