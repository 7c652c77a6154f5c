//! `phevlab._native`, the native half of the Python package `phevlab` (python/phevlab/ is the
//! other half: argument forms, result objects, pandas). It binds the public functions of
//! `shared` (and the coordinator client of `worker`) and holds no logic of its own: every
//! number comes from the same library call the command line makes, with the GIL released while
//! it runs, and every error becomes a `phevlab.errors` exception carrying the library's message,
//! field path and range.

use pyo3::prelude::*;

mod campaign;
mod diagnose;
mod errors;
mod fault;
mod physics;
mod vehicle;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "DEFAULT_SOC_TERMINAL",
        shared::dp::problem::DEFAULT_SOC_TERMINAL,
    )?;
    m.add(
        "DEFAULT_FUEL_NORM_GPS",
        shared::dp::problem::DEFAULT_FUEL_NORM_GPS,
    )?;
    m.add("DEFAULT_REFINEMENT", shared::dp::refine::DEFAULT_REFINEMENT)?;
    m.add("DEFAULT_MEMORY_MIB", shared::dp::refine::DEFAULT_MEMORY_MIB)?;
    m.add_class::<vehicle::PyVehicle>()?;
    m.add_class::<vehicle::PyRoute>()?;
    m.add_class::<campaign::PyClient>()?;
    m.add_function(wrap_pyfunction!(physics::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(physics::bench_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(physics::solve, m)?)?;
    m.add_function(wrap_pyfunction!(physics::pareto, m)?)?;
    m.add_function(wrap_pyfunction!(campaign::run_campaign, m)?)?;
    m.add_function(wrap_pyfunction!(diagnose::diagnose, m)?)?;
    Ok(())
}
