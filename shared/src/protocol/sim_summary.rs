//! The JSON summary `phevlab simulate --json` prints: one object per run, SI plus the report
//! units named in each field (kWh, MJ, mpg, MPGe). Scripts read these names; keep them stable.

use serde::Serialize;

use crate::sim::metrics::SimMetrics;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSummary {
    /// Cycle or route name.
    pub trace: String,
    /// `cycle` or `route`.
    pub trace_kind: String,
    pub vehicle: String,
    pub strategy: String,
    /// Driver style (route runs) or `trace` (cycle tracking).
    pub driver: String,
    pub mass_kg: f64,
    pub aux_w: f64,
    pub dt_s: f64,
    pub soc_initial: f64,
    pub soc_final: f64,
    /// Eq. (2.34).
    pub fuel_g: f64,
    /// Eq. (2.36): ∫P_BATT dt / 3.6e6, positive when drawn from the pack.
    pub battery_kwh: f64,
    /// Eq. (2.37).
    pub total_mj: f64,
    pub distance_m: f64,
    pub travel_time_s: f64,
    /// Key-off soaks of the procedure not simulated (FTP-75: 600 s).
    pub key_off_s: f64,
    /// miles / gallons; null without fuel.
    pub mpg: Option<f64>,
    /// miles / (gallons + kWh/33.705); null when no energy was used.
    pub mpge: Option<f64>,
    pub fuel_gallons: f64,
    pub tracking_error_max_mps: Option<f64>,
    pub tracking_error_rms_mps: Option<f64>,
    pub engine_on_time_s: f64,
    pub engine_starts: u32,
    pub discharge_limit_steps: usize,
    pub charge_limit_steps: usize,
    pub friction_brake_kwh: f64,
}

/// Labels of a run, for [`SimSummary::new`].
#[derive(Debug, Clone)]
pub struct RunLabels {
    pub trace: String,
    pub trace_kind: String,
    pub vehicle: String,
    pub strategy: String,
    pub driver: String,
    pub mass_kg: f64,
    pub aux_w: f64,
    pub dt_s: f64,
    pub key_off_s: f64,
}

impl SimSummary {
    pub fn new(labels: RunLabels, m: &SimMetrics) -> SimSummary {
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
}
