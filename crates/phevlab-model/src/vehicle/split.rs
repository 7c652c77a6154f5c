//! The EV-mode torque split (Fig. 3.2): with the engine held by the one-way clutch (ω_ICE = 0),
//! the MGA torque that minimises the battery power P_MGA + P_MGB for a required output torque,
//! tabulated once per vehicle over (ω_wheel, T_out) and interpolated.
//!
//! Guarantee: the looked-up torque lies in [T_MGA^min(ω_MGA), 0] (Eq. 3.28); T_MGB then follows
//! from Eq. (3.23) and its own limits are checked by the caller.

use super::motor::Motor;
use super::transmission::Transmission;
use crate::grid::{Axis, GridError, Table2};

pub const EV_SPLIT_CORNER: &str = "wheel_speed_radps\\output_torque_nm:mga_torque_nm";

#[derive(Debug, Clone)]
pub struct EvSplitMap {
    /// T_MGA(ω_wheel, T_out), N·m.
    pub mga_torque: Table2,
    /// k_R, kept to bound the lookup by the MGA limits.
    ring_to_wheel: f64,
    mga_limit: crate::grid::Table1,
}

const MGA_CANDIDATES: usize = 81;

impl EvSplitMap {
    pub fn compute(mga: &Motor, mgb: &Motor, t: &Transmission) -> Result<EvSplitMap, GridError> {
        let w_max = mgb.max_speed_radps / t.mgb_factor();
        let t_range =
            mgb.peak_torque_nm * t.mgb_factor() + mga.peak_torque_nm * t.ring_to_wheel_factor();
        let wheel = Axis::linspace("ev split wheel speed", 0.0, w_max, 41)?;
        let torque = Axis::linspace("ev split output torque", -t_range, t_range, 81)?;
        let map = Table2::from_fn("ev split", wheel, torque, |w, tout| {
            best_mga_torque(mga, mgb, t, w, tout)
        })?;
        Ok(EvSplitMap {
            mga_torque: map,
            ring_to_wheel: t.ring_to_wheel_factor(),
            mga_limit: mga.torque_limit.clone(),
        })
    }

    /// T_MGA for an EV-mode output torque at a wheel speed, within [T_MGA^min, 0].
    #[inline]
    pub fn mga_torque_nm(&self, wheel_radps: f64, output_torque_nm: f64) -> f64 {
        let mga_speed = self.ring_to_wheel * wheel_radps;
        let t_min = -self.mga_limit.eval(mga_speed);
        self.mga_torque
            .eval(wheel_radps, output_torque_nm)
            .clamp(t_min, 0.0)
    }
}

/// Exhaustive 1-D search over T_MGA ∈ [T_MGA^min, 0] of P_MGA + P_MGB with T_MGB from Eq. (3.23).
pub fn best_mga_torque(
    mga: &Motor,
    mgb: &Motor,
    t: &Transmission,
    wheel_radps: f64,
    output_torque_nm: f64,
) -> f64 {
    let w_mga = t.mga_speed_radps(0.0, wheel_radps);
    let w_mgb = t.mgb_speed_radps(wheel_radps);
    let t_min = mga.min_torque_nm(w_mga);
    let mut best: Option<(f64, f64)> = None;
    for i in 0..MGA_CANDIDATES {
        let t_mga = t_min * (i as f64) / (MGA_CANDIDATES - 1) as f64;
        let t_mgb = t.mgb_torque_for_nm(output_torque_nm, t_mga);
        if t_mgb > mgb.max_torque_nm(w_mgb) || t_mgb < mgb.min_torque_nm(w_mgb) {
            continue;
        }
        let p = mga.electric_power_w(w_mga, t_mga) + mgb.electric_power_w(w_mgb, t_mgb);
        if best.is_none_or(|(bp, _)| p < bp) {
            best = Some((p, t_mga));
        }
    }
    match best {
        Some((_, t_mga)) => t_mga,
        // Beyond the EV capability: give the most MGA assist when driving, none when braking.
        None if output_torque_nm > 0.0 => t_min,
        None => 0.0,
    }
}
