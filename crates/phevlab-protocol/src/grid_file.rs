//! The DP grid file (YAML): state and control grids of §3.2 and the stage length, units in keys.
//!
//! ```yaml
//! ds_m: 10
//! soc: {min_percent: 20, max_percent: 90, step_percent: 1.25}
//! speed: {min_mps: 0, max_mps: 30, step_mps: 1}     # or {values_mps: [0, 2, 2.83, ...]}
//! accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.2}
//! engine_power: {max_kw: 133, points: 20}
//! ```

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridFile {
    pub ds_m: f64,
    pub soc: SocGridFile,
    pub speed: AxisFile<SpeedKeys>,
    pub accel: AxisFile<AccelKeys>,
    pub engine_power: EnginePowerGridFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SocGridFile {
    pub min_percent: f64,
    pub max_percent: f64,
    pub step_percent: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AxisFile<K> {
    Steps(K),
    Values(ValuesFile),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValuesFile {
    #[serde(alias = "values_mps", alias = "values_mps2")]
    pub values: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedKeys {
    pub min_mps: f64,
    pub max_mps: f64,
    pub step_mps: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelKeys {
    pub min_mps2: f64,
    pub max_mps2: f64,
    pub step_mps2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnginePowerGridFile {
    pub max_kw: f64,
    pub points: usize,
}
