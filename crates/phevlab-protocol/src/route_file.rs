//! The route file (YAML): a distance-indexed route whose every number carries its unit in its key
//! (`length_m`, `from_m`, `limit_mph`, `dwell_s`).
//!
//! This is the on-disk form only; [`phevlab_model::route::Route::from_file`] validates it (finite values,
//! increasing positions, stops inside the route, grades within ±30 %) and resolves it into SI.
//! Unknown fields are refused so that a misspelt key cannot silently fall back to a default.
//!
//! ```yaml
//! name: short urban
//! length_m: 1500
//! speed_limits:            # piecewise constant; the first starts at 0
//!   - {from_m: 0, limit_mph: 25}
//!   - {from_m: 400, limit_kmh: 56}
//! stops:                   # besides the implicit ones at 0 and length_m
//!   - {at_m: 850, kind: traffic_light, dwell_s: 10}
//! grade:                   # optional, piecewise linear; absent = flat
//!   - {at_m: 0, percent: 0}
//!   - {at_m: 700, percent: 2.5}
//! ```

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteFile {
    pub name: String,
    /// Where the route comes from and what was reconstructed.
    #[serde(default)]
    pub description: String,
    pub length_m: f64,
    pub speed_limits: Vec<SpeedLimitFile>,
    #[serde(default)]
    pub stops: Vec<StopFile>,
    #[serde(default)]
    pub grade: Vec<GradePointFile>,
}

/// A speed limit that holds from `from_m` to the next segment's start; exactly one of the limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedLimitFile {
    pub from_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_mps: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_kmh: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_mph: Option<f64>,
}

/// A point where the vehicle must come to rest, and how long it then waits (default 0 s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopFile {
    pub at_m: f64,
    pub kind: StopKindFile,
    #[serde(default)]
    pub dwell_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopKindFile {
    StopSign,
    TrafficLight,
}

/// Road grade at a point; exactly one of `percent` (rise over run × 100) or `rad` (angle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GradePointFile {
    pub at_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub percent: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rad: Option<f64>,
}
