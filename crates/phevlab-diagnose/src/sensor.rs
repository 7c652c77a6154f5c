//! Sensor models as nuisance terms, fitted per channel before any physics term is tried and
//! reported apart from physics. A logger stamps channels from several ECUs and devices (field
//! notes, "Vehicle data loggers"), so each compared channel — battery current, terminal voltage,
//! SoC, fuel rate, speed — is compared with the recording through the sensor model its logger
//! put between them, applied to the model's output: a pure delay that may drift (CAN latency, a
//! device clock of its own), a first-order lag (the fuel rate: an ECU's filtered estimate or a
//! flow meter; the speed: a tick's mean is a smoothing of what the forces do within it), a
//! zero-order hold where a channel updates less often than the log, and lost frames (a repeated
//! value where the model moved by far more than the noise) left out of every comparison. The
//! speed channel integrates the forces from its anchors, so its sensor acts on the model's
//! one-step speed changes, which are then integrated again from the same anchors.
//!
//! Offsets and gains are not nuisance here: a fuel gain is `fuel_map_scale`, a current offset is
//! `current_sensor_bias`, a voltage offset is `ocv_offset` — the library names them, and a sensor
//! model that took them would hide them. The timing models are profiled against a free gain and
//! offset, so a level error in the model does not bend them.
//!
//! Guarantees: a sensor model moves no total (delay, lag and hold have unit gain at DC); the
//! identity model leaves a replay bit for bit; a model is kept only where it cuts the channel's
//! residual by [`MIN_SENSOR_CUT`]; fitting never sees a library term.

use super::model::{self, Channel, Channels, Prepared, Terms};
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
pub const MIN_SENSOR_CUT: f64 = 0.05;
/// The speed channel's delay is kept only where it cuts its changes' sum of squares by this.
pub const MIN_SPEED_TIMING_CUT: f64 = 0.2;
/// A re-timing of the logged speed is kept only where it cuts the speed changes' profiled sum of
/// squares by this fraction (interpolating the recording smooths its noise, which alone cuts it
/// by up to a third).
pub const MIN_RETIMING_CUT: f64 = 0.4;
/// The longest hold (ticks between a channel's updates) looked for.
const MAX_HOLD_TICKS: usize = 10;
/// The channels compared on their levels; the speed is
/// compared on its one-step changes.
const OUTPUT_CHANNELS: [Channel; 4] = [
    Channel::Current,
    Channel::Voltage,
    Channel::Soc,
    Channel::Fuel,
];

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

/// The sensor models of one recording, one per compared channel. The speed's acts on the
/// model's one-step speed changes, integrated again from the channel's anchors.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    pub channels: [ChannelSensor; 5],
    /// Ticks the engine started or stopped in, left out of the current and fuel comparisons.
    pub partial_ticks: usize,
    /// The speed channel's anchors (where its integration restarts from the logged speed).
    pub speed_anchor: Vec<bool>,
}

impl Observation {
    /// The model's outputs as the recording's sensors would log them.
    pub fn apply(&self, rec: &Recording, out: &mut Channels) {
        for c in OUTPUT_CHANNELS {
            let s = &self.channels[c.index()];
            if s.is_identity() {
                continue;
            }
            let x = match c {
                Channel::Current => &mut out.current_a,
                Channel::Voltage => &mut out.voltage_v,
                Channel::Soc => &mut out.soc,
                Channel::Fuel => &mut out.fuel_gps,
                Channel::Speed => continue,
            };
            s.observe(x, rec.dt_s);
            if c == Channel::Soc {
                // A delay moves the windows' means: their offsets are profiled again.
                model::profile_soc_offsets(&rec.soc, &mut out.soc, rec.dt_s);
            }
        }
        let s = &self.channels[Channel::Speed.index()];
        if !s.is_identity() && self.speed_anchor.len() == out.speed_mps.len() {
            let mut inc = model::speed_steps(&out.speed_mps, &self.speed_anchor);
            s.observe(&mut inc, rec.dt_s);
            for k in 1..out.speed_mps.len() {
                if !self.speed_anchor[k] {
                    out.speed_mps[k] = (out.speed_mps[k - 1] + inc[k - 1]).max(0.0);
                }
            }
        }
    }

    /// Whether sample k of channel c takes part in comparisons (not a lost frame's repeat).
    #[inline]
    pub fn valid(&self, c: Channel, k: usize) -> bool {
        !self.channels[c.index()]
            .stale
            .get(k)
            .copied()
            .unwrap_or(false)
    }

    /// The models in the report's form (only those that are not the identity).
    pub fn report(&self, recording: &str) -> Vec<SensorModel> {
        let mut v = Vec::new();
        for (c, s) in Channel::ALL.into_iter().zip(&self.channels) {
            let stale = s.stale.iter().filter(|x| **x).count();
            if s.is_identity() && stale == 0 {
                continue;
            }
            v.push(SensorModel {
                recording: recording.to_owned(),
                channel: c.name().to_owned(),
                delay_s: s.delay_s,
                drift_ppm: s.drift * 1e6,
                lag_s: s.lag_s,
                hold_ticks: s.hold_ticks.max(1),
                lost_frames: stale,
                partial_ticks: if c == Channel::Current || c == Channel::Fuel {
                    self.partial_ticks
                } else {
                    0
                },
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
    compare: Compare,
    use_k: &dyn Fn(usize) -> bool,
) -> (f64, f64, f64) {
    let mut buf = vec![0.0; model.len()];
    search(model.len() as f64 * dt_s, |d: f64, e: f64| {
        buf.copy_from_slice(model);
        transform(&mut buf, dt_s, d, e, lag_s);
        ssr(compare, data, &buf, use_k)
    })
}

/// What a timing is read from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Compare {
    /// The series as they are (the speed's one-step changes already are changes).
    Levels,
    /// Their one-step changes: a timing shows in a channel's fast changes, while a physics
    /// error (an offset, a gain, a slow function of the state) mostly does not, so it cannot
    /// bend the timing.
    Changes,
}

/// [`profiled_ssr`] of the series or of their one-step changes.
fn ssr(compare: Compare, data: &[f64], x: &[f64], use_k: &dyn Fn(usize) -> bool) -> f64 {
    match compare {
        Compare::Levels => profiled_ssr(data, x, use_k),
        Compare::Changes => {
            let n = data.len().min(x.len());
            let dd: Vec<f64> = (0..n)
                .map(|k| if k > 0 { data[k] - data[k - 1] } else { 0.0 })
                .collect();
            let dx: Vec<f64> = (0..n)
                .map(|k| if k > 0 { x[k] - x[k - 1] } else { 0.0 })
                .collect();
            profiled_ssr(&dd, &dx, &|k| k > 0 && use_k(k) && use_k(k - 1))
        }
    }
}

/// The grid search of [`align`] over any cost of (delay, drift), for a recording `span_s` long.
fn search(span_s: f64, mut cost: impl FnMut(f64, f64) -> f64) -> (f64, f64, f64) {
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

/// Increments of a speed: one step's change, 0 where the channel re-anchors at the next sample.
fn increments(speed: &[f64], anchors: &[bool]) -> Vec<f64> {
    model::speed_steps(speed, anchors)
}

/// The samples whose one-step speed change says something of time: moving, inside an anchored
/// window.
fn moving(rec: &Recording, model_inc: &[f64], anchors: &[bool]) -> Vec<bool> {
    let n = rec.len();
    (0..n)
        .map(|k| {
            k + 1 < n && !anchors[k + 1] && (rec.speed_mps[k] > 0.5 || model_inc[k].abs() > 0.05)
        })
        .collect()
}

/// The logged speed re-timed by d(t) = delay + drift·t: v_new(t) = v(t + d(t)).
fn retimed(rec: &Recording, delay_s: f64, drift: f64) -> Vec<f64> {
    if delay_s == 0.0 && drift == 0.0 {
        return rec.speed_mps.clone();
    }
    let dt = rec.dt_s;
    (0..rec.len())
        .map(|k| {
            let t = k as f64 * dt;
            let v = interpolate(&rec.speed_mps, (t + delay_s + drift * t) / dt);
            // A standstill stays one (interpolating into a stop would creep).
            if rec.speed_mps[k] <= model::STANDSTILL_MPS && v <= 2.0 * model::STANDSTILL_MPS {
                rec.speed_mps[k]
            } else {
                v.max(0.0)
            }
        })
        .collect()
}

/// The logged speed onto the force inputs' clock: the delay and drift at which the logged
/// speed's one-step changes, re-timed, best match the model's (from the logged forces; gain and
/// offset profiled: a mass or road-load error scales or shifts the forces, it does not move them
/// in time). The machines' speeds come from the logged speed, so this aligns the electrical
/// model's inputs; a tick's mean of speed, against the step mean the model takes, shows as about
/// half a tick. Re-timing interpolates, which also smooths the recording's noise and so cuts its
/// sum of squares by itself: a re-timing is kept only where it cuts by [`MIN_RETIMING_CUT`].
/// Returns (delay, drift, cut of the profiled sum of squares).
fn speed_retiming(vehicle: &Vehicle, rec: &Recording) -> (f64, f64, f64) {
    let p = Prepared::new(vehicle, rec);
    let mut out = Channels::default();
    model::components(vehicle, rec, &p, &Terms::nominal(vehicle), None, &mut out);
    let anchors = &p.speed_anchor;
    let model_inc = increments(&out.speed_mps, anchors);
    let ok = moving(rec, &model_inc, anchors);
    let use_k = |k: usize| ok[k];
    let cost = |d: f64, e: f64| {
        profiled_ssr(
            &increments(&retimed(rec, d, e), anchors),
            &model_inc,
            &use_k,
        )
    };
    let identity = cost(0.0, 0.0);
    let (d, e, c) = search(rec.len() as f64 * rec.dt_s, cost);
    let cut = if identity > 0.0 {
        1.0 - c / identity
    } else {
        0.0
    };
    if cut >= MIN_RETIMING_CUT {
        (d, e, cut)
    } else {
        (0.0, 0.0, 0.0)
    }
}

/// The speed channel's best timing on each recording of `set` against the model under `terms`,
/// with no keep threshold: the most of the speed's mismatch that a delay and drift of the
/// channel can take (the other channels' sensor models are kept as they are). A term on the
/// speed channel is credited only with what such a timing cannot explain (see
/// `select::timing_alternative`): a 1 Hz log's tick means and latencies leave a residue shaped
/// like the acceleration, which a force term with free parameters can partly fit.
pub fn free_speed_timing(
    vehicle: &Vehicle,
    set: &super::fit::Set,
    terms: &Terms,
) -> Vec<Observation> {
    speed_timing(vehicle, set, terms, 0.0)
}

/// The speed channel's timing on each recording of `set` against the model under `terms`, kept
/// where it cuts the changes' profiled sum of squares by `min_cut` (0: wherever it cuts at all).
fn speed_timing(
    vehicle: &Vehicle,
    set: &super::fit::Set,
    terms: &Terms,
    min_cut: f64,
) -> Vec<Observation> {
    set.recs
        .iter()
        .zip(&set.obs)
        .map(|((rec, p), ob)| {
            let mut out = Channels::default();
            model::components(vehicle, rec, p, terms, None, &mut out);
            let mut ob = ob.clone();
            if ob.speed_anchor.len() != rec.len() {
                ob.speed_anchor = p.speed_anchor.clone();
            }
            let anchors = &ob.speed_anchor;
            let model_inc = increments(&out.speed_mps, anchors);
            let ok = moving(rec, &model_inc, anchors);
            let data = increments(&rec.speed_mps, anchors);
            let use_k = |k: usize| ok[k];
            let id = profiled_ssr(&data, &model_inc, &use_k);
            let (d, e, c) = align(&data, &model_inc, rec.dt_s, 0.0, Compare::Levels, &use_k);
            let s = &mut ob.channels[Channel::Speed.index()];
            if id > 0.0 && c < (1.0 - min_cut) * id {
                s.delay_s = d;
                s.drift = e;
                s.cut = 1.0 - c / id;
            } else {
                s.delay_s = 0.0;
                s.drift = 0.0;
                s.cut = 0.0;
            }
            s.lag_s = 0.0;
            ob
        })
        .collect()
}

/// The series a channel's sensor is fitted on, and what is compared: its levels' one-step
/// changes, or for the speed its one-step changes (logged and modelled) as they are, with the
/// samples that carry them.
fn series(
    rec: &Recording,
    out: &Channels,
    anchors: &[bool],
    c: Channel,
) -> (Vec<f64>, Vec<f64>, Vec<bool>, Compare) {
    if c != Channel::Speed {
        return (
            model::recorded(rec, c).to_vec(),
            out.get(c).to_vec(),
            vec![true; rec.len()],
            Compare::Changes,
        );
    }
    let model_inc = increments(&out.speed_mps, anchors);
    let ok = moving(rec, &model_inc, anchors);
    (
        increments(&rec.speed_mps, anchors),
        model_inc,
        ok,
        Compare::Levels,
    )
}

/// The sensor models of a diagnosis: per recording the logged speed re-timed onto the force
/// inputs' clock (what the components are fed), and one [`Observation`] per calibration and
/// held-out recording. A lag is one for all recordings (one sensor); delays, drifts, holds and
/// lost frames are per recording (a logger restarts its clocks with each drive).
#[derive(Debug)]
pub struct Fitted {
    pub cal: Vec<Vec<f64>>,
    pub val: Vec<Vec<f64>>,
    pub cal_obs: Vec<Observation>,
    pub val_obs: Vec<Observation>,
    /// Per calibration then held-out recording: the speed's re-timing (delay, drift, cut).
    pub retiming: Vec<(f64, f64, f64)>,
}

impl Fitted {
    /// The same sensor models with every fitted delay (the speed's re-timing too) moved by
    /// `shift_s`: a timing the log cannot tell from the fitted one (see `select::timing_test`).
    /// None where no delay was fitted.
    pub fn shifted(
        &self,
        cal_in: &[Recording],
        val_in: &[Recording],
        shift_s: f64,
    ) -> Option<Fitted> {
        let any = self.retiming.iter().any(|t| t.0 != 0.0 || t.1 != 0.0)
            || self.cal_obs.iter().chain(&self.val_obs).any(|o| {
                o.channels
                    .iter()
                    .any(|c| c.delay_s != 0.0 || c.drift != 0.0)
            });
        if !any {
            return None;
        }
        let mut retiming = self.retiming.clone();
        for t in &mut retiming {
            if t.0 != 0.0 || t.1 != 0.0 {
                t.0 += shift_s;
            }
        }
        let n = cal_in.len();
        let recs = |ins: &[Recording], ts: &[(f64, f64, f64)]| -> Vec<Vec<f64>> {
            ins.iter()
                .zip(ts)
                .map(|(r, t)| retimed(r, t.0, t.1))
                .collect()
        };
        let shift = |obs: &[Observation]| -> Vec<Observation> {
            obs.iter()
                .map(|o| {
                    let mut o = o.clone();
                    for c in &mut o.channels {
                        if c.delay_s != 0.0 || c.drift != 0.0 {
                            c.delay_s += shift_s;
                        }
                    }
                    o
                })
                .collect()
        };
        Some(Fitted {
            cal: recs(cal_in, &retiming[..n]),
            val: recs(val_in, &retiming[n..]),
            cal_obs: shift(&self.cal_obs),
            val_obs: shift(&self.val_obs),
            retiming,
        })
    }
}

/// Fits the sensor models against the model without terms.
pub fn fit(vehicle: &Vehicle, cal: &[Recording], val: &[Recording]) -> Fitted {
    let nominal = Terms::nominal(vehicle);
    // 1. The logged speed onto the inputs' clock.
    let mut retiming = Vec::new();
    let mut retime = |recs: &[Recording]| -> Vec<Vec<f64>> {
        recs.iter()
            .map(|r| {
                let (d, e, cut) = speed_retiming(vehicle, r);
                retiming.push((d, e, cut));
                retimed(r, d, e)
            })
            .collect()
    };
    let cal_speed = retime(cal);
    let val_speed = retime(val);
    // 2. The model without terms, fed the re-timed speed.
    let replay = |recs: &[Recording], speeds: &[Vec<f64>]| -> Vec<Channels> {
        recs.iter()
            .zip(speeds)
            .map(|(r, v)| {
                let p = Prepared::with_input_speed(vehicle, r, v);
                let mut o = Channels::default();
                model::components(vehicle, r, &p, &nominal, None, &mut o);
                o
            })
            .collect()
    };
    let (cal_out, val_out) = (replay(cal, &cal_speed), replay(val, &val_speed));
    let blank = |recs: &[Recording]| -> Vec<Observation> {
        recs.iter()
            .map(|r| Observation {
                speed_anchor: model::speed_anchors(vehicle, r),
                ..Observation::default()
            })
            .collect()
    };
    let (mut cal_obs, mut val_obs) = (blank(cal), blank(val));
    // 3. Partial engine ticks, lost frames and holds per recording and channel.
    for (recs, outs, obs) in [(cal, &cal_out, &mut cal_obs), (val, &val_out, &mut val_obs)] {
        for ((r, o), ob) in recs.iter().zip(outs.iter()).zip(obs.iter_mut()) {
            let partial = model::partial_engine_ticks(vehicle, r);
            ob.partial_ticks = partial.iter().filter(|p| **p).count();
            for c in [Channel::Current, Channel::Voltage, Channel::Fuel] {
                let (data, m) = (model::recorded(r, c), o.get(c));
                let (hold, updates) = hold_of(data, m);
                let s = &mut ob.channels[c.index()];
                if hold > 1 {
                    // A held channel repeats by design: its repeats are not lost frames.
                    s.hold_ticks = hold;
                    s.updates = updates;
                } else {
                    s.stale = stale_frames(data, m, noise_of(data, m));
                }
                if c != Channel::Voltage && ob.partial_ticks > 0 {
                    if s.stale.is_empty() {
                        s.stale = vec![false; r.len()];
                    }
                    for (x, p) in s.stale.iter_mut().zip(&partial) {
                        *x |= *p;
                    }
                }
            }
        }
    }
    let fuel_gate = |r: &Recording| -> Vec<bool> { r.fuel_gps.iter().map(|f| *f == 0.0).collect() };
    // A channel's best delay and drift at a lag (None: the identity's cost), on one recording.
    let cost = |r: &Recording, o: &Channels, ob: &Observation, c: Channel, lag: Option<f64>| {
        let (data, m, ok, compare) = series(r, o, &ob.speed_anchor, c);
        let s = &ob.channels[c.index()];
        let gate = match (c, lag) {
            (Channel::Fuel, Some(l)) if l > 0.0 => fuel_gate(r),
            _ => Vec::new(),
        };
        let use_k = |k: usize| {
            ok[k]
                && !s.stale.get(k).copied().unwrap_or(false)
                && !gate.get(k).copied().unwrap_or(false)
        };
        let held = |x: &mut Vec<f64>| {
            if s.hold_ticks > 1 {
                let probe = ChannelSensor {
                    hold_ticks: s.hold_ticks,
                    updates: s.updates.clone(),
                    ..ChannelSensor::default()
                };
                probe.observe(x, r.dt_s);
            }
        };
        match lag {
            None => {
                let mut x = m.clone();
                held(&mut x);
                (0.0, 0.0, ssr(compare, &data, &x, &use_k))
            }
            Some(lag) => {
                let (d, e, c0) = align(&data, &m, r.dt_s, lag, compare, &use_k);
                if s.hold_ticks > 1 {
                    // A hold is applied after the delay and lag: the cost of the held model.
                    let mut x = m.clone();
                    transform(&mut x, r.dt_s, d, e, lag);
                    held(&mut x);
                    (d, e, ssr(compare, &data, &x, &use_k))
                } else {
                    (d, e, c0)
                }
            }
        }
    };
    // 4. Per compared channel (the speed on its one-step changes, against the recorded speed as
    // logged): the lag (one for all calibration recordings, each at its best delay), then the
    // delay and drift of each recording with that lag.
    for c in Channel::ALL {
        let levels: &[f64] = if c == Channel::Fuel {
            &LAG_LEVELS_S
        } else {
            &[0.0]
        };
        let total = |lag: Option<f64>| -> f64 {
            cal.iter()
                .zip(&cal_out)
                .zip(&cal_obs)
                .map(|((r, o), ob)| cost(r, o, ob, c, lag).2)
                .sum()
        };
        let identity = total(None);
        let (mut lag, mut best) = (0.0, f64::INFINITY);
        for &l in levels {
            let t = total(Some(l));
            if t < best {
                (lag, best) = (l, t);
            }
        }
        if !(identity > 0.0 && best < (1.0 - MIN_SENSOR_CUT) * identity) {
            lag = 0.0;
        }
        for (recs, outs, obs) in [(cal, &cal_out, &mut cal_obs), (val, &val_out, &mut val_obs)] {
            // The speed's timing must explain a share of its changes that a mass or road-load
            // error's change of their shape cannot (in a log with no timing error, one of those
            // lets a delay cut up to about 15 %).
            let min_cut = if c == Channel::Speed {
                MIN_SPEED_TIMING_CUT
            } else {
                MIN_SENSOR_CUT
            };
            for ((r, o), ob) in recs.iter().zip(outs.iter()).zip(obs.iter_mut()) {
                let id = cost(r, o, ob, c, None).2;
                let (d, e, fitted) = cost(r, o, ob, c, Some(lag));
                if id > 0.0 && fitted < (1.0 - min_cut) * id {
                    let s = &mut ob.channels[c.index()];
                    s.delay_s = d;
                    s.drift = e;
                    s.lag_s = lag;
                    s.cut = 1.0 - fitted / id;
                    if c == Channel::Fuel && lag > 0.0 {
                        s.gate = fuel_gate(r);
                    }
                }
            }
        }
    }
    Fitted {
        cal: cal_speed,
        val: val_speed,
        cal_obs,
        val_obs,
        retiming,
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
            let (d, e, c) = align(&data, &model, dt, lag, Compare::Levels, &all);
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
