//! The battery pack: zeroth-order equivalent circuit (Eqs. 2.2-2.4) and the calibrated discharge
//! power limits (Eqs. 2.25-2.27).
//!
//! Sign convention: positive power and current discharge the pack.

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::grid::Table1;
use crate::protocol::vehicle_file::BatteryFile;
use crate::units::Dimension as D;

#[derive(Debug, Clone)]
pub struct Battery {
    /// V_oc(SoC), V.
    pub open_circuit_voltage: Table1,
    /// R_0(SoC), Ω.
    pub internal_resistance: Table1,
    /// C_nom, coulombs.
    pub capacity_c: f64,
    pub nominal_energy_j: f64,
    pub v_min: f64,
    pub v_max: f64,
    pub soc_min: f64,
    pub soc_max: f64,
    pub max_charge_current_a: f64,
    pub max_discharge_current_a: f64,
    /// Cells in series (what bounds the pack's voltage window per cell).
    pub cells_in_series: f64,
}

impl Battery {
    pub fn voc_v(&self, soc: f64) -> f64 {
        self.open_circuit_voltage.eval(soc)
    }
    pub fn r0_ohm(&self, soc: f64) -> f64 {
        self.internal_resistance.eval(soc)
    }

    /// I_BATT for a terminal power demand, Eq. (2.2); None when the circuit cannot deliver it
    /// (V_oc² < 4·P·R_0).
    #[inline]
    pub fn current_a(&self, soc: f64, power_w: f64) -> Option<f64> {
        current_from(self.voc_v(soc), self.r0_ohm(soc), power_w)
    }

    /// V_BATT = V_oc − I·R_0, Eq. (2.4).
    #[inline]
    pub fn terminal_voltage_v(&self, soc: f64, current_a: f64) -> f64 {
        self.voc_v(soc) - current_a * self.r0_ohm(soc)
    }

    /// dSoC/dt = −I/C_nom, Eq. (2.3).
    #[inline]
    pub fn soc_rate_per_s(&self, current_a: f64) -> f64 {
        -current_a / self.capacity_c
    }

    /// The discharge power limits of Eqs. (2.25)-(2.26), from the previous step's SoC and terminal
    /// voltage; Eq. (2.27) takes the least of them and the demand.
    pub fn discharge_limits_w(
        &self,
        soc_prev: f64,
        v_batt_prev: f64,
        dt_s: f64,
    ) -> DischargeLimits {
        let soc_w = (soc_prev - self.soc_min) / (dt_s / self.capacity_c) * v_batt_prev;
        let ocv_w = (self.voc_v(soc_prev) - self.v_min) / self.r0_ohm(soc_prev) * v_batt_prev;
        DischargeLimits { soc_w, ocv_w }
    }

    /// The current window [I_min, I_max] at circuit values (V_oc, R_0): the discharge and charge
    /// current limits, and V_BATT within [V_min, V_max] (Eq. 2.4; cf. the OCV limit of Eq. 2.26).
    #[inline]
    pub fn current_window_a(&self, voc_v: f64, r0_ohm: f64) -> (f64, f64) {
        let i_max = self
            .max_discharge_current_a
            .min((voc_v - self.v_min) / r0_ohm);
        let i_min = (-self.max_charge_current_a).max((voc_v - self.v_max) / r0_ohm);
        (i_min, i_max)
    }

    /// The SoC headroom of Eq. (2.25) as a current: the largest discharge current that keeps
    /// SoC ≥ SoC_min over a step of `dt_s` (explicit Euler on Eq. 2.3). Used in its exact form by
    /// the simulator (through [`terminal_power_at_current_w`]) and by the DP's stage constraint.
    #[inline]
    pub fn soc_headroom_current_a(&self, soc: f64, dt_s: f64) -> f64 {
        (soc - self.soc_min) * self.capacity_c / dt_s
    }

    /// Largest charging power (negative) the current limit allows at this SoC.
    pub fn max_charge_power_w(&self, soc: f64) -> f64 {
        let i = -self.max_charge_current_a;
        let v = (self.voc_v(soc) - i * self.r0_ohm(soc)).min(self.v_max);
        i * v
    }
}

/// Eq. (2.2) on given circuit values.
#[inline]
pub fn current_from(voc_v: f64, r0_ohm: f64, power_w: f64) -> Option<f64> {
    let disc = voc_v * voc_v - 4.0 * power_w * r0_ohm;
    if disc < 0.0 {
        return None;
    }
    Some((voc_v - disc.sqrt()) / (2.0 * r0_ohm))
}

/// P^SoC_disc and P^OCV_disc of Eqs. (2.25)-(2.26), W.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DischargeLimits {
    pub soc_w: f64,
    pub ocv_w: f64,
}

impl DischargeLimits {
    /// Eq. (2.27): P_BATT,new = min(P^SoC, P^OCV, P_BATT).
    pub fn apply(self, demand_w: f64) -> f64 {
        demand_w.min(self.soc_w).min(self.ocv_w)
    }
}

/// The terminal power V_oc·I − R_0·I² of the circuit of Eq. (2.2) at the current limit
/// `max_current_a`: the largest P_BATT whose current (Eq. 2.2) stays within it (I rises
/// monotonically with P up to the circuit's peak current V_oc/(2R_0)). Beyond that peak every
/// deliverable power is within the limit, so the peak power is returned. For a negative (charge)
/// current it is the (negative) terminal power of that current.
#[inline]
pub fn terminal_power_at_current_w(voc_v: f64, r0_ohm: f64, max_current_a: f64) -> f64 {
    let peak_current_a = voc_v / (2.0 * r0_ohm);
    let i = max_current_a.min(peak_current_a);
    voc_v * i - r0_ohm * i * i
}

impl Battery {
    /// The `battery` section of a vehicle file, in SI: SoC and voltage windows ordered, V_oc
    /// non-decreasing in SoC, both curves covering SoC 0..1.
    pub(crate) fn read(r: &FieldReader<'_>, b: &BatteryFile) -> Result<Battery, VehicleError> {
        let soc = |name: &str, q| r.scalar(name, q, D::Fraction, Range::closed(0.0, 1.0));
        let (soc_min, soc_max) = (soc("soc_min", &b.soc_min)?, soc("soc_max", &b.soc_max)?);
        if soc_max <= soc_min {
            return Err(r.error(
                "soc_max",
                format!(
                    "must exceed {} ({soc_min}), got {soc_max}",
                    r.field("soc_min")
                ),
            ));
        }
        let volts = |name: &str, q| r.scalar(name, q, D::Voltage, Range::positive(2_000.0));
        let (v_min, v_max) = (volts("v_min", &b.v_min)?, volts("v_max", &b.v_max)?);
        if v_max <= v_min {
            return Err(r.error(
                "v_max",
                format!(
                    "must exceed {} ({v_min} V), got {v_max} V",
                    r.field("v_min")
                ),
            ));
        }
        let ocv = r.curve(
            "open_circuit_voltage",
            &b.open_circuit_voltage,
            (D::Fraction, "soc"),
            (D::Voltage, "voltage_v", Range::positive(2_000.0)),
        )?;
        if let Some(i) = (1..ocv.values().len()).find(|&i| ocv.values()[i] < ocv.values()[i - 1]) {
            let (soc, v) = (ocv.axis().values(), ocv.values());
            return Err(r.error(
                "open_circuit_voltage",
                format!(
                    "V_oc must not decrease as SoC rises, but falls from {} V at SoC {} % (point {}) to {} V at SoC {} % (point {i})",
                    v[i - 1],
                    soc[i - 1] * 100.0,
                    i - 1,
                    v[i],
                    soc[i] * 100.0
                ),
            ));
        }
        covers_unit_interval(r, "open_circuit_voltage", &ocv)?;
        let r0 = r.curve(
            "internal_resistance",
            &b.internal_resistance,
            (D::Fraction, "soc"),
            (D::Resistance, "resistance_ohm", Range::positive(10.0)),
        )?;
        covers_unit_interval(r, "internal_resistance", &r0)?;
        let current = |name: &str, q| r.scalar(name, q, D::Current, Range::positive(5_000.0));
        let cells_in_series = r.count("cells_in_series", &b.cells_in_series, 1_000.0)?;
        let battery = Battery {
            open_circuit_voltage: ocv,
            internal_resistance: r0,
            cells_in_series,
            capacity_c: r.scalar("capacity", &b.capacity, D::Charge, Range::positive(1e7))?,
            nominal_energy_j: r.scalar(
                "nominal_energy",
                &b.nominal_energy,
                D::Energy,
                Range::positive(1e10),
            )?,
            v_min,
            v_max,
            soc_min,
            soc_max,
            max_charge_current_a: current("max_charge_current", &b.max_charge_current)?,
            max_discharge_current_a: current("max_discharge_current", &b.max_discharge_current)?,
        };
        Ok(battery)
    }
}

fn covers_unit_interval(r: &FieldReader<'_>, name: &str, t: &Table1) -> Result<(), VehicleError> {
    let a = t.axis();
    if a.first() > 0.0 || a.last() < 1.0 {
        return Err(r.error(
            name,
            format!(
                "SoC axis must cover [0, 1], covers [{}, {}]",
                a.first(),
                a.last()
            ),
        ));
    }
    Ok(())
}
