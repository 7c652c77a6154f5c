//! Two families: bad vehicle files give errors naming the file, the field or line, and the allowed
//! range (never a panic); and the resolved models satisfy the identities of thesis ch. 2-3.

use super::*;
use crate::protocol::vehicle_file::{MotorLossFile, Quantity};

#[test]
fn the_shipped_vehicle_loads() {
    let v = Vehicle::pacifica_hybrid();
    assert!(v.equivalent_mass_kg() > v.body.mass_kg);
}

// ---------------------------------------------------------------------------------------------
// Bad input

/// The shipped file with `from` (which must occur exactly once) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    assert_eq!(
        PACIFICA_HYBRID_YAML.matches(from).count(),
        1,
        "`{from}` must occur exactly once in the shipped vehicle file"
    );
    PACIFICA_HYBRID_YAML.replacen(from, to, 1)
}

/// Loads `yaml` (CSV maps relative to `base_dir`) and checks it is refused with an error naming
/// `bad.yaml` and containing every fragment.
fn check_in(yaml: &str, base_dir: &Path, fragments: &[&str]) {
    let result = std::panic::catch_unwind(|| Vehicle::from_yaml_str(yaml, "bad.yaml", base_dir));
    let Ok(result) = result else {
        panic!("loading panicked instead of returning an error containing {fragments:?}")
    };
    let message = match result {
        Ok(_) => panic!("expected an error containing {fragments:?}, but the vehicle loaded"),
        Err(e) => e.to_string(),
    };
    assert!(
        message.contains("bad.yaml"),
        "the error names the file: {message}"
    );
    for f in fragments {
        assert!(message.contains(f), "`{message}` should contain `{f}`");
    }
}

fn check(yaml: &str, fragments: &[&str]) {
    check_in(yaml, Path::new("."), fragments);
}

/// A fresh folder for one test's CSV files, removed when dropped.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("phevlab-vehicle-{name}-"))
        .tempdir()
        .expect("create temp dir")
}

/// The shipped file with the engine's Willans fuel-map block replaced by `csv: <file>`.
fn with_fuel_map_csv(file: &str) -> String {
    let start = PACIFICA_HYBRID_YAML
        .find("    willans:\n")
        .expect("willans block");
    let step = PACIFICA_HYBRID_YAML[start..]
        .find("torque_step:")
        .expect("torque_step line")
        + start;
    let end = PACIFICA_HYBRID_YAML[step..]
        .find('\n')
        .expect("end of line")
        + step
        + 1;
    format!(
        "{}    csv: {file}\n{}",
        &PACIFICA_HYBRID_YAML[..start],
        &PACIFICA_HYBRID_YAML[end..]
    )
}

const MASS_LINE: &str =
    "  mass: {value: 2599, unit: kg, source: \"thesis §2.3.3: constant 5,730 lb test weight\"}\n";

#[test]
fn a_missing_field_is_named_with_its_section_and_line() {
    check(
        &edited(MASS_LINE, ""),
        &["missing field `mass`", "in `body`", "line 10"],
    );
    check(
        &edited(
            "  capacity: {value: 47.7, unit: Ah, source: \"thesis §2.2.3\"}\n",
            "",
        ),
        &["missing field `capacity`", "in `battery`"],
    );
}

#[test]
fn a_negative_value_is_refused_with_the_allowed_range() {
    check(
        &edited("mass: {value: 2599,", "mass: {value: -2599,"),
        &["field `body.mass`", "-2599 kg", "allowed [300, 20000] kg"],
    );
    check(
        &edited("inertia: {value: 0.18,", "inertia: {value: -0.18,"),
        &["field `engine.inertia`", "allowed [0, 10] kg*m^2"],
    );
    check(
        &edited("capacity: {value: 47.7,", "capacity: {value: -47.7,"),
        &[
            "field `battery.capacity`",
            "-47.7 Ah is out of range; allowed (0, 2777.78] Ah (= (0, 10000000] C)",
            "(= (0, 10000000] C)",
        ],
    );
}

#[test]
fn a_non_finite_value_is_refused_with_the_allowed_range() {
    check(
        &edited("mass: {value: 2599,", "mass: {value: .nan,"),
        &["field `body.mass`", "NaN is not finite", "[300, 20000] kg"],
    );
    check(
        &edited("fuel_gain: {value: 1.155,", "fuel_gain: {value: .inf,"),
        &["field `engine.fuel_gain`", "inf is not finite", "[0.5, 2]"],
    );
    check(
        &edited("final_drive: {value: 3.59,", "final_drive: {value: -.inf,"),
        &["field `transmission.final_drive`", "not finite"],
    );
    check(
        &edited("324.5, 328.3", "324.5, .nan"),
        &[
            "field `battery.open_circuit_voltage.y.values[3]`",
            "NaN is not finite",
        ],
    );
    check(
        &edited("values: [1100, 1500, 2000", "values: [1100, .inf, 2000"),
        &["field `engine.max_torque.x.values[1]`", "not finite"],
    );
}

#[test]
fn an_out_of_range_value_is_refused_with_the_allowed_range() {
    check(
        &edited("mass: {value: 2599,", "mass: {value: 99999,"),
        &["field `body.mass`", "99999 kg", "allowed [300, 20000] kg"],
    );
    check(
        &edited(
            "soc_min: {value: 25.83, unit: \"%\"",
            "soc_min: {value: 125.83, unit: \"%\"",
        ),
        &[
            "field `battery.soc_min`",
            "125.83 % is out of range; allowed [0, 100] % (= [0, 1])",
            "(= [0, 1])",
        ],
    );
    check(
        &edited("efficiency: {value: 0.975,", "efficiency: {value: 1.2,"),
        &[
            "field `transmission.mesh_loss.model.efficiency`",
            "allowed [0.5, 1]",
        ],
    );
    check(
        &edited("y: {values: [250, 268,", "y: {values: [250, -268,"),
        &[
            "field `engine.max_torque`",
            "point 1",
            "-268 N*m",
            "(0, 5000] N*m",
        ],
    );
    check(
        &edited("speed_points: 25", "speed_points: 1"),
        &["field `engine.fuel_map.willans.speed_points`", "[2, 1000]"],
    );
    check(
        &edited("sun_teeth: {value: 30,", "sun_teeth: {value: 30.5,"),
        &["field `transmission.sun_teeth`", "whole number"],
    );
}

#[test]
fn a_wrong_unit_is_refused_naming_the_accepted_units() {
    check(
        &edited(
            "mass: {value: 2599, unit: kg",
            "mass: {value: 2599, unit: stone",
        ),
        &["field `body.mass`", "`stone`", "[kg, lb]"],
    );
    check(
        &edited(
            "idle_speed: {value: 1100, unit: rpm",
            "idle_speed: {value: 1100, unit: Hz",
        ),
        &["field `engine.idle_speed`", "`Hz`", "[rad/s, rpm]"],
    );
    check(
        &edited(
            "x: {values: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100], unit: \"%\"}",
            "x: {values: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100], unit: V}",
        ),
        &["field `battery.open_circuit_voltage.x.unit`", "`V`"],
    );
}

#[test]
fn an_unknown_field_is_refused_naming_it_and_where_it_is() {
    check(
        &edited("body:\n", "body:\n  colour: {value: 1, unit: \"1\"}\n"),
        &[
            "unknown field `colour`",
            "in `body`",
            "expected one of `mass`",
        ],
    );
    check(
        &edited(
            "mass: {value: 2599, unit: kg,",
            "mass: {value: 2599, unit: kg, tolerance: 3,",
        ),
        &["unknown field `tolerance`", "in `body.mass`"],
    );
    check(
        &edited("auxiliary_power:", "auxilary_power:"),
        &["auxilary_power"],
    );
}

#[test]
fn a_max_speed_below_idle_is_refused_in_the_units_written() {
    check(
        &edited(
            "max_speed: {value: 5792, unit: rpm",
            "max_speed: {value: 900, unit: rpm",
        ),
        &[
            "field `engine.max_speed`",
            "must exceed engine.idle_speed",
            "1100 rpm",
            "900 rpm",
        ],
    );
}

#[test]
fn other_inconsistent_pairs_are_refused() {
    check(
        &edited("soc_max: {value: 95,", "soc_max: {value: 20,"),
        &["field `battery.soc_max`", "must exceed battery.soc_min"],
    );
    check(
        &edited("v_max: {value: 403.2,", "v_max: {value: 200,"),
        &["field `battery.v_max`", "must exceed battery.v_min"],
    );
    check(
        &edited(
            "cs_engine_off_power: {value: 8,",
            "cs_engine_off_power: {value: 28,",
        ),
        &[
            "field `controller.cs_engine_off_power`",
            "cs_engine_on_power",
        ],
    );
    check(
        &edited(
            "values: [0, 10, 20, 30, 40, 50",
            "values: [0, 10, 20, 20, 40, 50",
        ),
        &[
            "field `battery.open_circuit_voltage`",
            "strictly increasing",
            "point 3",
        ],
    );
    check(
        &edited(
            "x: {values: [0, 10, 20, 30, 50, 70, 90, 100], unit: \"%\"}",
            "x: {values: [10, 20, 30, 40, 50, 70, 90, 100], unit: \"%\"}",
        ),
        &["field `battery.internal_resistance`", "cover [0, 1]"],
    );
}

#[test]
fn a_decreasing_ocv_curve_is_refused_naming_where_it_falls() {
    check(
        &edited("324.5, 328.3", "324.5, 320.3"),
        &[
            "field `battery.open_circuit_voltage`",
            "must not decrease",
            "324.5 V at SoC 20 %",
            "320.3 V at SoC 30 %",
        ],
    );
}

#[test]
fn a_fuel_map_csv_not_monotone_in_torque_is_refused_naming_the_csv_line() {
    let dir = temp_dir("fuel-monotone");
    let map = Vehicle::pacifica_hybrid().engine.fuel_map;
    let ny = map.y_axis().len();
    let mut z = map.values().to_vec();
    // Speed row 3 (CSV line 5), torque column 6 (CSV column 8): less fuel than at the torque below.
    z[3 * ny + 6] = z[3 * ny + 5] * 0.5;
    let bad =
        crate::grid::Table2::new("bad", map.x_axis().clone(), map.y_axis().clone(), z).unwrap();
    std::fs::write(
        dir.path().join("fuel.csv"),
        bad.to_csv(engine::FUEL_MAP_CORNER),
    )
    .unwrap();
    check_in(
        &with_fuel_map_csv("fuel.csv"),
        dir.path(),
        &[
            "field `engine.fuel_map`",
            "must not decrease with torque",
            "fuel.csv, line 5, column 8",
        ],
    );
    // The unedited map loads from CSV (so it is the edit that is refused).
    std::fs::write(
        dir.path().join("good.csv"),
        map.to_csv(engine::FUEL_MAP_CORNER),
    )
    .unwrap();
    assert!(
        Vehicle::from_yaml_str(&with_fuel_map_csv("good.csv"), "good.yaml", dir.path()).is_ok()
    );
}

#[test]
fn a_negative_fuel_rate_in_a_csv_is_refused_naming_its_line() {
    let dir = temp_dir("fuel-negative");
    let map = Vehicle::pacifica_hybrid().engine.fuel_map;
    let mut z = map.values().to_vec();
    z[0] = -0.1;
    let bad =
        crate::grid::Table2::new("bad", map.x_axis().clone(), map.y_axis().clone(), z).unwrap();
    std::fs::write(
        dir.path().join("fuel.csv"),
        bad.to_csv(engine::FUEL_MAP_CORNER),
    )
    .unwrap();
    check_in(
        &with_fuel_map_csv("fuel.csv"),
        dir.path(),
        &[
            "field `engine.fuel_map`",
            "≥ 0 g/s",
            "-0.1",
            "line 2, column 2",
        ],
    );
}

#[test]
fn a_csv_map_with_a_wrong_corner_header_is_refused_naming_the_expected_one() {
    let dir = temp_dir("corner");
    let v = Vehicle::pacifica_hybrid();
    std::fs::write(
        dir.path().join("fuel.csv"),
        v.engine.fuel_map.to_csv("torque_nm\\speed_radps:fuel_gps"),
    )
    .unwrap();
    check_in(
        &with_fuel_map_csv("fuel.csv"),
        dir.path(),
        &[
            "field `engine.fuel_map.csv`",
            "fuel.csv",
            "corner cell",
            "speed_radps\\torque_nm:fuel_gps",
            "found `torque_nm\\speed_radps:fuel_gps`",
        ],
    );
    std::fs::write(
        dir.path().join("mga.csv"),
        v.mga.loss_map.to_csv("speed_rpm\\torque_nm:loss_w"),
    )
    .unwrap();
    let mut file = v.file.clone();
    file.mga.loss_map = MotorLossFile::Csv("mga.csv".into());
    let result = Vehicle::from_parsed(file, "bad.yaml", dir.path());
    let message = result.map(|_| ()).unwrap_err().to_string();
    assert!(
        message.contains("field `mga.loss_map.csv`")
            && message.contains("speed_rpm")
            && message.contains(motor::LOSS_MAP_CORNER),
        "{message}"
    );
}

#[test]
fn a_missing_or_malformed_csv_is_refused_naming_the_file() {
    let dir = temp_dir("malformed");
    check_in(
        &with_fuel_map_csv("nowhere.csv"),
        dir.path(),
        &["field `engine.fuel_map.csv`", "nowhere.csv"],
    );
    std::fs::write(
        dir.path().join("fuel.csv"),
        format!("{},0,10\n100,0.1,abc\n", engine::FUEL_MAP_CORNER),
    )
    .unwrap();
    check_in(
        &with_fuel_map_csv("fuel.csv"),
        dir.path(),
        &["fuel.csv", "line 2, column 3", "`abc` is not a number"],
    );
}

#[test]
fn no_edit_of_a_number_panics() {
    // Every numeric value of the file, in turn, set to each of a few hostile values: each load
    // either succeeds or returns an error naming the file; none panics.
    let text = PACIFICA_HYBRID_YAML;
    let mut starts = Vec::new();
    let mut search = 0;
    while let Some(i) = text[search..].find("value: ") {
        starts.push(search + i + "value: ".len());
        search += i + 1;
    }
    assert!(starts.len() > 60, "found {} scalar values", starts.len());
    for &s in &starts {
        let end = s + text[s..].find(',').unwrap();
        for hostile in ["0", "-1", "1e300", ".nan", "1e-300"] {
            let yaml = format!("{}{hostile}{}", &text[..s], &text[end..]);
            let outcome = std::panic::catch_unwind(|| {
                Vehicle::from_yaml_str(&yaml, "bad.yaml", Path::new(".")).map(|_| ())
            });
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(e)) => assert!(e.to_string().contains("bad.yaml"), "{e}"),
                Err(_) => panic!(
                    "setting `{}` to {hostile} panicked",
                    &text[s.saturating_sub(40)..end]
                ),
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Physics identities

fn si(q: &Quantity, dim: crate::units::Dimension) -> f64 {
    dim.to_si(q.value, &q.unit).unwrap()
}

/// Evenly spaced points from `a` to `b`.
fn span(a: f64, b: f64, n: usize) -> impl Iterator<Item = f64> {
    (0..n).map(move |i| a + (b - a) * i as f64 / (n - 1) as f64)
}

fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0),
        "{what}: {a} vs {b}"
    );
}

#[test]
fn the_planetary_speeds_follow_eq_2_8_and_its_torques_balance_power() {
    let v = Vehicle::pacifica_hybrid();
    let t = &v.transmission;
    let (ns, nr) = (t.sun_teeth, t.ring_teeth);
    for w_ice in span(0.0, v.engine.max_speed_radps, 9) {
        for w_wheel in span(0.0, 140.0, 8) {
            // Ring speed from the wheels through the transfer gear and the final drive.
            let w_ring = t.transfer_teeth / t.ring_outer_teeth * t.final_drive * w_wheel;
            let w_sun = t.mga_speed_radps(w_ice, w_wheel);
            close(
                w_sun,
                w_ice * (ns + nr) / ns - w_ring * nr / ns,
                1e-12,
                "Eq. (2.8)",
            );
            for t_mga in span(-150.0, 150.0, 7) {
                let w_ice_on = w_ice.max(1.0);
                let t_carrier = t.engine_torque_nm(t_mga, w_ice_on);
                // Eq. (2.9): T_S = −T_C·n_S/(n_S+n_R) = −T_R·n_S/n_R, T_R being the torque the ring
                // delivers to the transfer gear; the torque acting on the ring is −T_R.
                let t_ring_delivered = -t_mga * nr / ns;
                close(
                    t_mga,
                    -t_carrier * ns / (ns + nr),
                    1e-12,
                    "Eq. (2.9), carrier",
                );
                let w_sun_on = t.mga_speed_radps(w_ice_on, w_wheel);
                let sum = w_sun_on * t_mga + w_ice_on * t_carrier + w_ring * (-t_ring_delivered);
                assert!(
                    sum.abs() < 1e-9 * (w_sun_on * t_mga).abs().max(1.0),
                    "ideal gears conserve power: sum {sum} W"
                );
            }
        }
    }
}

#[test]
fn the_ideal_transmission_delivers_all_shaft_power_to_the_wheels() {
    // ω_ICE·T_ICE + ω_MGA·T_MGA + ω_MGB·T_MGB = T_OUT,IDEAL·ω_wheel (Eqs. 2.11-2.15).
    let v = Vehicle::pacifica_hybrid();
    let t = &v.transmission;
    for w_ice in span(0.2, v.engine.max_speed_radps, 6) {
        for w_wheel in span(0.0, 140.0, 6) {
            for t_mga in span(-160.0, 160.0, 5) {
                for t_mgb in span(-315.0, 315.0, 5) {
                    let t_ice = t.engine_torque_nm(t_mga, w_ice);
                    let shaft = w_ice * t_ice
                        + t.mga_speed_radps(w_ice, w_wheel) * t_mga
                        + t.mgb_speed_radps(w_wheel) * t_mgb;
                    let wheel = t.ideal_output_torque_nm(t_mga, t_mgb) * w_wheel;
                    assert!((shaft - wheel).abs() < 1e-6, "{shaft} W in, {wheel} W out");
                }
            }
        }
    }
}

#[test]
fn eq_3_23_inverts_eq_2_14_and_eq_3_22_inverts_eq_2_13() {
    let t = Vehicle::pacifica_hybrid().transmission;
    for t_out in span(-4000.0, 4000.0, 17) {
        for t_mga in span(-160.0, 160.0, 9) {
            let t_mgb = t.mgb_torque_for_nm(t_out, t_mga);
            close(
                t.ideal_output_torque_nm(t_mga, t_mgb),
                t_out,
                1e-12,
                "Eq. (2.14) of Eq. (3.23)",
            );
            close(
                t.mgb_torque_for_nm(t.ideal_output_torque_nm(t_mga, t_mgb), t_mga),
                t_mgb,
                1e-12,
                "Eq. (3.23) of Eq. (2.14)",
            );
        }
    }
    for t_ice in span(0.0, 312.0, 13) {
        close(
            t.engine_torque_nm(t.mga_torque_for_engine_nm(t_ice), 100.0),
            t_ice,
            1e-12,
            "Eq. (2.13) of Eq. (3.22)",
        );
    }
    // Eq. (2.11): MGB turns with the wheels, Eq. (2.12) with ω_ICE = 0: MGA turns backwards.
    close(
        t.mgb_speed_radps(10.0),
        10.0 * t.transfer_teeth / t.mgb_gear_teeth * t.final_drive,
        1e-12,
        "Eq. (2.11)",
    );
    assert!(t.mga_speed_radps(0.0, 10.0) < 0.0);
}

#[test]
fn eq_2_13_makes_mga_react_the_engine_with_the_opposite_sign_and_ratio_of_the_planetary() {
    let t = Vehicle::pacifica_hybrid().transmission;
    let ratio = (t.ring_teeth + t.sun_teeth) / t.sun_teeth;
    assert_eq!(ratio, 3.2, "shipped teeth 30/66");
    let t_mga = -80.0; // generating: reacts the engine
    let t_ice = t.engine_torque_nm(t_mga, 150.0);
    assert!(t_ice > 0.0);
    close(t_ice, 80.0 * ratio, 1e-12, "magnitude");
    // The engine delivers no torque at or below 0.1 rad/s (stopped), and does just above.
    assert_eq!(t.engine_torque_nm(t_mga, 0.1), 0.0);
    assert_eq!(t.engine_torque_nm(t_mga, 0.0), 0.0);
    assert!(t.engine_torque_nm(t_mga, 0.1001) > 0.0);
}

#[test]
fn the_engine_fuel_map_equals_the_willans_model_at_every_grid_node() {
    use crate::protocol::vehicle_file::FuelMapFile;
    use crate::units::Dimension as D;
    let v = Vehicle::pacifica_hybrid();
    let FuelMapFile::Willans(w) = &v.file.engine.fuel_map else {
        panic!("the shipped map is a Willans model")
    };
    let model = engine::WillansModel {
        displacement_m3: v.engine.displacement_m3,
        fuel_lhv_jpg: v.engine.fuel_lhv_jpg,
        peak_indicated_efficiency: si(&w.peak_indicated_efficiency, D::Fraction),
        best_efficiency_speed_radps: si(&w.best_efficiency_speed, D::AngularSpeed),
        efficiency_speed_curvature: si(&w.efficiency_speed_curvature, D::Dimensionless),
        fmep_pa: [
            si(&w.fmep_0, D::Pressure),
            si(&w.fmep_1, D::Pressure),
            si(&w.fmep_2, D::Pressure),
        ],
        enrichment_onset: si(&w.enrichment_onset, D::Fraction),
        enrichment_loss: si(&w.enrichment_loss, D::Fraction),
    };
    let map = &v.engine.fuel_map;
    assert_eq!(map.x_axis().first(), v.engine.idle_speed_radps);
    assert_eq!(map.x_axis().last(), v.engine.max_speed_radps);
    for (ix, &speed) in map.x_axis().values().iter().enumerate() {
        for (iy, &torque) in map.y_axis().values().iter().enumerate() {
            let expected = model.fuel_rate_gps(speed, torque, v.engine.max_torque_nm(speed));
            assert_eq!(
                map.at(ix, iy),
                expected,
                "node ({speed} rad/s, {torque} N·m)"
            );
            assert_eq!(map.eval(speed, torque), expected);
            close(
                v.engine.fuel_rate_gps(speed, torque),
                expected * v.engine.fuel_gain,
                1e-15,
                "Eq. (2.35) gain",
            );
        }
    }
}

#[test]
fn motor_and_transmission_loss_maps_equal_their_physical_models_at_every_grid_node() {
    use crate::protocol::vehicle_file::{MeshLossFile, SpinLossFile};
    use crate::units::Dimension as D;
    let v = Vehicle::pacifica_hybrid();
    for (name, motor, file) in [("mga", &v.mga, &v.file.mga), ("mgb", &v.mgb, &v.file.mgb)] {
        let MotorLossFile::Physical(p) = &file.loss_map else {
            panic!("{name}: the shipped map is physical")
        };
        let model = motor::MotorLossModel {
            copper_w_per_nm2: si(&p.copper, D::Dimensionless),
            iron_w_per_radps15: si(&p.iron, D::Dimensionless),
            mechanical_w_per_radps2: si(&p.mechanical, D::Dimensionless),
            constant_w: si(&p.constant, D::Power),
        };
        let map = &motor.loss_map;
        for (ix, &w) in map.x_axis().values().iter().enumerate() {
            for (iy, &t) in map.y_axis().values().iter().enumerate() {
                assert_eq!(map.at(ix, iy), model.loss_w(w, t), "{name} node ({w}, {t})");
                assert_eq!(motor.loss_w(w, t), model.loss_w(w, t));
                // Eqs. (2.6)-(2.7): electrical power = shaft power + losses.
                assert_eq!(motor.electric_power_w(w, t), w * t + model.loss_w(w, t));
            }
        }
    }
    let t = &v.transmission;
    let MeshLossFile::Model {
        efficiency,
        load_drag_torque,
        reference_power,
        ..
    } = &v.file.transmission.mesh_loss
    else {
        panic!()
    };
    let mesh = transmission::MeshLossModel {
        efficiency: si(efficiency, D::Fraction),
        load_drag_torque_nm: si(load_drag_torque, D::Torque),
        reference_power_w: si(reference_power, D::Power),
    };
    for (ix, &p) in t.mesh_loss.x_axis().values().iter().enumerate() {
        for (iy, &w) in t.mesh_loss.y_axis().values().iter().enumerate() {
            assert_eq!(t.mesh_loss.at(ix, iy), mesh.loss_w(p, w));
        }
    }
    let SpinLossFile::Model {
        wheel_drag_torque,
        wheel_viscous,
        carrier_drag_torque,
        carrier_viscous,
        ..
    } = &v.file.transmission.spin_loss
    else {
        panic!()
    };
    let spin = transmission::SpinLossModel {
        wheel_drag_torque_nm: si(wheel_drag_torque, D::Torque),
        wheel_viscous_nms: si(wheel_viscous, D::Dimensionless),
        carrier_drag_torque_nm: si(carrier_drag_torque, D::Torque),
        carrier_viscous_nms: si(carrier_viscous, D::Dimensionless),
    };
    for (ix, &w) in t.spin_loss.x_axis().values().iter().enumerate() {
        for (iy, &e) in t.spin_loss.y_axis().values().iter().enumerate() {
            assert_eq!(t.spin_loss.at(ix, iy), spin.loss_w(w, e));
            // Eq. (2.16) at zero output power is the spin loss plus the mesh loss at zero power.
            close(
                t.losses_w(0.0, w, e),
                spin.loss_w(w, e) + mesh.loss_w(0.0, w),
                1e-12,
                "Eq. (2.16)",
            );
        }
    }
}

#[test]
fn the_ev_split_never_draws_more_battery_power_than_mgb_alone_where_mgb_alone_can() {
    let v = Vehicle::pacifica_hybrid();
    let t = &v.transmission;
    let w_max = v.mgb.max_speed_radps / t.mgb_factor();
    let t_range = v.mgb.peak_torque_nm * t.mgb_factor();
    let (mut compared, mut worst_excess_w, mut gain_w) = (0, f64::NEG_INFINITY, 0.0_f64);
    // Off the map's grid (41 × 81), where interpolation could err, and on it.
    for w_wheel in span(0.0, w_max, 97) {
        for t_out in span(-t_range, t_range, 131) {
            let w_mga = t.mga_speed_radps(0.0, w_wheel);
            let w_mgb = t.mgb_speed_radps(w_wheel);
            let alone = t.mgb_torque_for_nm(t_out, 0.0);
            if alone > v.mgb.max_torque_nm(w_mgb) || alone < v.mgb.min_torque_nm(w_mgb) {
                continue;
            }
            // T_MGA = 0: MGA still spins (ω_ICE = 0) and its zero-torque losses count.
            let p_alone = v.mga.electric_power_w(w_mga, 0.0) + v.mgb.electric_power_w(w_mgb, alone);
            let t_mga = v.ev_split.mga_torque_nm(w_wheel, t_out);
            assert!(
                t_mga <= 0.0 && t_mga >= v.mga.min_torque_nm(w_mga),
                "Eq. (3.28) bounds: {t_mga}"
            );
            let t_mgb = t.mgb_torque_for_nm(t_out, t_mga);
            let p_split =
                v.mga.electric_power_w(w_mga, t_mga) + v.mgb.electric_power_w(w_mgb, t_mgb);
            compared += 1;
            worst_excess_w = worst_excess_w.max(p_split - p_alone);
            gain_w = gain_w.max(p_alone - p_split);
            // Interpolating the optimal torque between nodes could lose a little (measured: 0.1 W).
            assert!(p_split <= p_alone + 1.0, "at ω_wheel {w_wheel:.1} rad/s, T_out {t_out:.0} N·m: split {p_split:.0} W vs MGB alone {p_alone:.0} W");
        }
    }
    assert!(compared > 5000, "{compared} points compared");
    eprintln!("EV split vs MGB alone: {compared} points; worst excess {worst_excess_w:.1} W; largest saving {gain_w:.0} W");
    // At the map's own nodes the optimum includes T_MGA = 0 as a candidate, so it is never worse.
    let map = &v.ev_split.mga_torque;
    for &w_wheel in map.x_axis().values() {
        for &t_out in map.y_axis().values() {
            let (w_mga, w_mgb) = (t.mga_speed_radps(0.0, w_wheel), t.mgb_speed_radps(w_wheel));
            let alone = t.mgb_torque_for_nm(t_out, 0.0);
            if alone > v.mgb.max_torque_nm(w_mgb) || alone < v.mgb.min_torque_nm(w_mgb) {
                continue;
            }
            let t_mga = v.ev_split.mga_torque_nm(w_wheel, t_out);
            let p_split = v.mga.electric_power_w(w_mga, t_mga)
                + v.mgb
                    .electric_power_w(w_mgb, t.mgb_torque_for_nm(t_out, t_mga));
            let p_alone = v.mga.electric_power_w(w_mga, 0.0) + v.mgb.electric_power_w(w_mgb, alone);
            assert!(p_split <= p_alone + 1e-9, "node ({w_wheel}, {t_out})");
        }
    }
}

#[test]
fn the_optimal_operating_line_is_no_worse_than_any_speed_of_a_fine_independent_scan() {
    let v = Vehicle::pacifica_hybrid();
    let e = &v.engine;
    let n_scan = 5000;
    let mut worst_ratio = 0.0_f64;
    for p in span(2_000.0, e.ool().max_power_w, 157).chain(span(0.0, 60_000.0, 121)) {
        let Some(pt) = e.ool_point(p) else {
            panic!("no OOL point at {p} W (max {} W)", e.ool().max_power_w)
        };
        // The OOL point is feasible and delivers the power.
        assert!(
            pt.speed_radps >= e.idle_speed_radps - 1e-9
                && pt.speed_radps <= e.max_speed_radps + 1e-9
        );
        assert!(
            pt.torque_nm <= e.max_torque_nm(pt.speed_radps) * (1.0 + 1e-6),
            "{p} W: {} N·m over the limit",
            pt.torque_nm
        );
        close(pt.speed_radps * pt.torque_nm, p, 1e-12, "power");
        let mut best = f64::INFINITY;
        for w in span(e.idle_speed_radps, e.max_speed_radps, n_scan) {
            let torque = p / w;
            if torque <= e.max_torque_nm(w) {
                best = best.min(e.fuel_rate_gps(w, torque));
            }
        }
        if best > 0.0 {
            worst_ratio = worst_ratio.max(pt.fuel_gps / best);
            // The line is built from a 400-speed scan on a 500 W power grid: within 0.5 %.
            assert!(
                pt.fuel_gps <= best * 1.005,
                "{p} W: OOL {} g/s vs scan {best} g/s",
                pt.fuel_gps
            );
        }
    }
    eprintln!("OOL fuel / fine-scan minimum: worst {worst_ratio:.5}");
    assert!(e.ool_point(e.ool().max_power_w * 1.01).is_none() && e.ool_point(-1.0).is_none());
}

#[test]
fn the_battery_current_of_eq_2_2_delivers_the_power_demanded() {
    let b = Vehicle::pacifica_hybrid().battery;
    for soc in span(0.0, 1.0, 21) {
        let (voc, r0) = (b.voc_v(soc), b.r0_ohm(soc));
        let p_max = voc * voc / (4.0 * r0);
        for p in span(-150_000.0, 0.999 * p_max, 41).chain([0.0, 35.0, 50_000.0]) {
            let i = b
                .current_a(soc, p)
                .unwrap_or_else(|| panic!("no current for {p} W at SoC {soc}"));
            // P = V_oc·I − R0·I² (and P = V_BATT·I with Eq. 2.4).
            close(voc * i - r0 * i * i, p, 1e-9, "Eq. (2.2)");
            close(b.terminal_voltage_v(soc, i) * i, p, 1e-9, "Eq. (2.4)");
            // The physical root: the smaller current, below the maximum-power current V_oc/(2·R0).
            assert!(i <= voc / (2.0 * r0) + 1e-9);
            assert!(
                i.signum() == p.signum() || p == 0.0,
                "discharge has positive current: {p} W, {i} A"
            );
            // Eq. (2.3): discharging lowers SoC.
            assert!(b.soc_rate_per_s(i) * p <= 0.0);
        }
        assert!(
            b.current_a(soc, 1.001 * p_max).is_none(),
            "beyond V_oc²/(4·R0) no current can deliver the power"
        );
    }
}
