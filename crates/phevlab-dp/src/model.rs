//! The space-discretised stage model of thesis §3.1.2 (Eqs. 3.13-3.30): from a speed, an
//! acceleration and an engine power over one stage of length ds, everything the cost and the
//! battery need — time increment, fuel rate, battery power — and every powertrain signal.
//!
//! Guarantee: nothing here depends on SoC, so a transition is computed once per distinct stage
//! condition and reused for every SoC node ("splitting the model"). SoC enters only through the
//! battery circuit (Eq. 2.2), which the solver evaluates per node.

use crate::units::G_MPS2;
use crate::vehicle::Vehicle;

/// Which energy source drives the stage (§3.1.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// P_ICE = 0: engine held by the one-way clutch, MGA/MGB split for least battery power.
    Ev,
    /// P_ICE > 0: engine on its optimal operating line.
    Hev,
}

/// Why a (v, a, P_ICE) is not a feasible stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Infeasible {
    /// v² + 2·a·ds < 0: the vehicle would stop before the next node (Eq. 3.14).
    StopsBeforeNode,
    /// v = v' = 0: no motion, the stage would take forever (Eq. 3.15).
    NoMotion,
    /// P_ICE above the optimal operating line's maximum power.
    EnginePower,
    /// |ω_MGA| beyond its limit (Eq. 3.25).
    MgaSpeed,
    /// ω_MGB beyond its limit (Eq. 3.26).
    MgbSpeed,
    /// T_MGA below T_MGA^min (Eq. 3.28).
    MgaTorque,
    /// T_MGB above T_MGB^max (Eq. 3.29).
    MgbTorque,
}

impl Infeasible {
    pub fn code(self) -> &'static str {
        match self {
            Infeasible::StopsBeforeNode => "stops_before_node",
            Infeasible::NoMotion => "no_motion",
            Infeasible::EnginePower => "engine_power",
            Infeasible::MgaSpeed => "mga_speed",
            Infeasible::MgbSpeed => "mgb_speed",
            Infeasible::MgaTorque => "mga_torque",
            Infeasible::MgbTorque => "mgb_torque",
        }
    }
}

/// One feasible stage: the result of Eqs. (3.13)-(3.30) and (2.5)-(2.7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub next_speed_mps: f64,
    pub dt_s: f64,
    pub mode: Mode,
    pub wheel_speed_radps: f64,
    pub engine_speed_radps: f64,
    pub engine_torque_nm: f64,
    pub mga_speed_radps: f64,
    pub mga_torque_nm: f64,
    pub mgb_speed_radps: f64,
    pub mgb_torque_nm: f64,
    pub output_torque_nm: f64,
    /// Friction brake force (positive decelerates), Eq. (3.30) and the charge-power limit.
    pub brake_force_n: f64,
    pub fuel_gps: f64,
    pub p_batt_w: f64,
    /// The battery power with MGB's regeneration removed (T_MGB raised to 0, the difference to
    /// the friction brake), ≥ `p_batt_w`; equal to it when MGB does not regenerate. Every power in
    /// [p_batt_w, p_floor_w] is reachable by less regeneration: the top of the SoC window uses it.
    pub p_floor_w: f64,
}

/// The part of a stage that does not depend on the engine ([`StageModel::motion`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub next_speed_mps: f64,
    pub dt_s: f64,
    pub wheel_speed_radps: f64,
    pub wheel_torque_nm: f64,
    /// The mesh term of Eq. (2.16) at the wheel's power and speed.
    pub mesh_loss_w: f64,
    pub mgb_speed_radps: f64,
}

/// The vehicle seen stage by stage.
#[derive(Debug, Clone)]
pub struct StageModel<'v> {
    pub vehicle: &'v Vehicle,
    pub ds_m: f64,
    pub aux_power_w: f64,
    equivalent_mass_kg: f64,
    /// Most negative battery power regeneration may reach (charge-current limit at the lowest
    /// SoC of the window, where it is tightest): beyond it the friction brake takes over. The
    /// SoC-dependent limits (V_BATT ≤ V_max, SoC ≤ the window's top) are applied per state by the
    /// solver, which lowers the regeneration further through [`StageModel::with_battery_power`].
    charge_limit_w: f64,
    /// Optimal-operating-line points of the engine-power grid, computed once.
    ool_cache: Vec<(f64, Option<crate::vehicle::engine::EnginePoint>)>,
}

impl<'v> StageModel<'v> {
    pub fn new(
        vehicle: &'v Vehicle,
        ds_m: f64,
        aux_power_w: f64,
        soc_low: f64,
        engine_powers_w: &[f64],
    ) -> StageModel<'v> {
        let charge_limit_w = vehicle.battery.max_charge_power_w(soc_low);
        let ool_cache = engine_powers_w
            .iter()
            .map(|&p| (p, vehicle.engine.ool_point(p)))
            .collect();
        StageModel {
            vehicle,
            ds_m,
            aux_power_w,
            equivalent_mass_kg: vehicle.equivalent_mass_kg(),
            charge_limit_w,
            ool_cache,
        }
    }

    fn engine_point(&self, power_w: f64) -> Option<crate::vehicle::engine::EnginePoint> {
        match self.ool_cache.iter().find(|(p, _)| *p == power_w) {
            Some((_, point)) => *point,
            None => self.vehicle.engine.ool_point(power_w),
        }
    }

    pub fn charge_limit_w(&self) -> f64 {
        self.charge_limit_w
    }

    /// v_{k+1} of Eq. (3.14), or None when v² + 2·a·ds < 0. Squares within 1e-9 of zero are
    /// taken as zero so that the exact stopping deceleration lands on v = 0.
    #[inline]
    pub fn next_speed_mps(&self, speed_mps: f64, accel_mps2: f64) -> Option<f64> {
        let sq = speed_mps * speed_mps + 2.0 * accel_mps2 * self.ds_m;
        if sq < -1e-9 {
            None
        } else {
            Some(sq.max(0.0).sqrt())
        }
    }

    /// The stage from speed `v`, acceleration `a`, engine power `p_ice` on grade `grade`:
    /// [`StageModel::motion`] then [`StageModel::transition_from`].
    pub fn transition(
        &self,
        speed_mps: f64,
        accel_mps2: f64,
        engine_power_w: f64,
        grade_rad: f64,
    ) -> Result<Transition, Infeasible> {
        self.transition_from(
            &self.motion(speed_mps, accel_mps2, grade_rad)?,
            engine_power_w,
        )
    }

    /// What a stage from speed `v` with acceleration `a` on grade `grade` is whatever the
    /// engine does: the kinematics (Eqs. 3.15-3.18), MGB's speed (Eq. 3.20) and the mesh
    /// losses. Every engine power tried at one (v, a) shares it. It holds only what every
    /// transition that gets past the engine needs; MGB's limits stay where the checks need them,
    /// so a transition that fails early costs what it did before the split.
    pub fn motion(
        &self,
        speed_mps: f64,
        accel_mps2: f64,
        grade_rad: f64,
    ) -> Result<Motion, Infeasible> {
        let veh = self.vehicle;
        let tr = &veh.transmission;
        let r_wheel = veh.body.wheel_radius_m;
        let next_speed_mps = self
            .next_speed_mps(speed_mps, accel_mps2)
            .ok_or(Infeasible::StopsBeforeNode)?;
        let sum = speed_mps + next_speed_mps;
        if sum < 1e-9 {
            return Err(Infeasible::NoMotion);
        }
        let dt_s = 2.0 * self.ds_m / sum; // Eq. (3.15)
        let wheel_speed_radps = sum / (2.0 * r_wheel); // Eq. (3.16)
                                                       // Eqs. (3.17)-(3.18).
        let m_eq = self.equivalent_mass_kg;
        let traction_n =
            accel_mps2 * m_eq + veh.body.aero_roll_n(speed_mps) + m_eq * G_MPS2 * grade_rad.sin();
        let wheel_torque_nm = traction_n * r_wheel;
        let mgb_speed_radps = tr.mgb_speed_radps(wheel_speed_radps); // Eq. (3.20)
        Ok(Motion {
            next_speed_mps,
            dt_s,
            wheel_speed_radps,
            wheel_torque_nm,
            mesh_loss_w: tr.mesh_loss_w(wheel_torque_nm * wheel_speed_radps, wheel_speed_radps),
            mgb_speed_radps,
        })
    }

    /// The stage of `motion` with engine power `engine_power_w` (0 = EV mode): the same
    /// arithmetic as [`StageModel::transition`], bit for bit.
    pub fn transition_from(
        &self,
        motion: &Motion,
        engine_power_w: f64,
    ) -> Result<Transition, Infeasible> {
        let veh = self.vehicle;
        let tr = &veh.transmission;
        let r_wheel = veh.body.wheel_radius_m;
        let Motion {
            next_speed_mps,
            dt_s,
            wheel_speed_radps,
            wheel_torque_nm,
            mesh_loss_w,
            mgb_speed_radps,
        } = *motion;
        let (mode, engine_speed_radps, engine_torque_nm, fuel_gps) = if engine_power_w > 0.0 {
            let p = self
                .engine_point(engine_power_w)
                .ok_or(Infeasible::EnginePower)?;
            (Mode::Hev, p.speed_radps, p.torque_nm, p.fuel_gps)
        } else {
            (Mode::Ev, 0.0, 0.0, 0.0)
        };
        // Eq. (3.19): losses from the wheel torque's power, the wheel speed and the engine speed.
        let losses_w = tr.losses_after_mesh_w(mesh_loss_w, wheel_speed_radps, engine_speed_radps);
        let output_torque_nm = wheel_torque_nm + losses_w / wheel_speed_radps;
        let mga_speed_radps = tr.mga_speed_radps(engine_speed_radps, wheel_speed_radps); // Eq. (3.21)
        if !veh.mga.speed_ok(mga_speed_radps) {
            return Err(Infeasible::MgaSpeed);
        }
        if !veh.mgb.speed_ok(mgb_speed_radps) {
            return Err(Infeasible::MgbSpeed);
        }
        let mga_torque_nm = match mode {
            Mode::Hev => tr.mga_torque_for_engine_nm(engine_torque_nm), // Eq. (3.22)
            Mode::Ev => veh
                .ev_split
                .mga_torque_nm(wheel_speed_radps, output_torque_nm), // Fig. 3.2
        };
        if mga_torque_nm < veh.mga.min_torque_nm(mga_speed_radps) - 1e-9 {
            return Err(Infeasible::MgaTorque); // Eq. (3.28)
        }
        let mut mgb_torque_nm = tr.mgb_torque_for_nm(output_torque_nm, mga_torque_nm); // Eq. (3.23)
        if mgb_torque_nm > veh.mgb.max_torque_nm(mgb_speed_radps) + 1e-9 {
            return Err(Infeasible::MgbTorque); // Eq. (3.29)
        }
        let mgb_min = veh.mgb.min_torque_nm(mgb_speed_radps);
        if mgb_torque_nm < mgb_min {
            mgb_torque_nm = mgb_min; // Eq. (3.30): the excess goes to the friction brake
        }
        let p_mga_w = veh.mga.electric_power_w(mga_speed_radps, mga_torque_nm); // Eq. (2.6)
        let mut p_mgb_w = veh.mgb.electric_power_w(mgb_speed_radps, mgb_torque_nm); // Eq. (2.7)
        let mut p_batt_w = p_mga_w + p_mgb_w + self.aux_power_w; // Eq. (2.5)
        if p_batt_w < self.charge_limit_w && mgb_torque_nm < 0.0 {
            // Regeneration beyond the charge-current limit: less MGB braking, more friction.
            mgb_torque_nm = self.regen_torque_for(
                mgb_speed_radps,
                mgb_torque_nm,
                self.charge_limit_w - p_mga_w - self.aux_power_w,
            );
            p_mgb_w = veh.mgb.electric_power_w(mgb_speed_radps, mgb_torque_nm);
            p_batt_w = p_mga_w + p_mgb_w + self.aux_power_w;
        }
        let p_floor_w = if mgb_torque_nm < 0.0 {
            p_mga_w + veh.mgb.electric_power_w(mgb_speed_radps, 0.0) + self.aux_power_w
        } else {
            p_batt_w
        }
        .max(p_batt_w);
        let achieved_nm = tr.ideal_output_torque_nm(mga_torque_nm, mgb_torque_nm);
        let brake_force_n = ((achieved_nm - output_torque_nm) / r_wheel).max(0.0);
        Ok(Transition {
            next_speed_mps,
            dt_s,
            mode,
            wheel_speed_radps,
            engine_speed_radps,
            engine_torque_nm,
            mga_speed_radps,
            mga_torque_nm,
            mgb_speed_radps,
            mgb_torque_nm,
            output_torque_nm,
            brake_force_n,
            fuel_gps,
            p_batt_w,
            p_floor_w,
        })
    }

    /// The same stage with MGB's regeneration lowered so that the battery takes `target_w`
    /// (clamped to [p_batt_w, p_floor_w]); the torque MGB no longer absorbs goes to the friction
    /// brake, as Eq. (3.30) does at T_MGB^min. Used where the battery may not take all the
    /// regeneration (V_BATT ≤ V_max, the top of the SoC window).
    pub fn with_battery_power(&self, tr: &Transition, target_w: f64) -> Transition {
        let target_w = target_w.clamp(tr.p_batt_w, tr.p_floor_w);
        if target_w == tr.p_batt_w || tr.mgb_torque_nm >= 0.0 {
            return *tr;
        }
        let veh = self.vehicle;
        let p_mga_w = veh
            .mga
            .electric_power_w(tr.mga_speed_radps, tr.mga_torque_nm);
        let mgb_torque_nm = self.regen_torque_for(
            tr.mgb_speed_radps,
            tr.mgb_torque_nm,
            target_w - p_mga_w - self.aux_power_w,
        );
        let p_mgb_w = veh.mgb.electric_power_w(tr.mgb_speed_radps, mgb_torque_nm);
        let achieved_nm = veh
            .transmission
            .ideal_output_torque_nm(tr.mga_torque_nm, mgb_torque_nm);
        Transition {
            mgb_torque_nm,
            p_batt_w: p_mga_w + p_mgb_w + self.aux_power_w,
            brake_force_n: ((achieved_nm - tr.output_torque_nm) / veh.body.wheel_radius_m).max(0.0),
            ..*tr
        }
    }

    /// The regenerative MGB torque in [t_regen, 0] at which MGB's electrical power is `target`
    /// (P_MGB rises with torque at positive speed): bracketed secant (Illinois), to 1 mW.
    fn regen_torque_for(&self, mgb_speed_radps: f64, t_regen_nm: f64, target: f64) -> f64 {
        let mgb = &self.vehicle.mgb;
        let f = |t: f64| mgb.electric_power_w(mgb_speed_radps, t) - target;
        let (mut lo, mut hi) = (t_regen_nm, 0.0);
        let (mut f_lo, mut f_hi) = (f(lo), f(hi));
        if f_hi <= 0.0 {
            return hi;
        }
        if f_lo >= 0.0 {
            return lo;
        }
        let mut side = 0i8;
        for _ in 0..60 {
            let t = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
            let ft = f(t);
            if ft.abs() < 1e-3 || (hi - lo) < 1e-12 {
                return t.max(t_regen_nm).min(0.0);
            }
            if ft < 0.0 {
                lo = t;
                f_lo = ft;
                if side == -1 {
                    f_hi *= 0.5;
                }
                side = -1;
            } else {
                hi = t;
                f_hi = ft;
                if side == 1 {
                    f_lo *= 0.5;
                }
                side = 1;
            }
        }
        hi
    }
}

/// The trajectory row of a transition (the wire type stays free of the model).
pub fn trajectory_point(
    s_m: f64,
    soc: f64,
    v_mps: f64,
    a_mps2: f64,
    p_ice_w: f64,
    tr: &Transition,
    stage_cost: f64,
) -> crate::protocol::trajectory::TrajectoryPoint {
    crate::protocol::trajectory::TrajectoryPoint {
        s_m,
        v_mps,
        soc,
        a_mps2,
        p_ice_w,
        mode: match tr.mode {
            Mode::Ev => "ev",
            Mode::Hev => "hev",
        },
        engine_speed_radps: tr.engine_speed_radps,
        engine_torque_nm: tr.engine_torque_nm,
        mga_speed_radps: tr.mga_speed_radps,
        mga_torque_nm: tr.mga_torque_nm,
        mgb_speed_radps: tr.mgb_speed_radps,
        mgb_torque_nm: tr.mgb_torque_nm,
        fuel_gps: tr.fuel_gps,
        p_batt_w: tr.p_batt_w,
        dt_s: tr.dt_s,
        brake_force_n: tr.brake_force_n,
        stage_cost,
    }
}
