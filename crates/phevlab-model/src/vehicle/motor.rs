//! An electric machine (MGA or MGB): loss map Ploss(ω, T) and speed-dependent torque limits
//! (Eqs. 2.6-2.7, 3.25-3.29).
//!
//! The OEM maps are not public; [`physical_loss_map`] generates one from the standard loss
//! decomposition of a permanent-magnet machine and its inverter: copper k_cu·T², iron
//! k_fe·|ω|^1.5, mechanical k_mech·ω² and a constant inverter term. Sign convention: positive
//! torque and speed in the same direction motor; electrical power positive draws from the battery.

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::grid::{Axis, GridError, Table1, Table2};
use crate::protocol::vehicle_file::{MotorFile, MotorLossFile, MotorLossModelFile};
use crate::units::Dimension as D;

/// CSV corner of a loss map.
pub const LOSS_MAP_CORNER: &str = "speed_radps\\torque_nm:loss_w";

#[derive(Debug, Clone)]
pub struct Motor {
    /// Ploss(ω, T) in W over ω ∈ [−ω_max, ω_max] and T ∈ [−T_peak, T_peak].
    pub loss_map: Table2,
    /// T_max(|ω|) ≥ 0; the generating limit is its mirror, T_min(ω) = −T_max(|ω|).
    pub torque_limit: Table1,
    pub max_speed_radps: f64,
    pub peak_power_w: f64,
    pub peak_torque_nm: f64,
    pub inertia_kgm2: f64,
}

impl Motor {
    /// Ploss(ω, T), W.
    #[inline]
    pub fn loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        self.loss_map.eval(speed_radps, torque_nm).max(0.0)
    }
    /// Electrical power, Eqs. (2.6)-(2.7): P = ω·T + Ploss(ω, T).
    #[inline]
    pub fn electric_power_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        speed_radps * torque_nm + self.loss_w(speed_radps, torque_nm)
    }
    /// T^max(ω) of Eq. (3.29).
    #[inline]
    pub fn max_torque_nm(&self, speed_radps: f64) -> f64 {
        self.torque_limit.eval(speed_radps.abs())
    }
    /// T^min(ω) of Eqs. (3.28)-(3.29).
    #[inline]
    pub fn min_torque_nm(&self, speed_radps: f64) -> f64 {
        -self.torque_limit.eval(speed_radps.abs())
    }
    /// |ω| within the machine's speed range (Eqs. 3.25-3.26).
    #[inline]
    pub fn speed_ok(&self, speed_radps: f64) -> bool {
        speed_radps.abs() <= self.max_speed_radps
    }
    /// Shaft efficiency at (ω, T): mechanical over electrical when motoring, the inverse when
    /// generating; 0 where no power flows.
    pub fn efficiency(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let mech = speed_radps * torque_nm;
        let elec = self.electric_power_w(speed_radps, torque_nm);
        if mech > 0.0 && elec > 0.0 {
            mech / elec
        } else if mech < 0.0 && elec < 0.0 {
            elec / mech
        } else {
            0.0
        }
    }
}

/// Coefficients of the physical loss model.
#[derive(Debug, Clone, Copy)]
pub struct MotorLossModel {
    pub copper_w_per_nm2: f64,
    pub iron_w_per_radps15: f64,
    pub mechanical_w_per_radps2: f64,
    pub constant_w: f64,
}

impl MotorLossModel {
    pub fn loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let w = speed_radps.abs();
        self.copper_w_per_nm2 * torque_nm * torque_nm
            + self.iron_w_per_radps15 * w.powf(1.5)
            + self.mechanical_w_per_radps2 * w * w
            + self.constant_w
    }
}

/// min(T_peak, P_peak/|ω|) on `n` speeds from 0 to ω_max.
pub fn default_torque_limit(
    peak_torque_nm: f64,
    peak_power_w: f64,
    max_speed_radps: f64,
    n: usize,
) -> Result<Table1, GridError> {
    // Put a point exactly at the corner speed so the curve is exact there.
    let corner = peak_power_w / peak_torque_nm;
    let mut speeds: Vec<f64> = (0..n)
        .map(|i| max_speed_radps * i as f64 / (n - 1) as f64)
        .collect();
    if corner > 0.0 && corner < max_speed_radps {
        speeds.push(corner);
        speeds.sort_by(f64::total_cmp);
        speeds.dedup();
    }
    let axis = Axis::new("motor torque limit speed", speeds)?;
    Table1::from_fn("motor torque limit", axis, |w| {
        if w <= corner {
            peak_torque_nm
        } else {
            peak_power_w / w
        }
    })
}

/// Tabulates the loss model on a symmetric (ω, T) grid.
pub fn physical_loss_map(
    model: &MotorLossModel,
    peak_torque_nm: f64,
    max_speed_radps: f64,
    speed_points: usize,
    torque_points: usize,
) -> Result<Table2, GridError> {
    let speeds = Axis::linspace(
        "motor loss map speed",
        -max_speed_radps,
        max_speed_radps,
        speed_points,
    )?;
    let torques = Axis::linspace(
        "motor loss map torque",
        -peak_torque_nm,
        peak_torque_nm,
        torque_points,
    )?;
    Table2::from_fn("motor loss map", speeds, torques, |w, t| model.loss_w(w, t))
}

impl Motor {
    /// A machine's section (`mga` or `mgb`) of a vehicle file, in SI: its torque limit from the
    /// file or from peak torque and power, its loss map generated or read from CSV, losses ≥ 0.
    pub(crate) fn read(r: &FieldReader<'_>, m: &MotorFile) -> Result<Motor, VehicleError> {
        let peak_power_w = r.scalar("peak_power", &m.peak_power, D::Power, Range::positive(1e6))?;
        let peak_torque_nm = r.scalar(
            "peak_torque",
            &m.peak_torque,
            D::Torque,
            Range::positive(5_000.0),
        )?;
        let max_speed_radps = r.scalar(
            "max_speed",
            &m.max_speed,
            D::AngularSpeed,
            Range::positive(5_000.0),
        )?;
        let torque_limit = match &m.torque_limit {
            Some(curve) => r.curve(
                "torque_limit",
                curve,
                (D::AngularSpeed, "speed_radps"),
                (D::Torque, "max_torque_nm", Range::non_negative(5_000.0)),
            )?,
            None => default_torque_limit(peak_torque_nm, peak_power_w, max_speed_radps, 41)
                .map_err(|e| r.error("", e.to_string()))?,
        };
        let loss_map = match &m.loss_map {
            MotorLossFile::Physical(p) => {
                let pr = r.section("loss_map").section("physical");
                let model = MotorLossModel::read(&pr, p)?;
                physical_loss_map(
                    &model,
                    peak_torque_nm,
                    max_speed_radps,
                    pr.points("speed_points", p.speed_points, 3..=1000)?,
                    pr.points("torque_points", p.torque_points, 3..=1000)?,
                )
                .map_err(|e| pr.error("", e.to_string()))?
            }
            MotorLossFile::Csv(rel) => r.section("loss_map").csv_map("", rel, LOSS_MAP_CORNER)?,
        };
        r.non_negative_losses("loss_map", &loss_map)?;
        Ok(Motor {
            loss_map,
            torque_limit,
            max_speed_radps,
            peak_power_w,
            peak_torque_nm,
            inertia_kgm2: r.scalar("inertia", &m.inertia, D::Inertia, Range::non_negative(10.0))?,
        })
    }
}

impl MotorLossModel {
    /// The `<machine>.loss_map.physical` section's coefficients.
    fn read(r: &FieldReader<'_>, p: &MotorLossModelFile) -> Result<MotorLossModel, VehicleError> {
        let coefficient =
            |name: &str, q, max| r.scalar(name, q, D::Dimensionless, Range::non_negative(max));
        Ok(MotorLossModel {
            copper_w_per_nm2: coefficient("copper", &p.copper, 10.0)?,
            iron_w_per_radps15: coefficient("iron", &p.iron, 10.0)?,
            mechanical_w_per_radps2: coefficient("mechanical", &p.mechanical, 1.0)?,
            constant_w: r.scalar(
                "constant",
                &p.constant,
                D::Power,
                Range::non_negative(10_000.0),
            )?,
        })
    }
}
