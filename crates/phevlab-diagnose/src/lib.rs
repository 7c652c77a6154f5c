//! Model-vs-recording diagnosis: replay recordings through the vehicle model, locate where and
//! when it disagrees, name the missing physics from a library of candidate terms fitted on
//! calibration recordings and accepted only if they improve held-out recordings, and say so
//! honestly when nothing in the library explains the mismatch.
//!
//! The recordings' sensors are modelled first, as nuisance (see [`sensor`]): the model is compared
//! with each recording through the delays, lags and holds its logger put between them, and those
//! are reported apart from physics.
//!
//! Guarantees: the verdict is `explained` only when a library term passed the held-out test, the
//! totals test and its regime tests; `unexplained` only when a term passed the held-out test but
//! failed its regime tests (the physics is there, not in the library's form) or a residual is
//! predictable on held-out data but no term is; and `no_mismatch` otherwise; bad input is an
//! error naming the file and line, never a panic.
//!
//! # Design
//!
//! (Moved here from ARCHITECTURE.md, which keeps the map; this is the detail beside the code.)
//!
//! `recording` (the CSV format: required and optional columns, strict parsing that names the line,
//! resampling only with `--resample`; a column the format does not know is ignored with a warning,
//! an SoC column that never exceeds 1 % is refused as a fraction), `model` (the vehicle model replayed against a recording with
//! the candidate terms as parameters: component by component, each component fed its recorded inputs
//! — current from the machines' powers, voltage from the logged current, SoC from the logged current
//! in 600 s windows, fuel from ω_ICE and T_ICE, speed from the forces re-anchored every 20 s and on
//! the first sample after a standstill or a tick the engine started in — and open loop as in
//! §2.4; a split model for the regime tests applies one set of terms where a regime mask is true and
//! another elsewhere), `sensor` (the recordings' sensor models, fitted before any term; see below),
//! `library` (the 14 candidate terms: identifier, parameters, bounds from physics, one-line physics
//! and what drives it), `fit` (Levenberg-Marquardt on nalgebra over the stacked, noise-weighted
//! channel residuals, every replay compared through the sensor models and without the samples they
//! leave out; a coarse start grid; bounds by a tanh map; 95 % intervals and identifiable
//! combinations from the Jacobian's eigen-directions, inflated for autocorrelation; the held-out
//! test; windowed totals), `select` (every candidate alone, then pairs with the strongest, a
//! backward check, the credibility rules, the regime and timing tests), `regime` (the regime tests),
//! `compare` (Eq. 2.24 error, RMSE, bias, correlation, histograms, departure windows cut by the one
//! `windows_of` rule, operating conditions), `locate` (the causal walk SoC ← I ← P_BATT ← P_MGA + P_MGB + P_AUX, fuel ← ω_ICE, T_ICE,
//! v ← forces, over the signals recorded; a node disagrees when its smoothed residual exceeds 3× its
//! white-noise scale, measured where a gated signal such as fuel is on; the trace follows the first
//! component found, the others are listed), `sparse` (forward selection of a residual's features,
//! judged on held-out data), `report` (text, SVG), `suite` (scores against a manifest, per logger,
//! with the oracle cut the truth's own library-equivalent parameters reach; `score_report` scores any
//! report in the `diagnose --json` format, so an older build's reports score on the same suite) and `scenarios` (the
//! generator: the shipped routes and EPA cycles built in, any sample step with `--dt`) with
//! `scenarios/truth` (the truth plant) and `scenarios/logger` (the data logger between truth and
//! recording).
//!
//! Decisions a user should know:
//! - **Sensors are nuisance, modelled first and reported apart** (`sensor`, the report's
//!   `sensors`). Against the model without terms, each compared channel gets the sensor model its
//!   logger put between model and recording, applied to the model's output: a delay that may drift
//!   (CAN latency, a device clock of its own: d(t) = d + ε·t, d in −2…4 s, |ε| ≤ 1,000 ppm, per
//!   recording, since a logger restarts its clocks with each drive), a first-order lag on the fuel
//!   rate (0-5 s, one for all recordings: an ECU's filtered estimate or a flow meter lags the
//!   injection; the model is compared as zero where the logged rate is exactly zero, injectors
//!   off), a zero-order hold where a channel visibly updates every N ticks, lost frames (an exact
//!   repeat where the model moved by far more than the noise) and ticks whose logged engine speed
//!   lies between standstill and idle (it started or stopped within the tick: a 1 Hz model cannot
//!   say what the powertrain did there) left out of the current and fuel comparisons. The delays are
//!   read from the channels' one-step changes with gain and offset profiled, so a physics error (an
//!   offset, a gain, a slow function of the state) does not bend them; a model is kept only where it
//!   cuts that sum of squares by 5 %. The logged speed is special: it is an input of every
//!   component (the machines' speeds), so it is re-timed onto the force inputs' clock for the
//!   components where that cuts the speed changes' residual by 40 % (interpolating smooths the
//!   recording's noise, which alone cuts up to a third), and the speed channel is compared through a
//!   delay of its own on the model's one-step changes, integrated again from the anchors (kept above
//!   a 20 % cut: a mass error's change of their shape lets a delay cut about 15 % in a log with no
//!   timing error). A tick's mean of speed shows as about half a tick's lead. Once a term acting on
//!   the speed channel is accepted, the speed delays that were fitted are estimated again with it in
//!   the model (no keep threshold: which recordings have one was decided before any term) and that
//!   term refitted through them (a pair's other term held): against the model without it, a mass
//!   error lets a delay pass on a log with no timing error and take part of the mass (0.37 s and a
//!   sixth of a 510 kg error, 0.04 s and a seventh of a 260 kg one). **Offsets and gains are
//!   not nuisance**: a fuel gain is `fuel_map_scale`, a current offset `current_sensor_bias`, a
//!   voltage offset `ocv_offset`; a sensor model that took them would hide them.
//! - **A term is named only if it improves recordings it was not fitted on.** The held-out statistic
//!   is a Gaussian likelihood ratio with each channel's noise scale σ_c known from calibration (MAD
//!   of the baseline residual's first differences) and the variance inflated by n/N_eff of the
//!   extended model's residual (Geyer's initial positive sequence), Λ = Σ_c ΔSSR_c/(σ_c²κ_c) > χ²_p
//!   at p = 0.001; and the term must cut one channel's held-out sum of squares by ≥ 10 %, move its
//!   own channel by at least its noise scale, keep its parameters off their bounds (a term pinned
//!   to a bound is patching something else; a bound that is the term's simpler form — no taper, a
//!   hard regeneration cap — is allowed), and, where it acts on a rate (current, fuel), not take the
//!   held-out totals over 300 s windows (charge, fuel mass) away from the recording by more than
//!   their noise (a lagging sensor moves no total; a fuel-map scale fitted to a lag does). A pair's
//!   second term is tested at p = 1e-4 and ≥ 15 %, must move its own channel by its noise scale with
//!   the first term held at the joint fit, and a backward check drops the first when the second
//!   alone does as well. Among accepted candidates the one that removes the most noise-weighted
//!   held-out sum of squares ranks first (Λ's autocorrelation factor decides acceptance only: it
//!   favours terms that explain less but leave whiter residuals). Without `--validate` the last
//!   calibration recording (or the second half of a single one) is held out.
//! - **Regime tests before naming** (`regime`). A candidate that passes is split three ways —
//!   charge/discharge (the logged current's sign), engine on/off, speed above/below 15 m/s. On a
//!   side where it acts (its per-sample effect, increments on the integrating channels, at least a
//!   quarter of the other side's), it must not double that side's held-out residual; where it acts
//!   on both, it is refitted with its own parameters on each side, and if that split beats it on
//!   held-out data at the pair level while one side keeps less than 30 % of the effect the term
//!   claims there (and, on a channel that does not integrate, the term alone does not cut that
//!   side's residual by half), its form is wrong: a coulombic efficiency below 1 only while charging
//!   is not a capacity fade, a resistance that rises only while charging is not a resistance scale.
//!   The next candidate is then tried. A term acting on the speed channel (mass, road load, grade)
//!   is credited only with what the channel's timing cannot explain: the model it extends and the
//!   model with it (refitted on the calibration recordings) are each compared through the speed
//!   channel's best delay and drift per recording, fitted with no keep threshold, and the term must
//!   still pass the held-out test on the speed channel alone (χ² and gain as before). A 1 Hz log's
//!   tick means and latencies leave a residue in the integrated speed shaped like the acceleration,
//!   which opposite rolling and aero factors or a grade profile fit in part on any drive, and the
//!   20 % rule that protects a real mass error from a delay leaves that residue in. A term that passed every test but whose effect is marginal
//!   (under 3 noise scales) must also survive its refit with every fitted sensor delay moved by a
//!   tenth of a tick (its effect may move by half of itself): a residue of the sensors' timing is
//!   not physics.
//! - **The verdicts.** `explained`: a term passed every test. `unexplained`: a term passed the
//!   held-out test but not its regime tests and cuts a channel by ≥ 25 % (then a weaker term that
//!   passed is withheld: the strongest physics in the data has no library form), or no term passes
//!   but a residual hint is significant. The report then gives the located component, the windows
//!   where the rejected term (or the hint) acts, with their conditions, and the hint's form. The
//!   report's `verdict_reason` says which.
//! - **Residual hints** (`sparse`) regress a channel's residual on features that are the model's
//!   inputs and the regime (charging, engine on, their products with the current or power), never
//!   the channel's own recording (the logged current in the current's residual carries that
//!   residual's noise and "predicts" it on any drive); on the integrating channels the features are
//!   integrated as the channel integrates (over each SoC window, centred as its offset is; from each
//!   speed anchor). Features enter one at a time while each passes an autocorrelation-adjusted χ²₁
//!   test at p = 0.001 (at most 4; STLSQ's relative threshold kept collinear features on a short
//!   calibration drive). A hint is significant when it predicts the held-out residual (Λ > χ²),
//!   cuts it by 25 % and moves its channel by its noise scale: claiming physics outside the library
//!   needs a clearer mismatch than naming a known term, since a sampling residue has the same right
//!   to it.
//! - **Physically driven forms and bounds** (`library`, each entry's `driven_by`). Warm-up decays
//!   with the fuel energy burned since the recording began (LHV × the logged fuel, the heat that
//!   warms the engine: minutes of electric driving do not warm it), ṁ·(1 + a·e^(−E/E_τ)), E_τ in
//!   0.5-200 MJ. V_min of the discharge limit lies in 1.5-3.5 V a cell times the cells in series
//!   (the file's count where its V_min lies in that window, else the count its OCV at 50 % implies
//!   at 3.6 V a cell), not ±10 % of the file; the regeneration cap's knee spans 0-3.
//! - **Intervals** are the calibration fit's noise interval widened to take in the same term
//!   refitted on the held-out recordings, so a form the candidate only approximates shows as a
//!   wider interval; the JSON keeps both (`noise_half_width`, `held_out_value`).
//! - **The discharge limit candidate** uses the exact-form limits of `sim::step` with SoC_min and
//!   V_min as parameters, plus a taper width: the pack's peak power derated linearly to zero at
//!   SoC_min over that width (0 is the hard floor of Eq. 2.25). It is clamped at zero (a discharge
//!   limit never forces charging), and sees a complementary-filtered SoC (the logged SoC's slow part
//!   and the logged current's fast part) so that a sharp limit does not switch on SoC quantisation.
//!   **The regeneration cap** likewise has a knee: 0 is a hard cap, above 0 an algebraic saturation
//!   P_c·u/(1 + u^(1/knee))^knee.
//! - **The truth side is separate code.** `scenarios/truth.rs` re-implements the plant with each
//!   effect in another functional form (smooth power taper, cycling HVAC, Arrhenius resistance,
//!   soft regeneration cap, elevation profile, gusting wind, a warm-up from a lumped coolant heated
//!   by 30 % of the fuel's heat and cooled by the air — also while the engine is off — with extra
//!   fuel in the square of its deficit, drifting current sensor), plus two effects no library term
//!   has the form of, whose right answer is `unexplained`: a coulombic efficiency below 1 only while
//!   charging, and a resistance that rises only while charging. Logs carry white plus first-order
//!   coloured noise and quantisation; the logged machine torques are requests before the pack's
//!   limits, the brake is the driver's command before blending, grade and HVAC are not logged. The
//!   thesis's case uses the given vehicle without its calibration (SoC_min 15 %, fuel gain 1) as
//!   the model, written to `thesis-model-vehicle/`. Warm-up cases start a few per cent of SoC above
//!   the charge-sustaining target, so the engine starts cold after minutes of electric driving.
//! - **The logger** (`scenarios/logger.rs`, `--logger`, the manifest's `logger` and
//!   `logger_truth`). `ideal` is the identity (the truth at each tick; it draws nothing, so an ideal
//!   case is the recording the generator made before it had a logger wherever the truth did not
//!   change). `typical` and `harsh` run the truth at a tenth of the tick and log it as a vehicle
//!   does: CAN channels with latencies of tens (typical) to hundreds (harsh) of milliseconds,
//!   averaged over the tick (typical) or the last frame (harsh, aliasing); the fuel rate polled
//!   every 1 s (2 s) from an ECU estimate lagging 1.2 s (2 s) through a dongle with its own clock
//!   (offset up to 0.5 s (1 s), drift up to 100 (500) ppm); in harsh the battery signals and the
//!   speed on devices with their own drifting clocks, SoC every 5 s, lost frames (1 %) and rows
//!   (0.3 %, filled by interpolation as `--resample` does) and coarser quanta. One case through the
//!   three loggers has one truth.
//! - **What the windows mean.** For a named effect, its windows are where the fitted term changes its
//!   channel, sample by sample, by more than half that channel's noise scale (on the speed channel:
//!   one step's speed change, since the noise scale is per step too). The truth side writes, beside
//!   each recording, `*.truth.csv`: per sample, how much each hidden effect moves what it touches
//!   first (A of battery current, g/s of fuel, m/s of one step's speed change); `suite` thresholds
//!   it at the same half noise scale, so both sides share one yardstick. The manifest's
//!   `truth_windows` are the same magnitudes at half the *sensor's* white noise (effects that act
//!   all the time: the whole recording; the charge-only effects: where the pack charges); the suite
//!   prints the IoU against those too. Grade maps are distance-indexed and zero beyond the fitted
//!   distance, so they validate only along the same road.
//! - **Vehicles.** Any vehicle file diagnoses and generates: `campaigns/vehicles/compact-phev.yaml`
//!   (a made-up compact PHEV with other maps and limits: an LFP-like flat OCV over 104 cells, a
//!   2.0 L engine's map, other loss maps, currents and EMS thresholds) is a test vehicle of the
//!   diagnosis beside the built-in van.

pub mod compare;
pub mod fit;
pub mod library;
pub mod locate;
pub mod model;
pub mod recording;
pub mod regime;
pub mod report;
pub mod scenarios;
pub mod select;
pub mod sensor;
pub mod sparse;
pub mod suite;

// The crates below, under the names their modules had in `shared` (`crate::vehicle::...`).
use phevlab_model::{cycle, files, route, sim, vehicle};
use phevlab_plot as svg;
use phevlab_protocol as protocol;
use phevlab_protocol::units;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use fit::Set;
use model::{Channel, Channels, OpenLoop, Terms};
use recording::Recording;
use select::Tried;

use crate::protocol::diagnosis::{
    CandidateResult, Combination, DiagnosisReport, Effect, Located, Mismatch, Parameter,
    SignalMetrics, TableRow,
};
use crate::vehicle::Vehicle;

/// Why a diagnosis could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    #[error("no calibration recording given")]
    NoCalibration,
    #[error(transparent)]
    Recording(#[from] recording::RecordingError),
    #[error(
        "{file}: time step {dt_s:.4} s differs from the first calibration recording's {first_s:.4} s (every recording of one diagnosis must share a step: resample them onto one grid first)"
    )]
    StepMismatch {
        file: String,
        dt_s: f64,
        first_s: f64,
    },
    /// One file given both to calibrate and to validate.
    #[error("{file} is given both to --calibrate and to --validate; held-out recordings must be other drives (or leave --validate out to hold out the last calibration recording, or a single one's second half)")]
    HeldOutIsCalibration { file: String },
    #[error("{file}: {samples} samples is too short to hold its second half out (each half needs {min}); give held-out recordings with --validate")]
    TooShortToSplit {
        file: String,
        samples: usize,
        min: usize,
    },
}

/// The channel each candidate acts on first (for its windows).
pub fn primary_channel(id: &str) -> Channel {
    match id {
        "fuel_map_scale" | "engine_warmup" => Channel::Fuel,
        "capacity_fade" => Channel::Soc,
        "resistance_scale" | "resistance_temperature" | "ocv_offset" => Channel::Voltage,
        "road_grade" | "mass_error" | "road_load_error" => Channel::Speed,
        _ => Channel::Current,
    }
}

/// A finished diagnosis: the report and what the figures need.
#[derive(Debug, Clone)]
pub struct Diagnosis {
    pub report: DiagnosisReport,
    pub cal: Vec<Recording>,
    pub val: Vec<Recording>,
    /// Open-loop replays before/after per recording (calibration then validation).
    pub open_before: Vec<OpenLoop>,
    pub open_after: Vec<OpenLoop>,
    /// Component replays before/after per recording (calibration then validation).
    pub comp_before: Vec<Channels>,
    pub comp_after: Vec<Channels>,
}

fn split_halves(r: &Recording) -> (Recording, Recording) {
    let n = r.len();
    let h = n / 2;
    let part = |a: usize, b: usize, tag: &str| {
        let s = |v: &Vec<f64>| v[a..b].to_vec();
        let o = |v: &Option<Vec<f64>>| v.as_ref().map(|v| v[a..b].to_vec());
        Recording {
            name: format!("{} ({tag})", r.name),
            dt_s: r.dt_s,
            time_s: s(&r.time_s),
            speed_mps: s(&r.speed_mps),
            engine_radps: s(&r.engine_radps),
            mga_torque_nm: s(&r.mga_torque_nm),
            mgb_torque_nm: s(&r.mgb_torque_nm),
            brake_n: s(&r.brake_n),
            aux_w: s(&r.aux_w),
            soc: s(&r.soc),
            current_a: s(&r.current_a),
            voltage_v: s(&r.voltage_v),
            fuel_gps: s(&r.fuel_gps),
            grade_rad: o(&r.grade_rad),
            mga_power_w: o(&r.mga_power_w),
            mgb_power_w: o(&r.mgb_power_w),
            mga_radps: o(&r.mga_radps),
            mgb_radps: o(&r.mgb_radps),
            engine_torque_nm: o(&r.engine_torque_nm),
            output_torque_nm: o(&r.output_torque_nm),
            temp_c: o(&r.temp_c),
            ignored_columns: r.ignored_columns.clone(),
        }
    };
    (part(0, h, "first half"), part(h, n, "second half"))
}

/// The parameters in `range` of a fit, with the held-out refit `refit` (same spec) widening
/// each identified interval to include it.
fn parameters(t: &Tried, range: (usize, usize), refit: Option<&[f64]>) -> Vec<Parameter> {
    let f = &t.fit;
    (range.0..range.1)
        .map(|i| {
            let (x, hw) = (f.x[i], f.half_width[i]);
            let other = refit.map(|r| r[i]);
            let (lo, hi) = other.map_or((x - hw, x + hw), |o| ((x - hw).min(o), (x + hw).max(o)));
            Parameter {
                name: f.spec.names[i].clone(),
                unit: f.spec.units[i].clone(),
                value: x,
                ci_low: f.identified[i].then_some(lo),
                ci_high: f.identified[i].then_some(hi),
                identified: f.identified[i],
                noise_half_width: hw,
                held_out_value: other,
            }
        })
        .collect()
}

/// The accepted model's terms refitted on the held-out recordings, from the calibration fit:
/// how far the estimate moves between drives bounds what a form the candidate only
/// approximates does to it.
fn held_out_refit(vehicle: &Vehicle, val: &Set, t: &Tried, sigma: &[f64; 5]) -> Option<Vec<f64>> {
    if t.fit.spec.candidates.iter().any(|c| c.profile) || val.recs.is_empty() {
        return None;
    }
    let base = Terms::nominal(vehicle);
    let f = fit::fit(
        vehicle,
        val,
        &base,
        t.fit.spec.clone(),
        sigma,
        Some(&t.fit.x),
    );
    f.x.iter().all(|v| v.is_finite()).then_some(f.x)
}

/// Per recording of `sets`: where `with` changes channel `ch` from `without` by more than half
/// its noise scale, sample by sample (the difference is noiseless, so no smoothing, which would
/// widen every window by half its span).
fn term_windows(
    vehicle: &Vehicle,
    sets: &[&Set],
    without: &Terms,
    with: &Terms,
    ch: Channel,
    sigma: &[f64; 5],
) -> BTreeMap<String, Vec<[f64; 2]>> {
    let mut windows = BTreeMap::new();
    for set in sets {
        for (i, (r, p)) in set.recs.iter().enumerate() {
            let (mut a, mut b) = (Channels::default(), Channels::default());
            set.replay_into(vehicle, i, with, &mut a);
            set.replay_into(vehicle, i, without, &mut b);
            let mut d: Vec<f64> = a
                .get(ch)
                .iter()
                .zip(b.get(ch))
                .map(|(x, y)| x - y)
                .collect();
            if ch == Channel::Speed {
                // The speed channel integrates forces between re-anchors; the term acts where
                // it changes one step's speed change (the noise scale is per step too).
                d = model::speed_steps(&d, &p.speed_anchor);
            }
            let flag: Vec<bool> = d
                .iter()
                .map(|x| x.abs() > 0.5 * sigma[ch.index()])
                .collect();
            windows.insert(r.name.clone(), compare::windows_of(&r.time_s, &flag));
        }
    }
    windows
}

/// The held-out windowed totals before/after, RMS per window, for the rate channels a term moved.
fn cumulative_map(h: &fit::HeldOut) -> BTreeMap<String, [f64; 2]> {
    let windows = h.windows as f64;
    fit::CUMULATIVE_CHANNELS
        .iter()
        .filter(|&&c| {
            let c = c.index();
            (h.cumulative_before[c] - h.cumulative_after[c]).abs()
                > 1e-12 * h.cumulative_before[c].max(1e-300)
        })
        .map(|&c| {
            let name = if c == Channel::Fuel {
                "fuel_g"
            } else {
                "charge_as"
            };
            let c = c.index();
            (
                name.to_owned(),
                [
                    (h.cumulative_before[c] / windows).sqrt(),
                    (h.cumulative_after[c] / windows).sqrt(),
                ],
            )
        })
        .collect()
}

fn rmse_map(before: &fit::ChannelStats, after: &fit::ChannelStats) -> BTreeMap<String, [f64; 2]> {
    Channel::ALL
        .into_iter()
        .filter(|c| {
            let c = c.index();
            (before.ssr[c] - after.ssr[c]).abs() > 1e-12 * before.ssr[c].max(1e-300)
        })
        .map(|c| (c.name().to_owned(), [before.rmse(c), after.rmse(c)]))
        .collect()
}

/// Reads the calibration recordings `calibrate` and the held-out recordings `validate` (a file
/// given to both is refused: a held-out test on the data it was fitted on proves nothing),
/// calling `on_read` after each file is read (its `ignored_columns` deserve a warning). With
/// `resample`, recordings with gaps or uneven steps are interpolated onto a uniform grid.
pub fn read_recordings(
    calibrate: &[std::path::PathBuf],
    validate: &[std::path::PathBuf],
    resample: bool,
    mut on_read: impl FnMut(&std::path::Path, &Recording),
) -> Result<(Vec<Recording>, Vec<Recording>), DiagnoseError> {
    for v in validate {
        let same = |c: &&std::path::PathBuf| match (c.canonicalize(), v.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => *c == v,
        };
        if let Some(c) = calibrate.iter().find(same) {
            return Err(DiagnoseError::HeldOutIsCalibration {
                file: c.display().to_string(),
            });
        }
    }
    let mut read_all = |paths: &[std::path::PathBuf]| -> Result<Vec<Recording>, DiagnoseError> {
        paths
            .iter()
            .map(|p| {
                let r = Recording::from_file(p, resample)?;
                on_read(p, &r);
                Ok(r)
            })
            .collect()
    };
    let cal = read_all(calibrate)?;
    let val = read_all(validate)?;
    Ok((cal, val))
}

/// Diagnoses `cal` (and `val` as held-out recordings; without them, the last calibration
/// recording, or the second half of a single one, is held out).
pub fn run(
    vehicle: &Vehicle,
    cal_in: Vec<Recording>,
    val_in: Vec<Recording>,
) -> Result<Diagnosis, DiagnoseError> {
    let t0 = std::time::Instant::now();
    let Some(first) = cal_in.first() else {
        return Err(DiagnoseError::NoCalibration);
    };
    let dt = first.dt_s;
    for r in cal_in.iter().chain(&val_in) {
        if (r.dt_s - dt).abs() > 1e-9 * dt {
            return Err(DiagnoseError::StepMismatch {
                file: r.name.clone(),
                dt_s: r.dt_s,
                first_s: dt,
            });
        }
    }
    let (cal_v, val_v, held_out) = if !val_in.is_empty() {
        (cal_in, val_in, "validation recordings")
    } else if cal_in.len() >= 2 {
        let mut c = cal_in;
        let v = c.pop().map(|r| vec![r]).unwrap_or_default();
        (c, v, "the last calibration recording held out")
    } else {
        let n = cal_in[0].len();
        if n / 2 < recording::MIN_SAMPLES {
            return Err(DiagnoseError::TooShortToSplit {
                file: cal_in[0].name.clone(),
                samples: n,
                min: recording::MIN_SAMPLES,
            });
        }
        let (a, b) = split_halves(&cal_in[0]);
        (
            vec![a],
            vec![b],
            "the recording's second half held out, its first half fitted",
        )
    };
    // The sensors first: every comparison below goes through them.
    let sensors = sensor::fit(vehicle, &cal_v, &val_v);
    // The same sensors a tenth of a tick either way: what the log resolves poorly.
    let shifted: Vec<sensor::Fitted> = [-1.0, 1.0]
        .iter()
        .filter_map(|s| sensors.shifted(&cal_v, &val_v, s * select::TIMING_SHIFT_TICKS * dt))
        .collect();
    let shifted_sets: Vec<(Set, Set)> = shifted
        .iter()
        .map(|f| {
            (
                Set::with_input_speeds(vehicle, &cal_v, &f.cal).observed(f.cal_obs.clone()),
                Set::with_input_speeds(vehicle, &val_v, &f.val).observed(f.val_obs.clone()),
            )
        })
        .collect();
    let cal = Set::with_input_speeds(vehicle, &cal_v, &sensors.cal).observed(sensors.cal_obs);
    let val = Set::with_input_speeds(vehicle, &val_v, &sensors.val).observed(sensors.val_obs);
    let sel = select::select(vehicle, &cal, &val, &shifted_sets);
    // The speed channel's sensor models refitted with the accepted terms, where that changed
    // them: everything below compares through those.
    let (cal, val) = match &sel.refit_obs {
        Some((c, v)) => (cal.observed(c.clone()), val.observed(v.clone())),
        None => (cal, val),
    };
    let sensor_models: Vec<crate::protocol::diagnosis::SensorModel> = cal_v
        .iter()
        .zip(&cal.obs)
        .chain(val_v.iter().zip(&val.obs))
        .flat_map(|(r, o)| o.report(&r.name))
        .collect();
    let base = Terms::nominal(vehicle);
    let after_terms = sel.terms.clone();
    let cb = fit::replay(vehicle, &cal, &base);
    let ca = fit::replay(vehicle, &cal, &after_terms);
    let vb = fit::replay(vehicle, &val, &base);
    let va = fit::replay(vehicle, &val, &after_terms);
    let sigma = sel.sigma;

    // Accepted effects.
    let mut effects = Vec::new();
    let mut prev_terms = base.clone();
    let all: Vec<(&Recording, &model::Prepared, &Channels, &Channels)> = cal
        .recs
        .iter()
        .zip(cb.iter().zip(&ca))
        .chain(val.recs.iter().zip(vb.iter().zip(&va)))
        .map(|((r, p), (b, a))| (*r, p, b, a))
        .collect();
    // The final model (the single, or the pair's joint fit) refitted on held-out data.
    let refit = sel
        .accepted
        .last()
        .and_then(|t| held_out_refit(vehicle, &val, t, &sel.sigma));
    for (i, t) in sel.accepted.iter().enumerate() {
        let c = t.fit.spec.candidates[i.min(t.fit.spec.candidates.len() - 1)];
        let range = t.fit.spec.ranges[i.min(t.fit.spec.ranges.len() - 1)];
        let ch = primary_channel(c.id);
        // Where this term changes its channel (a noiseless difference) by more than half the
        // channel's noise scale.
        let windows = term_windows(
            vehicle,
            &[&cal, &val],
            &prev_terms,
            &t.fit.terms,
            ch,
            &sigma,
        );
        let combos = t
            .fit
            .combinations
            .iter()
            .map(|(coef, value, hw)| Combination {
                coefficients: coef
                    .iter()
                    .enumerate()
                    .map(|(j, c)| (t.fit.spec.names[j].clone(), *c))
                    .collect(),
                value: *value,
                half_width: *hw,
            })
            .collect();
        // Before and after this term: the model with the terms named before it, then with it.
        let cal_before = fit::stats(&cal, &fit::replay(vehicle, &cal, &prev_terms));
        let val_before = fit::stats(&val, &fit::replay(vehicle, &val, &prev_terms));
        effects.push(Effect {
            name: c.id.to_owned(),
            description: c.description.to_owned(),
            // With a pair accepted, both terms' values come from the joint fit.
            parameters: match sel.accepted.last() {
                Some(pair) if sel.accepted.len() == 2 => {
                    parameters(pair, pair.fit.spec.ranges[i], refit.as_deref())
                }
                _ => parameters(t, range, refit.as_deref()),
            },
            combinations: combos,
            rmse_calibration: rmse_map(&cal_before, &t.fit.cal_after),
            rmse_validation: rmse_map(&val_before, &t.held_out.after),
            held_out_lr: t.held_out.lr,
            held_out_threshold: t.held_out.threshold,
            held_out_gain: t.held_out.gain,
            windows,
            channel: ch.name().to_owned(),
            cumulative_validation: cumulative_map(&t.held_out),
            regime_checks: t.regime.clone(),
        });
        prev_terms = t.fit.terms.clone();
    }

    // Every single candidate.
    let candidates = sel
        .singles
        .iter()
        .map(|(c, t, note)| match t {
            Some(t) => CandidateResult {
                name: c.id.to_owned(),
                parameters: parameters(t, t.fit.spec.ranges[0], None),
                calibration_gain: t.calibration_gain(&sigma),
                held_out_lr: t.held_out.lr,
                held_out_threshold: t.held_out.threshold,
                held_out_gain: t.held_out.gain,
                accepted: sel
                    .accepted
                    .iter()
                    .any(|a| a.fit.spec.candidates.iter().any(|x| x.id == c.id)),
                note: match (t.held_out.accepted, select::doubt(t, &sigma)) {
                    (true, None) => match sel.rejected.iter().find(|r| r.0.id == c.id) {
                        Some((_, why, _)) => format!(
                            "passes the held-out test, but fails a regime test: {why}"
                        ),
                        None if sel.fragile.iter().any(|f| f.0.id == c.id) => format!(
                            "passes the held-out and regime tests, but {}",
                            sel.fragile.iter().find(|f| f.0.id == c.id).map_or("", |f| f.1.as_str())
                        ),
                        None if sel.withheld.iter().any(|w| w.fit.spec.candidates.iter().any(|x| x.id == c.id)) => {
                            "passes every test, but is withheld: a term that fails its regime tests explains more of the mismatch".into()
                        }
                        None => "passes the held-out test alone".into(),
                    },
                    (true, Some(why)) => format!("passes the held-out test, but {why}"),
                    (false, _) if t.held_out.lr > t.held_out.threshold => format!(
                        "fails the held-out test: its likelihood ratio passes, but it cuts no channel's held-out sum of squares by {:.0} % (best {:.1} %)",
                        fit::MIN_HELD_OUT_GAIN * 100.0,
                        t.held_out.gain * 100.0
                    ),
                    (false, _) => "fails the held-out test: likelihood ratio below the threshold".into(),
                },
                regime_checks: sel
                    .rejected
                    .iter()
                    .find(|r| r.0.id == c.id && r.2.fit.spec.candidates.len() == 1)
                    .map(|r| r.2.regime.clone())
                    .or_else(|| {
                        sel.accepted
                            .iter()
                            .chain(&sel.withheld)
                            .find(|a| a.fit.spec.candidates.len() == 1 && a.fit.spec.candidates[0].id == c.id)
                            .map(|a| a.regime.clone())
                    })
                    .unwrap_or_default(),
            },
            None => CandidateResult {
                name: c.id.to_owned(),
                parameters: Vec::new(),
                calibration_gain: 0.0,
                held_out_lr: 0.0,
                held_out_threshold: 0.0,
                held_out_gain: 0.0,
                accepted: false,
                note: note.clone(),
                regime_checks: Vec::new(),
            },
        })
        .collect();

    // Residual hints on what the accepted model leaves.
    let hints: Vec<_> = Channel::ALL
        .iter()
        .map(|&c| sparse::hint(&cal, &ca, &val, &va, c, &sigma))
        .collect();
    let (verdict, verdict_reason) = if !effects.is_empty() {
        (
            "explained",
            format!(
                "{} passed the held-out, totals and regime tests",
                effects
                    .iter()
                    .map(|e| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(" and ")
            ),
        )
    } else if let Some((c, why, _)) = sel.outside.map(|i| &sel.rejected[i]) {
        let withheld: Vec<&str> = sel
            .withheld
            .iter()
            .flat_map(|t| t.fit.spec.candidates.iter().map(|c| c.id))
            .collect();
        (
            "unexplained",
            format!(
                "{} passes the held-out test but not its regime tests ({why}): the physics is real but has no library term's form{}",
                c.id,
                if withheld.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; {} passed too but explains less of it and is not named",
                        withheld.join(" and ")
                    )
                }
            ),
        )
    } else if let Some(h) = hints.iter().find(|h| h.significant) {
        (
            "unexplained",
            format!(
                "no library term passes, but the {} residual is predictable on held-out data (see the residual hint)",
                h.signal
            ),
        )
    } else {
        (
            "no_mismatch",
            "no library term passes the held-out test and no residual is predictable on held-out data".to_owned(),
        )
    };

    // Where a term rejected by its regime tests acts: where the unexplained physics shows.
    let (rejected_windows, rejected_channel) = match sel.outside.map(|i| &sel.rejected[i]) {
        Some((c, _, t)) if effects.is_empty() => {
            let ch = primary_channel(c.id);
            (
                term_windows(vehicle, &[&cal, &val], &base, &t.fit.terms, ch, &sigma),
                ch.name().to_owned(),
            )
        }
        _ => (BTreeMap::new(), String::new()),
    };

    // Open loop, before and after.
    let recs: Vec<&Recording> = cal_v.iter().chain(&val_v).collect();
    let open_before: Vec<OpenLoop> = recs
        .iter()
        .map(|r| model::open_loop(vehicle, r, &base))
        .collect();
    let open_after: Vec<OpenLoop> = recs
        .iter()
        .map(|r| model::open_loop(vehicle, r, &after_terms))
        .collect();

    // Mismatches: where the accepted terms act, or where a significant hint predicts the residual.
    let mut mismatches = Vec::new();
    for (idx, (r, p, b, _)) in all.iter().enumerate() {
        let accel: Vec<f64> = (0..p.n)
            .map(|k| {
                if k + 1 < p.n {
                    (r.speed_mps[k + 1] - r.speed_mps[k]) / p.dt_s
                } else {
                    0.0
                }
            })
            .collect();
        let braking: Vec<bool> = r.brake_n.iter().map(|b| *b > 0.0).collect();
        let on: Vec<bool> = p.engine_radps.iter().map(|e| *e > 0.0).collect();
        let iv: Vec<f64> = r
            .current_a
            .iter()
            .zip(&r.voltage_v)
            .map(|(i, v)| i * v)
            .collect();
        let mut push = |signal: &str, windows: Vec<[f64; 2]>| {
            if windows.is_empty() {
                return;
            }
            let inside: Vec<bool> = r
                .time_s
                .iter()
                .map(|t| windows.iter().any(|w| *t >= w[0] && *t < w[1]))
                .collect();
            mismatches.push(Mismatch {
                signal: signal.to_owned(),
                recording: r.name.clone(),
                conditions: compare::conditions(
                    &inside,
                    &p.soc,
                    &r.speed_mps,
                    &accel,
                    &iv,
                    &braking,
                    &on,
                ),
                windows,
            });
        };
        if verdict == "explained" {
            for e in &effects {
                if let Some(w) = e.windows.get(&r.name) {
                    push(&e.channel, w.clone());
                }
            }
        } else if verdict == "unexplained" {
            if let Some(w) = rejected_windows.get(&r.name) {
                push(&rejected_channel, w.clone());
            }
            for (c, h) in Channel::ALL.into_iter().zip(hints.iter()) {
                if h.significant {
                    let resid: Vec<f64> = model::recorded(r, c)
                        .iter()
                        .zip(b.get(c))
                        .map(|(d, m)| d - m)
                        .collect();
                    push(
                        c.name(),
                        compare::departures(&r.time_s, &resid, 3.0 * sigma[c.index()]).1,
                    );
                }
            }
        }
        let _ = idx;
    }

    // Localisation on the first calibration recording with the model before any term.
    let located = if verdict == "no_mismatch" {
        Located {
            component: "none".into(),
            evidence: vec!["no held-out-significant mismatch".into()],
            trace: Vec::new(),
        }
    } else {
        let mut l = locate::walk(cal.recs[0].0, &cal.recs[0].1, &cb[0], &open_before[0]);
        if l.component == "none" {
            // The held-out test found the mismatch, but on this recording no single node stands
            // out of its noise: say so rather than "none".
            l.component = format!(
                "not localised (no recorded node departs by {}× its noise on {})",
                locate::DISAGREE_RATIO,
                cal.recs[0].0.name
            );
        }
        l
    };

    // Table 2.4 layout and per-signal metrics.
    let mut table = Vec::new();
    let mut signals = Vec::new();
    let comp_b: Vec<Channels> = cb.iter().chain(&vb).cloned().collect();
    let comp_a: Vec<Channels> = ca.iter().chain(&va).cloned().collect();
    for (i, r) in recs.iter().enumerate() {
        let role = if i < cal_v.len() {
            "calibration"
        } else {
            "validation"
        };
        let dt = r.dt_s;
        let fuel_g = r.fuel_gps.iter().sum::<f64>() * dt;
        let bat_j: f64 = r
            .current_a
            .iter()
            .zip(&r.voltage_v)
            .map(|(i, v)| i * v)
            .sum::<f64>()
            * dt;
        let lhv = vehicle.engine.fuel_lhv_jpg;
        let summary = |o: &OpenLoop| {
            let f = o.fuel_gps.iter().sum::<f64>() * dt;
            let b = o.battery_power_w.iter().sum::<f64>() * dt;
            [
                f,
                b / 3.6e6,
                (f * lhv + b) / 1e6,
                o.soc.last().copied().unwrap_or(0.0) * 100.0,
            ]
        };
        let errs = |o: &OpenLoop| {
            [
                compare::metrics(&r.soc, &o.soc).error_abs_mean_pct,
                compare::metrics(&r.current_a, &o.current_a).error_abs_mean_pct,
                compare::metrics(&r.voltage_v, &o.voltage_v).error_abs_mean_pct,
                compare::metrics(&r.fuel_gps, &o.fuel_gps).error_abs_mean_pct,
            ]
        };
        let distance: f64 = r.speed_mps.iter().sum::<f64>() * dt;
        table.push(TableRow {
            recording: r.name.clone(),
            role: role.into(),
            distance_m: distance,
            travel_time_s: r.len() as f64 * dt,
            fuel_g,
            battery_kwh: bat_j / 3.6e6,
            total_mj: (fuel_g * lhv + bat_j) / 1e6,
            final_soc_pct: r.soc.last().copied().unwrap_or(0.0) * 100.0,
            model_before: summary(&open_before[i]),
            model_after: summary(&open_after[i]),
            error_before: errs(&open_before[i]),
            error_after: errs(&open_after[i]),
        });
        let ol = |o: &OpenLoop, c: usize| -> Vec<f64> {
            match c {
                0 => o.soc.clone(),
                1 => o.current_a.clone(),
                2 => o.voltage_v.clone(),
                3 => o.fuel_gps.clone(),
                _ => o.speed_mps.clone(),
            }
        };
        let data = [
            &r.soc,
            &r.current_a,
            &r.voltage_v,
            &r.fuel_gps,
            &r.speed_mps,
        ];
        for (c, name) in ["soc", "current", "voltage", "fuel", "speed"]
            .iter()
            .enumerate()
        {
            signals.push(SignalMetrics {
                recording: r.name.clone(),
                signal: (*name).to_owned(),
                replay: "open_loop".into(),
                before: compare::metrics(data[c], &ol(&open_before[i], c)),
                after: compare::metrics(data[c], &ol(&open_after[i], c)),
            });
        }
        for c in Channel::ALL {
            signals.push(SignalMetrics {
                recording: r.name.clone(),
                signal: c.name().to_owned(),
                replay: "component".into(),
                before: compare::metrics(model::recorded(r, c), comp_b[i].get(c)),
                after: compare::metrics(model::recorded(r, c), comp_a[i].get(c)),
            });
        }
    }

    let report = DiagnosisReport {
        vehicle: vehicle.name.clone(),
        calibrate: cal_v.iter().map(|r| r.name.clone()).collect(),
        validate: val_v.iter().map(|r| r.name.clone()).collect(),
        held_out: held_out.to_owned(),
        verdict: verdict.to_owned(),
        mismatches,
        located,
        effects,
        candidates,
        residual_hints: hints,
        table,
        signals,
        noise_scale: Channel::ALL
            .iter()
            .zip(sigma)
            .map(|(c, s)| (c.name().to_owned(), s))
            .collect(),
        elapsed_s: t0.elapsed().as_secs_f64(),
        sensors: sensor_models,
        verdict_reason,
    };
    Ok(Diagnosis {
        report,
        cal: cal_v.clone(),
        val: val_v.clone(),
        open_before,
        open_after,
        comp_before: comp_b,
        comp_after: comp_a,
    })
}
