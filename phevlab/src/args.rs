//! Arguments that several subcommands share, and the one definition of every numeric flag's
//! allowed range: a quantity (SoC, Δt, counts, …) is checked against the same range, with the
//! same message, in every command, before any file is read or any computation starts. The
//! settings of a scenario (γ, ṁ_norm, SoC_T, P_aux) are parsed as plain numbers and checked by
//! the library, once, where they enter a model (`shared::dp::Scenario`, `shared::sim`), with
//! ranges from `shared::limits`: SoC_T's depends on the vehicle and the grid.
//!
//! Every numeric flag accepts a leading minus sign (`allow_negative_numbers`), so `--aux-w -6`
//! gets "aux_power_w: -6 is out of range; allowed [0, 20000] W" rather than clap's "unexpected
//! argument '-6'". A test walks the whole command tree to hold this.

use std::path::{Path, PathBuf};

use anyhow::Context;
use shared::dp::problem::GridSpec;
use shared::dp::{self, CostOptions, Problem, Scenario};
use shared::route::Route;
use shared::sim::DriverStyle;

use crate::vehicle_cmd::load_vehicle;

/// An allowed interval of a real-valued flag, in the flag's unit (the library's type, so a flag
/// and a file field speak the same interval).
pub use shared::limits::Range;

/// The value parser of the settings whose ranges the library checks where they enter a model
/// (γ, ṁ_norm, SoC_T and P_aux: `shared::dp::Scenario`, and the simulator for P_aux): a finite
/// number, whose range is then checked once, there, with the same message in every command.
pub fn number(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(value) if value.is_finite() => Ok(value),
        _ => Err(format!("`{text}` is not a finite number")),
    }
}

/// An allowed interval of a count flag (the library's type, so the Python binding checks the
/// same intervals).
pub use shared::limits::Count;

/// A state of charge, as a fraction (0.35 for 35 %); the battery window or the SoC grid narrows
/// it further once the vehicle or grid is known.
pub const SOC: Range = shared::limits::SOC;
/// Test mass, kg (the vehicle's own check, `Vehicle::with_mass_kg`, uses the same bounds).
pub const MASS_KG: Range = shared::limits::BODY_MASS_KG;
/// Simulator time step, s: beyond 2 s the driver and the explicit Euler steps of Eqs. 2.3 and
/// 2.19 stop tracking the trace (the library's range, which the Python binding checks too).
pub const DT_S: Range = shared::limits::SIM_TIME_STEP_S;
/// Travel-time tolerance of a bisection, s.
pub const TOLERANCE_S: Range = Range::open_below(0.0, 600.0, "s");
/// Memory for stored cost-to-go tables, MiB (1 TiB at most).
pub const MEMORY_MIB: Count = shared::limits::MEMORY_MIB;
/// Timed runs of a benchmark.
pub const RUNS: Count = Count {
    min: 1,
    max: 10_000_000,
    unit: "runs",
};
/// Stages of the DP benchmark route.
pub const BENCH_STAGES: Count = Count {
    min: 10,
    max: 1_000_000,
    unit: "stages",
};
/// Stages the naive reference solver runs in the DP benchmark.
pub const NAIVE_STAGES: Count = Count {
    min: 1,
    max: 10_000,
    unit: "stages",
};

/// SoC-grid refinement factor of `solve --check-gap` (0 = off) and `solve --refine` (1 = off).
pub const REFINEMENT: Count = shared::limits::REFINEMENT;

/// Local or remote worker processes of a campaign, and worker loops of `bench queue`.
pub const WORKERS: Count = shared::limits::WORKERS;
/// Solver threads of one worker.
pub const THREADS: Count = Count {
    min: 1,
    max: 1024,
    unit: "threads",
};
/// A lease's duration, s (the coordinator's `--lease-s`).
pub const LEASE_S: Range = Range::closed(0.2, 3600.0, "s");
/// The first back-off after a failed delivery, s.
pub const BACKOFF_S: Range = Range::closed(0.0, 600.0, "s");
/// Deliveries of a job before it fails for good.
pub const MAX_ATTEMPTS: Count = Count {
    min: 1,
    max: 100,
    unit: "deliveries",
};
/// The coordinator's total-work budget per campaign, kernel evaluations.
pub const MAX_WORK: Count = Count {
    min: 1,
    max: 1 << 62,
    unit: "kernel evaluations",
};
/// A per-job memory budget (coordinator or worker), MiB.
pub const JOB_MIB: Count = Count {
    min: 16,
    max: 1 << 24,
    unit: "MiB",
};
/// The coordinator's planning budget per submission, s.
pub const PLAN_S: Range = Range::closed(0.1, 3600.0, "s");
/// Client connections the coordinator keeps open at once.
pub const CONNECTIONS: Count = Count {
    min: 4,
    max: 1 << 20,
    unit: "connections",
};
/// Requests the coordinator handles at once.
pub const IN_FLIGHT: Count = Count {
    min: 1,
    max: 1 << 20,
    unit: "requests",
};
/// Workers a job must fail on the same way before it is failed for good.
pub const SAME_FAILURE_WORKERS: Count = Count {
    min: 1,
    max: 100,
    unit: "workers",
};
/// Largest request body the coordinator accepts.
pub const MAX_BODY_BYTES: Count = Count {
    min: 1024,
    max: 1 << 30,
    unit: "bytes",
};
/// A worker's idle time before it exits, s.
pub const IDLE_EXIT_S: Range = Range::closed(0.0, 86_400.0, "s");
/// A worker's grace on SIGTERM, s.
pub const GRACE_S: Range = Range::closed(0.0, 3600.0, "s");
/// Trivial jobs of `bench queue`.
pub const QUEUE_JOBS: Count = Count {
    min: 1,
    max: 10_000_000,
    unit: "jobs",
};
/// A seed of the scenario generator.
pub const SEED: Count = Count {
    min: 0,
    max: u32::MAX as usize,
    unit: "",
};
/// Sensor noise level of the scenarios, a multiple of each sensor's base noise.
pub const NOISE_LEVEL: Range = Range::closed(0.0, 100.0, "(× the base noise)");
/// Sample step of generated recordings, s.
pub const SAMPLE_STEP: Range = Range::closed(0.05, 5.0, "s");

/// Route driver style (IDM parameters of `shared::sim::driver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverArg {
    /// 8 % over the limit, accelerating up to 2.0 m/s², braking at 2.5 m/s².
    Aggressive,
    /// At the limit, 1.4 m/s² and 1.8 m/s².
    Normal,
    /// 8 % under the limit, 0.9 m/s² and 1.2 m/s².
    Relaxed,
}

impl DriverArg {
    pub fn style(self) -> DriverStyle {
        match self {
            DriverArg::Aggressive => DriverStyle::Aggressive,
            DriverArg::Normal => DriverStyle::Normal,
            DriverArg::Relaxed => DriverStyle::Relaxed,
        }
    }
}

/// Options shared by the solver commands (`solve`, `pareto`, `study`, `compare`).
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Terminal SoC constraint SoC_T of Eq. (3.6), a fraction within the battery's window and
    /// the SoC grid.
    #[arg(long, default_value_t = dp::problem::DEFAULT_SOC_TERMINAL,
          allow_negative_numbers = true, value_parser = number)]
    pub soc_terminal: f64,
    /// ṁ_norm of Eq. (3.4), g/s, in (0, 100].
    #[arg(long, default_value_t = dp::problem::DEFAULT_FUEL_NORM_GPS,
          allow_negative_numbers = true, value_parser = number)]
    pub fuel_norm_gps: f64,
    /// Auxiliary power P_aux, W, in [0, 20000] (default: the vehicle file's).
    #[arg(long = "aux-w", allow_negative_numbers = true, value_parser = number)]
    pub aux_power_w: Option<f64>,
    /// Memory for stored cost-to-go tables, MiB; beyond it the forward pass recomputes from
    /// checkpoints.
    #[arg(long, default_value_t = dp::refine::DEFAULT_MEMORY_MIB,
          allow_negative_numbers = true, value_parser = |s: &str| MEMORY_MIB.parse(s))]
    pub memory_mib: usize,
}

impl CommonArgs {
    /// The cost options at `gamma`: P_aux from `--aux-w`, or else the vehicle file's (resolved
    /// and checked by `Scenario::new`).
    pub fn options(&self, gamma: f64) -> CostOptions {
        CostOptions {
            gamma,
            fuel_norm_gps: self.fuel_norm_gps,
            soc_terminal: self.soc_terminal,
            aux_power_w: self.aux_power_w,
        }
    }
}

/// `--grid`, or the thesis grid when none is given.
pub fn load_grid(path: Option<&Path>) -> anyhow::Result<GridSpec> {
    match path {
        // Its errors say "grid: <file>: …" already.
        Some(p) => Ok(GridSpec::from_file(p)?),
        None => Ok(GridSpec::thesis()),
    }
}

/// A route file, read and validated (its errors name the file).
pub fn load_route(path: &Path) -> anyhow::Result<Route> {
    Route::from_file(path).context("reading the route")
}

/// The DP problem of `route` on `grid` with the common settings and `gamma`: the scenario
/// (vehicle, grid, settings; every range checked there) applied to the route's course.
pub fn load_problem(
    route: &Path,
    grid: Option<&Path>,
    common: &CommonArgs,
    gamma: f64,
) -> anyhow::Result<Problem> {
    let vehicle = load_vehicle(common.vehicle.as_deref())?;
    let route_file = route;
    let route = load_route(route)?;
    let spec = load_grid(grid)?;
    let scenario = Scenario::new(vehicle, spec, &common.options(gamma))?;
    let course = scenario
        .course(&route)
        .with_context(|| format!("cutting {} into stages", route_file.display()))?;
    Ok(scenario.problem(course))
}
