//! The baseline energy management: a production-like charge-depleting / charge-sustaining (CD-CS)
//! rule set that turns a requested wheel torque into the model inputs ω_ICE, T_MGA, T_MGB, F_brake.
//!
//! Guarantees: commands lie within the machines' torque limits and the engine's speed and torque
//! range; the engine never runs at standstill or while braking; regeneration never exceeds the
//! battery's charge limit (the rest goes to the friction brake, Eq. 3.30). Calibration comes from
//! the vehicle file's `controller:` section ([`CdCsCalibration`]); the rules:
//!
//! - **CD** (SoC above the set point `cs_soc_target`): electric, the EV split of Fig. 3.2 sharing
//!   torque between MGB and MGA. The engine starts only when the demand exceeds the electric
//!   capability: MGB's torque limit with MGA's EV assist, or the battery's discharge capability
//!   (min of Eqs. 2.25-2.26 and the pack's current limit).
//! - **CS** (entered when SoC ≤ `cs_soc_target`; left again only above target + `cs_soc_band`):
//!   the engine starts when the wheel power demand exceeds `cs_engine_on_power`, when SoC is below
//!   the target, or when the demand exceeds the electric capability; it stops when the demand falls
//!   below `cs_engine_off_power` with SoC ≥ target, after at least `engine_min_on_time`.
//!   Running, it delivers P_ICE = P_wheel + P_losses + P_AUX + cs_charge_gain·(SoC_ref − SoC),
//!   SoC_ref = target + band/2, clamped to [`engine_min_power`, OOL max], at its optimal operating
//!   line point (Fig. 3.1); T_MGA reacts the engine torque (Eq. 3.22) and T_MGB delivers the rest
//!   of the output torque (Eq. 3.23).
//! - **Braking**: engine off, MGB regenerates down to T_MGB^min, to the charge limit and no further
//!   than the torque that maximises recovered power at its speed (below that, extra torque only
//!   adds copper loss); the friction brake takes the remainder (Eq. 3.30).
//!
//! Engine speed changes instantly and starts cost no fuel: the thesis's model has no engine
//! dynamics.

use super::step::StepInput;
use crate::grid::{Axis, Table1};
use crate::vehicle::{CdCsCalibration, Vehicle};

/// Which rule set runs the powertrain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// The production-like CD-CS strategy described in the module docs.
    CdCs,
    /// Electric only, the engine never starts (tests of the power limits).
    ElectricOnly,
}

impl Strategy {
    /// Every strategy, in the order the command line lists them.
    pub const ALL: [Strategy; 2] = [Strategy::CdCs, Strategy::ElectricOnly];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::CdCs => "cd-cs",
            Strategy::ElectricOnly => "electric-only",
        }
    }
}

/// What the EMS does this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Electric,
    Hybrid,
    Braking,
}

/// What the EMS knows at the start of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmsInputs {
    pub time_s: f64,
    pub speed_mps: f64,
    pub soc: f64,
    pub v_batt_prev_v: f64,
    /// Requested T_OUT at the wheels, N·m.
    pub wheel_torque_nm: f64,
    pub aux_w: f64,
    pub grade_rad: f64,
}

/// The EMS and its latched state.
#[derive(Debug, Clone)]
pub struct CdCsController<'a> {
    vehicle: &'a Vehicle,
    cal: CdCsCalibration,
    strategy: Strategy,
    wheel_radius_m: f64,
    mgb_factor: f64,
    ring_factor: f64,
    carrier_factor: f64,
    tables: &'a EmsTables,
    pub charge_sustaining: bool,
    pub engine_on: bool,
    engine_on_since_s: f64,
    pub engine_starts: u32,
    pub mode: Mode,
}

/// What the EMS precomputes once per vehicle (reuse it across runs).
#[derive(Debug, Clone)]
pub struct EmsTables {
    /// T_MGB (≤ 0) of most recovered power at ω_MGB ≥ 0: below it, more regenerative torque
    /// only adds copper loss.
    pub regen_best_torque: Table1,
}

impl EmsTables {
    pub fn new(vehicle: &Vehicle) -> EmsTables {
        let mgb = &vehicle.mgb;
        let speeds = Axis::linspace("regen best torque speed", 0.0, mgb.max_speed_radps, 64)
            .expect("max speed is positive");
        let regen_best_torque = Table1::from_fn("regen best torque", speeds, |w| {
            let t_min = mgb.min_torque_nm(w);
            (0..=200)
                .map(|i| t_min * i as f64 / 200.0)
                .fold((f64::INFINITY, 0.0), |best, tq| {
                    let p = mgb.electric_power_w(w, tq);
                    if p < best.0 {
                        (p, tq)
                    } else {
                        best
                    }
                })
                .1
        })
        .expect("finite torques");
        EmsTables { regen_best_torque }
    }
}

impl<'a> CdCsController<'a> {
    pub fn new(
        vehicle: &'a Vehicle,
        tables: &'a EmsTables,
        strategy: Strategy,
        soc0: f64,
    ) -> CdCsController<'a> {
        let t = &vehicle.transmission;
        let cal = vehicle.controller;
        CdCsController {
            vehicle,
            cal,
            strategy,
            wheel_radius_m: vehicle.body.wheel_radius_m,
            mgb_factor: t.mgb_factor(),
            ring_factor: t.ring_to_wheel_factor(),
            carrier_factor: t.carrier_factor(),
            tables,
            charge_sustaining: strategy == Strategy::CdCs && soc0 <= cal.cs_soc_target,
            engine_on: false,
            engine_on_since_s: 0.0,
            engine_starts: 0,
            mode: Mode::Braking,
        }
    }

    /// The battery power the pack can give this step: Eqs. (2.25)-(2.26) and its current limit.
    #[inline]
    fn discharge_capability_w(&self, soc: f64, v_batt_prev_v: f64, dt_s: f64) -> f64 {
        let b = &self.vehicle.battery;
        let l = b.discharge_limits_w(soc, v_batt_prev_v, dt_s);
        l.soc_w
            .min(l.ocv_w)
            .min(b.max_discharge_current_a * v_batt_prev_v)
    }

    /// The model inputs for this step.
    pub fn command(&mut self, x: &EmsInputs, dt_s: f64) -> StepInput {
        let veh = self.vehicle;
        let (tr, mga, mgb, eng) = (&veh.transmission, &veh.mga, &veh.mgb, &veh.engine);
        let cal = self.cal;
        let w = x.speed_mps / self.wheel_radius_m;
        let w_mgb = self.mgb_factor * w;
        let t_req = x.wheel_torque_nm;

        if self.strategy == Strategy::CdCs {
            if !self.charge_sustaining && x.soc <= cal.cs_soc_target {
                self.charge_sustaining = true;
            } else if self.charge_sustaining && x.soc > cal.cs_soc_target + cal.cs_soc_band {
                self.charge_sustaining = false;
            }
        }

        if t_req <= 0.0 {
            self.engine_on = false;
            self.mode = Mode::Braking;
            return self.brake(x, w, w_mgb);
        }

        // Electric candidate: EV split (Fig. 3.2) for the ideal torque that covers the losses.
        let t_ideal_ev = t_req + tr.loss_torque_nm(t_req * w, w, 0.0);
        let t_mga_ev = veh.ev_split.mga_torque_nm(w, t_ideal_ev);
        let t_mgb_ev = tr.mgb_torque_for_nm(t_ideal_ev, t_mga_ev);
        let mgb_max = mgb.max_torque_nm(w_mgb);
        let w_mga_ev = -self.ring_factor * w;
        let p_ev = mga.electric_power_w(w_mga_ev, t_mga_ev)
            + mgb.electric_power_w(w_mgb, t_mgb_ev.min(mgb_max))
            + x.aux_w;
        let ev_capable = t_mgb_ev <= mgb_max
            && p_ev <= self.discharge_capability_w(x.soc, x.v_batt_prev_v, dt_s);
        let p_wheel = t_req * w;

        let mut want_engine = match self.strategy {
            Strategy::ElectricOnly => false,
            Strategy::CdCs if !self.charge_sustaining => !ev_capable,
            Strategy::CdCs if self.engine_on => {
                // Stays on unless EV can carry the request, it is light and the SoC is at target.
                !(ev_capable && p_wheel < cal.cs_engine_off_power_w && x.soc >= cal.cs_soc_target)
            }
            Strategy::CdCs => {
                !ev_capable || p_wheel > cal.cs_engine_on_power_w || x.soc < cal.cs_soc_target
            }
        };
        if self.engine_on
            && self.strategy != Strategy::ElectricOnly
            && x.time_s - self.engine_on_since_s < cal.engine_min_on_time_s
        {
            want_engine = true;
        }

        if !want_engine {
            self.engine_on = false;
            self.mode = Mode::Electric;
            return StepInput {
                engine_radps: 0.0,
                mga_torque_nm: t_mga_ev,
                mgb_torque_nm: t_mgb_ev.min(mgb_max),
                aux_w: x.aux_w,
                grade_rad: x.grade_rad,
                brake_n: 0.0,
            };
        }
        if !self.engine_on {
            self.engine_on = true;
            self.engine_on_since_s = x.time_s;
            self.engine_starts += 1;
        }
        self.mode = Mode::Hybrid;

        // Engine power and its optimal-operating-line point (Fig. 3.1).
        let loss_w = (t_ideal_ev - t_req) * w;
        let charge_w = if self.charge_sustaining {
            cal.cs_charge_gain_w * (cal.cs_soc_target + 0.5 * cal.cs_soc_band - x.soc)
        } else {
            0.0
        };
        let charge_w = charge_w.min(-veh.battery.max_charge_power_w(x.soc) * 0.8);
        let ool_max_w = eng.ool().max_power_w;
        let p_engine = (p_wheel + loss_w + x.aux_w + charge_w)
            .clamp(cal.engine_min_power_w.min(ool_max_w), ool_max_w);
        let (mut w_e, mut t_e) = match eng.ool_point(p_engine) {
            Some(p) => (p.speed_radps, p.torque_nm),
            None => (eng.idle_speed_radps, 0.0),
        };
        // Keep MGA within its speed range (Eq. 2.12, 3.25).
        let w_mga_max = mga.max_speed_radps;
        let lo =
            ((self.ring_factor * w - w_mga_max) / self.carrier_factor).max(eng.idle_speed_radps);
        let hi =
            ((self.ring_factor * w + w_mga_max) / self.carrier_factor).min(eng.max_speed_radps);
        if w_e < lo || w_e > hi {
            w_e = w_e.clamp(lo, hi.max(lo));
            t_e = p_engine / w_e;
        }
        let w_mga = self.carrier_factor * w_e - self.ring_factor * w;
        let t_e_max = eng
            .max_torque_nm(w_e)
            .min(self.carrier_factor * mga.max_torque_nm(w_mga));
        // HEV boost: when MGB alone cannot add the rest of the demand, lean on the engine.
        let t_ideal = t_req + tr.loss_torque_nm(t_req * w, w, w_e);
        let t_e_needed =
            (t_ideal - self.mgb_factor * mgb_max) * self.carrier_factor / self.ring_factor;
        t_e = t_e.max(t_e_needed).clamp(0.0, t_e_max);
        let t_mga = tr.mga_torque_for_engine_nm(t_e); // Eq. (3.22)
        let t_mgb = tr
            .mgb_torque_for_nm(t_ideal, t_mga)
            .clamp(-mgb_max, mgb_max); // Eq. (3.23)
        StepInput {
            engine_radps: w_e,
            mga_torque_nm: t_mga,
            mgb_torque_nm: t_mgb,
            aux_w: x.aux_w,
            grade_rad: x.grade_rad,
            brake_n: 0.0,
        }
    }

    /// Regenerative braking by MGB, the remainder by the friction brake (Eq. 3.30).
    fn brake(&self, x: &EmsInputs, w: f64, w_mgb: f64) -> StepInput {
        let veh = self.vehicle;
        let (tr, mga, mgb) = (&veh.transmission, &veh.mga, &veh.mgb);
        let t_req = x.wheel_torque_nm;
        let t_ideal = t_req + tr.loss_torque_nm(t_req * w, w, 0.0);
        let mgb_min = mgb.min_torque_nm(w_mgb);
        let mut t_mgb = if t_ideal < 0.0 {
            (t_ideal / self.mgb_factor)
                .max(mgb_min)
                .max(self.tables.regen_best_torque.eval(w_mgb))
        } else {
            (t_ideal / self.mgb_factor).min(mgb.max_torque_nm(w_mgb))
        };
        if t_mgb < 0.0 && w_mgb > 1.0 {
            let w_mga = -self.ring_factor * w;
            let other_w = mga.electric_power_w(w_mga, 0.0) + x.aux_w;
            let limit_w = veh.battery.max_charge_power_w(x.soc);
            for _ in 0..2 {
                let p = mgb.electric_power_w(w_mgb, t_mgb) + other_w;
                if p >= limit_w {
                    break;
                }
                let t_new = (limit_w - other_w - mgb.loss_w(w_mgb, t_mgb)) / w_mgb;
                t_mgb = t_new.clamp(t_mgb, 0.0);
            }
        }
        let t_out = tr.output_torque_nm(0.0, t_mgb, w, 0.0);
        let brake_n = ((t_out - t_req) / self.wheel_radius_m).max(0.0);
        StepInput {
            engine_radps: 0.0,
            mga_torque_nm: 0.0,
            mgb_torque_nm: t_mgb,
            aux_w: x.aux_w,
            grade_rad: x.grade_rad,
            brake_n,
        }
    }
}
