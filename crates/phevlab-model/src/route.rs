//! Routes: distance-indexed speed limits, stops and grade (thesis §2.3.3 Fig. 2.13, §3.1-3.3).
//!
//! Invariant: a [`Route`] read from a file has passed validation — `length_m` finite and > 0;
//! speed-limit segments piecewise constant, the first starting at 0, starts strictly increasing
//! and below `length_m`, every limit finite in (0, [`MAX_SPEED_LIMIT_MPS`]]; stops sorted, strictly
//! increasing, within (0, `length_m`], at least [`MIN_STOP_SPACING_M`] from each other and from
//! the start and the end (a stop listed at the end itself excepted; the length is at least that
//! too), dwell finite in [0, [`MAX_DWELL_S`]]; grade points strictly
//! increasing within [0, `length_m`] and within ±30 % ([`MAX_GRADE_RAD`]). The route begins and
//! ends at rest: the stops at 0 and at `length_m` are implicit (the one at `length_m` may also be
//! listed). Queries ([`Route::speed_limit_mps`], [`Route::grade_rad`]) never fail: positions
//! outside the route are clamped to it.
//!
//! Two file forms are read, chosen by extension:
//!
//! * `.yaml` / `.yml`: the schema of [`crate::protocol::route_file`], units in the keys.
//! * `.csv`: a header row that is exactly `distance_m,speed_limit_mps,stop,grade_rad`, then one row
//!   per point, in increasing `distance_m`:
//!   - `distance_m` (required): the first row is 0; each row strictly beyond the previous one;
//!     the last row's distance is the route's length.
//!   - `speed_limit_mps`: the limit from this distance on; empty = unchanged. Required on the
//!     first row; on the last row it must be empty or equal the limit in force (it would apply to
//!     no distance). A row restating the limit in force does not start a new segment.
//!   - `stop`: empty for none, or `stop_sign` / `traffic_light`, optionally followed by
//!     `:<dwell seconds>` (e.g. `traffic_light:10`; default dwell 0 s). Not allowed on the first
//!     row (the route starts at rest anyway).
//!   - `grade_rad`: empty = no grade point here; otherwise the road angle in radians at this
//!     distance, interpolated linearly between rows that give one. No row giving one = flat.
//!
//!   Blank lines are skipped; line numbers in errors count from 1 with the header as line 1.

use std::path::Path;

use crate::protocol::route_file::{
    GradePointFile, RouteFile, SpeedLimitFile, StopFile, StopKindFile,
};
use crate::units::MPS_PER_MPH;

/// The largest speed limit accepted, m/s (≈ 157 mph): larger values are almost surely a unit slip.
pub const MAX_SPEED_LIMIT_MPS: f64 = 70.0;
/// The longest wait at a stop accepted, s.
pub const MAX_DWELL_S: f64 = 3600.0;
/// ±30 % grade: atan(0.30) rad.
pub const MAX_GRADE_RAD: f64 = 0.291_456_794_477_867_1;
/// The longest route accepted, m (a concatenated week of driving is far shorter).
pub const MAX_LENGTH_M: f64 = 1.0e7;
/// The least distance between consecutive stops, the route's start and its end counting as
/// stops, m: between two places where it stands, the van must start and stop again. Two of the
/// thesis's DP stages (ds = 10 m, §3.2), so every route a file can hold is one that both
/// `simulate` and `solve` accept on the default grid.
pub const MIN_STOP_SPACING_M: f64 = 20.0;

/// A distance-indexed route.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub name: String,
    pub length_m: f64,
    /// Piecewise-constant limits; the first starts at 0, starts strictly increase.
    pub speed_limits: Vec<SpeedLimitSegment>,
    /// Sorted, within (0, length_m]; the stops at 0 and length_m are implicit.
    pub stops: Vec<Stop>,
    /// Piecewise-linear grade, held constant beyond the first and last points; empty = flat.
    /// Positions never decrease; two points at the same position (only made by [`Route::concat`])
    /// are a step, the later point holding from that position on.
    pub grade: Vec<GradePoint>,
}

/// The speed limit that holds from `start_m` to the next segment's start (or the route's end).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimitSegment {
    pub start_m: f64,
    pub limit_mps: f64,
}

/// A point where the vehicle must be at rest, and how long it then waits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    pub position_m: f64,
    pub dwell_s: f64,
    pub kind: StopKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    StopSign,
    /// Treated as a stop sign (the thesis's EDM and DP assume the light is red).
    TrafficLight,
}

/// Road angle α of Eq. (2.22) at a position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GradePoint {
    pub position_m: f64,
    pub grade_rad: f64,
}

/// Everything that can be wrong with a route file.
#[derive(Debug, thiserror::Error)]
pub enum RouteError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    /// `location` is a field path with its position (`speed_limits[2] (from_m = 1200)`) or a CSV line.
    #[error("{file}: {location}: {message}")]
    Invalid {
        file: String,
        location: String,
        message: String,
    },
    #[error("{what}: {message}")]
    Argument { what: String, message: String },
}

/// The fastest speed profile at the limits: see [`Route::limit_envelope`].
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedEnvelope {
    pub positions_m: Vec<f64>,
    pub speeds_mps: Vec<f64>,
    /// Σ dwell of the interior stops (and of a listed stop at the end), s.
    pub dwell_s: f64,
}

impl SpeedEnvelope {
    /// Driving time with constant acceleration between points, Δt = 2Δs/(v_i + v_i+1), s; dwell excluded.
    pub fn driving_time_s(&self) -> f64 {
        self.positions_m
            .windows(2)
            .zip(self.speeds_mps.windows(2))
            .map(|(s, v)| 2.0 * (s[1] - s[0]) / (v[0] + v[1]))
            .sum()
    }
    /// Driving time plus dwell, s.
    pub fn travel_time_s(&self) -> f64 {
        self.driving_time_s() + self.dwell_s
    }
}

impl Route {
    /// Reads and validates a route file: `.yaml`/`.yml` or `.csv` (see the module docs).
    pub fn from_file(path: &Path) -> Result<Route, RouteError> {
        let file = path.display().to_string();
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let read = || {
            crate::files::read_regular_file(path).map_err(|source| RouteError::Io {
                file: file.clone(),
                source,
            })
        };
        match extension.as_deref() {
            Some("yaml" | "yml") => Route::from_yaml_str(&read()?, &file),
            Some("csv") => {
                let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("route");
                Route::from_csv_str(&read()?, &file, name)
            }
            _ => Err(RouteError::Parse {
                file,
                message: "unknown route file type; the name must end in .yaml, .yml or .csv".into(),
            }),
        }
    }

    /// Parses and validates the YAML form; `file` names it in errors.
    pub fn from_yaml_str(text: &str, file: &str) -> Result<Route, RouteError> {
        let parsed: RouteFile = serde_saphyr::from_str(text).map_err(|e| RouteError::Parse {
            file: file.to_owned(),
            message: crate::protocol::yaml_error(&e, file),
        })?;
        Route::from_parsed(&parsed, file)
    }

    /// Validates a parsed route file and resolves it into SI.
    pub fn from_parsed(f: &RouteFile, file: &str) -> Result<Route, RouteError> {
        let err = |location: String, message: String| RouteError::Invalid {
            file: file.to_owned(),
            location,
            message,
        };
        let length_m = f.length_m;
        check_length(length_m).map_err(|m| err("length_m".into(), m))?;

        let mut speed_limits = Vec::with_capacity(f.speed_limits.len());
        for (i, seg) in f.speed_limits.iter().enumerate() {
            let location = format!("speed_limits[{i}] (from_m = {})", seg.from_m);
            let limit_mps = yaml_limit_mps(seg).map_err(|m| err(location.clone(), m))?;
            speed_limits.push(SpeedLimitSegment {
                start_m: seg.from_m,
                limit_mps,
            });
        }
        check_speed_limits(&speed_limits, length_m).map_err(|(i, m)| {
            let location = match f.speed_limits.get(i) {
                Some(seg) => format!("speed_limits[{i}] (from_m = {})", seg.from_m),
                None => "speed_limits".into(),
            };
            err(location, m)
        })?;

        let stops: Vec<Stop> = f.stops.iter().map(yaml_stop).collect();
        check_stops(&stops, length_m)
            .map_err(|(i, m)| err(format!("stops[{i}] (at_m = {})", stops[i].position_m), m))?;

        let mut grade = Vec::with_capacity(f.grade.len());
        for (i, g) in f.grade.iter().enumerate() {
            let location = format!("grade[{i}] (at_m = {})", g.at_m);
            grade.push(GradePoint {
                position_m: g.at_m,
                grade_rad: yaml_grade_rad(g).map_err(|m| err(location, m))?,
            });
        }
        check_grade(&grade, length_m)
            .map_err(|(i, m)| err(format!("grade[{i}] (at_m = {})", grade[i].position_m), m))?;

        Ok(Route {
            name: f.name.clone(),
            length_m,
            speed_limits,
            stops,
            grade,
        })
    }

    /// Parses and validates the CSV form (see the module docs); `file` names it in errors.
    pub fn from_csv_str(text: &str, file: &str, name: &str) -> Result<Route, RouteError> {
        const HEADER: &str = "distance_m,speed_limit_mps,stop,grade_rad";
        let err = |line: u64, message: String| RouteError::Invalid {
            file: file.to_owned(),
            location: format!("line {line}"),
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut rows: Vec<(u64, csv::StringRecord)> = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| RouteError::Parse {
                file: file.to_owned(),
                message: e.to_string(),
            })?;
            let line = record.position().map_or(0, |p| p.line());
            if record.iter().all(str::is_empty) {
                continue;
            }
            rows.push((line, record));
        }
        let Some((header_line, header)) = rows.first() else {
            return Err(RouteError::Parse {
                file: file.to_owned(),
                message: format!("file is empty; expected the header `{HEADER}`"),
            });
        };
        let found = header.iter().collect::<Vec<_>>().join(",");
        if found != HEADER {
            return Err(err(
                *header_line,
                format!("header must be exactly `{HEADER}`, found `{found}`"),
            ));
        }
        if rows.len() < 3 {
            return Err(RouteError::Parse {
                file: file.to_owned(),
                message: "a route needs at least two rows after the header (its start and its end)"
                    .into(),
            });
        }

        let mut speed_limits: Vec<SpeedLimitSegment> = Vec::new();
        let mut stops = Vec::new();
        let mut stop_lines = Vec::new();
        let mut grade = Vec::new();
        let mut previous_m = f64::NEG_INFINITY;
        let last = rows.len() - 1;
        for (row_idx, (line, record)) in rows.iter().enumerate().skip(1) {
            let (line, is_first, is_last) = (*line, row_idx == 1, row_idx == last);
            if record.len() != 4 {
                return Err(err(
                    line,
                    format!("expected 4 fields ({HEADER}), found {}", record.len()),
                ));
            }
            let distance_m =
                parse_number(&record[0]).map_err(|m| err(line, format!("distance_m: {m}")))?;
            if is_first && distance_m != 0.0 {
                return Err(err(
                    line,
                    format!("distance_m: the first row must be at 0 m, found {distance_m} m"),
                ));
            }
            if distance_m <= previous_m {
                return Err(err(line, format!("distance_m: must exceed the previous row's {previous_m} m, found {distance_m} m")));
            }
            previous_m = distance_m;

            if !record[1].is_empty() {
                let limit_mps = parse_number(&record[1])
                    .map_err(|m| err(line, format!("speed_limit_mps: {m}")))?;
                check_limit_value(limit_mps, "m/s", 1.0)
                    .map_err(|m| err(line, format!("speed_limit_mps: {m}")))?;
                let in_force = speed_limits.last().map(|s| s.limit_mps);
                if in_force != Some(limit_mps) {
                    if is_last {
                        return Err(err(line, format!("speed_limit_mps: the last row ends the route, so its limit ({limit_mps} m/s) would apply to no distance; leave it empty")));
                    }
                    speed_limits.push(SpeedLimitSegment {
                        start_m: distance_m,
                        limit_mps,
                    });
                }
            } else if is_first {
                return Err(err(
                    line,
                    "speed_limit_mps: the first row must give the limit at the start".into(),
                ));
            }

            if !record[2].is_empty() {
                if is_first {
                    return Err(err(
                        line,
                        "stop: the route starts at rest; stops must lie beyond 0 m".into(),
                    ));
                }
                let (kind, dwell_s) =
                    parse_csv_stop(&record[2]).map_err(|m| err(line, format!("stop: {m}")))?;
                stops.push(Stop {
                    position_m: distance_m,
                    dwell_s,
                    kind,
                });
                stop_lines.push(line);
            }

            if !record[3].is_empty() {
                let grade_rad =
                    parse_number(&record[3]).map_err(|m| err(line, format!("grade_rad: {m}")))?;
                check_grade_value(grade_rad).map_err(|m| err(line, format!("grade_rad: {m}")))?;
                grade.push(GradePoint {
                    position_m: distance_m,
                    grade_rad,
                });
            }
        }
        let length_m = previous_m;
        check_length(length_m).map_err(|m| {
            err(
                rows[last].0,
                format!("distance_m (the route's length): {m}"),
            )
        })?;
        // Rows are increasing and each value was checked, so the whole-route checks cannot fail; run
        // them anyway so both forms share one definition of a valid route.
        let whole = |message: String| RouteError::Invalid {
            file: file.to_owned(),
            location: "route".into(),
            message,
        };
        check_speed_limits(&speed_limits, length_m).map_err(|(_, m)| whole(m))?;
        check_stops(&stops, length_m).map_err(|(i, m)| err(stop_lines[i], format!("stop: {m}")))?;
        check_grade(&grade, length_m).map_err(|(_, m)| whole(m))?;
        Ok(Route {
            name: name.to_owned(),
            length_m,
            speed_limits,
            stops,
            grade,
        })
    }

    /// The speed limit at `s_m`, m/s; clamped to the route (before 0: the first limit; beyond the
    /// end: the last).
    #[inline]
    pub fn speed_limit_mps(&self, s_m: f64) -> f64 {
        let upper = self.speed_limits.partition_point(|seg| seg.start_m <= s_m);
        match self.speed_limits.get(upper.saturating_sub(1)) {
            Some(seg) => seg.limit_mps,
            None => 0.0,
        }
    }

    /// The road angle α at `s_m`, rad: linear between grade points, held beyond the first and the
    /// last, 0 on a flat route.
    #[inline]
    pub fn grade_rad(&self, s_m: f64) -> f64 {
        let g = &self.grade;
        let (Some(first), Some(last)) = (g.first(), g.last()) else {
            return 0.0;
        };
        if s_m <= first.position_m {
            return first.grade_rad;
        }
        if s_m >= last.position_m {
            return last.grade_rad;
        }
        // first.position_m < s_m < last.position_m, so 1 ≤ upper < len and g[upper] lies beyond s_m.
        let upper = g.partition_point(|p| p.position_m <= s_m);
        let (a, b) = (g[upper - 1], g[upper]);
        a.grade_rad
            + (s_m - a.position_m) / (b.position_m - a.position_m) * (b.grade_rad - a.grade_rad)
    }

    /// The stops strictly inside the route (a listed stop at `length_m` excluded).
    pub fn interior_stops(&self) -> &[Stop] {
        let n = self.stops.partition_point(|s| s.position_m < self.length_m);
        &self.stops[..n]
    }

    /// Joins `parts` end to end into one route named `name`. Each join gets a stop: the earlier
    /// part's listed end stop when it has one, else a stop sign with no dwell. Grade stays each
    /// part's own (a flat part stays flat), a change at a join being a step. An empty `parts`
    /// gives an empty route of length 0 with no limits (which no file could describe).
    pub fn concat<R: std::borrow::Borrow<Route>>(name: &str, parts: &[R]) -> Route {
        let mut out = Route {
            name: name.to_owned(),
            length_m: 0.0,
            speed_limits: Vec::new(),
            stops: Vec::new(),
            grade: Vec::new(),
        };
        let any_grade = parts.iter().any(|p| !p.borrow().grade.is_empty());
        for (k, part) in parts.iter().enumerate() {
            let part: &Route = part.borrow();
            let offset = out.length_m;
            for seg in &part.speed_limits {
                let start_m = offset + seg.start_m;
                match out.speed_limits.last() {
                    Some(prev) if prev.limit_mps == seg.limit_mps => {}
                    Some(prev) if prev.start_m >= start_m => {}
                    _ => out.speed_limits.push(SpeedLimitSegment {
                        start_m,
                        limit_mps: seg.limit_mps,
                    }),
                }
            }
            let is_last_part = k + 1 == parts.len();
            let mut end_stop = None;
            for stop in &part.stops {
                if stop.position_m >= part.length_m {
                    end_stop = Some(*stop);
                } else {
                    out.stops.push(Stop {
                        position_m: offset + stop.position_m,
                        ..*stop
                    });
                }
            }
            match end_stop {
                Some(stop) => out.stops.push(Stop {
                    position_m: offset + part.length_m,
                    ..stop
                }),
                None if !is_last_part => out.stops.push(Stop {
                    position_m: offset + part.length_m,
                    dwell_s: 0.0,
                    kind: StopKind::StopSign,
                }),
                None => {}
            }
            if any_grade {
                let mut push = |p: GradePoint| {
                    if out.grade.last() != Some(&p) {
                        out.grade.push(p);
                    }
                };
                push(GradePoint {
                    position_m: offset,
                    grade_rad: part.grade_rad(0.0),
                });
                for g in part
                    .grade
                    .iter()
                    .filter(|g| g.position_m > 0.0 && g.position_m < part.length_m)
                {
                    push(GradePoint {
                        position_m: offset + g.position_m,
                        ..*g
                    });
                }
                push(GradePoint {
                    position_m: offset + part.length_m,
                    grade_rad: part.grade_rad(part.length_m),
                });
            }
            out.length_m = offset + part.length_m;
        }
        out
    }

    /// The fastest profile that keeps to the limits, stops at every stop and at both ends, and
    /// accelerates at most `accel_mps2` and brakes at most `decel_mps2`: on points no farther
    /// apart than `step_m` (plus every stop and limit change), the least of the limit, the forward
    /// reach v² ≤ v_prev² + 2·a·Δs and the backward reach. Its travel time is a lower bound for any
    /// driver with those acceleration limits; limit changes are met at the lower of the two limits.
    pub fn limit_envelope(
        &self,
        step_m: f64,
        accel_mps2: f64,
        decel_mps2: f64,
    ) -> Result<SpeedEnvelope, RouteError> {
        let arg = |message: String| RouteError::Argument {
            what: format!("speed envelope of route `{}`", self.name),
            message,
        };
        for (name, v) in [
            ("step_m", step_m),
            ("accel_mps2", accel_mps2),
            ("decel_mps2", decel_mps2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(arg(format!("{name} must be finite and > 0, got {v}")));
            }
        }
        if !(self.length_m.is_finite() && self.length_m > 0.0) || self.speed_limits.is_empty() {
            return Err(arg(format!(
                "the route needs a length > 0 and speed limits (length {} m, {} limits)",
                self.length_m,
                self.speed_limits.len()
            )));
        }
        let n_uniform = (self.length_m / step_m).ceil() as usize;
        let mut positions: Vec<f64> = (0..=n_uniform)
            .map(|i| (i as f64 * step_m).min(self.length_m))
            .collect();
        positions.extend(self.stops.iter().map(|s| s.position_m));
        positions.extend(self.speed_limits.iter().map(|s| s.start_m));
        positions.retain(|s| (0.0..=self.length_m).contains(s));
        positions.sort_by(f64::total_cmp);
        positions.dedup();

        let mut speeds: Vec<f64> = positions
            .iter()
            .map(|&s| {
                let before = self.speed_limit_mps(s - 1e-9 * self.length_m.max(1.0));
                self.speed_limit_mps(s).min(before)
            })
            .collect();
        let n = speeds.len();
        speeds[0] = 0.0;
        speeds[n - 1] = 0.0;
        for stop in &self.stops {
            if let Ok(i) = positions.binary_search_by(|p| p.total_cmp(&stop.position_m)) {
                speeds[i] = 0.0;
            }
        }
        for i in 1..n {
            let reach = (speeds[i - 1] * speeds[i - 1]
                + 2.0 * accel_mps2 * (positions[i] - positions[i - 1]))
                .sqrt();
            speeds[i] = speeds[i].min(reach);
        }
        for i in (0..n - 1).rev() {
            let reach = (speeds[i + 1] * speeds[i + 1]
                + 2.0 * decel_mps2 * (positions[i + 1] - positions[i]))
                .sqrt();
            speeds[i] = speeds[i].min(reach);
        }
        let dwell_s = self.stops.iter().map(|s| s.dwell_s).sum();
        Ok(SpeedEnvelope {
            positions_m: positions,
            speeds_mps: speeds,
            dwell_s,
        })
    }
}

fn check_length(length_m: f64) -> Result<(), String> {
    if !length_m.is_finite() || length_m <= 0.0 || length_m > MAX_LENGTH_M {
        return Err(format!(
            "the route's length must be finite and in [{MIN_STOP_SPACING_M}, {MAX_LENGTH_M}] m, got {length_m} m"
        ));
    }
    if length_m < MIN_STOP_SPACING_M {
        return Err(format!(
            "the route is {length_m} m long; allowed [{MIN_STOP_SPACING_M}, {MAX_LENGTH_M}] m: it starts and ends at rest, and the van needs room to start and stop again"
        ));
    }
    Ok(())
}

/// `value` in a unit whose factor to m/s is `factor`, checked against (0, MAX_SPEED_LIMIT_MPS].
fn check_limit_value(value: f64, unit: &str, factor: f64) -> Result<f64, String> {
    let max = MAX_SPEED_LIMIT_MPS / factor;
    if !value.is_finite() || value <= 0.0 || value > max {
        return Err(format!("speed limit {value} {unit} is out of range; allowed (0, {max:.1}] {unit} (finite, > 0)"));
    }
    Ok(value * factor)
}

fn yaml_limit_mps(seg: &SpeedLimitFile) -> Result<f64, String> {
    match (seg.limit_mps, seg.limit_kmh, seg.limit_mph) {
        (Some(v), None, None) => check_limit_value(v, "m/s", 1.0),
        (None, Some(v), None) => check_limit_value(v, "km/h", 1.0 / 3.6),
        (None, None, Some(v)) => check_limit_value(v, "mph", MPS_PER_MPH),
        (None, None, None) => {
            Err("needs a speed limit: one of limit_mps, limit_kmh or limit_mph".into())
        }
        _ => Err("give exactly one of limit_mps, limit_kmh or limit_mph, not several".into()),
    }
}

/// Index of the offending segment and why.
fn check_speed_limits(
    segments: &[SpeedLimitSegment],
    length_m: f64,
) -> Result<(), (usize, String)> {
    let Some(first) = segments.first() else {
        return Err((
            0,
            "a route needs at least one speed limit, starting at 0 m".into(),
        ));
    };
    if first.start_m != 0.0 {
        return Err((
            0,
            format!(
                "the first speed limit must start at 0 m, found {} m",
                first.start_m
            ),
        ));
    }
    for (i, seg) in segments.iter().enumerate() {
        if !seg.start_m.is_finite() {
            return Err((i, format!("start {} m is not finite", seg.start_m)));
        }
        if i > 0 && seg.start_m <= segments[i - 1].start_m {
            return Err((i, format!("segments must start at strictly increasing positions, but {} m does not exceed the previous start {} m", seg.start_m, segments[i - 1].start_m)));
        }
        if seg.start_m >= length_m {
            return Err((
                i,
                format!(
                    "segment starts at {} m, at or beyond the route's end ({length_m} m)",
                    seg.start_m
                ),
            ));
        }
        check_limit_value(seg.limit_mps, "m/s", 1.0).map_err(|m| (i, m))?;
    }
    Ok(())
}

fn yaml_stop(s: &StopFile) -> Stop {
    let kind = match s.kind {
        StopKindFile::StopSign => StopKind::StopSign,
        StopKindFile::TrafficLight => StopKind::TrafficLight,
    };
    Stop {
        position_m: s.at_m,
        dwell_s: s.dwell_s,
        kind,
    }
}

fn check_stops(stops: &[Stop], length_m: f64) -> Result<(), (usize, String)> {
    for (i, stop) in stops.iter().enumerate() {
        let s = stop.position_m;
        if !s.is_finite() || s <= 0.0 {
            return Err((i, format!("a stop must lie in (0, {length_m}] m (the route starts at rest at 0 m), found {s} m")));
        }
        if s > length_m {
            return Err((i, format!("stop at {s} m lies beyond the route's end ({length_m} m); allowed (0, {length_m}] m")));
        }
        if i > 0 && s <= stops[i - 1].position_m {
            return Err((i, format!("stops must be listed at strictly increasing positions, but {s} m does not exceed the previous stop at {} m", stops[i - 1].position_m)));
        }
        let (previous_m, previous) = match i {
            0 => (0.0, "the route's start".to_owned()),
            _ => (
                stops[i - 1].position_m,
                format!("the previous stop at {} m", stops[i - 1].position_m),
            ),
        };
        let spacing = |gap_m: f64, what: String| {
            format!("stop at {s} m is {gap_m} m from {what}; stops, the route's start and its end must be at least {MIN_STOP_SPACING_M} m apart, so the van can start and stop again between them")
        };
        if s - previous_m < MIN_STOP_SPACING_M {
            return Err((i, spacing(s - previous_m, previous)));
        }
        if s < length_m && length_m - s < MIN_STOP_SPACING_M {
            return Err((
                i,
                spacing(length_m - s, format!("the route's end at {length_m} m")),
            ));
        }
        if !stop.dwell_s.is_finite() || !(0.0..=MAX_DWELL_S).contains(&stop.dwell_s) {
            return Err((
                i,
                format!(
                    "dwell_s {} is out of range; allowed [0, {MAX_DWELL_S}] s",
                    stop.dwell_s
                ),
            ));
        }
    }
    Ok(())
}

fn check_grade_value(grade_rad: f64) -> Result<(), String> {
    if !grade_rad.is_finite() || grade_rad.abs() > MAX_GRADE_RAD {
        return Err(format!(
            "grade {grade_rad} rad ({:.1} %) is out of range; allowed ±{MAX_GRADE_RAD:.4} rad (±30 %)",
            100.0 * grade_rad.tan()
        ));
    }
    Ok(())
}

fn yaml_grade_rad(g: &GradePointFile) -> Result<f64, String> {
    let rad = match (g.percent, g.rad) {
        (Some(p), None) => {
            if !p.is_finite() || p.abs() > 30.0 {
                return Err(format!("grade {p} % is out of range; allowed [-30, 30] %"));
            }
            (p / 100.0).atan()
        }
        (None, Some(r)) => r,
        (None, None) => return Err("needs a grade: one of percent or rad".into()),
        (Some(_), Some(_)) => return Err("give exactly one of percent or rad, not both".into()),
    };
    check_grade_value(rad)?;
    Ok(rad)
}

fn check_grade(points: &[GradePoint], length_m: f64) -> Result<(), (usize, String)> {
    for (i, g) in points.iter().enumerate() {
        if !g.position_m.is_finite() || g.position_m < 0.0 || g.position_m > length_m {
            return Err((
                i,
                format!(
                    "a grade point must lie in [0, {length_m}] m, found {} m",
                    g.position_m
                ),
            ));
        }
        if i > 0 && g.position_m <= points[i - 1].position_m {
            return Err((i, format!("grade points must be at strictly increasing positions, but {} m does not exceed the previous {} m", g.position_m, points[i - 1].position_m)));
        }
        check_grade_value(g.grade_rad).map_err(|m| (i, m))?;
    }
    Ok(())
}

fn parse_number(cell: &str) -> Result<f64, String> {
    let v: f64 = cell
        .parse()
        .map_err(|_| format!("`{cell}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{cell}` is not finite"));
    }
    Ok(v)
}

fn parse_csv_stop(cell: &str) -> Result<(StopKind, f64), String> {
    let (kind, dwell) = match cell.split_once(':') {
        Some((k, d)) => (k.trim(), Some(d.trim())),
        None => (cell, None),
    };
    let kind = match kind {
        "stop_sign" => StopKind::StopSign,
        "traffic_light" => StopKind::TrafficLight,
        other => return Err(format!("`{other}` is not a stop kind; expected `stop_sign` or `traffic_light`, optionally `:<dwell_s>`")),
    };
    let dwell_s = match dwell {
        Some(d) => parse_number(d)?,
        None => 0.0,
    };
    if !(0.0..=MAX_DWELL_S).contains(&dwell_s) {
        return Err(format!(
            "dwell {dwell_s} s is out of range; allowed [0, {MAX_DWELL_S}] s"
        ));
    }
    Ok((kind, dwell_s))
}

#[cfg(test)]
mod tests;
