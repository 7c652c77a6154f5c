//! The naive reference solver: the backward recursion written the obvious way — for every stage,
//! every state node and every control, evaluate the stage model from scratch and interpolate the
//! next cost-to-go in 2-D — as dpm.m does. No tables, no pruning, no threads.
//!
//! It exists to be obviously right: the fast solver must reproduce its cost-to-go, and the
//! benchmark reports the fast solver's speed as a ratio to it.

use std::collections::HashMap;
use std::time::Instant;

use super::backward::{stage_model, BackwardStats, CostToGo, Storage, Terminal};
use super::circuit::{arc_battery, NodeCircuit, SocNodes};
use super::costfn::{
    arcs_boundary, finish_boundary, fold_boundary, interp_table, slice_knot, split_table,
    table_len, terminal_table, BoundaryArc,
};
use super::problem::Problem;
use super::table::accel_of_slot;
use super::table::locate_speed;
use super::SolveError;

/// Backward pass over stages `k_start..N` with the terminal rule SoC_N ≥ SoC_T; every table kept.
pub fn backward(problem: &Problem, k_start: usize) -> Result<CostToGo, SolveError> {
    let n = problem.course.n_stages();
    let terminal = terminal_table(problem, problem.cost.soc_terminal);
    backward_window(problem, k_start, n, terminal)
}

/// Backward pass over stages `k_start..k_end` from the table `at_end` of stage `k_end` (for
/// instance the fast solver's), every table kept: the reference over any window of a route.
pub fn backward_window(
    problem: &Problem,
    k_start: usize,
    k_end: usize,
    at_end: Vec<f64>,
) -> Result<CostToGo, SolveError> {
    let started = Instant::now();
    let grid = &problem.grid;
    let n = k_end;
    if at_end.len() != table_len(problem) || k_start >= k_end || k_end > problem.course.n_stages() {
        return Err(SolveError::settings(
            "settings",
            format!("naive window {k_start}..{k_end}: bad window or table size"),
        ));
    }
    let (n_soc, n_v) = (grid.soc.n, grid.speed_mps.len());
    let soc_terminal = problem.cost.soc_terminal;
    let model = stage_model(problem);
    let nodes = SocNodes::new(problem);
    let battery = &problem.vehicle.battery;
    let (floor_soc, top_soc) = problem.soc_window();
    let mut tables: HashMap<usize, Vec<f64>> = HashMap::new();
    let mut stats = BackwardStats::default();
    let n_q = grid.accel_mps2.len() + 1;
    tables.insert(n, at_end);
    let n_states = n_v * n_soc;
    for k in (k_start..n).rev() {
        let next = tables
            .get(&(k + 1))
            .cloned()
            .expect("stage k + 1 was computed");
        let mut current = vec![f64::INFINITY; table_len(problem)];
        let (limit, next_limit, grade) = (
            problem.course.limit_mps[k],
            problem.course.limit_mps[k + 1],
            problem.course.grade_rad[k],
        );
        for (j, &v) in grid.speed_mps.values().iter().enumerate() {
            if v > limit + 1e-9 {
                continue;
            }
            for i in 0..n_soc {
                let mut best = f64::INFINITY;
                for q in 0..n_q {
                    let Some(a) = accel_of_slot(problem, &model, q, v, next_limit) else {
                        continue;
                    };
                    for &power in &grid.engine_power_w {
                        stats.inner_evaluations += 1;
                        let Some(v_next) = model.next_speed_mps(v, a) else {
                            continue;
                        };
                        if v_next > next_limit + 1e-9 || v_next > grid.speed_mps.last() + 1e-9 {
                            continue;
                        }
                        let Ok(tr) = model.transition(v, a, power, grade) else {
                            continue;
                        };
                        if i < nodes.first || i > nodes.top {
                            continue;
                        }
                        let Some((soc_next, p_eff)) = nodes.next_soc(
                            i,
                            tr.p_batt_w,
                            tr.p_floor_w,
                            tr.dt_s / problem.vehicle.battery.capacity_c,
                        ) else {
                            continue;
                        };
                        let value = interp_table(problem, &next, soc_next, v_next);
                        let total = problem.stage_cost(tr.fuel_gps, p_eff, tr.dt_s) + value;
                        if total < best {
                            best = total;
                        }
                    }
                }
                current[j * n_soc + i] = best;
            }
            // The row's boundary knot, from the same arcs in the same order as the fast solver.
            let (next_rows, next_bounds, next_knots) = split_table(problem, &next);
            let mut least: Option<(f64, f64)> = None;
            for q in 0..n_q {
                let Some(a) = accel_of_slot(problem, &model, q, v, next_limit) else {
                    continue;
                };
                let Some(v_next) = model.next_speed_mps(v, a) else {
                    continue;
                };
                if v_next > next_limit + 1e-9 || v_next > grid.speed_mps.last() + 1e-9 {
                    continue;
                }
                let (lo, w) = locate_speed(problem, v_next);
                let knot = slice_knot(problem, next_rows, next_bounds, next_knots, lo, w);
                if knot.x == f64::INFINITY {
                    continue;
                }
                let arcs: Vec<BoundaryArc> = grid
                    .engine_power_w
                    .iter()
                    .filter_map(|&power| model.transition(v, a, power, grade).ok())
                    .map(|tr| BoundaryArc {
                        cost: problem.stage_cost(tr.fuel_gps, tr.p_batt_w, tr.dt_s),
                        p_batt_w: tr.p_batt_w,
                        p_floor_w: tr.p_floor_w,
                        dt_over_c: tr.dt_s / battery.capacity_c,
                        cost_per_w: problem.cost_per_battery_joule() * tr.dt_s,
                    })
                    .collect();
                let soc_b = grid.soc.min + knot.x * grid.soc.step;
                fold_boundary(
                    &mut least,
                    arcs_boundary(battery, soc_b, top_soc, arcs.into_iter())
                        .map(|(s, c)| (s, c + knot.value)),
                );
            }
            // The value at the window's floor, every control evaluated there.
            let floor_value = || {
                let circuit = NodeCircuit::at(battery, floor_soc, f64::NAN);
                let mut best = f64::INFINITY;
                for q in 0..n_q {
                    let Some(a) = accel_of_slot(problem, &model, q, v, next_limit) else {
                        continue;
                    };
                    let Some(v_next) = model.next_speed_mps(v, a) else {
                        continue;
                    };
                    if v_next > next_limit + 1e-9 || v_next > grid.speed_mps.last() + 1e-9 {
                        continue;
                    }
                    for &power in &grid.engine_power_w {
                        let Ok(tr) = model.transition(v, a, power, grade) else {
                            continue;
                        };
                        let dt_over_c = tr.dt_s / battery.capacity_c;
                        let Some((soc_next, p_eff)) = arc_battery(
                            &circuit,
                            floor_soc,
                            top_soc,
                            dt_over_c,
                            tr.p_batt_w,
                            tr.p_floor_w,
                        ) else {
                            continue;
                        };
                        let value = interp_table(problem, &next, soc_next, v_next);
                        best = best.min(problem.stage_cost(tr.fuel_gps, p_eff, tr.dt_s) + value);
                    }
                }
                best
            };
            let (b, value) = finish_boundary(
                problem,
                least,
                &current[j * n_soc..(j + 1) * n_soc],
                floor_value,
            );
            current[n_states + j] = b;
            current[n_states + n_v + j] = value;
        }
        stats.stages += 1;
        stats.grid_evaluations += (n_v * n_soc * grid.n_controls()) as u64;
        tables.insert(k, current);
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    Ok(CostToGo::from_tables(
        Storage::All,
        Terminal::SocAtLeast(soc_terminal),
        tables,
        stats,
    ))
}
