//! The closed loop: driver → EMS → plant, stepped over a drive cycle or a route.
//!
//! Guarantees: a run validates its inputs once (SoC₀ in [0, 1], Δt in (0, 10] s, P_AUX finite
//! and ≥ 0) and then never fails or allocates inside the loop (the series is preallocated); a
//! route run ends at rest at the route's end or returns [`SimError::RouteNotFinished`].

use super::driver::{DriverStyle, RouteDriver, TraceDriver};
use super::ems::{CdCsController, EmsInputs, EmsTables, Strategy};
use super::metrics::SimMetrics;
use super::series::SimSeries;
use super::step::{Plant, PlantState, StepInput};
use crate::cycle::Cycle;
use crate::limits::AUX_POWER_W;
use crate::route::Route;
use crate::vehicle::Vehicle;

/// What a run needs beyond the vehicle and the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Δt, s (1 s by default, as the thesis's model).
    pub dt_s: f64,
    /// P_AUX, W.
    pub aux_power_w: f64,
    pub strategy: Strategy,
    /// Used by route runs.
    pub driver: DriverStyle,
}

impl SimConfig {
    /// Δt = 1 s, the vehicle's auxiliary power, CD-CS, normal driver.
    pub fn for_vehicle(vehicle: &Vehicle) -> SimConfig {
        SimConfig {
            dt_s: 1.0,
            aux_power_w: vehicle.aux_power_w,
            strategy: Strategy::CdCs,
            driver: DriverStyle::Normal,
        }
    }
}

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("initial SoC {value} is out of range; allowed [0, 1]")]
    InitialSoc { value: f64 },
    #[error("time step {value} s is out of range; allowed (0, 10] s")]
    TimeStep { value: f64 },
    #[error("aux_power_w: {value} is out of range; allowed {AUX_POWER_W}")]
    AuxPower { value: f64 },
    /// An initial SoC outside the battery's window; `field` names it as the caller's user wrote
    /// it (`--soc0` on the command line, `soc0` in Python).
    #[error("{field} {value} lies outside the battery's window [{soc_min:.4}, {soc_max:.4}] (SoC_min of Eq. 2.25 and soc_max of the vehicle file)")]
    OutsideWindow {
        field: &'static str,
        value: f64,
        soc_min: f64,
        soc_max: f64,
    },
    /// A setting outside the range a user may ask for (`limits::SIM_TIME_STEP_S`).
    #[error(transparent)]
    Range(#[from] crate::limits::OutOfRange),
    #[error("route `{route}`: the driver did not reach the end within {limit_s} s (stopped at {position_m:.0} m of {length_m:.0} m)")]
    RouteNotFinished {
        route: String,
        limit_s: f64,
        position_m: f64,
        length_m: f64,
    },
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct SimResult {
    pub series: SimSeries,
    pub initial: PlantState,
    pub final_state: PlantState,
    pub metrics: SimMetrics,
}

fn validate(soc0: f64, config: &SimConfig) -> Result<(), SimError> {
    if !(0.0..=1.0).contains(&soc0) {
        return Err(SimError::InitialSoc { value: soc0 });
    }
    if !(config.dt_s > 0.0 && config.dt_s <= 10.0) {
        return Err(SimError::TimeStep { value: config.dt_s });
    }
    if !AUX_POWER_W.contains(config.aux_power_w) {
        return Err(SimError::AuxPower {
            value: config.aux_power_w,
        });
    }
    Ok(())
}

/// Linear interpolation along a cycle with a forward-only cursor (times are visited in order).
#[derive(Debug)]
struct TraceCursor<'c> {
    cycle: &'c Cycle,
    i: usize,
}

impl TraceCursor<'_> {
    #[inline]
    fn at(&mut self, t: f64) -> (f64, f64) {
        let c = self.cycle;
        let n = c.time_s.len();
        if t >= c.time_s[n - 1] {
            return (c.speed_mps[n - 1], c.grade_rad[n - 1]);
        }
        while self.i + 1 < n && c.time_s[self.i + 1] <= t {
            self.i += 1;
        }
        let (t0, t1) = (c.time_s[self.i], c.time_s[self.i + 1]);
        let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let v = c.speed_mps[self.i] + w * (c.speed_mps[self.i + 1] - c.speed_mps[self.i]);
        let g = c.grade_rad[self.i] + w * (c.grade_rad[self.i + 1] - c.grade_rad[self.i]);
        (v, g)
    }
}

/// A vehicle made ready to simulate: the plant's constants and the EMS tables, computed once
/// and reused by every run.
#[derive(Debug, Clone)]
pub struct Simulator<'a> {
    pub vehicle: &'a Vehicle,
    pub plant: Plant<'a>,
    pub ems_tables: EmsTables,
}

impl<'a> Simulator<'a> {
    pub fn new(vehicle: &'a Vehicle) -> Simulator<'a> {
        Simulator {
            vehicle,
            plant: Plant::new(vehicle),
            ems_tables: EmsTables::new(vehicle),
        }
    }
}

/// Drives `cycle` from rest at `soc0` (builds a [`Simulator`]; reuse one for many runs).
pub fn simulate_cycle(
    vehicle: &Vehicle,
    cycle: &Cycle,
    soc0: f64,
    config: &SimConfig,
) -> Result<SimResult, SimError> {
    Simulator::new(vehicle).cycle(cycle, soc0, config)
}

/// Drives `route` from rest at `soc0` to rest at its end (see [`Simulator::route`]).
pub fn simulate_route(
    vehicle: &Vehicle,
    route: &Route,
    soc0: f64,
    config: &SimConfig,
) -> Result<SimResult, SimError> {
    Simulator::new(vehicle).route(route, soc0, config)
}

impl Simulator<'_> {
    /// Drives `cycle` from rest at `soc0`.
    pub fn cycle(
        &self,
        cycle: &Cycle,
        soc0: f64,
        config: &SimConfig,
    ) -> Result<SimResult, SimError> {
        validate(soc0, config)?;
        let vehicle = self.vehicle;
        let dt = config.dt_s;
        let n_steps = (cycle.duration_s() / dt - 1e-9).ceil().max(1.0) as usize;
        let plant = &self.plant;
        let mut ems = CdCsController::new(vehicle, &self.ems_tables, config.strategy, soc0);
        let mut driver = TraceDriver::new(plant.equivalent_mass_kg, plant.wheel_radius_m);
        let mut cursor = TraceCursor { cycle, i: 0 };
        let mut series = SimSeries::with_capacity(n_steps);
        let initial = PlantState::at_rest(vehicle, soc0);
        let mut state = initial;
        let m_eq = plant.equivalent_mass_kg;
        let (mut v_ref_now, mut grade) = cursor.at(0.0);
        for k in 0..n_steps {
            let t = k as f64 * dt;
            let (v_ref_next, grade_next) = cursor.at(t + dt);
            let road_load_n = vehicle.body.road_load_n(state.speed_mps, grade, m_eq);
            let wheel_torque_nm =
                driver.wheel_torque_nm(v_ref_now, v_ref_next, state.speed_mps, road_load_n, dt);
            close_loop(
                plant,
                &mut ems,
                &mut state,
                &mut series,
                (t, dt),
                wheel_torque_nm,
                config.aux_power_w,
                (grade, v_ref_now),
            );
            v_ref_now = v_ref_next;
            grade = grade_next;
        }
        let metrics =
            SimMetrics::from_run(vehicle, &series, &initial, &state, dt, ems.engine_starts);
        Ok(SimResult {
            series,
            initial,
            final_state: state,
            metrics,
        })
    }

    /// Drives `route` with the route driver of `config.driver`, from rest at `soc0` to rest at its end.
    pub fn route(
        &self,
        route: &Route,
        soc0: f64,
        config: &SimConfig,
    ) -> Result<SimResult, SimError> {
        validate(soc0, config)?;
        let vehicle = self.vehicle;
        let dt = config.dt_s;
        let plant = &self.plant;
        let mut ems = CdCsController::new(vehicle, &self.ems_tables, config.strategy, soc0);
        let mut driver = RouteDriver::new(
            route,
            config.driver,
            plant.equivalent_mass_kg,
            plant.wheel_radius_m,
        );
        // A generous bound: the whole route at 2 m/s plus every dwell plus ten minutes.
        let dwell_s: f64 = route.stops.iter().map(|s| s.dwell_s + 10.0).sum();
        let limit_s = route.length_m / 2.0 + dwell_s + 600.0;
        let max_steps = (limit_s / dt).ceil() as usize;
        let expected = (route.length_m / 8.0 / dt) as usize + 64;
        let mut series = SimSeries::with_capacity(expected.min(max_steps));
        let initial = PlantState::at_rest(vehicle, soc0);
        let mut state = initial;
        let m_eq = plant.equivalent_mass_kg;
        for k in 0..max_steps {
            let t = k as f64 * dt;
            let grade = route.grade_rad(state.distance_m);
            let (a, v_ref_next) = driver.reference(state.distance_m, state.speed_mps, dt);
            if driver.finished {
                break;
            }
            let road_load_n = vehicle.body.road_load_n(state.speed_mps, grade, m_eq);
            let wheel_torque_nm = driver.wheel_torque_nm(a, state.speed_mps, road_load_n);
            close_loop(
                plant,
                &mut ems,
                &mut state,
                &mut series,
                (t, dt),
                wheel_torque_nm,
                config.aux_power_w,
                (grade, v_ref_next),
            );
        }
        if !driver.finished {
            return Err(SimError::RouteNotFinished {
                route: route.name.clone(),
                limit_s,
                position_m: state.distance_m,
                length_m: route.length_m,
            });
        }
        let metrics =
            SimMetrics::from_run(vehicle, &series, &initial, &state, dt, ems.engine_starts);
        Ok(SimResult {
            series,
            initial,
            final_state: state,
            metrics,
        })
    }
}

/// Replays recorded model inputs open loop (Fig. 2.31 as the thesis validates it, §2.4-2.5).
pub fn simulate_open_loop(
    vehicle: &Vehicle,
    inputs: &[StepInput],
    soc0: f64,
    dt_s: f64,
) -> Result<SimResult, SimError> {
    validate(
        soc0,
        &SimConfig {
            dt_s,
            aux_power_w: 0.0,
            strategy: Strategy::CdCs,
            driver: DriverStyle::Normal,
        },
    )?;
    let plant = Plant::new(vehicle);
    let mut series = SimSeries::with_capacity(inputs.len());
    let initial = PlantState::at_rest(vehicle, soc0);
    let mut state = initial;
    for u in inputs {
        let signals = plant.step(&mut state, u, dt_s);
        series.push(&signals, f64::NAN, u.grade_rad);
    }
    let metrics = SimMetrics::from_run(vehicle, &series, &initial, &state, dt_s, 0);
    Ok(SimResult {
        series,
        initial,
        final_state: state,
        metrics,
    })
}

/// One closed-loop step, the same for cycles and routes: the EMS turns the driver's wheel-torque
/// request into plant inputs at the current state, the plant advances by dt, and the series
/// records the step with the reference speed and grade it was driven at. `time` is (t, dt),
/// `reference` is (grade, v_ref).
#[expect(
    clippy::too_many_arguments,
    reason = "the loop's parts (plant, EMS, state, series) are borrowed separately, as each loop owns them"
)]
fn close_loop(
    plant: &Plant,
    ems: &mut CdCsController<'_>,
    state: &mut PlantState,
    series: &mut SimSeries,
    time: (f64, f64),
    wheel_torque_nm: f64,
    aux_w: f64,
    reference: (f64, f64),
) {
    let ((t, dt), (grade_rad, v_ref_mps)) = (time, reference);
    let inputs = EmsInputs {
        time_s: t,
        speed_mps: state.speed_mps,
        soc: state.soc,
        v_batt_prev_v: state.v_batt_prev_v,
        wheel_torque_nm,
        aux_w,
        grade_rad,
    };
    let input = ems.command(&inputs, dt);
    let signals = plant.step(state, &input, dt);
    series.push(&signals, v_ref_mps, grade_rad);
}
