//! Naming the missing physics: every candidate fitted alone on the calibration recordings and
//! tested on held-out ones; the strongest accepted term that also holds in every operating
//! regime it acts in (see [`super::regime`]) is kept, then every other candidate is fitted
//! jointly with it and kept only if the pair beats the single on held-out data and its partner
//! passes the regime tests too.
//!
//! Guarantee: a term is named only if it passed the held-out test against the model it extends,
//! did not take the held-out totals of the rate it acts on (fuel mass, charge) away from the
//! recording, and passed its regime tests.

use super::model::Channel;
use rayon::prelude::*;

use super::fit::{self, Fit, HeldOut, Set, Spec};
use super::library::{Candidate, CANDIDATES};
use super::model::Terms;
use super::regime;
use super::sensor::Observation;
use crate::protocol::diagnosis::RegimeCheck;
use crate::vehicle::Vehicle;

/// A term that failed its regime tests is evidence of physics outside the library only where it
/// cuts a channel's held-out sum of squares by this much (as a significant residual hint must).
pub const MIN_OUTSIDE_GAIN: f64 = super::sparse::MIN_HINT_GAIN;

/// A term acting on a rate must not take the held-out windowed totals (fuel mass, charge) away
/// from the recording: beyond this fraction of what they were (or of their noise) plus their
/// noise, it fits a rate's timing (a lagging sensor moves no total), not physics.
pub const MAX_TOTALS_LOSS: f64 = 0.1;

/// One candidate's fit and held-out test.
#[derive(Debug, Clone)]
pub struct Tried {
    pub fit: Fit,
    pub held_out: HeldOut,
    pub note: String,
    /// The regime tests it passed (empty until it is tested).
    pub regime: Vec<RegimeCheck>,
}

impl Tried {
    pub fn calibration_gain(&self, sigma: &[f64; 5]) -> f64 {
        let b = self.fit.cal_before.weighted(sigma);
        if b > 0.0 {
            1.0 - self.fit.cal_after.weighted(sigma) / b
        } else {
            0.0
        }
    }
}

/// The calibration and held-out recordings' sensor models, refitted (see [`refit_with_terms`]).
pub type RefitObs = (Vec<Observation>, Vec<Observation>);

/// The outcome of selection.
#[derive(Debug, Clone)]
pub struct Selection {
    pub sigma: [f64; 5],
    pub singles: Vec<(&'static Candidate, Option<Tried>, String)>,
    /// Accepted terms in order (first: the strongest single; second: the pair's partner).
    pub accepted: Vec<Tried>,
    /// The model with every accepted term.
    pub terms: Terms,
    /// Terms that passed the held-out test and were credible but failed a regime test, with
    /// why: physics the library has no form for.
    pub rejected: Vec<(&'static Candidate, String, Tried)>,
    /// The index in `rejected` of the term that shows physics outside the library: it cuts its
    /// channel by [`MIN_OUTSIDE_GAIN`] and removes more of the held-out mismatch than any
    /// accepted term (which is then withheld: the strongest physics in the data has no library
    /// form, and naming a weaker term would say otherwise).
    pub outside: Option<usize>,
    /// Terms that passed every test but were withheld for that reason.
    pub withheld: Vec<Tried>,
    /// Terms that passed the held-out and regime tests but whose estimate rests on the sensor
    /// models' timing, with why.
    pub fragile: Vec<(&'static Candidate, String)>,
    /// The sensor models of the calibration and held-out recordings refitted with the accepted
    /// terms in the model (see [`refit_with_terms`]), where that changed them: the report
    /// compares through these.
    pub refit_obs: Option<RefitObs>,
}

/// The term of `rejected` that shows physics outside the library, against the accepted ones.
fn outside_of(
    rejected: &[(&'static Candidate, String, Tried)],
    accepted: &[Tried],
    sigma: &[f64; 5],
) -> Option<usize> {
    let strongest = rejected
        .iter()
        .enumerate()
        .filter(|(_, r)| r.2.held_out.gain >= MIN_OUTSIDE_GAIN)
        .max_by(|a, b| rank(&a.1 .2, sigma).total_cmp(&rank(&b.1 .2, sigma)))?;
    let named = accepted
        .first()
        .map_or(f64::NEG_INFINITY, |t| rank(t, sigma));
    (rank(&strongest.1 .2, sigma) > named).then_some(strongest.0)
}

/// Accepted on held-out data, material (it moves the channel it acts on by at least that
/// channel's noise scale), and no parameter pinned to its bound (a term used as a patch for
/// something else, not a physical estimate).
pub fn credible(t: &Tried, sigma: &[f64; 5]) -> bool {
    t.held_out.accepted && doubt(t, sigma).is_none()
}

/// Why a term that may pass the held-out test is still not credible, in words (None: it is):
/// it moves its own channel less than that channel's noise, it takes the held-out totals of its rate away
/// from the recording, or a parameter rests on a bound that is not the term's simpler form (a
/// term used as a patch for something else).
pub fn doubt(t: &Tried, sigma: &[f64; 5]) -> Option<String> {
    let s = &t.fit.spec;
    let last = s.candidates.last()?;
    let ch = super::primary_channel(last.id);
    if t.held_out.effect_rms[ch.index()] < sigma[ch.index()] {
        return Some(format!(
            "it moves the held-out {} by {:.3} RMS, less than that channel's noise {:.3}",
            ch.name(),
            t.held_out.effect_rms[ch.index()],
            sigma[ch.index()]
        ));
    }
    if fit::CUMULATIVE_CHANNELS.contains(&ch) {
        // RMS of a window's total before and after, and from the noise alone.
        let h = &t.held_out;
        let per = |ssq: f64| (ssq / h.windows as f64).sqrt();
        let (b, a, n) = (
            per(h.cumulative_before[ch.index()]),
            per(h.cumulative_after[ch.index()]),
            h.total_noise[ch.index()],
        );
        if a > (1.0 + MAX_TOTALS_LOSS) * b.max(n) + n {
            let (what, unit) = if ch == Channel::Fuel {
                ("fuel", "g")
            } else {
                ("charge", "A·s")
            };
            return Some(format!(
                "it takes the held-out {what} totals away from the recording (over {:.0} s windows, RMS {b:.2} → {a:.2} {unit}, noise {n:.2} {unit}): a rate's timing, not physics",
                fit::CUMULATIVE_WINDOW_S
            ));
        }
    }
    // Parameters whose bound is the term's simpler form (no regeneration cap, a hard cap, the
    // hard SoC floor): resting there is a finding, not a patch.
    let nominal_at_bound = |i: usize| {
        let w = s.hi[i] - s.lo[i];
        match s.names[i].as_str() {
            "max_charge_power" => s.hi[i] - t.fit.x[i] <= 0.005 * w,
            "taper_width" | "knee" => t.fit.x[i] - s.lo[i] <= 0.005 * w,
            _ => false,
        }
    };
    if s.candidates.iter().any(|c| c.profile) {
        return None;
    }
    (0..s.len())
        .find(|&i| {
            let w = s.hi[i] - s.lo[i];
            let inside = t.fit.x[i] - s.lo[i] > 0.005 * w && s.hi[i] - t.fit.x[i] > 0.005 * w;
            !inside && !nominal_at_bound(i)
        })
        .map(|i| {
            let bound = if t.fit.x[i] - s.lo[i] <= s.hi[i] - t.fit.x[i] {
                s.lo[i]
            } else {
                s.hi[i]
            };
            format!("{} rests on its bound {bound} {}", s.names[i], s.units[i])
        })
}

/// The regime tests of the last candidate of `t` (a single's, or a pair's partner with the first
/// term held at the joint fit). On success the checks are kept in `t`.
fn regime_test(
    vehicle: &Vehicle,
    cal: &Set,
    val: &Set,
    base: &Terms,
    t: &mut Tried,
    sigma: &[f64; 5],
) -> Option<String> {
    let f = &t.fit;
    let k = f.spec.candidates.len() - 1;
    let c = f.spec.candidates[k];
    let (a, b) = f.spec.ranges[k];
    // The model the term extends: the others at their joint fit, this one at nominal.
    let mut x0 = f.x.clone();
    x0[a..b].copy_from_slice(&f.spec.nominal(vehicle)[a..b]);
    let extended = f.spec.terms(base, &x0);
    let single = Spec::new(&[c], vehicle, cal);
    let o = regime::test(
        vehicle,
        cal,
        val,
        &extended,
        &single,
        &f.x[a..b],
        &f.terms,
        super::primary_channel(c.id),
        sigma,
    );
    t.regime = o.checks;
    o.failed
}

/// A term whose held-out effect on its channel is below this many noise scales is marginal: the
/// kind a residue of the sensor models' timing could make, so it must survive [`timing_test`].
pub const MARGINAL_EFFECT: f64 = 3.0;
/// A term's effect may move this much, as a share of itself, when every fitted sensor delay is
/// moved by [`TIMING_SHIFT_TICKS`]; beyond it, the estimate rests on the sensor model's timing.
pub const MAX_TIMING_SENSITIVITY: f64 = 0.5;
/// A timing a log resolves poorly, in ticks (a tick's mean or last value says little of when
/// within it a force acted).
pub const TIMING_SHIFT_TICKS: f64 = 0.1;

/// Whether the last candidate of `t`, where its effect is marginal, holds when the sensor models'
/// delays move by [`TIMING_SHIFT_TICKS`] either way (`shifted`: the calibration and held-out sets so shifted): refitted there, its
/// effect on its channel (on the held-out recordings, as logged) must stay within
/// [`MAX_TIMING_SENSITIVITY`] of itself. Where the sensors are the identity there is nothing to
/// shift and the test is not made.
fn timing_test(
    vehicle: &Vehicle,
    val: &Set,
    shifted: &[(Set, Set)],
    base: &Terms,
    t: &Tried,
    sigma: &[f64; 5],
) -> Option<String> {
    let f = &t.fit;
    let k = f.spec.candidates.len() - 1;
    let c = f.spec.candidates[k];
    if c.profile {
        return None;
    }
    let (a, b) = f.spec.ranges[k];
    let mut x0 = f.x.clone();
    x0[a..b].copy_from_slice(&f.spec.nominal(vehicle)[a..b]);
    let extended = f.spec.terms(base, &x0);
    let ch = super::primary_channel(c.id);
    let effect = |terms: &Terms| -> Vec<f64> {
        let (with, without) = (
            fit::replay(vehicle, val, terms),
            fit::replay(vehicle, val, &extended),
        );
        with.iter()
            .zip(&without)
            .flat_map(|(w, o)| {
                w.get(ch)
                    .iter()
                    .zip(o.get(ch))
                    .map(|(x, y)| x - y)
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let main = effect(&f.terms);
    let size = (main.iter().map(|v| v * v).sum::<f64>() / main.len().max(1) as f64).sqrt();
    // Only a marginal effect is one a timing residue could make.
    if size <= 0.0 || size >= MARGINAL_EFFECT * sigma[ch.index()] {
        return None;
    }
    let single = Spec::new(&[c], vehicle, &shifted.first()?.0);
    let mut worst: f64 = 0.0;
    for (cal_s, _) in shifted {
        let g = fit::fit(
            vehicle,
            cal_s,
            &extended,
            single.clone(),
            sigma,
            Some(&f.x[a..b]),
        );
        let moved = effect(&g.terms);
        let d = (main
            .iter()
            .zip(&moved)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            / main.len().max(1) as f64)
            .sqrt();
        worst = worst.max(d / size);
    }
    (worst > MAX_TIMING_SENSITIVITY).then(|| {
        format!(
            "its estimate rests on the sensor models' timing: refitted with every fitted delay moved by a tenth of a tick, its effect on the held-out {} moves by {:.0} % of itself (a 1 Hz log cannot tell timing within a tick)",
            ch.name(),
            worst * 100.0
        )
    })
}

/// Whether the last candidate of `t`, where it acts on the speed channel, still passes the
/// held-out test on that channel when the channel's timing is free: the model it extends and
/// the model with it are each compared through the speed channel's best delay and drift on
/// every recording (no keep threshold, see [`super::sensor::free_speed_timing`]), the term
/// refitted on the calibration recordings under its own timing. A 1 Hz log's tick means,
/// latencies and clocks leave a residue in the integrated speed shaped like the acceleration
/// (a tick's mean lags the forces by half a tick); a force term with free parameters (opposite
/// rolling and aero factors, a grade profile) can fit part of it on any drive, and the sensor
/// models' keep threshold, which protects a real mass error from a delay, leaves it in. So a
/// speed term is credited only with what timing cannot explain, at the held-out test's own χ²
/// and gain on the speed channel alone.
fn timing_alternative(
    vehicle: &Vehicle,
    cal: &Set,
    val: &Set,
    base: &Terms,
    t: &Tried,
    sigma: &[f64; 5],
    strict: bool,
) -> Option<String> {
    let f = &t.fit;
    let k = f.spec.candidates.len() - 1;
    let c = f.spec.candidates[k];
    if super::primary_channel(c.id) != Channel::Speed {
        return None;
    }
    let (a, b) = f.spec.ranges[k];
    let mut x0 = f.x.clone();
    x0[a..b].copy_from_slice(&f.spec.nominal(vehicle)[a..b]);
    let extended = f.spec.terms(base, &x0);
    fn free<'a>(vehicle: &Vehicle, set: &Set<'a>, terms: &Terms) -> Set<'a> {
        set.clone()
            .observed(super::sensor::free_speed_timing(vehicle, set, terms))
    }
    let val_before = free(vehicle, val, &extended);
    let before_out = fit::replay(vehicle, &val_before, &extended);
    let before = fit::stats(&val_before, &before_out);
    let cal_t = free(vehicle, cal, &f.terms);
    let single = Spec::new(&[c], vehicle, &cal_t);
    let dof = dof(c, &single);
    let g = fit::fit(vehicle, &cal_t, &extended, single, sigma, Some(&f.x[a..b]));
    let val_after = free(vehicle, val, &g.terms);
    let after_out = fit::replay(vehicle, &val_after, &g.terms);
    let after = fit::stats(&val_after, &after_out);
    if before.ssr[Channel::Speed.index()] <= 0.0 || after.n[Channel::Speed.index()] == 0 {
        return None;
    }
    let kappa = (after.n[Channel::Speed.index()] as f64
        / fit::n_eff(&val_after, &after_out, Channel::Speed))
    .max(1.0);
    let lr = (before.ssr[Channel::Speed.index()] - after.ssr[Channel::Speed.index()])
        / (sigma[Channel::Speed.index()] * sigma[Channel::Speed.index()] * kappa);
    let gain = 1.0 - after.ssr[Channel::Speed.index()] / before.ssr[Channel::Speed.index()];
    let (threshold, min_gain) = fit::acceptance(dof, strict);
    (lr <= threshold || gain < min_gain).then(|| {
        format!(
            "with the speed channel's timing free (a delay and drift per recording, refitted with and without it), it cuts the held-out speed by {:.1} % (Λ {lr:.1} against {threshold:.1}): the rest was the log's timing, not physics",
            gain * 100.0
        )
    })
}

/// How well an accepted candidate explains the held-out recordings, for choosing among
/// several: the drop of the noise-weighted held-out sum of squares. (The likelihood ratio also
/// divides by each residual's own autocorrelation, which favours a term that explains less
/// but leaves whiter residuals; it decides acceptance, not rank.)
fn rank(t: &Tried, sigma: &[f64; 5]) -> f64 {
    t.held_out.before.weighted(sigma) - t.held_out.after.weighted(sigma)
}

fn dof(c: &Candidate, spec: &Spec) -> usize {
    if c.profile {
        spec.len()
    } else {
        c.params.len()
    }
}

/// Selects the terms: `shifted` holds the calibration and held-out sets with every fitted sensor
/// delay moved by a quarter tick either way (empty where the sensors are the identity).
pub fn select(vehicle: &Vehicle, cal: &Set, val: &Set, shifted: &[(Set, Set)]) -> Selection {
    let base = Terms::nominal(vehicle);
    let sigma = fit::noise_scale(cal, &fit::replay(vehicle, cal, &base));
    let singles: Vec<(&'static Candidate, Option<Tried>, String)> = CANDIDATES
        .par_iter()
        .map(|c| {
            if c.needs_temperature && !(cal.has_temperature() && val.has_temperature()) {
                return (c, None, "not applicable: temp_c not recorded".to_owned());
            }
            let spec = Spec::new(&[c], vehicle, cal);
            let d = dof(c, &spec);
            let f = fit::fit(vehicle, cal, &base, spec, &sigma, None);
            let h = fit::held_out(vehicle, val, &base, &f.terms, d, &sigma, false);
            (
                c,
                Some(Tried {
                    fit: f,
                    held_out: h,
                    note: String::new(),
                    regime: Vec::new(),
                }),
                String::new(),
            )
        })
        .collect();
    // The credible singles, strongest first; the first that holds in its regimes is kept.
    let mut ranked: Vec<&Tried> = singles
        .iter()
        .filter_map(|(_, t, _)| t.as_ref())
        .filter(|t| credible(t, &sigma))
        .collect();
    ranked.sort_by(|a, b| rank(b, &sigma).total_cmp(&rank(a, &sigma)));
    let mut rejected = Vec::new();
    let mut fragile = Vec::new();
    let mut best: Option<Tried> = None;
    for t in ranked {
        let mut t = t.clone();
        match regime_test(vehicle, cal, val, &base, &mut t, &sigma) {
            None => match timing_test(vehicle, val, shifted, &base, &t, &sigma)
                .or_else(|| timing_alternative(vehicle, cal, val, &base, &t, &sigma, false))
            {
                None => {
                    best = Some(t);
                    break;
                }
                Some(why) => fragile.push((t.fit.spec.candidates[0], why)),
            },
            Some(why) => rejected.push((t.fit.spec.candidates[0], why, t)),
        }
    }
    let Some(first) = best else {
        let outside = outside_of(&rejected, &[], &sigma);
        return Selection {
            sigma,
            singles,
            accepted: Vec::new(),
            terms: base,
            rejected,
            outside,
            withheld: Vec::new(),
            fragile,
            refit_obs: None,
        };
    };
    let first_c = first.fit.spec.candidates[0];
    let pairs: Vec<Tried> = singles
        .par_iter()
        .filter_map(|(c, t, _)| {
            let t = t.as_ref()?;
            if c.id == first_c.id {
                return None;
            }
            let spec = Spec::new(&[first_c, c], vehicle, cal);
            let mut start = first.fit.x.clone();
            start.extend_from_slice(&t.fit.x);
            let d = dof(c, &Spec::new(&[c], vehicle, cal));
            let f = fit::fit(vehicle, cal, &base, spec, &sigma, Some(&start));
            let h = fit::held_out(vehicle, val, &first.fit.terms, &f.terms, d, &sigma, true);
            // The partner must itself move its channel: the pair without it (its parameters
            // back at nominal, the first term as jointly fitted) against the pair. Otherwise
            // the held-out gain is only the first term refitted.
            let (a, b) = f.spec.ranges[1];
            let mut x0 = f.x.clone();
            x0[a..b].copy_from_slice(&f.spec.nominal(vehicle)[a..b]);
            let without = f.spec.terms(&base, &x0);
            let ch = super::primary_channel(c.id);
            let partner_rms = fit::effect_rms(vehicle, val, &without, &f.terms)[ch.index()];
            (partner_rms >= sigma[ch.index()]).then_some(Tried {
                fit: f,
                held_out: h,
                note: String::new(),
                regime: Vec::new(),
            })
        })
        .collect();
    let mut pairs: Vec<Tried> = pairs.into_iter().filter(|p| credible(p, &sigma)).collect();
    pairs.sort_by(|a, b| rank(b, &sigma).total_cmp(&rank(a, &sigma)));
    let mut second = None;
    for mut p in pairs {
        match regime_test(vehicle, cal, val, &base, &mut p, &sigma) {
            None => match timing_test(vehicle, val, shifted, &base, &p, &sigma)
                .or_else(|| timing_alternative(vehicle, cal, val, &base, &p, &sigma, true))
            {
                None => {
                    second = Some(p);
                    break;
                }
                Some(why) => fragile.push((p.fit.spec.candidates[1], why)),
            },
            Some(why) => rejected.push((p.fit.spec.candidates[1], why, p)),
        }
    }
    let mut accepted = vec![first.clone()];
    let terms = match second {
        Some(p) => {
            // Backward check: does the first term still earn its place next to the second?
            let partner = p.fit.spec.candidates[1];
            let alone = singles
                .iter()
                .find(|s| s.0.id == partner.id)
                .and_then(|s| s.1.as_ref());
            let keep_first = alone.is_none_or(|a| {
                let d = dof(first_c, &first.fit.spec);
                fit::held_out(vehicle, val, &a.fit.terms, &p.fit.terms, d, &sigma, true).accepted
            });
            let t = p.fit.terms.clone();
            // The partner alone, where it is credible and holds in its regimes.
            let alone = alone
                .filter(|a| credible(a, &sigma))
                .cloned()
                .and_then(|mut a| {
                    regime_test(vehicle, cal, val, &base, &mut a, &sigma)
                        .is_none()
                        .then_some(a)
                });
            match alone {
                Some(a) if !keep_first => {
                    let terms = a.fit.terms.clone();
                    accepted = vec![a];
                    terms
                }
                _ => {
                    accepted.push(p);
                    t
                }
            }
        }
        None => first.fit.terms.clone(),
    };
    let outside = outside_of(&rejected, &accepted, &sigma);
    let (mut accepted, mut terms, withheld) = if outside.is_some() {
        (Vec::new(), base, accepted)
    } else {
        (accepted, terms, Vec::new())
    };
    let mut refit_obs = None;
    if let Some(last) = accepted.last_mut() {
        if let Some((t, obs)) = refit_with_terms(vehicle, cal, val, last, &sigma) {
            terms = t.fit.terms.clone();
            *last = t;
            refit_obs = Some(obs);
        }
    }
    Selection {
        sigma,
        singles,
        accepted,
        terms,
        rejected,
        outside,
        withheld,
        fragile,
        refit_obs,
    }
}

/// The speed channel's sensor models re-estimated with the accepted terms `t` in the model, and
/// the terms acting on the speed channel refitted from their values through them. Which
/// recordings have a speed timing at all was decided against the model without terms (the
/// 20 % rule, [`super::sensor::MIN_SPEED_TIMING_CUT`]); only the values of those timings are
/// profiled again here, with no threshold. Before any term, a mass or road-load error changes
/// the shape of the speed's one-step changes and the delay fitted against the model without it
/// takes part of that effect (a few hundredths of a second on a log with no timing error, a
/// tenth of a mass error); with the term in the model the delay keeps only the log's timing.
/// The other channels' timings are read from their changes with gain and offset profiled, which
/// a physics term does not bend, so they are kept, and so are the parameters of a pair's term
/// that acts elsewhere. None where no speed timing was fitted or the refit fails.
fn refit_with_terms(
    vehicle: &Vehicle,
    cal: &Set,
    val: &Set,
    t: &Tried,
    sigma: &[f64; 5],
) -> Option<(Tried, RefitObs)> {
    let spec = &t.fit.spec;
    let on_speed: Vec<usize> = (0..spec.candidates.len())
        .filter(|&k| super::primary_channel(spec.candidates[k].id) == Channel::Speed)
        .collect();
    if on_speed.is_empty() {
        return None;
    }
    let timed = |o: &Observation| {
        o.channels[Channel::Speed.index()].delay_s != 0.0
            || o.channels[Channel::Speed.index()].drift != 0.0
    };
    if !cal.obs.iter().chain(&val.obs).any(timed) {
        return None;
    }
    // The timings re-estimated where one was fitted; the identity stays the identity.
    let again = |set: &Set, terms: &Terms| -> Vec<Observation> {
        super::sensor::free_speed_timing(vehicle, set, terms)
            .into_iter()
            .zip(&set.obs)
            .map(|(new, old)| if timed(old) { new } else { old.clone() })
            .collect()
    };
    let cal_obs = again(cal, &t.fit.terms);
    let cal_r = cal.clone().observed(cal_obs.clone());
    let base = Terms::nominal(vehicle);
    let mut f = t.fit.clone();
    if on_speed.len() == spec.candidates.len() {
        f = fit::fit(vehicle, &cal_r, &base, spec.clone(), sigma, Some(&t.fit.x));
    } else {
        // A pair with one term on the speed channel: that term alone, the other held.
        let k = on_speed[0];
        let c = spec.candidates[k];
        let (a, b) = spec.ranges[k];
        let mut x0 = t.fit.x.clone();
        x0[a..b].copy_from_slice(&spec.nominal(vehicle)[a..b]);
        let others = spec.terms(&base, &x0);
        let g = fit::fit(
            vehicle,
            &cal_r,
            &others,
            Spec::new(&[c], vehicle, cal),
            sigma,
            Some(&t.fit.x[a..b]),
        );
        f.x[a..b].copy_from_slice(&g.x);
        f.half_width[a..b].copy_from_slice(&g.half_width);
        f.identified[a..b].copy_from_slice(&g.identified);
        f.terms = spec.terms(&base, &f.x);
        f.cal_after = g.cal_after;
    }
    if !f.x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let val_obs = again(val, &f.terms);
    let val_r = val.clone().observed(val_obs.clone());
    let mut refit = t.clone();
    if spec.candidates.len() == 1 {
        // The verdict stands (the term passed every test); the statistics are the refitted
        // ones. (A pair's were taken against its first term and stay those of its test.)
        let d = dof(spec.candidates[0], spec);
        let held_out = fit::held_out(vehicle, &val_r, &base, &f.terms, d, sigma, false);
        refit.held_out = HeldOut {
            accepted: t.held_out.accepted,
            ..held_out
        };
    }
    refit.fit = f;
    Some((refit, (cal_obs, val_obs)))
}
