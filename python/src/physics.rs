//! `simulate`, `solve` and `pareto`: the library calls `phevlab simulate`, `phevlab solve` and
//! `phevlab pareto` make, in the same order with the same settings, the GIL released while they
//! run. Summaries cross as the JSON text the command line prints (so every number is the same
//! f64); per-step and per-node signals cross as numpy arrays, moved, not copied.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use shared::cycle::Cycle;
use shared::dp::problem::GridSpec;
use shared::dp::{refine, studies, CostOptions, Problem, Scenario, Storage};
use shared::sim::{self, DriverStyle, SimConfig, Strategy, Trace};
use shared::vehicle::Vehicle;

use crate::errors::{Failure, OrRaise};
use crate::vehicle::{or_builtin, PyRoute, PyVehicle};

/// The one of `all` whose `name_of` is `name`, or an invalid-input failure on `field` that lists
/// the names there are.
fn by_name<T: Copy>(
    field: &str,
    all: &[T],
    name_of: fn(T) -> &'static str,
    name: &str,
) -> Result<T, Failure> {
    all.iter()
        .copied()
        .find(|x| name_of(*x) == name)
        .ok_or_else(|| {
            let names: Vec<&str> = all.iter().map(|x| name_of(*x)).collect();
            Failure::invalid(
                field,
                format!(
                    "{field} `{name}` is unknown; give one of {}",
                    names.join(", ")
                ),
            )
        })
}

fn strategy(name: &str) -> Result<Strategy, Failure> {
    by_name("strategy", &Strategy::ALL, Strategy::name, name)
}

fn driver(name: &str) -> Result<DriverStyle, Failure> {
    by_name("driver", &DriverStyle::ALL, DriverStyle::name, name)
}

/// What is driven, as the caller gave it.
enum TraceArg {
    Named(String),
    Speeds(Vec<f64>, f64),
    Route(Arc<shared::route::Route>),
}

/// The settings of one simulation, checked and resolved as `phevlab simulate` resolves its flags.
struct SimRequest {
    vehicle: Arc<Vehicle>,
    trace: TraceArg,
    soc0: f64,
    config: SimConfig,
}

impl SimRequest {
    fn run(&self) -> Result<sim::SimRun, Failure> {
        sim::check_initial_soc(&self.vehicle, "soc0", self.soc0)?;
        let trace = match &self.trace {
            TraceArg::Named(spec) => Trace::Cycle(Cycle::resolve(spec, None)?),
            TraceArg::Speeds(speeds, step_s) => {
                Trace::Cycle(Cycle::from_speeds("array", speeds, *step_s)?)
            }
            TraceArg::Route(route) => Trace::Route(route.as_ref().clone()),
        };
        Ok(sim::simulate_trace(
            &self.vehicle,
            &trace,
            self.soc0,
            &self.config,
        )?)
    }
}

#[allow(clippy::too_many_arguments)]
fn request(
    cycle: Option<String>,
    speeds_mps: Option<Vec<f64>>,
    cycle_step_s: f64,
    route: Option<&PyRoute>,
    soc0: f64,
    vehicle: Option<&PyVehicle>,
    dt_s: f64,
    aux_w: Option<f64>,
    strategy_name: &str,
    driver_name: &str,
) -> Result<SimRequest, Failure> {
    let vehicle = or_builtin(vehicle);
    let trace = match (cycle, speeds_mps, route) {
        (Some(name), None, None) => TraceArg::Named(name),
        (None, Some(speeds), None) => TraceArg::Speeds(speeds, cycle_step_s),
        (None, None, Some(route)) => TraceArg::Route(Arc::clone(&route.inner)),
        _ => {
            return Err(Failure::invalid(
                "cycle",
                "give one of cycle (a name, a CSV path or an array of speeds) or route".to_owned(),
            ))
        }
    };
    let config = SimConfig {
        dt_s,
        aux_power_w: aux_w.unwrap_or(vehicle.aux_power_w),
        strategy: strategy(strategy_name)?,
        driver: driver(driver_name)?,
    };
    Ok(SimRequest {
        vehicle,
        trace,
        soc0,
        config,
    })
}

/// Simulates a cycle (`cycle`: a built-in name or a CSV path; or `speeds_mps` sampled every
/// `cycle_step_s` s) or a route, from rest at `soc0`. Returns (summary JSON, columns).
#[pyfunction]
#[pyo3(signature = (*, cycle=None, speeds_mps=None, cycle_step_s=1.0, route=None, soc0, vehicle=None, dt_s=1.0, aux_w=None, strategy="cd-cs", driver="normal"))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    cycle: Option<String>,
    speeds_mps: Option<numpy::PyReadonlyArray1<'py, f64>>,
    cycle_step_s: f64,
    route: Option<PyRef<'py, PyRoute>>,
    soc0: f64,
    vehicle: Option<PyRef<'py, PyVehicle>>,
    dt_s: f64,
    aux_w: Option<f64>,
    strategy: &str,
    driver: &str,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    let speeds_mps = speeds_mps.map(|a| a.as_array().to_vec());
    let request = request(
        cycle,
        speeds_mps,
        cycle_step_s,
        route.as_deref(),
        soc0,
        vehicle.as_deref(),
        dt_s,
        aux_w,
        strategy,
        driver,
    )
    .or_raise(py)?;
    let run = py.detach(|| request.run()).or_raise(py)?;
    let summary = serde_json::to_string(&run.summary).expect("a summary serialises");
    let columns = PyDict::new(py);
    let (values, flags) = run.result.series.into_columns();
    for (name, values) in values {
        columns.set_item(name, PyArray1::from_vec(py, values))?;
    }
    for (name, values) in flags {
        columns.set_item(name, PyArray1::from_vec(py, values))?;
    }
    Ok((summary, columns))
}

/// Times the library call `simulate` makes (`sim::simulate_trace`, the vehicle's simulator built
/// each time as in every call) for a named cycle or an array of speeds sampled every second,
/// `runs` times after a tenth as many warm-up runs, in Rust: the baseline the binding's per-call
/// overhead is measured against. Returns (median, minimum) µs per call.
#[pyfunction]
#[pyo3(signature = (*, cycle=None, speeds_mps=None, soc0, runs=200))]
pub fn bench_simulate(
    py: Python<'_>,
    cycle: Option<String>,
    speeds_mps: Option<numpy::PyReadonlyArray1<'_, f64>>,
    soc0: f64,
    runs: usize,
) -> PyResult<(f64, f64)> {
    let request = request(
        cycle,
        speeds_mps.map(|a| a.as_array().to_vec()),
        1.0,
        None,
        soc0,
        None,
        1.0,
        None,
        Strategy::CdCs.name(),
        DriverStyle::Normal.name(),
    )
    .or_raise(py)?;
    py.detach(|| -> Result<(f64, f64), Failure> {
        for _ in 0..(runs / 10).max(1) {
            std::hint::black_box(request.run()?);
        }
        let mut samples = Vec::with_capacity(runs.max(1));
        for _ in 0..runs.max(1) {
            let started = Instant::now();
            std::hint::black_box(request.run()?);
            samples.push(started.elapsed().as_secs_f64() * 1e6);
        }
        samples.sort_by(f64::total_cmp);
        Ok((samples[samples.len() / 2], samples[0]))
    })
    .or_raise(py)
}

/// The cost settings of a solve, as `phevlab solve`'s flags give them.
struct CostArgs {
    soc_terminal: f64,
    fuel_norm_gps: f64,
    aux_w: Option<f64>,
}

impl CostArgs {
    fn options(&self, gamma: f64) -> CostOptions {
        CostOptions {
            gamma,
            fuel_norm_gps: self.fuel_norm_gps,
            soc_terminal: self.soc_terminal,
            aux_power_w: self.aux_w,
        }
    }
}

/// The problem of `route` on `grid` (or the thesis grid) at `gamma`: the scenario (every range
/// checked there) applied to the route's course, as `phevlab solve` builds it.
fn problem(
    vehicle: Arc<Vehicle>,
    route: &shared::route::Route,
    grid: Option<&PathBuf>,
    cost: &CostArgs,
    gamma: f64,
) -> Result<Problem, Failure> {
    let spec = match grid {
        Some(path) => GridSpec::from_file(path)?,
        None => GridSpec::thesis(),
    };
    let scenario = Scenario::new(vehicle.as_ref().clone(), spec, &cost.options(gamma))?;
    let course = scenario.course(route)?;
    Ok(scenario.problem(course))
}

/// Solves the route at γ from `soc0` as `phevlab solve` does: the band refinement `refine`
/// (1 = off), the gap check on a `check_gap`× finer SoC grid (0 = off). Returns (summary
/// JSON, numeric columns, modes).
#[pyfunction]
#[pyo3(signature = (route, *, gamma, soc0, vehicle=None, grid=None, soc_terminal=shared::dp::problem::DEFAULT_SOC_TERMINAL, fuel_norm_gps=shared::dp::problem::DEFAULT_FUEL_NORM_GPS, aux_w=None, refine=refine::DEFAULT_REFINEMENT, check_gap=0, memory_mib=refine::DEFAULT_MEMORY_MIB))]
#[allow(clippy::too_many_arguments)]
pub fn solve<'py>(
    py: Python<'py>,
    route: PyRef<'py, PyRoute>,
    gamma: f64,
    soc0: f64,
    vehicle: Option<PyRef<'py, PyVehicle>>,
    grid: Option<PathBuf>,
    soc_terminal: f64,
    fuel_norm_gps: f64,
    aux_w: Option<f64>,
    refine: usize,
    check_gap: usize,
    memory_mib: usize,
) -> PyResult<(String, Bound<'py, PyDict>, Vec<&'static str>)> {
    let vehicle = or_builtin(vehicle.as_deref());
    let route = Arc::clone(&route.inner);
    let cost = CostArgs {
        soc_terminal,
        fuel_norm_gps,
        aux_w,
    };
    let (summary, trajectory) = py
        .detach(|| -> Result<_, Failure> {
            let limits = shared::limits::REFINEMENT;
            limits.check("refine", refine)?;
            limits.check("check_gap", check_gap)?;
            shared::limits::MEMORY_MIB.check("memory_mib", memory_mib)?;
            shared::limits::SOC.check("soc0", soc0)?;
            let problem = problem(vehicle, &route, grid.as_ref(), &cost, gamma)?;
            let storage = Storage::within(&problem, memory_mib << 20);
            let started = Instant::now();
            let solution = refine::solve_refined(&problem, soc0, refine, storage)?;
            let solve_s = started.elapsed().as_secs_f64();
            let check = if check_gap > 1 {
                Some(refine::check_gap(&problem, soc0, check_gap, storage)?)
            } else {
                None
            };
            let summary = shared::dp::refine::solve_summary(
                &problem,
                &solution,
                check.as_ref().map(|c| (check_gap, c)),
                solve_s,
            );
            Ok((summary, solution.trajectory))
        })
        .or_raise(py)?;
    let columns = PyDict::new(py);
    for (name, values) in trajectory.columns() {
        columns.set_item(name, PyArray1::from_vec(py, values))?;
    }
    let summary = serde_json::to_string(&summary).expect("a summary serialises");
    Ok((summary, columns, trajectory.modes()))
}

/// Pareto fronts as `phevlab pareto` solves them: one γ sweep per initial SoC (plain solves,
/// no band refinement). Returns the report's JSON.
#[pyfunction]
#[pyo3(signature = (route, *, soc0, gammas=None, vehicle=None, grid=None, soc_terminal=shared::dp::problem::DEFAULT_SOC_TERMINAL, fuel_norm_gps=shared::dp::problem::DEFAULT_FUEL_NORM_GPS, aux_w=None))]
#[allow(clippy::too_many_arguments)]
pub fn pareto(
    py: Python<'_>,
    route: PyRef<'_, PyRoute>,
    soc0: Vec<f64>,
    gammas: Option<Vec<f64>>,
    vehicle: Option<PyRef<'_, PyVehicle>>,
    grid: Option<PathBuf>,
    soc_terminal: f64,
    fuel_norm_gps: f64,
    aux_w: Option<f64>,
) -> PyResult<String> {
    let vehicle = or_builtin(vehicle.as_deref());
    let route = Arc::clone(&route.inner);
    let cost = CostArgs {
        soc_terminal,
        fuel_norm_gps,
        aux_w,
    };
    let gammas = gammas.unwrap_or_else(|| studies::PARETO_GAMMAS.to_vec());
    py.detach(|| -> Result<String, Failure> {
        for &s in &soc0 {
            shared::limits::SOC.check("soc0", s)?;
        }
        // Every γ is checked before the first solve; the template's own γ is replaced per solve.
        for &gamma in &gammas {
            cost.options(gamma).check()?;
        }
        let template = problem(vehicle, &route, grid.as_ref(), &cost, 0.5)?;
        let fronts = studies::gamma_soc_grid(&template, &soc0, &gammas)?;
        let report = studies::pareto_report(&template, &gammas, fronts);
        Ok(serde_json::to_string(&report).expect("a report serialises"))
    })
    .or_raise(py)
}
