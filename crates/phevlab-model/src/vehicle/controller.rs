//! Calibration of the production-like CD-CS energy management (the baseline controller of
//! `sim::ems`, thesis section 2.3): the charge-sustaining set point and band, the engine's on/off
//! power thresholds and its minimum power and on-time.

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::protocol::vehicle_file::ControllerFile;
use crate::units::Dimension as D;

/// Calibration of the production-like CD-CS strategy (see `sim::ems`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CdCsCalibration {
    pub cs_soc_target: f64,
    pub cs_soc_band: f64,
    pub cs_engine_on_power_w: f64,
    pub cs_engine_off_power_w: f64,
    pub cs_charge_gain_w: f64,
    pub engine_min_power_w: f64,
    pub engine_min_on_time_s: f64,
}

impl CdCsCalibration {
    /// The `controller` section of a vehicle file; the CS set point must lie in the battery's
    /// window (at least `soc_min`).
    pub(crate) fn read(
        r: &FieldReader<'_>,
        c: &ControllerFile,
        soc_min: f64,
    ) -> Result<CdCsCalibration, VehicleError> {
        let power = |name: &str, q, max| r.scalar(name, q, D::Power, Range::non_negative(max));
        let target = r.scalar(
            "cs_soc_target",
            &c.cs_soc_target,
            D::Fraction,
            Range::closed(soc_min, 1.0),
        )?;
        let on = power("cs_engine_on_power", &c.cs_engine_on_power, 1e6)?;
        let off = power("cs_engine_off_power", &c.cs_engine_off_power, 1e6)?;
        if off > on {
            return Err(r.error(
                "cs_engine_off_power",
                format!("must not exceed cs_engine_on_power ({on} W), got {off} W"),
            ));
        }
        Ok(CdCsCalibration {
            cs_soc_target: target,
            cs_soc_band: r.scalar(
                "cs_soc_band",
                &c.cs_soc_band,
                D::Fraction,
                Range::closed(0.0, 0.5),
            )?,
            cs_engine_on_power_w: on,
            cs_engine_off_power_w: off,
            cs_charge_gain_w: power("cs_charge_gain", &c.cs_charge_gain, 1e8)?,
            engine_min_power_w: power("engine_min_power", &c.engine_min_power, 1e6)?,
            engine_min_on_time_s: r.scalar(
                "engine_min_on_time",
                &c.engine_min_on_time,
                D::Time,
                Range::non_negative(600.0),
            )?,
        })
    }
}
