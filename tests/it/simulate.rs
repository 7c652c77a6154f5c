//! `phevlab simulate` end to end: JSON fields present and consistent, bad inputs refused with
//! file and line, route driving, and (with ../shared/data) the EPA cycles.

use std::path::Path;

use crate::support::{phevlab, reference_data, repo_root, success, temp_dir};

/// A small urban trace: two launches to 15 m/s and back, 1 Hz.
fn write_synthetic_cycle(dir: &Path) -> std::path::PathBuf {
    let mut text = String::from("time_s,speed_mps\n");
    let mut t = 0;
    for _ in 0..2 {
        for v in [
            0.0, 0.0, 0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0, 10.5, 12.0, 13.5, 15.0,
        ] {
            text.push_str(&format!("{t},{v}\n"));
            t += 1;
        }
        for _ in 0..30 {
            text.push_str(&format!("{t},15\n"));
            t += 1;
        }
        for v in [13.0, 11.0, 9.0, 7.0, 5.0, 3.0, 1.0, 0.0, 0.0] {
            text.push_str(&format!("{t},{v}\n"));
            t += 1;
        }
    }
    let path = dir.join("synthetic.csv");
    std::fs::write(&path, text).unwrap();
    path
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let out = success(args);
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("field `{key}` missing or not a number in {v}"))
}

#[test]
fn json_summary_has_every_field_and_they_agree_with_each_other() {
    let dir = temp_dir("sim-json");
    let cycle = write_synthetic_cycle(dir.path());
    // From the set point, so the engine runs and mpg exists.
    let v = json_of(&[
        "simulate",
        "--cycle",
        cycle.to_str().unwrap(),
        "--soc0",
        "0.26",
        "--aux-w",
        "35",
        "--json",
    ]);
    for key in [
        "fuel_g",
        "battery_kwh",
        "total_mj",
        "distance_m",
        "travel_time_s",
        "soc_initial",
        "soc_final",
        "mpg",
        "mpge",
    ] {
        num(&v, key);
    }
    let fuel_g = num(&v, "fuel_g");
    assert!(
        fuel_g > 0.0,
        "charge sustaining from the set point burns fuel"
    );
    let miles = num(&v, "distance_m") / shared::units::M_PER_MILE;
    let gallons = fuel_g / shared::units::G_PER_GALLON_GASOLINE;
    assert!((num(&v, "mpg") - miles / gallons).abs() < 1e-9 * num(&v, "mpg"));
    let kwh = num(&v, "battery_kwh");
    let mpge = miles / (gallons + kwh / shared::units::KWH_PER_GALLON_EQUIVALENT);
    assert!((num(&v, "mpge") - mpge).abs() < 1e-9 * mpge);
    // Eq. (2.37) from Eq. (2.34) and (2.36).
    assert!((num(&v, "total_mj") - (fuel_g * 42761.0 + kwh * 3.6e6) / 1e6).abs() < 1e-9);
    assert_eq!(num(&v, "travel_time_s"), 103.0);
    assert_eq!(num(&v, "soc_initial"), 0.26);
    assert!(num(&v, "tracking_error_max_mps") < 0.5);
    // The distance is the trace's (trapezoid) distance within the tracking error.
    let trace_m = shared::cycle::Cycle::from_csv(&cycle).unwrap().distance_m();
    assert!(
        (num(&v, "distance_m") - trace_m).abs() < 0.01 * trace_m,
        "{} vs {trace_m}",
        num(&v, "distance_m")
    );
}

#[test]
fn charge_depleting_from_a_full_pack_uses_no_fuel_and_reports_no_mpg() {
    let dir = temp_dir("sim-cd");
    let cycle = write_synthetic_cycle(dir.path());
    let v = json_of(&[
        "simulate",
        "--cycle",
        cycle.to_str().unwrap(),
        "--soc0",
        "0.9",
        "--json",
    ]);
    assert_eq!(num(&v, "fuel_g"), 0.0);
    assert!(v["mpg"].is_null(), "no fuel: mpg is null, got {}", v["mpg"]);
    assert!(num(&v, "battery_kwh") > 0.0 && num(&v, "soc_final") < 0.9);
    let miles = num(&v, "distance_m") / shared::units::M_PER_MILE;
    assert!((num(&v, "mpge") - miles / (num(&v, "battery_kwh") / 33.705)).abs() < 1e-6);
}

#[test]
fn the_time_series_is_written_with_one_row_per_step() {
    let dir = temp_dir("sim-out");
    let cycle = write_synthetic_cycle(dir.path());
    let out_csv = dir.path().join("series.csv");
    let out = success(&[
        "simulate",
        "--cycle",
        cycle.to_str().unwrap(),
        "--soc0",
        "0.5",
        "--out",
        out_csv.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    for col in [
        "battery_current_a",
        "battery_voltage_v",
        "battery_power_w",
        "mga_radps",
        "engine_torque_nm",
        "fuel_rate_gps",
        "road_load_n",
        "brake_n",
        "soc",
        "distance_m",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "column {col} missing from {header}"
        );
    }
    assert_eq!(lines.count(), 103);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("fuel"),
        "a readable table without --json"
    );
}

#[test]
fn a_bad_cycle_is_refused_naming_the_file_and_line() {
    let dir = temp_dir("sim-bad");
    for (name, body, expected) in [
        ("nan.csv", "time_s,speed_mps\n0,0\n1,NaN\n", "line 3"),
        (
            "negative.csv",
            "time_s,speed_mps\n0,0\n1,2\n2,-1\n",
            "line 4",
        ),
        (
            "backwards.csv",
            "time_s,speed_mps\n0,0\n2,1\n1,2\n",
            "line 4",
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, body).unwrap();
        let out = phevlab(&[
            "simulate",
            "--cycle",
            path.to_str().unwrap(),
            "--soc0",
            "0.5",
        ]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(name) && err.contains(expected),
            "{name}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn bad_arguments_are_refused_with_the_allowed_range() {
    let dir = temp_dir("sim-args");
    let cycle = write_synthetic_cycle(dir.path());
    let c = cycle.to_str().unwrap();
    let out = phevlab(&["simulate", "--cycle", c, "--soc0", "1.2"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("[0, 1]"));
    let out = phevlab(&["simulate", "--cycle", c, "--soc0", "0.5", "--mass-kg", "50"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("allowed"));
    let out = phevlab(&["simulate", "--cycle", c, "--route", c, "--soc0", "0.5"]);
    assert!(
        !out.status.success(),
        "--cycle and --route together must be refused"
    );
    let out = phevlab(&[
        "simulate",
        "--cycle",
        "udds",
        "--cycles-dir",
        "/nonexistent",
        "--soc0",
        "0.5",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--cycles-dir"),
        "{err}"
    );
}

#[test]
fn a_route_is_driven_to_its_end_and_the_aggressive_driver_is_quicker() {
    let dir = temp_dir("sim-route");
    let route = dir.path().join("route.csv");
    std::fs::write(
        &route,
        "distance_m,speed_limit_mps,stop,grade_rad\n0,13.4,,\n600,,stop_sign:2,\n1500,22.4,,\n2600,,traffic_light:5,\n3200,13.4,,\n4000,,,\n",
    )
    .unwrap();
    let r = route.to_str().unwrap();
    let mut times = Vec::new();
    for driver in ["aggressive", "normal", "relaxed"] {
        let v = json_of(&[
            "simulate", "--route", r, "--driver", driver, "--soc0", "0.8", "--json",
        ]);
        assert!(
            (num(&v, "distance_m") - 4000.0).abs() < 5.0,
            "{driver}: ends at {} m",
            num(&v, "distance_m")
        );
        assert_eq!(v["driver"], driver);
        times.push(num(&v, "travel_time_s"));
    }
    assert!(
        times[0] < times[1] && times[1] < times[2],
        "aggressive < normal < relaxed: {times:?}"
    );
    // Lower bound: every metre at the limit.
    assert!(times[0] > 600.0 / 13.4 + 900.0 / 22.4 + 1100.0 / 22.4 + 1400.0 / 13.4);
}

#[test]
fn the_built_in_epa_cycles_are_tracked_closely_and_composed_to_the_documented_lengths() {
    let udds = json_of(&["simulate", "--cycle", "udds", "--soc0", "0.6", "--json"]);
    assert!(
        num(&udds, "tracking_error_max_mps") < 0.2,
        "UDDS max error {}",
        num(&udds, "tracking_error_max_mps")
    );
    assert!(num(&udds, "tracking_error_rms_mps") < 0.02);
    assert!(
        (num(&udds, "distance_m") - 11_990.0).abs() < 60.0,
        "{}",
        num(&udds, "distance_m")
    );
    let ftp = json_of(&["simulate", "--cycle", "ftp75", "--soc0", "0.6", "--json"]);
    assert_eq!(num(&ftp, "travel_time_s"), 1874.0);
    assert_eq!(num(&ftp, "key_off_s"), 600.0);
    let mct = json_of(&[
        "simulate", "--cycle", "mct", "--soc0", "0.2643", "--aux-w", "35", "--json",
    ]);
    assert_eq!(num(&mct, "travel_time_s"), 2149.0);
    // Charge sustaining: the SoC stays within a point of where it started.
    assert!(
        (num(&mct, "soc_final") - 0.2643).abs() < 0.01,
        "{}",
        num(&mct, "soc_final")
    );
    assert!(num(&mct, "fuel_g") > 500.0);
}

#[test]
fn the_built_in_cycles_are_the_reference_schedules_byte_for_byte() {
    let Some(data) =
        reference_data("simulate::the_built_in_cycles_are_the_reference_schedules_byte_for_byte")
    else {
        return;
    };
    for name in ["udds", "hwfet", "us06"] {
        let shipped =
            std::fs::read(repo_root().join(format!("crates/phevlab-model/data/cycles/{name}.csv")))
                .expect("shipped cycle");
        let reference =
            std::fs::read(data.join(format!("cycles/{name}.csv"))).expect("reference cycle");
        assert!(
            shipped == reference,
            "{name}.csv differs from the reference"
        );
    }
    // --cycles-dir still reads a folder of schedules, and gives the same run.
    let dir = data.join("cycles");
    let from_dir = json_of(&[
        "simulate",
        "--cycle",
        "udds",
        "--cycles-dir",
        dir.to_str().unwrap(),
        "--soc0",
        "0.6",
        "--json",
    ]);
    let built_in = json_of(&["simulate", "--cycle", "udds", "--soc0", "0.6", "--json"]);
    assert_eq!(from_dir["fuel_g"], built_in["fuel_g"]);
    assert_eq!(from_dir["battery_kwh"], built_in["battery_kwh"]);
}
