//! The discretised optimal control problem of §3.1-3.2: grids, the course (a route cut into
//! stages of length ds), and the cost settings (γ, ṁ_norm, terminal SoC, P_aux). The settings'
//! ranges are checked by [`super::scenario`], the one way a [`Problem`] is built.
//!
//! Invariant: a [`Problem`] is feasible-looking by construction — grids validated, stops on
//! distinct non-adjacent nodes, every speed limit finite and ≥ 0, the start and the end at rest —
//! so the solver only reports infeasibility that comes from the physics.

use crate::grid::Axis;
use crate::route::Route;
use crate::vehicle::Vehicle;

use super::SolveError;

/// A uniform SoC axis (the solver's inner loop indexes it arithmetically).
#[derive(Debug, Clone, PartialEq)]
pub struct SocAxis {
    pub min: f64,
    pub step: f64,
    pub n: usize,
}

impl SocAxis {
    pub fn new(min: f64, max: f64, step: f64) -> Result<SocAxis, SolveError> {
        if !(min.is_finite() && max.is_finite() && step.is_finite())
            || step <= 0.0
            || min < 0.0
            || max > 1.0
            || max <= min
        {
            return Err(SolveError::grid(
                "soc",
                format!(
                "soc: need 0 ≤ min < max ≤ 1 and step > 0, got min {min}, max {max}, step {step}"
            ),
            ));
        }
        let n_f = (max - min) / step;
        if n_f >= 10_000.0 {
            return Err(SolveError::Grid(
                crate::Refusal::new(
                    "soc",
                    format!("soc: {n_f:.0} steps of {step}; allowed [2, 10000] points"),
                )
                .within(SOC_POINTS),
            ));
        }
        let n = n_f.round() as usize + 1;
        if (n_f - n_f.round()).abs() > 1e-6 {
            return Err(SolveError::grid(
                "soc",
                format!(
                    "soc: (max − min) = {:.6} is not a whole number of steps of {step:.6}",
                    max - min
                ),
            ));
        }
        if !(2..=10_000).contains(&n) {
            return Err(SolveError::Grid(
                crate::Refusal::new("soc", format!("soc: {n} points; allowed [2, 10000]"))
                    .within(SOC_POINTS),
            ));
        }
        Ok(SocAxis { min, step, n })
    }
    pub fn value(&self, i: usize) -> f64 {
        self.min + self.step * i as f64
    }
    pub fn max(&self) -> f64 {
        self.value(self.n - 1)
    }
}

/// The state and control grids (§3.2).
#[derive(Debug, Clone, PartialEq)]
pub struct DpGrid {
    pub soc: SocAxis,
    /// Speed nodes, m/s; the first is 0 (stops). Need not be uniform.
    pub speed_mps: Axis,
    /// Acceleration controls, m/s², increasing.
    pub accel_mps2: Vec<f64>,
    /// Engine power controls, W; the first is 0 (EV mode), the rest positive and increasing.
    pub engine_power_w: Vec<f64>,
}

impl DpGrid {
    /// The thesis's grid (§3.2): v 0-30 m/s every 1; SoC 20-90 % every 1.25 %; a −3 to 2.4 m/s²
    /// every 0.2; P_ICE 0-133 kW in 20 points.
    pub fn thesis() -> DpGrid {
        DpGrid::uniform(
            (0.20, 0.90, 0.0125),
            (0.0, 30.0, 1.0),
            (-3.0, 2.4, 0.2),
            (133e3, 20),
        )
        .expect("the thesis grid is valid")
    }

    /// Uniform grids from (min, max, step) triples and (max engine power, points).
    pub fn uniform(
        soc: (f64, f64, f64),
        speed: (f64, f64, f64),
        accel: (f64, f64, f64),
        engine: (f64, usize),
    ) -> Result<DpGrid, SolveError> {
        let soc = SocAxis::new(soc.0, soc.1, soc.2)?;
        let speeds = steps("speed", speed.0, speed.1, speed.2)?;
        let accels = steps("accel", accel.0, accel.1, accel.2)?;
        if engine.1 < 1 || engine.0.is_nan() || engine.0 < 0.0 {
            return Err(SolveError::grid(
                "engine_power",
                format!(
                    "engine_power: need max ≥ 0 and ≥ 1 point, got {} W in {} points",
                    engine.0, engine.1
                ),
            ));
        }
        let powers = if engine.1 == 1 {
            vec![0.0]
        } else {
            (0..engine.1)
                .map(|i| engine.0 * i as f64 / (engine.1 - 1) as f64)
                .collect()
        };
        DpGrid::new(soc, speeds, accels, powers)
    }

    pub fn new(
        soc: SocAxis,
        speed_mps: Vec<f64>,
        accel_mps2: Vec<f64>,
        engine_power_w: Vec<f64>,
    ) -> Result<DpGrid, SolveError> {
        let speed_mps = Axis::new("dp speed grid", speed_mps)
            .map_err(|e| SolveError::grid("speed", e.to_string()))?;
        if speed_mps.first() != 0.0 {
            return Err(SolveError::grid(
                "speed",
                format!(
                    "speed: the first node must be 0 m/s (stops), got {}",
                    speed_mps.first()
                ),
            ));
        }
        if speed_mps.len() > 1000 {
            return Err(SolveError::grid("speed", "speed: more than 1000 nodes"));
        }
        if accel_mps2.is_empty()
            || accel_mps2.len() > 1000
            || accel_mps2.windows(2).any(|w| w[1] <= w[0])
            || accel_mps2.iter().any(|a| !a.is_finite())
        {
            return Err(SolveError::grid(
                "accel",
                "accel: need 1 to 1000 finite, strictly increasing values",
            ));
        }
        if engine_power_w.is_empty()
            || engine_power_w.len() > 255
            || engine_power_w[0] != 0.0
            || engine_power_w.windows(2).any(|w| w[1] <= w[0])
            || engine_power_w.iter().any(|p| !p.is_finite())
        {
            return Err(SolveError::grid("engine_power", "engine_power: need 1 to 255 finite, strictly increasing values starting at 0 W (EV mode)"));
        }
        Ok(DpGrid {
            soc,
            speed_mps,
            accel_mps2,
            engine_power_w,
        })
    }

    pub fn n_states(&self) -> usize {
        self.soc.n * self.speed_mps.len()
    }
    pub fn n_controls(&self) -> usize {
        self.accel_mps2.len() * self.engine_power_w.len()
    }
}

/// Points of the SoC axis.
const SOC_POINTS: crate::limits::Range = crate::limits::Range::closed(2.0, 10_000.0, "points");

/// The stage length ds of a grid file, m.
const DS_M: crate::limits::Range = crate::limits::Range::open_below(0.0, 1000.0, "m");

/// Most points of a speed, acceleration or engine-power axis.
pub const MAX_AXIS_POINTS: usize = 1000;

/// Most stages a course is cut into (a week of 1,000 km at ds = 1 m).
pub const MAX_STAGES: usize = 1_000_000;

fn steps(what: &str, min: f64, max: f64, step: f64) -> Result<Vec<f64>, SolveError> {
    if !(min.is_finite() && max.is_finite() && step.is_finite()) || step <= 0.0 || max < min {
        return Err(SolveError::grid(
            what,
            format!("{what}: need min ≤ max and step > 0, got min {min}, max {max}, step {step}"),
        ));
    }
    let n_f = (max - min) / step;
    if n_f >= MAX_AXIS_POINTS as f64 {
        return Err(SolveError::grid(
            what,
            format!("{what}: {n_f:.0} steps of {step}; at most {MAX_AXIS_POINTS} points"),
        ));
    }
    if (n_f - n_f.round()).abs() > 1e-6 {
        return Err(SolveError::grid(
            what,
            format!(
                "{what}: (max − min) = {:.6} is not a whole number of steps of {step:.6}",
                max - min
            ),
        ));
    }
    let n = n_f.round() as usize + 1;
    if n > MAX_AXIS_POINTS {
        return Err(SolveError::grid(
            what,
            format!("{what}: {n} points; at most {MAX_AXIS_POINTS}"),
        ));
    }
    // Round to 12 digits so that −3 + 15·0.2 is exactly 0.
    Ok((0..n)
        .map(|i| ((min + step * i as f64) * 1e12).round() / 1e12)
        .collect())
}

/// A route cut into N stages: node k at s_k = k·ds, k = 0..N.
#[derive(Debug, Clone, PartialEq)]
pub struct Course {
    pub name: String,
    pub ds_m: f64,
    /// Speed limit at each node (N + 1 values); 0 where the vehicle must stand (stops, ends).
    pub limit_mps: Vec<f64>,
    /// Grade over each stage (N values), rad.
    pub grade_rad: Vec<f64>,
}

impl Course {
    /// Cuts `route` into stages of (about) `ds_m`: N = round(length/ds) stages of length/N, so the
    /// last node is the route's end. Stops go to the nearest node.
    pub fn from_route(route: &Route, ds_m: f64) -> Result<Course, SolveError> {
        if !(ds_m > 0.0 && ds_m.is_finite()) {
            return Err(SolveError::route(
                "route",
                format!("{}: ds must be a positive length, got {ds_m} m", route.name),
            ));
        }
        let n_f = (route.length_m / ds_m).round();
        if !(n_f <= MAX_STAGES as f64) {
            return Err(SolveError::grid("grid", format!(
                "{}: {:.0} m at ds = {ds_m} m is {n_f:.0} stages; at most {MAX_STAGES} (use a larger ds)",
                route.name, route.length_m
            )));
        }
        let n = (n_f as usize).max(2);
        let ds = route.length_m / n as f64;
        let mut limit_mps: Vec<f64> = (0..=n)
            .map(|k| route.speed_limit_mps(k as f64 * ds))
            .collect();
        let grade_rad: Vec<f64> = (0..n)
            .map(|k| route.grade_rad((k as f64 + 0.5) * ds))
            .collect();
        if let Some((k, v)) = limit_mps
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(SolveError::route(
                "route",
                format!(
                    "{}: speed limit {v} m/s at {:.1} m; must be finite and ≥ 0",
                    route.name,
                    k as f64 * ds
                ),
            ));
        }
        limit_mps[0] = 0.0;
        limit_mps[n] = 0.0;
        let mut stop_nodes = vec![0usize];
        for stop in &route.stops {
            let k = (stop.position_m / ds).round() as usize;
            if k > n {
                return Err(SolveError::route(
                    "route",
                    format!(
                        "{}: stop at {} m lies beyond the route's end ({} m)",
                        route.name, stop.position_m, route.length_m
                    ),
                ));
            }
            stop_nodes.push(k);
            limit_mps[k] = 0.0;
        }
        stop_nodes.push(n);
        stop_nodes.sort_unstable();
        stop_nodes.dedup();
        for w in stop_nodes.windows(2) {
            if w[1] - w[0] < 2 {
                return Err(SolveError::route("route", format!(
                    "{}: stops at {:.1} m and {:.1} m are closer than two stages ({:.1} m): the van cannot start and stop again between them",
                    route.name,
                    w[0] as f64 * ds,
                    w[1] as f64 * ds,
                    2.0 * ds
                )));
            }
        }
        // Nodes next to a stop must allow some speed, or the stop cannot be left or reached.
        for (k, &limit) in limit_mps.iter().enumerate().take(n).skip(1) {
            if limit == 0.0 && !stop_nodes.contains(&k) {
                return Err(SolveError::route(
                    "route",
                    format!(
                        "{}: speed limit 0 at {:.1} m outside a stop: the van could never pass",
                        route.name,
                        k as f64 * ds
                    ),
                ));
            }
        }
        Ok(Course {
            name: route.name.clone(),
            ds_m: ds,
            limit_mps,
            grade_rad,
        })
    }

    pub fn n_stages(&self) -> usize {
        self.grade_rad.len()
    }
    pub fn length_m(&self) -> f64 {
        self.ds_m * self.n_stages() as f64
    }
    /// Stages k..k+n as a course of their own (for split or suffix-sharing solves).
    pub fn slice(&self, start: usize, end: usize) -> Course {
        Course {
            name: format!("{}[{start}..{end}]", self.name),
            ds_m: self.ds_m,
            limit_mps: self.limit_mps[start..=end].to_vec(),
            grade_rad: self.grade_rad[start..end].to_vec(),
        }
    }
}

/// Cost and constraint settings of Eqs. (3.4)-(3.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostSettings {
    /// γ of Eq. (3.4): 0 weighs only travel time, 1 only energy.
    pub gamma: f64,
    /// ṁ_norm of Eq. (3.4), g/s.
    pub fuel_norm_gps: f64,
    /// SoC_T of Eq. (3.6).
    pub soc_terminal: f64,
    /// P_aux, W: the vehicle file's `auxiliary_power` unless overridden (600 W in §3.1.2).
    pub aux_power_w: f64,
}

/// ṁ_norm: the equivalent fuel rate, g/s, that costs as much as one second of travel at γ = 0.5.
/// 1 g/s (43 kW of fuel power) is about what the engine burns holding 25 m/s; with it γ from 0.1
/// to 0.9 moves the Route-19 optimum from near the fastest feasible driving to clearly
/// energy-saving driving (from 35 % SoC: 587.8 s and 9.20 MJ at γ = 0.1, 665.9 s at 0.7, 773.8 s
/// and 4.68 MJ at 0.9, measured with `phevlab pareto`; the thesis's Table 3.1 spans 582-643 s).
pub const DEFAULT_FUEL_NORM_GPS: f64 = 1.0;
/// SoC_T of Table 3.1: "the minimum terminal state of charge" (26 %).
pub const DEFAULT_SOC_TERMINAL: f64 = 0.26;

/// Everything the solver needs. Built by [`super::scenario::Scenario::problem`], which has
/// checked every setting's range.
#[derive(Debug, Clone)]
pub struct Problem {
    pub vehicle: Vehicle,
    pub course: Course,
    pub grid: DpGrid,
    pub cost: CostSettings,
}

impl Problem {
    /// The SoC window of Eq. (3.6) on this grid: [SoC_min, SoC_max] of the battery (the
    /// manufacturer's limits the simulator enforces, Eq. 2.25) within the grid. The floor is
    /// max(grid min, SoC_min), a continuous value (the cost-to-go's boundary knot holds it); the
    /// top is the highest SoC node at or below min(grid max, SoC_max), so that the top of the
    /// window is a node. States outside are infeasible.
    pub fn soc_window(&self) -> (f64, f64) {
        let g = &self.grid.soc;
        let b = &self.vehicle.battery;
        let floor = g.min.max(b.soc_min);
        (floor, g.value(self.soc_top_index()))
    }

    /// Index of the top SoC node of the window (see [`Problem::soc_window`]).
    pub fn soc_top_index(&self) -> usize {
        let g = &self.grid.soc;
        let cap = g.max().min(self.vehicle.battery.soc_max);
        (((cap - g.min) / g.step + 1e-9).floor().max(0.0) as usize).min(g.n - 1)
    }

    /// γ/(ṁ_norm·LHV): the stage cost of one joule drawn from the battery (Eqs. 3.4-3.5), per s
    /// of stage time and W of battery power.
    #[inline]
    pub fn cost_per_battery_joule(&self) -> f64 {
        self.cost.gamma / (self.cost.fuel_norm_gps * self.vehicle.engine.fuel_lhv_jpg)
    }

    /// The stage cost of Eqs. (3.4)-(3.5), seconds-equivalent.
    #[inline]
    pub fn stage_cost(&self, fuel_gps: f64, p_batt_w: f64, dt_s: f64) -> f64 {
        let eq = fuel_gps + p_batt_w / self.vehicle.engine.fuel_lhv_jpg;
        (self.cost.gamma * eq / self.cost.fuel_norm_gps + (1.0 - self.cost.gamma)) * dt_s
    }
}

/// A grid file's grids and stage length.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    pub grid: DpGrid,
    pub ds_m: f64,
}

impl GridSpec {
    /// The thesis's grids with ds = 10 m.
    pub fn thesis() -> GridSpec {
        GridSpec {
            grid: DpGrid::thesis(),
            ds_m: 10.0,
        }
    }

    pub fn from_file(path: &std::path::Path) -> Result<GridSpec, SolveError> {
        let text = crate::files::read_regular_file(path).map_err(|e| {
            SolveError::grid("grid", format!("{}: cannot read: {e}", path.display()))
        })?;
        GridSpec::from_yaml_str(&text, &path.display().to_string())
    }

    pub fn from_yaml_str(text: &str, file: &str) -> Result<GridSpec, SolveError> {
        use crate::protocol::grid_file::{AxisFile, GridFile};
        let f: GridFile = serde_saphyr::from_str(text).map_err(|e| {
            SolveError::grid(
                "grid",
                format!("{file}: {}", crate::protocol::yaml_error(&e, file)),
            )
        })?;
        let in_file = |e: SolveError| match e {
            SolveError::Grid(m) => SolveError::Grid(m.in_file(file)),
            other => other,
        };
        // Checked in the file's unit (percent) first, so the message speaks it.
        let p = &f.soc;
        if !(p.min_percent >= 0.0
            && p.min_percent < p.max_percent
            && p.max_percent <= 100.0
            && p.step_percent > 0.0)
        {
            return Err(SolveError::grid("soc", format!(
                "{file}: soc: need 0 ≤ min_percent < max_percent ≤ 100 % and step_percent > 0 %, got min_percent {}, max_percent {}, step_percent {}",
                p.min_percent, p.max_percent, p.step_percent
            )));
        }
        let soc = SocAxis::new(
            f.soc.min_percent / 100.0,
            f.soc.max_percent / 100.0,
            f.soc.step_percent / 100.0,
        )
        .map_err(in_file)?;
        let speed = match &f.speed {
            AxisFile::Steps(s) => {
                steps("speed", s.min_mps, s.max_mps, s.step_mps).map_err(in_file)?
            }
            AxisFile::Values(v) => v.values.clone(),
        };
        let accel = match &f.accel {
            AxisFile::Steps(s) => {
                steps("accel", s.min_mps2, s.max_mps2, s.step_mps2).map_err(in_file)?
            }
            AxisFile::Values(v) => v.values.clone(),
        };
        for (what, n) in [("speed.values", speed.len()), ("accel.values", accel.len())] {
            if n > MAX_AXIS_POINTS {
                return Err(SolveError::grid(
                    "grid",
                    format!("{file}: {what}: {n} points; at most {MAX_AXIS_POINTS}"),
                ));
            }
        }
        let power_ok = (1..=MAX_AXIS_POINTS).contains(&f.engine_power.points)
            && f.engine_power.max_kw >= 0.0
            && f.engine_power.max_kw <= 10_000.0;
        if !power_ok {
            return Err(SolveError::grid("engine_power", format!(
                "{file}: engine_power: need max_kw in [0, 10000] kW and points in [1, {MAX_AXIS_POINTS}], got max_kw {}, points {}",
                f.engine_power.max_kw, f.engine_power.points
            )));
        }
        let n = f.engine_power.points;
        let powers = if n == 1 {
            vec![0.0]
        } else {
            (0..n)
                .map(|i| f.engine_power.max_kw * 1e3 * i as f64 / (n - 1) as f64)
                .collect()
        };
        if !(f.ds_m > 0.0 && f.ds_m.is_finite() && f.ds_m <= 1000.0) {
            return Err(SolveError::Grid(
                crate::Refusal::new(
                    "ds_m",
                    format!("{file}: ds_m must be in (0, 1000], got {}", f.ds_m),
                )
                .within(DS_M),
            ));
        }
        Ok(GridSpec {
            grid: DpGrid::new(soc, speed, accel, powers).map_err(in_file)?,
            ds_m: f.ds_m,
        })
    }
}
