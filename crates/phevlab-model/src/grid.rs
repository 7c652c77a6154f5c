//! Gridded tables: strictly increasing axes, 1-D curves and 2-D maps with linear / bilinear
//! interpolation, and their CSV form.
//!
//! Guarantees: an [`Axis`] is finite, strictly increasing and has at least two points; a table is
//! exact at its grid points; queries outside an axis are clamped to its ends (the physical limits
//! of a map are enforced by the component models, never by extrapolation).
//!
//! CSV layout of a [`Table2`]: the first row holds the column-axis values, the first column the
//! row-axis values, and the corner cell names both axes and the value with SI units, e.g.
//! `speed_radps\torque_nm:fuel_gps`. A [`Table1`] is two columns under a header such as
//! `speed_radps,max_torque_nm`.

use std::fmt::Write as _;
use std::path::Path;

/// What can go wrong building or reading a table.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("{what}: needs at least 2 points, got {n}")]
    TooShort { what: String, n: usize },
    #[error("{what}: value {index} is {value}, which is not finite")]
    NotFinite {
        what: String,
        index: usize,
        value: f64,
    },
    #[error("{what}: axis must be strictly increasing, but point {index} ({value}) does not exceed the one before it ({previous})")]
    NotIncreasing {
        what: String,
        index: usize,
        value: f64,
        previous: f64,
    },
    #[error("{what}: expected {expected} values, got {got}")]
    Shape {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("{path}: {message}")]
    Csv { path: String, message: String },
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// A strictly increasing, finite axis of at least two points.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    values: Vec<f64>,
    /// 1/step when the points are evenly spaced (to 1e-12 of the span), else 0: lets
    /// [`Axis::locate`] find the cell in O(1) instead of by binary search.
    inv_step: f64,
}

impl Axis {
    /// Validates `values`; `what` names the axis in errors (e.g. `engine.fuel_map speed axis`).
    pub fn new(what: &str, values: Vec<f64>) -> Result<Self, GridError> {
        if values.len() < 2 {
            return Err(GridError::TooShort {
                what: what.to_owned(),
                n: values.len(),
            });
        }
        check_finite(what, &values)?;
        for index in 1..values.len() {
            if values[index] <= values[index - 1] {
                return Err(GridError::NotIncreasing {
                    what: what.to_owned(),
                    index,
                    value: values[index],
                    previous: values[index - 1],
                });
            }
        }
        let n = values.len();
        let span = values[n - 1] - values[0];
        let step = span / (n - 1) as f64;
        let uniform =
            (0..n).all(|i| (values[i] - (values[0] + step * i as f64)).abs() <= 1e-12 * span);
        Ok(Axis {
            inv_step: if uniform { 1.0 / step } else { 0.0 },
            values,
        })
    }

    /// `n` evenly spaced points from `first` to `last` inclusive.
    pub fn linspace(what: &str, first: f64, last: f64, n: usize) -> Result<Self, GridError> {
        if n < 2 {
            return Err(GridError::TooShort {
                what: what.to_owned(),
                n,
            });
        }
        let step = (last - first) / (n - 1) as f64;
        Axis::new(
            what,
            (0..n)
                .map(|i| {
                    if i == n - 1 {
                        last
                    } else {
                        first + step * i as f64
                    }
                })
                .collect(),
        )
    }

    pub fn values(&self) -> &[f64] {
        &self.values
    }
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn is_empty(&self) -> bool {
        false
    }
    pub fn first(&self) -> f64 {
        self.values[0]
    }
    pub fn last(&self) -> f64 {
        self.values[self.values.len() - 1]
    }

    /// The cell `i` with `values[i] <= x <= values[i + 1]` and the weight of `values[i + 1]`;
    /// `x` is clamped to the axis.
    #[inline]
    pub fn locate(&self, x: f64) -> (usize, f64) {
        let v = &self.values;
        let n = v.len();
        if !(x > v[0]) {
            return (0, 0.0);
        }
        if x >= v[n - 1] {
            return (n - 2, 1.0);
        }
        if self.inv_step > 0.0 {
            // Evenly spaced: the cell from the step, then nudged so that v[i] <= x < v[i + 1]
            // exactly as the binary search below would give (keeps the table exact at its points).
            let mut i = (((x - v[0]) * self.inv_step) as usize).min(n - 2);
            if x < v[i] {
                i -= 1;
            } else if i + 2 < n && x >= v[i + 1] {
                i += 1;
            }
            return (i, (x - v[i]) / (v[i + 1] - v[i]));
        }
        // partition_point: first index with v[idx] > x; x > v[0] so idx >= 1.
        let upper = v.partition_point(|&p| p <= x);
        let i = upper - 1;
        (i, (x - v[i]) / (v[i + 1] - v[i]))
    }
}

fn check_finite(what: &str, values: &[f64]) -> Result<(), GridError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(GridError::NotFinite {
            what: what.to_owned(),
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// y(x) by linear interpolation, clamped at the ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1 {
    x: Axis,
    y: Vec<f64>,
}

impl Table1 {
    pub fn new(what: &str, x: Axis, y: Vec<f64>) -> Result<Self, GridError> {
        if y.len() != x.len() {
            return Err(GridError::Shape {
                what: what.to_owned(),
                expected: x.len(),
                got: y.len(),
            });
        }
        check_finite(what, &y)?;
        Ok(Table1 { x, y })
    }

    /// Tabulates `f` on `x`.
    pub fn from_fn(what: &str, x: Axis, f: impl Fn(f64) -> f64) -> Result<Self, GridError> {
        let y = x.values().iter().map(|&xi| f(xi)).collect();
        Table1::new(what, x, y)
    }

    pub fn axis(&self) -> &Axis {
        &self.x
    }
    pub fn values(&self) -> &[f64] {
        &self.y
    }

    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let (i, w) = self.x.locate(x);
        self.y[i] + w * (self.y[i + 1] - self.y[i])
    }

    pub fn to_csv(&self, header_x: &str, header_y: &str) -> String {
        let mut out = format!("{header_x},{header_y}\n");
        for (x, y) in self.x.values().iter().zip(&self.y) {
            let _ = writeln!(out, "{x},{y}");
        }
        out
    }

    /// Reads the two-column form written by [`Table1::to_csv`]; the header must match exactly.
    pub fn read_csv(path: &Path, header_x: &str, header_y: &str) -> Result<Self, GridError> {
        let p = path.display().to_string();
        Self::from_csv_str(&read_text(path)?, &p, header_x, header_y)
    }

    /// [`Table1::read_csv`] on text already read; `p` names it in messages.
    pub fn from_csv_str(
        text: &str,
        p: &str,
        header_x: &str,
        header_y: &str,
    ) -> Result<Self, GridError> {
        let rows = read_rows(text, p)?;
        let p = p.to_owned();
        let expected = format!("{header_x},{header_y}");
        let header = rows.first().map(|r| r.join(",")).unwrap_or_default();
        if header.replace(' ', "") != expected {
            return Err(GridError::Csv {
                path: p,
                message: format!("header must be `{expected}`, found `{header}`"),
            });
        }
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for (line, row) in rows.iter().enumerate().skip(1) {
            if row.len() != 2 {
                return Err(GridError::Csv {
                    path: p,
                    message: format!("line {}: expected 2 fields, found {}", line + 1, row.len()),
                });
            }
            xs.push(parse_cell(&p, line, 0, &row[0])?);
            ys.push(parse_cell(&p, line, 1, &row[1])?);
        }
        let what = format!("{p} ({header_x})");
        let axis = Axis::new(&what, xs)?;
        Table1::new(&format!("{p} ({header_y})"), axis, ys)
    }
}

/// z(x, y) by bilinear interpolation on a rectangular grid, clamped at the edges.
/// Layout: `z[ix * ny + iy]` (row-major in x).
#[derive(Debug, Clone, PartialEq)]
pub struct Table2 {
    x: Axis,
    y: Axis,
    z: Vec<f64>,
}

impl Table2 {
    pub fn new(what: &str, x: Axis, y: Axis, z: Vec<f64>) -> Result<Self, GridError> {
        let expected = x.len() * y.len();
        if z.len() != expected {
            return Err(GridError::Shape {
                what: what.to_owned(),
                expected,
                got: z.len(),
            });
        }
        check_finite(what, &z)?;
        Ok(Table2 { x, y, z })
    }

    /// Tabulates `f(x, y)` on the grid.
    pub fn from_fn(
        what: &str,
        x: Axis,
        y: Axis,
        f: impl Fn(f64, f64) -> f64,
    ) -> Result<Self, GridError> {
        let mut z = Vec::with_capacity(x.len() * y.len());
        for &xi in x.values() {
            for &yi in y.values() {
                z.push(f(xi, yi));
            }
        }
        Table2::new(what, x, y, z)
    }

    pub fn x_axis(&self) -> &Axis {
        &self.x
    }
    pub fn y_axis(&self) -> &Axis {
        &self.y
    }
    pub fn values(&self) -> &[f64] {
        &self.z
    }
    /// The value stored at grid point (ix, iy).
    pub fn at(&self, ix: usize, iy: usize) -> f64 {
        self.z[ix * self.y.len() + iy]
    }

    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        let (i, wx) = self.x.locate(x);
        let (j, wy) = self.y.locate(y);
        let ny = self.y.len();
        let z00 = self.z[i * ny + j];
        let z01 = self.z[i * ny + j + 1];
        let z10 = self.z[(i + 1) * ny + j];
        let z11 = self.z[(i + 1) * ny + j + 1];
        let z0 = z00 + wy * (z01 - z00);
        let z1 = z10 + wy * (z11 - z10);
        z0 + wx * (z1 - z0)
    }

    /// The CSV form described in the module docs; `corner` is e.g. `speed_radps\torque_nm:fuel_gps`.
    pub fn to_csv(&self, corner: &str) -> String {
        let mut out = String::from(corner);
        for y in self.y.values() {
            let _ = write!(out, ",{y}");
        }
        out.push('\n');
        let ny = self.y.len();
        for (ix, x) in self.x.values().iter().enumerate() {
            let _ = write!(out, "{x}");
            for v in &self.z[ix * ny..(ix + 1) * ny] {
                let _ = write!(out, ",{v}");
            }
            out.push('\n');
        }
        out
    }

    /// Reads the form written by [`Table2::to_csv`]; the corner cell must equal `corner`, so a
    /// map in other units or with swapped axes is refused rather than misread.
    pub fn read_csv(path: &Path, corner: &str) -> Result<Self, GridError> {
        let p = path.display().to_string();
        Self::from_csv_str(&read_text(path)?, &p, corner)
    }

    /// [`Table2::read_csv`] on text already read; `p` names it in messages.
    pub fn from_csv_str(text: &str, p: &str, corner: &str) -> Result<Self, GridError> {
        let rows = read_rows(text, p)?;
        let p = p.to_owned();
        let Some(head) = rows.first() else {
            return Err(GridError::Csv {
                path: p,
                message: "file is empty".into(),
            });
        };
        if head[0].trim() != corner {
            return Err(GridError::Csv {
                path: p,
                message: format!(
                    "corner cell (row 1, column 1) must be `{corner}`, found `{}`",
                    head[0].trim()
                ),
            });
        }
        let ys: Vec<f64> = head[1..]
            .iter()
            .enumerate()
            .map(|(c, s)| parse_cell(&p, 0, c + 1, s))
            .collect::<Result<_, _>>()?;
        let mut xs = Vec::new();
        let mut z = Vec::new();
        for (line, row) in rows.iter().enumerate().skip(1) {
            if row.len() != ys.len() + 1 {
                return Err(GridError::Csv {
                    path: p,
                    message: format!(
                        "line {}: expected {} fields, found {}",
                        line + 1,
                        ys.len() + 1,
                        row.len()
                    ),
                });
            }
            xs.push(parse_cell(&p, line, 0, &row[0])?);
            for (c, s) in row[1..].iter().enumerate() {
                z.push(parse_cell(&p, line, c + 1, s)?);
            }
        }
        let x = Axis::new(&format!("{p} row axis"), xs)?;
        let y = Axis::new(&format!("{p} column axis"), ys)?;
        Table2::new(&p, x, y, z)
    }
}

fn read_text(path: &Path) -> Result<String, GridError> {
    crate::files::read_regular_file(path).map_err(|e| GridError::Csv {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

fn read_rows(text: &str, p: &str) -> Result<Vec<Vec<String>>, GridError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| GridError::Csv {
            path: p.to_owned(),
            message: e.to_string(),
        })?;
        rows.push(record.iter().map(str::to_owned).collect());
    }
    Ok(rows)
}

fn parse_cell(path: &str, line: usize, column: usize, s: &str) -> Result<f64, GridError> {
    let v: f64 = s.trim().parse().map_err(|_| GridError::Csv {
        path: path.to_owned(),
        message: format!(
            "line {}, column {}: `{s}` is not a number",
            line + 1,
            column + 1
        ),
    })?;
    if !v.is_finite() {
        return Err(GridError::Csv {
            path: path.to_owned(),
            message: format!(
                "line {}, column {}: `{s}` is not finite",
                line + 1,
                column + 1
            ),
        });
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(v: &[f64]) -> Axis {
        Axis::new("test", v.to_vec()).unwrap()
    }

    #[test]
    fn evenly_spaced_axes_locate_the_same_cell_as_a_binary_search() {
        let uniform = Axis::linspace("u", -3.0, 7.0, 41).unwrap();
        assert!(uniform.inv_step > 0.0);
        let values = uniform.values().to_vec();
        let n = values.len();
        for k in 0..=4000 {
            let x = -3.5 + 11.0 * k as f64 / 4000.0;
            let (i, w) = uniform.locate(x);
            if x > values[0] && x < values[n - 1] {
                let j = values.partition_point(|&p| p <= x) - 1;
                assert_eq!(i, j, "x = {x}");
                assert_eq!(w, (x - values[j]) / (values[j + 1] - values[j]));
            }
        }
        for (k, &x) in values.iter().enumerate().take(n - 1).skip(1) {
            assert_eq!(uniform.locate(x), (k, 0.0));
        }
        assert_eq!(axis(&[0.0, 1.0, 3.0]).inv_step, 0.0);
    }

    #[test]
    fn tables_are_exact_at_grid_points() {
        let t = Table2::from_fn(
            "t",
            axis(&[0.0, 1.0, 3.0]),
            axis(&[-2.0, 0.5, 4.0, 9.0]),
            |x, y| x * x + 3.0 * y - x * y,
        )
        .unwrap();
        for (ix, &x) in t.x_axis().values().iter().enumerate() {
            for (iy, &y) in t.y_axis().values().iter().enumerate() {
                assert_eq!(t.eval(x, y), t.at(ix, iy));
            }
        }
    }

    #[test]
    fn bilinear_interpolation_reproduces_bilinear_functions() {
        let t = Table2::from_fn("t", axis(&[0.0, 2.0, 5.0]), axis(&[0.0, 1.0]), |x, y| {
            1.0 + 2.0 * x - y + 0.5 * x * y
        })
        .unwrap();
        let (x, y) = (3.3, 0.7);
        assert!((t.eval(x, y) - (1.0 + 2.0 * x - y + 0.5 * x * y)).abs() < 1e-12);
    }

    #[test]
    fn queries_outside_the_axis_are_clamped() {
        let t = Table1::new("t", axis(&[0.0, 1.0]), vec![2.0, 4.0]).unwrap();
        assert_eq!(t.eval(-5.0), 2.0);
        assert_eq!(t.eval(7.0), 4.0);
        assert_eq!(t.eval(0.25), 2.5);
    }

    #[test]
    fn a_non_increasing_axis_is_refused_with_its_position() {
        let err = Axis::new("engine speed", vec![0.0, 2.0, 2.0])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("engine speed") && err.contains("point 2"),
            "{err}"
        );
        assert!(Axis::new("a", vec![0.0, f64::NAN]).is_err());
        assert!(Axis::new("a", vec![1.0]).is_err());
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let temp = tempfile::tempdir().unwrap();
        let dir = temp.path();
        let t = Table2::from_fn("t", axis(&[0.0, 1.5, 3.0]), axis(&[-1.0, 0.1]), |x, y| {
            x / 3.0 + y * 7.1
        })
        .unwrap();
        let path = dir.join("t.csv");
        std::fs::write(&path, t.to_csv("a_x\\b_y:c_z")).unwrap();
        assert_eq!(Table2::read_csv(&path, "a_x\\b_y:c_z").unwrap(), t);
        let err = Table2::read_csv(&path, "b_y\\a_x:c_z")
            .unwrap_err()
            .to_string();
        assert!(err.contains("corner cell"), "{err}");
        let c = Table1::new("c", axis(&[0.0, 2.0]), vec![1.0 / 3.0, 2.0]).unwrap();
        std::fs::write(dir.join("c.csv"), c.to_csv("x_m", "y_s")).unwrap();
        assert_eq!(
            Table1::read_csv(&dir.join("c.csv"), "x_m", "y_s").unwrap(),
            c
        );
    }
}
