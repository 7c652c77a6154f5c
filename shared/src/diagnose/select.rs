//! Naming the missing physics: every candidate fitted alone on the calibration recordings and
//! tested on held-out ones; the strongest accepted term is kept, then every other candidate is
//! fitted jointly with it and kept only if the pair beats the single on held-out data.
//!
//! Guarantee: a term is named only if it passed the held-out test against the model it extends.

use rayon::prelude::*;

use super::fit::{self, Fit, HeldOut, Set, Spec};
use super::library::{Candidate, CANDIDATES};
use super::model::Terms;
use crate::vehicle::Vehicle;

/// One candidate's fit and held-out test.
#[derive(Debug, Clone)]
pub struct Tried {
    pub fit: Fit,
    pub held_out: HeldOut,
    pub note: String,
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

/// The outcome of selection.
#[derive(Debug, Clone)]
pub struct Selection {
    pub sigma: [f64; 5],
    pub singles: Vec<(&'static Candidate, Option<Tried>, String)>,
    /// Accepted terms in order (first: the strongest single; second: the pair's partner).
    pub accepted: Vec<Tried>,
    /// The model with every accepted term.
    pub terms: Terms,
}

/// Accepted on held-out data, material (it moves the channel it acts on by at least that
/// channel's noise scale), and no parameter pinned to its bound (a term used as a patch for
/// something else, not a physical estimate).
pub fn credible(t: &Tried, sigma: &[f64; 5]) -> bool {
    t.held_out.accepted && doubt(t, sigma).is_none()
}

/// Why a term that may pass the held-out test is still not credible, in words (None: it is):
/// it moves its own channel less than that channel's noise, or a parameter rests on a bound that
/// is not the term's simpler form (a term used as a patch for something else).
pub fn doubt(t: &Tried, sigma: &[f64; 5]) -> Option<String> {
    let s = &t.fit.spec;
    let last = s.candidates.last()?;
    let ch = super::primary_channel(last.id);
    if t.held_out.effect_rms[ch] < sigma[ch] {
        return Some(format!(
            "it moves the held-out {} by {:.3} RMS, less than that channel's noise {:.3}",
            super::model::CHANNELS[ch],
            t.held_out.effect_rms[ch],
            sigma[ch]
        ));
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

pub fn select(vehicle: &Vehicle, cal: &Set, val: &Set) -> Selection {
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
                }),
                String::new(),
            )
        })
        .collect();
    let mut best: Option<&Tried> = None;
    for (_, t, _) in &singles {
        if let Some(t) = t {
            if credible(t, &sigma) && best.is_none_or(|b| rank(t, &sigma) > rank(b, &sigma)) {
                best = Some(t);
            }
        }
    }
    let Some(first) = best.cloned() else {
        return Selection {
            sigma,
            singles,
            accepted: Vec::new(),
            terms: base,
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
            let partner_rms = fit::effect_rms(vehicle, val, &without, &f.terms)[ch];
            (partner_rms >= sigma[ch]).then_some(Tried {
                fit: f,
                held_out: h,
                note: String::new(),
            })
        })
        .collect();
    let second = pairs
        .into_iter()
        .filter(|p| credible(p, &sigma))
        .max_by(|a, b| rank(a, &sigma).total_cmp(&rank(b, &sigma)));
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
            if keep_first {
                accepted.push(p);
                t
            } else if let Some(a) = alone.filter(|a| credible(a, &sigma)) {
                accepted = vec![a.clone()];
                a.fit.terms.clone()
            } else {
                accepted.push(p);
                t
            }
        }
        None => first.fit.terms.clone(),
    };
    Selection {
        sigma,
        singles,
        accepted,
        terms,
    }
}
