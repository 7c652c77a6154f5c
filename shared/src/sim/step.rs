//! One forward step of the open-loop vehicle model of Fig. 2.31: inputs ω_ICE, T_MGA, T_MGB,
//! P_AUX, α, F_brake; states SoC and v; every intermediate signal returned.
//!
//! Guarantees: the step never allocates and never panics; the battery power it returns is the
//! one that moves the SoC (I·V_BATT = P_BATT,new exactly, Eqs. 2.2-2.4), so energy bookkeeping
//! closes to rounding; v never becomes negative; machine torques stay within their limits
//! (Eq. 2.30 / 3.29); while any machine spins, P_BATT,new respects the discharge limits of
//! Eqs. (2.25)-(2.27) and the charge limit; a machine at standstill that the limit would cut is
//! switched off (zero torque and power). P_AUX alone is never cut: at standstill with the engine
//! off no machine can cover it, and it then draws the pack regardless (the EMS starts the engine
//! in CS long before).

use crate::vehicle::motor::Motor;
use crate::vehicle::Vehicle;

/// Below this |ω| (rad/s) a machine's torque cannot change its power (Eq. 2.29 divides by ω).
pub const MIN_CORRECTION_SPEED_RADPS: f64 = 1.0;
/// Engine speeds at or below this are "stopped" (Eq. 2.13).
pub const ENGINE_STOPPED_RADPS: f64 = 0.1;

/// The model inputs of one step (Fig. 2.3 / 2.31).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInput {
    /// ω_ICE, rad/s (≤ 0.1: engine stopped).
    pub engine_radps: f64,
    pub mga_torque_nm: f64,
    pub mgb_torque_nm: f64,
    pub aux_w: f64,
    /// α, rad.
    pub grade_rad: f64,
    /// F_brake ≥ 0, N.
    pub brake_n: f64,
}

/// The two model states plus the bookkeeping the next step needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    pub time_s: f64,
    pub soc: f64,
    pub speed_mps: f64,
    /// V_BATT of the previous step, for the limits of Eqs. (2.25)-(2.26).
    pub v_batt_prev_v: f64,
    pub distance_m: f64,
}

impl PlantState {
    /// At rest at `soc`; V_BATT(t−1) starts at the open-circuit voltage.
    pub fn at_rest(vehicle: &Vehicle, soc: f64) -> PlantState {
        PlantState { time_s: 0.0, soc, speed_mps: 0.0, v_batt_prev_v: vehicle.battery.voc_v(soc), distance_m: 0.0 }
    }
}

/// Every signal of one step, at the step's start state (SoC, v, s) and over the step (the rest).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepSignals {
    pub time_s: f64,
    pub speed_mps: f64,
    pub soc: f64,
    pub distance_m: f64,
    pub wheel_radps: f64,
    pub engine_radps: f64,
    pub mga_radps: f64,
    pub mgb_radps: f64,
    pub engine_torque_nm: f64,
    pub mga_torque_nm: f64,
    pub mgb_torque_nm: f64,
    pub output_torque_nm: f64,
    pub mga_power_w: f64,
    pub mgb_power_w: f64,
    pub aux_w: f64,
    /// P_BATT,new (Eq. 2.27 and the charge limit).
    pub battery_power_w: f64,
    pub battery_current_a: f64,
    pub battery_voltage_v: f64,
    pub fuel_rate_gps: f64,
    pub road_load_n: f64,
    /// F_brake applied, including any regen the charge limit moved to the friction brake.
    pub brake_n: f64,
    pub acceleration_mps2: f64,
    /// The discharge limits of Eqs. (2.25)-(2.27) cut the battery power this step.
    pub discharge_limited: bool,
    /// The charge limit cut regeneration this step.
    pub charge_limited: bool,
}

/// The vehicle model with the constants of its equations precomputed.
#[derive(Debug, Clone)]
pub struct Plant<'a> {
    pub vehicle: &'a Vehicle,
    /// M_eq, Eq. (2.20).
    pub equivalent_mass_kg: f64,
    pub wheel_radius_m: f64,
    /// (n_T/n_B)·τ_FD.
    pub mgb_factor: f64,
    /// (n_R/n_S)·(n_T/n_R̄)·τ_FD.
    pub ring_factor: f64,
    /// (n_S+n_R)/n_S.
    pub carrier_factor: f64,
}

impl<'a> Plant<'a> {
    pub fn new(vehicle: &'a Vehicle) -> Plant<'a> {
        let t = &vehicle.transmission;
        Plant {
            vehicle,
            equivalent_mass_kg: vehicle.equivalent_mass_kg(),
            wheel_radius_m: vehicle.body.wheel_radius_m,
            mgb_factor: t.mgb_factor(),
            ring_factor: t.ring_to_wheel_factor(),
            carrier_factor: t.carrier_factor(),
        }
    }

    /// Advances `state` by `dt_s` under `u` (explicit Euler on SoC and v) and returns the signals.
    #[inline]
    pub fn step(&self, state: &mut PlantState, u: &StepInput, dt_s: f64) -> StepSignals {
        let veh = self.vehicle;
        let (bat, mga, mgb, tr) = (&veh.battery, &veh.mga, &veh.mgb, &veh.transmission);
        let v = state.speed_mps;
        let soc = state.soc;

        // Speeds, Eqs. (2.10)-(2.12).
        let wheel_radps = v / self.wheel_radius_m;
        let engine_radps = if u.engine_radps > ENGINE_STOPPED_RADPS { u.engine_radps } else { 0.0 };
        let mgb_radps = self.mgb_factor * wheel_radps;
        let mga_radps = self.carrier_factor * engine_radps - self.ring_factor * wheel_radps;

        // Commands within the machines' torque limits (Eqs. 2.30, 3.29).
        let mga_max_nm = mga.max_torque_nm(mga_radps);
        let mgb_max_nm = mgb.max_torque_nm(mgb_radps);
        let mut mga_torque_nm = u.mga_torque_nm.clamp(-mga_max_nm, mga_max_nm);
        let mut mgb_torque_nm = u.mgb_torque_nm.clamp(-mgb_max_nm, mgb_max_nm);
        // While the engine runs, MGA cannot ask it for more than T_ICE^max (Eq. 2.13, 3.27).
        let mga_floor_nm = if engine_radps > 0.0 {
            (-veh.engine.max_torque_nm(engine_radps) / self.carrier_factor).max(-mga_max_nm)
        } else {
            -mga_max_nm
        };
        mga_torque_nm = mga_torque_nm.max(mga_floor_nm);

        // Electrical powers, Eqs. (2.6), (2.7), (2.5).
        let mut mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
        let mut mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
        let mut battery_power_w = mga_power_w + mgb_power_w + u.aux_w;

        // Circuit values at SoC(t−1), used by Eqs. (2.26), (2.2) and (2.4).
        let voc_v = bat.voc_v(soc);
        let r0_ohm = bat.r0_ohm(soc);

        // Discharge limits, Eqs. (2.25)-(2.27), from the previous step's SoC and V_BATT.
        let soc_limit_w = (soc - bat.soc_min) / (dt_s / bat.capacity_c) * state.v_batt_prev_v;
        let ocv_limit_w = (voc_v - bat.v_min) / r0_ohm * state.v_batt_prev_v;
        let limit_w = soc_limit_w.min(ocv_limit_w);
        let mut discharge_limited = false;
        if battery_power_w > limit_w {
            discharge_limited = true;
            // Eqs. (2.28)-(2.30): the corrected MGA torque, then everything downstream recomputed.
            if mga_radps.abs() > MIN_CORRECTION_SPEED_RADPS {
                let t_new = torque_for_power(mga, mga_radps, mga_torque_nm, limit_w - mgb_power_w - u.aux_w);
                mga_torque_nm = t_new.clamp(mga_floor_nm, mga_max_nm);
                mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            // Beyond the thesis: when MGA alone cannot (it stands still or saturates), MGB's
            // traction is cut the same way, so the limit holds whenever a machine spins.
            if battery_power_w > limit_w && mgb_radps.abs() > MIN_CORRECTION_SPEED_RADPS {
                let t_new = torque_for_power(mgb, mgb_radps, mgb_torque_nm, limit_w - mga_power_w - u.aux_w);
                mgb_torque_nm = t_new.clamp(-mgb_max_nm, mgb_max_nm);
                mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            // At standstill Eq. (2.29) cannot correct anything: a machine there is switched off
            // (no torque, its inverter disabled), as a BMS does at the pack's limit.
            if battery_power_w > limit_w && mga_radps.abs() <= MIN_CORRECTION_SPEED_RADPS {
                mga_torque_nm = 0.0;
                mga_power_w = 0.0;
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            if battery_power_w > limit_w && mgb_radps.abs() <= MIN_CORRECTION_SPEED_RADPS {
                mgb_torque_nm = 0.0;
                mgb_power_w = 0.0;
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
        }

        // Charge limit: regeneration beyond it goes to the friction brake.
        let charge_current_a = -bat.max_charge_current_a;
        let charge_limit_w = charge_current_a * (voc_v - charge_current_a * r0_ohm).min(bat.v_max);
        let mut charge_limited = false;
        let mut brake_n = u.brake_n.max(0.0);
        if battery_power_w < charge_limit_w {
            charge_limited = true;
            let before_nm = tr.output_torque_nm(mga_torque_nm, mgb_torque_nm, wheel_radps, engine_radps);
            if mgb_radps.abs() > MIN_CORRECTION_SPEED_RADPS && mgb_torque_nm * mgb_radps < 0.0 {
                let t_new = torque_for_power(mgb, mgb_radps, mgb_torque_nm, charge_limit_w - mga_power_w - u.aux_w);
                // Only less regeneration: towards zero torque, never past it.
                mgb_torque_nm = if mgb_torque_nm < 0.0 { t_new.clamp(mgb_torque_nm, 0.0) } else { t_new.clamp(0.0, mgb_torque_nm) };
                mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            if battery_power_w < charge_limit_w && mga_radps.abs() > MIN_CORRECTION_SPEED_RADPS && mga_torque_nm * mga_radps < 0.0 {
                let t_new = torque_for_power(mga, mga_radps, mga_torque_nm, charge_limit_w - mgb_power_w - u.aux_w);
                mga_torque_nm = if mga_torque_nm < 0.0 { t_new.clamp(mga_torque_nm, 0.0) } else { t_new.clamp(0.0, mga_torque_nm) };
                mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            let after_nm = tr.output_torque_nm(mga_torque_nm, mgb_torque_nm, wheel_radps, engine_radps);
            brake_n += ((after_nm - before_nm) / self.wheel_radius_m).max(0.0);
        }

        // Battery current, voltage and SoC, Eqs. (2.2)-(2.4); explicit Euler on (2.3).
        let max_power_w = voc_v * voc_v / (4.0 * r0_ohm);
        if battery_power_w > max_power_w {
            battery_power_w = max_power_w;
        }
        let disc = (voc_v * voc_v - 4.0 * battery_power_w * r0_ohm).max(0.0);
        let battery_current_a = (voc_v - disc.sqrt()) / (2.0 * r0_ohm);
        let battery_voltage_v = voc_v - battery_current_a * r0_ohm;

        // Engine torque and fuel, Eqs. (2.13), (2.1) × (2.35).
        let engine_torque_nm = tr.engine_torque_nm(mga_torque_nm, engine_radps);
        let fuel_rate_gps = veh.engine.fuel_rate_gps(engine_radps, engine_torque_nm);

        // Output torque and longitudinal dynamics, Eqs. (2.14)-(2.19), (2.21)-(2.23).
        let output_torque_nm = tr.output_torque_nm(mga_torque_nm, mgb_torque_nm, wheel_radps, engine_radps);
        let road_load_n = veh.body.road_load_n(v, u.grade_rad, self.equivalent_mass_kg);
        let acceleration_mps2 = (output_torque_nm / self.wheel_radius_m - brake_n - road_load_n) / self.equivalent_mass_kg;
        // The van never rolls backwards: brakes and rolling resistance hold it at rest.
        let v_next = (v + acceleration_mps2 * dt_s).max(0.0);

        let signals = StepSignals {
            time_s: state.time_s,
            speed_mps: v,
            soc,
            distance_m: state.distance_m,
            wheel_radps,
            engine_radps,
            mga_radps,
            mgb_radps,
            engine_torque_nm,
            mga_torque_nm,
            mgb_torque_nm,
            output_torque_nm,
            mga_power_w,
            mgb_power_w,
            aux_w: u.aux_w,
            battery_power_w,
            battery_current_a,
            battery_voltage_v,
            fuel_rate_gps,
            road_load_n,
            brake_n,
            acceleration_mps2: (v_next - v) / dt_s,
            discharge_limited,
            charge_limited,
        };

        state.soc = soc + bat.soc_rate_per_s(battery_current_a) * dt_s;
        state.distance_m += 0.5 * (v + v_next) * dt_s;
        state.speed_mps = v_next;
        state.v_batt_prev_v = battery_voltage_v;
        state.time_s += dt_s;
        signals
    }
}

/// The torque at which a machine draws `target_w` at `speed_radps`: Eq. (2.29),
/// T = (P − Ploss(ω, T))/ω, iterated from `torque_nm` so the loss is taken at the new torque.
#[inline]
fn torque_for_power(motor: &Motor, speed_radps: f64, torque_nm: f64, target_w: f64) -> f64 {
    let mut t = torque_nm;
    for _ in 0..3 {
        t = (target_w - motor.loss_w(speed_radps, t)) / speed_radps;
    }
    t
}
