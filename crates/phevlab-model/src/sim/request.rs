//! A run as a user asks for it — `phevlab simulate` and the Python binding (`phevlab.simulate`)
//! both call this, so they report the same numbers with the same labels: a named or given cycle
//! (tracked) or a route (driven by the route driver), the initial SoC checked against the
//! battery's window, the time step against [`crate::limits::SIM_TIME_STEP_S`], the run, and its
//! [`SimSummary`].

use super::run::{SimConfig, SimError, SimResult, Simulator};
use crate::cycle::Cycle;
use crate::protocol::sim_summary::{RunLabels, SimSummary};
use crate::route::Route;
use crate::vehicle::Vehicle;

/// What is driven: a speed trace over time, or a route over distance.
#[derive(Debug, Clone)]
pub enum Trace {
    Cycle(Cycle),
    Route(Route),
}

impl Trace {
    /// The cycle's or route's name.
    pub fn name(&self) -> &str {
        match self {
            Trace::Cycle(c) => &c.name,
            Trace::Route(r) => &r.name,
        }
    }
}

/// A finished run and its summary.
#[derive(Debug, Clone)]
pub struct SimRun {
    pub result: SimResult,
    pub summary: SimSummary,
}

/// Refuses an initial SoC outside the battery's window [SoC_min, SoC_max] (NaN included);
/// `field` names the setting as the caller's user wrote it (`--soc0`, `soc0`).
pub fn check_initial_soc(
    vehicle: &Vehicle,
    field: &'static str,
    soc0: f64,
) -> Result<(), SimError> {
    let (soc_min, soc_max) = (vehicle.battery.soc_min, vehicle.battery.soc_max);
    if (soc_min..=soc_max).contains(&soc0) {
        Ok(())
    } else {
        Err(SimError::OutsideWindow {
            field,
            value: soc0,
            soc_min,
            soc_max,
        })
    }
}

/// Drives `trace` from rest at `soc0` under `config` and summarises the run (labels: the
/// trace's name and kind, the vehicle, strategy, driver — `trace` for a tracked cycle — mass,
/// P_aux, Δt and the key-off time of the cycle's procedure).
pub fn simulate_trace(
    vehicle: &Vehicle,
    trace: &Trace,
    soc0: f64,
    config: &SimConfig,
) -> Result<SimRun, SimError> {
    crate::limits::SIM_TIME_STEP_S.check("dt_s", config.dt_s)?;
    let simulator = Simulator::new(vehicle);
    let (result, trace_kind, driver, key_off_s) = match trace {
        Trace::Cycle(cycle) => {
            let key_off_s = cycle
                .key_off_pauses
                .iter()
                .fold(0.0, |acc, p| acc + p.duration_s);
            (
                simulator.cycle(cycle, soc0, config)?,
                "cycle",
                "trace".to_owned(),
                key_off_s,
            )
        }
        Trace::Route(route) => (
            simulator.route(route, soc0, config)?,
            "route",
            config.driver.name().to_owned(),
            0.0,
        ),
    };
    let summary = super::metrics::summary(
        RunLabels {
            trace: trace.name().to_owned(),
            trace_kind: trace_kind.to_owned(),
            vehicle: vehicle.name.clone(),
            strategy: config.strategy.name().to_owned(),
            driver,
            mass_kg: vehicle.body.mass_kg,
            aux_w: config.aux_power_w,
            dt_s: config.dt_s,
            key_off_s,
        },
        &result.metrics,
    );
    Ok(SimRun { result, summary })
}
