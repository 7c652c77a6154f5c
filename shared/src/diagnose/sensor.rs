//! Sensor models as nuisance terms, fitted per channel before any physics term is tried and
//! reported apart from physics. A logger stamps channels from several ECUs and devices (field
//! notes, "Vehicle data loggers"): the logged speed is re-timed onto the force inputs' clock (it
//! is an input of every component); each compared output — battery current, terminal voltage,
//! fuel rate — is compared through the same sensor model as the recording, applied to the
//! model's output: a pure delay that may drift (CAN latency, a device clock of its own), a
//! first-order lag (the fuel rate: an ECU's filtered estimate or a flow meter), a zero-order hold
//! where a channel updates less often than the log, and lost frames (a repeated value where the
//! model moved by far more than the noise) left out of every comparison.
//!
//! Offsets and gains are not nuisance here: a fuel gain is `fuel_map_scale`, a current offset is
//! `current_sensor_bias`, a voltage offset is `ocv_offset` — the library names them, and a sensor
//! model that took them would hide them. The timing models are profiled against a free gain and
//! offset, so a level error in the model does not bend them.
//!
//! Guarantees: a sensor model moves no total (delay, lag and hold have unit gain at DC); the
//! identity model leaves a replay bit for bit; a model is kept only where it cuts the channel's
//! residual by [`MIN_SENSOR_CUT`]; fitting never sees a library term.

use super::model::{self, Channels, Prepared, Terms};
use super::recording::Recording;
use crate::protocol::diagnosis::SensorModel;
use crate::vehicle::Vehicle;

/// The delays tried, s: a logger's channels are misaligned by up to a few seconds.
pub const DELAY_RANGE_S: (f64, f64) = (-2.0, 4.0);
/// Steps of the delay grid, s (refined tenfold around the best).
const DELAY_STEP_S: f64 = 0.1;
/// Largest clock drift tried, s per s (1,000 ppm: a cheap device's crystal and then some).
pub const DRIFT_MAX: f64 = 1e-3;
const DRIFT_LEVELS: usize = 9;
/// First-order lags tried on the fuel rate, s.
pub const LAG_LEVELS_S: [f64; 12] = [
    0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0,
];
/// A sensor model is kept only where it cuts the channel's (gain- and offset-profiled) sum of
/// squares by this fraction; otherwise the channel is compared as logged.
pub const MIN_SENSOR_CUT: f64 = 0.02;
/// The longest hold (ticks between a channel's updates) looked for.
const MAX_HOLD_TICKS: usize = 10;
/// The channels that get an output sensor model (indices into [`model::CHANNELS`]).
const OUTPUT_CHANNELS: [usize; 4] = [0, 1, 2, 3];
const SOC: usize = 2;
const FUEL: usize = 3;
const SPEED: usize = 4;

/// One channel's sensor model on one recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChannelSensor {
    /// The recording lags the model by delay_s + drift·(t − t₀), s.
    pub delay_s: f64,
    pub drift: f64,
    /// First-order lag, s (0: none).
    pub lag_s: f64,
    /// Ticks between the channel's updates (0 or 1: every tick).
    pub hold_ticks: usize,
    /// Where the logged channel took a new value (only with a hold).
    pub updates: Vec<bool>,
    /// Samples that repeat a lost frame's value, left out of every comparison.
    pub stale: Vec<bool>,
    /// Where the logged value is exactly zero: a gated channel (injectors off) says nothing of
    /// the rate, and the model is compared as zero there (only with a lag).
    pub gate: Vec<bool>,
    /// Relative cut of the channel's profiled sum of squares the model brought.
    pub cut: f64,
}

impl ChannelSensor {
    fn is_identity(&self) -> bool {
        self.delay_s == 0.0
            && self.drift == 0.0
            && self.lag_s == 0.0
            && self.hold_ticks <= 1
            && self.gate.is_empty()
    }

    /// The model's channel `x` as this sensor would log it.
    pub fn observe(&self, x: &mut [f64], dt_s: f64) {
        if self.is_identity() {
            return;
        }
        transform(x, dt_s, self.delay_s, self.drift, self.lag_s);
        if self.hold_ticks > 1 && self.updates.len() == x.len() {
            let mut held = x.first().copied().unwrap_or(0.0);
            for (k, v) in x.iter_mut().enumerate() {
                if self.updates[k] || k == 0 {
                    held = *v;
                }
                *v = held;
            }
        }
        for (v, g) in x.iter_mut().zip(&self.gate) {
            if *g {
                *v = 0.0;
            }
        }
    }
}

/// The sensor models of one recording: the logged speed's re-timing onto the inputs' clock, and
/// per fitted channel the model applied to the model's output.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// The logged speed lagged the force inputs by speed_delay_s + speed_drift·(t − t₀), s; the
    /// recording the diagnosis uses is re-timed by that much.
    pub speed_delay_s: f64,
    pub speed_drift: f64,
    pub speed_cut: f64,
    pub channels: [ChannelSensor; 5],
}

impl Observation {
    /// The model's outputs as the recording's sensors would log them.
    pub fn apply(&self, rec: &Recording, out: &mut Channels) {
        for c in OUTPUT_CHANNELS {
            let s = &self.channels[c];
            if s.is_identity() {
                continue;
            }
            let x = match c {
                0 => &mut out.current_a,
                1 => &mut out.voltage_v,
                2 => &mut out.soc,
                _ => &mut out.fuel_gps,
            };
            s.observe(x, rec.dt_s);
            if c == SOC {
                // A delay moves the windows' means: their offsets are profiled again.
                model::profile_soc_offsets(&rec.soc, &mut out.soc, rec.dt_s);
            }
        }
    }

    /// Whether sample k of channel c takes part in comparisons (not a lost frame's repeat).
    #[inline]
    pub fn valid(&self, c: usize, k: usize) -> bool {
        !self.channels[c].stale.get(k).copied().unwrap_or(false)
    }

    /// The models in the report's form (only those that are not the identity).
    pub fn report(&self, recording: &str) -> Vec<SensorModel> {
        let mut v = Vec::new();
        if self.speed_delay_s != 0.0 || self.speed_drift != 0.0 {
            v.push(SensorModel {
                recording: recording.to_owned(),
                channel: model::CHANNELS[SPEED].to_owned(),
                delay_s: self.speed_delay_s,
                drift_ppm: self.speed_drift * 1e6,
                lag_s: 0.0,
                hold_ticks: 1,
                lost_frames: 0,
                residual_cut: self.speed_cut,
            });
        }
        for (c, s) in self.channels.iter().enumerate() {
            let stale = s.stale.iter().filter(|x| **x).count();
            if s.is_identity() && stale == 0 {
                continue;
            }
            v.push(SensorModel {
                recording: recording.to_owned(),
                channel: model::CHANNELS[c].to_owned(),
                delay_s: s.delay_s,
                drift_ppm: s.drift * 1e6,
                lag_s: s.lag_s,
                hold_ticks: s.hold_ticks.max(1),
                lost_frames: stale,
                residual_cut: s.cut,
            });
        }
        v
    }
}

/// Delays `x` by d(t) = delay + drift·t (linear interpolation, the first and last values held
/// beyond the ends), then passes it through a first-order lag, in place.
fn transform(x: &mut [f64], dt_s: f64, delay_s: f64, drift: f64, lag_s: f64) {
    let n = x.len();
    if n == 0 {
        return;
    }
    if delay_s != 0.0 || drift != 0.0 {
        let src = x.to_vec();
        for (k, v) in x.iter_mut().enumerate() {
            let t = k as f64 * dt_s;
            let q = (t - delay_s - drift * t) / dt_s;
            *v = interpolate(&src, q);
        }
    }
    if lag_s > 0.0 {
        let a = (-dt_s / lag_s).exp();
        let mut state = x[0];
        for v in x.iter_mut() {
            state = a * state + (1.0 - a) * *v;
            *v = state;
        }
    }
}

#[inline]
fn interpolate(x: &[f64], q: f64) -> f64 {
    let n = x.len();
    if q <= 0.0 {
        return x[0];
    }
    let j = q.floor() as usize;
    if j + 1 >= n {
        return x[n - 1];
    }
    let w = q - j as f64;
    x[j] * (1.0 - w) + x[j + 1] * w
}

/// Σ(y − g·x − c)² at the least-squares gain g and offset c, over the samples `use_k` allows.
fn profiled_ssr(y: &[f64], x: &[f64], use_k: &dyn Fn(usize) -> bool) -> f64 {
    let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..y.len().min(x.len()) {
        if !use_k(k) {
            continue;
        }
        let (a, b) = (x[k], y[k]);
        n += 1.0;
        sx += a;
        sy += b;
        sxx += a * a;
        sxy += a * b;
        syy += b * b;
    }
    if n < 3.0 {
        return 0.0;
    }
    let vxx = sxx - sx * sx / n;
    let vxy = sxy - sx * sy / n;
    let vyy = syy - sy * sy / n;
    if vxx <= 1e-300 {
        return vyy.max(0.0);
    }
    (vyy - vxy * vxy / vxx).max(0.0)
}

/// The delay and drift that best align `model` (transformed with `lag_s`) with `data`: a grid
/// over the delay at zero drift, then over the drift at the best delay, then a fine delay step.
/// Returns (delay, drift, ssr).
fn align(
    data: &[f64],
    model: &[f64],
    dt_s: f64,
    lag_s: f64,
    use_k: &dyn Fn(usize) -> bool,
) -> (f64, f64, f64) {
    let mut buf = vec![0.0; model.len()];
    let mut cost = |d: f64, e: f64| {
        buf.copy_from_slice(model);
        transform(&mut buf, dt_s, d, e, lag_s);
        profiled_ssr(data, &buf, use_k)
    };
    let steps = ((DELAY_RANGE_S.1 - DELAY_RANGE_S.0) / DELAY_STEP_S).round() as usize;
    let mut best = (0.0, 0.0, cost(0.0, 0.0));
    for i in 0..=steps {
        let d = DELAY_RANGE_S.0 + i as f64 * DELAY_STEP_S;
        let c = cost(d, 0.0);
        if c < best.2 {
            best = (d, 0.0, c);
        }
    }
    // Drift only where the recording is long enough for it to move the delay by a step.
    let span_s = model.len() as f64 * dt_s;
    if DRIFT_MAX * span_s > DELAY_STEP_S {
        let d0 = best.0;
        for i in 0..DRIFT_LEVELS {
            let e = -DRIFT_MAX + 2.0 * DRIFT_MAX * i as f64 / (DRIFT_LEVELS - 1) as f64;
            // The delay at the recording's middle stays near the one found without drift.
            for j in -3..=3 {
                let d = d0 - e * span_s / 2.0 + j as f64 * DELAY_STEP_S;
                let c = cost(d, e);
                if c < best.2 {
                    best = (d, e, c);
                }
            }
        }
    }
    let (d0, e0) = (best.0, best.1);
    for j in -9..=9 {
        let d = d0 + j as f64 * DELAY_STEP_S / 10.0;
        let c = cost(d, e0);
        if c < best.2 {
            best = (d, e0, c);
        }
    }
    best
}

/// The noise scale of a residual: MAD of its first differences, as `fit::noise_scale`.
fn noise_of(data: &[f64], model: &[f64]) -> f64 {
    let mut d: Vec<f64> = (1..data.len().min(model.len()))
        .map(|k| ((data[k] - model[k]) - (data[k - 1] - model[k - 1])).abs())
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    1.4826 * d[d.len() / 2] / std::f64::consts::SQRT_2
}

/// Lost frames: an exact repeat of the previous logged value where the model moved by more
/// than five noise scales (and five quanta).
fn stale_frames(data: &[f64], model: &[f64], sigma: f64) -> Vec<bool> {
    let n = data.len().min(model.len());
    let quantum = (1..n)
        .map(|k| (data[k] - data[k - 1]).abs())
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let quantum = if quantum.is_finite() { quantum } else { 0.0 };
    let big = 5.0 * sigma.max(quantum);
    let mut out = vec![false; n];
    let mut any = false;
    for k in 1..n {
        if data[k] == data[k - 1] && data[k] != 0.0 && (model[k] - model[k - 1]).abs() > big {
            out[k] = true;
            any = true;
        }
    }
    if any {
        out
    } else {
        Vec::new()
    }
}

/// A channel that updates every N ticks: where the model moves by more than the logged
/// channel's quantum between ticks, the logged value repeats exactly on many ticks, and the gaps
/// between its changes are mostly N ≥ 2. Returns N (1: it updates every tick) and where it
/// updated.
fn hold_of(data: &[f64], model: &[f64]) -> (usize, Vec<bool>) {
    let n = data.len().min(model.len());
    let quantum = (1..n)
        .map(|k| (data[k] - data[k - 1]).abs())
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if !quantum.is_finite() {
        return (1, Vec::new());
    }
    let (mut moving, mut repeats) = (0usize, 0usize);
    for k in 1..n {
        if data[k] != 0.0 && data[k - 1] != 0.0 && (model[k] - model[k - 1]).abs() > 2.0 * quantum {
            moving += 1;
            repeats += usize::from(data[k] == data[k - 1]);
        }
    }
    if moving < 50 || (repeats as f64) < 0.3 * moving as f64 {
        return (1, Vec::new());
    }
    let mut counts = [0usize; MAX_HOLD_TICKS + 2];
    let mut last = 0usize;
    for k in 1..n {
        if data[k] != data[k - 1] {
            let gap = k - last;
            if gap <= MAX_HOLD_TICKS + 1 && data[k] != 0.0 && data[k - 1] != 0.0 {
                counts[gap] += 1;
            }
            last = k;
        }
    }
    let total: usize = counts.iter().sum();
    let (hold, top) = counts
        .iter()
        .enumerate()
        .skip(1)
        .max_by_key(|(_, c)| **c)
        .map_or((1, 0), |(g, c)| (g, *c));
    if hold < 2 || top * 2 < total {
        return (1, Vec::new());
    }
    let mut updates = vec![false; n];
    let mut since = 0usize;
    for k in 0..n {
        since += 1;
        if k == 0 || data[k] != data[k - 1] || since >= hold {
            updates[k] = true;
            since = 0;
        }
    }
    (hold, updates)
}

/// Increments of the model's speed channel: one step's change inside a re-anchored window, 0
/// across an anchor (where the step is not the forces' doing).
fn speed_increments(model_speed: &[f64], dt_s: f64) -> (Vec<f64>, Vec<bool>) {
    let window = ((model::SPEED_WINDOW_S / dt_s).round() as usize).max(2);
    let n = model_speed.len();
    let mut inc = vec![0.0; n];
    let mut ok = vec![false; n];
    for k in 0..n.saturating_sub(1) {
        if (k + 1) % window != 0 {
            inc[k] = model_speed[k + 1] - model_speed[k];
            ok[k] = true;
        }
    }
    (inc, ok)
}

/// The recording with its speed re-timed by d(t) = delay + drift·t: v_new(t) = v(t + d(t)).
fn retimed(rec: &Recording, delay_s: f64, drift: f64) -> Recording {
    let mut r = rec.clone();
    if delay_s == 0.0 && drift == 0.0 {
        return r;
    }
    let dt = rec.dt_s;
    r.speed_mps = (0..rec.len())
        .map(|k| {
            let t = k as f64 * dt;
            interpolate(&rec.speed_mps, (t + delay_s + drift * t) / dt).max(0.0)
        })
        .collect();
    r
}

/// The speed's re-timing: the model's one-step speed changes (from the logged forces) against
/// the logged speed's, at the delay and drift that align them best (gain and offset profiled:
/// a mass or road-load error scales or shifts the forces, it does not move them in time).
fn speed_alignment(vehicle: &Vehicle, rec: &Recording) -> (f64, f64, f64) {
    let p = Prepared::new(vehicle, rec);
    let mut out = Channels::default();
    model::components(vehicle, rec, &p, &Terms::nominal(vehicle), None, &mut out);
    let (inc, ok) = speed_increments(&out.speed_mps, rec.dt_s);
    let n = rec.len();
    let data: Vec<f64> = (0..n)
        .map(|k| {
            if k + 1 < n {
                rec.speed_mps[k + 1] - rec.speed_mps[k]
            } else {
                0.0
            }
        })
        .collect();
    // Moving samples only (at rest both are zero and say nothing of time).
    let moving = |k: usize| ok[k] && (rec.speed_mps[k] > 0.5 || inc[k].abs() > 0.05);
    let identity = profiled_ssr(&data, &inc, &moving);
    let (d, e, c) = align(&data, &inc, rec.dt_s, 0.0, &moving);
    let cut = if identity > 0.0 {
        1.0 - c / identity
    } else {
        0.0
    };
    if cut >= MIN_SENSOR_CUT {
        (d, e, cut)
    } else {
        (0.0, 0.0, 0.0)
    }
}

/// The sensor models of a diagnosis: calibration and held-out recordings re-timed, and one
/// [`Observation`] for each. The fuel lag is one for all (one sensor); delays, drifts, holds and
/// lost frames are per recording (a logger restarts its clocks with each drive).
#[derive(Debug)]
pub struct Fitted {
    pub cal: Vec<Recording>,
    pub val: Vec<Recording>,
    pub cal_obs: Vec<Observation>,
    pub val_obs: Vec<Observation>,
}

/// Fits the sensor models against the model without terms.
pub fn fit(vehicle: &Vehicle, cal: &[Recording], val: &[Recording]) -> Fitted {
    let nominal = Terms::nominal(vehicle);
    // 1. The speed onto the inputs' clock.
    let retime = |recs: &[Recording]| -> (Vec<Recording>, Vec<Observation>) {
        recs.iter()
            .map(|r| {
                let (d, e, cut) = speed_alignment(vehicle, r);
                let obs = Observation {
                    speed_delay_s: d,
                    speed_drift: e,
                    speed_cut: cut,
                    ..Observation::default()
                };
                (retimed(r, d, e), obs)
            })
            .unzip()
    };
    let (cal_r, mut cal_obs) = retime(cal);
    let (val_r, mut val_obs) = retime(val);
    // 2. The nominal replay of every (re-timed) recording.
    let replay = |recs: &[Recording]| -> Vec<Channels> {
        recs.iter()
            .map(|r| {
                let p = Prepared::new(vehicle, r);
                let mut o = Channels::default();
                model::components(vehicle, r, &p, &nominal, None, &mut o);
                o
            })
            .collect()
    };
    let cal_out = replay(&cal_r);
    let val_out = replay(&val_r);
    // 3. Lost frames and holds per recording and channel.
    for (recs, outs, obs) in [
        (&cal_r, &cal_out, &mut cal_obs),
        (&val_r, &val_out, &mut val_obs),
    ] {
        for ((r, o), ob) in recs.iter().zip(outs.iter()).zip(obs.iter_mut()) {
            for c in OUTPUT_CHANNELS {
                let (data, m) = (model::recorded(r, c), o.get(c));
                let (hold, updates) = hold_of(data, m);
                if hold > 1 {
                    // A held channel repeats by design: its repeats are not lost frames.
                    ob.channels[c].hold_ticks = hold;
                    ob.channels[c].updates = updates;
                } else {
                    ob.channels[c].stale = stale_frames(data, m, noise_of(data, m));
                }
            }
        }
    }
    // 4. The fuel lag, one for all calibration recordings: each lag with its best delays.
    let fuel_gate = |r: &Recording| -> Vec<bool> { r.fuel_gps.iter().map(|f| *f == 0.0).collect() };
    let channel_cost = |r: &Recording, o: &Channels, ob: &Observation, c: usize, lag: f64| {
        let data = model::recorded(r, c);
        let s = &ob.channels[c];
        let gate = if c == FUEL && lag > 0.0 {
            fuel_gate(r)
        } else {
            Vec::new()
        };
        let use_k = |k: usize| {
            !s.stale.get(k).copied().unwrap_or(false) && !gate.get(k).copied().unwrap_or(false)
        };
        let m = o.get(c);
        // A hold is applied after the delay and lag: align on the held model.
        if s.hold_ticks > 1 {
            let held_cost = |d: f64, e: f64| {
                let probe = ChannelSensor {
                    delay_s: d,
                    drift: e,
                    lag_s: lag,
                    hold_ticks: s.hold_ticks,
                    updates: s.updates.clone(),
                    ..ChannelSensor::default()
                };
                let mut x = m.to_vec();
                probe.observe(&mut x, r.dt_s);
                profiled_ssr(data, &x, &use_k)
            };
            let (d, e, _) = align(data, m, r.dt_s, lag, &use_k);
            (d, e, held_cost(d, e))
        } else {
            align(data, m, r.dt_s, lag, &use_k)
        }
    };
    let identity_cost = |r: &Recording, o: &Channels, ob: &Observation, c: usize| {
        let s = &ob.channels[c];
        let use_k = |k: usize| !s.stale.get(k).copied().unwrap_or(false);
        let mut x = o.get(c).to_vec();
        if s.hold_ticks > 1 {
            let probe = ChannelSensor {
                hold_ticks: s.hold_ticks,
                updates: s.updates.clone(),
                ..ChannelSensor::default()
            };
            probe.observe(&mut x, r.dt_s);
        }
        profiled_ssr(model::recorded(r, c), &x, &use_k)
    };
    let mut best_lag = (0.0, f64::INFINITY);
    for lag in LAG_LEVELS_S {
        let total: f64 = cal_r
            .iter()
            .zip(&cal_out)
            .zip(&cal_obs)
            .map(|((r, o), ob)| channel_cost(r, o, ob, FUEL, lag).2)
            .sum();
        if total < best_lag.1 {
            best_lag = (lag, total);
        }
    }
    let fuel_identity: f64 = cal_r
        .iter()
        .zip(&cal_out)
        .zip(&cal_obs)
        .map(|((r, o), ob)| identity_cost(r, o, ob, FUEL))
        .sum();
    let fuel_lag = if fuel_identity > 0.0 && best_lag.1 < (1.0 - MIN_SENSOR_CUT) * fuel_identity {
        best_lag.0
    } else {
        0.0
    };
    // 5. Delays (and drifts) per recording and channel, with that lag.
    for (recs, outs, obs) in [
        (&cal_r, &cal_out, &mut cal_obs),
        (&val_r, &val_out, &mut val_obs),
    ] {
        for ((r, o), ob) in recs.iter().zip(outs.iter()).zip(obs.iter_mut()) {
            for c in OUTPUT_CHANNELS {
                let lag = if c == FUEL { fuel_lag } else { 0.0 };
                let identity = identity_cost(r, o, ob, c);
                let (d, e, cost) = channel_cost(r, o, ob, c, lag);
                let s = &mut ob.channels[c];
                if identity > 0.0 && cost < (1.0 - MIN_SENSOR_CUT) * identity {
                    s.delay_s = d;
                    s.drift = e;
                    s.lag_s = lag;
                    s.cut = 1.0 - cost / identity;
                    if c == FUEL && lag > 0.0 {
                        s.gate = fuel_gate(r);
                    }
                } else if s.hold_ticks > 1 {
                    s.cut = 0.0;
                }
            }
        }
    }
    Fitted {
        cal: cal_r,
        val: val_r,
        cal_obs,
        val_obs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_delay_and_lag_are_found_against_a_wrong_gain() {
        // A model signal, and a recording of it at 0.8 of its level, 1.3 s late through a 1.5 s
        // lag: the alignment finds the timing whatever the gain.
        let dt = 1.0;
        let model: Vec<f64> = (0..600)
            .map(|k| {
                let t = k as f64;
                (t / 17.0).sin().max(0.0) + 0.5 * (t / 5.0).cos().abs()
            })
            .collect();
        let mut data = model.clone();
        transform(&mut data, dt, 1.3, 0.0, 1.5);
        for v in &mut data {
            *v *= 0.8;
        }
        let all = |_k: usize| true;
        let mut best = (0.0, 0.0, f64::INFINITY, 0.0);
        for lag in LAG_LEVELS_S {
            let (d, e, c) = align(&data, &model, dt, lag, &all);
            if c < best.2 {
                best = (d, e, c, lag);
            }
        }
        assert!((best.0 - 1.3).abs() < 0.06, "delay {}", best.0);
        assert!((best.3 - 1.5).abs() < 1e-9, "lag {}", best.3);
        assert!(best.1.abs() < 1e-12, "drift {}", best.1);
    }

    #[test]
    fn the_identity_leaves_a_replay_untouched_and_a_delay_moves_no_total() {
        let s = ChannelSensor::default();
        let mut x: Vec<f64> = (0..100).map(|k| (k as f64 * 0.3).sin() + 1.0).collect();
        let before = x.clone();
        s.observe(&mut x, 1.0);
        assert_eq!(x, before);
        let d = ChannelSensor {
            delay_s: 0.7,
            lag_s: 1.0,
            ..ChannelSensor::default()
        };
        // A pulse in the middle keeps its area through a delay and a lag.
        let mut p = vec![0.0; 100];
        p[40] = 1.0;
        d.observe(&mut p, 1.0);
        let area: f64 = p.iter().sum();
        assert!((area - 1.0).abs() < 1e-9, "area {area}");
    }
}
