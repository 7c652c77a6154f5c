//! The truth side of the concealed-effect scenarios: a plant written apart from the diagnosis's
//! model and its candidate terms, in which each hidden effect takes the functional form reality
//! would give it (a smooth discharge-power taper, an HVAC load that cycles, Arrhenius resistance,
//! an elevation profile, gusting wind, a coolant-temperature warm-up heated by the fuel burned and
//! cooling while the engine is off, a drifting current sensor), and two effects no library term
//! has the form of (a coulombic efficiency below 1 only while charging, a resistance that is
//! higher only while charging).
//!
//! Guarantee: with no effect the plant follows the vehicle's published equations (Eqs. 2.2-2.23,
//! the pack's current and voltage limits), so a null case differs from the model only by the
//! sensors' noise and quantisation; it never panics and keeps SoC and v finite.

use crate::units::G_MPS2;
use crate::vehicle::motor::Motor;
use crate::vehicle::Vehicle;

/// The hidden effects of one truth vehicle (None: absent).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Effects {
    /// (SoC where discharge power reaches zero, taper width in SoC): P_max = P_peak·smoothstep.
    pub power_taper: Option<(f64, f64)>,
    /// (gain, load slope): ṁ·gain·(1 + slope·(T/T_max − ½)).
    pub fuel_gain: Option<(f64, f64)>,
    /// (mean W, relative swing, period s): a compressor cycling about its mean.
    pub hvac: Option<(f64, f64, f64)>,
    /// Capacity factor.
    pub capacity: Option<f64>,
    /// (factor, rise per 100 A): R = R0·factor·(1 + c·|I|/100).
    pub resistance: Option<(f64, f64)>,
    /// (activation temperature E/R in K, start °C, end °C, warm-up time constant s).
    pub arrhenius: Option<(f64, f64, f64, f64)>,
    /// (offset V, relative slope per unit SoC): V_oc + o·(1 + s·(SoC − ½)).
    pub ocv: Option<(f64, f64)>,
    /// Soft regeneration cap, W: P ≥ −P_cap·tanh(−P/P_cap).
    pub regen_cap_w: Option<f64>,
    /// Elevation profile h(s) = Σ a_i·sin(2πs/λ_i + φ_i): (a m, λ m, φ rad).
    pub hills: Option<Vec<(f64, f64, f64)>>,
    pub mass_delta_kg: Option<f64>,
    /// (rolling factor, aero factor, wind gust σ m/s).
    pub road_load: Option<(f64, f64, f64)>,
    /// (loss factor, extra W per rad/s).
    pub motor_loss: Option<(f64, f64)>,
    /// A cold engine's extra fuel, from a lumped coolant temperature (see [`Warmup`]).
    pub warmup: Option<Warmup>,
    /// (bias A, drift A per hour).
    pub current_bias: Option<(f64, f64)>,
    /// Out of the library: the share of a charging current that is stored (< 1 only while
    /// charging; discharge is counted in full).
    pub coulombic_efficiency: Option<f64>,
    /// Out of the library: the factor on R0 while the pack is charging (only then).
    pub charge_resistance: Option<f64>,
}

/// Engine warm-up as a lumped coolant and block: C·dT/dt = η_heat·P_fuel − h·(T − T_amb), the
/// heat of the fuel burned warming it and the air cooling it (also while the engine is off);
/// friction, hence extra fuel, falls with the square of the temperature deficit:
/// ṁ·(1 + a·((T_warm − T)/(T_warm − T_amb))²), none once warm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warmup {
    /// Extra fuel fraction at ambient temperature.
    pub extra: f64,
    pub ambient_c: f64,
    pub warm_c: f64,
    /// Heat capacity of the block and coolant, J/K.
    pub capacity_j_per_k: f64,
    /// Share of the fuel's heat (LHV) that goes into the coolant.
    pub heat_share: f64,
    /// Heat loss to the air, W/K.
    pub loss_w_per_k: f64,
}

impl Warmup {
    /// The extra fuel fraction at coolant temperature `t_c`.
    pub fn extra_at(&self, t_c: f64) -> f64 {
        let deficit = ((self.warm_c - t_c) / (self.warm_c - self.ambient_c)).clamp(0.0, 1.0);
        self.extra * deficit * deficit
    }
}

impl Effects {
    /// The road's grade at distance s from the elevation profile.
    pub fn grade_rad(&self, s_m: f64) -> f64 {
        self.hills.as_ref().map_or(0.0, |h| {
            let dh: f64 = h
                .iter()
                .map(|&(a, l, ph)| {
                    a * 2.0 * std::f64::consts::PI / l
                        * (2.0 * std::f64::consts::PI * s_m / l + ph).cos()
                })
                .sum();
            dh.atan()
        })
    }
    /// The hidden HVAC load at time t, W: a compressor cycling about its mean.
    pub fn hvac_w(&self, t_s: f64) -> f64 {
        self.hvac.map_or(0.0, |(m, sw, per)| {
            let ph = 2.0 * std::f64::consts::PI * t_s / per;
            (m * (1.0 + sw * (ph.sin() + 0.3 * (3.0 * ph).sin()))).max(0.0)
        })
    }
    /// Pack temperature at time t, °C.
    pub fn temperature_c(&self, t_s: f64) -> f64 {
        self.arrhenius
            .map_or(25.0, |(_, a, b, tau)| b + (a - b) * (-t_s / tau).exp())
    }
}

/// The truth plant's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    pub t_s: f64,
    pub soc: f64,
    pub v_mps: f64,
    pub s_m: f64,
    pub v_batt_v: f64,
    pub engine_on_s: f64,
    pub wind_mps: f64,
    /// Coolant temperature, °C (the warm-up's state).
    pub coolant_c: f64,
}

/// What one truth step produced (at the step's start state, over the step).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TruthSignals {
    pub current_a: f64,
    pub voltage_v: f64,
    pub fuel_gps: f64,
    /// Fuel rate of the map before the hidden fuel terms, g/s.
    pub fuel_map_gps: f64,
    /// The hidden map scale's factor on this step (1 without it).
    pub fuel_scale: f64,
    pub mga_power_w: f64,
    pub mgb_power_w: f64,
    pub mga_radps: f64,
    pub mgb_radps: f64,
    pub hvac_w: f64,
    pub temp_c: f64,
    pub grade_rad: f64,
    /// Battery power the hidden taper took away from what the pack's own limits allow, W (≥ 0).
    pub taper_cut_w: f64,
    /// Charge power the hidden regeneration cap took away, W (≥ 0).
    pub regen_cut_w: f64,
    /// The warm-up's extra fuel fraction on this step (0 without it).
    pub warmup_extra: f64,
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The truth plant of one vehicle with its effects.
#[derive(Debug, Clone)]
pub struct TruthPlant<'a> {
    pub vehicle: &'a Vehicle,
    pub fx: Effects,
    m_eq: f64,
}

impl<'a> TruthPlant<'a> {
    pub fn new(vehicle: &'a Vehicle, fx: Effects) -> TruthPlant<'a> {
        let m_eq = vehicle.equivalent_mass_kg() + fx.mass_delta_kg.unwrap_or(0.0);
        TruthPlant { vehicle, fx, m_eq }
    }

    fn motor_power(&self, m: &Motor, w: f64, t: f64) -> f64 {
        let (f, extra) = self.fx.motor_loss.unwrap_or((1.0, 0.0));
        w * t + f * m.loss_w(w, t) + extra * w.abs()
    }

    fn circuit(&self, soc: f64, t_s: f64, current_guess_a: f64) -> (f64, f64) {
        let b = &self.vehicle.battery;
        let mut voc = b.voc_v(soc);
        if let Some((o, s)) = self.fx.ocv {
            voc += o * (1.0 + s * (soc - 0.5));
        }
        let mut r = b.r0_ohm(soc);
        if let Some((f, c)) = self.fx.resistance {
            r *= f * (1.0 + c * current_guess_a.abs() / 100.0);
        }
        if let Some((ea, ..)) = self.fx.arrhenius {
            let tk = self.fx.temperature_c(t_s) + 273.15;
            r *= (ea * (1.0 / tk - 1.0 / 298.15)).exp();
        }
        (voc, r)
    }

    /// A torque between `t_req` and `bound` at which the machine draws `target_w` (secant on
    /// P(T), bracketed).
    fn torque_for_power(&self, m: &Motor, w: f64, t_req: f64, bound: f64, target_w: f64) -> f64 {
        let f = |t: f64| self.motor_power(m, w, t) - target_w;
        if f(bound) >= 0.0 {
            return bound;
        }
        let (mut a, mut b) = (bound, t_req);
        let (mut fa, mut fb) = (f(a), f(b));
        for _ in 0..60 {
            let c = if (fb - fa).abs() > 1e-12 {
                b - fb * (b - a) / (fb - fa)
            } else {
                0.5 * (a + b)
            };
            let c = if (c - a) * (c - b) < 0.0 {
                c
            } else {
                0.5 * (a + b)
            };
            let fc = f(c);
            if fc.abs() < 1e-6 {
                return c;
            }
            if fc < 0.0 {
                a = c;
                fa = fc;
            } else {
                b = c;
                fb = fc;
            }
            if (b - a).abs() < 1e-9 {
                break;
            }
        }
        a
    }

    /// Advances the state by one step under the requested commands; returns the signals and
    /// the requests' outcome.
    #[expect(clippy::too_many_arguments, reason = "the logged inputs of one step")]
    pub fn step(
        &self,
        x: &mut TruthState,
        engine_radps: f64,
        mga_req_nm: f64,
        mgb_req_nm: f64,
        brake_n: f64,
        aux_w: f64,
        dt_s: f64,
        gust: f64,
    ) -> TruthSignals {
        let veh = self.vehicle;
        let tr = &veh.transmission;
        let bat = &veh.battery;
        let r_w = veh.body.wheel_radius_m;
        let (carrier, ring, mgbf) = (
            tr.carrier_factor(),
            tr.ring_to_wheel_factor(),
            tr.mgb_factor(),
        );
        let e = if engine_radps > 0.1 {
            engine_radps
        } else {
            0.0
        };
        let w0 = x.v_mps / r_w;
        let a_max = veh.mga.max_torque_nm(carrier * e - ring * w0);
        let b_max = veh.mgb.max_torque_nm(mgbf * w0);
        let a_floor = if e > 0.0 {
            (-veh.engine.max_torque_nm(e) / carrier).max(-a_max)
        } else {
            -a_max
        };
        let ta0 = mga_req_nm.clamp(-a_max, a_max).max(a_floor);
        let tb0 = mgb_req_nm.clamp(-b_max, b_max);
        let grade = self.fx.grade_rad(x.s_m);
        let (kr, ka, _) = self.fx.road_load.unwrap_or((1.0, 1.0, 0.0));
        let b = &veh.body;
        let va = x.v_mps + x.wind_mps;
        let f_rl = kr * (b.road_load_a_n + b.road_load_b_nspm * x.v_mps)
            + ka * b.road_load_c_ns2pm2 * va * va.abs()
            + self.m_eq * G_MPS2 * grade.sin();
        let hvac = self.fx.hvac_w(x.t_s);
        let aux = aux_w + hvac;
        let advance = |ta: f64, tb: f64, brake: f64| {
            let t_out = tr.output_torque_nm(ta, tb, w0, e);
            (x.v_mps + (t_out / r_w - brake - f_rl) / self.m_eq * dt_s).max(0.0)
        };
        let mut v1 = advance(ta0, tb0, brake_n.max(0.0));
        let mut out = TruthSignals::default();
        let (mut i, mut vt) = (0.0, x.v_batt_v);
        let mut ta = ta0;
        let mut tb;
        for _pass in 0..4 {
            let w = 0.5 * (x.v_mps + v1) / r_w;
            let (wa, wb) = (carrier * e - ring * w, mgbf * w);
            ta = ta0;
            tb = tb0;
            let mut pa = self.motor_power(&veh.mga, wa, ta);
            let mut pb = self.motor_power(&veh.mgb, wb, tb);
            let demand = pa + pb + aux;
            let (voc, r) = self.circuit(x.soc, x.t_s, i);
            // The pack's discharge capability: its current limit, V_min, the SoC floor, and the
            // hidden taper towards the floor.
            let i_max = bat
                .max_discharge_current_a
                .min((voc - bat.v_min) / r)
                .min(voc / (2.0 * r));
            let mut p_max = voc * i_max - r * i_max * i_max;
            let floor_soc = self.fx.power_taper.map_or(bat.soc_min, |(s0, _)| s0);
            let i_soc = ((x.soc - floor_soc) * bat.capacity_c * self.fx.capacity.unwrap_or(1.0)
                / dt_s)
                .max(0.0);
            let i_soc = i_soc.min(voc / (2.0 * r));
            p_max = p_max.min(voc * i_soc - r * i_soc * i_soc);
            let p_max_untapered = p_max;
            if let Some((s0, width)) = self.fx.power_taper {
                p_max *= smoothstep((x.soc - s0) / width);
            }
            let mut brake = brake_n.max(0.0);
            let mut p = demand;
            if p > p_max {
                if wa.abs() > 1.0 {
                    let bound = if wa > 0.0 { a_floor } else { a_max };
                    ta = self.torque_for_power(&veh.mga, wa, ta, bound, p_max - pb - aux);
                    pa = self.motor_power(&veh.mga, wa, ta);
                }
                if pa + pb + aux > p_max && wb.abs() > 1.0 {
                    let bound = if wb > 0.0 { -b_max } else { b_max };
                    tb = self.torque_for_power(&veh.mgb, wb, tb, bound, p_max - pa - aux);
                    pb = self.motor_power(&veh.mgb, wb, tb);
                }
                p = (pa + pb + aux).min(p_max.max(aux));
            }
            // Charge side: the pack's current limit, and the hidden soft cap; the brake blends in
            // what regeneration loses, so the deceleration is kept.
            let ic = -bat.max_charge_current_a;
            let p_min = ic * (voc - ic * r).min(bat.v_max);
            let mut q = p.max(p_min);
            out.taper_cut_w = (demand.min(p_max_untapered) - p).max(0.0);
            out.regen_cut_w = 0.0;
            if let (Some(cap), true) = (self.fx.regen_cap_w, q < 0.0) {
                let uncapped = q;
                q = -cap * (-q / cap).tanh();
                out.regen_cut_w = q - uncapped;
            }
            if q > p && wb.abs() > 1.0 && tb * wb < 0.0 {
                let before = tr.output_torque_nm(ta, tb, w0, e);
                let t_new = self.torque_for_power(&veh.mgb, wb, 0.0, tb, q - pa - aux);
                let after = tr.output_torque_nm(ta, t_new, w0, e);
                tb = t_new;
                pb = self.motor_power(&veh.mgb, wb, tb);
                brake += ((after - before) / r_w).max(0.0);
                let _ = pb;
            }
            // The charging-only resistance: the circuit while charging has its own R.
            let r = match (self.fx.charge_resistance, q < 0.0) {
                (Some(k), true) => r * k,
                _ => r,
            };
            let pmax_c = voc * voc / (4.0 * r);
            let disc = (voc * voc - 4.0 * q.min(pmax_c) * r).max(0.0);
            i = (voc - disc.sqrt()) / (2.0 * r);
            vt = voc - i * r;
            out.mga_power_w = pa;
            out.mgb_power_w = self.motor_power(&veh.mgb, wb, tb);
            out.mga_radps = wa;
            out.mgb_radps = wb;
            let v_new = advance(ta, tb, brake);
            let done = (v_new - v1).abs() < 1e-7;
            v1 = v_new;
            if done {
                break;
            }
        }
        let t_ice = tr.engine_torque_nm(ta, e);
        let mut fuel = veh.engine.fuel_rate_gps(e, t_ice);
        out.fuel_map_gps = fuel;
        out.fuel_scale = 1.0;
        if let Some((g, slope)) = self.fx.fuel_gain {
            let tmax = if e > 0.0 {
                veh.engine.max_torque_nm(e)
            } else {
                1.0
            };
            out.fuel_scale = g * (1.0 + slope * (t_ice / tmax - 0.5));
            fuel *= out.fuel_scale;
        }
        if let Some(w) = self.fx.warmup {
            out.warmup_extra = w.extra_at(x.coolant_c);
            fuel *= 1.0 + out.warmup_extra;
            let heat_w = w.heat_share * fuel.max(0.0) * veh.engine.fuel_lhv_jpg;
            x.coolant_c +=
                (heat_w - w.loss_w_per_k * (x.coolant_c - w.ambient_c)) * dt_s / w.capacity_j_per_k;
        }
        out.fuel_gps = fuel.max(0.0);
        out.current_a = i;
        out.voltage_v = vt;
        out.hvac_w = hvac;
        out.temp_c = self.fx.temperature_c(x.t_s);
        out.grade_rad = grade;
        let cap = bat.capacity_c * self.fx.capacity.unwrap_or(1.0);
        let stored = match (self.fx.coulombic_efficiency, i < 0.0) {
            (Some(eta), true) => eta,
            _ => 1.0,
        };
        x.soc -= stored * i * dt_s / cap;
        x.s_m += 0.5 * (x.v_mps + v1) * dt_s;
        x.v_mps = v1;
        x.v_batt_v = vt;
        if e > 0.0 {
            x.engine_on_s += dt_s;
        }
        if let Some((_, _, sigma)) = self.fx.road_load {
            // Gusts: a first-order (coloured) wind speed with time constant 30 s.
            let a = (-dt_s / 30.0).exp();
            x.wind_mps = a * x.wind_mps + sigma * (1.0 - a * a).sqrt() * gust;
        }
        x.t_s += dt_s;
        out
    }
}
