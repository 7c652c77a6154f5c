//! The engine: fuel map ψ(ω, T) (Eq. 2.1) with the calibration gain (Eq. 2.35), its maximum-torque
//! curve, its speed range (Eq. 3.24, 3.27) and its optimal operating line (Fig. 3.1).
//!
//! The OEM map is not public; [`willans_fuel_map`] generates one from a Willans-line model
//! (indicated efficiency × fuel mean effective pressure − friction mean effective pressure), the
//! classic physical description of a spark-ignition engine's fuel use, with an Atkinson-cycle
//! efficiency peak. A measured map can be loaded from CSV instead.

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::grid::{Axis, GridError, Table1, Table2};
use crate::protocol::vehicle_file::{EngineFile, FuelMapFile, WillansFile};
use crate::units::Dimension as D;

/// CSV corner of the fuel map.
pub const FUEL_MAP_CORNER: &str = "speed_radps\\torque_nm:fuel_gps";

/// A resolved engine, SI units.
#[derive(Debug, Clone)]
pub struct Engine {
    /// ψ(ω, T) in g/s before the gain of Eq. (2.35).
    pub fuel_map: Table2,
    pub max_torque: Table1,
    pub idle_speed_radps: f64,
    pub max_speed_radps: f64,
    pub inertia_kgm2: f64,
    pub fuel_lhv_jpg: f64,
    pub fuel_gain: f64,
    pub displacement_m3: f64,
    ool: OptimalOperatingLine,
}

/// The engine's optimal operating line: for each power, the (ω, T) of least fuel rate (Fig. 3.1).
#[derive(Debug, Clone)]
pub struct OptimalOperatingLine {
    /// Engine power axis, W; the first point is the least power the line covers.
    pub speed: Table1,
    pub max_power_w: f64,
}

/// One operating point of the engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnginePoint {
    pub speed_radps: f64,
    pub torque_nm: f64,
    pub fuel_gps: f64,
}

impl Engine {
    #[expect(
        clippy::too_many_arguments,
        reason = "the engine's physical parameters, each validated here once"
    )]
    pub fn new(
        fuel_map: Table2,
        max_torque: Table1,
        idle_speed_radps: f64,
        max_speed_radps: f64,
        inertia_kgm2: f64,
        fuel_lhv_jpg: f64,
        fuel_gain: f64,
        displacement_m3: f64,
    ) -> Result<Engine, GridError> {
        let ool = OptimalOperatingLine::compute(
            &fuel_map,
            &max_torque,
            idle_speed_radps,
            max_speed_radps,
        )?;
        Ok(Engine {
            fuel_map,
            max_torque,
            idle_speed_radps,
            max_speed_radps,
            inertia_kgm2,
            fuel_lhv_jpg,
            fuel_gain,
            displacement_m3,
            ool,
        })
    }

    /// Fuel mass rate, g/s: Eq. (2.1) times the gain of Eq. (2.35); zero when the engine is
    /// stopped (ω ≤ 0.1 rad/s, as in Eq. 2.13).
    #[inline]
    pub fn fuel_rate_gps(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        if speed_radps <= 0.1 {
            return 0.0;
        }
        (self.fuel_map.eval(speed_radps, torque_nm) * self.fuel_gain).max(0.0)
    }

    /// T_ICE^max(ω) of Eq. (3.27).
    #[inline]
    pub fn max_torque_nm(&self, speed_radps: f64) -> f64 {
        self.max_torque.eval(speed_radps)
    }

    pub fn ool(&self) -> &OptimalOperatingLine {
        &self.ool
    }

    /// The engine's point on the optimal operating line for `power_w`, or None above the line's
    /// maximum power. Below the least power the line covers, the engine runs at idle speed.
    pub fn ool_point(&self, power_w: f64) -> Option<EnginePoint> {
        if power_w > self.ool.max_power_w * (1.0 + 1e-9) || power_w < 0.0 {
            return None;
        }
        let speed_radps = self.ool.speed.eval(power_w);
        let torque_nm = power_w / speed_radps;
        Some(EnginePoint {
            speed_radps,
            torque_nm,
            fuel_gps: self.fuel_rate_gps(speed_radps, torque_nm),
        })
    }

    /// Brake efficiency at (ω, T): P / (ṁ_f · LHV).
    pub fn efficiency(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let fuel = self.fuel_rate_gps(speed_radps, torque_nm);
        if fuel <= 0.0 {
            return 0.0;
        }
        speed_radps * torque_nm / (fuel * self.fuel_lhv_jpg)
    }
}

impl OptimalOperatingLine {
    /// Scans speeds finely for each power on a 500 W grid and keeps the least-fuel speed.
    fn compute(
        fuel_map: &Table2,
        max_torque: &Table1,
        idle: f64,
        max: f64,
    ) -> Result<Self, GridError> {
        const N_SPEEDS: usize = 400;
        let speeds: Vec<f64> = (0..N_SPEEDS)
            .map(|i| idle + (max - idle) * i as f64 / (N_SPEEDS - 1) as f64)
            .collect();
        let max_power_w = speeds
            .iter()
            .map(|&w| w * max_torque.eval(w))
            .fold(0.0, f64::max);
        let step_w = 500.0;
        let n = (max_power_w / step_w).floor() as usize;
        let mut powers = Vec::with_capacity(n + 2);
        let mut best_speeds = Vec::with_capacity(n + 2);
        for k in 0..=n {
            let p = k as f64 * step_w;
            powers.push(p);
            best_speeds.push(best_speed(fuel_map, max_torque, &speeds, p));
        }
        if max_power_w - powers[powers.len() - 1] > 1.0 {
            powers.push(max_power_w);
            best_speeds.push(best_speed(fuel_map, max_torque, &speeds, max_power_w));
        }
        let axis = Axis::new("engine optimal operating line power", powers)?;
        Ok(OptimalOperatingLine {
            speed: Table1::new("engine optimal operating line speed", axis, best_speeds)?,
            max_power_w,
        })
    }
}

fn best_speed(fuel_map: &Table2, max_torque: &Table1, speeds: &[f64], power_w: f64) -> f64 {
    let mut best = (f64::INFINITY, speeds[0]);
    for &w in speeds {
        let t = power_w / w;
        if t > max_torque.eval(w) * (1.0 + 1e-9) {
            continue;
        }
        let fuel = fuel_map.eval(w, t);
        if fuel < best.0 {
            best = (fuel, w);
        }
    }
    best.1
}

/// Parameters of the Willans-line engine model.
#[derive(Debug, Clone, Copy)]
pub struct WillansModel {
    pub displacement_m3: f64,
    pub fuel_lhv_jpg: f64,
    pub peak_indicated_efficiency: f64,
    pub best_efficiency_speed_radps: f64,
    pub efficiency_speed_curvature: f64,
    pub fmep_pa: [f64; 3],
    pub enrichment_onset: f64,
    pub enrichment_loss: f64,
}

impl WillansModel {
    /// Friction torque T_f = FMEP(ω)·V_d/(4π) of a four-stroke engine.
    pub fn friction_torque_nm(&self, speed_radps: f64) -> f64 {
        let r = speed_radps / (1000.0 * crate::units::RADPS_PER_RPM);
        let fmep = self.fmep_pa[0] + self.fmep_pa[1] * r + self.fmep_pa[2] * r * r;
        fmep * self.displacement_m3 / (4.0 * std::f64::consts::PI)
    }

    /// Indicated efficiency e_i(ω, T): peak at the best speed, falling quadratically with relative
    /// speed deviation and linearly with enrichment above the onset fraction of maximum torque.
    pub fn indicated_efficiency(
        &self,
        speed_radps: f64,
        torque_nm: f64,
        max_torque_nm: f64,
    ) -> f64 {
        let dev =
            (speed_radps - self.best_efficiency_speed_radps) / self.best_efficiency_speed_radps;
        let load = torque_nm / max_torque_nm;
        let enrich =
            ((load - self.enrichment_onset) / (1.0 - self.enrichment_onset)).clamp(0.0, 1.0);
        self.peak_indicated_efficiency
            * (1.0 - self.efficiency_speed_curvature * dev * dev)
            * (1.0 - self.enrichment_loss * enrich)
    }

    /// ṁ_f = (T + T_f(ω))·ω / (e_i·LHV), g/s: the Willans line.
    pub fn fuel_rate_gps(&self, speed_radps: f64, torque_nm: f64, max_torque_nm: f64) -> f64 {
        let indicated_power_w =
            (torque_nm + self.friction_torque_nm(speed_radps)).max(0.0) * speed_radps;
        indicated_power_w
            / (self.indicated_efficiency(speed_radps, torque_nm, max_torque_nm) * self.fuel_lhv_jpg)
    }
}

/// Tabulates a Willans fuel map on `speed_points` speeds from idle to max and torques from 0 to
/// the curve's maximum (rounded up to `torque_step_nm`).
pub fn willans_fuel_map(
    model: &WillansModel,
    max_torque: &Table1,
    idle_radps: f64,
    max_radps: f64,
    speed_points: usize,
    torque_step_nm: f64,
) -> Result<Table2, GridError> {
    let speeds = Axis::linspace("engine fuel map speed", idle_radps, max_radps, speed_points)?;
    let t_top = max_torque.values().iter().cloned().fold(0.0, f64::max);
    let n_t = (t_top / torque_step_nm).ceil() as usize + 1;
    let torques = Axis::new(
        "engine fuel map torque",
        (0..n_t).map(|i| i as f64 * torque_step_nm).collect(),
    )?;
    Table2::from_fn("engine fuel map", speeds, torques, |w, t| {
        model.fuel_rate_gps(w, t, max_torque.eval(w))
    })
}

impl Engine {
    /// The `engine` section of a vehicle file, in SI: its fuel map generated from the Willans
    /// model or read from CSV, checked non-negative and non-decreasing in torque.
    pub(crate) fn read(r: &FieldReader<'_>, e: &EngineFile) -> Result<Engine, VehicleError> {
        let idle = r.scalar(
            "idle_speed",
            &e.idle_speed,
            D::AngularSpeed,
            Range::positive(2_000.0),
        )?;
        let max = r.scalar(
            "max_speed",
            &e.max_speed,
            D::AngularSpeed,
            Range::positive(2_000.0),
        )?;
        if max <= idle {
            return Err(r.error(
                "max_speed",
                format!(
                    "must exceed {} ({} {} = {idle:.2} rad/s), got {} {} = {max:.2} rad/s",
                    r.field("idle_speed"),
                    e.idle_speed.value,
                    e.idle_speed.unit,
                    e.max_speed.value,
                    e.max_speed.unit
                ),
            ));
        }
        let displacement = r.scalar(
            "displacement",
            &e.displacement,
            D::Volume,
            Range::positive(0.02),
        )?;
        let lhv = r.scalar(
            "fuel_lhv",
            &e.fuel_lhv,
            D::SpecificEnergy,
            Range::closed(10_000.0, 150_000.0),
        )?;
        let max_torque = r.curve(
            "max_torque",
            &e.max_torque,
            (D::AngularSpeed, "speed_radps"),
            (D::Torque, "max_torque_nm", Range::positive(5_000.0)),
        )?;
        let (fuel_map, csv) = match &e.fuel_map {
            FuelMapFile::Willans(w) => {
                let wr = r.section("fuel_map").section("willans");
                let model = WillansModel::read(&wr, w, displacement, lhv, (idle, max))?;
                let points = wr.points("speed_points", w.speed_points, 2..=1000)?;
                let step = wr.scalar(
                    "torque_step",
                    &w.torque_step,
                    D::Torque,
                    Range::closed(0.1, 100.0),
                )?;
                let map = willans_fuel_map(&model, &max_torque, idle, max, points, step)
                    .map_err(|e| wr.error("", e.to_string()))?;
                (map, None)
            }
            FuelMapFile::Csv(rel) => (
                r.section("fuel_map").csv_map("", rel, FUEL_MAP_CORNER)?,
                Some(r.path(rel)),
            ),
        };
        check_fuel_map(&r.section("fuel_map"), &fuel_map, csv.as_deref())?;
        Engine::new(
            fuel_map,
            max_torque,
            idle,
            max,
            r.scalar("inertia", &e.inertia, D::Inertia, Range::non_negative(10.0))?,
            lhv,
            r.scalar(
                "fuel_gain",
                &e.fuel_gain,
                D::Dimensionless,
                Range::closed(0.5, 2.0),
            )?,
            displacement,
        )
        .map_err(|err| r.error("", err.to_string()))
    }
}

impl WillansModel {
    /// The `engine.fuel_map.willans` section; the best-efficiency speed must lie in the
    /// engine's speed range `speed_range_radps` (idle, max).
    fn read(
        r: &FieldReader<'_>,
        w: &WillansFile,
        displacement_m3: f64,
        fuel_lhv_jpg: f64,
        (idle, max): (f64, f64),
    ) -> Result<WillansModel, VehicleError> {
        let fmep = |name: &str, q| r.scalar(name, q, D::Pressure, Range::non_negative(5e5));
        Ok(WillansModel {
            displacement_m3,
            fuel_lhv_jpg,
            peak_indicated_efficiency: r.scalar(
                "peak_indicated_efficiency",
                &w.peak_indicated_efficiency,
                D::Fraction,
                Range::positive(0.6),
            )?,
            best_efficiency_speed_radps: r.scalar(
                "best_efficiency_speed",
                &w.best_efficiency_speed,
                D::AngularSpeed,
                Range::closed(idle, max),
            )?,
            efficiency_speed_curvature: r.scalar(
                "efficiency_speed_curvature",
                &w.efficiency_speed_curvature,
                D::Dimensionless,
                Range::non_negative(0.9),
            )?,
            fmep_pa: [
                fmep("fmep_0", &w.fmep_0)?,
                fmep("fmep_1", &w.fmep_1)?,
                fmep("fmep_2", &w.fmep_2)?,
            ],
            enrichment_onset: r.scalar(
                "enrichment_onset",
                &w.enrichment_onset,
                D::Fraction,
                Range::closed(0.0, 0.99),
            )?,
            enrichment_loss: r.scalar(
                "enrichment_loss",
                &w.enrichment_loss,
                D::Fraction,
                Range::closed(0.0, 0.5),
            )?,
        })
    }
}

/// Fuel must not fall as torque rises at a fixed speed; a map that does is mis-built or mis-read.
/// When the map came from `csv`, the error gives its line and column (row ix is line ix + 2).
fn check_fuel_map(
    r: &FieldReader<'_>,
    map: &Table2,
    csv: Option<&str>,
) -> Result<(), VehicleError> {
    let ny = map.y_axis().len();
    let place = |ix: usize, iy: usize| match csv {
        Some(path) => format!(" ({path}, line {}, column {})", ix + 2, iy + 2),
        None => String::new(),
    };
    if let Some(i) = map.values().iter().position(|v| *v < 0.0) {
        let (ix, iy) = (i / ny, i % ny);
        return Err(r.error(
            "",
            format!(
                "fuel rates must be ≥ 0 g/s, found {} g/s{}",
                map.values()[i],
                place(ix, iy)
            ),
        ));
    }
    for (ix, w) in map.x_axis().values().iter().enumerate() {
        for iy in 1..ny {
            let (a, b) = (map.at(ix, iy - 1), map.at(ix, iy));
            if b < a {
                return Err(r.error(
                    "",
                    format!(
                        "fuel rate must not decrease with torque, but at {w} rad/s it falls from {a} g/s at {} N·m to {b} g/s at {} N·m{}",
                        map.y_axis().values()[iy - 1],
                        map.y_axis().values()[iy],
                        place(ix, iy)
                    ),
                ));
            }
        }
    }
    Ok(())
}
