//! The diagnosis on concealed-effect scenarios (a reduced suite: CI runs it), the model with no
//! term against the simulator, and a vehicle other than the default.

use super::scenarios::logger::LoggerKind;
use super::scenarios::{self, CaseSpec, Drives};
use super::{model, run, suite};
use crate::sim::step::StepInput;
use crate::vehicle::Vehicle;

fn drives() -> Drives {
    // The shipped routes and the EPA schedules (FTP-75, the modified MCT) are built in.
    Drives::load(None, None).expect("routes load")
}

fn spec(name: &str, hidden: &[&'static str], thesis: bool) -> CaseSpec {
    CaseSpec {
        name: format!("{name}@ci"),
        hidden: hidden.to_vec(),
        noise_level: 1.0,
        thesis,
        long: false,
        dt_s: 1.0,
        logger: LoggerKind::Ideal,
    }
}

#[test]
fn reduced_suite_names_the_hidden_effect_and_nothing_on_null_cases() {
    let v = Vehicle::pacifica_hybrid();
    let d = drives();
    let cases = [
        spec("thesis", &["battery_power_limit", "fuel_map_scale"], true),
        spec("hidden_aux_load", &["hidden_aux_load"], false),
        spec("capacity_fade", &["capacity_fade"], false),
        spec("resistance_scale", &["resistance_scale"], false),
        spec("mass_error", &["mass_error"], false),
        spec("engine_warmup", &["engine_warmup"], false),
        spec("battery_power_limit", &["battery_power_limit"], false),
        spec("regen_limit", &["regen_limit"], false),
        spec("current_sensor_bias", &["current_sensor_bias"], false),
        spec("null1", &[], false),
        spec("null2", &[], false),
    ];
    let mut scores = Vec::new();
    for c in &cases {
        let out = scenarios::generate_case(&v, &d, c, 7).expect("case generates");
        let model_vehicle = out.model_vehicle.clone().unwrap_or_else(|| v.clone());
        let diag = run(&model_vehicle, out.calibrate.clone(), out.validate.clone())
            .expect("diagnosis runs");
        let s = suite::score(&out, &diag);
        if c.thesis {
            let r = &diag.report;
            assert_eq!(
                r.located.component, "MGA torque (logged T_MGA)",
                "{:#?}",
                r.located
            );
            let trace = r.located.trace.join(" → ");
            assert!(
                trace.contains("SoC")
                    && trace.contains("battery power")
                    && trace.contains("MGA electrical power"),
                "{trace}"
            );
            assert!(
                r.located
                    .evidence
                    .iter()
                    .any(|e| e.starts_with("MGB electrical power: agrees")),
                "{:?}",
                r.located.evidence
            );
            let param = |effect: &str, name: &str| {
                r.effects
                    .iter()
                    .find(|e| e.name == effect)
                    .and_then(|e| e.parameters.iter().find(|p| p.name == name))
                    .map(|p| p.value)
                    .unwrap_or(f64::NAN)
            };
            let soc_min = param("battery_power_limit", "soc_min");
            let gain = param("fuel_map_scale", "fuel_gain");
            assert!(
                (soc_min - 0.2583).abs() / 0.2583 < 0.05,
                "SoC_min {soc_min}"
            );
            assert!((gain - 1.155).abs() / 1.155 < 0.05, "fuel gain {gain}");
            // Table 2.4 layout: the open-loop errors fall on calibration and held-out recordings.
            for row in &r.table {
                assert!(
                    row.error_after[0] < row.error_before[0],
                    "SoC error {row:?}"
                );
                assert!(
                    row.error_after[3] < row.error_before[3],
                    "fuel error {row:?}"
                );
            }
        }
        scores.push(s);
    }
    println!("{}", suite::table(&scores));
    for s in &scores {
        match (s.named_first, s.null_clean) {
            (Some(first), _) => assert!(
                first,
                "{}: named {:?}, hidden {:?}",
                s.case, s.named, s.hidden
            ),
            (_, Some(clean)) => assert!(clean, "{}: claimed {:?} on a null case", s.case, s.named),
            _ => unreachable!(),
        }
        // The truth's warm-up cools while the engine is off and falls with the square of the
        // coolant's deficit; the library's decays with the fuel energy burned. What the form
        // leaves can take a fuel-map partner: the warm-up must be named first, not alone.
        assert!(
            s.named_all || (s.hidden == ["engine_warmup"] && s.named_first == Some(true)),
            "{}: named {:?}, hidden {:?}",
            s.case,
            s.named,
            s.hidden
        );
        if let Some(iou) = s.iou {
            assert!(iou >= 0.8, "{}: window IoU {iou:.2}", s.case);
        }
        for p in &s.parameters {
            assert!(
                p.4.abs() <= suite::PARAMETER_TOLERANCE,
                "{}: {} {} fitted {} against {}",
                s.case,
                p.0,
                p.1,
                p.3,
                p.2
            );
        }
        for (h, ch, r) in &s.strongest_reduction {
            assert!(
                *r >= 0.5,
                "{}: held-out RMSE of {h} on {ch} fell only {:.0} %",
                s.case,
                r * 100.0
            );
        }
    }
}

#[test]
fn the_model_without_terms_replays_like_the_simulator() {
    // A clean (noise-free) null recording replayed open loop by the diagnosis's model and by the
    // simulator's plant on the same logged inputs: the states agree.
    let v = Vehicle::pacifica_hybrid();
    let out = scenarios::generate_case(
        &v,
        &drives(),
        &CaseSpec {
            name: "null-clean".into(),
            hidden: vec![],
            noise_level: 0.0,
            thesis: false,
            long: false,
            dt_s: 1.0,
            logger: LoggerKind::Ideal,
        },
        3,
    )
    .expect("case generates");
    let rec = &out.calibrate[0];
    let ol = model::open_loop(&v, rec, &model::Terms::nominal(&v));
    let inputs: Vec<StepInput> = (0..rec.len())
        .map(|k| StepInput {
            engine_radps: rec.engine_radps[k],
            mga_torque_nm: rec.mga_torque_nm[k],
            mgb_torque_nm: rec.mgb_torque_nm[k],
            aux_w: rec.aux_w[k],
            grade_rad: 0.0,
            brake_n: rec.brake_n[k],
        })
        .collect();
    let sim = crate::sim::simulate_open_loop(&v, &inputs, rec.soc[0], rec.dt_s).expect("replay");
    let n = rec.len();
    let max_dsoc = (0..n)
        .map(|k| (ol.soc[k] - sim.series.soc[k]).abs())
        .fold(0.0, f64::max);
    let fuel_model: f64 = ol.fuel_gps.iter().sum();
    let fuel_sim: f64 = sim.series.fuel_rate_gps.iter().sum();
    assert!(max_dsoc < 2e-3, "SoC differs by {max_dsoc}");
    assert!(
        (fuel_model - fuel_sim).abs() <= 0.01 * fuel_sim.max(1.0),
        "fuel {fuel_model} vs {fuel_sim}"
    );
    // And the component replay of a clean null recording leaves only quantisation.
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    assert_eq!(
        d.report.verdict,
        "no_mismatch",
        "{:?}",
        d.report.effects.iter().map(|e| &e.name).collect::<Vec<_>>()
    );
}

#[test]
fn works_for_another_vehicle() {
    // A lighter van with a different fuel gain as the user's model: the generator derives its
    // truth from it, the diagnosis uses it, and a hidden extra mass is named and sized.
    let base = Vehicle::pacifica_hybrid();
    let mut v = base.with_mass_kg(2_200.0).expect("mass in range");
    v.engine.fuel_gain = 1.05;
    let out = scenarios::generate_case(
        &v,
        &drives(),
        &spec("mass_error", &["mass_error"], false),
        11,
    )
    .expect("case");
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    assert_eq!(s.named_first, Some(true), "{:?}", s.named);
    assert!(
        s.parameters.iter().all(|p| p.4.abs() < 0.1),
        "{:?}",
        s.parameters
    );
}

#[test]
fn a_term_outside_the_library_shows_in_the_residual_hint() {
    // The logged voltage sags by an extra term in the square of the speed (an unmodelled
    // speed-dependent drop, -0.004 V per (m/s)^2): no candidate has that form. The constant
    // part is taken by ocv_offset; what remains is found by the sparse regression, with its form.
    let v = Vehicle::pacifica_hybrid();
    let mut out =
        scenarios::generate_case(&v, &drives(), &spec("null3", &[], false), 5).expect("case");
    for r in out.calibrate.iter_mut().chain(out.validate.iter_mut()) {
        for k in 0..r.len() {
            r.voltage_v[k] -= 0.004 * r.speed_mps[k] * r.speed_mps[k];
        }
    }
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let r = &d.report;
    assert_ne!(r.verdict, "no_mismatch");
    let hint = r
        .residual_hints
        .iter()
        .find(|h| h.significant && h.signal == "voltage")
        .expect("a significant voltage hint");
    let c = hint.terms.get("v²").copied().unwrap_or(0.0);
    assert!(
        (c + 0.004).abs() < 0.0004,
        "v² coefficient {c}: {:?}",
        hint.terms
    );
    assert!(super::report::text(&d).contains("residual hint (voltage)"));
}

#[test]
fn a_mismatch_no_candidate_explains_is_called_unexplained() {
    // The logged voltage carries a speed-dependent error with no mean over each drive:
    // +0.006 V per (m/s)^2 about the drive's mean square speed (an unmodelled sensing path,
    // say). No candidate has that form (an OCV offset has a mean, a resistance error follows the
    // current), so none may be named; the verdict must still say where, and give the form.
    let v = Vehicle::pacifica_hybrid();
    let mut out =
        scenarios::generate_case(&v, &drives(), &spec("null2", &[], false), 11).expect("case");
    for r in out.calibrate.iter_mut().chain(out.validate.iter_mut()) {
        let mean_v2 = r.speed_mps.iter().map(|x| x * x).sum::<f64>() / r.len() as f64;
        for k in 0..r.len() {
            r.voltage_v[k] += 0.006 * (r.speed_mps[k] * r.speed_mps[k] - mean_v2);
        }
    }
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let r = &d.report;
    let named: Vec<&str> = r.effects.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(r.verdict, "unexplained", "named {named:?}");
    assert!(named.is_empty(), "named {named:?}");
    let hint = r
        .residual_hints
        .iter()
        .find(|h| h.significant && h.signal == "voltage")
        .expect("a significant voltage hint");
    let c = hint.terms.get("v²").copied().unwrap_or(0.0);
    assert!(
        (c - 0.006).abs() < 0.0006,
        "v² coefficient {c}: {:?}",
        hint.terms
    );
    // Where and when: voltage windows on the recordings, with their conditions.
    assert!(
        r.mismatches
            .iter()
            .any(|m| m.signal == "voltage" && !m.windows.is_empty()),
        "{:?}",
        r.mismatches
    );
    assert_eq!(
        r.located.component, "battery circuit (V_oc, R_0)",
        "{:#?} {:#?}",
        r.located, r.sensors
    );
    // Nothing else is wrong: the fuel and speed components agree.
    assert!(
        r.located
            .evidence
            .iter()
            .all(|e| !e.starts_with("also disagreeing")),
        "{:#?}",
        r.located.evidence
    );
    let text = super::report::text(&d);
    assert!(text.contains("unexplained"), "{text}");
}

#[test]
fn works_at_another_sample_step() {
    // Recordings at 2 Hz (the truth plant and its controller stepping at 0.5 s): the windows,
    // the SoC and speed channels and the noise scales are all in seconds, so the diagnosis
    // names the hidden fuel-map scale and sizes it as at 1 Hz.
    let v = Vehicle::pacifica_hybrid();
    let mut c = spec("fuel_map_scale", &["fuel_map_scale"], false);
    c.dt_s = 0.5;
    let out = scenarios::generate_case(&v, &drives(), &c, 3).expect("case");
    assert!((out.calibrate[0].dt_s - 0.5).abs() < 1e-12);
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    assert_eq!(s.named, ["fuel_map_scale"], "{:?}", s.named);
    assert_parameters_within_tolerance(&s);
    assert!(s.iou.is_some_and(|i| i >= 0.8), "IoU {:?}", s.iou);
}

fn through(name: &str, hidden: &[&'static str], logger: LoggerKind) -> CaseSpec {
    CaseSpec {
        logger,
        ..spec(name, hidden, false)
    }
}

/// The fitted sensor model of `channel` on the first calibration recording.
fn sensor_of<'a>(
    d: &'a super::Diagnosis,
    channel: &str,
) -> Option<&'a crate::protocol::diagnosis::SensorModel> {
    d.report
        .sensors
        .iter()
        .find(|s| s.channel == channel && s.recording == d.report.calibrate[0])
}

#[test]
fn noise_only_drives_through_realistic_loggers_claim_no_physics() {
    // A lagging, polled fuel rate, CAN latencies, device clocks that drift, slow channels and
    // lost frames: the sensors are modelled (and reported) as nuisance, and no term is named.
    let v = Vehicle::pacifica_hybrid();
    let d = drives();
    for (name, logger) in [
        ("null1", LoggerKind::Typical),
        ("null3", LoggerKind::Typical),
        ("null1", LoggerKind::Harsh),
    ] {
        let out = scenarios::generate_case(&v, &d, &through(name, &[], logger), 7).expect("case");
        let diag = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
        let r = &diag.report;
        let named: Vec<&str> = r.effects.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(
            r.verdict, "no_mismatch",
            "{name} through {logger:?}: named {named:?}: {}",
            r.verdict_reason
        );
        // The fuel rate was compared through a lag: the logger's is 1.2 s (typical), 2 s (harsh).
        let fuel = sensor_of(&diag, "fuel").expect("a fuel sensor model");
        let truth = if logger == LoggerKind::Typical {
            1.2
        } else {
            2.0
        };
        assert!(
            (fuel.lag_s - truth).abs() <= 0.75,
            "{name} {logger:?}: fuel lag {} s against the logger's {truth} s",
            fuel.lag_s
        );
    }
}

#[test]
fn a_fuel_map_scale_is_found_through_a_lagging_fuel_sensor() {
    // The lag moves no total: the fuel gain is recovered within 5 % through the typical logger.
    let v = Vehicle::pacifica_hybrid();
    let c = through("fuel_map_scale", &["fuel_map_scale"], LoggerKind::Typical);
    let out = scenarios::generate_case(&v, &drives(), &c, 7).expect("case");
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    assert_eq!(s.named, ["fuel_map_scale"], "{}", d.report.verdict_reason);
    assert_parameters_within_tolerance(&s);
    // Its totals came closer: the fuel mass over the held-out windows.
    let e = &d.report.effects[0];
    let totals = e.cumulative_validation.get("fuel_g").expect("fuel totals");
    assert!(totals[1] < 0.5 * totals[0], "fuel totals {totals:?}");
}

#[test]
fn a_resistance_that_rises_only_while_charging_is_unexplained_not_named() {
    // resistance_scale passes the held-out test, but refitted on charge and discharge apart it
    // keeps none of its effect while discharging: the regime test refuses to name it, and the
    // verdict says where (the battery circuit) and when (charging).
    let v = Vehicle::pacifica_hybrid();
    let c = through(
        "charge_resistance",
        &["charge_resistance"],
        LoggerKind::Typical,
    );
    let out = scenarios::generate_case(&v, &drives(), &c, 7).expect("case");
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let r = &d.report;
    let named: Vec<&str> = r.effects.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(
        r.verdict, "unexplained",
        "named {named:?}: {}",
        r.verdict_reason
    );
    assert!(named.is_empty(), "named {named:?}");
    assert!(r.verdict_reason.contains("regime"), "{}", r.verdict_reason);
    let rs = r
        .candidates
        .iter()
        .find(|c| c.name == "resistance_scale")
        .expect("resistance_scale tried");
    assert!(
        rs.regime_checks
            .iter()
            .any(|k| k.split == "charge/discharge" && !k.holds),
        "{:?}",
        rs.regime_checks
    );
    assert!(
        r.mismatches.iter().any(|m| !m.windows.is_empty()),
        "{:?}",
        r.mismatches
    );
    assert_eq!(r.located.component, "battery circuit (V_oc, R_0)");
    let hint = r
        .residual_hints
        .iter()
        .find(|h| h.significant && h.signal == "voltage")
        .expect("a voltage hint");
    assert!(hint.terms.contains_key("I·charging"), "{:?}", hint.terms);
}

#[test]
fn warm_up_follows_the_fuel_burned_not_the_recording_clock() {
    // The drives start with minutes of electric driving, then a cold engine: the warm-up term,
    // driven by the fuel energy burned, is named and cuts the held-out fuel residual.
    let v = Vehicle::pacifica_hybrid();
    let out = scenarios::generate_case(
        &v,
        &drives(),
        &spec("engine_warmup", &["engine_warmup"], false),
        7,
    )
    .expect("case");
    let first_fuel = out.calibrate[0]
        .fuel_gps
        .iter()
        .position(|f| *f > 0.0)
        .unwrap_or(0);
    assert!(first_fuel >= 60, "engine on after {first_fuel} s");
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    // Named first (a fuel-map partner may take what the form leaves: see the reduced suite).
    assert_eq!(
        s.named.first().map(String::as_str),
        Some("engine_warmup"),
        "{}",
        d.report.verdict_reason
    );
    assert!(
        s.strongest_reduction.iter().all(|r| r.2 >= 0.5),
        "{:?}",
        s.strongest_reduction
    );
    let warm = &d.report.effects[0];
    let tau = warm
        .parameters
        .iter()
        .find(|p| p.name == "energy_tau")
        .map_or(f64::NAN, |p| p.value);
    // A few MJ of fuel warm a van's engine (tens of kJ/K over 70 K, 30 % of the heat).
    assert!((1.0..=60.0).contains(&tau), "E_tau {tau} MJ");
}

#[test]
fn a_vehicle_file_from_elsewhere_is_diagnosed_with_its_own_limits() {
    // The compact PHEV's file (other maps, 104 LFP cells, its own V_min and currents): its
    // discharge limit is found with V_min bounded by its cells, not by ±10 % of its file.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../campaigns/vehicles/compact-phev.yaml");
    let v = Vehicle::from_file(&path).expect("compact PHEV");
    let bp = super::library::candidate("battery_power_limit").expect("candidate");
    let b = super::library::bounds(bp, &v);
    assert_eq!(b[1], (1.5 * 104.0, 3.5 * 104.0));
    let c = through(
        "battery_power_limit",
        &["battery_power_limit"],
        LoggerKind::Typical,
    );
    let out = scenarios::generate_case(&v, &drives(), &c, 7).expect("case");
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    assert_eq!(
        s.named_first,
        Some(true),
        "{:?}: {}",
        s.named,
        d.report.verdict_reason
    );
    assert_parameters_within_tolerance(&s);
}

/// Every scored parameter within the suite's tolerance of its truth.
fn assert_parameters_within_tolerance(s: &suite::CaseScore) {
    assert!(
        s.parameters
            .iter()
            .all(|p| p.4.abs() <= suite::PARAMETER_TOLERANCE),
        "{:?}",
        s.parameters
    );
}

/// Case `name` of the full suite at `noise_level` through `logger`, as `phevlab scenarios`
/// generates it with `seed`.
fn suite_case(
    name: &str,
    noise_level: f64,
    logger: LoggerKind,
    seed: u64,
) -> (Vehicle, scenarios::CaseOut) {
    let v = Vehicle::pacifica_hybrid();
    let c = scenarios::suite(noise_level, logger)
        .into_iter()
        .find(|c| c.name.starts_with(&format!("{name}@")))
        .expect("a suite case");
    let out = scenarios::generate_case(&v, &drives(), &c, seed).expect("case");
    (v, out)
}

#[test]
fn a_speed_term_is_credited_only_with_what_the_speed_channels_timing_cannot_explain() {
    // Noise-only drives through loggers whose tick means and latencies leave a residue in the
    // integrated speed: a road-load error with opposite rolling and aero factors fitted part of
    // it on held-out drives too, until the speed channel's timing was left free.
    for (name, noise, logger, seed) in [
        ("null3", 0.5, LoggerKind::Typical, 1),
        ("null1", 1.0, LoggerKind::Typical, 1),
    ] {
        let (v, out) = suite_case(name, noise, logger, seed);
        let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
        let named: Vec<&str> = d.report.effects.iter().map(|e| e.name.as_str()).collect();
        assert!(
            named.is_empty(),
            "{name}@noise{noise} {logger:?} seed {seed}: named {named:?}: {}",
            d.report.verdict_reason
        );
    }
}

#[test]
fn a_mass_error_is_not_shared_with_a_speed_delay_fitted_before_it() {
    // Against the model without a term, a mass error's change of the speed's one-step changes
    // lets a speed delay pass its keep threshold on a log with no timing error and take part of
    // the mass; estimated again with the term in the model, the delay keeps only the log's
    // timing and the mass is whole.
    let (v, out) = suite_case("mass_error+capacity_fade", 1.0, LoggerKind::Ideal, 1);
    let d = run(&v, out.calibrate.clone(), out.validate.clone()).expect("diagnosis");
    let s = suite::score(&out, &d);
    let mut named = s.named.clone();
    named.sort();
    assert_eq!(
        named,
        ["capacity_fade", "mass_error"],
        "{}",
        d.report.verdict_reason
    );
    assert_parameters_within_tolerance(&s);
}
