//! A vehicle recording: one CSV row per sample with the columns of the diagnosis format, parsed
//! strictly (a missing column, a value that is not a finite number, a gap or a time that does not
//! increase is an error naming the line), and resampled onto a uniform grid only when asked.
//!
//! Guarantee: a [`Recording`] has at least [`MIN_SAMPLES`] rows, strictly increasing time at one
//! step Δt (within [`STEP_TOLERANCE`]), every value finite, and every optional column either
//! complete or absent.

use std::fmt::Write as _;
use std::path::Path;

/// Columns every recording must have, in the order [`Recording::to_csv`] writes them.
pub const REQUIRED_COLUMNS: [&str; 11] = [
    "t_s",
    "v_mps",
    "w_ice_radps",
    "t_mga_nm",
    "t_mgb_nm",
    "f_brake_n",
    "p_aux_w",
    "soc_pct",
    "i_batt_a",
    "v_batt_v",
    "fuel_gps",
];

/// Columns a recording may have.
pub const OPTIONAL_COLUMNS: [&str; 8] = [
    "grade_rad",
    "p_mga_w",
    "p_mgb_w",
    "w_mga_radps",
    "w_mgb_radps",
    "t_ice_nm",
    "t_out_nm",
    "temp_c",
];

/// Fewest samples a recording may have.
pub const MIN_SAMPLES: usize = 30;
/// A step may differ from the recording's step by this fraction before it counts as a gap.
pub const STEP_TOLERANCE: f64 = 0.05;

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error(
        "{file}: line 1: required column `{column}` is missing (required: {required}){unknown}"
    )]
    MissingColumn {
        file: String,
        column: String,
        required: String,
        /// "; columns not recognised: …" when the header has any (a misspelling, usually).
        unknown: String,
    },
    #[error("{file}: line 1: column `{column}` appears twice")]
    DuplicateColumn { file: String, column: String },
    #[error("{file}: line {line}: {found} fields, the header has {expected}")]
    FieldCount {
        file: String,
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("{file}: line {line}: column `{column}`: `{text}` is not a finite number")]
    NotANumber {
        file: String,
        line: usize,
        column: String,
        text: String,
    },
    #[error("{file}: line {line}: time {t_s} s does not increase (previous line: {prev_s} s)")]
    TimeNotIncreasing {
        file: String,
        line: usize,
        t_s: f64,
        prev_s: f64,
    },
    #[error("{file}: line {line}: gap: time jumps from {prev_s} s to {t_s} s, the recording's step is {dt_s} s (allowed ±{tol} %; pass --resample to interpolate onto a uniform grid)")]
    Gap {
        file: String,
        line: usize,
        prev_s: f64,
        t_s: f64,
        dt_s: f64,
        tol: f64,
    },
    #[error("{file}: line {line}: column `{column}`: {value} is out of range; allowed {range}")]
    OutOfRange {
        file: String,
        line: usize,
        column: String,
        value: f64,
        range: &'static str,
    },
    #[error("{file}: the file is empty")]
    Empty { file: String },
    #[error("{file}: column `soc_pct` never exceeds {max_pct} — it looks like a fraction, but the column is in percent (multiply by 100)")]
    SocLooksLikeFraction { file: String, max_pct: f64 },
    #[error("{file}: {found} samples; at least {min} are needed")]
    TooShort {
        file: String,
        found: usize,
        min: usize,
    },
    #[error("{file}: line {line}: {message}")]
    Csv {
        file: String,
        line: usize,
        message: String,
    },
}

/// One recording in SI units (SoC as a fraction).
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Where it came from (file name), for reports.
    pub name: String,
    /// Δt, s.
    pub dt_s: f64,
    pub time_s: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub engine_radps: Vec<f64>,
    pub mga_torque_nm: Vec<f64>,
    pub mgb_torque_nm: Vec<f64>,
    pub brake_n: Vec<f64>,
    pub aux_w: Vec<f64>,
    /// SoC, fraction (the file holds percent).
    pub soc: Vec<f64>,
    pub current_a: Vec<f64>,
    pub voltage_v: Vec<f64>,
    pub fuel_gps: Vec<f64>,
    pub grade_rad: Option<Vec<f64>>,
    pub mga_power_w: Option<Vec<f64>>,
    pub mgb_power_w: Option<Vec<f64>>,
    pub mga_radps: Option<Vec<f64>>,
    pub mgb_radps: Option<Vec<f64>>,
    pub engine_torque_nm: Option<Vec<f64>>,
    pub output_torque_nm: Option<Vec<f64>>,
    pub temp_c: Option<Vec<f64>>,
    /// Header columns that are neither required nor optional, ignored (the command line warns).
    pub ignored_columns: Vec<String>,
}

impl Recording {
    pub fn len(&self) -> usize {
        self.time_s.len()
    }
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Reads a recording file (see [`Recording::from_csv_str`]).
    pub fn from_file(path: &Path, resample: bool) -> Result<Recording, RecordingError> {
        let file = path.display().to_string();
        let text = crate::files::read_regular_file_max(path, crate::files::MAX_RECORDING_BYTES)
            .map_err(|source| RecordingError::Io {
                file: file.clone(),
                source,
            })?;
        let name = path
            .file_name()
            .map_or_else(|| file.clone(), |n| n.to_string_lossy().into_owned());
        let mut r = Recording::from_csv_str(&text, &file, resample)?;
        r.name = name;
        Ok(r)
    }

    /// Parses the CSV text of `file`. With `resample`, unequal steps (not a decreasing time) are
    /// interpolated linearly onto a uniform grid at the median step; otherwise they are errors.
    pub fn from_csv_str(
        text: &str,
        file: &str,
        resample: bool,
    ) -> Result<Recording, RecordingError> {
        if text.trim().is_empty() {
            return Err(RecordingError::Empty {
                file: file.to_owned(),
            });
        }
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .flexible(true)
            .from_reader(text.as_bytes());
        let headers = reader
            .headers()
            .map_err(|e| RecordingError::Csv {
                file: file.to_owned(),
                line: 1,
                message: e.to_string(),
            })?
            .clone();
        let names: Vec<String> = headers.iter().map(str::to_owned).collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(RecordingError::DuplicateColumn {
                    file: file.to_owned(),
                    column: n.clone(),
                });
            }
        }
        let unknown: Vec<String> = names
            .iter()
            .filter(|n| {
                !REQUIRED_COLUMNS.contains(&n.as_str()) && !OPTIONAL_COLUMNS.contains(&n.as_str())
            })
            .cloned()
            .collect();
        for req in REQUIRED_COLUMNS {
            if !names.iter().any(|n| n == req) {
                return Err(RecordingError::MissingColumn {
                    file: file.to_owned(),
                    column: req.to_owned(),
                    required: REQUIRED_COLUMNS.join(", "),
                    unknown: if unknown.is_empty() {
                        String::new()
                    } else {
                        format!("; columns not recognised: {}", unknown.join(", "))
                    },
                });
            }
        }
        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for (row, rec) in reader.records().enumerate() {
            let line = row + 2;
            let rec = rec.map_err(|e| RecordingError::Csv {
                file: file.to_owned(),
                line,
                message: e.to_string(),
            })?;
            if rec.len() != names.len() {
                return Err(RecordingError::FieldCount {
                    file: file.to_owned(),
                    line,
                    found: rec.len(),
                    expected: names.len(),
                });
            }
            for (j, field) in rec.iter().enumerate() {
                let value = field.parse::<f64>().ok().filter(|x| x.is_finite());
                let Some(value) = value else {
                    return Err(RecordingError::NotANumber {
                        file: file.to_owned(),
                        line,
                        column: names[j].clone(),
                        text: field.to_owned(),
                    });
                };
                cols[j].push(value);
            }
        }
        let col = |name: &str| {
            names
                .iter()
                .position(|n| n == name)
                .map(|j| cols[j].clone())
        };
        let req = |name: &str| col(name).unwrap_or_default();
        let n = cols[0].len();
        if n < MIN_SAMPLES {
            return Err(RecordingError::TooShort {
                file: file.to_owned(),
                found: n,
                min: MIN_SAMPLES,
            });
        }
        let time_s = req("t_s");
        // Time strictly increasing, then one step (the median) within the tolerance.
        for k in 1..n {
            if time_s[k] <= time_s[k - 1] {
                return Err(RecordingError::TimeNotIncreasing {
                    file: file.to_owned(),
                    line: k + 2,
                    t_s: time_s[k],
                    prev_s: time_s[k - 1],
                });
            }
        }
        let mut steps: Vec<f64> = time_s.windows(2).map(|w| w[1] - w[0]).collect();
        steps.sort_by(f64::total_cmp);
        let dt_s = steps[steps.len() / 2];
        let uneven =
            (1..n).find(|&k| ((time_s[k] - time_s[k - 1]) - dt_s).abs() > STEP_TOLERANCE * dt_s);
        let soc_pct = req("soc_pct");
        let max_pct = soc_pct.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !soc_pct.is_empty() && max_pct <= 1.0 {
            // No pack is driven below 1 % SoC throughout: this is a fraction in a percent column.
            return Err(RecordingError::SocLooksLikeFraction {
                file: file.to_owned(),
                max_pct,
            });
        }
        for (k, &s) in soc_pct.iter().enumerate() {
            if !(-5.0..=105.0).contains(&s) {
                return Err(RecordingError::OutOfRange {
                    file: file.to_owned(),
                    line: k + 2,
                    column: "soc_pct".into(),
                    value: s,
                    range: "[-5, 105] %",
                });
            }
        }
        let mut r = Recording {
            name: file.to_owned(),
            dt_s,
            speed_mps: req("v_mps"),
            engine_radps: req("w_ice_radps"),
            mga_torque_nm: req("t_mga_nm"),
            mgb_torque_nm: req("t_mgb_nm"),
            brake_n: req("f_brake_n"),
            aux_w: req("p_aux_w"),
            soc: soc_pct.iter().map(|s| s / 100.0).collect(),
            current_a: req("i_batt_a"),
            voltage_v: req("v_batt_v"),
            fuel_gps: req("fuel_gps"),
            grade_rad: col("grade_rad"),
            mga_power_w: col("p_mga_w"),
            mgb_power_w: col("p_mgb_w"),
            mga_radps: col("w_mga_radps"),
            mgb_radps: col("w_mgb_radps"),
            engine_torque_nm: col("t_ice_nm"),
            output_torque_nm: col("t_out_nm"),
            temp_c: col("temp_c"),
            ignored_columns: unknown,
            time_s,
        };
        if let Some(k) = uneven {
            if !resample {
                return Err(RecordingError::Gap {
                    file: file.to_owned(),
                    line: k + 2,
                    prev_s: r.time_s[k - 1],
                    t_s: r.time_s[k],
                    dt_s,
                    tol: STEP_TOLERANCE * 100.0,
                });
            }
            r = r.resampled(dt_s);
        }
        Ok(r)
    }

    /// Every column linearly interpolated onto t₀ + k·Δt.
    pub fn resampled(&self, dt_s: f64) -> Recording {
        let t = &self.time_s;
        let t0 = t[0];
        let t1 = t[t.len() - 1];
        let m = ((t1 - t0) / dt_s + 1e-9).floor() as usize + 1;
        let grid: Vec<f64> = (0..m).map(|k| t0 + k as f64 * dt_s).collect();
        let interp = |y: &[f64]| -> Vec<f64> {
            let mut j = 0;
            grid.iter()
                .map(|&x| {
                    while j + 2 < t.len() && t[j + 1] < x {
                        j += 1;
                    }
                    let w = ((x - t[j]) / (t[j + 1] - t[j])).clamp(0.0, 1.0);
                    y[j] + w * (y[j + 1] - y[j])
                })
                .collect()
        };
        let opt = |y: &Option<Vec<f64>>| y.as_ref().map(|y| interp(y));
        Recording {
            name: self.name.clone(),
            dt_s,
            speed_mps: interp(&self.speed_mps),
            engine_radps: interp(&self.engine_radps),
            mga_torque_nm: interp(&self.mga_torque_nm),
            mgb_torque_nm: interp(&self.mgb_torque_nm),
            brake_n: interp(&self.brake_n),
            aux_w: interp(&self.aux_w),
            soc: interp(&self.soc),
            current_a: interp(&self.current_a),
            voltage_v: interp(&self.voltage_v),
            fuel_gps: interp(&self.fuel_gps),
            grade_rad: opt(&self.grade_rad),
            mga_power_w: opt(&self.mga_power_w),
            mgb_power_w: opt(&self.mgb_power_w),
            mga_radps: opt(&self.mga_radps),
            mgb_radps: opt(&self.mgb_radps),
            engine_torque_nm: opt(&self.engine_torque_nm),
            output_torque_nm: opt(&self.output_torque_nm),
            temp_c: opt(&self.temp_c),
            ignored_columns: self.ignored_columns.clone(),
            time_s: grid,
        }
    }

    /// The recording as CSV text: the required columns, then the optional ones present.
    pub fn to_csv(&self) -> String {
        let mut cols: Vec<(&str, Vec<f64>)> = vec![
            ("t_s", self.time_s.clone()),
            ("v_mps", self.speed_mps.clone()),
            ("w_ice_radps", self.engine_radps.clone()),
            ("t_mga_nm", self.mga_torque_nm.clone()),
            ("t_mgb_nm", self.mgb_torque_nm.clone()),
            ("f_brake_n", self.brake_n.clone()),
            ("p_aux_w", self.aux_w.clone()),
            ("soc_pct", self.soc.iter().map(|s| s * 100.0).collect()),
            ("i_batt_a", self.current_a.clone()),
            ("v_batt_v", self.voltage_v.clone()),
            ("fuel_gps", self.fuel_gps.clone()),
        ];
        let optional = [
            ("grade_rad", &self.grade_rad),
            ("p_mga_w", &self.mga_power_w),
            ("p_mgb_w", &self.mgb_power_w),
            ("w_mga_radps", &self.mga_radps),
            ("w_mgb_radps", &self.mgb_radps),
            ("t_ice_nm", &self.engine_torque_nm),
            ("t_out_nm", &self.output_torque_nm),
            ("temp_c", &self.temp_c),
        ];
        for (name, c) in optional {
            if let Some(c) = c {
                cols.push((name, c.clone()));
            }
        }
        let mut out = String::with_capacity(self.len() * cols.len() * 10);
        let header: Vec<&str> = cols.iter().map(|c| c.0).collect();
        out.push_str(&header.join(","));
        out.push('\n');
        for k in 0..self.len() {
            for (j, (_, c)) in cols.iter().enumerate() {
                if j > 0 {
                    out.push(',');
                }
                let _ = write!(out, "{}", c[k]);
            }
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(rows: usize, f: impl Fn(usize) -> String) -> String {
        let mut s = REQUIRED_COLUMNS.join(",");
        s.push('\n');
        for k in 0..rows {
            s.push_str(&f(k));
            s.push('\n');
        }
        s
    }
    fn row(t: f64) -> String {
        format!("{t},1,0,0,0,0,600,50,1,350,0")
    }

    #[test]
    fn parses_and_names_errors_by_line() {
        let ok = text(40, |k| row(k as f64));
        let r = Recording::from_csv_str(&ok, "a.csv", false).unwrap();
        assert_eq!(r.len(), 40);
        assert!((r.soc[0] - 0.5).abs() < 1e-12);
        assert_eq!(r.dt_s, 1.0);

        let missing = ok.replacen("fuel_gps", "fuel", 1);
        let e = Recording::from_csv_str(&missing, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 1")
                && e.contains("`fuel_gps` is missing")
                && e.contains("columns not recognised: fuel"),
            "{e}"
        );
        let e = Recording::from_csv_str("", "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("empty"), "{e}");
        let fraction = text(40, |k| format!("{k},1,0,0,0,0,600,0.5,1,350,0"));
        let e = Recording::from_csv_str(&fraction, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("looks like a fraction"), "{e}");
        // A column the format does not know is ignored, and said so.
        let extra = text(40, |k| format!("{},7", row(k as f64))).replacen(
            "fuel_gps",
            "fuel_gps,hvac_truth_w",
            1,
        );
        let r = Recording::from_csv_str(&extra, "a.csv", false).unwrap();
        assert_eq!(r.ignored_columns, ["hvac_truth_w"]);
        let missing = ok.replacen(",fuel_gps", "", 1);
        let e = Recording::from_csv_str(&missing, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`fuel_gps` is missing"), "{e}");

        let nan = text(40, |k| {
            if k == 7 {
                "7,NaN,0,0,0,0,600,50,1,350,0".into()
            } else {
                row(k as f64)
            }
        });
        let e = Recording::from_csv_str(&nan, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 9") && e.contains("`v_mps`"), "{e}");

        let back = text(40, |k| row(if k == 10 { 8.5 } else { k as f64 }));
        let e = Recording::from_csv_str(&back, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 12") && e.contains("does not increase"),
            "{e}"
        );

        let gap = text(40, |k| row(if k >= 20 { k as f64 + 5.0 } else { k as f64 }));
        let e = Recording::from_csv_str(&gap, "a.csv", false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 22") && e.contains("gap"), "{e}");
        let r = Recording::from_csv_str(&gap, "a.csv", true).unwrap();
        assert_eq!(r.len(), 45);
        assert!(r
            .time_s
            .windows(2)
            .all(|w| (w[1] - w[0] - 1.0).abs() < 1e-9));
    }

    #[test]
    fn csv_round_trips() {
        let ok = text(40, |k| row(k as f64));
        let r = Recording::from_csv_str(&ok, "a.csv", false).unwrap();
        let again = Recording::from_csv_str(&r.to_csv(), "a.csv", false).unwrap();
        assert_eq!(r, again);
    }
}
