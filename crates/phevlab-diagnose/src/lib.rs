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
