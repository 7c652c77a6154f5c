//! Reading a vehicle file's fields: unit conversion, range checks and curve loading, each error
//! naming the file, the field path and the allowed range.

use crate::files::FileSource;
use crate::grid::{GridError, Table2};

use crate::grid::{Axis, Table1};
use crate::protocol::vehicle_file::{CurveFile, Quantity};
use crate::units::Dimension;

/// Everything that can be wrong with a vehicle file.
#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Field {
        file: String,
        field: String,
        message: String,
    },
}

/// Allowed range of a scalar, in SI.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Range {
    pub min: f64,
    pub max: f64,
    pub min_exclusive: bool,
}

/// A range of `crate::limits` (one definition for a quantity a vehicle file and a flag both set).
impl From<crate::limits::Range> for Range {
    fn from(r: crate::limits::Range) -> Range {
        Range {
            min: r.min,
            max: r.max,
            min_exclusive: r.min_open,
        }
    }
}

impl Range {
    /// (0, max]
    pub fn positive(max: f64) -> Range {
        Range {
            min: 0.0,
            max,
            min_exclusive: true,
        }
    }
    /// [0, max]
    pub fn non_negative(max: f64) -> Range {
        Range {
            min: 0.0,
            max,
            min_exclusive: false,
        }
    }
    /// [min, max]
    pub fn closed(min: f64, max: f64) -> Range {
        Range {
            min,
            max,
            min_exclusive: false,
        }
    }
    fn contains(self, v: f64) -> bool {
        let above = if self.min_exclusive {
            v > self.min
        } else {
            v >= self.min
        };
        above && v <= self.max
    }
    fn describe(self, unit: &str) -> String {
        let open = if self.min_exclusive { "(" } else { "[" };
        // A dimensionless range reads "[0.5, 2]", not "[0.5, 2] 1".
        let unit = if unit == "1" {
            String::new()
        } else {
            format!(" {unit}")
        };
        format!("{open}{}, {}]{unit}", self.min, self.max)
    }
}

/// Reads the fields of one section of a vehicle file (`body`, `engine.fuel_map.willans`, …).
///
/// Each component reads its own section (`Body::read`, `Engine::read`, …); field names are
/// relative to the section, and errors carry the full path (`engine.fuel_map.willans.fmep_0`).
pub(crate) struct FieldReader<'a> {
    file: &'a str,
    /// Where the CSV maps it names are read from, and the logical folder they are relative to.
    files: &'a dyn FileSource,
    base: &'a str,
    /// The section's path, empty at the top level.
    prefix: String,
}

impl<'a> FieldReader<'a> {
    pub fn new(file: &'a str, files: &'a dyn FileSource, base: &'a str) -> FieldReader<'a> {
        FieldReader {
            file,
            files,
            base,
            prefix: String::new(),
        }
    }

    /// The reader of sub-section `name`.
    pub fn section(&self, name: &str) -> FieldReader<'a> {
        FieldReader {
            file: self.file,
            files: self.files,
            base: self.base,
            prefix: self.field(name),
        }
    }

    /// The full path of field `name` of this section (`name` may be empty: the section itself).
    pub fn field(&self, name: &str) -> String {
        match (self.prefix.is_empty(), name.is_empty()) {
            (true, _) => name.to_owned(),
            (false, true) => self.prefix.clone(),
            (false, false) => format!("{}.{name}", self.prefix),
        }
    }

    /// An error at field `name` of this section.
    pub fn error(&self, name: &str, message: impl Into<String>) -> VehicleError {
        VehicleError::Field {
            file: self.file.to_owned(),
            field: self.field(name),
            message: message.into(),
        }
    }

    /// A whole number in `range` (grid sizes such as `speed_points`).
    pub fn points(
        &self,
        name: &str,
        n: usize,
        range: std::ops::RangeInclusive<usize>,
    ) -> Result<usize, VehicleError> {
        if !range.contains(&n) {
            return Err(self.error(
                name,
                format!("must be in [{}, {}], got {n}", range.start(), range.end()),
            ));
        }
        Ok(n)
    }

    /// The 2-D map of field `name` when the file gives it as `csv: <path>`: the CSV's corner must
    /// be `corner`, and every value at least 0 (a loss or a fuel rate).
    pub fn csv_map(
        &self,
        name: &str,
        relative: &str,
        corner: &str,
    ) -> Result<Table2, VehicleError> {
        let field = if name.is_empty() {
            "csv".to_owned()
        } else {
            format!("{name}.csv")
        };
        self.table2(relative, corner)
            .map_err(|e| self.error(&field, e.to_string()))
    }

    /// Refuses a loss map with a negative entry.
    pub fn non_negative_losses(&self, name: &str, map: &Table2) -> Result<(), VehicleError> {
        match map.values().iter().find(|v| **v < 0.0) {
            Some(v) => Err(self.error(name, format!("losses must be ≥ 0 W, found {v} W"))),
            None => Ok(()),
        }
    }

    /// The value of field `name` (`q`) in SI, checked finite and within `range`.
    pub fn scalar(
        &self,
        field: &str,
        q: &Quantity,
        dim: Dimension,
        range: Range,
    ) -> Result<f64, VehicleError> {
        if !q.value.is_finite() {
            return Err(self.error(
                field,
                format!(
                    "value {} is not finite; allowed range {}",
                    q.value,
                    range.describe(dim.si_unit())
                ),
            ));
        }
        let si = dim
            .to_si(q.value, &q.unit)
            .map_err(|m| self.error(field, m))?;
        if !range.contains(si) {
            // The range in the file's own unit (units are linear: SI = value × factor), and in SI
            // beside it only when the file used another unit.
            let unit = q.unit.trim();
            let allowed = match dim.to_si(1.0, unit) {
                Ok(factor) if unit != dim.si_unit() && factor > 0.0 => {
                    let in_file_unit = Range {
                        min: round_sig(range.min / factor),
                        max: round_sig(range.max / factor),
                        ..range
                    };
                    format!(
                        "{} (= {})",
                        in_file_unit.describe(unit),
                        range.describe(dim.si_unit())
                    )
                }
                _ => range.describe(dim.si_unit()),
            };
            return Err(self.error(
                field,
                format!(
                    "value {} {} is out of range; allowed {allowed}",
                    q.value, q.unit
                ),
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

    /// The logical path of a file the vehicle file names.
    pub fn path(&self, relative: &str) -> String {
        crate::files::join(self.base, relative)
    }

    fn csv_text(&self, relative: &str) -> Result<(String, String), GridError> {
        let path = self.path(relative);
        let text = self.files.read(&path).map_err(|e| GridError::Csv {
            path: path.clone(),
            message: format!("cannot read: {e}"),
        })?;
        Ok((text, path))
    }

    /// A 2-D map from the CSV file `relative` names.
    pub fn table2(&self, relative: &str, corner: &str) -> Result<Table2, GridError> {
        let (text, path) = self.csv_text(relative)?;
        Table2::from_csv_str(&text, &path, corner)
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
                let convert = |name: &str,
                               dim: Dimension,
                               s: &crate::protocol::vehicle_file::Series|
                 -> Result<Vec<f64>, VehicleError> {
                    s.values
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| {
                            if !v.is_finite() {
                                return Err(self.error(
                                    &format!("{field}.{name}.values[{i}]"),
                                    format!("value {v} is not finite"),
                                ));
                            }
                            dim.to_si(v, &s.unit)
                                .map_err(|m| self.error(&format!("{field}.{name}.unit"), m))
                        })
                        .collect()
                };
                let xv = convert("x", x.0, xs)?;
                let yv = convert("y", y.0, ys)?;
                let axis = Axis::new(&format!("{}.x", self.field(field)), xv)
                    .map_err(|e| self.error(field, e.to_string()))?;
                Table1::new(&format!("{}.y", self.field(field)), axis, yv)
                    .map_err(|e| self.error(field, e.to_string()))?
            }
            CurveFile::Csv(rel) => self
                .csv_text(rel)
                .and_then(|(text, path)| Table1::from_csv_str(&text, &path, x.1, y.1))
                .map_err(|e| self.error(field, e.to_string()))?,
        };
        let (y_dim, _, y_range) = y;
        for (i, &v) in table.values().iter().enumerate() {
            if !y_range.contains(v) {
                return Err(self.error(
                    field,
                    format!(
                        "point {i} (x = {}) has y = {v} {}, out of the allowed range {}",
                        table.axis().values()[i],
                        y_dim.si_unit(),
                        y_range.describe(y_dim.si_unit())
                    ),
                ));
            }
        }
        Ok(table)
    }
}

/// Adds the enclosing field path to a YAML parse error that gives `line L column C`, e.g.
/// "line 10 column 3: missing field `mass`" becomes "line 10 column 3 (in `body`): missing field
/// `mass`", so a user knows which section lacks the field. Messages without a position are
/// returned unchanged.
pub(crate) fn with_yaml_path(text: &str, message: String) -> String {
    let Some((line, column, end)) = yaml_position(&message) else {
        return message;
    };
    let path = yaml_path_at(text, line, column);
    if path.is_empty() {
        message
    } else {
        format!("{} (in `{path}`){}", &message[..end], &message[end..])
    }
}

/// (line, column, byte offset just after the column number) of the first `line L column C`.
fn yaml_position(message: &str) -> Option<(usize, usize, usize)> {
    let start = message.find("line ")? + 5;
    let rest = &message[start..];
    let line_len = rest.chars().take_while(char::is_ascii_digit).count();
    let after_line = rest[line_len..].strip_prefix(" column ")?;
    let column_len = after_line.chars().take_while(char::is_ascii_digit).count();
    let end = start + line_len + " column ".len() + column_len;
    Some((
        rest[..line_len].parse().ok()?,
        after_line[..column_len].parse().ok()?,
        end,
    ))
}

/// The block-mapping keys enclosing 1-based (line, column), found by indentation: walking up from
/// the line, each key less indented than the last one kept is a parent.
fn yaml_path_at(text: &str, line: usize, column: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut limit = column.saturating_sub(1);
    let mut keys = Vec::new();
    for l in lines[..line.min(lines.len())].iter().rev() {
        let trimmed = l.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let indent = l.len() - trimmed.len();
        if indent < limit {
            match trimmed.split_once(':') {
                Some((key, _)) if !key.contains(['{', '[', '-', ' ']) => keys.push(key),
                _ => break,
            }
            limit = indent;
            if indent == 0 {
                break;
            }
        }
    }
    keys.reverse();
    keys.join(".")
}

/// `x` to 6 significant digits, so a converted bound prints as 2777.78, not 2777.7777777777778.
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let digits = 6 - 1 - x.abs().log10().floor() as i32;
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}
