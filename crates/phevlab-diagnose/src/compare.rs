//! Comparing a model signal with its recording: the Eq. (2.24) error, RMSE, bias, correlation,
//! error distribution, final values; the windows in time where a residual departs; and the
//! operating conditions that select those windows.
//!
//! Guarantee: pure functions of equal-length slices; empty or constant inputs give finite
//! results (zero correlation), never a panic.

use crate::protocol::diagnosis::Metrics;

/// Eq. (2.24): (data − model)/max(|data|, |model|)·100, 0 where both are 0.
#[inline]
pub fn eq_2_24_pct(data: f64, model: f64) -> f64 {
    let m = data.abs().max(model.abs());
    if m > 0.0 {
        (data - model) / m * 100.0
    } else {
        0.0
    }
}

pub fn metrics(data: &[f64], model: &[f64]) -> Metrics {
    let n = data.len().min(model.len());
    let nf = n.max(1) as f64;
    let (mut sse, mut bias, mut e_mean, mut e_abs) = (0.0, 0.0, 0.0, 0.0);
    let mut hist = vec![0u32; 10];
    let (md, mm) = (
        data[..n].iter().sum::<f64>() / nf,
        model[..n].iter().sum::<f64>() / nf,
    );
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let r = data[k] - model[k];
        sse += r * r;
        bias += r;
        let e = eq_2_24_pct(data[k], model[k]);
        e_mean += e;
        e_abs += e.abs();
        let bin = (((e + 50.0) / 10.0).floor() as i64).clamp(0, 9) as usize;
        hist[bin] += 1;
        let (dx, dy) = (data[k] - md, model[k] - mm);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    Metrics {
        rmse: (sse / nf).sqrt(),
        bias: bias / nf,
        correlation: if sxx > 0.0 && syy > 0.0 {
            sxy / (sxx * syy).sqrt()
        } else {
            0.0
        },
        error_mean_pct: e_mean / nf,
        error_abs_mean_pct: e_abs / nf,
        error_histogram: hist,
        final_data: data.get(n.wrapping_sub(1)).copied().unwrap_or(0.0),
        final_model: model.get(n.wrapping_sub(1)).copied().unwrap_or(0.0),
    }
}

/// Samples of the centred moving average used to find departures.
pub const SMOOTHING_SAMPLES: usize = 15;

/// Centred moving average over [`SMOOTHING_SAMPLES`].
pub fn smooth(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h = SMOOTHING_SAMPLES / 2;
    let mut prefix = vec![0.0; n + 1];
    for k in 0..n {
        prefix[k + 1] = prefix[k] + x[k];
    }
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(h), (k + h + 1).min(n));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// Windows closer than this, s, are one window.
pub const WINDOW_GAP_S: f64 = 10.0;
/// Windows shorter than this, s, are dropped.
pub const WINDOW_MIN_S: f64 = 3.0;

/// Merges a per-sample flag into [start, end] windows: gaps up to [`WINDOW_GAP_S`] bridged,
/// windows shorter than [`WINDOW_MIN_S`] dropped. Every window of the diagnosis (residual
/// departures, a term's action, the scenarios' truth) is cut by this one rule.
pub fn windows_of(time_s: &[f64], flag: &[bool]) -> Vec<[f64; 2]> {
    let (gap_s, min_s) = (WINDOW_GAP_S, WINDOW_MIN_S);
    let mut w: Vec<[f64; 2]> = Vec::new();
    let dt = if time_s.len() > 1 {
        time_s[1] - time_s[0]
    } else {
        1.0
    };
    for (k, &f) in flag.iter().enumerate() {
        if !f {
            continue;
        }
        let t = time_s[k];
        match w.last_mut() {
            Some(last) if t - last[1] <= gap_s + dt * 1.01 => last[1] = t + dt,
            _ => w.push([t, t + dt]),
        }
    }
    w.retain(|x| x[1] - x[0] >= min_s);
    w
}

/// Where |smoothed x| exceeds `threshold`: the windows in which a residual (or a term's effect)
/// departs from zero (change points at the windows' ends).
pub fn departures(time_s: &[f64], x: &[f64], threshold: f64) -> (Vec<bool>, Vec<[f64; 2]>) {
    let s = smooth(x);
    let flag: Vec<bool> = s.iter().map(|v| v.abs() > threshold).collect();
    let w = windows_of(time_s, &flag);
    let mut inside = vec![false; time_s.len()];
    for (k, t) in time_s.iter().enumerate() {
        inside[k] = w.iter().any(|w| *t >= w[0] && *t < w[1]);
    }
    (inside, w)
}

/// Total length of the intersection over the union of two window sets.
pub fn iou(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let len = |w: &[[f64; 2]]| w.iter().map(|w| w[1] - w[0]).sum::<f64>();
    let mut inter = 0.0;
    for x in a {
        for y in b {
            inter += (x[1].min(y[1]) - x[0].max(y[0])).max(0.0);
        }
    }
    let union = len(a) + len(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        1.0
    }
}

/// One candidate description of where a mismatch happens.
struct Feature<'a> {
    name: &'a str,
    unit: &'a str,
    scale: f64,
    values: &'a [f64],
}

/// The operating conditions that select the `inside` samples: a threshold on SoC, speed,
/// acceleration or battery power that holds inside (≥ 90 %) far more often than outside, and the
/// on/off states (braking, engine) that do.
pub fn conditions(
    inside: &[bool],
    soc: &[f64],
    speed_mps: &[f64],
    accel_mps2: &[f64],
    battery_w: &[f64],
    braking: &[bool],
    engine_on: &[bool],
) -> Vec<String> {
    let n = inside.len();
    let n_in = inside.iter().filter(|&&b| b).count();
    if n_in == 0 {
        return Vec::new();
    }
    if n_in as f64 >= 0.9 * n as f64 {
        return vec!["throughout the recording".to_owned()];
    }
    let mut out = Vec::new();
    let feats = [
        Feature {
            name: "SoC",
            unit: "%",
            scale: 100.0,
            values: soc,
        },
        Feature {
            name: "speed",
            unit: "m/s",
            scale: 1.0,
            values: speed_mps,
        },
        Feature {
            name: "acceleration",
            unit: "m/s²",
            scale: 1.0,
            values: accel_mps2,
        },
        Feature {
            name: "battery power",
            unit: "kW",
            scale: 1e-3,
            values: battery_w,
        },
    ];
    for f in feats {
        let mut vin: Vec<f64> = (0..n).filter(|&k| inside[k]).map(|k| f.values[k]).collect();
        vin.sort_by(f64::total_cmp);
        let hi = vin[(0.9 * (vin.len() - 1) as f64) as usize];
        let lo = vin[(0.1 * (vin.len() - 1) as f64) as usize];
        let frac_out = |pred: &dyn Fn(f64) -> bool| {
            let m: Vec<bool> = (0..n)
                .filter(|&k| !inside[k])
                .map(|k| pred(f.values[k]))
                .collect();
            m.iter().filter(|&&b| b).count() as f64 / m.len().max(1) as f64
        };
        // One decimal, and no "-0.0".
        let show = |v: f64| {
            let r = (v * 10.0).round() / 10.0;
            format!("{:.1}", if r == 0.0 { 0.0 } else { r })
        };
        if frac_out(&|x| x <= hi) < 0.4 {
            out.push(format!(
                "only below {} {} {}",
                show(hi * f.scale),
                f.unit,
                f.name
            ));
        } else if frac_out(&|x| x >= lo) < 0.4 {
            out.push(format!(
                "only above {} {} {}",
                show(lo * f.scale),
                f.unit,
                f.name
            ));
        }
    }
    for (flag, yes, no) in [
        (braking, "only when braking", "only when not braking"),
        (
            engine_on,
            "only with the engine on",
            "only with the engine off",
        ),
    ] {
        let share = |want: bool, on: bool| {
            let m: Vec<bool> = (0..n)
                .filter(|&k| inside[k] == want)
                .map(|k| flag[k] == on)
                .collect();
            m.iter().filter(|&&b| b).count() as f64 / m.len().max(1) as f64
        };
        if share(true, true) >= 0.9 && share(false, true) < 0.5 {
            out.push(yes.to_owned());
        } else if share(true, false) >= 0.9 && share(false, false) < 0.5 {
            out.push(no.to_owned());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_and_windows() {
        assert_eq!(eq_2_24_pct(2.0, 1.0), 50.0);
        assert_eq!(eq_2_24_pct(0.0, 0.0), 0.0);
        let t: Vec<f64> = (0..100).map(f64::from).collect();
        let x: Vec<f64> = (0..100)
            .map(|k| if (40..70).contains(&k) { 1.0 } else { 0.0 })
            .collect();
        let (_, w) = departures(&t, &x, 0.5);
        assert_eq!(w.len(), 1);
        assert!(
            (w[0][0] - 40.0).abs() <= 1.0 && (w[0][1] - 70.0).abs() <= 1.0,
            "{w:?}"
        );
        assert!((iou(&w, &[[40.0, 70.0]]) - 1.0).abs() < 0.1);
        let m = metrics(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]);
        assert_eq!(m.rmse, 0.0);
        assert!((m.correlation - 1.0).abs() < 1e-12);
    }

    #[test]
    fn conditions_name_a_soc_threshold() {
        let n = 200;
        let soc: Vec<f64> = (0..n).map(|k| 0.3 - 0.0005 * k as f64).collect();
        let inside: Vec<bool> = soc.iter().map(|&s| s < 0.25).collect();
        let z = vec![0.0; n];
        let f = vec![false; n];
        let c = conditions(&inside, &soc, &z, &z, &z, &f, &f);
        assert!(
            c.iter()
                .any(|c| c.starts_with("only below") && c.contains("SoC")),
            "{c:?}"
        );
    }
}
