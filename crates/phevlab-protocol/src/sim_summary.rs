//! The JSON summary `phevlab simulate --json` prints: one object per run, SI plus the report
//! units named in each field (kWh, MJ, mpg, MPGe). Scripts read these names; keep them stable.
//! Plain data: the summary of a run is built beside the metrics (`sim::metrics`), so this module
//! depends on nothing above `units`.

use serde::Serialize;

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
    /// Fuel-only economy: miles / gallons of fuel, battery energy not counted (read it beside
    /// `mpge`); null without fuel.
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

/// Labels of a run, for `phevlab_model::sim::metrics::summary`.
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
