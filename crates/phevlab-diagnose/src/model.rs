//! The vehicle model of ch. 2 replayed against a recording, extended by the candidate terms:
//! component by component (each component fed its recorded inputs) for localisation and fitting,
//! and open loop (the recorded actuator inputs drive the whole model, as in §2.4) for the
//! before/after comparison.
//!
//! Guarantees: with [`Terms::nominal`] the equations are the simulator's (Eqs. 2.2-2.33, the
//! exact forms of the limits in `sim::step`, machine powers at the step's mean speed, forces at
//! v(t−1)); replay never allocates per sample beyond the output vectors, never panics and never
//! produces a non-finite value from finite input.

use super::recording::Recording;
use crate::units::G_MPS2;
use crate::vehicle::motor::Motor;
use crate::vehicle::Vehicle;

/// Below this |ω|, rad/s, a machine's torque is not corrected for a power limit (Eq. 2.29
/// divides by ω), as in `sim::step`.
const MIN_CORRECTION_SPEED_RADPS: f64 = 1.0;
/// Length of the speed channel's re-anchored windows, s: long enough to integrate a force error
/// above the speed noise, short enough that open-loop drift stays small.
pub const SPEED_WINDOW_S: f64 = 20.0;
/// A logged speed at or below this, m/s, is a standstill: the sample after one re-anchors the
/// speed channel (the brake's release inside a tick is not in a 1 Hz log, and integrating a
/// launch's tick from rest with the tick's mean torque and brake force misreads it).
pub const STANDSTILL_MPS: f64 = 0.05;
/// Length of the SoC channel's windows, s (each window's offset is profiled out).
pub const SOC_WINDOW_S: f64 = 600.0;
/// Reference temperature of `resistance_temperature`, °C.
pub const REFERENCE_TEMP_C: f64 = 25.0;

/// The extended model's parameters; [`Terms::nominal`] is the vehicle file's model.
#[derive(Debug, Clone, PartialEq)]
pub struct Terms {
    pub soc_min: f64,
    pub v_min_v: f64,
    /// SoC span above `soc_min` over which the discharge limit derates linearly from the pack's
    /// peak power to zero; 0 is the hard floor of Eq. (2.25).
    pub soc_taper_width: f64,
    pub fuel_scale: f64,
    pub hidden_aux_w: f64,
    pub capacity_scale: f64,
    pub resistance_scale: f64,
    pub resistance_beta_per_k: f64,
    pub ocv_offset_v: f64,
    pub regen_max_w: f64,
    /// Softness of the regeneration cap: 0 is a hard clip at `regen_max_w`; above 0 the charge
    /// power saturates as P_c·u/(1 + u^(1/knee))^knee with u = −P/P_c.
    pub regen_knee: f64,
    /// Grade at knots every `grade_spacing_m` from 0 m; zero beyond the last knot.
    pub grade_knots_rad: Vec<f64>,
    pub grade_spacing_m: f64,
    pub mass_delta_kg: f64,
    pub rolling_scale: f64,
    pub aero_scale: f64,
    pub motor_loss_scale: f64,
    /// Extra fuel of a cold engine, decaying with the fuel energy burned since the recording
    /// began (the heat that warms the engine): ṁ·(1 + a·e^(−E/E_τ)).
    pub warmup_fraction: f64,
    pub warmup_energy_mj: f64,
    pub current_bias_a: f64,
    /// The terms in the other operating regime of a regime test (see [`components`]): where the
    /// replay's regime mask is false, these apply instead; None everywhere else.
    pub regime_b: Option<Box<Terms>>,
}

impl Terms {
    pub fn nominal(vehicle: &Vehicle) -> Terms {
        Terms {
            soc_min: vehicle.battery.soc_min,
            v_min_v: vehicle.battery.v_min,
            soc_taper_width: 0.0,
            fuel_scale: 1.0,
            hidden_aux_w: 0.0,
            capacity_scale: 1.0,
            resistance_scale: 1.0,
            resistance_beta_per_k: 0.0,
            ocv_offset_v: 0.0,
            regen_max_w: f64::INFINITY,
            regen_knee: 0.0,
            grade_knots_rad: Vec::new(),
            grade_spacing_m: 250.0,
            mass_delta_kg: 0.0,
            rolling_scale: 1.0,
            aero_scale: 1.0,
            motor_loss_scale: 1.0,
            warmup_fraction: 0.0,
            warmup_energy_mj: 20.0,
            current_bias_a: 0.0,
            regime_b: None,
        }
    }

    /// The grade of the fitted profile at distance `s_m` (linear between knots).
    #[inline]
    pub fn grade_rad(&self, s_m: f64) -> f64 {
        let n = self.grade_knots_rad.len();
        if n == 0 || s_m < 0.0 {
            return 0.0;
        }
        let x = s_m / self.grade_spacing_m;
        let i = x.floor() as usize;
        if i + 1 >= n {
            return if i + 1 == n && x <= (n - 1) as f64 + 1e-9 {
                self.grade_knots_rad[n - 1]
            } else {
                0.0
            };
        }
        let w = x - i as f64;
        self.grade_knots_rad[i] * (1.0 - w) + self.grade_knots_rad[i + 1] * w
    }
}

/// What replay needs of a recording that does not depend on the terms, computed once.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub n: usize,
    pub dt_s: f64,
    /// Mean speed over the step, (v_k + v_k+1)/2, m/s.
    pub mean_speed_mps: Vec<f64>,
    /// The input speed at the step's start, m/s.
    pub start_speed_mps: Vec<f64>,
    pub distance_m: Vec<f64>,
    pub wheel_radps: Vec<f64>,
    pub mga_radps: Vec<f64>,
    pub mgb_radps: Vec<f64>,
    pub engine_radps: Vec<f64>,
    /// Logged torques within the machines' limits (Eq. 2.30).
    pub mga_torque_nm: Vec<f64>,
    pub mgb_torque_nm: Vec<f64>,
    pub mga_floor_nm: Vec<f64>,
    pub mga_max_nm: Vec<f64>,
    pub mga_loss_w: Vec<f64>,
    pub mgb_loss_w: Vec<f64>,
    pub voc_v: Vec<f64>,
    pub r0_ohm: Vec<f64>,
    /// ψ(ω_ICE, T_ICE(logged T_MGA)) × the vehicle's fuel gain, g/s.
    pub fuel_base_gps: Vec<f64>,
    /// T_OUT at the recorded speeds with the logged torques, N·m.
    pub output_torque_nm: Vec<f64>,
    /// Road load without grade at the recorded speed, split: rolling (A + B·v), aero (C·v²).
    pub temperature_c: Option<Vec<f64>>,
    pub equivalent_mass_kg: f64,
    /// The SoC the pack's limits and circuit see: the logged SoC's slow part with the logged
    /// current's fast part (see [`soc_estimate`]).
    pub soc: Vec<f64>,
    /// Fuel energy burned since the recording began, before sample k (LHV × Σ logged fuel·Δt),
    /// MJ: what warms the engine.
    pub fuel_energy_mj: Vec<f64>,
    /// Where the speed channel re-anchors to the logged speed (see [`speed_anchors`]).
    pub speed_anchor: Vec<bool>,
}

/// Where the speed channel re-anchors to the logged speed: every [`SPEED_WINDOW_S`], on the
/// first sample after a standstill, and after a tick the engine started or stopped in (see
/// [`partial_engine_ticks`]).
pub fn speed_anchors(vehicle: &Vehicle, rec: &Recording) -> Vec<bool> {
    let window = ((SPEED_WINDOW_S / rec.dt_s).round() as usize).max(2);
    let partial = partial_engine_ticks(vehicle, rec);
    (0..rec.len())
        .map(|k| k % window == 0 || rec.speed_mps[k - 1] <= STANDSTILL_MPS || partial[k - 1])
        .collect()
}

/// Ticks whose logged engine speed lies between standstill and idle: a tick's mean over which
/// the engine started or stopped (it cannot run below idle). A 1 Hz model cannot say what the
/// powertrain did within such a tick; its current and fuel are not compared (the speed channel
/// re-anchors after it). A log of instantaneous values has none.
pub fn partial_engine_ticks(vehicle: &Vehicle, rec: &Recording) -> Vec<bool> {
    let idle = vehicle.engine.idle_speed_radps;
    rec.engine_radps
        .iter()
        .map(|w| *w > 0.1 && *w < 0.95 * idle)
        .collect()
}

/// One step's part of a speed-channel difference `d`: d[k+1] − d[k], and 0 where the channel
/// re-anchors at k + 1 (there the difference restarts from zero).
pub fn speed_steps(d: &[f64], anchors: &[bool]) -> Vec<f64> {
    (0..d.len())
        .map(|k| {
            if k + 1 < d.len() && !anchors[k + 1] {
                d[k + 1] - d[k]
            } else {
                0.0
            }
        })
        .collect()
}

/// Half-width of the SoC estimate's moving average, samples.
const SOC_SMOOTHING_HALF: usize = 30;

/// A complementary filter of the logged SoC: q = ∫I dt/C_nom, then MA(SoC + q) − q with a
/// centred moving average. The logged SoC is quantised and noisy; a sharp limit at SoC_min fed
/// it directly would switch on noise. The current's fast part keeps every real step.
pub fn soc_estimate(vehicle: &Vehicle, rec: &Recording) -> Vec<f64> {
    let n = rec.len();
    let cap = vehicle.battery.capacity_c;
    let mut q = Vec::with_capacity(n);
    let mut acc = 0.0;
    for k in 0..n {
        q.push(acc);
        acc += rec.current_a[k] * rec.dt_s / cap;
    }
    let y: Vec<f64> = (0..n).map(|k| rec.soc[k] + q[k]).collect();
    let mut prefix = vec![0.0; n + 1];
    for k in 0..n {
        prefix[k + 1] = prefix[k] + y[k];
    }
    (0..n)
        .map(|k| {
            let h = SOC_SMOOTHING_HALF.min(k).min(n - 1 - k);
            let (a, b) = (k - h, k + h + 1);
            (prefix[b] - prefix[a]) / (b - a) as f64 - q[k]
        })
        .collect()
}

impl Prepared {
    pub fn new(vehicle: &Vehicle, rec: &Recording) -> Prepared {
        Prepared::with_input_speed(vehicle, rec, &rec.speed_mps)
    }

    /// The same with `speed` as the speed the components are fed (the machines' speeds, the
    /// road distance, the output torque's wheel speed): the logged speed re-timed onto the
    /// inputs' clock (see `sensor`). The speed channel still starts from and is compared with
    /// the logged speed.
    pub fn with_input_speed(vehicle: &Vehicle, rec: &Recording, speed: &[f64]) -> Prepared {
        let n = rec.len().min(speed.len());
        let t = &vehicle.transmission;
        let r_w = vehicle.body.wheel_radius_m;
        let (carrier, ring, mgbf) = (t.carrier_factor(), t.ring_to_wheel_factor(), t.mgb_factor());
        let mut p = Prepared {
            n,
            dt_s: rec.dt_s,
            mean_speed_mps: Vec::with_capacity(n),
            start_speed_mps: Vec::with_capacity(n),
            distance_m: Vec::with_capacity(n),
            wheel_radps: Vec::with_capacity(n),
            mga_radps: Vec::with_capacity(n),
            mgb_radps: Vec::with_capacity(n),
            engine_radps: Vec::with_capacity(n),
            mga_torque_nm: Vec::with_capacity(n),
            mgb_torque_nm: Vec::with_capacity(n),
            mga_floor_nm: Vec::with_capacity(n),
            mga_max_nm: Vec::with_capacity(n),
            mga_loss_w: Vec::with_capacity(n),
            mgb_loss_w: Vec::with_capacity(n),
            voc_v: Vec::with_capacity(n),
            r0_ohm: Vec::with_capacity(n),
            fuel_base_gps: Vec::with_capacity(n),
            output_torque_nm: Vec::with_capacity(n),
            temperature_c: rec.temp_c.clone(),
            equivalent_mass_kg: vehicle.equivalent_mass_kg(),
            soc: soc_estimate(vehicle, rec),
            fuel_energy_mj: {
                let mut e = 0.0;
                let per_g = vehicle.engine.fuel_lhv_jpg * rec.dt_s / 1e6;
                rec.fuel_gps
                    .iter()
                    .map(|f| {
                        let before = e;
                        e += f.max(0.0) * per_g;
                        before
                    })
                    .collect()
            },
            speed_anchor: speed_anchors(vehicle, rec),
        };
        let mut s = 0.0;
        for k in 0..n {
            let v0 = speed[k].max(0.0);
            let v1 = if k + 1 < n { speed[k + 1].max(0.0) } else { v0 };
            p.start_speed_mps.push(v0);
            let vbar = 0.5 * (v0 + v1);
            p.distance_m.push(s);
            s += vbar * rec.dt_s;
            let w_start = v0 / r_w;
            let w = vbar / r_w;
            let e = if rec.engine_radps[k] > 0.1 {
                rec.engine_radps[k]
            } else {
                0.0
            };
            let w_mga_start = carrier * e - ring * w_start;
            let w_mgb_start = mgbf * w_start;
            let w_mga = carrier * e - ring * w;
            let w_mgb = mgbf * w;
            let mga_max = vehicle.mga.max_torque_nm(w_mga_start);
            let mgb_max = vehicle.mgb.max_torque_nm(w_mgb_start);
            let floor = if e > 0.0 {
                (-vehicle.engine.max_torque_nm(e) / carrier).max(-mga_max)
            } else {
                -mga_max
            };
            let ta = rec.mga_torque_nm[k].clamp(-mga_max, mga_max).max(floor);
            let tb = rec.mgb_torque_nm[k].clamp(-mgb_max, mgb_max);
            p.mean_speed_mps.push(vbar);
            p.wheel_radps.push(w);
            p.mga_radps.push(w_mga);
            p.mgb_radps.push(w_mgb);
            p.engine_radps.push(e);
            p.mga_torque_nm.push(ta);
            p.mgb_torque_nm.push(tb);
            p.mga_floor_nm.push(floor);
            p.mga_max_nm.push(mga_max);
            p.mga_loss_w.push(vehicle.mga.loss_w(w_mga, ta));
            p.mgb_loss_w.push(vehicle.mgb.loss_w(w_mgb, tb));
            let soc = p.soc[k];
            p.voc_v.push(vehicle.battery.voc_v(soc));
            p.r0_ohm.push(vehicle.battery.r0_ohm(soc));
            p.fuel_base_gps
                .push(vehicle.engine.fuel_rate_gps(e, t.engine_torque_nm(ta, e)));
            p.output_torque_nm
                .push(t.output_torque_nm(ta, tb, w_start, e));
            let _ = w_mgb_start;
        }
        p
    }
}

/// The model's component outputs over one recording (one value per sample).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Channels {
    /// Logged battery current predicted from the machines' powers (I ← P_BATT ← P_MGA + P_MGB + P_AUX).
    pub current_a: Vec<f64>,
    /// Terminal voltage from the logged current and SoC (Eq. 2.4).
    pub voltage_v: Vec<f64>,
    /// SoC from the logged current (Eq. 2.3), each window's offset fitted.
    pub soc: Vec<f64>,
    /// Fuel rate from ω_ICE and the engine torque of Eq. (2.13).
    pub fuel_gps: Vec<f64>,
    /// Speed from the forces, re-anchored to the logged speed every [`SPEED_WINDOW_S`] and after
    /// each standstill.
    pub speed_mps: Vec<f64>,
    /// Intermediate signals, for localisation.
    pub battery_power_w: Vec<f64>,
    pub mga_power_w: Vec<f64>,
    pub mgb_power_w: Vec<f64>,
    pub mga_torque_nm: Vec<f64>,
    pub engine_torque_nm: Vec<f64>,
    pub discharge_limited: Vec<bool>,
}

/// One of the five channels the model is compared on. Per-channel values (noise levels, sums
/// of squares, sensor models) are `[T; Channel::COUNT]` arrays indexed by [`Channel::index`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    Current,
    Voltage,
    Soc,
    Fuel,
    Speed,
}

impl Channel {
    pub const COUNT: usize = 5;
    pub const ALL: [Channel; Channel::COUNT] = [
        Channel::Current,
        Channel::Voltage,
        Channel::Soc,
        Channel::Fuel,
        Channel::Speed,
    ];

    /// Its position in per-channel arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Its name in reports and figures.
    pub const fn name(self) -> &'static str {
        match self {
            Channel::Current => "current",
            Channel::Voltage => "voltage",
            Channel::Soc => "soc",
            Channel::Fuel => "fuel",
            Channel::Speed => "speed",
        }
    }
}

impl Channels {
    pub fn get(&self, c: Channel) -> &[f64] {
        match c {
            Channel::Current => &self.current_a,
            Channel::Voltage => &self.voltage_v,
            Channel::Soc => &self.soc,
            Channel::Fuel => &self.fuel_gps,
            Channel::Speed => &self.speed_mps,
        }
    }
}

/// The recorded counterpart of channel `c`.
pub fn recorded(rec: &Recording, c: Channel) -> &[f64] {
    match c {
        Channel::Current => &rec.current_a,
        Channel::Voltage => &rec.voltage_v,
        Channel::Soc => &rec.soc,
        Channel::Fuel => &rec.fuel_gps,
        Channel::Speed => &rec.speed_mps,
    }
}

/// The exact-form terminal power at a current limit (as `sim::step`), W.
#[inline]
fn terminal_power_at_current_w(voc_v: f64, r0_ohm: f64, max_current_a: f64) -> f64 {
    let i = max_current_a.min(voc_v / (2.0 * r0_ohm));
    voc_v * i - r0_ohm * i * i
}

/// Electrical power with the loss map scaled, Eqs. (2.6)-(2.7).
#[inline]
fn machine_power_w(m: &Motor, w: f64, t: f64, loss_scale: f64) -> f64 {
    w * t + loss_scale * m.loss_w(w, t)
}

/// The torque within [floor, max] nearest the request that draws at most `target_w` (Eq. 2.29
/// solved by bisection on the side where power falls).
fn limited_torque_nm(
    m: &Motor,
    w: f64,
    t_req: f64,
    floor: f64,
    max: f64,
    target_w: f64,
    ls: f64,
) -> f64 {
    let bound = if w > 0.0 { floor } else { max };
    if machine_power_w(m, w, bound, ls) > target_w {
        return bound;
    }
    let (mut ok, mut bad) = (bound, t_req);
    for _ in 0..40 {
        let mid = 0.5 * (ok + bad);
        if machine_power_w(m, w, mid, ls) <= target_w {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    ok
}

/// The battery side of one step: P_BATT,new, the corrected MGA torque, the limit flag.
struct Electric {
    battery_power_w: f64,
    mga_power_w: f64,
    mgb_power_w: f64,
    mga_torque_nm: f64,
    limited: bool,
}

#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "one step's inputs, named at the call sites"
)]
fn electric(
    veh: &Vehicle,
    terms: &Terms,
    k: usize,
    p: &Prepared,
    aux_w: f64,
    soc: f64,
    voc: f64,
    r0: f64,
) -> Electric {
    let ls = terms.motor_loss_scale;
    let (w_a, w_b) = (p.mga_radps[k], p.mgb_radps[k]);
    let mut ta = p.mga_torque_nm[k];
    let tb = p.mgb_torque_nm[k];
    let mut pa = w_a * ta + ls * p.mga_loss_w[k];
    let pb = w_b * tb + ls * p.mgb_loss_w[k];
    let aux = aux_w + terms.hidden_aux_w;
    let mut pbat = pa + pb + aux;
    // Eqs. (2.25)-(2.27) in the exact form of `sim::step`, with the term's SoC_min and V_min.
    let bat = &veh.battery;
    let cap = bat.capacity_c * terms.capacity_scale;
    let soc_lim = terminal_power_at_current_w(voc, r0, (soc - terms.soc_min) * cap / p.dt_s);
    let ocv_lim = terminal_power_at_current_w(voc, r0, (voc - terms.v_min_v) / r0);
    // A discharge limit never asks the pack to charge: below SoC_min it is zero (the printed
    // Eq. 2.25 turns negative there and would force regeneration).
    // The candidate's derating, inside the taper band only (above it the unextended limits
    // apply unchanged): the pack's peak power (its current limit at V_min, Eq. 2.26) scaled
    // linearly from full at SoC_min + width to zero at SoC_min.
    let taper_lim = if terms.soc_taper_width > 0.0 && soc < terms.soc_min + terms.soc_taper_width {
        let i_peak = bat.max_discharge_current_a.min((voc - terms.v_min_v) / r0);
        terminal_power_at_current_w(voc, r0, i_peak)
            * ((soc - terms.soc_min) / terms.soc_taper_width).clamp(0.0, 1.0)
    } else {
        f64::INFINITY
    };
    let lim = soc_lim.min(ocv_lim).min(taper_lim).max(0.0);
    let mut limited = false;
    if pbat > lim {
        limited = true;
        // Eqs. (2.28)-(2.33): the MGA torque that meets the limit.
        if w_a.abs() > MIN_CORRECTION_SPEED_RADPS {
            ta = limited_torque_nm(
                &veh.mga,
                w_a,
                ta,
                p.mga_floor_nm[k],
                p.mga_max_nm[k],
                lim - pb - aux,
                ls,
            );
            pa = machine_power_w(&veh.mga, w_a, ta, ls);
            pbat = pa + pb + aux;
        }
        pbat = pbat.min(lim.max(aux));
    }
    // Charge limit (the pack's current limit) and the candidate regeneration cap.
    let ic = -bat.max_charge_current_a;
    let pack_lim = ic * (voc - ic * r0).min(bat.v_max);
    pbat = pbat.max(pack_lim);
    if pbat < 0.0 && terms.regen_max_w.is_finite() {
        pbat = -soft_cap_w(-pbat, terms.regen_max_w, terms.regen_knee);
    }
    Electric {
        battery_power_w: pbat,
        mga_power_w: pa,
        mgb_power_w: pb,
        mga_torque_nm: ta,
        limited,
    }
}

/// A charge power `p_w` ≥ 0 through a cap `cap_w` of softness `knee` (0: min(p, cap); else the
/// algebraic saturation cap·u/(1 + u^n)^(1/n), n = 1/knee, evaluated without overflow).
#[inline]
fn soft_cap_w(p_w: f64, cap_w: f64, knee: f64) -> f64 {
    if knee <= 1e-3 {
        return p_w.min(cap_w);
    }
    let n = 1.0 / knee;
    let u = p_w / cap_w;
    if u <= 1.0 {
        cap_w * u * (1.0 + u.powf(n)).powf(-knee)
    } else {
        cap_w * (1.0 + u.powf(-n)).powf(-knee)
    }
}

/// Circuit values with the battery terms: V_oc + offset, R_0·scale·(1 + β(25 °C − T)).
#[inline]
fn circuit(terms: &Terms, voc: f64, r0: f64, temp_c: Option<f64>) -> (f64, f64) {
    let temp_factor = temp_c.map_or(1.0, |t| {
        (1.0 + terms.resistance_beta_per_k * (REFERENCE_TEMP_C - t)).max(0.05)
    });
    (
        voc + terms.ocv_offset_v,
        (r0 * terms.resistance_scale * temp_factor).max(1e-5),
    )
}

/// Eq. (2.2): the current of a terminal power, clamped to the circuit's maximum power.
#[inline]
fn current_a(voc: f64, r0: f64, power_w: f64) -> f64 {
    let pmax = voc * voc / (4.0 * r0);
    let disc = (voc * voc - 4.0 * power_w.min(pmax) * r0).max(0.0);
    (voc - disc.sqrt()) / (2.0 * r0)
}

/// Fuel rate with the fuel terms; `energy_mj` is the fuel energy burned so far.
#[inline]
fn fuel(terms: &Terms, base: f64, energy_mj: f64) -> f64 {
    let warm = if terms.warmup_fraction > 0.0 {
        1.0 + terms.warmup_fraction * (-energy_mj / terms.warmup_energy_mj.max(1e-6)).exp()
    } else {
        1.0
    };
    base * terms.fuel_scale * warm
}

/// Profiles out each SoC window's offset (SoC = offset + ∫I): `model` is shifted window by window
/// so that its mean residual against `data` is zero.
pub fn profile_soc_offsets(data: &[f64], model: &mut [f64], dt_s: f64) {
    let n = model.len().min(data.len());
    let soc_window = ((SOC_WINDOW_S / dt_s).round() as usize).max(2);
    let mut start = 0;
    while start < n {
        let end = (start + soc_window).min(n);
        let mean_res: f64 =
            (start..end).map(|k| data[k] - model[k]).sum::<f64>() / (end - start) as f64;
        for m in &mut model[start..end] {
            *m += mean_res;
        }
        start = end;
    }
}

/// Road load with the body terms and grade, Eqs. (2.21)-(2.23).
#[inline]
fn road_load_n(veh: &Vehicle, terms: &Terms, v: f64, grade: f64, m_eq: f64) -> f64 {
    let b = &veh.body;
    terms.rolling_scale * (b.road_load_a_n + b.road_load_b_nspm * v)
        + terms.aero_scale * b.road_load_c_ns2pm2 * v * v
        + m_eq * G_MPS2 * grade.sin()
}

/// Component-by-component replay: every component fed its recorded inputs. With a `regime` mask
/// and `terms.regime_b`, sample k uses `terms` where the mask is true and `regime_b` elsewhere
/// (a regime test's split model); otherwise `terms` throughout.
pub fn components(
    veh: &Vehicle,
    rec: &Recording,
    p: &Prepared,
    all_terms: &Terms,
    regime: Option<&[bool]>,
    out: &mut Channels,
) {
    let n = p.n;
    let dt = p.dt_s;
    for v in [
        &mut out.current_a,
        &mut out.voltage_v,
        &mut out.soc,
        &mut out.fuel_gps,
        &mut out.speed_mps,
        &mut out.battery_power_w,
        &mut out.mga_power_w,
        &mut out.mgb_power_w,
        &mut out.mga_torque_nm,
        &mut out.engine_torque_nm,
    ] {
        v.clear();
        v.reserve(n);
    }
    out.discharge_limited.clear();
    let tr = &veh.transmission;
    let r_w = veh.body.wheel_radius_m;
    let soc_window = ((SOC_WINDOW_S / dt).round() as usize).max(2);
    let mut v_pred = 0.0;
    let mut soc_int = 0.0;
    for k in 0..n {
        let terms = match (&all_terms.regime_b, regime) {
            (Some(b), Some(mask)) if !mask.get(k).copied().unwrap_or(true) => b.as_ref(),
            _ => all_terms,
        };
        let m_eq = p.equivalent_mass_kg + terms.mass_delta_kg;
        let cap = veh.battery.capacity_c * terms.capacity_scale;
        let temp = p.temperature_c.as_ref().map(|t| t[k]);
        let (voc, r0) = circuit(terms, p.voc_v[k], p.r0_ohm[k], temp);
        let e = electric(veh, terms, k, p, rec.aux_w[k], p.soc[k], voc, r0);
        let i = current_a(voc, r0, e.battery_power_w);
        out.current_a.push(i + terms.current_bias_a);
        out.battery_power_w.push(e.battery_power_w);
        out.mga_power_w.push(e.mga_power_w);
        out.mgb_power_w.push(e.mgb_power_w);
        out.mga_torque_nm.push(e.mga_torque_nm);
        out.discharge_limited.push(e.limited);
        // Battery circuit fed the logged current, Eq. (2.4).
        let i_true = rec.current_a[k] - terms.current_bias_a;
        out.voltage_v.push(voc - i_true * r0);
        // SoC integrator fed the logged current, Eq. (2.3); offsets fitted per window below.
        if k % soc_window == 0 {
            soc_int = 0.0;
        }
        out.soc.push(soc_int);
        soc_int -= i_true * dt / cap;
        // Fuel, Eqs. (2.13), (2.1), (2.35), with the MGA torque the limit left.
        let eng = p.engine_radps[k];
        let t_ice = tr.engine_torque_nm(e.mga_torque_nm, eng);
        out.engine_torque_nm.push(t_ice);
        let base = if e.mga_torque_nm == p.mga_torque_nm[k] {
            p.fuel_base_gps[k]
        } else {
            veh.engine.fuel_rate_gps(eng, t_ice)
        };
        out.fuel_gps.push(fuel(terms, base, p.fuel_energy_mj[k]));
        // Longitudinal dynamics, Eq. (2.19), re-anchored every window.
        if p.speed_anchor[k] {
            v_pred = rec.speed_mps[k].max(0.0);
        }
        out.speed_mps.push(v_pred);
        let t_out = if e.mga_torque_nm == p.mga_torque_nm[k] {
            p.output_torque_nm[k]
        } else {
            tr.output_torque_nm(
                e.mga_torque_nm,
                p.mgb_torque_nm[k],
                p.start_speed_mps[k] / r_w,
                eng,
            )
        };
        let grade = rec.grade_rad.as_ref().map_or(0.0, |g| g[k]) + terms.grade_rad(p.distance_m[k]);
        let f =
            t_out / r_w - rec.brake_n[k].max(0.0) - road_load_n(veh, terms, v_pred, grade, m_eq);
        v_pred = (v_pred + f / m_eq * dt).max(0.0);
    }
    // Profile out each SoC window's offset: SoC = offset + ∫.
    profile_soc_offsets(&rec.soc, &mut out.soc, dt);
}

/// Open-loop replay: the logged inputs drive the whole model from the logged initial SoC and
/// speed; SoC and v are the model's own states (Fig. 2.31, §2.4).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OpenLoop {
    pub soc: Vec<f64>,
    pub current_a: Vec<f64>,
    pub voltage_v: Vec<f64>,
    pub fuel_gps: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub battery_power_w: Vec<f64>,
}

pub fn open_loop(veh: &Vehicle, rec: &Recording, terms: &Terms) -> OpenLoop {
    let n = rec.len();
    let dt = rec.dt_s;
    let tr = &veh.transmission;
    let r_w = veh.body.wheel_radius_m;
    let m_eq = veh.equivalent_mass_kg() + terms.mass_delta_kg;
    let cap = veh.battery.capacity_c * terms.capacity_scale;
    let (carrier, ring, mgbf) = (
        tr.carrier_factor(),
        tr.ring_to_wheel_factor(),
        tr.mgb_factor(),
    );
    let mut o = OpenLoop::default();
    let mut energy_mj = 0.0;
    let per_g_mj = veh.engine.fuel_lhv_jpg * dt / 1e6;
    let mut soc = rec.soc[0];
    let mut v = rec.speed_mps[0].max(0.0);
    let mut s = 0.0;
    let one = Prepared {
        n: 1,
        dt_s: dt,
        mean_speed_mps: vec![0.0],
        start_speed_mps: vec![0.0],
        distance_m: vec![0.0],
        wheel_radps: vec![0.0],
        mga_radps: vec![0.0],
        mgb_radps: vec![0.0],
        engine_radps: vec![0.0],
        mga_torque_nm: vec![0.0],
        mgb_torque_nm: vec![0.0],
        mga_floor_nm: vec![0.0],
        mga_max_nm: vec![0.0],
        mga_loss_w: vec![0.0],
        mgb_loss_w: vec![0.0],
        voc_v: vec![0.0],
        r0_ohm: vec![0.0],
        fuel_base_gps: vec![0.0],
        output_torque_nm: vec![0.0],
        temperature_c: None,
        equivalent_mass_kg: m_eq,
        soc: vec![0.0],
        fuel_energy_mj: vec![0.0],
        speed_anchor: vec![true],
    };
    let mut step = one;
    for k in 0..n {
        let e_w = if rec.engine_radps[k] > 0.1 {
            rec.engine_radps[k]
        } else {
            0.0
        };
        let w0 = v / r_w;
        let mga_max = veh.mga.max_torque_nm(carrier * e_w - ring * w0);
        let mgb_max = veh.mgb.max_torque_nm(mgbf * w0);
        let floor = if e_w > 0.0 {
            (-veh.engine.max_torque_nm(e_w) / carrier).max(-mga_max)
        } else {
            -mga_max
        };
        let ta = rec.mga_torque_nm[k].clamp(-mga_max, mga_max).max(floor);
        let tb = rec.mgb_torque_nm[k].clamp(-mgb_max, mgb_max);
        let grade = rec.grade_rad.as_ref().map_or(0.0, |g| g[k]) + terms.grade_rad(s);
        // Force side at v(t−1) (predictor with the requested torques, then corrected).
        let accel = |ta: f64| {
            let t_out = tr.output_torque_nm(ta, tb, w0, e_w);
            (t_out / r_w - rec.brake_n[k].max(0.0) - road_load_n(veh, terms, v, grade, m_eq)) / m_eq
        };
        let mut v1 = (v + accel(ta) * dt).max(0.0);
        let temp = rec.temp_c.as_ref().map(|t| t[k]);
        let (voc, r0) = circuit(terms, veh.battery.voc_v(soc), veh.battery.r0_ohm(soc), temp);
        let mut el = None;
        for _ in 0..3 {
            let w = 0.5 * (v + v1) / r_w;
            let w_a = carrier * e_w - ring * w;
            let w_b = mgbf * w;
            step.mga_radps[0] = w_a;
            step.mgb_radps[0] = w_b;
            step.mga_torque_nm[0] = ta;
            step.mgb_torque_nm[0] = tb;
            step.mga_floor_nm[0] = floor;
            step.mga_max_nm[0] = mga_max;
            step.mga_loss_w[0] = veh.mga.loss_w(w_a, ta);
            step.mgb_loss_w[0] = veh.mgb.loss_w(w_b, tb);
            let e = electric(veh, terms, 0, &step, rec.aux_w[k], soc, voc, r0);
            let v_new = (v + accel(e.mga_torque_nm) * dt).max(0.0);
            let done = (v_new - v1).abs() < 1e-6;
            v1 = v_new;
            el = Some(e);
            if done {
                break;
            }
        }
        let Some(e) = el else { continue };
        let i = current_a(voc, r0, e.battery_power_w);
        o.soc.push(soc);
        o.speed_mps.push(v);
        o.current_a.push(i + terms.current_bias_a);
        o.voltage_v.push(voc - i * r0);
        o.battery_power_w.push(e.battery_power_w);
        let t_ice = tr.engine_torque_nm(e.mga_torque_nm, e_w);
        let base = veh.engine.fuel_rate_gps(e_w, t_ice);
        o.fuel_gps.push(fuel(terms, base, energy_mj));
        energy_mj += rec.fuel_gps[k].max(0.0) * per_g_mj;
        soc -= i * dt / cap;
        s += 0.5 * (v + v1) * dt;
        v = v1;
    }
    o
}
