//! One forward step of the open-loop vehicle model of Fig. 2.31: inputs ω_ICE, T_MGA, T_MGB,
//! P_AUX, α, F_brake; states SoC and v; every intermediate signal returned. The speed follows
//! Eq. (2.19) by explicit Euler with the forces at v(t−1); the electrical powers take the machine
//! speeds at the step's mean speed, so the energy drawn pays for exactly the work done over the
//! step's distance (see [`Plant::step`]).
//!
//! Guarantees: the step never allocates and never panics; the battery power it returns is the
//! one that moves the SoC (I·V_BATT = P_BATT,new exactly, Eqs. 2.2-2.4), so energy bookkeeping
//! closes to rounding; v never becomes negative; machine torques stay within their limits
//! (Eq. 2.30 / 3.29); P_BATT,new respects the discharge limits of Eqs. (2.25)-(2.27) and the
//! charge limit, so that with P_AUX = 0 the SoC never falls below SoC_min (to rounding, ~1e-15)
//! nor V_BATT below V_min. Eqs. (2.25) and (2.26) are applied in their exact form for the circuit
//! of Eq. (2.2) (see `soc_discharge_limit_w` and `vehicle::battery::terminal_power_at_current_w`,
//! which the DP's stage constraint shares),
//! and the corrected torques of Eq. (2.29) are solved exactly, not by a few fixed-point passes.
//! A machine whose torque cannot bring P_BATT within the limit (at standstill, or so slow that its
//! constant inverter loss exceeds what it can regenerate) is switched off: zero torque and power,
//! its inverter disabled, as a BMS does at the pack's limit.
//!
//! P_AUX is never cut by the plant. It is an input (12 V DC/DC, climate): a production vehicle
//! does not switch it off at the pack's limit, it starts the engine instead, which is the EMS's
//! job (CD-CS starts it at cs_soc_target, above SoC_min). With no machine left to cut, P_AUX then
//! draws the pack below SoC_min; only an EMS that never starts the engine (`ElectricOnly`, a test
//! strategy) can get there, and tests of the SoC guarantee run it with P_AUX = 0.

use crate::vehicle::battery::terminal_power_at_current_w;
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
        PlantState {
            time_s: 0.0,
            soc,
            speed_mps: 0.0,
            v_batt_prev_v: vehicle.battery.voc_v(soc),
            distance_m: 0.0,
        }
    }
}

/// Every signal of one step, at the step's start state (SoC, v, s) and over the step (the rest).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepSignals {
    pub time_s: f64,
    pub speed_mps: f64,
    pub soc: f64,
    pub distance_m: f64,
    /// ω_wheel, ω_MGA, ω_MGB at the step's mean speed v̄ = (v(t−1) + v(t))/2, the speeds the
    /// electrical powers are evaluated at (Eqs. 2.6-2.7; see [`Plant::step`]).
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
    ///
    /// # Time integration: forces at v(t−1), shaft powers at the step's mean speed
    ///
    /// The inputs (torques, ω_ICE, F_brake) are held over the step. The speed update is Eq. (2.19)
    /// by explicit Euler, as the thesis: T_OUT (with the losses of Eqs. 2.16-2.17 at ω_wheel(t−1)),
    /// F_RL(v(t−1)) and the torque limits at the step's start speed give a constant acceleration,
    /// so v is linear over the step and the distance is its exact integral, Δs = v̄·Δt with
    /// v̄ = (v(t−1) + v(t))/2.
    ///
    /// The electrical powers of Eqs. (2.6)-(2.7) (and from them Eqs. 2.5, 2.2-2.4 and the limits of
    /// Eqs. 2.25-2.30) take the machine speeds of Eqs. (2.10)-(2.12) at v̄, not at v(t−1). With the
    /// torque held and the speed linear in time, the shaft power ω(t)·T is linear over the step and
    /// its exact integral is ω(v̄)·T·Δt (the loss map by the midpoint rule, second order). Then the
    /// machines deliver exactly the work the forces do over Δs: what Eq. (2.19) gives,
    /// ½M_eq(v(t)² − v(t−1)²) = (T_OUT/R − F_brake − F_RL)·Δs, is what the battery and the engine
    /// pay for, and the energy balance closes per step. Evaluating ω·T at v(t−1) instead (as before)
    /// charges F·v(t−1)·Δt for the work F·v̄·Δt: it misses F·a·Δt²/2 per step, of one sign in
    /// traction and in regeneration alike (less drawn, more recovered), a first-order error that
    /// made a 1 s run report 8-10 % less battery energy than a 0.1 s run on UDDS and on Route 19.
    /// The thesis's DP stage model uses the same mean speed (Eq. 3.16).
    ///
    /// The force side stays at v(t−1), so a run's speed profile (and the drivers' dead-beat
    /// feed-forward, Eq. 2.19 solved for the force at v(t−1)) is unchanged: trace following at 1 s
    /// is as accurate as the explicit-Euler model. Where no power limit acts, v(t) does not depend
    /// on v̄ and one evaluation suffices. Where a discharge or charge limit cuts a torque at the
    /// powers of v̄, v(t) moves with v̄: v(t) = Φ(v(t)) is solved by fixed-point iteration,
    /// safeguarded by bisection (Φ does not increase with v(t): a higher v̄ only cuts more), to
    /// [`MEAN_SPEED_TOLERANCE_MPS`]; the powers returned are those at the v̄ the limits were met at.
    #[inline]
    pub fn step(&self, state: &mut PlantState, u: &StepInput, dt_s: f64) -> StepSignals {
        let veh = self.vehicle;
        let (mga, mgb) = (&veh.mga, &veh.mgb);
        let v = state.speed_mps;
        let soc = state.soc;

        // Speeds at the step's start, Eqs. (2.10)-(2.12): the force side of Eq. (2.19).
        let wheel_radps = v / self.wheel_radius_m;
        let engine_radps = if u.engine_radps > ENGINE_STOPPED_RADPS {
            u.engine_radps
        } else {
            0.0
        };
        let mgb_radps = self.mgb_factor * wheel_radps;
        let mga_radps = self.carrier_factor * engine_radps - self.ring_factor * wheel_radps;

        // Commands within the machines' torque limits (Eqs. 2.30, 3.29).
        let mga_max_nm = mga.max_torque_nm(mga_radps);
        let mgb_max_nm = mgb.max_torque_nm(mgb_radps);
        let mga_torque_nm = u.mga_torque_nm.clamp(-mga_max_nm, mga_max_nm);
        let mgb_torque_nm = u.mgb_torque_nm.clamp(-mgb_max_nm, mgb_max_nm);
        // While the engine runs, MGA cannot ask it for more than T_ICE^max (Eq. 2.13, 3.27).
        let mga_floor_nm = if engine_radps > 0.0 {
            (-veh.engine.max_torque_nm(engine_radps) / self.carrier_factor).max(-mga_max_nm)
        } else {
            -mga_max_nm
        };
        let mga_torque_nm = mga_torque_nm.max(mga_floor_nm);
        let road_load_n = veh
            .body
            .road_load_n(v, u.grade_rad, self.equivalent_mass_kg);
        let held = Held {
            speed_mps: v,
            wheel_radps,
            engine_radps,
            mga_torque_nm,
            mgb_torque_nm,
            mga_floor_nm,
            mga_max_nm,
            mgb_max_nm,
            brake_n: u.brake_n.max(0.0),
            road_load_n,
        };

        // Predictor: v(t) with the held torques (exact unless a power limit cuts them).
        let predicted = self.end_speed(&held, mga_torque_nm, mgb_torque_nm, held.brake_n, dt_s);
        let mut end_mps = predicted.0;
        let mut over = self.over_step(state, u, &held, predicted, end_mps, dt_s);
        let (mut lo, mut hi) = (0.0_f64, f64::INFINITY);
        let mut last_miss = f64::INFINITY;
        for _ in 0..MEAN_SPEED_ITERATIONS {
            let miss = end_mps - over.end_speed_mps;
            if miss.abs() <= MEAN_SPEED_TOLERANCE_MPS {
                break;
            }
            // end − Φ(end) increases with `end`: its sign tells on which side the solution lies.
            if miss > 0.0 {
                hi = hi.min(end_mps);
            } else {
                lo = lo.max(end_mps);
            }
            let mut next = over.end_speed_mps;
            if hi.is_finite() && (!(next > lo && next < hi) || miss.abs() > 0.5 * last_miss) {
                next = 0.5 * (lo + hi);
            }
            last_miss = miss.abs();
            end_mps = next;
            over = self.over_step(state, u, &held, predicted, end_mps, dt_s);
        }
        let v_next = over.end_speed_mps;

        // Engine torque and fuel, Eqs. (2.13), (2.1) × (2.35); ω_ICE is an input.
        let engine_torque_nm = veh
            .transmission
            .engine_torque_nm(over.mga_torque_nm, engine_radps);
        let fuel_rate_gps = veh.engine.fuel_rate_gps(engine_radps, engine_torque_nm);

        let signals = StepSignals {
            time_s: state.time_s,
            speed_mps: v,
            soc,
            distance_m: state.distance_m,
            wheel_radps: over.wheel_radps,
            engine_radps,
            mga_radps: over.mga_radps,
            mgb_radps: over.mgb_radps,
            engine_torque_nm,
            mga_torque_nm: over.mga_torque_nm,
            mgb_torque_nm: over.mgb_torque_nm,
            output_torque_nm: over.output_torque_nm,
            mga_power_w: over.mga_power_w,
            mgb_power_w: over.mgb_power_w,
            aux_w: u.aux_w,
            battery_power_w: over.battery_power_w,
            battery_current_a: over.battery_current_a,
            battery_voltage_v: over.battery_voltage_v,
            fuel_rate_gps,
            road_load_n,
            brake_n: over.brake_n,
            acceleration_mps2: (v_next - v) / dt_s,
            discharge_limited: over.discharge_limited,
            charge_limited: over.charge_limited,
        };

        state.soc = soc + veh.battery.soc_rate_per_s(over.battery_current_a) * dt_s;
        state.distance_m += 0.5 * (v + v_next) * dt_s;
        state.speed_mps = v_next;
        state.v_batt_prev_v = over.battery_voltage_v;
        state.time_s += dt_s;
        signals
    }

    /// Eqs. (2.14)-(2.19), (2.21)-(2.23) at the step's start speed: T_OUT and v(t) ≥ 0 for the
    /// given torques and brake force.
    #[inline]
    fn end_speed(
        &self,
        h: &Held,
        mga_torque_nm: f64,
        mgb_torque_nm: f64,
        brake_n: f64,
        dt_s: f64,
    ) -> (f64, f64) {
        let output_torque_nm = self.vehicle.transmission.output_torque_nm(
            mga_torque_nm,
            mgb_torque_nm,
            h.wheel_radps,
            h.engine_radps,
        );
        let acceleration_mps2 = (output_torque_nm / self.wheel_radius_m - brake_n - h.road_load_n)
            / self.equivalent_mass_kg;
        // The van never rolls backwards: brakes and rolling resistance hold it at rest.
        (
            (h.speed_mps + acceleration_mps2 * dt_s).max(0.0),
            output_torque_nm,
        )
    }

    /// The electrical side of the step (Eqs. 2.2-2.7, 2.25-2.30) with the machine speeds at the
    /// mean of the start speed and `end_guess_mps`, and the v(t) the resulting torques give
    /// (`predicted`, the end speed and T_OUT of the held torques, where no limit cut them).
    #[inline(always)]
    fn over_step(
        &self,
        state: &PlantState,
        u: &StepInput,
        h: &Held,
        predicted: (f64, f64),
        end_guess_mps: f64,
        dt_s: f64,
    ) -> OverStep {
        let veh = self.vehicle;
        let (bat, mga, mgb, tr) = (&veh.battery, &veh.mga, &veh.mgb, &veh.transmission);
        let soc = state.soc;
        let (mga_floor_nm, mga_max_nm, mgb_max_nm) = (h.mga_floor_nm, h.mga_max_nm, h.mgb_max_nm);

        // Speeds at v̄, Eqs. (2.10)-(2.12): the energy side (see `step`).
        let wheel_radps = 0.5 * (h.speed_mps + end_guess_mps) / self.wheel_radius_m;
        let mgb_radps = self.mgb_factor * wheel_radps;
        let mga_radps = self.carrier_factor * h.engine_radps - self.ring_factor * wheel_radps;
        let mut mga_torque_nm = h.mga_torque_nm;
        let mut mgb_torque_nm = h.mgb_torque_nm;

        // Electrical powers, Eqs. (2.6), (2.7), (2.5).
        let mut mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
        let mut mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
        let mut battery_power_w = mga_power_w + mgb_power_w + u.aux_w;

        // Circuit values at SoC(t−1), used by Eqs. (2.26), (2.2) and (2.4).
        let voc_v = bat.voc_v(soc);
        let r0_ohm = bat.r0_ohm(soc);

        // Discharge limits, Eqs. (2.25)-(2.27), from the previous step's SoC.
        // Eq. (2.25), P_disc^SoC, in its exact form for the circuit of Eq. (2.2): the SoC headroom
        // as a current, then the terminal power of that current (not × V_BATT(t−1), which is
        // Eq. 2.25's approximation of the terminal voltage and lets the SoC overshoot SoC_min
        // whenever this step's current exceeds the previous one's).
        let soc_limit_w =
            soc_discharge_limit_w(voc_v, r0_ohm, bat.soc_headroom_current_a(soc, dt_s));
        // Eq. (2.26), P_disc^OCV, in the same exact form: the current at which V_BATT of Eq. (2.4)
        // reaches V_min, then its terminal power (I·V_min), not × V_BATT(t−1). The printed form
        // lets V_BATT fall below V_min whenever this step's current exceeds the previous one's,
        // by more the faster the current rises (a launch, or a power-limited acceleration, now
        // that their powers are taken at the step's mean speed).
        let ocv_limit_w = terminal_power_at_current_w(voc_v, r0_ohm, (voc_v - bat.v_min) / r0_ohm);
        let limit_w = soc_limit_w.min(ocv_limit_w);
        let mut discharge_limited = false;
        if battery_power_w > limit_w {
            discharge_limited = true;
            // Eqs. (2.28)-(2.30): the corrected MGA torque, then everything downstream recomputed.
            if mga_radps.abs() > MIN_CORRECTION_SPEED_RADPS {
                mga_torque_nm = torque_at_most_power(
                    mga,
                    mga_radps,
                    mga_torque_nm,
                    mga_floor_nm,
                    mga_max_nm,
                    limit_w - mgb_power_w - u.aux_w,
                );
                mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            // Beyond the thesis: when MGA alone cannot (it stands still or saturates), MGB's
            // traction is cut the same way, so the limit holds whenever a machine spins.
            if battery_power_w > limit_w && mgb_radps.abs() > MIN_CORRECTION_SPEED_RADPS {
                mgb_torque_nm = torque_at_most_power(
                    mgb,
                    mgb_radps,
                    mgb_torque_nm,
                    -mgb_max_nm,
                    mgb_max_nm,
                    limit_w - mga_power_w - u.aux_w,
                );
                mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            // Where no torque helps (standstill, where Eq. 2.29 divides by ω ≈ 0, or a speed so
            // low that the machine's constant inverter loss exceeds all it can regenerate), a
            // machine that still draws power is switched off (no torque, its inverter disabled),
            // as a BMS does at the pack's limit. With P_AUX = 0 this leaves P_BATT ≤ 0 ≤ the limit.
            if battery_power_w > limit_w && mga_power_w > 0.0 {
                mga_torque_nm = 0.0;
                mga_power_w = 0.0;
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            if battery_power_w > limit_w && mgb_power_w > 0.0 {
                mgb_torque_nm = 0.0;
                mgb_power_w = 0.0;
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
        }

        // Charge limit: regeneration beyond it goes to the friction brake (force side at v(t−1)).
        let charge_current_a = -bat.max_charge_current_a;
        let charge_limit_w = charge_current_a * (voc_v - charge_current_a * r0_ohm).min(bat.v_max);
        let mut charge_limited = false;
        let mut brake_n = h.brake_n;
        if battery_power_w < charge_limit_w {
            charge_limited = true;
            let before_nm =
                tr.output_torque_nm(mga_torque_nm, mgb_torque_nm, h.wheel_radps, h.engine_radps);
            if mgb_radps.abs() > MIN_CORRECTION_SPEED_RADPS && mgb_torque_nm * mgb_radps < 0.0 {
                // Only less regeneration: towards zero torque, never past it.
                mgb_torque_nm = torque_at_least_power(
                    mgb,
                    mgb_radps,
                    mgb_torque_nm,
                    charge_limit_w - mga_power_w - u.aux_w,
                );
                mgb_power_w = mgb.electric_power_w(mgb_radps, mgb_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            if battery_power_w < charge_limit_w
                && mga_radps.abs() > MIN_CORRECTION_SPEED_RADPS
                && mga_torque_nm * mga_radps < 0.0
            {
                mga_torque_nm = torque_at_least_power(
                    mga,
                    mga_radps,
                    mga_torque_nm,
                    charge_limit_w - mgb_power_w - u.aux_w,
                );
                mga_power_w = mga.electric_power_w(mga_radps, mga_torque_nm);
                battery_power_w = mga_power_w + mgb_power_w + u.aux_w;
            }
            let after_nm =
                tr.output_torque_nm(mga_torque_nm, mgb_torque_nm, h.wheel_radps, h.engine_radps);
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

        // Output torque and longitudinal dynamics at v(t−1), Eqs. (2.14)-(2.19), (2.21)-(2.23).
        let (end_speed_mps, output_torque_nm) = if discharge_limited || charge_limited {
            self.end_speed(h, mga_torque_nm, mgb_torque_nm, brake_n, dt_s)
        } else {
            predicted
        };
        OverStep {
            wheel_radps,
            mga_radps,
            mgb_radps,
            mga_torque_nm,
            mgb_torque_nm,
            output_torque_nm,
            mga_power_w,
            mgb_power_w,
            battery_power_w,
            battery_current_a,
            battery_voltage_v,
            brake_n,
            end_speed_mps,
            discharge_limited,
            charge_limited,
        }
    }
}

/// |v(t) − Φ(v(t))| at which the mean speed of a power-limited step counts as found, m/s: the
/// work the powers miss is then below F·tolerance·Δt/2, a few mJ.
pub const MEAN_SPEED_TOLERANCE_MPS: f64 = 1e-9;
/// Most evaluations of a power-limited step's electrical side (bisection reaches the tolerance
/// from a 100 m/s bracket in 37).
const MEAN_SPEED_ITERATIONS: usize = 100;

/// What the step holds over its duration: the start speed, the torques within their limits, and
/// the force-side values at v(t−1).
#[derive(Debug, Clone, Copy)]
struct Held {
    speed_mps: f64,
    wheel_radps: f64,
    engine_radps: f64,
    mga_torque_nm: f64,
    mgb_torque_nm: f64,
    mga_floor_nm: f64,
    mga_max_nm: f64,
    mgb_max_nm: f64,
    brake_n: f64,
    road_load_n: f64,
}

/// The electrical side of a step evaluated at one mean speed, and the end speed it gives.
#[derive(Debug, Clone, Copy)]
struct OverStep {
    wheel_radps: f64,
    mga_radps: f64,
    mgb_radps: f64,
    mga_torque_nm: f64,
    mgb_torque_nm: f64,
    output_torque_nm: f64,
    mga_power_w: f64,
    mgb_power_w: f64,
    battery_power_w: f64,
    battery_current_a: f64,
    battery_voltage_v: f64,
    brake_n: f64,
    end_speed_mps: f64,
    discharge_limited: bool,
    charge_limited: bool,
}

/// P_disc^SoC of Eq. (2.25) in its exact form for the zeroth-order circuit of Eq. (2.2).
///
/// Eq. (2.25) as printed is P = (SoC − SoC_min)·C_nom/Δt · V_BATT(t−1): the SoC headroom over the
/// step as a current, times the previous step's terminal voltage as an estimate of this step's.
/// The SoC step (Eq. 2.3) moves by the current that Eq. (2.2) draws at the new power, and
/// V_BATT falls as that current rises, so the printed form lets the SoC end below SoC_min
/// whenever this step's current exceeds the previous step's. The exact form takes the headroom
/// current I_max = (SoC − SoC_min)·C_nom/Δt and the terminal power the circuit delivers at it,
/// P = V_oc·I_max − R_0·I_max²; since I of Eq. (2.2) rises monotonically with P up to the
/// circuit's maximum power V_oc²/(4R_0) (at I = V_oc/(2R_0)), P_BATT ≤ P gives I ≤ I_max and
/// SoC(t) ≥ SoC_min. Beyond that current every deliverable power is within the headroom.
#[inline]
fn soc_discharge_limit_w(voc_v: f64, r0_ohm: f64, headroom_current_a: f64) -> f64 {
    terminal_power_at_current_w(voc_v, r0_ohm, headroom_current_a)
}

/// Bisection steps of the torque solvers: halves a bracket of at most 2·T_peak each time, far
/// below 1e-9 N·m after 64.
const SOLVER_ITERATIONS: usize = 64;

/// Eq. (2.29) solved exactly for a discharge limit: the torque in [lo, hi] nearest to
/// `torque_nm` at which the machine draws at most `target_w`, P = ω·T + Ploss(ω, T) ≤ target_w.
///
/// The thesis writes Eq. (2.29) as T = (P − Ploss(ω, T))/ω; iterated as a fixed point it only
/// converges where |∂Ploss/∂T| < |ω|, which fails at low speed and high torque (copper loss
/// 2·k_cu·T against ω), and the limit then does not hold. P(T) is convex in T (a linear term
/// plus an interpolated convex loss), so the feasible torques form one interval: its end on the
/// side of `torque_nm` is found by bisection between `torque_nm` and the torque of least power.
/// Where even that power exceeds `target_w`, the torque of least power is returned (the most this
/// machine can do; the caller then switches it off if it still draws power).
#[inline]
fn torque_at_most_power(
    motor: &Motor,
    speed_radps: f64,
    torque_nm: f64,
    lo: f64,
    hi: f64,
    target_w: f64,
) -> f64 {
    let power = |t: f64| motor.electric_power_w(speed_radps, t);
    let t0 = torque_nm.clamp(lo, hi);
    if power(t0) <= target_w {
        return t0;
    }
    // Least power on [lo, hi] (golden section on the convex P), searched only on the side of
    // t0 where P falls.
    let (mut a, mut b) = (lo, hi);
    let step = 1e-6 * (hi - lo).abs().max(1.0);
    if power((t0 - step).max(lo)) < power(t0) {
        b = t0;
    } else {
        a = t0;
    }
    let g = crate::search::golden_section(a, b, SOLVER_ITERATIONS, power, |p| *p, |_| {});
    let mut best = if g.c.1 <= g.d.1 { g.c.0 } else { g.d.0 };
    for t in [g.a, g.b] {
        if power(t) < power(best) {
            best = t;
        }
    }
    if power(best) > target_w {
        return best;
    }
    // P(t0) > target ≥ P(best): one crossing in between; keep the feasible end.
    let (mut feasible, mut infeasible) = (best, t0);
    for _ in 0..SOLVER_ITERATIONS {
        let mid = 0.5 * (feasible + infeasible);
        if mid == feasible || mid == infeasible {
            break;
        }
        if power(mid) <= target_w {
            feasible = mid;
        } else {
            infeasible = mid;
        }
    }
    feasible
}

/// Eq. (2.29) solved exactly for the charge limit: the regenerating `torque_nm` moved towards
/// zero (never past it) until the machine returns no more than the limit allows,
/// P = ω·T + Ploss(ω, T) ≥ target_w; zero torque where even that is not enough. P is convex in T
/// (see [`torque_at_most_power`]), P(torque_nm) < target_w ≤ P(0): one crossing in between, found
/// by bisection (replacing the fixed-point form of Eq. 2.29, which need not converge).
#[inline]
fn torque_at_least_power(motor: &Motor, speed_radps: f64, torque_nm: f64, target_w: f64) -> f64 {
    let power = |t: f64| motor.electric_power_w(speed_radps, t);
    if power(torque_nm) >= target_w {
        return torque_nm;
    }
    if power(0.0) < target_w {
        return 0.0;
    }
    let (mut feasible, mut infeasible) = (0.0, torque_nm);
    for _ in 0..SOLVER_ITERATIONS {
        let mid = 0.5 * (feasible + infeasible);
        if mid == feasible || mid == infeasible {
            break;
        }
        if power(mid) >= target_w {
            feasible = mid;
        } else {
            infeasible = mid;
        }
    }
    feasible
}
