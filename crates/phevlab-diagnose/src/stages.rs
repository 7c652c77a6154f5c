//! The stages of [`crate::run`], in order: hold out what the fit is judged on; fit the
//! sensors and select the terms; then read off the accepted effects, every candidate, the
//! residual hints, the verdict, where the mismatch shows and where it is located, and the table
//! of Table 2.4 with the per-signal metrics (the report's builder). Each stage is a function of
//! what the stages before it produced, so each can be read, and changed, alone.

use std::collections::BTreeMap;

use super::fit::{self, Set};
use super::model::{self, Channel, Channels, OpenLoop, Terms};
use super::recording::{self, Recording};
use super::select::{self, Selection};
use super::{
    compare, cumulative_map, held_out_refit, locate, parameters, primary_channel, rmse_map, sensor,
    sparse, split_halves, term_windows, DiagnoseError,
};
use crate::protocol::diagnosis::{
    CandidateResult, Combination, Effect, Located, Mismatch, ResidualHint, SensorModel,
    SignalMetrics, TableRow,
};
use crate::vehicle::Vehicle;

/// The recordings fitted and those held out, and how the held-out ones were chosen.
pub(crate) struct HoldOut {
    pub cal: Vec<Recording>,
    pub val: Vec<Recording>,
    pub label: &'static str,
}

/// Checks every recording shares one step, and holds out the validation recordings, or the last
/// calibration recording, or a single recording's second half.
pub(crate) fn hold_out(
    cal_in: Vec<Recording>,
    val_in: Vec<Recording>,
) -> Result<HoldOut, DiagnoseError> {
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
    Ok(HoldOut {
        cal: cal_v,
        val: val_v,
        label: held_out,
    })
}

/// What every later stage reads: the sets compared through their fitted sensors, the selection,
/// the replays before (`cb`, `vb`) and after (`ca`, `va`) the accepted terms, the noise scale.
pub(crate) struct Fitted<'a> {
    pub cal: Set<'a>,
    pub val: Set<'a>,
    pub sel: Selection,
    pub sensor_models: Vec<SensorModel>,
    pub base: Terms,
    pub after_terms: Terms,
    pub cb: Vec<Channels>,
    pub ca: Vec<Channels>,
    pub vb: Vec<Channels>,
    pub va: Vec<Channels>,
    pub sigma: [f64; 5],
}

/// The sensors first (every comparison goes through them), then the selection of terms, then
/// the speed channel's sensors refitted with the accepted terms where that changed them.
pub(crate) fn fit_and_select<'a>(vehicle: &Vehicle, h: &'a HoldOut) -> Fitted<'a> {
    let (cal_v, val_v) = (&h.cal[..], &h.val[..]);
    let dt = cal_v.first().map_or(1.0, |r| r.dt_s);
    // The sensors first: every comparison below goes through them.
    let sensors = sensor::fit(vehicle, cal_v, val_v);
    // The same sensors a tenth of a tick either way: what the log resolves poorly.
    let shifted: Vec<sensor::Fitted> = [-1.0, 1.0]
        .iter()
        .filter_map(|s| sensors.shifted(cal_v, val_v, s * select::TIMING_SHIFT_TICKS * dt))
        .collect();
    let shifted_sets: Vec<(Set, Set)> = shifted
        .iter()
        .map(|f| {
            (
                Set::with_input_speeds(vehicle, cal_v, &f.cal).observed(f.cal_obs.clone()),
                Set::with_input_speeds(vehicle, val_v, &f.val).observed(f.val_obs.clone()),
            )
        })
        .collect();
    let cal = Set::with_input_speeds(vehicle, cal_v, &sensors.cal).observed(sensors.cal_obs);
    let val = Set::with_input_speeds(vehicle, val_v, &sensors.val).observed(sensors.val_obs);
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

    Fitted {
        cal,
        val,
        sel,
        sensor_models,
        base,
        after_terms,
        cb,
        ca,
        vb,
        va,
        sigma,
    }
}

/// Each accepted term with its parameters, intervals, windows and before/after errors.
pub(crate) fn accepted_effects(vehicle: &Vehicle, f: &Fitted) -> Vec<Effect> {
    let Fitted {
        cal,
        val,
        sel,
        base,
        sigma,
        ..
    } = f;
    let (cal, val, sigma) = (cal, val, *sigma);
    // Accepted effects.
    let mut effects = Vec::new();
    let mut prev_terms = base.clone();
    // The final model (the single, or the pair's joint fit) refitted on held-out data.
    let refit = sel
        .accepted
        .last()
        .and_then(|t| held_out_refit(vehicle, val, t, &sel.sigma));
    for (i, t) in sel.accepted.iter().enumerate() {
        let c = t.fit.spec.candidates[i.min(t.fit.spec.candidates.len() - 1)];
        let range = t.fit.spec.ranges[i.min(t.fit.spec.ranges.len() - 1)];
        let ch = primary_channel(c.id);
        // Where this term changes its channel (a noiseless difference) by more than half the
        // channel's noise scale.
        let windows = term_windows(vehicle, &[cal, val], &prev_terms, &t.fit.terms, ch, &sigma);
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
        let cal_before = fit::stats(cal, &fit::replay(vehicle, cal, &prev_terms));
        let val_before = fit::stats(val, &fit::replay(vehicle, val, &prev_terms));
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

    effects
}

/// Every single candidate, with what its tests said.
pub(crate) fn candidate_results(f: &Fitted) -> Vec<CandidateResult> {
    let Fitted { sel, sigma, .. } = f;
    let sigma = *sigma;
    // Every single candidate.
    sel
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
        .collect()
}

/// Residual hints on what the accepted model leaves, per channel.
pub(crate) fn residual_hints(f: &Fitted) -> Vec<ResidualHint> {
    let Fitted {
        cal,
        val,
        ca,
        va,
        sigma,
        ..
    } = f;
    let (cal, val, sigma) = (cal, val, *sigma);
    // Residual hints on what the accepted model leaves.
    Channel::ALL
        .iter()
        .map(|&c| sparse::hint(cal, ca, val, va, c, &sigma))
        .collect()
}

/// The verdict and why.
pub(crate) fn verdict(
    f: &Fitted,
    effects: &[Effect],
    hints: &[ResidualHint],
) -> (&'static str, String) {
    let sel = &f.sel;
    if !effects.is_empty() {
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
    }
}

/// Where a term its regime tests rejected acts (where the unexplained physics shows), when
/// nothing was accepted.
pub(crate) fn rejected_windows(
    vehicle: &Vehicle,
    f: &Fitted,
    effects: &[Effect],
) -> (BTreeMap<String, Vec<[f64; 2]>>, String) {
    let Fitted {
        cal,
        val,
        sel,
        base,
        sigma,
        ..
    } = f;
    let (cal, val, sigma) = (cal, val, *sigma);
    // Where a term rejected by its regime tests acts: where the unexplained physics shows.
    match sel.outside.map(|i| &sel.rejected[i]) {
        Some((c, _, t)) if effects.is_empty() => {
            let ch = primary_channel(c.id);
            (
                term_windows(vehicle, &[cal, val], base, &t.fit.terms, ch, &sigma),
                ch.name().to_owned(),
            )
        }
        _ => (BTreeMap::new(), String::new()),
    }
}

/// The open-loop replays of every recording (calibration then validation), before and after.
pub(crate) fn open_loops(
    vehicle: &Vehicle,
    h: &HoldOut,
    f: &Fitted,
) -> (Vec<OpenLoop>, Vec<OpenLoop>) {
    let (cal_v, val_v) = (&h.cal, &h.val);
    let (base, after_terms) = (&f.base, &f.after_terms);
    // Open loop, before and after.
    let recs: Vec<&Recording> = cal_v.iter().chain(val_v.iter()).collect();
    let open_before: Vec<OpenLoop> = recs
        .iter()
        .map(|r| model::open_loop(vehicle, r, base))
        .collect();
    let open_after: Vec<OpenLoop> = recs
        .iter()
        .map(|r| model::open_loop(vehicle, r, after_terms))
        .collect();

    (open_before, open_after)
}

/// Where the mismatch shows: where the accepted terms act, or where a significant hint
/// predicts the residual.
pub(crate) fn mismatches(
    f: &Fitted,
    verdict: &str,
    effects: &[Effect],
    rejected: &(BTreeMap<String, Vec<[f64; 2]>>, String),
    hints: &[ResidualHint],
) -> Vec<Mismatch> {
    let Fitted {
        cal,
        val,
        cb,
        ca,
        vb,
        va,
        sigma,
        ..
    } = f;
    let sigma = *sigma;
    let (rejected_windows, rejected_channel) = (&rejected.0, &rejected.1);
    let all: Vec<(&Recording, &model::Prepared, &Channels, &Channels)> = cal
        .recs
        .iter()
        .zip(cb.iter().zip(ca.iter()))
        .chain(val.recs.iter().zip(vb.iter().zip(va.iter())))
        .map(|((r, p), (b, a))| (*r, p, b, a))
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
            for e in effects {
                if let Some(w) = e.windows.get(&r.name) {
                    push(&e.channel, w.clone());
                }
            }
        } else if verdict == "unexplained" {
            if let Some(w) = rejected_windows.get(&r.name) {
                push(rejected_channel, w.clone());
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

    mismatches
}

/// Localisation on the first calibration recording with the model before any term.
pub(crate) fn located(f: &Fitted, verdict: &str, open_before: &[OpenLoop]) -> Located {
    let (cal, cb) = (&f.cal, &f.cb);
    // Localisation on the first calibration recording with the model before any term.
    if verdict == "no_mismatch" {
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
    }
}

/// The report's tables: Table 2.4's layout per recording and the per-signal metrics, and the
/// component replays before and after (calibration then validation) the figures draw.
pub(crate) fn tables(
    vehicle: &Vehicle,
    h: &HoldOut,
    f: &Fitted,
    open_before: &[OpenLoop],
    open_after: &[OpenLoop],
) -> (
    Vec<TableRow>,
    Vec<SignalMetrics>,
    Vec<Channels>,
    Vec<Channels>,
) {
    let (cal_v, val_v) = (&h.cal, &h.val);
    let (cb, ca, vb, va) = (&f.cb, &f.ca, &f.vb, &f.va);
    let recs: Vec<&Recording> = cal_v.iter().chain(val_v.iter()).collect();
    // Table 2.4 layout and per-signal metrics.
    let mut table = Vec::new();
    let mut signals = Vec::new();
    let comp_b: Vec<Channels> = cb.iter().chain(vb.iter()).cloned().collect();
    let comp_a: Vec<Channels> = ca.iter().chain(va.iter()).cloned().collect();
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

    (table, signals, comp_b, comp_a)
}
