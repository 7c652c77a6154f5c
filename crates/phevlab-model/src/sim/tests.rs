use super::ems::Strategy;
use super::run::{simulate_cycle, simulate_open_loop, SimConfig};
use super::step::{Plant, PlantState, StepInput};
use crate::cycle::Cycle;
use crate::vehicle::Vehicle;

fn cycle(points: &[(f64, f64)]) -> Cycle {
    let mut text = String::from("time_s,speed_mps\n");
    for (t, v) in points {
        text.push_str(&format!("{t},{v}\n"));
    }
    Cycle::from_csv_str(&text, "synthetic.csv", "synthetic").expect("valid synthetic cycle")
}

/// A UDDS-like urban trace: launches to 8-22 m/s, cruises, stops; 1 Hz, 600 s.
fn urban() -> Cycle {
    let mut pts = Vec::new();
    let peaks = [12.0, 22.0, 8.0, 16.0, 20.0, 10.0];
    let mut t = 0.0;
    pts.push((t, 0.0));
    for peak in peaks {
        for _ in 0..10 {
            t += 1.0;
            pts.push((t, 0.0));
        }
        let accel = 1.2;
        let mut v: f64 = 0.0;
        while v < peak {
            v = (v + accel).min(peak);
            t += 1.0;
            pts.push((t, v));
        }
        for _ in 0..40 {
            t += 1.0;
            pts.push((t, peak));
        }
        while v > 0.0 {
            v = (v - 1.1).max(0.0);
            t += 1.0;
            pts.push((t, v));
        }
    }
    cycle(&pts)
}

/// A US06-like aggressive trace: 3 m/s² launches to 30 m/s, hard braking.
fn aggressive() -> Cycle {
    let mut pts = vec![(0.0, 0.0)];
    let mut t = 0.0;
    for peak in [30.0, 25.0, 35.0] {
        let mut v: f64 = 0.0;
        while v < peak {
            v = (v + 3.0).min(peak);
            t += 1.0;
            pts.push((t, v));
        }
        for _ in 0..30 {
            t += 1.0;
            pts.push((t, peak));
        }
        while v > 0.0 {
            v = (v - 3.0).max(0.0);
            t += 1.0;
            pts.push((t, v));
        }
        for _ in 0..5 {
            t += 1.0;
            pts.push((t, 0.0));
        }
    }
    cycle(&pts)
}

fn config(vehicle: &Vehicle, strategy: Strategy) -> SimConfig {
    SimConfig {
        strategy,
        ..SimConfig::for_vehicle(vehicle)
    }
}

#[test]
fn battery_energy_is_the_integral_of_battery_power_and_soc_integrates_current() {
    let v = Vehicle::pacifica_hybrid();
    for (soc0, strategy) in [
        (0.8, Strategy::CdCs),
        (0.262, Strategy::CdCs),
        (0.5, Strategy::ElectricOnly),
    ] {
        let r = simulate_cycle(&v, &urban(), soc0, &config(&v, strategy)).unwrap();
        let s = &r.series;
        let integral_j: f64 = s.battery_power_w.iter().sum::<f64>() * 1.0;
        assert!((r.metrics.battery_j - integral_j).abs() <= 1e-9 * integral_j.abs().max(1.0));
        assert!((r.metrics.battery_kwh - integral_j / 3.6e6).abs() < 1e-12);
        // SoC₀ − SoC_N = ∫ I dt / C_nom (Eq. 2.3, explicit Euler).
        let charge_c: f64 = s.battery_current_a.iter().sum();
        let lhs = r.metrics.soc_initial - r.metrics.soc_final;
        let rhs = charge_c / v.battery.capacity_c;
        assert!((lhs - rhs).abs() < 1e-12, "{lhs} vs {rhs}");
        // Terminal power is the power that moved the charge: P = I·V (Eqs. 2.2, 2.4).
        for i in 0..s.len() {
            let p = s.battery_current_a[i] * s.battery_voltage_v[i];
            assert!(
                (p - s.battery_power_w[i]).abs() < 1e-6 * s.battery_power_w[i].abs().max(1.0),
                "step {i}: {p} vs {}",
                s.battery_power_w[i]
            );
            // The power balance of Eq. (2.5).
            let balance = s.mga_power_w[i] + s.mgb_power_w[i] + 600.0 - s.battery_power_w[i];
            assert!(
                balance.abs() < 1e-6,
                "step {i}: Eq. (2.5) off by {balance} W"
            );
        }
    }
}

#[test]
fn power_limits_keep_soc_at_or_above_the_minimum_when_driving_electric_only() {
    let v = Vehicle::pacifica_hybrid();
    let mut trace = aggressive();
    let single = trace.clone();
    for _ in 0..5 {
        trace.append(&single, 0.0);
    }
    // No auxiliary load: at standstill no machine could cover it (see `step`'s guarantee).
    let cfg = SimConfig {
        aux_power_w: 0.0,
        ..config(&v, Strategy::ElectricOnly)
    };
    let r = simulate_cycle(&v, &trace, 0.30, &cfg).unwrap();
    let soc_min = v.battery.soc_min;
    let lowest = r
        .series
        .soc
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
        .min(r.final_state.soc);
    // With no auxiliary load nothing escapes the limits but the rounding of V_BATT within a step.
    assert!(
        lowest >= soc_min - 1e-6,
        "SoC fell to {lowest}, below SoC_min {soc_min}"
    );
    assert!(
        r.final_state.soc < soc_min + 0.005,
        "the run should have depleted to the limit, ends at {}",
        r.final_state.soc
    );
    for &vb in &r.series.battery_voltage_v {
        assert!(vb >= v.battery.v_min - 1.0, "V_BATT {vb} below V_min");
    }
}

#[test]
fn coasting_decelerates_at_road_load_over_equivalent_mass() {
    let v = Vehicle::pacifica_hybrid();
    let plant = Plant::new(&v);
    let mut state = PlantState {
        speed_mps: 25.0,
        ..PlantState::at_rest(&v, 0.6)
    };
    let dt = 0.01;
    let u = StepInput {
        aux_w: 0.0,
        ..StepInput::default()
    };
    for _ in 0..200 {
        let v0 = state.speed_mps;
        let s = plant.step(&mut state, &u, dt);
        // With zero torques the output torque is minus the spin/mesh losses (Eqs. 2.14-2.18).
        let expected = (s.output_torque_nm / plant.wheel_radius_m
            - v.body.road_load_n(v0, 0.0, plant.equivalent_mass_kg))
            / plant.equivalent_mass_kg;
        assert!(((state.speed_mps - v0) / dt - expected).abs() < 1e-9);
        assert!(
            s.output_torque_nm <= 0.0 && s.output_torque_nm > -20.0,
            "drag torque {}",
            s.output_torque_nm
        );
    }
    // Without the transmission's drag the deceleration is exactly F_RL/M_eq.
    let f_rl = v.body.road_load_n(20.0, 0.0, plant.equivalent_mass_kg);
    let mut state = PlantState {
        speed_mps: 20.0,
        ..PlantState::at_rest(&v, 0.6)
    };
    let s = plant.step(&mut state, &u, 0.001);
    let a = s.acceleration_mps2;
    let a_road = -f_rl / plant.equivalent_mass_kg;
    let a_drag = s.output_torque_nm / plant.wheel_radius_m / plant.equivalent_mass_kg;
    assert!(
        (a - a_road - a_drag).abs() < 1e-6,
        "{a} vs {a_road} + {a_drag}"
    );
    assert!(
        (a_road - (-(139.67 + 4.827 * 20.0 + 0.5037 * 400.0) / plant.equivalent_mass_kg)).abs()
            < 2e-4
    );
}

#[test]
fn a_van_at_rest_without_enough_traction_stays_at_rest() {
    let v = Vehicle::pacifica_hybrid();
    let plant = Plant::new(&v);
    let mut state = PlantState::at_rest(&v, 0.6);
    let u = StepInput {
        mgb_torque_nm: 5.0,
        aux_w: 0.0,
        ..StepInput::default()
    };
    for _ in 0..10 {
        plant.step(&mut state, &u, 1.0);
        assert_eq!(state.speed_mps, 0.0);
    }
    // Braking harder than needed to stop never reverses the van.
    let mut state = PlantState {
        speed_mps: 1.0,
        ..PlantState::at_rest(&v, 0.6)
    };
    plant.step(
        &mut state,
        &StepInput {
            brake_n: 50_000.0,
            ..StepInput::default()
        },
        1.0,
    );
    assert_eq!(state.speed_mps, 0.0);
}

#[test]
fn the_driver_tracks_an_urban_trace_closely() {
    let v = Vehicle::pacifica_hybrid();
    for soc0 in [0.8, 0.26] {
        let r = simulate_cycle(&v, &urban(), soc0, &config(&v, Strategy::CdCs)).unwrap();
        assert!(
            r.metrics.tracking_error_max_mps < 0.3,
            "max error {} m/s at SoC₀ {soc0}",
            r.metrics.tracking_error_max_mps
        );
        assert!(
            r.metrics.tracking_error_rms_mps < 0.05,
            "rms error {}",
            r.metrics.tracking_error_rms_mps
        );
        let trace_m = urban().distance_m();
        assert!(
            (r.metrics.distance_m - trace_m).abs() < 0.01 * trace_m,
            "{} vs {trace_m}",
            r.metrics.distance_m
        );
    }
}

#[test]
fn charge_depleting_runs_electric_and_charge_sustaining_holds_the_set_point() {
    let v = Vehicle::pacifica_hybrid();
    let mut trace = urban();
    let single = trace.clone();
    for _ in 0..3 {
        trace.append(&single, 0.0);
    }
    let cd = simulate_cycle(&v, &trace, 0.85, &config(&v, Strategy::CdCs)).unwrap();
    assert_eq!(
        cd.metrics.fuel_g, 0.0,
        "an urban trace is within the electric capability"
    );
    assert!(cd.metrics.battery_kwh > 0.5);
    let target = v.controller.cs_soc_target;
    let cs = simulate_cycle(&v, &trace, target, &config(&v, Strategy::CdCs)).unwrap();
    assert!(cs.metrics.fuel_g > 100.0);
    assert!(
        (cs.metrics.soc_final - target).abs() < 0.015,
        "CS ends at {} for a set point {target}",
        cs.metrics.soc_final
    );
    assert!(cs.series.soc.iter().all(|&s| s >= v.battery.soc_min - 1e-6));
}

#[test]
fn regeneration_never_exceeds_the_charge_limit() {
    let v = Vehicle::pacifica_hybrid();
    let r = simulate_cycle(&v, &aggressive(), 0.9, &config(&v, Strategy::CdCs)).unwrap();
    for (i, (&p, &soc)) in r
        .series
        .battery_power_w
        .iter()
        .zip(&r.series.soc)
        .enumerate()
    {
        let limit = v.battery.max_charge_power_w(soc);
        assert!(
            p >= limit - 1.0,
            "step {i}: {p} W beyond the charge limit {limit} W"
        );
    }
}

#[test]
fn an_open_loop_replay_of_a_closed_loop_run_reproduces_it() {
    let v = Vehicle::pacifica_hybrid();
    let closed = simulate_cycle(&v, &urban(), 0.262, &config(&v, Strategy::CdCs)).unwrap();
    let s = &closed.series;
    let inputs: Vec<StepInput> = (0..s.len())
        .map(|i| StepInput {
            engine_radps: s.engine_radps[i],
            mga_torque_nm: s.mga_torque_nm[i],
            mgb_torque_nm: s.mgb_torque_nm[i],
            aux_w: 600.0,
            grade_rad: s.grade_rad[i],
            brake_n: s.brake_n[i],
        })
        .collect();
    let open = simulate_open_loop(&v, &inputs, 0.262, 1.0).unwrap();
    assert!(
        (open.metrics.fuel_g - closed.metrics.fuel_g).abs() < 1e-6 * closed.metrics.fuel_g.max(1.0)
    );
    assert!((open.final_state.speed_mps - closed.final_state.speed_mps).abs() < 1e-9);
    assert!((open.final_state.soc - closed.final_state.soc).abs() < 1e-12);
}

#[test]
fn bad_run_settings_are_refused_with_the_allowed_range() {
    let v = Vehicle::pacifica_hybrid();
    let e = simulate_cycle(&v, &urban(), 1.5, &SimConfig::for_vehicle(&v))
        .unwrap_err()
        .to_string();
    assert!(e.contains("[0, 1]"), "{e}");
    let e = simulate_cycle(
        &v,
        &urban(),
        0.5,
        &SimConfig {
            dt_s: 0.0,
            ..SimConfig::for_vehicle(&v)
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("(0, 10]"), "{e}");
}

/// The energy balance of every step closes: what the machines and the engine deliver at their
/// shafts (Eqs. 2.6-2.7 less the loss maps, ω_ICE·T_ICE) is the change of kinetic energy of
/// Eq. (2.19) plus the work of road load and brake over the step's distance plus the transmission
/// losses (Eqs. 2.16-2.18). With ω·T taken at the step's start speed this missed F·a·Δt²/2 a step.
#[test]
fn every_step_delivers_at_the_shafts_the_work_done_over_its_distance() {
    let v = Vehicle::pacifica_hybrid();
    let plant = Plant::new(&v);
    let tr = &v.transmission;
    for (soc0, dt) in [(0.8, 1.0), (0.262, 1.0), (0.262, 0.1)] {
        let closed = simulate_cycle(
            &v,
            &urban(),
            soc0,
            &SimConfig {
                dt_s: dt,
                ..config(&v, Strategy::CdCs)
            },
        )
        .unwrap();
        let s = &closed.series;
        let mut state = PlantState::at_rest(&v, soc0);
        let mut hybrid_steps = 0;
        for i in 0..s.len() {
            let u = StepInput {
                engine_radps: s.engine_radps[i],
                mga_torque_nm: s.mga_torque_nm[i],
                mgb_torque_nm: s.mgb_torque_nm[i],
                aux_w: 600.0,
                grade_rad: s.grade_rad[i],
                brake_n: s.brake_n[i],
            };
            let (v0, s0) = (state.speed_mps, state.distance_m);
            let sig = plant.step(&mut state, &u, dt);
            let (v1, ds) = (state.speed_mps, state.distance_m - s0);
            hybrid_steps += usize::from(sig.engine_radps > 0.0);
            let shaft_j = (sig.mga_radps * sig.mga_torque_nm
                + sig.mgb_radps * sig.mgb_torque_nm
                + sig.engine_radps * sig.engine_torque_nm)
                * dt;
            let kinetic_j = 0.5 * plant.equivalent_mass_kg * (v1 * v1 - v0 * v0);
            let resisted_j = (sig.road_load_n + sig.brake_n) * ds;
            let ideal_nm = tr.ideal_output_torque_nm(sig.mga_torque_nm, sig.mgb_torque_nm);
            let transmission_j = (ideal_nm - sig.output_torque_nm) * sig.wheel_radps * dt;
            if v1 == 0.0 && v0 > 0.0 {
                continue; // a step that ends at rest clamps Eq. (2.19); its force stops acting mid-step
            }
            let miss = shaft_j - (kinetic_j + resisted_j + transmission_j);
            assert!(miss.abs() < 1e-6 * shaft_j.abs().max(1.0), "SoC₀ {soc0}, Δt {dt}, step {i}: {shaft_j} J at the shafts, {miss} J unaccounted for");
        }
        if soc0 < 0.3 {
            assert!(hybrid_steps > 0, "the CS run should run the engine");
        }
    }
}

/// Explicit Euler on Eq. (2.19) with consistent power quadrature converges: a 1 s run and a 0.1 s
/// run of the same trace report the same energy to a fraction of a percent (it was 9 % apart).
#[test]
fn energy_use_converges_with_the_time_step() {
    let v = Vehicle::pacifica_hybrid();
    let coarse = simulate_cycle(
        &v,
        &urban(),
        0.8,
        &SimConfig {
            dt_s: 1.0,
            ..config(&v, Strategy::CdCs)
        },
    )
    .unwrap();
    let fine = simulate_cycle(
        &v,
        &urban(),
        0.8,
        &SimConfig {
            dt_s: 0.1,
            ..config(&v, Strategy::CdCs)
        },
    )
    .unwrap();
    let (c, f) = (coarse.metrics.battery_kwh, fine.metrics.battery_kwh);
    assert!((c / f - 1.0).abs() < 0.005, "1 s: {c} kWh, 0.1 s: {f} kWh");
}

/// The simulator sits below the optimiser: `dp::studies` drives its baseline through `sim`, so
/// nothing in `sim` may use `dp` (the replay of a DP plan lives a floor above both, in
/// `crate::replay`). Every file of the module is read as compiled.
#[test]
fn the_simulator_uses_nothing_of_the_optimiser() {
    let files = [
        ("sim.rs", include_str!("../sim.rs")),
        ("driver.rs", include_str!("driver.rs")),
        ("ems.rs", include_str!("ems.rs")),
        ("metrics.rs", include_str!("metrics.rs")),
        ("run.rs", include_str!("run.rs")),
        ("series.rs", include_str!("series.rs")),
        ("step.rs", include_str!("step.rs")),
    ];
    // Spelled in two pieces so that this file does not match itself.
    let needles = [["crate", "::dp"].concat(), ["shared", "::dp"].concat()];
    for (name, text) in files {
        for needle in &needles {
            assert!(
                !text.contains(needle.as_str()),
                "sim/{name} uses `{needle}`"
            );
        }
    }
}
