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
mod stages;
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

use crate::protocol::diagnosis::{DiagnosisReport, Parameter};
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
/// recording, or the second half of a single one, is held out): the stages of [`stages`] in
/// order, then the report built from what they found.
pub fn run(
    vehicle: &Vehicle,
    cal_in: Vec<Recording>,
    val_in: Vec<Recording>,
) -> Result<Diagnosis, DiagnoseError> {
    let t0 = std::time::Instant::now();
    let held = stages::hold_out(cal_in, val_in)?;
    let f = stages::fit_and_select(vehicle, &held);
    let effects = stages::accepted_effects(vehicle, &f);
    let candidates = stages::candidate_results(&f);
    let hints = stages::residual_hints(&f);
    let (verdict, verdict_reason) = stages::verdict(&f, &effects, &hints);
    let rejected = stages::rejected_windows(vehicle, &f, &effects);
    let (open_before, open_after) = stages::open_loops(vehicle, &held, &f);
    let mismatches = stages::mismatches(&f, verdict, &effects, &rejected, &hints);
    let located = stages::located(&f, verdict, &open_before);
    let (table, signals, comp_b, comp_a) =
        stages::tables(vehicle, &held, &f, &open_before, &open_after);
    let report = DiagnosisReport {
        vehicle: vehicle.name.clone(),
        calibrate: held.cal.iter().map(|r| r.name.clone()).collect(),
        validate: held.val.iter().map(|r| r.name.clone()).collect(),
        held_out: held.label.to_owned(),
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
            .zip(f.sigma)
            .map(|(c, s)| (c.name().to_owned(), s))
            .collect(),
        elapsed_s: t0.elapsed().as_secs_f64(),
        sensors: f.sensor_models.clone(),
        verdict_reason,
    };
    drop(f);
    Ok(Diagnosis {
        report,
        cal: held.cal,
        val: held.val,
        open_before,
        open_after,
        comp_before: comp_b,
        comp_after: comp_a,
    })
}
