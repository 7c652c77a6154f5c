//! When nothing in the library explains a mismatch: a sparse regression (sequentially thresholded
//! least squares) of a channel's residual on physical features, fitted on calibration and tested
//! on held-out recordings, as a hint of the missing term's form.
//!
//! Guarantee: the hint names only features whose standardised coefficient survives the
//! threshold; it is called significant only if it predicts held-out residuals (the same
//! known-noise likelihood ratio as the candidate terms).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::fit::{self, Set};
use super::model::{self, Channels};
use crate::protocol::diagnosis::ResidualHint;

/// Names of the features, in column order.
pub const FEATURES: [&str; 9] = [
    "1",
    "v",
    "v²",
    "a",
    "SoC",
    "I",
    "P_batt",
    "temperature",
    "engine_on",
];
/// Standardised coefficients below this fraction of the largest are dropped.
const THRESHOLD: f64 = 0.1;

fn features(rec: &super::recording::Recording, p: &model::Prepared, k: usize) -> [f64; 9] {
    let v = rec.speed_mps[k];
    let a = if k + 1 < p.n {
        (rec.speed_mps[k + 1] - v) / p.dt_s
    } else {
        0.0
    };
    [
        1.0,
        v,
        v * v,
        a,
        p.soc[k],
        rec.current_a[k],
        rec.current_a[k] * rec.voltage_v[k],
        rec.temp_c.as_ref().map_or(25.0, |t| t[k]),
        if p.engine_radps[k] > 0.0 { 1.0 } else { 0.0 },
    ]
}

fn design(set: &Set, out: &[Channels], c: usize) -> (DMatrix<f64>, DVector<f64>) {
    let n = set.samples();
    let mut x = DMatrix::zeros(n, FEATURES.len());
    let mut y = DVector::zeros(n);
    let mut row = 0;
    for ((rec, p), ch) in set.recs.iter().zip(out) {
        let (m, d) = (ch.get(c), model::recorded(rec, c));
        for k in 0..p.n {
            let f = features(rec, p, k);
            for (j, v) in f.iter().enumerate() {
                x[(row, j)] = *v;
            }
            y[row] = d[k] - m[k];
            row += 1;
        }
    }
    (x, y)
}

/// STLSQ on standardised columns; returns coefficients in feature units (zeros where dropped).
fn stlsq(x: &DMatrix<f64>, y: &DVector<f64>) -> Vec<f64> {
    let p = x.ncols();
    let n = x.nrows().max(1) as f64;
    let scale: Vec<f64> = (0..p)
        .map(|j| {
            let col = x.column(j);
            let m = col.sum() / n;
            let s = (col.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n).sqrt();
            if j == 0 {
                1.0
            } else if s > 1e-12 {
                s
            } else {
                0.0
            }
        })
        .collect();
    let mut active: Vec<bool> = scale.iter().map(|&s| s > 0.0).collect();
    let mut beta = vec![0.0; p];
    for _ in 0..10 {
        let cols: Vec<usize> = (0..p).filter(|&j| active[j]).collect();
        if cols.is_empty() {
            break;
        }
        let mut xs = DMatrix::zeros(x.nrows(), cols.len());
        for (i, &j) in cols.iter().enumerate() {
            xs.set_column(i, &(x.column(j) / scale[j]));
        }
        let Ok(sol) = xs.clone().svd(true, true).solve(y, 1e-10) else {
            break;
        };
        let big = sol.iter().map(|v| v.abs()).fold(0.0, f64::max);
        beta = vec![0.0; p];
        let mut changed = false;
        for (i, &j) in cols.iter().enumerate() {
            if sol[i].abs() < THRESHOLD * big {
                active[j] = false;
                changed = true;
            } else {
                beta[j] = sol[i] / scale[j];
            }
        }
        if !changed {
            break;
        }
    }
    beta
}

/// The hint for channel `c`: fitted on `cal`, judged on `val`.
pub fn hint(
    cal: &Set,
    cal_out: &[Channels],
    val: &Set,
    val_out: &[Channels],
    c: usize,
    sigma: &[f64; 5],
) -> ResidualHint {
    let (x, y) = design(cal, cal_out, c);
    let beta = stlsq(&x, &y);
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
    let lr = (before - after) / (sigma[c] * sigma[c] * kappa);
    let dof = beta.iter().filter(|b| **b != 0.0).count();
    let threshold = fit::chi2_threshold(dof.max(1));
    let terms: BTreeMap<String, f64> = beta
        .iter()
        .enumerate()
        .filter(|(_, b)| **b != 0.0)
        .map(|(j, b)| (FEATURES[j].to_owned(), *b))
        .collect();
    ResidualHint {
        signal: model::CHANNELS[c].to_owned(),
        terms,
        held_out_lr: lr,
        held_out_threshold: threshold,
        significant: lr > threshold
            && before > 0.0
            && after < (1.0 - fit::MIN_HELD_OUT_GAIN) * before,
    }
}
