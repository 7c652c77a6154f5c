//! Run metrics: fuel (Eq. 2.34), battery energy (Eq. 2.36), total energy (Eq. 2.37), fuel
//! economy (mpg, MPGe), trace-tracking error, engine use and limit activations.
//!
//! Guarantees: the integrals use the same rectangle rule as the explicit-Euler step, so the
//! battery energy is exactly Σ P_BATT,new·Δt and SoC₀ − SoC_N equals Σ I·Δt / C_nom to rounding;
//! mpg and MPGe are None where they would divide by zero (no fuel; no energy used).

use super::series::SimSeries;
use super::step::PlantState;
use crate::protocol::sim_summary::{RunLabels, SimSummary};
use crate::units::{G_PER_GALLON_GASOLINE, J_PER_KWH, KWH_PER_GALLON_EQUIVALENT, M_PER_MILE};
use crate::vehicle::Vehicle;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimMetrics {
    /// Eq. (2.34), g.
    pub fuel_g: f64,
    /// ∫ P_BATT,new dt, J (positive: drawn from the pack).
    pub battery_j: f64,
    /// Eq. (2.36), kWh.
    pub battery_kwh: f64,
    /// Eq. (2.37), MJ.
    pub total_mj: f64,
    /// ∫ I_BATT dt, C.
    pub charge_c: f64,
    pub distance_m: f64,
    pub travel_time_s: f64,
    pub soc_initial: f64,
    pub soc_final: f64,
    pub mpg: Option<f64>,
    pub mpge: Option<f64>,
    /// Largest and RMS |v_ref − v| over the run, m/s (NaN when no reference was tracked).
    pub tracking_error_max_mps: f64,
    pub tracking_error_rms_mps: f64,
    pub engine_on_time_s: f64,
    pub engine_starts: u32,
    /// Steps in which Eqs. (2.25)-(2.27) cut the battery power.
    pub discharge_limit_steps: usize,
    /// Steps in which the charge limit moved regeneration to the friction brake.
    pub charge_limit_steps: usize,
    /// ∫ F_brake·v dt, J.
    pub friction_brake_j: f64,
}

impl SimMetrics {
    pub fn from_run(
        vehicle: &Vehicle,
        s: &SimSeries,
        initial: &PlantState,
        last: &PlantState,
        dt_s: f64,
        engine_starts: u32,
    ) -> SimMetrics {
        let n = s.len();
        let mut fuel_g = 0.0;
        let mut battery_j = 0.0;
        let mut charge_c = 0.0;
        let mut engine_on_time_s = 0.0;
        let mut friction_brake_j = 0.0;
        let (mut err_max, mut err_sq, mut err_n) = (0.0_f64, 0.0, 0usize);
        for i in 0..n {
            fuel_g += s.fuel_rate_gps[i] * dt_s;
            battery_j += s.battery_power_w[i] * dt_s;
            charge_c += s.battery_current_a[i] * dt_s;
            if s.engine_radps[i] > 0.0 {
                engine_on_time_s += dt_s;
            }
            friction_brake_j += s.brake_n[i] * s.speed_mps[i] * dt_s;
            let e = s.reference_speed_mps[i] - s.speed_mps[i];
            if e.is_finite() {
                err_max = err_max.max(e.abs());
                err_sq += e * e;
                err_n += 1;
            }
        }
        let distance_m = last.distance_m - initial.distance_m;
        let miles = distance_m / M_PER_MILE;
        let gallons = fuel_g / G_PER_GALLON_GASOLINE;
        let battery_kwh = battery_j / J_PER_KWH;
        let equivalent_gallons = gallons + battery_kwh / KWH_PER_GALLON_EQUIVALENT;
        SimMetrics {
            fuel_g,
            battery_j,
            battery_kwh,
            total_mj: (fuel_g * vehicle.engine.fuel_lhv_jpg + battery_j) / 1e6,
            charge_c,
            distance_m,
            travel_time_s: last.time_s - initial.time_s,
            soc_initial: initial.soc,
            soc_final: last.soc,
            mpg: (gallons > 0.0).then(|| miles / gallons),
            mpge: (equivalent_gallons > 0.0).then(|| miles / equivalent_gallons),
            tracking_error_max_mps: if err_n > 0 { err_max } else { f64::NAN },
            tracking_error_rms_mps: if err_n > 0 {
                (err_sq / err_n as f64).sqrt()
            } else {
                f64::NAN
            },
            engine_on_time_s,
            engine_starts,
            discharge_limit_steps: s.discharge_limited.iter().filter(|&&b| b).count(),
            charge_limit_steps: s.charge_limited.iter().filter(|&&b| b).count(),
            friction_brake_j,
        }
    }
}

/// The JSON summary of a run (the wire type stays free of the simulator).
pub fn summary(labels: RunLabels, m: &SimMetrics) -> SimSummary {
    let finite = |x: f64| x.is_finite().then_some(x);
    SimSummary {
        trace: labels.trace,
        trace_kind: labels.trace_kind,
        vehicle: labels.vehicle,
        strategy: labels.strategy,
        driver: labels.driver,
        mass_kg: labels.mass_kg,
        aux_w: labels.aux_w,
        dt_s: labels.dt_s,
        soc_initial: m.soc_initial,
        soc_final: m.soc_final,
        fuel_g: m.fuel_g,
        battery_kwh: m.battery_kwh,
        total_mj: m.total_mj,
        distance_m: m.distance_m,
        travel_time_s: m.travel_time_s,
        key_off_s: labels.key_off_s,
        mpg: m.mpg,
        mpge: m.mpge,
        fuel_gallons: m.fuel_g / crate::units::G_PER_GALLON_GASOLINE,
        tracking_error_max_mps: finite(m.tracking_error_max_mps),
        tracking_error_rms_mps: finite(m.tracking_error_rms_mps),
        engine_on_time_s: m.engine_on_time_s,
        engine_starts: m.engine_starts,
        discharge_limit_steps: m.discharge_limit_steps,
        charge_limit_steps: m.charge_limit_steps,
        friction_brake_kwh: m.friction_brake_j / crate::units::J_PER_KWH,
    }
}
