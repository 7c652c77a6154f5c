//! Reading a vehicle file's fields: unit conversion, range checks and curve loading, each error
//! naming the file, the field path and the allowed range.

use std::path::{Path, PathBuf};

use crate::grid::{Axis, Table1};
use crate::protocol::vehicle_file::{CurveFile, Quantity};
use crate::units::Dimension;

/// Everything that can be wrong with a vehicle file.
#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("{file}: cannot read: {source}")]
    Io { file: String, source: std::io::Error },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Field { file: String, field: String, message: String },
}

/// Allowed range of a scalar, in SI.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Range {
    pub min: f64,
    pub max: f64,
    pub min_exclusive: bool,
}

impl Range {
    /// (0, max]
    pub fn positive(max: f64) -> Range {
        Range { min: 0.0, max, min_exclusive: true }
    }
    /// [0, max]
    pub fn non_negative(max: f64) -> Range {
        Range { min: 0.0, max, min_exclusive: false }
    }
    /// [min, max]
    pub fn closed(min: f64, max: f64) -> Range {
        Range { min, max, min_exclusive: false }
    }
    fn contains(self, v: f64) -> bool {
        let above = if self.min_exclusive { v > self.min } else { v >= self.min };
        above && v <= self.max
    }
    fn describe(self, unit: &str) -> String {
        let open = if self.min_exclusive { "(" } else { "[" };
        format!("{open}{}, {}] {unit}", self.min, self.max)
    }
}

/// Reads the fields of one vehicle file.
pub(crate) struct FieldReader<'a> {
    pub file: &'a str,
    pub base_dir: &'a Path,
}

impl FieldReader<'_> {
    pub fn error(&self, field: &str, message: impl Into<String>) -> VehicleError {
        VehicleError::Field { file: self.file.to_owned(), field: field.to_owned(), message: message.into() }
    }

    /// The value of `q` in SI, checked finite and within `range`.
    pub fn scalar(&self, field: &str, q: &Quantity, dim: Dimension, range: Range) -> Result<f64, VehicleError> {
        if !q.value.is_finite() {
            return Err(self.error(field, format!("value {} is not finite; allowed range {}", q.value, range.describe(dim.si_unit()))));
        }
        let si = dim.to_si(q.value, &q.unit).map_err(|m| self.error(field, m))?;
        if !range.contains(si) {
            return Err(self.error(
                field,
                format!("value {} {} (= {si} {}) is out of range; allowed {}", q.value, q.unit, dim.si_unit(), range.describe(dim.si_unit())),
            ));
        }
        Ok(si)
    }

    /// A count such as a number of teeth: a positive whole number.
    pub fn count(&self, field: &str, q: &Quantity, max: f64) -> Result<f64, VehicleError> {
        let v = self.scalar(field, q, Dimension::Dimensionless, Range::positive(max))?;
        if v.fract() != 0.0 {
            return Err(self.error(field, format!("value {v} must be a whole number")));
        }
        Ok(v)
    }

    pub fn path(&self, relative: &str) -> PathBuf {
        self.base_dir.join(relative)
    }

    /// A curve from points or CSV, converted to SI; y values checked against `y_range`.
    pub fn curve(
        &self,
        field: &str,
        curve: &CurveFile,
        x: (Dimension, &str),
        y: (Dimension, &str, Range),
    ) -> Result<Table1, VehicleError> {
        let table = match curve {
            CurveFile::Points { x: xs, y: ys, .. } => {
                let convert = |name: &str, dim: Dimension, s: &crate::protocol::vehicle_file::Series| -> Result<Vec<f64>, VehicleError> {
                    s.values
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| {
                            if !v.is_finite() {
                                return Err(self.error(&format!("{field}.{name}.values[{i}]"), format!("value {v} is not finite")));
                            }
                            dim.to_si(v, &s.unit).map_err(|m| self.error(&format!("{field}.{name}.unit"), m))
                        })
                        .collect()
                };
                let xv = convert("x", x.0, xs)?;
                let yv = convert("y", y.0, ys)?;
                let axis = Axis::new(&format!("{field}.x"), xv).map_err(|e| self.error(field, e.to_string()))?;
                Table1::new(&format!("{field}.y"), axis, yv).map_err(|e| self.error(field, e.to_string()))?
            }
            CurveFile::Csv(rel) => {
                Table1::read_csv(&self.path(rel), x.1, y.1).map_err(|e| self.error(field, e.to_string()))?
            }
        };
        let (y_dim, _, y_range) = y;
        for (i, &v) in table.values().iter().enumerate() {
            if !y_range.contains(v) {
                return Err(self.error(
                    field,
                    format!("point {i} (x = {}) has y = {v} {}, out of the allowed range {}", table.axis().values()[i], y_dim.si_unit(), y_range.describe(y_dim.si_unit())),
                ));
            }
        }
        Ok(table)
    }
}
