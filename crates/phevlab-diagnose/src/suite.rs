//! Scoring the diagnosis against the scenarios' manifest: was the hidden effect named first,
//! was nothing claimed on a null case, are the identifiable parameters within 5 %, how much did
//! the held-out RMSE fall, and how well do the located windows overlap the truth's (IoU).
//!
//! Guarantee: scores are computed from the diagnosis's report and the manifest only.

use std::fmt::Write as _;

use super::compare::iou;
use super::model::Terms;
use super::scenarios::CaseOut;
use super::{fit, library, Diagnosis};
use crate::protocol::diagnosis::DiagnosisReport;
use crate::vehicle::Vehicle;

/// A parameter's relative error counts as recovered within this.
pub const PARAMETER_TOLERANCE: f64 = 0.05;

#[derive(Debug, Clone, PartialEq)]
pub struct CaseScore {
    pub case: String,
    /// The logger the recordings came through (`ideal`, `typical`, `harsh`).
    pub logger: String,
    pub hidden: Vec<String>,
    pub named: Vec<String>,
    pub verdict: String,
    /// The first named effect is hidden (None for a null case).
    pub named_first: Option<bool>,
    /// The named set equals the hidden set.
    pub named_all: bool,
    /// Null case: nothing claimed.
    pub null_clean: Option<bool>,
    /// A case whose hidden effect has no library term's form: answered `unexplained`, nothing
    /// named.
    pub out_of_library: Option<bool>,
    /// (effect, parameter, truth, fitted, relative error).
    pub parameters: Vec<(String, String, f64, f64, f64)>,
    /// Per entry of `parameters`: the reported 95 % interval holds the truth (None: the
    /// parameter was not identified alone, so no interval was given).
    pub covered: Vec<Option<bool>>,
    /// 1 − RMSE_after/RMSE_before on the held-out recordings, per hidden effect, on the channel
    /// it acts on first.
    pub held_out_reduction: Vec<(String, f64)>,
    /// What [`oracle_reduction`] gives (filled in by the caller that has the vehicle).
    pub oracle_reduction: Vec<(String, f64)>,
    /// The same on the channel where the hidden effect's held-out mismatch is strongest (largest
    /// RMSE before, in units of that channel's noise), among the channels its named term moves:
    /// (effect, channel, reduction).
    pub strongest_reduction: Vec<(String, String, f64)>,
    /// Mean IoU of each named hidden effect's windows with that effect's true windows, over the
    /// recordings; the truth's windows are taken where its magnitude exceeds half the
    /// diagnosis's noise scale (the threshold of the diagnosis's own windows).
    pub iou: Option<f64>,
    /// The same against the manifest's windows (the truth thresholded at half the sensor's
    /// white noise, a yardstick the diagnosis cannot see).
    pub iou_fixed: Option<f64>,
    pub elapsed_s: f64,
}

/// The held-out RMSE reduction the library could reach with the truth's own library-equivalent
/// parameters (the best its forms can do against noise the truth adds, such as gusts), per
/// hidden effect, on the channel it acts on first. Only cases whose every hidden effect has an
/// equivalent for each of its parameters have one.
pub fn oracle_reduction(vehicle: &Vehicle, out: &CaseOut) -> Vec<(String, f64)> {
    let m = &out.manifest;
    let mut terms = Terms::nominal(vehicle);
    for h in &m.hidden {
        let (Some(c), Some(eq)) = (library::candidate(h), m.library_equivalent.get(h)) else {
            return Vec::new();
        };
        if c.profile || c.params.iter().any(|p| !eq.contains_key(p.name)) {
            return Vec::new();
        }
        let x: Vec<f64> = c.params.iter().map(|p| eq[p.name]).collect();
        library::apply(c, &x, &mut terms);
    }
    let val = fit::Set::new(vehicle, &out.validate);
    let before = fit::stats(&val, &fit::replay(vehicle, &val, &Terms::nominal(vehicle)));
    let after = fit::stats(&val, &fit::replay(vehicle, &val, &terms));
    m.hidden
        .iter()
        .filter_map(|h| {
            let c = super::primary_channel(h);
            (before.ssr[c.index()] > 0.0).then(|| (h.clone(), 1.0 - after.rmse(c) / before.rmse(c)))
        })
        .collect()
}

pub fn score(out: &CaseOut, d: &Diagnosis) -> CaseScore {
    score_report(out, &d.report)
}

/// Scores a report against its case: the report may come from this build's diagnosis or from
/// any tool that writes `phevlab diagnose --json` (an older build, a comparison tool).
pub fn score_report(out: &CaseOut, r: &DiagnosisReport) -> CaseScore {
    let m = &out.manifest;
    let named: Vec<String> = r.effects.iter().map(|e| e.name.clone()).collect();
    let null = m.hidden.is_empty();
    let outside = m.expected_verdict == "unexplained";
    let mut params = Vec::new();
    let mut covered = Vec::new();
    for e in &r.effects {
        if let Some(eq) = m.library_equivalent.get(&e.name) {
            for p in &e.parameters {
                if let Some(truth) = eq.get(&p.name) {
                    let rel = if truth.abs() > 1e-12 {
                        (p.value - truth) / truth.abs()
                    } else {
                        p.value - truth
                    };
                    params.push((e.name.clone(), p.name.clone(), *truth, p.value, rel));
                    covered.push(match (p.ci_low, p.ci_high) {
                        (Some(a), Some(b)) => Some(a <= *truth && *truth <= b),
                        _ => None,
                    });
                }
            }
        }
    }
    // Held-out RMS before and after on one component channel, over the validation recordings.
    let held_out_rms = |ch: &str| {
        let (mut before, mut after, mut n) = (0.0, 0.0, 0usize);
        for s in &r.signals {
            if s.replay == "component" && s.signal == ch && m.validate.contains(&s.recording) {
                before += s.before.rmse * s.before.rmse;
                after += s.after.rmse * s.after.rmse;
                n += 1;
            }
        }
        (n > 0 && before > 0.0).then(|| ((before / n as f64).sqrt(), (after / n as f64).sqrt()))
    };
    let mut reduction = Vec::new();
    let mut strongest = Vec::new();
    for h in &m.hidden {
        let ch = super::primary_channel(h).name();
        if let Some((b, a)) = held_out_rms(ch) {
            reduction.push((h.clone(), 1.0 - a / b));
        }
        let moved: Vec<&str> = r
            .effects
            .iter()
            .filter(|e| &e.name == h)
            .flat_map(|e| e.rmse_validation.keys().map(String::as_str))
            .collect();
        let best = moved
            .iter()
            .chain(std::iter::once(&ch))
            .filter_map(|c| {
                let (b, a) = held_out_rms(c)?;
                let noise = r.noise_scale.get(*c).copied().unwrap_or(1.0).max(1e-12);
                Some((*c, b / noise, 1.0 - a / b))
            })
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((c, _, red)) = best {
            strongest.push((h.clone(), c.to_owned(), red));
        }
    }
    // Truth windows at the diagnosis's own threshold (half its noise scale on the effect's
    // channel) where the truth's magnitudes are known, else the manifest's windows.
    let mut ious = Vec::new();
    let mut ious_fixed = Vec::new();
    for e in r.effects.iter().filter(|e| m.hidden.contains(&e.name)) {
        let ch = super::primary_channel(&e.name).name();
        let half = 0.5 * r.noise_scale.get(ch).copied().unwrap_or(0.0);
        for (rec, truth) in m.truth_windows.get(&e.name).into_iter().flatten() {
            let Some(w) = e.windows.get(rec) else {
                continue;
            };
            ious_fixed.push(iou(w, truth));
            let same_yardstick = out
                .magnitudes
                .get(rec)
                .and_then(|mm| mm.get(&e.name))
                .and_then(|mag| {
                    let r = out
                        .calibrate
                        .iter()
                        .chain(&out.validate)
                        .find(|x| &x.name == rec)?;
                    let flag: Vec<bool> = mag.iter().map(|v| v.abs() > half).collect();
                    Some(super::compare::windows_of(&r.time_s, &flag))
                });
            ious.push(iou(w, same_yardstick.as_deref().unwrap_or(truth)));
        }
    }
    CaseScore {
        case: m.case.clone(),
        logger: m.logger.clone(),
        hidden: m.hidden.clone(),
        named_first: (!null && !outside)
            .then(|| named.first().is_some_and(|n| m.hidden.contains(n))),
        out_of_library: outside.then(|| named.is_empty() && r.verdict == "unexplained"),
        named_all: {
            let mut a = named.clone();
            let mut b = m.hidden.clone();
            a.sort();
            b.sort();
            a == b
        },
        null_clean: null.then(|| named.is_empty() && r.verdict == "no_mismatch"),
        named,
        verdict: r.verdict.clone(),
        parameters: params,
        covered,
        held_out_reduction: reduction,
        strongest_reduction: strongest,
        oracle_reduction: Vec::new(),
        iou: mean(&ious),
        iou_fixed: mean(&ious_fixed),
        elapsed_s: r.elapsed_s,
    }
}

/// The suite's table: one line per case and the totals the issue asks for.
pub fn table(scores: &[CaseScore]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<44} {:<12} {:<52} {:>6} {:>9} {:>6} {:>6} {:>15} {:>6}",
        "case",
        "verdict",
        "named",
        "first",
        "params≤5%",
        "ΔRMSE",
        "oracle",
        "ΔRMSE strongest",
        "IoU"
    );
    for c in scores {
        let within = c
            .parameters
            .iter()
            .filter(|p| p.4.abs() <= PARAMETER_TOLERANCE)
            .count();
        let red = c
            .held_out_reduction
            .iter()
            .map(|x| x.1)
            .fold(f64::INFINITY, f64::min);
        let strong = c
            .strongest_reduction
            .iter()
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map_or("-".into(), |(_, ch, r)| format!("{:.0}% {ch}", r * 100.0));
        let _ = writeln!(
            s,
            "{:<44} {:<12} {:<52} {:>6} {:>9} {:>6} {:>6} {:>15} {:>6}",
            c.case,
            c.verdict,
            c.named.join("+"),
            match (c.named_first, c.null_clean, c.out_of_library) {
                (Some(true), _, _) | (_, Some(true), _) | (_, _, Some(true)) => "yes",
                _ => "NO",
            },
            format!("{within}/{}", c.parameters.len()),
            if red.is_finite() {
                format!("{:.0}%", red * 100.0)
            } else {
                "-".into()
            },
            {
                let o = c
                    .oracle_reduction
                    .iter()
                    .map(|x| x.1)
                    .fold(f64::INFINITY, f64::min);
                if o.is_finite() {
                    format!("{:.0}%", o * 100.0)
                } else {
                    "-".into()
                }
            },
            strong,
            c.iou.map_or("-".into(), |v| format!("{v:.2}")),
        );
    }
    let mut loggers: Vec<&str> = scores.iter().map(|c| c.logger.as_str()).collect();
    loggers.sort();
    loggers.dedup();
    let _ = writeln!(s, "\n{}", summary_header());
    for l in &loggers {
        let group: Vec<&CaseScore> = scores.iter().filter(|c| c.logger == *l).collect();
        let _ = writeln!(
            s,
            "{}",
            summary_row(if l.is_empty() { "-" } else { l }, &group)
        );
    }
    if loggers.len() > 1 {
        let all: Vec<&CaseScore> = scores.iter().collect();
        let _ = writeln!(s, "{}", summary_row("all", &all));
    }
    let all: Vec<&CaseScore> = scores.iter().collect();
    s.push_str(&totals(&all));
    s
}

/// The header of [`summary_row`].
pub fn summary_header() -> String {
    format!(
        "{:<8} {:>14} {:>14} {:>12} {:>14} {:>14} {:>18} {:>16}",
        "logger",
        "named first",
        "set exact",
        "null claims",
        "out-of-lib unx",
        "params ≤5%",
        "ΔRMSE≥50% (med)",
        "IoU≥0.8 (med)"
    )
}

/// One line of the measures over `scores`.
pub fn summary_row(label: &str, scores: &[&CaseScore]) -> String {
    let effect: Vec<&CaseScore> = scores
        .iter()
        .copied()
        .filter(|c| c.named_first.is_some())
        .collect();
    let first = effect
        .iter()
        .filter(|c| c.named_first == Some(true))
        .count();
    let exact = effect.iter().filter(|c| c.named_all).count();
    let nulls: Vec<&&CaseScore> = scores.iter().filter(|c| c.null_clean.is_some()).collect();
    let claims = nulls.iter().filter(|c| c.null_clean == Some(false)).count();
    let outside: Vec<&&CaseScore> = scores
        .iter()
        .filter(|c| c.out_of_library.is_some())
        .collect();
    let unexplained = outside
        .iter()
        .filter(|c| c.out_of_library == Some(true))
        .count();
    let (within, ps) = parameters_within(scores);
    let (red_ok, reds) = reductions_of(&effect);
    let ious: Vec<f64> = scores.iter().filter_map(|c| c.iou).collect();
    let iou_ok = ious.iter().filter(|v| **v >= 0.8).count();
    let frac = |a: usize, b: usize| format!("{a}/{b}");
    format!(
        "{:<8} {:>14} {:>14} {:>12} {:>14} {:>14} {:>18} {:>16}",
        label,
        frac(first, effect.len()),
        frac(exact, effect.len()),
        frac(claims, nulls.len()),
        frac(unexplained, outside.len()),
        frac(within, ps.len()),
        format!(
            "{} ({:.0}%)",
            frac(red_ok, reds.len()),
            median(&reds) * 100.0
        ),
        format!("{} ({:.2})", frac(iou_ok, ious.len()), median(&ious)),
    )
}

/// Comparable parameters within [`PARAMETER_TOLERANCE`], and every one's relative error.
fn parameters_within(scores: &[&CaseScore]) -> (usize, Vec<f64>) {
    let errors: Vec<f64> = scores
        .iter()
        .flat_map(|c| c.parameters.iter().map(|p| p.4.abs()))
        .collect();
    let within = errors.iter().filter(|e| **e <= PARAMETER_TOLERANCE).count();
    (within, errors)
}

/// Held-out RMSE reductions of the hidden effects' channels cut by at least half, and all of them.
fn reductions_of(cases: &[&CaseScore]) -> (usize, Vec<f64>) {
    let reductions: Vec<f64> = cases
        .iter()
        .flat_map(|c| c.held_out_reduction.iter().map(|x| x.1))
        .collect();
    let halved = reductions.iter().filter(|r| **r >= 0.5).count();
    (halved, reductions)
}

/// The totals the issues ask for, in words.
fn totals(scores: &[&CaseScore]) -> String {
    let mut s = String::new();
    let effect_cases: Vec<&CaseScore> = scores
        .iter()
        .copied()
        .filter(|c| c.named_first.is_some())
        .collect();
    let nulls: Vec<&CaseScore> = scores
        .iter()
        .copied()
        .filter(|c| c.null_clean.is_some())
        .collect();
    let first = effect_cases
        .iter()
        .filter(|c| c.named_first == Some(true))
        .count();
    let all = effect_cases.iter().filter(|c| c.named_all).count();
    let clean = nulls.iter().filter(|c| c.null_clean == Some(true)).count();
    let (within, ps) = parameters_within(scores);
    let (red_ok, reds) = reductions_of(&effect_cases);
    // Reductions against what the truth's own library-equivalent parameters reach.
    let (mut vs_oracle, mut vs_oracle_ok) = (0usize, 0usize);
    for c in &effect_cases {
        for (h, o) in &c.oracle_reduction {
            if let Some((_, r)) = c.held_out_reduction.iter().find(|x| &x.0 == h) {
                vs_oracle += 1;
                if *r >= o - 0.05 {
                    vs_oracle_ok += 1;
                }
            }
        }
    }
    let strong: Vec<f64> = effect_cases
        .iter()
        .flat_map(|c| c.strongest_reduction.iter().map(|x| x.2))
        .collect();
    let strong_ok = strong.iter().filter(|r| **r >= 0.5).count();
    let ious: Vec<f64> = scores.iter().filter_map(|c| c.iou).collect();
    let iou_ok = ious.iter().filter(|v| **v >= 0.8).count();
    let fixed: Vec<f64> = scores.iter().filter_map(|c| c.iou_fixed).collect();
    let fixed_ok = fixed.iter().filter(|v| **v >= 0.8).count();
    let pct = |a: usize, b: usize| {
        if b > 0 {
            100.0 * a as f64 / b as f64
        } else {
            f64::NAN
        }
    };
    let _ = writeln!(
        s,
        "\nnamed first: {first}/{} ({:.0} %); named set exact: {all}/{} ({:.0} %)",
        effect_cases.len(),
        pct(first, effect_cases.len()),
        effect_cases.len(),
        pct(all, effect_cases.len())
    );
    let _ = writeln!(s, "null cases with no claim: {clean}/{}", nulls.len());
    let outside: Vec<&CaseScore> = scores
        .iter()
        .copied()
        .filter(|c| c.out_of_library.is_some())
        .collect();
    let unexplained = outside
        .iter()
        .filter(|c| c.out_of_library == Some(true))
        .count();
    let _ = writeln!(
        s,
        "out-of-library cases answered unexplained (nothing named): {unexplained}/{}",
        outside.len()
    );
    let _ = writeln!(
        s,
        "comparable parameters within 5 %: {within}/{} ({:.0} %)",
        ps.len(),
        pct(within, ps.len())
    );
    let cov: Vec<bool> = scores
        .iter()
        .flat_map(|c| c.covered.iter().flatten().copied())
        .collect();
    let cov_ok = cov.iter().filter(|c| **c).count();
    let _ = writeln!(
        s,
        "95 % intervals holding the truth: {cov_ok}/{} ({:.0} %)",
        cov.len(),
        pct(cov_ok, cov.len())
    );
    let _ = writeln!(s, "held-out RMSE of the hidden effect's channel reduced ≥ 50 %: {red_ok}/{} ({:.0} %), median {:.0} %", reds.len(), pct(red_ok, reds.len()), median(&reds) * 100.0);
    let _ = writeln!(
        s,
        "held-out RMSE reduced to within 5 points of the truth parameters' own reduction: {vs_oracle_ok}/{vs_oracle} ({:.0} %)",
        pct(vs_oracle_ok, vs_oracle)
    );
    let _ = writeln!(
        s,
        "held-out RMSE on the effect's strongest channel reduced ≥ 50 %: {strong_ok}/{} ({:.0} %), median {:.0} %",
        strong.len(),
        pct(strong_ok, strong.len()),
        median(&strong) * 100.0
    );
    let mean_iou = mean(&ious).unwrap_or(f64::NAN);
    let _ = writeln!(
        s,
        "window IoU ≥ 0.8: {iou_ok}/{} ({:.0} %), median {:.2}, mean {mean_iou:.2}",
        ious.len(),
        pct(iou_ok, ious.len()),
        median(&ious)
    );
    let _ = writeln!(
        s,
        "window IoU ≥ 0.8 against the manifest's windows (half the sensor's white noise): {fixed_ok}/{} ({:.0} %), median {:.2}",
        fixed.len(),
        pct(fixed_ok, fixed.len()),
        median(&fixed)
    );
    let t: f64 = scores.iter().map(|c| c.elapsed_s).sum();
    let _ = writeln!(s, "diagnosis time: {t:.1} s for {} cases", scores.len());
    s
}

/// The mean, or None for no values.
fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
