//! `phevlab solve --export-problem <dir>`: the discretised problem in plain CSV/JSON, so that
//! another DP tool can solve exactly the same problem and the answers can be compared. The files
//! carry everything the solver uses, and `problem.json`'s `rules` state its rule exactly: a
//! tool that follows them reproduces the backward value to rounding (an integration test does,
//! with an evaluator that reads only these files).
//!
//! Files (all SI; `inf` marks an infeasible value):
//! - `problem.json`: grids (SoC nodes, speed nodes, accelerations, engine powers), ds, γ, ṁ_norm,
//!   SoC_T, LHV, C_nom, P_aux, the SoC window (floor, top), the stage-cost formula and `rules`.
//! - `stages.csv`: `stage,s_m,limit_mps,next_limit_mps,grade_rad,condition` for k = 0..N−1.
//! - `soc_nodes.csv`: per SoC node the circuit values `soc,voc_v,r0_ohm,i_max_a,i_min_a`.
//! - `transitions_<condition>.csv`: for every speed node × control slot × engine power:
//!   `v_mps,slot,a_mps2,p_ice_w,feasible,reason,v_next_mps,dt_s,fuel_gps,p_batt_w,stage_cost,p_floor_w`.
//!   Slot n_a (past the acceleration grid) is the exact stop, a = −v²/(2·ds), offered only before
//!   a stop. `p_floor_w` is the battery power with MGB's regeneration removed (the most the arc
//!   can give up to the friction brake).
//! - `knots.csv`: `stage,speed_node,boundary_soc,knot_value` for k = 0..N: the boundary knot of
//!   each speed row of each stored cost-to-go (the least SoC from which the end is reachable and
//!   the cost-to-go there), written when the problem is exported with its solution.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use super::backward::stage_model;
use super::circuit::SocNodes;
use super::problem::Problem;
use super::table::{accel_of_slot, Condition};

/// The exact rule of the solver, as `problem.json` states it.
pub const RULES: [&str; 8] = [
    "states: SoC nodes i with soc_floor <= soc_i <= soc_top (soc_floor = max(grid min, SoC_min) may lie between nodes; soc_top is a node) and speed nodes j with v_j <= limit_mps of the stage; every other state is infeasible (J = inf)",
    "arcs: every feasible row of the stage's transitions table (v_mps = v_j); v_next_mps <= next_limit_mps is already applied",
    "battery over an arc from SoC node s (its circuit: the row of soc_nodes.csv): I = (voc - sqrt(voc^2 - 4*r0*p_batt))/(2*r0), infeasible if the root is imaginary or I > i_max; if I >= i_min and s - I*dt/C_nom <= soc_top, take it; otherwise the arc charges harder than the battery may take: with I_low = min(0, max(i_min, -(soc_top - s)*C_nom/dt)), the arc is infeasible if p_floor_w <= p_batt or I(p_floor_w) < I_low (or imaginary), else I = I_low, p_eff = voc*I_low - r0*I_low^2, and the stage cost rises by gamma/(fuel_norm_gps*fuel_lhv_jpg)*(p_eff - p_batt)*dt; SoC_next = s - I*dt/C_nom",
    "recursion: J_k(j, i) = min over arcs of stage_cost (+ the rise above) + J_{k+1}(SoC_next, v_next); J_N = 0 for v = 0 and soc_terminal <= SoC <= soc_top (knot at max(soc_terminal, soc_floor), value 0), inf otherwise",
    "interpolation of J_{k+1} at (SoC, v): x = (SoC - soc_min_grid)/soc_step (a fractional node index), infeasible outside [-1e-9, n_soc - 1 + 1e-9], then clamped to [0, n_soc - 1]; v located on the speed nodes: lo with v_lo <= v < v_lo+1, w = (v - v_lo)/(v_lo+1 - v_lo), w < 1e-9 -> w = 0, w > 1 - 1e-9 -> (lo + 1, 0)",
    "slice: with w = 0 the row lo and its knot; otherwise node values a + w*(b - a) where both rows are finite (inf elsewhere), and the knot: infeasible if either row's boundary is inf, else x_b = max of the two boundaries (as indices), value = f_lo + w*(f_hi - f_lo) with f the row's 1-D rule at x_b (infeasible if either is inf)",
    "1-D rule at x with knot (x_b, v_b): inf if x < x_b - 1e-10; i0 = floor(x), t = x - i0, a = node i0, b = node i0 + 1 (if i0 is the last node: a if finite, else the knot rule); both finite: a + t*(b - a); a finite, b inf: a if t < 1e-9, else inf; a inf, b finite: b if t > 1 - 1e-9, else (span = i0 + 1 - x_b) b if span <= 1e-9, else v_b + max(x - x_b, 0)/span*(b - v_b); both inf (knot rule): v_b if |x - x_b| <= 1e-9, else inf",
    "knots: taken from knots.csv (the solver propagates each row's boundary backwards through the battery dynamics: the least SoC from which an arc lands on the next slice's boundary, one fixed-point step of SoC = B + I(SoC)*dt/C_nom, floored at soc_floor where the value is evaluated with every arc at soc_floor); the backward value is the rule above applied to J_0 at (SoC0, 0); a table stored only at checkpoints (--memory-mib) lists the knots of the stored stages",
];

/// Writes the files (the knots only when `ctg` is given); returns how many.
pub fn export(
    problem: &Problem,
    ctg: Option<&super::CostToGo>,
    dir: &Path,
) -> std::io::Result<usize> {
    std::fs::create_dir_all(dir)?;
    let grid = &problem.grid;
    let model = stage_model(problem);
    let nodes = SocNodes::new(problem);
    let mut files = 0;

    let problem_json = serde_json::json!({
        "route": problem.course.name,
        "ds_m": problem.course.ds_m,
        "n_stages": problem.course.n_stages(),
        "soc_nodes": nodes.soc,
        "speed_nodes_mps": grid.speed_mps.values(),
        "accel_mps2": grid.accel_mps2,
        "engine_power_w": grid.engine_power_w,
        "gamma": problem.cost.gamma,
        "fuel_norm_gps": problem.cost.fuel_norm_gps,
        "soc_terminal": problem.cost.soc_terminal,
        "aux_power_w": problem.cost.aux_power_w,
        "fuel_lhv_jpg": problem.vehicle.engine.fuel_lhv_jpg,
        "capacity_c": problem.vehicle.battery.capacity_c,
        "soc_floor": problem.soc_window().0,
        "soc_top": problem.soc_window().1,
        "soc_min_grid": grid.soc.min,
        "soc_step": grid.soc.step,
        "stage_cost": "(gamma*(fuel_gps + p_batt_w/fuel_lhv_jpg)/fuel_norm_gps + (1-gamma))*dt_s",
        "initial_state": "v = 0 at stage 0; SoC given by the caller",
        "rules": RULES,
    });
    std::fs::write(
        dir.join("problem.json"),
        serde_json::to_string_pretty(&problem_json).map_err(std::io::Error::other)?,
    )?;
    files += 1;

    let mut soc_csv = String::from("soc,voc_v,r0_ohm,i_max_a,i_min_a\n");
    for i in 0..grid.soc.n {
        let _ = writeln!(
            soc_csv,
            "{},{},{},{},{}",
            nodes.soc[i],
            nodes.voc[i],
            nodes.r0x4[i] / 4.0,
            nodes.i_max[i],
            nodes.i_min[i]
        );
    }
    std::fs::write(dir.join("soc_nodes.csv"), soc_csv)?;
    files += 1;

    let mut ids: HashMap<Condition, usize> = HashMap::new();
    let mut stages = String::from("stage,s_m,limit_mps,next_limit_mps,grade_rad,condition\n");
    let c = &problem.course;
    for k in 0..c.n_stages() {
        let key = Condition::of_stage(problem, k);
        let next_id = ids.len();
        let id = *ids.entry(key).or_insert(next_id);
        let _ = writeln!(
            stages,
            "{k},{},{},{},{},{id}",
            k as f64 * c.ds_m,
            c.limit_mps[k],
            c.limit_mps[k + 1],
            c.grade_rad[k]
        );
        if id == next_id {
            std::fs::write(
                dir.join(format!("transitions_{id}.csv")),
                transitions_csv(problem, &model, k),
            )?;
            files += 1;
        }
    }
    std::fs::write(dir.join("stages.csv"), stages)?;
    files += 1;
    if let Some(ctg) = ctg {
        let n_states = grid.n_states();
        let n_v = grid.speed_mps.len();
        let mut knots = String::from("stage,speed_node,boundary_soc,knot_value\n");
        for k in 0..=c.n_stages() {
            let Some(t) = ctg.table(k) else { continue };
            for j in 0..n_v {
                let _ = writeln!(
                    knots,
                    "{k},{j},{},{}",
                    t[n_states + j],
                    t[n_states + n_v + j]
                );
            }
        }
        std::fs::write(dir.join("knots.csv"), knots)?;
        files += 1;
    }
    Ok(files)
}

fn transitions_csv(problem: &Problem, model: &super::model::StageModel<'_>, k: usize) -> String {
    let grid = &problem.grid;
    let (limit, next_limit, grade) = (
        problem.course.limit_mps[k],
        problem.course.limit_mps[k + 1],
        problem.course.grade_rad[k],
    );
    let mut out = String::from(
        "v_mps,slot,a_mps2,p_ice_w,feasible,reason,v_next_mps,dt_s,fuel_gps,p_batt_w,stage_cost,p_floor_w\n",
    );
    for &v in grid.speed_mps.values() {
        for q in 0..=grid.accel_mps2.len() {
            let Some(a) = accel_of_slot(problem, model, q, v, next_limit) else {
                continue;
            };
            for &p in &grid.engine_power_w {
                let row = if v > limit + 1e-9 {
                    format!("{v},{q},{a},{p},0,above_limit,,,,,,")
                } else {
                    match model.next_speed_mps(v, a) {
                        Some(vn) if vn > next_limit + 1e-9 || vn > grid.speed_mps.last() + 1e-9 => {
                            format!("{v},{q},{a},{p},0,next_above_limit,{vn},,,,,")
                        }
                        _ => match model.transition(v, a, p, grade) {
                            Ok(t) => format!(
                                "{v},{q},{a},{p},1,,{},{},{},{},{},{}",
                                t.next_speed_mps,
                                t.dt_s,
                                t.fuel_gps,
                                t.p_batt_w,
                                problem.stage_cost(t.fuel_gps, t.p_batt_w, t.dt_s),
                                t.p_floor_w
                            ),
                            Err(e) => format!("{v},{q},{a},{p},0,{},,,,,,", e.code()),
                        },
                    }
                };
                out.push_str(&row);
                out.push('\n');
            }
        }
    }
    out
}
