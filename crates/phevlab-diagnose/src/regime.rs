//! Regime tests before naming: a term that passed the held-out test is named only if what it
//! claims holds in each operating regime it acts in. Three splits of the operating points are
//! tried — charge vs discharge (the logged current's sign), engine on vs off, speed above vs
//! below [`SPEED_SPLIT_MPS`] — and on each:
//!
//! - where the term acts on a side (its effect there is at least a quarter of its effect on the
//!   other side), it must not make the held-out residual on that side worse;
//! - where it acts on both sides, it is refitted with its own parameters on each side; if that
//!   split beats the term on held-out data (the pair test's level) while one side keeps less than
//!   [`MIN_AGREEMENT`] of the effect the term claims there (and, on a channel that does not
//!   integrate, the term alone does not cut that side's residual by [`CLEAR_SIDE_CUT`]), the
//!   term's form is wrong (a
//!   coulombic efficiency below 1 only while charging is not a capacity fade; a resistance that
//!   rises only while charging is not a resistance scale) and it is not named.
//!
//! Where a term acts is judged on what it adds sample by sample: on the integrating channels (SoC,
//! speed) its effect's increments, on the others its effect. A side's residual is the channel's
//! residual over the side's samples.
//!
//! Guarantee: a test only ever removes a name; it never adds one or changes a fit.

use super::fit::{self, Set, Spec};
use super::model::Channel;
use super::model::{self, Channels, Terms};
use crate::protocol::diagnosis::RegimeCheck;
use crate::vehicle::Vehicle;

/// The speed that splits low from high speed, m/s (54 km/h: urban from extra-urban).
pub const SPEED_SPLIT_MPS: f64 = 15.0;
/// A side keeps less than this share of the term's claimed effect: the claim is contradicted.
pub const MIN_AGREEMENT: f64 = 0.3;
/// A side's residual may get worse by this fraction where the term acts before it counts: a
/// form that differs from the truth's may trade a little between sides, a term acting where
/// nothing is missing doubles the residual there.
pub const MAX_SIDE_LOSS: f64 = 1.0;
/// A term that cuts a side's held-out residual by this much holds there, whatever a split says.
pub const CLEAR_SIDE_CUT: f64 = 0.5;
/// A term acts on a side where its effect there is at least this share of the other side's.
const ACTS_SHARE: f64 = 0.25;
/// Each side must hold this share of the samples (of calibration and of held-out data).
const MIN_SIDE_SHARE: f64 = 0.05;

/// A split of the operating points into two sides (A, B).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    ChargeDischarge,
    EngineOnOff,
    Speed,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::ChargeDischarge, Split::EngineOnOff, Split::Speed];

    pub fn name(self) -> &'static str {
        match self {
            Split::ChargeDischarge => "charge/discharge",
            Split::EngineOnOff => "engine on/off",
            Split::Speed => "speed above/below 15 m/s",
        }
    }

    pub fn sides(self) -> [&'static str; 2] {
        match self {
            Split::ChargeDischarge => ["charging", "discharging"],
            Split::EngineOnOff => ["engine on", "engine off"],
            Split::Speed => ["above 15 m/s", "below 15 m/s"],
        }
    }

    /// Per sample of each recording of `set`: on side A.
    pub fn masks(self, set: &Set) -> Vec<Vec<bool>> {
        set.recs
            .iter()
            .map(|(r, p)| {
                (0..p.n)
                    .map(|k| match self {
                        Split::ChargeDischarge => r.current_a[k] < 0.0,
                        Split::EngineOnOff => p.engine_radps[k] > 0.0,
                        Split::Speed => r.speed_mps[k] >= SPEED_SPLIT_MPS,
                    })
                    .collect()
            })
            .collect()
    }
}

/// What the channel `c` of `x` adds per sample: its increments on an integrating channel (0
/// across a re-anchored or re-profiled window's start), its values otherwise.
pub fn per_sample(x: &[f64], c: Channel, p: &model::Prepared) -> Vec<f64> {
    match c {
        Channel::Soc => {}
        Channel::Speed => return model::speed_steps(x, &p.speed_anchor),
        _ => return x.to_vec(),
    }
    let window = ((model::SOC_WINDOW_S / p.dt_s).round() as usize).max(2);
    (0..x.len())
        .map(|k| {
            if k + 1 < x.len() && (k + 1) % window != 0 {
                x[k + 1] - x[k]
            } else {
                0.0
            }
        })
        .collect()
}

/// Per side: the residual's sum of squares on channel c over the side's samples.
fn side_stat(set: &Set, out: &[Channels], masks: &[Vec<bool>], c: Channel) -> [f64; 2] {
    let mut s = [0.0; 2];
    for (i, ((rec, _), ch)) in set.recs.iter().zip(out).enumerate() {
        for (k, (d, m)) in model::recorded(rec, c).iter().zip(ch.get(c)).enumerate() {
            if set.valid(i, c, k) {
                s[usize::from(!masks[i][k])] += (d - m) * (d - m);
            }
        }
    }
    s
}

/// Per side: RMS of the per-sample effect `a − b` on channel c, and the projection of the
/// effect `e` on it (Σ e·(a − b) over Σ (a − b)²).
fn side_effects(
    set: &Set,
    a: &[Channels],
    b: &[Channels],
    e: Option<&[Channels]>,
    masks: &[Vec<bool>],
    c: Channel,
) -> ([f64; 2], [f64; 2]) {
    let (mut ss, mut n, mut proj) = ([0.0; 2], [0usize; 2], [0.0; 2]);
    for (i, (_, p)) in set.recs.iter().enumerate() {
        let d: Vec<f64> = a[i]
            .get(c)
            .iter()
            .zip(b[i].get(c))
            .map(|(x, y)| x - y)
            .collect();
        let d = per_sample(&d, c, p);
        let other = e.map(|e| {
            let d2: Vec<f64> = e[i]
                .get(c)
                .iter()
                .zip(b[i].get(c))
                .map(|(x, y)| x - y)
                .collect();
            per_sample(&d2, c, p)
        });
        for (k, v) in d.iter().enumerate() {
            let side = usize::from(!masks[i][k]);
            ss[side] += v * v;
            n[side] += 1;
            if let Some(o) = &other {
                proj[side] += v * o[k];
            }
        }
    }
    let rms = [0, 1].map(|s| (ss[s] / n[s].max(1) as f64).sqrt());
    let agreement = [0, 1].map(|s| if ss[s] > 0.0 { proj[s] / ss[s] } else { 1.0 });
    (rms, agreement)
}

/// The outcome of a term's regime tests.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub checks: Vec<RegimeCheck>,
    /// Why the term fails, in words (None: it holds in every regime it acts in).
    pub failed: Option<String>,
}

/// The regime tests of one term: `spec` (one candidate, fixed parameters) at `x` extends `base`
/// into `fitted`; `c` is the channel it acts on first.
#[expect(
    clippy::too_many_arguments,
    reason = "one term's test, named at the caller"
)]
pub fn test(
    vehicle: &Vehicle,
    cal: &Set,
    val: &Set,
    base: &Terms,
    spec: &Spec,
    x: &[f64],
    fitted: &Terms,
    c: Channel,
    sigma: &[f64; 5],
) -> Outcome {
    let mut out = Outcome::default();
    if spec.candidates.iter().any(|k| k.profile) || spec.candidates.len() != 1 {
        return out;
    }
    let before = fit::replay(vehicle, val, base);
    let after = fit::replay(vehicle, val, fitted);
    let share = |m: &[Vec<bool>]| {
        let (a, n) = m
            .iter()
            .flatten()
            .fold((0usize, 0usize), |(a, n), &s| (a + usize::from(s), n + 1));
        a as f64 / n.max(1) as f64
    };
    for split in Split::ALL {
        let val_masks = split.masks(val);
        let cal_masks = split.masks(cal);
        let (sv, sc) = (share(&val_masks), share(&cal_masks));
        if !(MIN_SIDE_SHARE..=1.0 - MIN_SIDE_SHARE).contains(&sv)
            || !(MIN_SIDE_SHARE..=1.0 - MIN_SIDE_SHARE).contains(&sc)
        {
            continue;
        }
        let (rms, _) = side_effects(val, &after, &before, None, &val_masks, c);
        let top = rms[0].max(rms[1]);
        if top <= 0.0 {
            continue;
        }
        let acts = [rms[0] >= ACTS_SHARE * top, rms[1] >= ACTS_SHARE * top];
        let sb = side_stat(val, &before, &val_masks, c);
        let sa = side_stat(val, &after, &val_masks, c);
        let side_cut = [0, 1].map(|s| {
            if sb[s] > 0.0 {
                1.0 - sa[s] / sb[s]
            } else {
                0.0
            }
        });
        let mut check = RegimeCheck {
            split: split.name().to_owned(),
            acts_in: acts,
            split_lr: 0.0,
            split_threshold: 0.0,
            agreement: [1.0, 1.0],
            side_cut,
            holds: true,
        };
        let sides = split.sides();
        for s in 0..2 {
            if acts[s] && side_cut[s] < -MAX_SIDE_LOSS {
                check.holds = false;
                out.failed.get_or_insert_with(|| {
                    format!(
                        "it claims to act {} but makes the held-out {} residual there {:.0} % worse",
                        sides[s],
                        c.name(),
                        -side_cut[s] * 100.0
                    )
                });
            }
        }
        if acts[0] && acts[1] {
            // The term with its own parameters on each side.
            let split_spec = Spec::split(spec, sides);
            let start: Vec<f64> = x.iter().chain(x.iter()).copied().collect();
            let cal_r = cal.with_regime(cal_masks);
            let val_r = val.with_regime(val_masks.clone());
            let f = fit::fit(vehicle, &cal_r, base, split_spec, sigma, Some(&start));
            let h = fit::held_out(vehicle, &val_r, fitted, &f.terms, x.len(), sigma, true);
            let split_out = fit::replay(vehicle, &val_r, &f.terms);
            let (_, agreement) =
                side_effects(val, &after, &before, Some(&split_out), &val_masks, c);
            check.split_lr = h.lr;
            check.split_threshold = h.threshold;
            check.agreement = agreement;
            // A side keeps too little of the term's effect, and the term does not clearly help
            // there on its own (where it does, the split refines it: it does not contradict it).
            // An integrating channel's residual on a side carries what the other side added, so
            // there a side's cut proves nothing.
            let integrating = c == Channel::Soc || c == Channel::Speed;
            let weak = (0..2)
                .filter(|&s| {
                    agreement[s] < MIN_AGREEMENT && (integrating || side_cut[s] < CLEAR_SIDE_CUT)
                })
                .min_by(|&a, &b| agreement[a].total_cmp(&agreement[b]));
            if let (true, Some(s)) = (h.accepted, weak) {
                check.holds = false;
                out.failed.get_or_insert_with(|| {
                    format!(
                        "split {}, it is a different effect: refitted on each side it keeps {:.0} % of its effect {} (held-out likelihood ratio of the split {:.1} > {:.1})",
                        split.name(),
                        agreement[s].max(0.0) * 100.0,
                        sides[s],
                        h.lr,
                        h.threshold
                    )
                });
            }
        }
        out.checks.push(check);
    }
    out
}
