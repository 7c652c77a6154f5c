//! One resolved scenario: a validated vehicle, a grid and the cost options of Eqs. (3.4)-(3.6),
//! checked once, here, and turned into [`Problem`]s over any course. `solve`, `pareto`, `study`,
//! `compare` and the campaigns build their problems only through [`Scenario::problem`], so a
//! setting means the same in every command (the auxiliary power in particular: the vehicle
//! file's unless the options override it).
//!
//! Invariant: a [`Scenario`]'s settings lie inside their ranges ([`crate::limits`]): γ in
//! [0, 1], ṁ_norm in (0, 100] g/s, P_aux in [0, 20000] W, SoC_T inside the battery's window
//! (Eq. 2.25) within the SoC grid. The vehicle and the grid were validated when they were read,
//! the course when it was cut; a problem needs no further check. The names are the ones
//! [`CostSettings`] carries (`gamma`, `fuel_norm_gps`, `soc_terminal`, `aux_power_w`).

use crate::limits::{self, OutOfRange, Range};
use crate::route::Route;
use crate::vehicle::Vehicle;

use super::problem::{
    CostSettings, Course, DpGrid, GridSpec, Problem, SocAxis, DEFAULT_FUEL_NORM_GPS,
    DEFAULT_SOC_TERMINAL,
};
use super::SolveError;

/// The cost settings as a user gives them, before they meet a vehicle and a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostOptions {
    /// γ of Eq. (3.4).
    pub gamma: f64,
    /// ṁ_norm of Eq. (3.4), g/s.
    pub fuel_norm_gps: f64,
    /// SoC_T of Eq. (3.6), a fraction.
    pub soc_terminal: f64,
    /// P_aux, W; `None` takes the vehicle file's (`auxiliary_power`).
    pub aux_power_w: Option<f64>,
}

impl CostOptions {
    /// Table 3.1's settings at `gamma` (ṁ_norm 1 g/s, SoC_T 26 %), P_aux from the vehicle.
    pub fn new(gamma: f64) -> CostOptions {
        CostOptions {
            gamma,
            fuel_norm_gps: DEFAULT_FUEL_NORM_GPS,
            soc_terminal: DEFAULT_SOC_TERMINAL,
            aux_power_w: None,
        }
    }

    /// The options that reproduce `cost` exactly (P_aux given, not taken from a vehicle).
    pub fn from_settings(cost: &CostSettings) -> CostOptions {
        CostOptions {
            gamma: cost.gamma,
            fuel_norm_gps: cost.fuel_norm_gps,
            soc_terminal: cost.soc_terminal,
            aux_power_w: Some(cost.aux_power_w),
        }
    }

    /// Checks the ranges that need no vehicle or grid (γ, ṁ_norm, an explicit P_aux), so a
    /// command can refuse them before it reads a file.
    pub fn check(&self) -> Result<(), OutOfRange> {
        check_gamma(self.gamma)?;
        limits::FUEL_NORM_GPS.check("fuel_norm_gps", self.fuel_norm_gps)?;
        if let Some(aux) = self.aux_power_w {
            limits::AUX_POWER_W.check("aux_power_w", aux)?;
        }
        Ok(())
    }
}

/// γ against its range: the one check, shared by [`CostOptions::check`] and
/// [`Problem::with_gamma`].
fn check_gamma(gamma: f64) -> Result<f64, OutOfRange> {
    limits::GAMMA.check("gamma", gamma)
}

/// SoC_T against the battery's window (Eq. 2.25) within the SoC grid.
fn check_soc_terminal(
    soc_terminal: f64,
    vehicle: &Vehicle,
    soc: &SocAxis,
) -> Result<f64, OutOfRange> {
    let b = &vehicle.battery;
    let allowed = Range::closed(
        soc.min.max(b.soc_min),
        soc.max().min(b.soc_max),
        "(a fraction)",
    );
    allowed
        .check("soc_terminal", soc_terminal)
        .map_err(|e| OutOfRange {
            why: ": the battery's SoC_min and SoC_max (Eq. 2.25) within the SoC grid",
            ..e
        })
}

/// A vehicle, grids and cost settings that have passed every range check: problems over any
/// course follow without another check.
#[derive(Debug, Clone)]
pub struct Scenario {
    vehicle: Vehicle,
    grid: GridSpec,
    cost: CostSettings,
}

impl Scenario {
    /// Resolves `options` against the vehicle (P_aux) and checks every range once.
    pub fn new(
        vehicle: Vehicle,
        grid: GridSpec,
        options: &CostOptions,
    ) -> Result<Scenario, OutOfRange> {
        options.check()?;
        let soc_terminal = check_soc_terminal(options.soc_terminal, &vehicle, &grid.grid.soc)?;
        let cost = CostSettings {
            gamma: options.gamma,
            fuel_norm_gps: options.fuel_norm_gps,
            soc_terminal,
            // The vehicle's own value was checked when its file was read.
            aux_power_w: options.aux_power_w.unwrap_or(vehicle.aux_power_w),
        };
        Ok(Scenario {
            vehicle,
            grid,
            cost,
        })
    }

    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }
    /// The resolved settings (P_aux filled in from the vehicle where the options left it).
    pub fn cost(&self) -> &CostSettings {
        &self.cost
    }

    /// `route` cut into stages of the grid's ds (`Course::from_route`).
    pub fn course(&self, route: &Route) -> Result<Course, SolveError> {
        Course::from_route(route, self.grid.ds_m)
    }

    /// The problem over `course`.
    pub fn problem(&self, course: Course) -> Problem {
        Problem {
            vehicle: self.vehicle.clone(),
            course,
            grid: self.grid.grid.clone(),
            cost: self.cost,
        }
    }
}

impl Problem {
    /// The same problem at another γ (the studies' sweeps and bisections).
    pub fn with_gamma(&self, gamma: f64) -> Result<Problem, OutOfRange> {
        let mut problem = self.clone();
        problem.cost.gamma = check_gamma(gamma)?;
        Ok(problem)
    }

    /// The same problem on another SoC axis (finer, or a band of it); SoC_T must lie on it.
    pub fn with_soc_axis(&self, soc: SocAxis) -> Result<Problem, OutOfRange> {
        check_soc_terminal(self.cost.soc_terminal, &self.vehicle, &soc)?;
        let grid = DpGrid {
            soc,
            ..self.grid.clone()
        };
        Ok(Problem {
            grid,
            ..self.clone()
        })
    }
}

impl From<OutOfRange> for SolveError {
    fn from(e: OutOfRange) -> SolveError {
        SolveError::Settings(crate::Refusal::new(e.field, e.to_string()).within(e.allowed))
    }
}

#[cfg(test)]
mod tests;
