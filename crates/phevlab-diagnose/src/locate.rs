//! Localisation: walk the model's causal graph (SoC ← I_BATT ← P_BATT ← P_MGA + P_MGB + P_AUX;
//! fuel ← ω_ICE, T_ICE; v ← T_OUT, F_brake, road load, grade, mass) over whichever intermediate
//! signals were recorded, and report the most upstream component whose output disagrees while
//! its inputs agree.
//!
//! Guarantee: a node counts as disagreeing only if its smoothed residual stands well above the
//! residual's own white-noise scale; signals not recorded are skipped, never guessed.

use super::compare::smooth;
use super::model::{Channels, OpenLoop, Prepared};
use super::recording::Recording;
use crate::protocol::diagnosis::Located;

/// A node disagrees when RMS(smoothed residual) exceeds this many white-noise scales.
pub const DISAGREE_RATIO: f64 = 3.0;

/// RMS of the smoothed residual over its white-noise scale (MAD of first differences).
pub fn ratio(data: &[f64], model: &[f64]) -> f64 {
    let r: Vec<f64> = data.iter().zip(model).map(|(d, m)| d - m).collect();
    if r.len() < 3 {
        return 0.0;
    }
    // A gated signal (fuel with the engine off) reads exactly zero for long stretches, where its
    // residual does not move: its noise scale is measured where it is on.
    let on: Vec<f64> = (1..r.len())
        .filter(|&k| data[k] != 0.0 && data[k - 1] != 0.0)
        .map(|k| (r[k] - r[k - 1]).abs())
        .collect();
    let mut d: Vec<f64> = if on.len() >= 10 {
        on
    } else {
        r.windows(2).map(|w| (w[1] - w[0]).abs()).collect()
    };
    d.sort_by(f64::total_cmp);
    // A signal that is exactly zero throughout has a zero median step: the scale is then floored
    // at 1e-3 of the data's RMS.
    let rms_data = (data.iter().map(|v| v * v).sum::<f64>() / data.len() as f64).sqrt();
    let sigma = (1.4826 * d[d.len() / 2] / std::f64::consts::SQRT_2)
        .max(1e-3 * rms_data)
        .max(1e-12);
    let s = smooth(&r);
    let rms = (s.iter().map(|v| v * v).sum::<f64>() / s.len() as f64).sqrt();
    rms / sigma
}

struct Node {
    name: &'static str,
    ratio: Option<f64>,
}

impl Node {
    fn bad(&self) -> bool {
        self.ratio.is_some_and(|r| r > DISAGREE_RATIO)
    }
    fn line(&self) -> String {
        match self.ratio {
            Some(r) => format!(
                "{}: {} (smoothed residual {:.1}× its noise)",
                self.name,
                if r > DISAGREE_RATIO {
                    "disagrees"
                } else {
                    "agrees"
                },
                r
            ),
            None => format!("{}: not recorded", self.name),
        }
    }
}

/// The walk over one recording (the model before any fitted term).
pub fn walk(rec: &Recording, p: &Prepared, ch: &Channels, ol: &OpenLoop) -> Located {
    let iv: Vec<f64> = rec
        .current_a
        .iter()
        .zip(&rec.voltage_v)
        .map(|(i, v)| i * v)
        .collect();
    let opt = |name, data: Option<&Vec<f64>>, model: &[f64]| Node {
        name,
        ratio: data.map(|d| ratio(d, model)),
    };
    let soc_ol = opt("SoC, open loop", Some(&rec.soc), &ol.soc);
    let cur_ol = opt(
        "battery current, open loop",
        Some(&rec.current_a),
        &ol.current_a,
    );
    let cur = opt(
        "battery current from the machines' powers (component)",
        Some(&rec.current_a),
        &ch.current_a,
    );
    let circuit = opt(
        "battery circuit V(I, SoC) fed the logged current (component)",
        Some(&rec.voltage_v),
        &ch.voltage_v,
    );
    let coulomb = opt(
        "SoC from the logged current (component)",
        Some(&rec.soc),
        &ch.soc,
    );
    let power = opt(
        "battery power I·V against P_MGA + P_MGB + P_AUX",
        Some(&iv),
        &ch.battery_power_w,
    );
    let pa = opt(
        "MGA electrical power",
        rec.mga_power_w.as_ref(),
        &ch.mga_power_w,
    );
    let pb = opt(
        "MGB electrical power",
        rec.mgb_power_w.as_ref(),
        &ch.mgb_power_w,
    );
    let aux_model: Vec<f64> = (0..p.n)
        .map(|k| {
            iv[k]
                - rec.mga_power_w.as_ref().map_or(0.0, |x| x[k])
                - rec.mgb_power_w.as_ref().map_or(0.0, |x| x[k])
        })
        .collect();
    let aux = Node {
        name: "auxiliary power (I·V − logged P_MGA − logged P_MGB against logged P_AUX)",
        ratio: (rec.mga_power_w.is_some() && rec.mgb_power_w.is_some())
            .then(|| ratio(&aux_model, &rec.aux_w)),
    };
    let wa = opt(
        "MGA speed (Eq. 2.12 from ω_ICE and v)",
        rec.mga_radps.as_ref(),
        &p.mga_radps,
    );
    let wb = opt(
        "MGB speed (Eq. 2.11 from v)",
        rec.mgb_radps.as_ref(),
        &p.mgb_radps,
    );
    let fuel = opt(
        "fuel rate from ω_ICE and T_ICE (component)",
        Some(&rec.fuel_gps),
        &ch.fuel_gps,
    );
    let tice = opt(
        "engine torque (Eq. 2.13 from T_MGA)",
        rec.engine_torque_nm.as_ref(),
        &ch.engine_torque_nm,
    );
    let speed = opt(
        "speed from the forces (component)",
        Some(&rec.speed_mps),
        &ch.speed_mps,
    );

    let mut trace = Vec::new();
    let mut found: Vec<&str> = Vec::new();
    if soc_ol.bad() || cur_ol.bad() || cur.bad() || circuit.bad() || coulomb.bad() {
        for n in [&soc_ol, &cur_ol] {
            if n.bad() {
                trace.push(n.name.to_owned());
            }
        }
        if circuit.bad() {
            trace.push(circuit.name.to_owned());
            found.push("battery circuit (V_oc, R_0)");
        } else if coulomb.bad() {
            trace.push(coulomb.name.to_owned());
            found.push("battery charge counting (capacity or current sensor)");
        } else if power.bad() || cur.bad() {
            trace.push(power.name.to_owned());
            if pa.ratio.is_some() && pb.ratio.is_some() {
                if pa.bad() && !pb.bad() {
                    trace.push(pa.name.to_owned());
                    if wa.ratio.is_some() && !wa.bad() {
                        trace.push("MGA torque (logged T_MGA)".to_owned());
                        found.push("MGA torque (logged T_MGA)");
                    } else if wa.bad() {
                        found.push("MGA speed");
                    } else {
                        found.push("MGA (torque or loss map)");
                    }
                } else if pb.bad() && !pa.bad() {
                    trace.push(pb.name.to_owned());
                    if wb.ratio.is_some() && !wb.bad() {
                        trace.push("MGB torque (logged T_MGB)".to_owned());
                        found.push("MGB torque (logged T_MGB)");
                    } else {
                        found.push("MGB (torque or loss map)");
                    }
                } else if pa.bad() && pb.bad() {
                    found.push("both machines (loss maps or torques)");
                } else if aux.bad() {
                    trace.push(aux.name.to_owned());
                    found.push("auxiliary load");
                } else {
                    found.push("battery power junction");
                }
            } else {
                found.push("battery power demand (P_MGA + P_MGB + P_AUX)");
            }
        }
    }
    // The trace follows the first located component only; later ones are listed as also
    // disagreeing.
    if fuel.bad() {
        if found.is_empty() {
            trace.push(fuel.name.to_owned());
        }
        if tice.bad() {
            found.push("engine torque (Eq. 2.13, from T_MGA)");
        } else {
            found.push("engine fuel map ψ(ω, T)");
        }
    }
    if speed.bad() {
        if found.is_empty() {
            trace.push(speed.name.to_owned());
        }
        found.push("longitudinal dynamics (road load, grade, mass)");
    }
    let mut evidence: Vec<String> = [
        &soc_ol, &cur_ol, &cur, &circuit, &coulomb, &power, &pa, &pb, &aux, &wa, &wb, &fuel, &tice,
        &speed,
    ]
    .iter()
    .map(|n| n.line())
    .collect();
    if found.len() > 1 {
        evidence.push(format!("also disagreeing: {}", found[1..].join("; ")));
    }
    if !found.is_empty() {
        trace.push(format!("located: {}", found[0]));
    }
    Located {
        component: found.first().map_or("none", |s| s).to_owned(),
        evidence,
        trace,
    }
}
