//! The allowed range of every scalar a user sets for a simulation or an optimisation (γ, ṁ_norm,
//! P_aux, SoC), written once. The library checks a value against its range where the value enters
//! a model ([`crate::dp::scenario::Scenario::new`] for the optimiser, `sim::run` for the
//! simulator); the command line uses the same [`Range`] type for its own flags.
//!
//! Guarantee: a message says which field, the value, and the allowed interval in the field's
//! unit: `aux_power_w: -6 is out of range; allowed [0, 20000] W`.

use std::fmt;

/// An allowed interval of a real value, in the value's unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: f64,
    pub max: f64,
    /// The minimum itself is not allowed: (min, max].
    pub min_open: bool,
    /// Unit as printed after the interval (empty for a plain number).
    pub unit: &'static str,
}

impl Range {
    pub const fn closed(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_open: false,
            unit,
        }
    }

    pub const fn open_below(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_open: true,
            unit,
        }
    }

    /// Whether `value` lies inside (NaN never does).
    pub fn contains(&self, value: f64) -> bool {
        let above = if self.min_open {
            value > self.min
        } else {
            value >= self.min
        };
        above && value <= self.max
    }

    /// The interval as printed in messages: `[0, 20000] W`, `(0, 2] s`.
    pub fn describe(&self) -> String {
        self.to_string()
    }

    /// `value` if it lies inside, else the error naming `field`.
    pub fn check(&self, field: &'static str, value: f64) -> Result<f64, OutOfRange> {
        if self.contains(value) {
            Ok(value)
        } else {
            Err(OutOfRange {
                field,
                value,
                allowed: *self,
                why: "",
            })
        }
    }

    /// Parses a finite number within the range (the command line's value parser).
    pub fn parse(&self, text: &str) -> Result<f64, String> {
        let value: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("`{text}` is not a number; allowed {self}"))?;
        if !value.is_finite() || !self.contains(value) {
            return Err(format!("{value} is out of range; allowed {self}"));
        }
        Ok(value)
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Bounds computed on a grid (0.2 + 56 × 0.0125) print as the number meant (0.9).
        let tidy = |x: f64| {
            if x.is_finite() && x.abs() < 1e6 {
                (x * 1e9).round() / 1e9
            } else {
                x
            }
        };
        let open = if self.min_open { '(' } else { '[' };
        write!(f, "{open}{}, {}]", tidy(self.min), tidy(self.max))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// An allowed interval of a whole number (a count, a refinement factor), in the count's unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Count {
    pub min: usize,
    pub max: usize,
    pub unit: &'static str,
}

impl Count {
    /// The interval as a real one, for messages: `[0, 100] (times finer)`.
    pub fn as_range(&self) -> Range {
        Range::closed(self.min as f64, self.max as f64, self.unit)
    }

    /// `value` if it lies inside, else the error naming `field`.
    pub fn check(&self, field: &'static str, value: usize) -> Result<usize, OutOfRange> {
        if (self.min..=self.max).contains(&value) {
            Ok(value)
        } else {
            Err(OutOfRange {
                field,
                value: value as f64,
                allowed: self.as_range(),
                why: " (a whole number)",
            })
        }
    }

    /// Parses a whole number within the interval (the command line's value parser): a negative
    /// or fractional count gets the same answer as one out of range.
    pub fn parse(&self, text: &str) -> Result<usize, String> {
        let allowed = format!("allowed [{}, {}] {}", self.min, self.max, self.unit);
        let value: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("`{text}` is not a number; {allowed}"))?;
        if value.fract() != 0.0 || !(self.min as f64..=self.max as f64).contains(&value) {
            return Err(format!(
                "{value} is out of range; {allowed} (a whole number)"
            ));
        }
        Ok(value as usize)
    }
}

/// A value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {value} is out of range; allowed {allowed}{why}")]
pub struct OutOfRange {
    /// The quantity's one name (`aux_power_w`, `gamma`, `soc_terminal`, `fuel_norm_gps`).
    pub field: &'static str,
    pub value: f64,
    pub allowed: Range,
    /// Where the bounds come from, when they are not fixed (" (the battery's SoC window …)").
    pub why: &'static str,
}

/// A state of charge, as a fraction (0.35 for 35 %); the battery window or the SoC grid narrows
/// it further once the vehicle or grid is known.
pub const SOC: Range = Range::closed(0.0, 1.0, "(a fraction: 0.35 for 35 %)");
/// γ of Eq. (3.4): 0 weighs only travel time, 1 only energy.
pub const GAMMA: Range = Range::closed(0.0, 1.0, "");
/// ṁ_norm of Eq. (3.4), g/s.
pub const FUEL_NORM_GPS: Range = Range::open_below(0.0, 100.0, "g/s");
/// The vehicle's test mass M of Eq. (2.20), kg (the vehicle file's `body.mass` and `--mass-kg`).
pub const BODY_MASS_KG: Range = Range::closed(300.0, 20_000.0, "kg");
/// SoC-grid refinement factor of `solve --check-gap` (0 = off) and `solve --refine` (1 = off).
pub const REFINEMENT: Count = Count {
    min: 0,
    max: 100,
    unit: "(times finer)",
};
/// Memory for stored cost-to-go tables, MiB (1 TiB at most).
pub const MEMORY_MIB: Count = Count {
    min: 1,
    max: 1 << 20,
    unit: "MiB",
};
/// Jobs of a campaign run at once in one process, or its local workers.
pub const WORKERS: Count = Count {
    min: 1,
    max: 1024,
    unit: "workers",
};
/// The largest job's share of a campaign's work that its plan aims for (`max_job_percent`), %.
pub const JOB_SHARE_PERCENT: Range = Range::open_below(0.0, 100.0, "%");
/// Auxiliary electrical load P_aux of Eq. (2.5), W (simulator and optimiser alike).
pub const AUX_POWER_W: Range = Range::closed(0.0, 20_000.0, "W");
/// The simulator's time step Δt a user may ask for, s: beyond 2 s the driver and the explicit
/// Euler steps of Eqs. 2.3 and 2.19 stop tracking the trace (`sim::run` itself accepts up to
/// 10 s, for recordings replayed at their own step).
pub const SIM_TIME_STEP_S: Range = Range::open_below(0.0, 2.0, "s");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_outside_names_its_field_and_the_interval_in_its_unit() {
        let err = AUX_POWER_W.check("aux_power_w", -6.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "aux_power_w: -6 is out of range; allowed [0, 20000] W"
        );
        let err = FUEL_NORM_GPS.check("fuel_norm_gps", 0.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "fuel_norm_gps: 0 is out of range; allowed (0, 100] g/s"
        );
        assert!(GAMMA.check("gamma", f64::NAN).is_err());
        assert_eq!(GAMMA.check("gamma", 1.0), Ok(1.0));
    }
}
