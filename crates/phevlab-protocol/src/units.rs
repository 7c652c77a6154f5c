//! Units: the conversions allowed at the edges (files, reports), and the constants of the field.
//!
//! Everything inside phevlab is SI (kg, m, s, N, W, J, rad/s, V, A, Ω); a value read from a file
//! carries its unit, which must be one this module knows for the field's [`Dimension`], and is
//! converted here once. Reports convert back (mph, mpg, kWh) through the constants below.

/// Metres in a mile.
pub const M_PER_MILE: f64 = 1609.344;
/// m/s in one mph.
pub const MPS_PER_MPH: f64 = 0.44704;
/// Newtons in a pound-force.
pub const N_PER_LBF: f64 = 4.448_221_615_260_5;
/// Kilograms in a pound.
pub const KG_PER_LB: f64 = 0.453_592_37;
/// Joules in a kWh.
pub const J_PER_KWH: f64 = 3.6e6;
/// EPA's energy equivalent of one gallon of gasoline for MPGe, kWh.
pub const KWH_PER_GALLON_EQUIVALENT: f64 = 33.705;
/// Mass of a US gallon of gasoline (density 0.745 kg/L × 3.785 411 8 L), g.
pub const G_PER_GALLON_GASOLINE: f64 = 2820.1;
/// Standard gravity, m/s².
pub const G_MPS2: f64 = 9.81;
/// rad/s in one rpm.
pub const RADPS_PER_RPM: f64 = std::f64::consts::PI / 30.0;

/// The physical dimension a field of a vehicle file must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    Mass,
    Length,
    Volume,
    Force,
    /// Road-load B: N per (m/s).
    ForcePerSpeed,
    /// Road-load C: N per (m/s)².
    ForcePerSpeedSquared,
    Inertia,
    AngularSpeed,
    Torque,
    Power,
    Energy,
    Charge,
    Voltage,
    Resistance,
    Current,
    /// Lower heating value, J/g.
    SpecificEnergy,
    /// A number without unit (gains, efficiencies as fractions, tooth counts).
    Dimensionless,
    /// A fraction that may also be written in percent (SoC).
    Fraction,
    Pressure,
    Time,
    Acceleration,
    Speed,
}

impl Dimension {
    /// The SI unit every value of this dimension is converted to.
    pub fn si_unit(self) -> &'static str {
        match self {
            Dimension::Mass => "kg",
            Dimension::Length => "m",
            Dimension::Volume => "m^3",
            Dimension::Force => "N",
            Dimension::ForcePerSpeed => "N*s/m",
            Dimension::ForcePerSpeedSquared => "N*s^2/m^2",
            Dimension::Inertia => "kg*m^2",
            Dimension::AngularSpeed => "rad/s",
            Dimension::Torque => "N*m",
            Dimension::Power => "W",
            Dimension::Energy => "J",
            Dimension::Charge => "C",
            Dimension::Voltage => "V",
            Dimension::Resistance => "ohm",
            Dimension::Current => "A",
            Dimension::SpecificEnergy => "J/g",
            Dimension::Dimensionless => "1",
            Dimension::Fraction => "1",
            Dimension::Pressure => "Pa",
            Dimension::Time => "s",
            Dimension::Acceleration => "m/s^2",
            Dimension::Speed => "m/s",
        }
    }

    /// Units accepted for this dimension with their factor to SI.
    pub fn accepted(self) -> &'static [(&'static str, f64)] {
        match self {
            Dimension::Mass => &[("kg", 1.0), ("lb", KG_PER_LB)],
            Dimension::Length => &[("m", 1.0), ("mm", 1e-3), ("km", 1e3)],
            Dimension::Volume => &[("m^3", 1.0), ("L", 1e-3)],
            Dimension::Force => &[("N", 1.0), ("lbf", N_PER_LBF)],
            Dimension::ForcePerSpeed => &[("N*s/m", 1.0), ("lbf/mph", N_PER_LBF / MPS_PER_MPH)],
            Dimension::ForcePerSpeedSquared => &[
                ("N*s^2/m^2", 1.0),
                ("lbf/mph^2", N_PER_LBF / (MPS_PER_MPH * MPS_PER_MPH)),
            ],
            Dimension::Inertia => &[("kg*m^2", 1.0)],
            Dimension::AngularSpeed => &[("rad/s", 1.0), ("rpm", RADPS_PER_RPM)],
            Dimension::Torque => &[("N*m", 1.0)],
            Dimension::Power => &[("W", 1.0), ("kW", 1e3)],
            Dimension::Energy => &[("J", 1.0), ("Wh", 3600.0), ("kWh", J_PER_KWH)],
            Dimension::Charge => &[("C", 1.0), ("Ah", 3600.0)],
            Dimension::Voltage => &[("V", 1.0)],
            Dimension::Resistance => &[("ohm", 1.0), ("mohm", 1e-3)],
            Dimension::Current => &[("A", 1.0)],
            Dimension::SpecificEnergy => &[("J/g", 1.0), ("MJ/kg", 1e3)],
            Dimension::Dimensionless => &[("1", 1.0)],
            Dimension::Fraction => &[("1", 1.0), ("%", 0.01)],
            Dimension::Pressure => &[("Pa", 1.0), ("kPa", 1e3), ("bar", 1e5)],
            Dimension::Time => &[("s", 1.0)],
            Dimension::Acceleration => &[("m/s^2", 1.0)],
            Dimension::Speed => &[("m/s", 1.0), ("km/h", 1.0 / 3.6), ("mph", MPS_PER_MPH)],
        }
    }

    /// Converts `value` in `unit` to SI, or says which units would have been accepted.
    pub fn to_si(self, value: f64, unit: &str) -> Result<f64, String> {
        let unit = unit.trim();
        match self.accepted().iter().find(|(u, _)| *u == unit) {
            Some((_, factor)) => Ok(value * factor),
            None => {
                let names: Vec<&str> = self.accepted().iter().map(|(u, _)| *u).collect();
                Err(format!(
                    "unit `{unit}` is not one of [{}]",
                    names.join(", ")
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epa_road_load_converts_to_the_si_values_of_the_issue() {
        let a = Dimension::Force.to_si(31.400, "lbf").unwrap();
        let b = Dimension::ForcePerSpeed.to_si(0.4851, "lbf/mph").unwrap();
        let c = Dimension::ForcePerSpeedSquared
            .to_si(0.02263, "lbf/mph^2")
            .unwrap();
        assert!((a - 139.7).abs() < 0.05, "{a}");
        assert!((b - 4.827).abs() < 0.001, "{b}");
        assert!((c - 0.5037).abs() < 0.0005, "{c}");
    }

    #[test]
    fn an_unknown_unit_names_the_accepted_ones() {
        let err = Dimension::Mass.to_si(1.0, "stone").unwrap_err();
        assert!(err.contains("kg") && err.contains("stone"), "{err}");
    }
}
