//! Speed and power-split co-optimisation by deterministic dynamic programming (thesis ch. 3).
//!
//! The problem ([`problem`]) is §3.1 exactly: stages every ds along the route, state (SoC, v),
//! control (P_ICE, a), the stage model of Eqs. (3.13)-(3.30) ([`model`]), the cost of
//! Eqs. (3.4)-(3.5) and the constraints of Eq. (3.6). [`solver`] is the fast exact solver,
//! [`naive`] the plain reference it is tested against, [`export`] writes the discretised
//! problem for other DP tools, and [`studies`] holds the studies of ch. 3 (γ sweeps, CD/CS
//! tables, γ bisection to a target travel time).
//!
//! Boundary: pure computation on in-memory inputs; no IO except `export`, which writes the files
//! it is handed.

mod backward;
mod circuit;
mod costfn;
pub mod export;
mod forward;
mod kernel;
pub mod model;
pub mod naive;
pub mod problem;
pub mod refine;
pub mod scenario;
pub mod solver;
pub mod studies;
mod table;

pub use crate::protocol::trajectory::{Totals, Trajectory, TrajectoryPoint};
pub use problem::{CostSettings, Course, DpGrid, Problem};
pub use scenario::{CostOptions, Scenario};
pub use solver::{
    backward, backward_with, forward, forward_from, Control, CostToGo, Kernel, Storage, Terminal,
};

/// A value the solver refuses: the field it belongs to (as the grid file, route or settings
/// name it: `soc`, `speed`, `ds_m`, `gamma`), what is wrong with it, and its allowed range where
/// one applies; a caller reads them off instead of parsing the message.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub field: String,
    pub message: String,
    pub allowed: Option<crate::limits::Range>,
}

impl Refusal {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Refusal {
        Refusal {
            field: field.into(),
            message: message.into(),
            allowed: None,
        }
    }

    /// The same refusal with its allowed range.
    pub fn within(mut self, allowed: crate::limits::Range) -> Refusal {
        self.allowed = Some(allowed);
        self
    }

    /// The same refusal with the message prefixed by the file it came from.
    pub fn in_file(mut self, file: &str) -> Refusal {
        self.message = format!("{file}: {}", self.message);
        self
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// What can go wrong setting up or solving a problem.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error("grid: {0}")]
    Grid(Refusal),
    #[error("route: {0}")]
    Route(Refusal),
    #[error("settings: {0}")]
    Settings(Refusal),
    /// The initial SoC lies outside the SoC window of Eq. (3.6) within the SoC grid.
    #[error("settings: initial SoC {value} lies outside the SoC window [{floor:.4}, {top:.4}] (the battery's SoC_min and SoC_max, Eq. 3.6, within the SoC grid)")]
    InitialSoc { value: f64, floor: f64, top: f64 },
    #[error("infeasible: {0}")]
    Infeasible(String),
}

impl SolveError {
    /// A refused grid value.
    pub fn grid(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Grid(Refusal::new(field, message))
    }

    /// A refused route.
    pub fn route(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Route(Refusal::new(field, message))
    }

    /// A refused setting.
    pub fn settings(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Settings(Refusal::new(field, message))
    }

    /// The refusal behind a grid, route or settings error.
    pub fn refusal(&self) -> Option<&Refusal> {
        match self {
            SolveError::Grid(r) | SolveError::Route(r) | SolveError::Settings(r) => Some(r),
            _ => None,
        }
    }
}

/// Backward pass, then forward reconstruction from (SoC0, v = 0), with the terminal SoC of the
/// problem's cost settings.
pub fn solve(
    problem: &Problem,
    soc0: f64,
    storage: Storage,
) -> Result<(CostToGo, Trajectory), SolveError> {
    let (floor, top) = problem.soc_window();
    if !(soc0 >= floor - 1e-12 && soc0 <= top + 1e-12) {
        return Err(SolveError::InitialSoc {
            value: soc0,
            floor,
            top,
        });
    }
    let ctg = backward(
        problem,
        Terminal::SocAtLeast(problem.cost.soc_terminal),
        storage,
    )?;
    let trajectory = forward(problem, &ctg, soc0)?;
    Ok((ctg, trajectory))
}

#[cfg(test)]
mod tests;

pub mod replay;

// The crates below, under the names their modules had in `shared` (`crate::vehicle::...`).
#[cfg(test)]
use phevlab_model::test_support;
use phevlab_model::{files, grid, limits, route, search, sim, vehicle};
use phevlab_protocol as protocol;
use phevlab_protocol::units;
