//! The forward vehicle simulator of thesis Fig. 2.31 and its closed loop (driver, CD-CS EMS).
//!
//! Invariant: inside, everything is SI and validated once at the start of a run; the hot loop
//! (`step::Plant::step`, the driver, the EMS) does no allocation beyond pushing into a series
//! preallocated for a cycle's step count, and returns no errors.
//!
//! - [`step`]: one step of the plant (Eqs. 2.2-2.33), every signal returned.
//! - [`driver`]: speed-trace tracker and the IDM route driver.
//! - [`ems`]: the production-like CD-CS strategy, the baseline for the optimiser.
//! - [`series`]: the per-step signals (struct of arrays) and their CSV.
//! - [`metrics`]: fuel, battery and total energy, mpg/MPGe, tracking error.
//! - [`run`]: the loops over a cycle, a route, or recorded inputs.
//! - [`request`]: a run as a user asks for it (a cycle or a route, the SoC window checked) and
//!   its summary: what `phevlab simulate` and the Python binding both call.

pub mod driver;
pub mod ems;
pub mod metrics;
pub mod request;
pub mod run;
pub mod series;
pub mod step;

pub use driver::DriverStyle;
pub use ems::Strategy;
pub use request::{check_initial_soc, simulate_trace, SimRun, Trace};
pub use run::{
    simulate_cycle, simulate_open_loop, simulate_route, SimConfig, SimError, SimResult, Simulator,
};

#[cfg(test)]
mod tests;
