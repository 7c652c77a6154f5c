//! Drive cycles: a speed trace over time read from CSV, validated once, and the composed
//! regulatory cycles (FTP-75, the thesis's modified MCT).
//!
//! Guarantees: a [`Cycle`] has at least two samples, strictly increasing finite times starting
//! at 0 s, finite speeds in [0, 100] m/s and finite grades in [−0.5, 0.5] rad. Every reading
//! error names the file, the line and the allowed range; nothing here panics on bad input.
//!
//! Formats accepted (header row required, extra columns ignored):
//! - the EPA/FASTSim form `cycSecs,cycMps,cycGrade,cycRoadType` (grade in rad);
//! - a plain `time_s,speed_mps[,grade_rad]`.
//!
//! The EPA schedules UDDS, HWFET and US06 are built in (`crates/phevlab-model/data/cycles/`, public US-government
//! data; its README names the origin), so the named cycles need no file at run time.
//!
//! Composition (see `ftp75` and `modified_mct`):
//! - FTP-75 = UDDS (0-1,369 s) + a 10-minute hot soak + the first 505 s of UDDS. The soak is a
//!   key-off pause (engine off, vehicle parked, no auxiliary load): nothing the energy model
//!   tracks changes during it (no thermal state, no self-discharge), so it is not simulated and
//!   not counted as travel time; it is recorded in [`Cycle::key_off_pauses`]. The trace is
//!   1,874 s long (1,875 samples: the soak joins UDDS's last stopped sample to bag 3's first).
//!   The thesis's FTP runs (Table 2.2) report 1,756-1,760 s, 114-118 s less than this; the
//!   thesis does not say how its FTP was cut (a human driver on a logged run; perhaps idle at the
//!   ends of the bags was not logged), so phevlab keeps the regulatory composition and reports the
//!   difference rather than guessing a trim.
//! - Modified MCT = UDDS (1,369 s) + 15 s stopped with the key on + HWFET (765 s) = 2,149 s,
//!   exactly the thesis's 2,149 s. The 15 s pause is part of the trace (travel time, aux load).

use std::path::{Path, PathBuf};

/// The cycle names `--cycle` resolves: built in, or inside a cycles folder when one is given.
pub const NAMED_CYCLES: [&str; 5] = ["ftp75", "mct", "udds", "hwfet", "us06"];

/// The built-in EPA schedules (`crates/phevlab-model/data/cycles/*.csv`, see its README): name and CSV text.
const BUILT_IN: [(&str, &str); 3] = [
    ("udds", include_str!("../data/cycles/udds.csv")),
    ("hwfet", include_str!("../data/cycles/hwfet.csv")),
    ("us06", include_str!("../data/cycles/us06.csv")),
];

/// Duration of the FTP-75 hot soak between bag 2 and bag 3, s.
pub const FTP_SOAK_S: f64 = 600.0;
/// Length of the FTP-75 bag 3 (the first 505 s of UDDS), s.
pub const FTP_BAG3_S: f64 = 505.0;
/// Stopped, key-on pause between UDDS and HWFET in the thesis's modified MCT, s.
pub const MCT_PAUSE_S: f64 = 15.0;

/// Allowed speed range of a cycle, m/s.
pub const MAX_SPEED_MPS: f64 = 100.0;
/// Allowed grade magnitude, rad (about 55 %).
pub const MAX_GRADE_RAD: f64 = 0.5;

/// Everything that can be wrong with a cycle file or a cycle name.
#[derive(Debug, thiserror::Error)]
pub enum CycleError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    /// Text the CSV reader cannot read (an unclosed quote, invalid UTF-8).
    #[error("{file}: line {line}: not CSV: {reason}")]
    Csv {
        file: String,
        line: usize,
        reason: String,
    },
    #[error("{file}: line 1: header must contain a time column (`cycSecs` or `time_s`) and a speed column (`cycMps` or `speed_mps`), found `{found}`")]
    Header { file: String, found: String },
    #[error(
        "{file}: line {line}: expected at least {expected} comma-separated fields, found {found}"
    )]
    FieldCount {
        file: String,
        line: usize,
        expected: usize,
        found: usize,
    },
    #[error("{file}: line {line}: {column} `{text}` is not a number")]
    NotANumber {
        file: String,
        line: usize,
        column: String,
        text: String,
    },
    #[error("{file}: line {line}: {column} = {value} is out of range; allowed {allowed}")]
    OutOfRange {
        file: String,
        line: usize,
        column: String,
        value: f64,
        allowed: String,
    },
    #[error("{file}: line {line}: time {value} s does not exceed the previous time {previous} s; times must be strictly increasing")]
    NotIncreasing {
        file: String,
        line: usize,
        value: f64,
        previous: f64,
    },
    /// A sample of a trace given as arrays (`Cycle::from_speeds`): `field` is `speed_mps[i]`.
    #[error("cycle `{name}`: {field} = {value} is out of range; allowed {allowed}")]
    Sample {
        name: String,
        field: String,
        value: f64,
        allowed: String,
    },
    #[error("{file}: needs at least 2 samples, found {found}")]
    TooShort { file: String, found: usize },
    #[error("unknown cycle `{name}`: give a CSV path or one of {known:?}")]
    UnknownName {
        name: String,
        known: [&'static str; 5],
    },
    #[error("cycles folder {dir} not found (needed for cycle `{name}`); give --cycles-dir a folder holding udds.csv, hwfet.csv, us06.csv, or leave it out to use the built-in EPA schedules")]
    MissingDir { dir: String, name: String },
}

/// A key-off pause that is part of a test procedure but not of the driven trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyOffPause {
    /// Trace time at which the pause happens, s.
    pub at_s: f64,
    pub duration_s: f64,
}

/// A validated speed trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    pub name: String,
    /// Sample times, s, strictly increasing from 0.
    pub time_s: Vec<f64>,
    pub speed_mps: Vec<f64>,
    /// Road grade α, rad.
    pub grade_rad: Vec<f64>,
    /// Key-off soaks of the procedure that the trace leaves out (FTP-75's 10 minutes).
    pub key_off_pauses: Vec<KeyOffPause>,
}

impl Cycle {
    /// Reads and validates a cycle CSV; the cycle is named after the file stem.
    pub fn from_csv(path: &Path) -> Result<Cycle, CycleError> {
        let file = path.display().to_string();
        let text = crate::files::read_regular_file(path).map_err(|source| CycleError::Io {
            file: file.clone(),
            source,
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| file.clone());
        Cycle::from_csv_str(&text, &file, &name)
    }

    /// Parses CSV text (read by the `csv` crate: quoting, surrounding spaces, a byte-order mark
    /// and blank lines handled); `file` names the source in errors, with the line numbers of the
    /// text.
    pub fn from_csv_str(text: &str, file: &str, name: &str) -> Result<Cycle, CycleError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut records = reader.records().filter_map(|r| match r {
            // A line of only spaces reads as one empty field: a blank line.
            Ok(rec) if rec.iter().all(str::is_empty) => None,
            Ok(rec) => {
                let line = rec.position().map_or(0, |p| p.line() as usize);
                Some(Ok((line, rec)))
            }
            Err(e) => Some(Err(e)),
        });
        let csv_error = |e: csv::Error| CycleError::Csv {
            file: file.to_owned(),
            line: e.position().map_or(0, |p| p.line() as usize),
            reason: e.to_string(),
        };
        let (_, header) = records
            .next()
            .transpose()
            .map_err(csv_error)?
            .ok_or_else(|| CycleError::TooShort {
                file: file.to_owned(),
                found: 0,
            })?;
        let columns: Vec<String> = header
            .iter()
            .map(|c| c.trim_start_matches('\u{feff}').to_owned())
            .collect();
        let find = |names: &[&str]| columns.iter().position(|c| names.contains(&c.as_str()));
        let (Some(time_col), Some(speed_col)) =
            (find(&["cycSecs", "time_s"]), find(&["cycMps", "speed_mps"]))
        else {
            return Err(CycleError::Header {
                file: file.to_owned(),
                found: columns.join(","),
            });
        };
        let grade_col = find(&["cycGrade", "grade_rad"]);
        let needed = 1 + time_col.max(speed_col).max(grade_col.unwrap_or(0));
        let mut cycle = Cycle {
            name: name.to_owned(),
            time_s: Vec::new(),
            speed_mps: Vec::new(),
            grade_rad: Vec::new(),
            key_off_pauses: Vec::new(),
        };
        for record in records {
            let (line_no, fields) = record.map_err(csv_error)?;
            if fields.len() < needed {
                return Err(CycleError::FieldCount {
                    file: file.to_owned(),
                    line: line_no,
                    expected: needed,
                    found: fields.len(),
                });
            }
            let number = |col: usize| -> Result<f64, CycleError> {
                let text = fields.get(col).unwrap_or("");
                text.parse::<f64>().map_err(|_| CycleError::NotANumber {
                    file: file.to_owned(),
                    line: line_no,
                    column: columns[col].clone(),
                    text: text.to_owned(),
                })
            };
            let range_error = |col: usize, value: f64, allowed: &str| CycleError::OutOfRange {
                file: file.to_owned(),
                line: line_no,
                column: columns[col].clone(),
                value,
                allowed: allowed.to_owned(),
            };
            let t = number(time_col)?;
            if !t.is_finite() || t < 0.0 {
                return Err(range_error(time_col, t, "finite times ≥ 0 s"));
            }
            if let Some(&previous) = cycle.time_s.last() {
                if t <= previous {
                    return Err(CycleError::NotIncreasing {
                        file: file.to_owned(),
                        line: line_no,
                        value: t,
                        previous,
                    });
                }
            }
            let v = number(speed_col)?;
            if !(0.0..=MAX_SPEED_MPS).contains(&v) {
                return Err(range_error(
                    speed_col,
                    v,
                    &format!("[0, {MAX_SPEED_MPS}] m/s"),
                ));
            }
            let g = match grade_col {
                Some(col) => number(col)?,
                None => 0.0,
            };
            if !(-MAX_GRADE_RAD..=MAX_GRADE_RAD).contains(&g) {
                return Err(range_error(
                    grade_col.unwrap_or(0),
                    g,
                    &format!("[-{MAX_GRADE_RAD}, {MAX_GRADE_RAD}] rad"),
                ));
            }
            cycle.time_s.push(t);
            cycle.speed_mps.push(v);
            cycle.grade_rad.push(g);
        }
        if cycle.time_s.len() < 2 {
            return Err(CycleError::TooShort {
                file: file.to_owned(),
                found: cycle.time_s.len(),
            });
        }
        // Shift so that the trace starts at 0 s (a file may start at its own clock).
        let t0 = cycle.time_s[0];
        if t0 != 0.0 {
            cycle.time_s.iter_mut().for_each(|t| *t -= t0);
        }
        Ok(cycle)
    }

    /// A trace given as speeds, m/s, sampled every `step_s` seconds from 0 s on a level road
    /// (what `phevlab.simulate(cycle=array)` drives), validated as a file's samples are: finite
    /// speeds in [0, 100] m/s, at least two of them, and a step in (0, 10] s.
    pub fn from_speeds(name: &str, speed_mps: &[f64], step_s: f64) -> Result<Cycle, CycleError> {
        let sample = |field: String, value: f64, allowed: String| CycleError::Sample {
            name: name.to_owned(),
            field,
            value,
            allowed,
        };
        if !(step_s > 0.0 && step_s <= 10.0) {
            return Err(sample("step_s".into(), step_s, "(0, 10] s".into()));
        }
        if speed_mps.len() < 2 {
            return Err(CycleError::TooShort {
                file: format!("cycle `{name}`"),
                found: speed_mps.len(),
            });
        }
        if let Some((i, &v)) = speed_mps
            .iter()
            .enumerate()
            .find(|(_, v)| !(0.0..=MAX_SPEED_MPS).contains(*v))
        {
            return Err(sample(
                format!("speed_mps[{i}]"),
                v,
                format!("[0, {MAX_SPEED_MPS}] m/s"),
            ));
        }
        Ok(Cycle {
            name: name.to_owned(),
            time_s: (0..speed_mps.len()).map(|i| i as f64 * step_s).collect(),
            speed_mps: speed_mps.to_vec(),
            grade_rad: vec![0.0; speed_mps.len()],
            key_off_pauses: Vec::new(),
        })
    }

    /// One of the built-in EPA schedules (`udds`, `hwfet`, `us06`), or `None` for another name.
    pub fn built_in(name: &str) -> Option<Result<Cycle, CycleError>> {
        BUILT_IN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(n, text)| Cycle::from_csv_str(text, &format!("built-in {n}.csv"), n))
    }

    /// Resolves `--cycle`: one of [`NAMED_CYCLES`] (built in, or read from `cycles_dir` when one
    /// is given), otherwise a CSV path.
    pub fn resolve(spec: &str, cycles_dir: Option<&Path>) -> Result<Cycle, CycleError> {
        if !NAMED_CYCLES.contains(&spec) {
            let path = Path::new(spec);
            if path.extension().is_none() && !path.exists() {
                return Err(CycleError::UnknownName {
                    name: spec.to_owned(),
                    known: NAMED_CYCLES,
                });
            }
            return Cycle::from_csv(path);
        }
        let read = |stem: &str| match cycles_dir {
            Some(dir) if !dir.is_dir() => Err(CycleError::MissingDir {
                dir: dir.display().to_string(),
                name: spec.to_owned(),
            }),
            Some(dir) => Cycle::from_csv(&cycle_path(dir, stem)),
            None => Cycle::built_in(stem).unwrap_or_else(|| {
                Err(CycleError::UnknownName {
                    name: stem.to_owned(),
                    known: NAMED_CYCLES,
                })
            }),
        };
        match spec {
            "ftp75" => Ok(ftp75(&read("udds")?)),
            "mct" => Ok(modified_mct(&read("udds")?, &read("hwfet")?)),
            other => read(other),
        }
    }

    pub fn len(&self) -> usize {
        self.time_s.len()
    }
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
    /// Trace duration, s (key-off pauses excluded).
    pub fn duration_s(&self) -> f64 {
        self.time_s[self.time_s.len() - 1]
    }
    /// Distance of the trace by the trapezoidal rule, m.
    pub fn distance_m(&self) -> f64 {
        self.time_s
            .windows(2)
            .zip(self.speed_mps.windows(2))
            .map(|(t, v)| 0.5 * (v[0] + v[1]) * (t[1] - t[0]))
            .sum()
    }

    /// The samples of `[0, end_s]`, as a new cycle named `name`.
    pub fn head(&self, end_s: f64, name: &str) -> Cycle {
        let n = self.time_s.partition_point(|&t| t <= end_s + 1e-9).max(2);
        Cycle {
            name: name.to_owned(),
            time_s: self.time_s[..n].to_vec(),
            speed_mps: self.speed_mps[..n].to_vec(),
            grade_rad: self.grade_rad[..n].to_vec(),
            key_off_pauses: Vec::new(),
        }
    }

    /// Appends `next` after `gap_s` seconds stopped at the last sample's grade (gap 0: `next`'s first
    /// sample replaces this cycle's last one, which must then both be stops for continuity).
    pub fn append(&mut self, next: &Cycle, gap_s: f64) {
        let end = self.duration_s();
        let grade = self.grade_rad[self.grade_rad.len() - 1];
        let mut t = end + 1.0;
        while t < end + gap_s - 1e-9 {
            self.time_s.push(t);
            self.speed_mps.push(0.0);
            self.grade_rad.push(grade);
            t += 1.0;
        }
        let offset = end + gap_s;
        let skip_first = gap_s == 0.0;
        for i in usize::from(skip_first)..next.len() {
            self.time_s.push(offset + next.time_s[i]);
            self.speed_mps.push(next.speed_mps[i]);
            self.grade_rad.push(next.grade_rad[i]);
        }
        self.key_off_pauses
            .extend(next.key_off_pauses.iter().map(|p| KeyOffPause {
                at_s: p.at_s + offset,
                ..*p
            }));
    }
}

fn cycle_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{stem}.csv"))
}

/// FTP-75: UDDS, a 10-minute key-off soak (not simulated, see the module docs), then bag 3.
pub fn ftp75(udds: &Cycle) -> Cycle {
    let mut c = udds.clone();
    c.name = "ftp75".into();
    let at_s = c.duration_s();
    c.append(&udds.head(FTP_BAG3_S, "ftp75 bag 3"), 0.0);
    c.key_off_pauses.push(KeyOffPause {
        at_s,
        duration_s: FTP_SOAK_S,
    });
    c
}

/// The thesis's modified MCT: UDDS + 15 s stopped + HWFET (2,149 s).
pub fn modified_mct(udds: &Cycle, hwfet: &Cycle) -> Cycle {
    let mut c = udds.clone();
    c.name = "mct".into();
    c.append(hwfet, MCT_PAUSE_S);
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Cycle, CycleError> {
        Cycle::from_csv_str(text, "test.csv", "test")
    }

    fn check_error(text: &str, expected: &[&str]) {
        let message = parse(text)
            .expect_err("bad cycle must be refused")
            .to_string();
        for part in expected {
            assert!(
                message.contains(part),
                "`{message}` should contain `{part}`"
            );
        }
    }

    #[test]
    fn both_header_forms_read_the_same_trace() {
        let epa =
            parse("cycSecs,cycMps,cycGrade,cycRoadType\n0,0,0,0\n1,1.5,0.01,0\n2,3,0,0\n").unwrap();
        let plain = parse("time_s,speed_mps\n0,0\n1,1.5\n2,3\n").unwrap();
        assert_eq!(epa.speed_mps, plain.speed_mps);
        assert_eq!(epa.grade_rad, vec![0.0, 0.01, 0.0]);
        assert_eq!(plain.grade_rad, vec![0.0; 3]);
        assert!((epa.distance_m() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn quoted_fields_a_byte_order_mark_and_blank_lines_read_as_the_plain_file() {
        let plain = parse("time_s,speed_mps\n0,0\n1,1.5\n2,3\n").unwrap();
        let quoted =
            parse("\u{feff}\"time_s\",\"speed_mps\"\n\n0,\"0\"\n   \n1, 1.5 \r\n2,3\n").unwrap();
        assert_eq!(quoted.speed_mps, plain.speed_mps);
        assert_eq!(quoted.time_s, plain.time_s);
        // Line numbers are the text's, blank lines counted.
        check_error(
            "time_s,speed_mps\n\n0,0\n1,x\n",
            &["test.csv", "line 4", "speed_mps `x` is not a number"],
        );
    }

    #[test]
    fn speeds_given_as_an_array_are_the_same_trace_as_the_built_in_schedule() {
        let udds = Cycle::built_in("udds").unwrap().unwrap();
        let given = Cycle::from_speeds("udds", &udds.speed_mps, 1.0).unwrap();
        assert_eq!(given, udds);
    }

    #[test]
    fn a_bad_speed_in_an_array_is_refused_naming_its_index_and_range() {
        let err = Cycle::from_speeds("mine", &[0.0, 3.0, f64::NAN], 1.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "cycle `mine`: speed_mps[2] = NaN is out of range; allowed [0, 100] m/s"
        );
        let err = Cycle::from_speeds("mine", &[0.0, 1.0], 0.0).unwrap_err();
        assert!(err.to_string().contains("step_s = 0"), "{err}");
        assert!(Cycle::from_speeds("mine", &[1.0], 1.0).is_err());
    }

    #[test]
    fn nan_speed_is_refused_naming_file_line_and_range() {
        check_error(
            "time_s,speed_mps\n0,0\n1,NaN\n",
            &["test.csv", "line 3", "[0, 100] m/s"],
        );
    }

    #[test]
    fn negative_speed_is_refused_naming_file_line_and_range() {
        check_error(
            "time_s,speed_mps\n0,0\n1,2\n2,-0.5\n",
            &["test.csv", "line 4", "-0.5", "[0, 100] m/s"],
        );
    }

    #[test]
    fn non_increasing_time_is_refused_naming_file_and_line() {
        check_error(
            "time_s,speed_mps\n0,0\n1,2\n1,3\n",
            &["test.csv", "line 4", "strictly increasing"],
        );
    }

    #[test]
    fn text_in_a_number_field_and_a_wrong_header_are_refused() {
        check_error("time_s,speed_mps\n0,zero\n", &["line 2", "`zero`"]);
        check_error("t,v\n0,0\n", &["line 1", "header"]);
        check_error("time_s,speed_mps\n0,0\n", &["at least 2"]);
    }

    fn ramp(n: usize) -> Cycle {
        let mut text = String::from("time_s,speed_mps\n");
        for i in 0..n {
            let v = if i == 0 || i + 1 == n { 0.0 } else { 5.0 };
            text.push_str(&format!("{i},{v}\n"));
        }
        parse(&text).unwrap()
    }

    #[test]
    fn modified_mct_is_udds_plus_fifteen_seconds_plus_hwfet() {
        let (udds, hwfet) = (ramp(1370), ramp(766));
        let mct = modified_mct(&udds, &hwfet);
        assert_eq!(mct.duration_s(), 2149.0);
        assert!(mct
            .time_s
            .windows(2)
            .all(|w| (w[1] - w[0] - 1.0).abs() < 1e-12));
        assert!((mct.distance_m() - udds.distance_m() - hwfet.distance_m()).abs() < 1e-9);
    }

    #[test]
    fn ftp75_keeps_the_soak_out_of_the_trace() {
        let udds = ramp(1370);
        let ftp = ftp75(&udds);
        assert_eq!(ftp.duration_s(), 1369.0 + 505.0);
        assert_eq!(
            ftp.key_off_pauses,
            vec![KeyOffPause {
                at_s: 1369.0,
                duration_s: 600.0
            }]
        );
        assert!(ftp.time_s.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn the_built_in_schedules_have_their_regulatory_lengths() {
        for (name, duration_s, distance_m) in [
            ("udds", 1369.0, 11_990.0),
            ("hwfet", 765.0, 16_500.0),
            ("us06", 600.0, 12_890.0),
        ] {
            let c = Cycle::resolve(name, None).unwrap();
            assert_eq!(c.duration_s(), duration_s, "{name}");
            assert!(
                (c.distance_m() - distance_m).abs() < 0.01 * distance_m,
                "{name}: {} m",
                c.distance_m()
            );
        }
        assert_eq!(Cycle::resolve("mct", None).unwrap().duration_s(), 2149.0);
        assert_eq!(Cycle::resolve("ftp75", None).unwrap().duration_s(), 1874.0);
    }

    #[test]
    fn an_unknown_name_and_a_missing_folder_say_what_to_do() {
        let e = Cycle::resolve("nyc", None).unwrap_err().to_string();
        assert!(e.contains("ftp75") && e.contains("nyc"), "{e}");
        let e = Cycle::resolve("udds", Some(Path::new("/nonexistent/cycles")))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--cycles-dir") && e.contains("/nonexistent/cycles"),
            "{e}"
        );
    }
}
