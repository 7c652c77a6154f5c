//! Fitting candidate terms by nonlinear least squares (Levenberg-Marquardt on nalgebra) to the
//! calibration recordings, judging them on recordings they were not fitted on (a likelihood-ratio
//! test with the residuals' autocorrelation accounted for), and the parameters' confidence
//! intervals and identifiable combinations from the Jacobian.
//!
//! Guarantees: parameters stay inside their bounds (a tanh map); a fit that fails numerically is
//! reported as such, never as an improvement; acceptance depends only on held-out data.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};

use super::library::{self, Candidate};
use super::model::{self, Channel, Channels, Prepared, Terms};
use super::recording::Recording;
use super::sensor::Observation;
use crate::vehicle::Vehicle;

/// Least noise scale of each channel (sensor resolution), in the channel's unit.
pub const SIGMA_FLOOR: [f64; 5] = [0.2, 0.05, 2e-4, 0.005, 0.02];
/// χ² quantile for the held-out likelihood-ratio test (p = 0.001).
const LR_P_VALUE_Z: f64 = 3.09;
/// Least relative reduction of one channel's held-out sum of squares a term must bring.
pub const MIN_HELD_OUT_GAIN: f64 = 0.10;
/// The second term of a pair is tested at p = 1e-4 (thirteen partners are tried) ...
const PAIR_P_VALUE_Z: f64 = 3.72;
/// ... and must bring at least this much.
pub const MIN_PAIR_GAIN: f64 = 0.15;
/// Most knots of a grade profile.
const MAX_GRADE_KNOTS: usize = 40;
/// Most starting points tried on a grid before Levenberg-Marquardt (33 SoC_min × 4 V_min × 4
/// taper widths for the discharge limit).
const MAX_START_GRID: usize = 600;

/// Windows of the cumulative comparison (fuel mass, charge), s.
pub const CUMULATIVE_WINDOW_S: f64 = 300.0;
/// The rate channels compared as windowed totals too: current (charge) and fuel (mass).
pub const CUMULATIVE_CHANNELS: [Channel; 2] = [Channel::Current, Channel::Fuel];

/// Recordings made ready for replay, with their sensor models and, in a regime test, the
/// regime each sample is in.
#[derive(Debug, Clone)]
pub struct Set<'a> {
    pub recs: Vec<(&'a Recording, Prepared)>,
    /// Per recording: the sensor models the model's outputs are compared through.
    pub obs: Vec<Observation>,
    /// Per recording, per sample: in regime A (true) or B, for a split model (see
    /// [`Terms::regime_b`]); None outside regime tests.
    pub regime: Option<Vec<Vec<bool>>>,
}

impl<'a> Set<'a> {
    pub fn new(vehicle: &Vehicle, recs: &'a [Recording]) -> Set<'a> {
        Set {
            recs: recs
                .iter()
                .map(|r| (r, Prepared::new(vehicle, r)))
                .collect(),
            obs: vec![Observation::default(); recs.len()],
            regime: None,
        }
    }
    /// The same recordings with the components fed `speeds` (one per recording: the logged
    /// speed re-timed onto the inputs' clock).
    pub fn with_input_speeds(
        vehicle: &Vehicle,
        recs: &'a [Recording],
        speeds: &[Vec<f64>],
    ) -> Set<'a> {
        Set {
            recs: recs
                .iter()
                .zip(speeds)
                .map(|(r, v)| (r, Prepared::with_input_speed(vehicle, r, v)))
                .collect(),
            obs: vec![Observation::default(); recs.len()],
            regime: None,
        }
    }
    /// The set compared through `obs` (one per recording).
    pub fn observed(mut self, obs: Vec<Observation>) -> Set<'a> {
        if obs.len() == self.recs.len() {
            self.obs = obs;
        }
        self
    }
    /// The same recordings split into two regimes by `masks` (one per recording).
    pub fn with_regime(&self, masks: Vec<Vec<bool>>) -> Set<'a> {
        let mut s = self.clone();
        s.regime = Some(masks);
        s
    }
    /// Whether sample k of recording i's channel c takes part in comparisons.
    #[inline]
    pub fn valid(&self, i: usize, c: Channel, k: usize) -> bool {
        self.obs[i].valid(c, k)
    }
    /// Replays recording i under `terms` into `out`, through its sensor models.
    pub fn replay_into(&self, vehicle: &Vehicle, i: usize, terms: &Terms, out: &mut Channels) {
        let (rec, p) = &self.recs[i];
        let regime = self
            .regime
            .as_ref()
            .and_then(|m| m.get(i))
            .map(Vec::as_slice);
        model::components(vehicle, rec, p, terms, regime, out);
        self.obs[i].apply(rec, out);
    }
    pub fn samples(&self) -> usize {
        self.recs.iter().map(|r| r.1.n).sum()
    }
    pub fn has_temperature(&self) -> bool {
        !self.recs.is_empty() && self.recs.iter().all(|r| r.0.temp_c.is_some())
    }
    pub fn max_distance_m(&self) -> f64 {
        self.recs
            .iter()
            .map(|r| r.1.distance_m.last().copied().unwrap_or(0.0))
            .fold(0.0, f64::max)
    }
}

/// Replays every recording of `set` under `terms`.
pub fn replay(vehicle: &Vehicle, set: &Set, terms: &Terms) -> Vec<Channels> {
    (0..set.recs.len())
        .map(|i| {
            let mut c = Channels::default();
            set.replay_into(vehicle, i, terms, &mut c);
            c
        })
        .collect()
}

/// Per channel: Σ residual², sample count, and Σ r_k·r_k+1 (for the lag-1 autocorrelation).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChannelStats {
    pub ssr: [f64; 5],
    pub n: [usize; 5],
    pub lag1: [f64; 5],
    pub sum: [f64; 5],
}

pub fn stats(set: &Set, out: &[Channels]) -> ChannelStats {
    let mut s = ChannelStats::default();
    for (i, ((rec, _), ch)) in set.recs.iter().zip(out).enumerate() {
        for c in Channel::ALL {
            let (m, d) = (ch.get(c), model::recorded(rec, c));
            let mut prev = f64::NAN;
            let mut count = 0;
            for k in 0..m.len() {
                if !set.valid(i, c, k) {
                    prev = f64::NAN;
                    continue;
                }
                count += 1;
                let r = d[k] - m[k];
                s.ssr[c.index()] += r * r;
                s.sum[c.index()] += r;
                if prev.is_finite() {
                    s.lag1[c.index()] += r * prev;
                }
                prev = r;
            }
            s.n[c.index()] += count;
        }
    }
    s
}

/// Per channel, Σ over [`CUMULATIVE_WINDOW_S`] windows of (Σ residual·Δt)²: the windowed totals'
/// disagreement (fuel mass in g, charge in A·s) for the rate channels of
/// [`CUMULATIVE_CHANNELS`], 0 for the others. A sensor's timing moves no total.
pub fn cumulative(set: &Set, out: &[Channels]) -> [f64; 5] {
    let mut s = [0.0; 5];
    for (i, ((rec, _), ch)) in set.recs.iter().zip(out).enumerate() {
        let window = ((CUMULATIVE_WINDOW_S / rec.dt_s).round() as usize).max(2);
        for c in CUMULATIVE_CHANNELS {
            let (m, d) = (ch.get(c), model::recorded(rec, c));
            let mut total = 0.0;
            for k in 0..m.len() {
                if set.valid(i, c, k) {
                    total += (d[k] - m[k]) * rec.dt_s;
                }
                if (k + 1) % window == 0 || k + 1 == m.len() {
                    s[c.index()] += total * total;
                    total = 0.0;
                }
            }
        }
    }
    s
}

impl ChannelStats {
    pub fn rmse(&self, c: Channel) -> f64 {
        let c = c.index();
        (self.ssr[c] / self.n[c].max(1) as f64).sqrt()
    }
    /// Lag-1 autocorrelation of the residual (about zero, not the mean), clamped to [0, 0.999].
    pub fn rho(&self, c: Channel) -> f64 {
        let c = c.index();
        if self.ssr[c] <= 0.0 {
            return 0.0;
        }
        (self.lag1[c] / self.ssr[c]).clamp(0.0, 0.999)
    }
    /// Effective number of independent samples of an AR(1) residual, n·(1−ρ)/(1+ρ).
    pub fn n_eff(&self, c: Channel) -> f64 {
        let r = self.rho(c);
        (self.n[c.index()] as f64 * (1.0 - r) / (1.0 + r)).max(1.0)
    }
    /// Σ_c SSR_c/σ_c².
    pub fn weighted(&self, sigma: &[f64; 5]) -> f64 {
        (0..5).map(|c| self.ssr[c] / (sigma[c] * sigma[c])).sum()
    }
}

/// The noise scale of each channel from the baseline residual: the MAD of its first differences
/// (slow model errors cancel there), with the sensor-resolution floor.
pub fn noise_scale(set: &Set, out: &[Channels]) -> [f64; 5] {
    let mut sigma = SIGMA_FLOOR;
    for (c, s) in Channel::ALL.into_iter().zip(sigma.iter_mut()) {
        let mut d: Vec<f64> = Vec::new();
        for (i, ((rec, _), ch)) in set.recs.iter().zip(out).enumerate() {
            let (m, x) = (ch.get(c), model::recorded(rec, c));
            for k in 1..m.len() {
                if set.valid(i, c, k) && set.valid(i, c, k - 1) {
                    d.push(((x[k] - m[k]) - (x[k - 1] - m[k - 1])).abs());
                }
            }
        }
        if d.is_empty() {
            continue;
        }
        d.sort_by(f64::total_cmp);
        let mad = d[d.len() / 2];
        *s = s.max(1.4826 * mad / std::f64::consts::SQRT_2);
    }
    sigma
}

/// One term (or two) being fitted: which candidates, where their parameters sit in the vector,
/// and their bounds.
#[derive(Debug, Clone)]
pub struct Spec {
    pub candidates: Vec<&'static Candidate>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub names: Vec<String>,
    pub units: Vec<String>,
    /// Parameter index range per candidate.
    pub ranges: Vec<(usize, usize)>,
    pub grade_spacing_m: f64,
    /// A regime test's split: one candidate with its parameters twice, the first set acting in
    /// regime A, the second in B (see [`Terms::regime_b`]).
    pub regime_split: bool,
}

impl Spec {
    pub fn new(cands: &[&'static Candidate], vehicle: &Vehicle, cal: &Set) -> Spec {
        let mut s = Spec {
            candidates: cands.to_vec(),
            lo: Vec::new(),
            hi: Vec::new(),
            names: Vec::new(),
            units: Vec::new(),
            ranges: Vec::new(),
            grade_spacing_m: 250.0,
            regime_split: false,
        };
        for c in cands {
            let start = s.lo.len();
            if c.profile {
                let length = cal.max_distance_m();
                let spacing = (length / (MAX_GRADE_KNOTS - 1) as f64).max(250.0);
                s.grade_spacing_m = spacing;
                let knots = ((length / spacing).floor() as usize + 1).max(2);
                for i in 0..knots {
                    s.lo.push(-0.1);
                    s.hi.push(0.1);
                    s.names
                        .push(format!("grade_at_{:.0}_m", i as f64 * spacing));
                    s.units.push("rad".into());
                }
            } else {
                for (p, (lo, hi)) in c.params.iter().zip(library::bounds(c, vehicle)) {
                    s.lo.push(lo);
                    s.hi.push(hi);
                    s.names.push(p.name.to_owned());
                    s.units.push(p.unit.to_owned());
                }
            }
            s.ranges.push((start, s.lo.len()));
        }
        s
    }
    /// The split of a one-candidate, fixed-parameter `spec` for a regime test: its parameters
    /// for regime A, then again for B.
    pub fn split(spec: &Spec, sides: [&str; 2]) -> Spec {
        let mut s = spec.clone();
        let p = spec.len();
        s.candidates = vec![spec.candidates[0], spec.candidates[0]];
        s.lo.extend_from_slice(&spec.lo);
        s.hi.extend_from_slice(&spec.hi);
        s.units.extend_from_slice(&spec.units);
        s.names = spec
            .names
            .iter()
            .map(|n| format!("{n} ({})", sides[0]))
            .chain(spec.names.iter().map(|n| format!("{n} ({})", sides[1])))
            .collect();
        s.ranges = vec![(0, p), (p, 2 * p)];
        s.regime_split = true;
        s
    }
    pub fn len(&self) -> usize {
        self.lo.len()
    }
    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }
    pub fn nominal(&self, vehicle: &Vehicle) -> Vec<f64> {
        let mut x = Vec::new();
        for (c, &(a, b)) in self.candidates.iter().zip(&self.ranges) {
            if c.profile {
                x.extend(std::iter::repeat_n(0.0, b - a));
            } else {
                x.extend(library::nominal(c, vehicle));
            }
        }
        x.iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(&v, (&lo, &hi))| v.clamp(lo, hi))
            .collect()
    }
    pub fn terms(&self, base: &Terms, x: &[f64]) -> Terms {
        if self.regime_split {
            let (c, (a, b), (b2, e)) = (self.candidates[0], self.ranges[0], self.ranges[1]);
            let mut ta = base.clone();
            library::apply(c, &x[a..b], &mut ta);
            let mut tb = base.clone();
            library::apply(c, &x[b2..e], &mut tb);
            ta.regime_b = Some(Box::new(tb));
            return ta;
        }
        let mut t = base.clone();
        for (c, &(a, b)) in self.candidates.iter().zip(&self.ranges) {
            if c.profile {
                t.grade_spacing_m = self.grade_spacing_m;
            }
            library::apply(c, &x[a..b], &mut t);
        }
        t
    }
    fn to_theta(&self, z: &[f64]) -> Vec<f64> {
        z.iter()
            .enumerate()
            .map(|(i, &z)| {
                let (lo, hi) = (self.lo[i], self.hi[i]);
                lo + (hi - lo) * 0.5 * (1.0 + z.tanh())
            })
            .collect()
    }
    fn to_z(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .enumerate()
            .map(|(i, &x)| {
                let (lo, hi) = (self.lo[i], self.hi[i]);
                let u = (2.0 * (x - lo) / (hi - lo) - 1.0).clamp(-0.999_999, 0.999_999);
                u.atanh()
            })
            .collect()
    }
}

/// The weighted residual vector of all channels over a set.
fn residual_vector(
    vehicle: &Vehicle,
    set: &Set,
    terms: &Terms,
    sigma: &[f64; 5],
    out: &mut Vec<f64>,
) {
    out.clear();
    let mut ch = Channels::default();
    for (i, (rec, _)) in set.recs.iter().enumerate() {
        set.replay_into(vehicle, i, terms, &mut ch);
        for (c, s) in Channel::ALL.into_iter().zip(sigma) {
            let (m, d) = (ch.get(c), model::recorded(rec, c));
            out.extend(m.iter().zip(d).enumerate().map(|(k, (m, d))| {
                if set.valid(i, c, k) {
                    (d - m) / s
                } else {
                    0.0
                }
            }));
        }
    }
}

struct Problem<'a> {
    vehicle: &'a Vehicle,
    set: &'a Set<'a>,
    base: &'a Terms,
    spec: &'a Spec,
    sigma: [f64; 5],
    z: DVector<f64>,
    evaluations: std::cell::Cell<usize>,
}

impl Problem<'_> {
    fn residuals_at(&self, z: &[f64]) -> Vec<f64> {
        self.evaluations.set(self.evaluations.get() + 1);
        let t = self.spec.terms(self.base, &self.spec.to_theta(z));
        let mut r = Vec::new();
        residual_vector(self.vehicle, self.set, &t, &self.sigma, &mut r);
        r
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.z.copy_from(x);
    }
    fn params(&self) -> DVector<f64> {
        self.z.clone()
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.residuals_at(self.z.as_slice());
        r.iter()
            .all(|x| x.is_finite())
            .then(|| DVector::from_vec(r))
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let z0: Vec<f64> = self.z.as_slice().to_vec();
        let r0 = self.residuals_at(&z0);
        let mut j = DMatrix::zeros(r0.len(), z0.len());
        for i in 0..z0.len() {
            let h = 1e-4 * (1.0 + z0[i].abs());
            let mut z = z0.clone();
            z[i] += h;
            let r = self.residuals_at(&z);
            for (row, (a, b)) in r.iter().zip(&r0).enumerate() {
                j[(row, i)] = (a - b) / h;
            }
        }
        j.iter().all(|x| x.is_finite()).then_some(j)
    }
}

/// A fitted term (or pair).
#[derive(Debug, Clone)]
pub struct Fit {
    pub spec: Spec,
    pub x: Vec<f64>,
    /// 95 % half-widths (∞ where the data does not identify the parameter alone).
    pub half_width: Vec<f64>,
    pub identified: Vec<bool>,
    /// Identifiable combinations where single parameters are not: (coefficients, value, half-width).
    pub combinations: Vec<(Vec<f64>, f64, f64)>,
    pub terms: Terms,
    pub cal_before: ChannelStats,
    pub cal_after: ChannelStats,
    pub evaluations: usize,
    pub converged: bool,
}

/// Fits `spec` on `cal` starting from `base` (the model with terms already accepted).
pub fn fit(
    vehicle: &Vehicle,
    cal: &Set,
    base: &Terms,
    spec: Spec,
    sigma: &[f64; 5],
    start: Option<&[f64]>,
) -> Fit {
    let cal_before = stats(cal, &replay(vehicle, cal, base));
    let cost = |x: &[f64]| stats(cal, &replay(vehicle, cal, &spec.terms(base, x))).weighted(sigma);
    // Start: the given point, the nominal, and a coarse grid over the box for small terms.
    let mut best = start.map_or_else(|| spec.nominal(vehicle), <[f64]>::to_vec);
    let mut best_cost = cost(&best);
    let p = spec.len();
    let mut evaluations = 1;
    let levels: Vec<Vec<f64>> = (0..p)
        .map(|i| start_levels(&spec, i, cal, vehicle))
        .collect();
    let grid_size: usize = levels.iter().map(Vec::len).product();
    if p <= 3 && grid_size <= MAX_START_GRID && start.is_none() {
        let mut grid = vec![Vec::new()];
        for l_i in &levels {
            let mut next = Vec::new();
            for g in &grid {
                for &l in l_i {
                    let mut g2: Vec<f64> = g.clone();
                    g2.push(l);
                    next.push(g2);
                }
            }
            grid = next;
        }
        for x in grid {
            let c = cost(&x);
            evaluations += 1;
            if c < best_cost {
                best_cost = c;
                best = x;
            }
        }
    }
    let problem = Problem {
        vehicle,
        set: cal,
        base,
        spec: &spec,
        sigma: *sigma,
        z: DVector::from_vec(spec.to_z(&best)),
        evaluations: std::cell::Cell::new(0),
    };
    let (problem, report) = LevenbergMarquardt::new()
        .with_patience(30)
        .with_ftol(1e-8)
        .with_xtol(1e-8)
        .minimize(problem);
    evaluations += problem.evaluations.get();
    let mut x = spec.to_theta(problem.z.as_slice());
    let mut converged = report.termination.was_successful();
    if !x.iter().all(|v| v.is_finite()) || cost(&x) > best_cost {
        x = best;
        converged = false;
    }
    let terms = spec.terms(base, &x);
    let after = replay(vehicle, cal, &terms);
    let cal_after = stats(cal, &after);
    let (half_width, identified, combinations) =
        intervals(vehicle, cal, base, &spec, &x, sigma, &cal_after);
    Fit {
        spec,
        x,
        half_width,
        identified,
        combinations,
        terms,
        cal_before,
        cal_after,
        evaluations,
        converged,
    }
}

/// Starting values of parameter `i`: evenly over the box, except for thresholds that only act
/// within the data's range (SoC_min and V_min of a discharge limit: near the least recorded SoC
/// and voltage; a charge-power cap: log-spaced).
fn start_levels(spec: &Spec, i: usize, cal: &Set, vehicle: &Vehicle) -> Vec<f64> {
    let (lo, hi) = (spec.lo[i], spec.hi[i]);
    let even = || {
        [0.02, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 0.98]
            .map(|l| lo + l * (hi - lo))
            .to_vec()
    };
    let least = |f: &dyn Fn(&Recording) -> f64| {
        cal.recs
            .iter()
            .map(|r| f(r.0))
            .fold(f64::INFINITY, f64::min)
    };
    let name = spec.names[i].as_str();
    let mut v = match name {
        "soc_min" => {
            let s_min = least(&|r| r.soc.iter().copied().fold(f64::INFINITY, f64::min));
            let mut v: Vec<f64> = (0..32).map(|j| s_min - 0.01 + j as f64 * 0.001).collect();
            v.push(vehicle.battery.soc_min);
            v
        }
        "v_min" => {
            let v_least = least(&|r| r.voltage_v.iter().copied().fold(f64::INFINITY, f64::min));
            vec![
                vehicle.battery.v_min,
                v_least - 20.0,
                v_least - 5.0,
                v_least,
            ]
        }
        // 0 is the hard floor of Eq. (2.25); the rest span a BMS's usual derating bands.
        "taper_width" => vec![0.0, 0.01, 0.02, 0.04],
        "knee" => vec![0.0, 0.25, 0.5, 1.0, 2.0],
        "max_charge_power" => (0..12)
            .map(|j| lo * (hi / lo).powf(j as f64 / 11.0))
            .collect(),
        _ => even(),
    };
    v.retain(|x| x.is_finite() && *x >= lo && *x <= hi);
    if v.is_empty() {
        v = even();
    }
    v
}

/// Effective number of independent samples of channel `c`'s residual (Geyer's initial positive
/// sequence of autocorrelations, per recording, up to 200 lags).
pub fn n_eff(set: &Set, out: &[Channels], c: Channel) -> f64 {
    let mut total = 0.0;
    for (i, ((rec, _), ch)) in set.recs.iter().zip(out).enumerate() {
        let (m, d) = (ch.get(c), model::recorded(rec, c));
        let r: Vec<f64> = m
            .iter()
            .zip(d)
            .enumerate()
            .map(|(k, (m, d))| if set.valid(i, c, k) { d - m } else { 0.0 })
            .collect();
        let n = r.len();
        let mean = r.iter().sum::<f64>() / n.max(1) as f64;
        let c0: f64 = r.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>();
        if n < 3 || c0 <= 0.0 {
            total += n as f64;
            continue;
        }
        let rho = |lag: usize| -> f64 {
            (0..n - lag)
                .map(|k| (r[k] - mean) * (r[k + lag] - mean))
                .sum::<f64>()
                / c0
        };
        let mut sum = 0.0;
        let mut lag = 1;
        while lag + 1 < n.min(400) {
            let pair = rho(lag) + rho(lag + 1);
            if pair <= 0.0 {
                break;
            }
            sum += pair;
            lag += 2;
        }
        total += (n as f64 / (1.0 + 2.0 * sum)).max(1.0);
    }
    total.max(1.0)
}

/// 95 % intervals from J (in parameter units) at the optimum: Cov = s²·(JᵀJ)⁻¹, inflated by
/// n/n_eff for the residuals' autocorrelation. Directions of JᵀJ whose interval exceeds the
/// parameter box are not identified; the others are reported as combinations.
#[expect(
    clippy::type_complexity,
    reason = "three parallel results, named at the one caller"
)]
fn intervals(
    vehicle: &Vehicle,
    cal: &Set,
    base: &Terms,
    spec: &Spec,
    x: &[f64],
    sigma: &[f64; 5],
    after: &ChannelStats,
) -> (Vec<f64>, Vec<bool>, Vec<(Vec<f64>, f64, f64)>) {
    let p = x.len();
    let mut r0 = Vec::new();
    residual_vector(vehicle, cal, &spec.terms(base, x), sigma, &mut r0);
    let m = r0.len();
    // Columns scaled by the box width so that singular values compare across units.
    let mut j = DMatrix::zeros(m, p);
    let mut r = Vec::new();
    for i in 0..p {
        let w = spec.hi[i] - spec.lo[i];
        let h = 1e-4 * w;
        let mut xp = x.to_vec();
        let sign = if xp[i] + h > spec.hi[i] { -1.0 } else { 1.0 };
        xp[i] += sign * h;
        residual_vector(vehicle, cal, &spec.terms(base, &xp), sigma, &mut r);
        for row in 0..m {
            j[(row, i)] = (r[row] - r0[row]) / (sign * h) * w;
        }
    }
    let ssr: f64 = r0.iter().map(|v| v * v).sum();
    let s2 = ssr / (m.saturating_sub(p)).max(1) as f64;
    let n_eff: f64 = Channel::ALL.map(|c| after.n_eff(c)).iter().sum::<f64>();
    let n: f64 = (0..5).map(|c| after.n[c] as f64).sum::<f64>();
    let inflation = (n / n_eff.max(1.0)).max(1.0);
    let jtj = j.transpose() * &j;
    let eig = nalgebra::SymmetricEigen::new(jtj);
    let mut cov: DMatrix<f64> = DMatrix::zeros(p, p);
    let mut combos = Vec::new();
    let mut weak = vec![false; p];
    for k in 0..p {
        let lam = eig.eigenvalues[k];
        let v = eig.eigenvectors.column(k);
        // Half-width of this direction in box units.
        let hw = if lam > 0.0 {
            1.96 * (s2 * inflation / lam).sqrt()
        } else {
            f64::INFINITY
        };
        if hw > 0.25 {
            for i in 0..p {
                if v[i].abs() > 0.3 {
                    weak[i] = true;
                }
            }
        } else {
            for a in 0..p {
                for b in 0..p {
                    cov[(a, b)] += v[a] * v[b] / lam;
                }
            }
            // A combination is worth reporting only where it mixes parameters.
            let mixed = (0..p).filter(|&i| v[i].abs() > 0.1).count() >= 2;
            if p > 1 && p <= 4 && mixed {
                // The combination in parameter units: Σ v_i·x_i/w_i.
                let coef: Vec<f64> = (0..p).map(|i| v[i] / (spec.hi[i] - spec.lo[i])).collect();
                let value: f64 = (0..p).map(|i| coef[i] * x[i]).sum();
                combos.push((coef, value, hw));
            }
        }
    }
    let mut half = Vec::with_capacity(p);
    let mut ident = Vec::with_capacity(p);
    for i in 0..p {
        let w = spec.hi[i] - spec.lo[i];
        if weak[i] {
            half.push(f64::INFINITY);
            ident.push(false);
        } else {
            let hw = 1.96 * (s2 * inflation * cov[(i, i)]).sqrt() * w;
            half.push(hw);
            ident.push(hw.is_finite() && hw < 0.25 * w);
        }
    }
    if ident.iter().all(|&b| b) {
        combos.clear();
    }
    (half, ident, combos)
}

/// The held-out verdict on a fitted term against the model it extends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    pub before: ChannelStats,
    pub after: ChannelStats,
    /// Λ = Σ_c ΔSSR_c/(σ_c²·κ_c) (see [`held_out`]).
    pub lr: f64,
    pub threshold: f64,
    /// The largest relative drop of one channel's held-out sum of squares.
    pub gain: f64,
    pub accepted: bool,
    /// RMS change of each channel's model output the term makes on the held-out recordings.
    pub effect_rms: [f64; 5],
    /// The windowed totals' disagreement before and after (see [`cumulative`]), and the RMS a
    /// window's total would have from the noise alone (σ_c·Δt·√(n_window·κ_c), κ_c the extended
    /// model's residual's variance inflation).
    pub cumulative_before: [f64; 5],
    pub cumulative_after: [f64; 5],
    pub total_noise: [f64; 5],
    /// Windows per channel in the held-out recordings.
    pub windows: usize,
}

/// χ²_p quantile at p = 0.001 (Wilson-Hilferty).
pub fn chi2_threshold(dof: usize) -> f64 {
    chi2_threshold_at(dof, LR_P_VALUE_Z)
}

fn chi2_threshold_at(dof: usize, z: f64) -> f64 {
    let k = dof.max(1) as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The held-out test's χ² threshold and least gain: a single's (p = 0.001, 10 %), or with
/// `strict` a pair's partner's (p = 1e-4, 15 %).
pub fn acceptance(dof: usize, strict: bool) -> (f64, f64) {
    if strict {
        (chi2_threshold_at(dof, PAIR_P_VALUE_Z), MIN_PAIR_GAIN)
    } else {
        (chi2_threshold(dof), MIN_HELD_OUT_GAIN)
    }
}

/// RMS change of each channel's model output between `a` and `b` over a set.
pub fn effect_rms(vehicle: &Vehicle, set: &Set, a: &Terms, b: &Terms) -> [f64; 5] {
    rms_difference(&replay(vehicle, set, a), &replay(vehicle, set, b))
}

/// RMS difference of each channel between two replays of the same recordings.
fn rms_difference(a: &[Channels], b: &[Channels]) -> [f64; 5] {
    let mut rms = [0.0; 5];
    for (c, e) in Channel::ALL.into_iter().zip(rms.iter_mut()) {
        let (mut ss, mut n) = (0.0, 0usize);
        for (x, y) in a.iter().zip(b) {
            for (p, q) in x.get(c).iter().zip(y.get(c)) {
                ss += (p - q) * (p - q);
                n += 1;
            }
        }
        *e = (ss / n.max(1) as f64).sqrt();
    }
    rms
}

pub fn held_out(
    vehicle: &Vehicle,
    val: &Set,
    base: &Terms,
    fitted: &Terms,
    dof: usize,
    sigma: &[f64; 5],
    strict: bool,
) -> HeldOut {
    let before_out = replay(vehicle, val, base);
    let before = stats(val, &before_out);
    let after_out = replay(vehicle, val, fitted);
    let effect_rms = rms_difference(&before_out, &after_out);
    let after = stats(val, &after_out);
    let (cumulative_before, cumulative_after) =
        (cumulative(val, &before_out), cumulative(val, &after_out));
    // Gaussian likelihood with each channel's noise scale σ_c known from calibration:
    // Λ = Σ_c (SSR_before,c − SSR_after,c)/(σ_c²·κ_c), with κ_c = n_c/N_eff,c the variance
    // inflation of the extended model's (autocorrelated) residual.
    let mut lr = 0.0;
    let mut gain: f64 = 0.0;
    let mut total_noise = [0.0; 5];
    let dt = val.recs.first().map_or(1.0, |r| r.0.dt_s);
    let per_window = (CUMULATIVE_WINDOW_S / dt).round().max(2.0);
    let windows: usize = val
        .recs
        .iter()
        .map(|r| (r.1.n as f64 / per_window).ceil() as usize)
        .sum();
    for c in CUMULATIVE_CHANNELS {
        let i = c.index();
        if after.n[i] > 0 {
            let kappa = (after.n[i] as f64 / n_eff(val, &after_out, c)).max(1.0);
            total_noise[i] = sigma[i] * dt * (per_window * kappa).sqrt();
        }
    }
    for (c, s) in Channel::ALL.into_iter().zip(sigma) {
        if before.n[c.index()] == 0
            || (before.ssr[c.index()] - after.ssr[c.index()]).abs()
                <= 1e-12 * before.ssr[c.index()].max(1e-300)
        {
            continue;
        }
        let kappa = (after.n[c.index()] as f64 / n_eff(val, &after_out, c)).max(1.0);
        lr += (before.ssr[c.index()] - after.ssr[c.index()]) / (s * s * kappa);
        if before.ssr[c.index()] > 0.0 {
            gain = gain.max(1.0 - after.ssr[c.index()] / before.ssr[c.index()]);
        }
    }
    let (threshold, min_gain) = acceptance(dof, strict);
    HeldOut {
        before,
        after,
        lr,
        threshold,
        gain,
        accepted: lr > threshold && gain >= min_gain,
        effect_rms,
        cumulative_before,
        cumulative_after,
        total_noise,
        windows: windows.max(1),
    }
}
