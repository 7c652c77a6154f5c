//! The files the diagnosis writes and reads: the JSON report of `phevlab diagnose --json` and the
//! `manifest.json` of `phevlab scenarios`. Scripts read these names; keep them stable.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// `phevlab diagnose --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosisReport {
    pub vehicle: String,
    pub calibrate: Vec<String>,
    pub validate: Vec<String>,
    /// How held-out data was obtained: `validation recordings`, `the last calibration recording
    /// held out`, or `the recording's second half held out, its first half fitted`.
    pub held_out: String,
    /// `no_mismatch` | `explained` | `unexplained`.
    pub verdict: String,
    pub mismatches: Vec<Mismatch>,
    pub located: Located,
    /// Accepted terms, strongest first.
    pub effects: Vec<Effect>,
    /// Every candidate fitted alone, with its held-out test.
    pub candidates: Vec<CandidateResult>,
    /// Sparse regression of the remaining residual on physical features (a hint of the missing
    /// term's form when nothing in the library explains it).
    pub residual_hints: Vec<ResidualHint>,
    /// Table 2.4 layout, before and after the accepted terms, per recording.
    pub table: Vec<TableRow>,
    /// Per signal and recording, the comparison metrics before and after.
    pub signals: Vec<SignalMetrics>,
    /// Each component channel's noise scale (the calibration residual's first differences),
    /// in the channel's unit: the yardstick of every threshold above.
    pub noise_scale: BTreeMap<String, f64>,
    pub elapsed_s: f64,
    /// The sensor models fitted before any physics term (nuisance, not physics): per recording
    /// and channel where one is not the identity.
    #[serde(default)]
    pub sensors: Vec<SensorModel>,
    /// Why the verdict is what it is, in words.
    #[serde(default)]
    pub verdict_reason: String,
}

/// A channel's sensor model on one recording: the model's output is compared through it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    pub recording: String,
    pub channel: String,
    /// The recording lags the model by delay_s + drift·t, s (for `speed`: its one-step changes lag
    /// the forces' by that much; a tick's mean shows as a half-tick lead).
    pub delay_s: f64,
    pub drift_ppm: f64,
    /// First-order lag, s.
    pub lag_s: f64,
    /// Ticks between the channel's updates (1: every tick).
    pub hold_ticks: usize,
    /// Samples left out as a lost frame's repeat.
    pub lost_frames: usize,
    /// Ticks the engine started or stopped in (its logged speed between standstill and idle),
    /// left out of the current and fuel comparisons.
    #[serde(default)]
    pub partial_ticks: usize,
    /// Relative cut of the channel's residual sum of squares (gain and offset profiled).
    pub residual_cut: f64,
}

/// A candidate's regime test on one split of the operating points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegimeCheck {
    /// `charge/discharge`, `engine on/off` or `speed above/below 15 m/s`.
    pub split: String,
    /// Whether the term claims to act in each side (its effect there is at least a quarter of
    /// its effect on the other side).
    pub acts_in: [bool; 2],
    /// The term refitted with its own parameters on each side, against the term: held-out
    /// likelihood ratio and threshold (0 where the split was not fitted).
    pub split_lr: f64,
    pub split_threshold: f64,
    /// Per side, the refitted split's effect projected on the term's own (1: the same effect;
    /// below 0.5 the term's claim on that side is contradicted).
    pub agreement: [f64; 2],
    /// Per side, the relative cut of the held-out residual the term brings there.
    pub side_cut: [f64; 2],
    pub holds: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mismatch {
    pub signal: String,
    pub recording: String,
    /// [start_s, end_s] windows where the residual departs.
    pub windows: Vec<[f64; 2]>,
    pub conditions: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Located {
    /// The most upstream component whose output disagrees while its inputs agree (or `none`).
    pub component: String,
    /// The causal walk, one line per node checked.
    pub evidence: Vec<String>,
    /// The chain from the observed mismatch to the located component.
    pub trace: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    pub name: String,
    pub unit: String,
    pub value: f64,
    /// 95 % interval; null where the data does not identify the parameter alone. It spans the
    /// noise interval of the calibration fit and the value refitted on the held-out recordings,
    /// so a form the candidate only approximates widens it.
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
    pub identified: bool,
    /// Half-width of the noise-only 95 % interval (the calibration fit's covariance, with the
    /// residual's autocorrelation). NaN where the parameter is not identified, which JSON writes
    /// as null; null reads back as NaN.
    #[serde(deserialize_with = "nan_if_null")]
    pub noise_half_width: f64,
    /// The same term refitted on the held-out recordings (null for a grade profile, which only
    /// transfers along the same road, or where no held-out refit was possible).
    pub held_out_value: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Combination {
    /// Σ coefficient·parameter, in the parameters' units.
    pub coefficients: BTreeMap<String, f64>,
    pub value: f64,
    pub half_width: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Effect {
    pub name: String,
    pub description: String,
    pub parameters: Vec<Parameter>,
    pub combinations: Vec<Combination>,
    /// Per fitted channel, RMSE before/after on the calibration and held-out recordings.
    pub rmse_calibration: BTreeMap<String, [f64; 2]>,
    pub rmse_validation: BTreeMap<String, [f64; 2]>,
    pub held_out_lr: f64,
    pub held_out_threshold: f64,
    pub held_out_gain: f64,
    /// [start_s, end_s] per recording where the term changes its channel beyond the noise.
    pub windows: BTreeMap<String, Vec<[f64; 2]>>,
    pub channel: String,
    /// The held-out windowed totals (fuel g, charge A·s over 300 s windows) before/after: the
    /// root of their mean square residual, where the term acts on a rate.
    #[serde(default)]
    pub cumulative_validation: BTreeMap<String, [f64; 2]>,
    /// The regime tests the term passed.
    #[serde(default)]
    pub regime_checks: Vec<RegimeCheck>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateResult {
    pub name: String,
    pub parameters: Vec<Parameter>,
    /// Relative drop of the calibration weighted sum of squares.
    pub calibration_gain: f64,
    pub held_out_lr: f64,
    pub held_out_threshold: f64,
    pub held_out_gain: f64,
    pub accepted: bool,
    pub note: String,
    /// Its regime tests, where it was credible enough to be tested.
    #[serde(default)]
    pub regime_checks: Vec<RegimeCheck>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualHint {
    pub signal: String,
    /// Features kept by the sparse regression, with coefficients (residual units per feature unit).
    pub terms: BTreeMap<String, f64>,
    /// Held-out likelihood-ratio statistic of the regression.
    pub held_out_lr: f64,
    pub held_out_threshold: f64,
    /// Relative cut of the channel's held-out sum of squares.
    #[serde(default)]
    pub held_out_gain: f64,
    pub significant: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    pub recording: String,
    /// `calibration` or `validation`.
    pub role: String,
    pub distance_m: f64,
    pub travel_time_s: f64,
    pub fuel_g: f64,
    pub battery_kwh: f64,
    pub total_mj: f64,
    pub final_soc_pct: f64,
    /// Open-loop model before and after the accepted terms: [fuel g, battery kWh, total MJ, final SoC %].
    pub model_before: [f64; 4],
    pub model_after: [f64; 4],
    /// Mean |Eq. 2.24 error| in % of SoC, current, voltage, fuel: before, after.
    pub error_before: [f64; 4],
    pub error_after: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignalMetrics {
    pub recording: String,
    pub signal: String,
    /// `open_loop` or `component`.
    pub replay: String,
    pub before: Metrics,
    pub after: Metrics,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub rmse: f64,
    pub bias: f64,
    pub correlation: f64,
    /// Mean and mean-absolute Eq. (2.24) error, %.
    pub error_mean_pct: f64,
    pub error_abs_mean_pct: f64,
    /// Histogram of the Eq. (2.24) error: counts in 10 bins over [-50, 50] % (outer bins open).
    pub error_histogram: Vec<u32>,
    pub final_data: f64,
    pub final_model: f64,
}

/// `<dir>/manifest.json` of `phevlab scenarios`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub seed: u64,
    pub vehicle: String,
    pub cases: Vec<ManifestCase>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestCase {
    pub case: String,
    /// Effect identifiers hidden in the truth; empty for a null case.
    pub hidden: Vec<String>,
    pub calibrate: Vec<String>,
    pub validate: Vec<String>,
    /// The vehicle file the diagnosis must use (relative to the manifest), when not the default.
    pub vehicle: Option<String>,
    pub noise_level: f64,
    /// The truth's own parameters, per effect.
    pub true_parameters: BTreeMap<String, BTreeMap<String, f64>>,
    /// The library parameter each truth corresponds to, where the forms allow a comparison.
    pub library_equivalent: BTreeMap<String, BTreeMap<String, f64>>,
    /// The truth's functional form, per effect.
    pub truth_form: BTreeMap<String, String>,
    /// Per hidden effect, per recording: the [start_s, end_s] windows where that effect moves
    /// what it touches first by more than half that sensor's white noise.
    pub truth_windows: BTreeMap<String, BTreeMap<String, Vec<[f64; 2]>>>,
    /// Per recording, the CSV (beside it) of the hidden effects' per-sample magnitudes, for the
    /// effects that act on some samples only: `t_s`, then one column per effect, in the unit of
    /// the channel it touches first (A of battery current, g/s of fuel, m/s of one step's speed
    /// change). Scoring thresholds
    /// these at the diagnosis's own noise scale, so truth and diagnosis windows share one
    /// yardstick.
    #[serde(default)]
    pub truth_magnitude_files: BTreeMap<String, String>,
    /// The logger between the truth and the recordings: `ideal`, `typical` or `harsh`.
    #[serde(default)]
    pub logger: String,
    /// What the diagnosis should answer: `explained`, `no_mismatch`, or `unexplained` where the
    /// hidden effect has no library term's form.
    #[serde(default)]
    pub expected_verdict: String,
    /// The logger's truth per recorded column: latency, sensor lag, frame period, device clock
    /// offset and drift, and the half-tick shift of a tick's mean (what a fitted sensor model
    /// should find).
    #[serde(default)]
    pub logger_truth: BTreeMap<String, BTreeMap<String, f64>>,
}

/// serde_json writes a non-finite f64 as null; this reads that null back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::Parameter;

    #[test]
    fn a_parameter_without_a_noise_interval_reads_back_from_its_own_json() {
        let p = Parameter {
            name: "v_min".into(),
            unit: "V".into(),
            value: 259.2,
            ci_low: None,
            ci_high: None,
            identified: false,
            noise_half_width: f64::NAN,
            held_out_value: Some(259.2),
        };
        let text = serde_json::to_string(&p).unwrap();
        assert!(text.contains("\"noise_half_width\":null"), "{text}");
        let back: Parameter = serde_json::from_str(&text).unwrap();
        assert!(back.noise_half_width.is_nan());
        assert_eq!(back.value, 259.2);
        assert_eq!(back.held_out_value, Some(259.2));
        let finite = Parameter {
            noise_half_width: 0.25,
            ..back
        };
        let again: Parameter =
            serde_json::from_str(&serde_json::to_string(&finite).unwrap()).unwrap();
        assert_eq!(again.noise_half_width, 0.25);
    }
}
