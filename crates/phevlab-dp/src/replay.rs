//! Replays a DP plan (the per-stage trajectory of `phevlab solve --out`) in the time-domain
//! plant of Fig. 2.31, so that what the optimiser promises can be checked against what the
//! vehicle model does with it.
//!
//! The plan fixes, per stage of length ds, the acceleration a_k and the engine power P_ICE,k
//! (engine on its optimal operating line, or off). The replay follows the plan's speed profile in
//! space, v_ref(s)² = v_k² + 2·a_k·(s − s_k) (Eq. 3.13), with the feed-forward acceleration a_k
//! and a proportional correction of the speed error; at each step the stage model of the DP
//! (Eqs. 3.17-3.30, at the step's speed, with the plan's engine power) turns that acceleration
//! into the plant's inputs (ω_ICE, T_MGA, T_MGB, F_brake), and the plant applies its own battery
//! limits (Eqs. 2.25-2.30) and charge limit. Named modelling steps where the replay differs from
//! the plan: the plant's explicit Euler in time instead of the plan's constant acceleration in
//! space, machine powers at each step's mean speed instead of the stage's mean speed, and at each
//! stop (and the end) the van is brought to rest on the stop's node once it is within one step of
//! it, or crawls within 2 m of it below 0.2 m/s (the plan stops there exactly); where the plan's
//! (a_k, P_ICE,k) is at a machine limit and infeasible at the step's speed, the plan's engine
//! power is kept and the acceleration cut to the highest feasible one (`highest_feasible`); and
//! where the replay reaches SoC_min before the plan, the engine covers (`engine_cover`).
//!
//! Guarantees: no allocation in the loop beyond the preallocated series; an error, never a
//! panic, on a plan that does not fit the course.
//!
//! Boundary: the floor above both [`crate::sim`] (the plant) and [`crate`] (the stage model,
//! the course), so that neither of those depends on the other through it (`dp::studies` uses
//! `sim` for its baseline drive; `sim` uses nothing of `dp`).

use crate::model::StageModel;
use crate::sim::metrics::SimMetrics;
use crate::sim::run::{SimError, SimResult};
use crate::sim::series::SimSeries;
use crate::sim::step::{Plant, PlantState, StepInput, ENGINE_STOPPED_RADPS};
use crate::vehicle::battery::terminal_power_at_current_w;
use crate::vehicle::Vehicle;
use crate::Course;

/// One node of a plan with the control applied over the stage that follows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanNode {
    pub s_m: f64,
    pub v_mps: f64,
    pub soc: f64,
    pub a_mps2: f64,
    pub p_ice_w: f64,
    pub fuel_gps: f64,
    pub p_batt_w: f64,
    pub dt_s: f64,
}

/// A plan: N + 1 nodes at s_k = k·ds (the last one the end, at rest).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub nodes: Vec<PlanNode>,
}

/// What a plan itself says it costs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanTotals {
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub travel_time_s: f64,
    pub soc_initial: f64,
    pub soc_final: f64,
}

/// Why a plan cannot be read or replayed.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("plan {file}: {message}")]
    Read { file: String, message: String },
    #[error("plan: {0}")]
    Course(String),
    #[error(transparent)]
    Sim(#[from] SimError),
}

const FIELDS: [&str; 8] = [
    "s_m", "v_mps", "soc", "a_mps2", "p_ice_w", "fuel_gps", "p_batt_w", "dt_s",
];

impl Plan {
    /// From the trajectory CSV of `phevlab solve --out plan.csv` (columns by name).
    pub fn from_csv_str(text: &str, file: &str) -> Result<Plan, PlanError> {
        let err = |message: String| PlanError::Read {
            file: file.to_owned(),
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = reader.headers().map_err(|e| err(e.to_string()))?.clone();
        let mut cols = [0usize; 8];
        for (c, name) in cols.iter_mut().zip(FIELDS) {
            *c = headers
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| err(format!("no column `{name}`")))?;
        }
        let mut nodes = Vec::new();
        for (line, record) in reader.records().enumerate() {
            let record = record.map_err(|e| err(e.to_string()))?;
            let mut v = [0.0; 8];
            for (x, (&c, name)) in v.iter_mut().zip(cols.iter().zip(FIELDS)) {
                let cell = record.get(c).unwrap_or("");
                *x = cell.parse().map_err(|_| {
                    err(format!(
                        "row {}: `{name}` = `{cell}` is not a number",
                        line + 2
                    ))
                })?;
            }
            nodes.push(node_of(v));
        }
        Plan::checked(nodes, file)
    }

    /// From the trajectory JSON of `phevlab solve --out plan.json` (an array of objects).
    pub fn from_json_str(text: &str, file: &str) -> Result<Plan, PlanError> {
        let err = |message: String| PlanError::Read {
            file: file.to_owned(),
            message,
        };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| err(e.to_string()))?;
        let rows = value
            .as_array()
            .ok_or_else(|| err("expected an array of trajectory points".into()))?;
        let mut nodes = Vec::with_capacity(rows.len());
        for (i, row) in rows.iter().enumerate() {
            let mut v = [0.0; 8];
            for (x, name) in v.iter_mut().zip(FIELDS) {
                *x = row[name]
                    .as_f64()
                    .ok_or_else(|| err(format!("point {i}: `{name}` missing or not a number")))?;
            }
            nodes.push(node_of(v));
        }
        Plan::checked(nodes, file)
    }

    fn checked(nodes: Vec<PlanNode>, file: &str) -> Result<Plan, PlanError> {
        let err = |message: String| PlanError::Read {
            file: file.to_owned(),
            message,
        };
        if nodes.len() < 3 {
            return Err(err(format!("{} nodes; a plan has at least 3", nodes.len())));
        }
        for (i, w) in nodes.windows(2).enumerate() {
            let ok = w[1].s_m > w[0].s_m
                && w[0].dt_s > 0.0
                && w[0].v_mps >= 0.0
                && (0.0..=1.0).contains(&w[0].soc)
                && w[0].a_mps2.is_finite()
                && w[0].p_ice_w >= 0.0;
            if !ok {
                return Err(err(format!(
                    "node {i} (s = {} m) is not a plan node: need increasing s, dt > 0, v ≥ 0, SoC in [0, 1], P_ICE ≥ 0",
                    w[0].s_m
                )));
            }
        }
        Ok(Plan { nodes })
    }

    /// From the solver's trajectory in memory.
    pub fn from_points(points: &[crate::protocol::trajectory::TrajectoryPoint]) -> Plan {
        Plan {
            nodes: points
                .iter()
                .map(|p| PlanNode {
                    s_m: p.s_m,
                    v_mps: p.v_mps,
                    soc: p.soc,
                    a_mps2: p.a_mps2,
                    p_ice_w: p.p_ice_w,
                    fuel_gps: p.fuel_gps,
                    p_batt_w: p.p_batt_w,
                    dt_s: p.dt_s,
                })
                .collect(),
        }
    }

    /// The plan's own totals (Eqs. 2.34, 2.36 over its stages).
    pub fn totals(&self) -> PlanTotals {
        let stages = &self.nodes[..self.nodes.len() - 1];
        PlanTotals {
            fuel_g: stages.iter().map(|n| n.fuel_gps * n.dt_s).sum(),
            battery_kwh: stages.iter().map(|n| n.p_batt_w * n.dt_s).sum::<f64>()
                / crate::units::J_PER_KWH,
            travel_time_s: stages.iter().map(|n| n.dt_s).sum(),
            soc_initial: self.nodes[0].soc,
            soc_final: self.nodes[self.nodes.len() - 1].soc,
        }
    }
}

fn node_of(v: [f64; 8]) -> PlanNode {
    PlanNode {
        s_m: v[0],
        v_mps: v[1],
        soc: v[2],
        a_mps2: v[3],
        p_ice_w: v[4],
        fuel_gps: v[5],
        p_batt_w: v[6],
        dt_s: v[7],
    }
}

/// Below this speed and within this distance of a stop node, the van is at the stop (explicit
/// Euler may bring it to rest a little before the node the plan stops on).
const STOP_SNAP_SPEED_MPS: f64 = 0.2;
const STOP_SNAP_DISTANCE_M: f64 = 2.0;

/// The replay's accelerations stay within the thesis's comfort bounds (§3.2).
const A_MIN_MPS2: f64 = -3.0;
const A_MAX_MPS2: f64 = 2.4;

/// Where the plan's battery power exceeds what the battery may deliver this step (the van
/// reached SoC_min a little earlier than the plan did), the engine covers the difference: the
/// least engine power on the optimal operating line, above the plan's, that brings the battery
/// within its limit, so that the plan's speed is kept. A named modelling step of the replay.
/// The engine's maximum need not be feasible at this speed (ω_MGA, Eq. 3.25, or T_MGB^max,
/// Eq. 3.29, can refuse it), so the powers above the plan's are scanned upwards for the first
/// that the stage model accepts within the limit, and the step before it is refined by
/// bisection. Where no engine power can, the plant's limits cut the torque.
fn engine_cover(
    model: &StageModel<'_>,
    v: f64,
    a: f64,
    grade: f64,
    tr: crate::model::Transition,
    limit_w: f64,
) -> Option<crate::model::Transition> {
    if tr.p_batt_w <= limit_w {
        return Some(tr);
    }
    let max_w = model.vehicle.engine.ool().max_power_w;
    let within = |p: f64| {
        model
            .transition(v, a, p, grade)
            .ok()
            .filter(|t| t.p_batt_w <= limit_w)
    };
    let planned_w = (tr.engine_torque_nm * tr.engine_speed_radps).max(0.0);
    let step_w = (max_w - planned_w) / ENGINE_COVER_SCAN as f64;
    scan_then_bisect(planned_w, step_w, ENGINE_COVER_SCAN, within).map(|(_, t)| t)
}

/// Engine powers scanned between the plan's and the engine's maximum by [`engine_cover`].
const ENGINE_COVER_SCAN: usize = 32;
/// Bisection steps of [`engine_cover`] and [`highest_feasible`] (a bracket of 2.6 kW or
/// 0.3 m/s² narrowed 2³⁰-fold).
const BISECTION_STEPS: usize = 30;
/// Accelerations scanned downwards by [`highest_feasible`].
const ACCEL_SCAN: usize = 16;

/// The stage at the highest acceleration in [`a_floor`, `a`] that the stage model accepts with
/// engine power `engine_power_w` at speed `v`: `a` itself where it is feasible, else the first
/// feasible one of a downward scan, refined by bisection towards `a`. A named modelling step of
/// the replay: where the plan's (a_k, P_ICE,k) is at a machine limit (T_MGB^max of Eq. 3.29 at
/// full engine power, say) and the replay's speed differs a little from the plan's, the plan's
/// engine power is kept and the acceleration is cut to what the machines deliver, as the plant's
/// torque limits (Eq. 2.30) would cut it. (Switching the engine off instead would draw the
/// engine's whole power from the battery: 85 kW more in a full-power launch on Route 19.)
fn highest_feasible(
    model: &StageModel<'_>,
    v: f64,
    a: f64,
    a_floor: f64,
    engine_power_w: f64,
    grade: f64,
) -> Option<(f64, crate::model::Transition)> {
    let at = |a: f64| model.transition(v, a, engine_power_w, grade).ok();
    if let Some(t) = at(a) {
        return Some((a, t));
    }
    if a <= a_floor {
        return None;
    }
    let step = (a - a_floor) / ACCEL_SCAN as f64;
    scan_then_bisect(a, -step, ACCEL_SCAN, at)
}

/// The first of `from + step·i` (i = 1..=n) that `feasible` accepts, then the boundary between
/// it and the point one step before (refused) narrowed by bisection, keeping the feasible side:
/// the feasible end and its value. [`engine_cover`] scans engine powers upwards with it,
/// [`highest_feasible`] accelerations downwards.
fn scan_then_bisect<T>(
    from: f64,
    step: f64,
    n: usize,
    feasible: impl Fn(f64) -> Option<T>,
) -> Option<(f64, T)> {
    let (mut ok, mut refused, mut best) = (1..=n).find_map(|i| {
        let x = from + step * i as f64;
        feasible(x).map(|t| (x, x - step, t))
    })?;
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (ok + refused);
        match feasible(mid) {
            Some(t) => {
                ok = mid;
                best = t;
            }
            None => refused = mid,
        }
    }
    Some((ok, best))
}

/// Gain of the speed correction, 1/s (a 0.5 s time constant on top of the plan's acceleration).
const SPEED_GAIN_PER_S: f64 = 2.0;

/// Drives `plan` over `course` (the course it was solved on: its grades and stops) from rest at
/// the plan's initial SoC, with auxiliary power `aux_power_w` and steps of `dt_s`.
pub fn replay_plan(
    vehicle: &Vehicle,
    course: &Course,
    plan: &Plan,
    aux_power_w: f64,
    dt_s: f64,
) -> Result<SimResult, PlanError> {
    let n = course.n_stages();
    if plan.nodes.len() != n + 1 {
        return Err(PlanError::Course(format!(
            "the plan has {} nodes; the course `{}` has {} stages (N + 1 = {} nodes)",
            plan.nodes.len(),
            course.name,
            n,
            n + 1
        )));
    }
    if !(dt_s > 0.0 && dt_s <= 2.0) {
        return Err(SimError::TimeStep { value: dt_s }.into());
    }
    if !crate::limits::AUX_POWER_W.contains(aux_power_w) {
        return Err(SimError::AuxPower { value: aux_power_w }.into());
    }
    let ds = course.ds_m;
    let soc0 = plan.nodes[0].soc;
    let plant = Plant::new(vehicle);
    let m_eq = plant.equivalent_mass_kg;
    let length = course.length_m();
    let limit_s = plan.totals().travel_time_s * 3.0 + 600.0;
    let max_steps = (limit_s / dt_s).ceil() as usize;
    let mut series = SimSeries::with_capacity(
        ((plan.totals().travel_time_s / dt_s) as usize + 64).min(max_steps),
    );
    let initial = PlantState::at_rest(vehicle, soc0);
    let mut state = initial;
    let mut engine_starts = 0u32;
    let mut engine_was_on = false;
    let mut finished = false;
    for _ in 0..max_steps {
        let s = state.distance_m;
        let k = ((s / ds + 1e-9).floor() as usize).min(n - 1);
        let node = &plan.nodes[k];
        let next = &plan.nodes[k + 1];
        // At a stop node (or the end) within one step: at rest on the node, as the plan.
        let stop_ahead = course.limit_mps[k + 1] == 0.0;
        let to_node = (k + 1) as f64 * ds - s;
        let crawling = state.speed_mps < STOP_SNAP_SPEED_MPS && to_node < STOP_SNAP_DISTANCE_M;
        if stop_ahead
            && next.v_mps == 0.0
            && (to_node <= (state.speed_mps * dt_s).max(1e-6) || crawling)
        {
            state.distance_m = (k + 1) as f64 * ds;
            state.speed_mps = 0.0;
            if k + 1 == n {
                finished = true;
                break;
            }
            continue;
        }
        let v_ref = (node.v_mps * node.v_mps + 2.0 * node.a_mps2 * (s - node.s_m))
            .max(0.0)
            .sqrt();
        let grade = course.grade_rad[k];
        let a_cmd = (node.a_mps2 + SPEED_GAIN_PER_S * (v_ref - state.speed_mps))
            .clamp(A_MIN_MPS2, A_MAX_MPS2);
        let v = state.speed_mps;
        // The DP's stage model over this step's distance, with the plan's engine power.
        let step_m = (v * dt_s + 0.5 * a_cmd.max(0.0) * dt_s * dt_s).max(1e-3);
        let model = StageModel::new(vehicle, step_m, aux_power_w, vehicle.battery.soc_min, &[]);
        let stop_a = -v * v / (2.0 * step_m);
        // What the battery may deliver this step (the plant's exact Eqs. 2.25-2.26).
        let bat = &vehicle.battery;
        let (voc, r0) = (bat.voc_v(state.soc), bat.r0_ohm(state.soc));
        let limit_w = terminal_power_at_current_w(
            voc,
            r0,
            bat.soc_headroom_current_a(state.soc, dt_s)
                .min((voc - bat.v_min) / r0),
        );
        // The commanded acceleration, else the plan's, else coasting at most, each cut to what
        // the machines deliver (`highest_feasible`): the first that the battery (with the
        // engine's help) can deliver, with the plan's engine power before the engine off.
        let a_floor = stop_a.max(A_MIN_MPS2);
        let mut fallback = None;
        let mut transition = None;
        let engine_powers_w = [node.p_ice_w, 0.0];
        let engine_choices = if node.p_ice_w > 0.0 {
            &engine_powers_w[..]
        } else {
            &engine_powers_w[1..]
        };
        'choice: for &p_ice_w in engine_choices {
            for a in [a_cmd, node.a_mps2, node.a_mps2.min(0.0)] {
                let a = a.max(stop_a);
                let Some((a, tr)) = highest_feasible(&model, v, a, a_floor, p_ice_w, grade) else {
                    continue;
                };
                if let Some(tr) = engine_cover(&model, v, a, grade, tr, limit_w) {
                    transition = Some(tr);
                    break 'choice;
                }
                fallback.get_or_insert(tr);
            }
        }
        let transition = transition.or(fallback);
        let input = match transition {
            Some(tr) => StepInput {
                engine_radps: tr.engine_speed_radps,
                mga_torque_nm: tr.mga_torque_nm,
                mgb_torque_nm: tr.mgb_torque_nm,
                aux_w: aux_power_w,
                grade_rad: grade,
                brake_n: tr.brake_force_n,
            },
            // Standing (or a command the stage model refuses): hold with the brake.
            None => StepInput {
                aux_w: aux_power_w,
                grade_rad: grade,
                brake_n: (m_eq * (-a_cmd).max(0.0)).max(if v <= 1e-9 { 1e4 } else { 0.0 }),
                ..StepInput::default()
            },
        };
        let on = input.engine_radps > ENGINE_STOPPED_RADPS;
        if on && !engine_was_on {
            engine_starts += 1;
        }
        engine_was_on = on;
        let signals = plant.step(&mut state, &input, dt_s);
        series.push(&signals, v_ref, grade);
        if state.distance_m >= length - 1e-9 {
            finished = true;
            break;
        }
    }
    if !finished {
        return Err(SimError::RouteNotFinished {
            route: course.name.clone(),
            limit_s,
            position_m: state.distance_m,
            length_m: length,
        }
        .into());
    }
    let metrics = SimMetrics::from_run(vehicle, &series, &initial, &state, dt_s, engine_starts);
    Ok(SimResult {
        series,
        initial,
        final_state: state,
        metrics,
    })
}

#[cfg(test)]
mod tests;
