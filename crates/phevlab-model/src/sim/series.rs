//! The simulated time series: one preallocated column per signal (struct of arrays), and its CSV
//! form.
//!
//! Guarantee: every column has exactly one value per step; pushing never reallocates when the
//! series was made with the run's step count, so the hot loop does not allocate.

use std::io::Write;

use super::step::StepSignals;

/// One row per step: the state at the step's start and the signals over the step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimSeries {
    pub time_s: Vec<f64>,
    /// The reference speed the driver tracked at this time (the cycle, or the route driver's).
    pub reference_speed_mps: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub soc: Vec<f64>,
    pub distance_m: Vec<f64>,
    pub battery_current_a: Vec<f64>,
    pub battery_voltage_v: Vec<f64>,
    pub battery_power_w: Vec<f64>,
    pub mga_power_w: Vec<f64>,
    pub mgb_power_w: Vec<f64>,
    pub mga_radps: Vec<f64>,
    pub mgb_radps: Vec<f64>,
    pub engine_radps: Vec<f64>,
    pub engine_torque_nm: Vec<f64>,
    pub mga_torque_nm: Vec<f64>,
    pub mgb_torque_nm: Vec<f64>,
    pub output_torque_nm: Vec<f64>,
    pub fuel_rate_gps: Vec<f64>,
    pub road_load_n: Vec<f64>,
    pub brake_n: Vec<f64>,
    pub grade_rad: Vec<f64>,
    pub discharge_limited: Vec<bool>,
    pub charge_limited: Vec<bool>,
}

/// CSV header, in column order.
pub const CSV_HEADER: &str = "time_s,reference_speed_mps,speed_mps,soc,distance_m,battery_current_a,battery_voltage_v,battery_power_w,\
mga_power_w,mgb_power_w,mga_radps,mgb_radps,engine_radps,engine_torque_nm,mga_torque_nm,mgb_torque_nm,output_torque_nm,\
fuel_rate_gps,road_load_n,brake_n,grade_rad,discharge_limited,charge_limited";

/// A named column of a series, moved out of it.
pub type Column<T> = (&'static str, Vec<T>);

/// The real-valued columns' names, in [`CSV_HEADER`]'s order.
const COLUMN_NAMES: [&str; 21] = [
    "time_s",
    "reference_speed_mps",
    "speed_mps",
    "soc",
    "distance_m",
    "battery_current_a",
    "battery_voltage_v",
    "battery_power_w",
    "mga_power_w",
    "mgb_power_w",
    "mga_radps",
    "mgb_radps",
    "engine_radps",
    "engine_torque_nm",
    "mga_torque_nm",
    "mgb_torque_nm",
    "output_torque_nm",
    "fuel_rate_gps",
    "road_load_n",
    "brake_n",
    "grade_rad",
];

impl SimSeries {
    pub fn with_capacity(n: usize) -> SimSeries {
        let f = || Vec::with_capacity(n);
        SimSeries {
            time_s: f(),
            reference_speed_mps: f(),
            speed_mps: f(),
            soc: f(),
            distance_m: f(),
            battery_current_a: f(),
            battery_voltage_v: f(),
            battery_power_w: f(),
            mga_power_w: f(),
            mgb_power_w: f(),
            mga_radps: f(),
            mgb_radps: f(),
            engine_radps: f(),
            engine_torque_nm: f(),
            mga_torque_nm: f(),
            mgb_torque_nm: f(),
            output_torque_nm: f(),
            fuel_rate_gps: f(),
            road_load_n: f(),
            brake_n: f(),
            grade_rad: f(),
            discharge_limited: Vec::with_capacity(n),
            charge_limited: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.time_s.len()
    }
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    #[inline]
    pub fn push(&mut self, s: &StepSignals, reference_speed_mps: f64, grade_rad: f64) {
        self.time_s.push(s.time_s);
        self.reference_speed_mps.push(reference_speed_mps);
        self.speed_mps.push(s.speed_mps);
        self.soc.push(s.soc);
        self.distance_m.push(s.distance_m);
        self.battery_current_a.push(s.battery_current_a);
        self.battery_voltage_v.push(s.battery_voltage_v);
        self.battery_power_w.push(s.battery_power_w);
        self.mga_power_w.push(s.mga_power_w);
        self.mgb_power_w.push(s.mgb_power_w);
        self.mga_radps.push(s.mga_radps);
        self.mgb_radps.push(s.mgb_radps);
        self.engine_radps.push(s.engine_radps);
        self.engine_torque_nm.push(s.engine_torque_nm);
        self.mga_torque_nm.push(s.mga_torque_nm);
        self.mgb_torque_nm.push(s.mgb_torque_nm);
        self.output_torque_nm.push(s.output_torque_nm);
        self.fuel_rate_gps.push(s.fuel_rate_gps);
        self.road_load_n.push(s.road_load_n);
        self.brake_n.push(s.brake_n);
        self.grade_rad.push(grade_rad);
        self.discharge_limited.push(s.discharge_limited);
        self.charge_limited.push(s.charge_limited);
    }

    /// The real-valued columns with their names, in [`CSV_HEADER`]'s order (the two flag
    /// columns, [`SimSeries::flag_columns`], follow them there).
    pub fn columns(&self) -> [(&'static str, &[f64]); 21] {
        let values: [&[f64]; 21] = [
            &self.time_s,
            &self.reference_speed_mps,
            &self.speed_mps,
            &self.soc,
            &self.distance_m,
            &self.battery_current_a,
            &self.battery_voltage_v,
            &self.battery_power_w,
            &self.mga_power_w,
            &self.mgb_power_w,
            &self.mga_radps,
            &self.mgb_radps,
            &self.engine_radps,
            &self.engine_torque_nm,
            &self.mga_torque_nm,
            &self.mgb_torque_nm,
            &self.output_torque_nm,
            &self.fuel_rate_gps,
            &self.road_load_n,
            &self.brake_n,
            &self.grade_rad,
        ];
        std::array::from_fn(|i| (COLUMN_NAMES[i], values[i]))
    }

    /// The series taken apart into its named columns, moved (the real-valued ones in
    /// [`SimSeries::columns`]'s order, then the flags), for callers that keep the vectors.
    pub fn into_columns(self) -> (Vec<Column<f64>>, [Column<bool>; 2]) {
        let values = [
            self.time_s,
            self.reference_speed_mps,
            self.speed_mps,
            self.soc,
            self.distance_m,
            self.battery_current_a,
            self.battery_voltage_v,
            self.battery_power_w,
            self.mga_power_w,
            self.mgb_power_w,
            self.mga_radps,
            self.mgb_radps,
            self.engine_radps,
            self.engine_torque_nm,
            self.mga_torque_nm,
            self.mgb_torque_nm,
            self.output_torque_nm,
            self.fuel_rate_gps,
            self.road_load_n,
            self.brake_n,
            self.grade_rad,
        ];
        (
            COLUMN_NAMES.into_iter().zip(values).collect(),
            [
                ("discharge_limited", self.discharge_limited),
                ("charge_limited", self.charge_limited),
            ],
        )
    }

    /// The flag columns (a battery limit cut the step), after [`SimSeries::columns`] in the CSV.
    pub fn flag_columns(&self) -> [(&'static str, &[bool]); 2] {
        [
            ("discharge_limited", &self.discharge_limited),
            ("charge_limited", &self.charge_limited),
        ]
    }

    /// Writes the series as CSV with [`CSV_HEADER`] to `out` (a buffered writer: one write per value).
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        writeln!(out, "{CSV_HEADER}")?;
        let columns = self.columns();
        let [discharge, charge] = self.flag_columns();
        for i in 0..self.len() {
            for (_, c) in &columns {
                write!(out, "{},", c[i])?;
            }
            writeln!(
                out,
                "{},{}",
                u8::from(discharge.1[i]),
                u8::from(charge.1[i])
            )?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_columns_are_the_csv_header_in_order() {
        let s = SimSeries::default();
        let names: Vec<&str> = s
            .columns()
            .iter()
            .map(|(n, _)| *n)
            .chain(s.flag_columns().iter().map(|(n, _)| *n))
            .collect();
        assert_eq!(names.join(","), CSV_HEADER);
        let (moved, flags) = s.into_columns();
        let moved: Vec<&str> = moved
            .iter()
            .map(|(n, _)| *n)
            .chain(flags.iter().map(|(n, _)| *n))
            .collect();
        assert_eq!(moved, names);
    }
}
