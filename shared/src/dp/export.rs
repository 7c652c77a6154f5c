//! `phevlab solve --export-problem <dir>`: the discretised problem in plain CSV/JSON, so that
//! another DP tool can solve exactly the same problem and the answers can be compared.
//!
//! Files (all SI):
//! - `problem.json`: grids (SoC nodes, speed nodes, accelerations, engine powers), ds, γ, ṁ_norm,
//!   SoC_T, LHV, C_nom, the stage-cost formula and the conventions below.
//! - `stages.csv`: `stage,s_m,limit_mps,next_limit_mps,grade_rad,condition` for k = 0..N−1.
//! - `soc_nodes.csv`: per SoC node the circuit values `soc,voc_v,r0_ohm,i_max_a,i_min_a`.
//! - `transitions_<condition>.csv`: for every speed node × control slot × engine power:
//!   `v_mps,slot,a_mps2,p_ice_w,feasible,reason,v_next_mps,dt_s,fuel_gps,p_batt_w,stage_cost`.
//!   Slot n_a (past the acceleration grid) is the exact stop, a = −v²/(2·ds), offered only before
//!   a stop.
//!
//! Conventions a reproducing tool must follow: SoC_{k+1} = SoC − I·dt/C_nom with
//! I = (V_oc − sqrt(V_oc² − 4·P_batt·R_0))/(2·R_0) at the SoC node (infeasible when the root is
//! imaginary or I outside [i_min, i_max]); v_{k+1} ≤ next_limit; the cost-to-go is interpolated
//! bilinearly (speed first, then SoC), and an interpolation whose stencil has an infinite node with
//! non-zero weight (weights within 1e-9 of 0 or 1 snap to the node) is infeasible; J_N = 0 for
//! v_N = 0 and SoC_N ≥ SoC_T, infinite otherwise.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use super::problem::Problem;
use super::solver::{stage_model, SocNodes};
use super::table::{accel_of_slot, Condition};

/// Writes the files; returns how many.
pub fn export(problem: &Problem, dir: &Path) -> std::io::Result<usize> {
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
        "stage_cost": "(gamma*(fuel_gps + p_batt_w/fuel_lhv_jpg)/fuel_norm_gps + (1-gamma))*dt_s",
        "initial_state": "v = 0 at stage 0; SoC given by the caller",
        "interpolation": "bilinear, speed then SoC; a stencil with an infinite node of non-zero weight is infeasible; weights within 1e-9 of 0 or 1 snap",
        "terminal": "J_N = 0 if v_N = 0 and SoC_N >= soc_terminal, else infinite",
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
        "v_mps,slot,a_mps2,p_ice_w,feasible,reason,v_next_mps,dt_s,fuel_gps,p_batt_w,stage_cost\n",
    );
    for &v in grid.speed_mps.values() {
        for q in 0..=grid.accel_mps2.len() {
            let Some(a) = accel_of_slot(problem, model, q, v, next_limit) else {
                continue;
            };
            for &p in &grid.engine_power_w {
                let row = if v > limit + 1e-9 {
                    format!("{v},{q},{a},{p},0,above_limit,,,,,")
                } else {
                    match model.next_speed_mps(v, a) {
                        Some(vn) if vn > next_limit + 1e-9 || vn > grid.speed_mps.last() + 1e-9 => {
                            format!("{v},{q},{a},{p},0,next_above_limit,{vn},,,,")
                        }
                        _ => match model.transition(v, a, p, grade) {
                            Ok(t) => format!(
                                "{v},{q},{a},{p},1,,{},{},{},{},{}",
                                t.next_speed_mps,
                                t.dt_s,
                                t.fuel_gps,
                                t.p_batt_w,
                                problem.stage_cost(t.fuel_gps, t.p_batt_w, t.dt_s)
                            ),
                            Err(e) => format!("{v},{q},{a},{p},0,{},,,,,", e.code()),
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
