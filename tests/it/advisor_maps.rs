//! Our generated engine and motor maps against measured ADVISOR maps (../shared/data/maps-advisor):
//! SHAPES after scaling, not values, since the measured machines are other machines (a 1991 3.0 L
//! V6, a 1.5 L Atkinson four, two PM motors). Speeds are normalised by each map's top speed and
//! torques by its peak torque; the two efficiency fields are compared at ADVISOR's own grid nodes
//! (no interpolation of measured data), inside both machines' torque envelopes.
//!
//! Run with `--nocapture` to see the measured numbers.

use std::path::Path;

use crate::advisor::{AdvisorFile, EngineMap, MotorMap};
use shared::vehicle::motor::Motor;
use shared::vehicle::Vehicle;

use crate::support::reference_data;

/// Pearson correlation of paired samples.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// RMS of the difference of the two fields, each divided by its own peak.
fn rms_relative(a: &[f64], b: &[f64]) -> f64 {
    let (pa, pb) = (
        a.iter().cloned().fold(0.0, f64::max),
        b.iter().cloned().fold(0.0, f64::max),
    );
    (a.iter()
        .zip(b)
        .map(|(x, y)| (x / pa - y / pb).powi(2))
        .sum::<f64>()
        / a.len() as f64)
        .sqrt()
}

fn load(data: &Path, file: &str) -> AdvisorFile {
    AdvisorFile::from_file(&data.join("maps-advisor").join(file)).unwrap_or_else(|e| panic!("{e}"))
}

/// Our raw engine efficiency ωT/(ψ·LHV), ψ = the fuel map before the gain of Eq. (2.35).
fn our_engine_efficiency(v: &Vehicle, speed_radps: f64, torque_nm: f64) -> f64 {
    let fuel = v.engine.fuel_map.eval(speed_radps, torque_nm);
    speed_radps * torque_nm / (fuel * v.engine.fuel_lhv_jpg)
}

#[derive(Debug)]
struct EngineComparison {
    pairs: usize,
    correlation: f64,
    rms_relative: f64,
    advisor_peak: (f64, f64, f64),
    ours_peak: (f64, f64, f64),
}

fn compare_engine(v: &Vehicle, map: &EngineMap) -> EngineComparison {
    let e = &v.engine;
    let (a_wmax, a_tmax) = (
        *map.speeds_radps.last().unwrap(),
        map.max_torque_nm.iter().cloned().fold(0.0, f64::max),
    );
    let (o_wmax, o_tmax) = (
        e.max_speed_radps,
        e.max_torque.values().iter().cloned().fold(0.0, f64::max),
    );
    let (mut theirs, mut ours) = (Vec::new(), Vec::new());
    let mut advisor_peak = (0.0, 0.0, 0.0);
    for (i, &w) in map.speeds_radps.iter().enumerate() {
        for (j, &t) in map.torques_nm.iter().enumerate() {
            if t <= 0.0 || t > map.max_torque_nm[i] * (1.0 + 1e-9) {
                continue;
            }
            let (x, y) = (w / a_wmax, t / a_tmax);
            let eta_a = map.efficiency(i, j);
            if eta_a > advisor_peak.0 {
                advisor_peak = (eta_a, x, y);
            }
            let (ow, ot) = (x * o_wmax, y * o_tmax);
            if ow < e.idle_speed_radps || ot > e.max_torque_nm(ow) {
                continue;
            }
            theirs.push(eta_a);
            ours.push(our_engine_efficiency(v, ow, ot));
        }
    }
    // Our peak over a fine scan of the whole envelope.
    let mut ours_peak = (0.0, 0.0, 0.0);
    for a in 0..=200 {
        let w = e.idle_speed_radps + (e.max_speed_radps - e.idle_speed_radps) * a as f64 / 200.0;
        for b in 1..=200 {
            let t = e.max_torque_nm(w) * b as f64 / 200.0;
            let eta = our_engine_efficiency(v, w, t);
            if eta > ours_peak.0 {
                ours_peak = (eta, w / o_wmax, t / o_tmax);
            }
        }
    }
    EngineComparison {
        pairs: theirs.len(),
        correlation: correlation(&theirs, &ours),
        rms_relative: rms_relative(&theirs, &ours),
        advisor_peak,
        ours_peak,
    }
}

/// Efficiency at the lowest loads of every speed, in torque order: (normalised speed, efficiencies).
fn low_load_profile(map: &EngineMap) -> Vec<(f64, Vec<f64>)> {
    let a_tmax = map.max_torque_nm.iter().cloned().fold(0.0, f64::max);
    let a_wmax = *map.speeds_radps.last().unwrap();
    (0..map.speeds_radps.len())
        .map(|i| {
            let etas = (0..map.torques_nm.len())
                .filter(|&j| {
                    map.torques_nm[j] <= 0.5 * a_tmax && map.torques_nm[j] <= map.max_torque_nm[i]
                })
                .map(|j| map.efficiency(i, j))
                .collect();
            (map.speeds_radps[i] / a_wmax, etas)
        })
        .collect()
}

#[test]
fn our_engine_map_has_the_shape_of_the_measured_advisor_engine_maps() {
    let Some(data) = reference_data(
        "advisor_maps::our_engine_map_has_the_shape_of_the_measured_advisor_engine_maps",
    ) else {
        return;
    };
    let v = Vehicle::pacifica_hybrid();
    let e = &v.engine;

    // At every speed our efficiency rises with torque through low load (y = 0.05 … 0.5).
    let o_tmax = e.max_torque.values().iter().cloned().fold(0.0, f64::max);
    for a in 0..=20 {
        let w = e.idle_speed_radps + (e.max_speed_radps - e.idle_speed_radps) * a as f64 / 20.0;
        let etas: Vec<f64> = (1..=10)
            .map(|k| our_engine_efficiency(&v, w, o_tmax * 0.05 * k as f64))
            .collect();
        assert!(
            etas.windows(2).all(|p| p[1] > p[0]),
            "efficiency must rise with torque at low load at {w:.0} rad/s: {etas:?}"
        );
    }

    let mut results = Vec::new();
    for file in ["FC_SI102_emis.m", "FC_PRIUS_JPN.m"] {
        let map = load(&data, file)
            .engine_map()
            .unwrap_or_else(|err| panic!("{err}"));
        // The measured maps share the property (not strictly: transient data repeats BSFC values).
        for (x, etas) in low_load_profile(&map) {
            assert!(
                etas.windows(2).all(|p| p[1] >= p[0] - 1e-12),
                "{file}: ADVISOR efficiency falls with torque at low load at x = {x:.2}: {etas:?}"
            );
        }
        let c = compare_engine(&v, &map);
        eprintln!(
            "{file}: {} matched nodes; correlation r = {:.3}; RMS of peak-normalised difference {:.3}; ADVISOR peak {:.3} at (ω/ω_max {:.2}, T/T_max {:.2}); ours (raw ψ, no 1.155 gain) {:.3} at ({:.2}, {:.2})",
            c.pairs, c.correlation, c.rms_relative, c.advisor_peak.0, c.advisor_peak.1, c.advisor_peak.2, c.ours_peak.0, c.ours_peak.1, c.ours_peak.2
        );
        results.push((file, map, c));
    }
    for (file, _, c) in &results {
        assert!(c.pairs >= 40, "{file}: only {} nodes compared", c.pairs);
        // Peak efficiency sits at high load in both (Fig. 3.1's OOL runs there).
        assert!(
            (0.6..=1.0).contains(&c.ours_peak.2),
            "our peak at T/T_max {:.2}",
            c.ours_peak.2
        );
        assert!(
            (0.6..=1.0).contains(&c.advisor_peak.2),
            "{file}: ADVISOR peak at T/T_max {:.2}",
            c.advisor_peak.2
        );
    }
    let (si102, prius) = (&results[0].2, &results[1].2);
    // Thresholds, from the measured r = 0.736 (SI102) and 0.898 (Prius) and RMS 0.106 / 0.083, held
    // a margin below so that a real change of shape (e.g. the peak moving to low load, or a speed
    // dependence of the wrong sign) fails while recalibrating a coefficient does not. The Prius
    // Atkinson map is the closer relative of our Atkinson V6, hence its tighter bound; the SI102
    // map is transient FTP data with repeated BSFC cells, which caps any correlation with a smooth map.
    assert!(
        si102.correlation >= 0.65,
        "SI102: r = {:.3}",
        si102.correlation
    );
    assert!(
        prius.correlation >= 0.85,
        "Prius: r = {:.3}",
        prius.correlation
    );
    assert!(
        si102.rms_relative <= 0.13 && prius.rms_relative <= 0.10,
        "RMS {:.3} / {:.3}",
        si102.rms_relative,
        prius.rms_relative
    );
    // Peak values: ours (a 2017 Atkinson V6) within 5 points of the Prius Atkinson engine and above
    // the 1991 port-injected V6.
    assert!(
        (si102.ours_peak.0 - prius.advisor_peak.0).abs() <= 0.05,
        "our peak {:.3} vs Prius {:.3}",
        si102.ours_peak.0,
        prius.advisor_peak.0
    );
    assert!(
        si102.ours_peak.0 > si102.advisor_peak.0,
        "our peak {:.3} vs SI102 {:.3}",
        si102.ours_peak.0,
        si102.advisor_peak.0
    );
}

#[derive(Debug)]
struct MotorComparison {
    pairs: usize,
    correlation: f64,
    rms_relative: f64,
    advisor_peak: f64,
    ours_peak: f64,
    ours_low_torque: f64,
    advisor_low_torque: f64,
}

/// Motoring quadrant (ω > 0, T > 0) inside both torque envelopes, at ADVISOR's nodes.
fn compare_motor(m: &Motor, map: &MotorMap) -> MotorComparison {
    let a_wmax = *map.speeds_radps.last().unwrap();
    let a_tmax = map.max_torque_nm.iter().cloned().fold(0.0, f64::max);
    let nt = map.torques_nm.len();
    let (mut theirs, mut ours) = (Vec::new(), Vec::new());
    let (mut a_low, mut o_low) = (Vec::new(), Vec::new());
    for (i, &w) in map.speeds_radps.iter().enumerate() {
        for (j, &t) in map.torques_nm.iter().enumerate() {
            if w <= 0.0 || t <= 0.0 || t > map.max_torque_nm[i] * (1.0 + 1e-9) {
                continue;
            }
            let (x, y) = (w / a_wmax, t / a_tmax);
            let (ow, ot) = (x * m.max_speed_radps, y * m.peak_torque_nm);
            if ot > m.max_torque_nm(ow) {
                continue;
            }
            let (eta_a, eta_o) = (map.efficiency[i * nt + j], m.efficiency(ow, ot));
            theirs.push(eta_a);
            ours.push(eta_o);
            if y <= 0.1 && (0.2..=0.8).contains(&x) {
                a_low.push(eta_a);
                o_low.push(eta_o);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // Our peak over a fine scan of the motoring envelope.
    let mut ours_peak = 0.0_f64;
    for a in 1..=200 {
        let w = m.max_speed_radps * a as f64 / 200.0;
        for b in 1..=200 {
            ours_peak = ours_peak.max(m.efficiency(w, m.max_torque_nm(w) * b as f64 / 200.0));
        }
    }
    MotorComparison {
        pairs: theirs.len(),
        correlation: correlation(&theirs, &ours),
        rms_relative: rms_relative(&theirs, &ours),
        advisor_peak: theirs.iter().cloned().fold(0.0, f64::max),
        ours_peak,
        ours_low_torque: mean(&o_low),
        advisor_low_torque: mean(&a_low),
    }
}

#[test]
fn our_motor_maps_have_the_shape_of_the_measured_advisor_pm_motor_maps() {
    let Some(data) = reference_data(
        "advisor_maps::our_motor_maps_have_the_shape_of_the_measured_advisor_pm_motor_maps",
    ) else {
        return;
    };
    let v = Vehicle::pacifica_hybrid();
    let mut results = Vec::new();
    for file in ["MC_PM49.m", "MC_PM58.m"] {
        let map = load(&data, file)
            .motor_map()
            .unwrap_or_else(|err| panic!("{err}"));
        for (name, motor) in [("MGA", &v.mga), ("MGB", &v.mgb)] {
            let c = compare_motor(motor, &map);
            eprintln!(
                "{file} vs {name}: {} matched nodes; r = {:.3}; RMS of peak-normalised difference {:.3}; peak ADVISOR {:.3}, ours {:.3}; mean efficiency at T/T_max ≤ 0.1 (mid speeds) ADVISOR {:.3}, ours {:.3}",
                c.pairs, c.correlation, c.rms_relative, c.advisor_peak, c.ours_peak, c.advisor_low_torque, c.ours_low_torque
            );
            results.push((file, name, c));
        }
    }
    for (file, name, c) in results {
        {
            assert!(c.pairs >= 40, "{file} vs {name}: only {} nodes", c.pairs);
            // Peak near 95 %, as for modern PM machines with their inverters (PM49: 96 %).
            assert!(
                (0.93..=0.97).contains(&c.ours_peak),
                "{name}: peak {:.3}",
                c.ours_peak
            );
            // Low efficiency at low torque, as measured: at least 5 points below the peak.
            assert!(
                c.ours_low_torque < c.ours_peak - 0.05,
                "{name}: {:.3} at low torque vs peak {:.3}",
                c.ours_low_torque,
                c.ours_peak
            );
            assert!(c.advisor_low_torque < c.advisor_peak - 0.05);
            // Peak-normalised fields agree within 10 % RMS (measured 0.071-0.090).
            assert!(
                c.rms_relative <= 0.10,
                "{file} vs {name}: RMS {:.3}",
                c.rms_relative
            );
            // Correlation is a weak measure here: both fields are flat (0.85-0.96) over most of the
            // envelope, so where each machine's efficiency drops at high speed and low torque
            // dominates r. Measured: MGB 0.463 (PM49) / 0.713 (PM58), MGA 0.182 / 0.506 — our MGA's
            // spin losses (iron k·ω^1.5 + windage, ~7 kW at 15,000 rpm) fall off harder at high
            // speed than the measured machines'. Bounds: the fields must at least co-vary.
            let bound = if name == "MGB" { 0.35 } else { 0.1 };
            assert!(
                c.correlation >= bound,
                "{file} vs {name}: r = {:.3}",
                c.correlation
            );
        }
    }
}
