//! The forward pass: reconstruction at the continuous state from a stored cost-to-go — every
//! feasible control of a stage tried against the interpolated cost-to-go, the engine power
//! refined by golden section, dead ends backed out of, checkpointed segments recomputed — and
//! the rollouts that impose a control.

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;

use super::costfn::interp_table;
use super::model::StageModel;
use super::problem::Problem;
use super::table::accel_of_slot;
use super::{SolveError, Trajectory, TrajectoryPoint};

use super::backward::{backward_range, stage_model, BackwardStats, CostToGo, Storage, TableCache};
use super::circuit::{arc_battery, NodeCircuit};
use super::kernel::Kernel;

/// One candidate control of the forward pass.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Candidate {
    pub(crate) total: f64,
    pub(crate) stage_cost: f64,
    pub(crate) accel_mps2: f64,
    pub(crate) engine_power_w: f64,
    pub(crate) transition: super::model::Transition,
    pub(crate) soc_next: f64,
}

/// Which of the feasible controls [`candidates`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Keep {
    /// Only the best (the usual forward step).
    Best,
    /// All of them, best first: backing out of a dead end, or matching an imposed control.
    AllSorted,
}

/// Every feasible control from the continuous state (soc, v) at stage k with a finite value,
/// best first (ties: first control index); `keep` says whether all or only the best are kept.
#[allow(clippy::too_many_arguments)]
pub(crate) fn candidates(
    problem: &Problem,
    model: &StageModel<'_>,
    k: usize,
    soc: f64,
    v: f64,
    j_next: &[f64],
    out: &mut Vec<Candidate>,
    keep: Keep,
) {
    let battery = &problem.vehicle.battery;
    let grid = &problem.grid;
    let next_limit = problem.course.limit_mps[k + 1];
    let grade = problem.course.grade_rad[k];
    let circuit = NodeCircuit::at(battery, soc, f64::NAN);
    let top = problem.soc_window().1;
    out.clear();
    let slot = |q: usize| {
        let a = accel_of_slot(problem, model, q, v, next_limit);
        let v_ok = a
            .and_then(|a| model.next_speed_mps(v, a))
            .is_some_and(|vn| vn <= next_limit + 1e-9 && vn <= grid.speed_mps.last() + 1e-9);
        // What every engine power at this (v, a) shares, looked up once.
        let motion = a
            .filter(|_| v_ok)
            .and_then(|a| Some((a, model.motion(v, a, grade).ok()?)));
        grid.engine_power_w.iter().filter_map(move |&power| {
            let (a, motion) = motion.as_ref()?;
            let tr = model.transition_from(motion, power).ok()?;
            candidate(problem, model, &circuit, soc, top, j_next, *a, power, tr)
        })
    };
    // A pass called from inside the pool runs beside others (a job's passes, one per region or
    // chain, `campaign::exec`): a stage's few hundred controls are too little work to share
    // with a thread that has its own, so they stay on this one. A lone pass (`solve`, `bench
    // dp`) spreads them over the pool. The candidates come out in the same order either way.
    let slots = 0..=grid.accel_mps2.len();
    if rayon::current_thread_index().is_some() {
        out.extend(slots.flat_map(slot));
    } else {
        out.par_extend(slots.into_par_iter().flat_map_iter(slot));
    }
    if keep == Keep::AllSorted {
        // Stable: equal totals keep the control order.
        out.sort_by(|x, y| x.total.total_cmp(&y.total));
    } else if let Some(best) = (0..out.len()).min_by(|&x, &y| out[x].total.total_cmp(&out[y].total))
    {
        // Only the best is needed unless the pass is backing out of a dead end: the first of
        // equal totals, as the stable sort would give.
        out.swap(0, best);
        out.truncate(1);
    }
}

/// One control from the continuous state: the battery rule of [`arc_battery`] (regeneration
/// the battery may not take goes to the friction brake), the stage cost, and the interpolated
/// cost-to-go of the next state; None when infeasible or of infinite value.
#[expect(
    clippy::too_many_arguments,
    reason = "the state, the control and its transition"
)]
#[inline]
pub(crate) fn candidate(
    problem: &Problem,
    model: &StageModel<'_>,
    circuit: &NodeCircuit,
    soc: f64,
    top: f64,
    j_next: &[f64],
    accel_mps2: f64,
    engine_power_w: f64,
    tr: super::model::Transition,
) -> Option<Candidate> {
    let dt_over_c = tr.dt_s / problem.vehicle.battery.capacity_c;
    let (soc_next, p_eff) = arc_battery(circuit, soc, top, dt_over_c, tr.p_batt_w, tr.p_floor_w)?;
    let mut transition = tr;
    if p_eff != tr.p_batt_w {
        transition = model.with_battery_power(&tr, p_eff);
        transition.p_batt_w = p_eff;
    }
    let value = interp_table(problem, j_next, soc_next, tr.next_speed_mps);
    let stage_cost = problem.stage_cost(tr.fuel_gps, p_eff, tr.dt_s);
    let total = stage_cost + value;
    (total < f64::INFINITY).then_some(Candidate {
        total,
        stage_cost,
        accel_mps2,
        engine_power_w,
        transition,
        soc_next,
    })
}

/// Golden-section steps of the forward pass's engine-power refinement (the bracket shrinks to
/// 0.618^40 ≈ 4e-9 of a grid step).
pub(crate) const REFINE_STEPS: usize = 40;

/// The best grid control refined at the continuous state: with the engine on, the engine power
/// between the neighbouring grid powers that minimises stage cost + interpolated cost-to-go
/// (golden section on the same objective the grid control minimised; kept only if better). The
/// stage model takes any power on the optimal operating line, so this is the same problem with
/// a finer control, not an approximation; it lowers the forward cost by what the 7 kW grid
/// step of P_ICE costs.
pub(crate) fn refine(
    problem: &Problem,
    model: &StageModel<'_>,
    k: usize,
    soc: f64,
    v: f64,
    j_next: &[f64],
    best: Candidate,
) -> Candidate {
    if best.engine_power_w <= 0.0 {
        return best;
    }
    let powers = &problem.grid.engine_power_w;
    let Some(i) = powers.iter().position(|&p| p == best.engine_power_w) else {
        return best;
    };
    let lo = if i > 1 {
        powers[i - 1]
    } else {
        0.5 * powers[i]
    };
    let hi = powers.get(i + 1).copied().unwrap_or(powers[i]);
    let circuit = NodeCircuit::at(&problem.vehicle.battery, soc, f64::NAN);
    let top = problem.soc_window().1;
    let grade = problem.course.grade_rad[k];
    let a = best.accel_mps2;
    let Ok(motion) = model.motion(v, a, grade) else {
        return best;
    };
    let eval = |p: f64| {
        model
            .transition_from(&motion, p)
            .ok()
            .and_then(|tr| candidate(problem, model, &circuit, soc, top, j_next, a, p, tr))
    };
    let total = |c: &Option<Candidate>| c.as_ref().map_or(f64::INFINITY, |c| c.total);
    // The cheapest candidate evaluated anywhere, the grid's own included.
    let mut found = best;
    crate::search::golden_section(lo, hi, REFINE_STEPS, eval, total, |cand| {
        if let Some(cand) = cand {
            if cand.total < found.total {
                found = *cand;
            }
        }
    });
    found
}

/// Most dead ends the forward pass backs out of before giving up.
pub(crate) const MAX_BACKTRACKS: usize = 100_000;

/// Forward reconstruction from (SoC0, v = 0): at each stage, the grid control (plus the exact
/// stop) minimising stage cost + interpolated cost-to-go at the actual continuous state.
///
/// The cost-to-go is known on the speed nodes; between them a continuous state can, rarely, turn
/// out to have no feasible continuation although the nodes around it do. The pass then backs up
/// one stage and takes the next-best control there (depth-first, at most `MAX_BACKTRACKS`
/// times), so that the trajectory it returns obeys the exact continuous dynamics and every
/// constraint. The count is reported.
pub fn forward(problem: &Problem, ctg: &CostToGo, soc0: f64) -> Result<Trajectory, SolveError> {
    forward_from(problem, ctg, 0, (soc0, 0.0), &[])
}

/// A control (acceleration, engine power) imposed on a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    pub accel_mps2: f64,
    pub engine_power_w: f64,
}

/// The forward pass from state (soc, v) at stage `k0`, applying `prefix` on the first stages and
/// the optimal policy after them (a rollout). `forward` is `forward_from(.., 0, (soc0, 0), &[])`.
/// Stage k0's cost-to-go table must be stored (always true for `Storage::All` and for k0 = 0).
pub fn forward_from(
    problem: &Problem,
    ctg: &CostToGo,
    k0: usize,
    state: (f64, f64),
    prefix: &[Control],
) -> Result<Trajectory, SolveError> {
    let started = Instant::now();
    let n = problem.course.n_stages();
    let (soc0, v0) = state;
    if k0 >= n || k0 + prefix.len() > n {
        return Err(SolveError::settings(
            "settings",
            format!(
                "rollout from stage {k0} with {} imposed controls exceeds the {n} stages",
                prefix.len()
            ),
        ));
    }
    let model = stage_model(problem);
    let Some(j0) = ctg.table(k0) else {
        return Err(SolveError::settings(
            "settings",
            format!("stage {k0}'s cost-to-go is not stored (use Storage::All for rollouts)"),
        ));
    };
    let backward_value = interp_table(problem, j0, soc0, v0);
    if backward_value == f64::INFINITY && prefix.is_empty() {
        let lowest = j0[problem.grid.n_states()];
        return Err(SolveError::Infeasible(if lowest.is_finite() {
            format!("no feasible trajectory of {} from SoC0 = {soc0}: the least initial SoC from which one exists is {lowest:.5}", problem.course.name)
        } else {
            format!(
                "no feasible trajectory of {} from any initial SoC",
                problem.course.name
            )
        }));
    }
    // Segment buffer for checkpointed storage: the tables of the current segment.
    let mut segment: HashMap<usize, Vec<f64>> = HashMap::new();
    let mut cache = TableCache {
        problem,
        model: &model,
        tables: HashMap::new(),
    };
    let mut recompute_stats = BackwardStats::default();
    let mut next_table = |k: usize, segment: &mut HashMap<usize, Vec<f64>>| {
        if ctg.table(k + 1).is_some() {
            return;
        }
        if !segment.contains_key(&(k + 1)) {
            let Storage::Checkpoints { every } = ctg.storage else {
                unreachable!("Storage::All keeps every table")
            };
            let end = (((k + 1) / every + 1) * every).min(n);
            segment.clear();
            let j_end = ctg
                .table(end)
                .expect("checkpoints and the terminal table are stored")
                .to_vec();
            backward_range(
                problem,
                Kernel::get(),
                true,
                &mut cache,
                k + 1,
                end,
                &j_end,
                &mut recompute_stats,
                |kk, jk| {
                    segment.insert(kk, jk.to_vec());
                },
            );
        }
    };

    // The path: per stage, the state and the rank of the candidate taken.
    let mut states: Vec<(f64, f64)> = Vec::with_capacity(n + 1);
    let mut ranks: Vec<usize> = Vec::with_capacity(n);
    let mut chosen: Vec<Candidate> = Vec::with_capacity(n);
    let mut buf = Vec::new();
    let mut backtracks = 0usize;
    states.push((soc0, v0));
    let mut k = k0;
    let mut rank = 0;
    while k < n {
        let (soc, v) = states[k - k0];
        next_table(k, &mut segment);
        let table = ctg
            .table(k + 1)
            .or_else(|| segment.get(&(k + 1)).map(Vec::as_slice))
            .expect("stored or recomputed");
        let forced = prefix.get(k - k0);
        candidates(
            problem,
            &model,
            k,
            soc,
            v,
            table,
            &mut buf,
            if rank > 0 || forced.is_some() {
                Keep::AllSorted
            } else {
                Keep::Best
            },
        );
        if let Some(forced) = forced {
            // Imposed control: keep only that candidate (no backtracking into the prefix).
            buf.retain(|c| {
                c.accel_mps2 == forced.accel_mps2 && c.engine_power_w == forced.engine_power_w
            });
            if buf.is_empty() {
                return Err(SolveError::Infeasible(format!(
                    "imposed control a = {} m/s², P_ICE = {} W is infeasible at stage {k} from SoC {soc:.5}, v {v:.3} m/s",
                    forced.accel_mps2, forced.engine_power_w
                )));
            }
        }
        if rank == 0 && forced.is_none() && !buf.is_empty() {
            buf[0] = refine(problem, &model, k, soc, v, table, buf[0]);
        }
        if let Some(c) = buf.get(rank) {
            chosen.push(*c);
            ranks.push(rank);
            states.push((c.soc_next, c.transition.next_speed_mps));
            k += 1;
            rank = 0;
            continue;
        }
        // Dead end at stage k: back out to stage k − 1 and take its next candidate.
        backtracks += 1;
        if k <= k0 + prefix.len() || backtracks > MAX_BACKTRACKS {
            return Err(SolveError::Infeasible(format!(
                "forward pass: no feasible continuation at {:.0} m (stage {k}) from SoC {soc:.5}, v {v:.3} m/s after {backtracks} backtracks",
                k as f64 * problem.course.ds_m
            )));
        }
        k -= 1;
        states.truncate(k - k0 + 1);
        chosen.truncate(k - k0);
        rank = ranks.pop().expect("a rank per taken stage") + 1;
    }
    let mut points = Vec::with_capacity(n + 1);
    let mut total_cost = 0.0;
    for (idx, c) in chosen.iter().enumerate() {
        let (soc, v) = states[idx];
        points.push(super::model::trajectory_point(
            (k0 + idx) as f64 * problem.course.ds_m,
            soc,
            v,
            c.accel_mps2,
            c.engine_power_w,
            &c.transition,
            c.stage_cost,
        ));
        total_cost += c.stage_cost;
    }
    let (soc, v) = states[n - k0];
    points.push(TrajectoryPoint::terminal(problem.course.length_m(), soc, v));
    Ok(Trajectory {
        points,
        cost: total_cost,
        backward_value,
        forward_wall_s: started.elapsed().as_secs_f64(),
        recomputed_stages: recompute_stats.stages,
        backtracks,
    })
}
