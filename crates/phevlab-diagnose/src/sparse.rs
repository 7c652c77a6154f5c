//! When nothing in the library explains a mismatch: a sparse regression (forward selection, each
//! feature entering on its own autocorrelation-adjusted test) of a channel's residual on physical
//! features, fitted on calibration and tested on held-out recordings, as a hint of the missing
//! term's form.
//!
//! The features of a channel are the model's inputs and the operating regime, never the
//! channel's own recording (the logged current in the current's residual carries that residual's
//! noise and would "predict" it on any drive). On the integrating channels they are integrated
//! the way the channel integrates: over each SoC window, centred as the window's offset is
//! profiled out; over each speed window from its anchor (field notes: a difference scheme that
//! does not match how the data was made biases a sparse regression).
//!
//! Guarantee: the hint names only features that each passed the entry test on calibration data;
//! it is called significant only if it predicts held-out residuals (the same known-noise
//! likelihood ratio as the candidate terms), cuts them by [`MIN_HINT_GAIN`] and moves its channel
//! by at least that channel's noise scale there, as a named term must.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::fit::{self, Set};
use super::model::{self, Channel, Channels};
use crate::protocol::diagnosis::ResidualHint;

/// The features of channel `c`, in column order.
pub fn feature_names(c: Channel) -> &'static [&'static str] {
    match c {
        Channel::Current => &[
            "1",
            "v",
            "v²",
            "a",
            "SoC",
            "P_model",
            "temperature",
            "engine_on",
            "charging",
            "P_model·charging",
        ],
        Channel::Soc => &["∫dt", "∫I dt", "∫I·charging dt", "∫I·engine_on dt", "∫v dt"],
        Channel::Speed => &[
            "∫dt",
            "∫v dt",
            "∫v² dt",
            "∫a dt",
            "∫engine_on dt",
            "∫charging dt",
        ],
        _ => &[
            "1",
            "v",
            "v²",
            "a",
            "SoC",
            "I",
            "P_batt",
            "temperature",
            "engine_on",
            "charging",
            "I·charging",
        ],
    }
}

/// The feature columns of channel `c` over one recording (column-major: one Vec per feature).
fn columns(
    rec: &super::recording::Recording,
    p: &model::Prepared,
    out: &Channels,
    c: Channel,
) -> Vec<Vec<f64>> {
    let n = p.n;
    let accel = |k: usize| {
        if k + 1 < n {
            (rec.speed_mps[k + 1] - rec.speed_mps[k]) / p.dt_s
        } else {
            0.0
        }
    };
    let on = |k: usize| f64::from(u8::from(p.engine_radps[k] > 0.0));
    let charging = |k: usize| f64::from(u8::from(rec.current_a[k] < 0.0));
    let temp = |k: usize| rec.temp_c.as_ref().map_or(25.0, |t| t[k]);
    let rate: Vec<Box<dyn Fn(usize) -> f64 + '_>> = match c {
        Channel::Current => vec![
            Box::new(|_| 1.0),
            Box::new(|k| rec.speed_mps[k]),
            Box::new(|k| rec.speed_mps[k] * rec.speed_mps[k]),
            Box::new(accel),
            Box::new(|k| p.soc[k]),
            Box::new(|k| out.battery_power_w[k]),
            Box::new(temp),
            Box::new(on),
            Box::new(charging),
            Box::new(move |k| out.battery_power_w[k] * charging(k)),
        ],
        Channel::Soc => vec![
            Box::new(|_| 1.0),
            Box::new(|k| rec.current_a[k]),
            Box::new(move |k| rec.current_a[k] * charging(k)),
            Box::new(move |k| rec.current_a[k] * on(k)),
            Box::new(|k| rec.speed_mps[k]),
        ],
        Channel::Speed => vec![
            Box::new(|_| 1.0),
            Box::new(|k| rec.speed_mps[k]),
            Box::new(|k| rec.speed_mps[k] * rec.speed_mps[k]),
            Box::new(accel),
            Box::new(on),
            Box::new(charging),
        ],
        _ => vec![
            Box::new(|_| 1.0),
            Box::new(|k| rec.speed_mps[k]),
            Box::new(|k| rec.speed_mps[k] * rec.speed_mps[k]),
            Box::new(accel),
            Box::new(|k| p.soc[k]),
            Box::new(|k| rec.current_a[k]),
            Box::new(|k| rec.current_a[k] * rec.voltage_v[k]),
            Box::new(temp),
            Box::new(on),
            Box::new(charging),
            Box::new(move |k| rec.current_a[k] * charging(k)),
        ],
    };
    let raw: Vec<Vec<f64>> = rate.iter().map(|f| (0..n).map(f).collect()).collect();
    match c {
        Channel::Soc => raw
            .into_iter()
            .map(|x| {
                // ∫ over each SoC window (as the model integrates the current), centred as the
                // window's offset is profiled out.
                let mut y = integrated(&x, p.dt_s, model::SOC_WINDOW_S);
                model::profile_soc_offsets(&vec![0.0; n], &mut y, p.dt_s);
                y
            })
            .collect(),
        Channel::Speed => raw
            .into_iter()
            .map(|x| from_anchors(&x, p.dt_s, &p.speed_anchor))
            .collect(),
        _ => raw,
    }
}

/// Σ_{j<k} x_j·Δt from each window's start (the window restarts every `window_s`).
fn integrated(x: &[f64], dt_s: f64, window_s: f64) -> Vec<f64> {
    let window = ((window_s / dt_s).round() as usize).max(2);
    let mut acc = 0.0;
    x.iter()
        .enumerate()
        .map(|(k, v)| {
            if k % window == 0 {
                acc = 0.0;
            }
            let before = acc;
            acc += v * dt_s;
            before
        })
        .collect()
}

/// Σ_{j<k} x_j·Δt from the last anchor (as the speed channel integrates the forces).
fn from_anchors(x: &[f64], dt_s: f64, anchors: &[bool]) -> Vec<f64> {
    let mut acc = 0.0;
    x.iter()
        .zip(anchors)
        .map(|(v, a)| {
            if *a {
                acc = 0.0;
            }
            let before = acc;
            acc += v * dt_s;
            before
        })
        .collect()
}

fn design(set: &Set, out: &[Channels], c: Channel) -> (DMatrix<f64>, DVector<f64>) {
    let n = set.samples();
    let names = feature_names(c);
    let mut x = DMatrix::zeros(n, names.len());
    let mut y = DVector::zeros(n);
    let mut row = 0;
    for (i, ((rec, p), ch)) in set.recs.iter().zip(out).enumerate() {
        let (m, d) = (ch.get(c), model::recorded(rec, c));
        let cols = columns(rec, p, ch, c);
        for k in 0..p.n {
            if set.valid(i, c, k) {
                for (j, col) in cols.iter().enumerate() {
                    x[(row, j)] = col[k];
                }
                y[row] = d[k] - m[k];
            }
            row += 1;
        }
    }
    (x, y)
}

/// Most features a hint keeps.
const MAX_HINT_TERMS: usize = 4;
/// A feature joins the hint when its own sum-of-squares cut, over the noise variance inflated
/// for the residual's autocorrelation, exceeds χ²₁ at p = 0.001.
const FORWARD_ENTRY: f64 = 10.83;
/// Least relative cut of the channel's held-out sum of squares a significant hint brings: a
/// claim that physics outside the library is there needs a clearer mismatch than naming a known
/// term does, for a sampling or discretisation residue has the same right to it.
pub const MIN_HINT_GAIN: f64 = 0.25;

/// Forward selection on standardised columns: the feature that cuts the sum of squares most
/// joins while its cut passes [`FORWARD_ENTRY`]; returns coefficients in feature units (zeros
/// where left out). (A relative threshold on all coefficients at once, STLSQ's rule, keeps
/// collinear features on a short calibration drive; each feature here earns its place alone.)
fn forward(x: &DMatrix<f64>, y: &DVector<f64>) -> Vec<f64> {
    let p = x.ncols();
    let n = x.nrows().max(1);
    let nf = n as f64;
    let scale: Vec<f64> = (0..p)
        .map(|j| {
            let col = x.column(j);
            let m = col.sum() / nf;
            let s = (col.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / nf).sqrt();
            // A constant column is the intercept (kept unscaled); other constant columns carry
            // nothing.
            if s > 1e-12 * (1.0 + m.abs()) {
                s
            } else if m != 0.0 && j == 0 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let solve = |cols: &[usize]| -> Option<(DVector<f64>, f64, f64)> {
        let mut xs = DMatrix::zeros(n, cols.len());
        for (i, &j) in cols.iter().enumerate() {
            xs.set_column(i, &(x.column(j) / scale[j]));
        }
        let sol = xs.clone().svd(true, true).solve(y, 1e-10).ok()?;
        let r = y - &xs * &sol;
        let ssr = r.dot(&r);
        let lag1: f64 = r.as_slice().windows(2).map(|w| w[0] * w[1]).sum();
        let rho = if ssr > 0.0 {
            (lag1 / ssr).clamp(0.0, 0.999)
        } else {
            0.0
        };
        Some((sol, ssr, rho))
    };
    let mut active: Vec<usize> = Vec::new();
    let mut ssr_prev = y.dot(y);
    let mut sol_kept = DVector::zeros(0);
    while active.len() < MAX_HINT_TERMS {
        let best = (0..p)
            .filter(|j| scale[*j] > 0.0 && !active.contains(j))
            .filter_map(|j| {
                let mut cols = active.clone();
                cols.push(j);
                solve(&cols).map(|s| (j, s))
            })
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        let Some((j, (sol, ssr, rho))) = best else {
            break;
        };
        let dof = n.saturating_sub(active.len() + 1).max(1) as f64;
        let kappa = (1.0 + rho) / (1.0 - rho);
        let s2 = (ssr / dof).max(1e-300);
        if (ssr_prev - ssr) / (s2 * kappa) < FORWARD_ENTRY {
            break;
        }
        active.push(j);
        ssr_prev = ssr;
        sol_kept = sol;
    }
    let mut beta = vec![0.0; p];
    for (i, &j) in active.iter().enumerate() {
        beta[j] = sol_kept[i] / scale[j];
    }
    beta
}

/// The hint for channel `c`: fitted on `cal`, judged on `val`.
pub fn hint(
    cal: &Set,
    cal_out: &[Channels],
    val: &Set,
    val_out: &[Channels],
    c: Channel,
    sigma: &[f64; 5],
) -> ResidualHint {
    let (x, y) = design(cal, cal_out, c);
    let beta = forward(&x, &y);
    let (xv, yv) = design(val, val_out, c);
    let pred = &xv * DVector::from_vec(beta.clone());
    let before: f64 = yv.iter().map(|r| r * r).sum();
    let resid: Vec<f64> = yv.iter().zip(pred.iter()).map(|(a, b)| a - b).collect();
    let after: f64 = resid.iter().map(|r| r * r).sum();
    // κ from the remaining residual's autocorrelation (lag-1, AR(1) form, conservative).
    let s: f64 = resid.iter().map(|r| r * r).sum::<f64>().max(1e-300);
    let l1: f64 = resid.windows(2).map(|w| w[0] * w[1]).sum();
    let rho = (l1 / s).clamp(0.0, 0.999);
    let kappa = (1.0 + rho) / (1.0 - rho);
    let lr = (before - after) / (sigma[c.index()] * sigma[c.index()] * kappa);
    let dof = beta.iter().filter(|b| **b != 0.0).count();
    let threshold = fit::chi2_threshold(dof.max(1));
    let names = feature_names(c);
    let terms: BTreeMap<String, f64> = beta
        .iter()
        .enumerate()
        .filter(|(_, b)| **b != 0.0)
        .map(|(j, b)| (names[j].to_owned(), *b))
        .collect();
    // How far the hint moves its channel on held-out data.
    let moved = (pred.iter().map(|v| v * v).sum::<f64>() / pred.len().max(1) as f64).sqrt();
    ResidualHint {
        signal: c.name().to_owned(),
        terms,
        held_out_lr: lr,
        held_out_threshold: threshold,
        held_out_gain: if before > 0.0 {
            1.0 - after / before
        } else {
            0.0
        },
        significant: lr > threshold
            && before > 0.0
            && after < (1.0 - MIN_HINT_GAIN) * before
            && moved >= sigma[c.index()],
    }
}
