//! `phevlab scenarios` and `phevlab diagnose` end to end: the thesis's case from the generated
//! files, through the real binary, with `--vehicle`, `--json` and `--out`; a vehicle file from
//! `campaigns/vehicles` through a realistic logger; strict parsing errors.

use crate::support::{failure, repo_root, success, temp_dir};

#[test]
fn thesis_case_from_generated_files() {
    let tmp = temp_dir("diagnose");
    let dir = tmp.path();
    let d = dir.to_str().unwrap();
    success(&["scenarios", "--out", d, "--seed", "5", "--noise", "1"]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let cases = manifest["cases"].as_array().unwrap();
    assert!(cases.len() >= 15, "{} cases", cases.len());
    for c in cases {
        for key in ["case", "hidden", "calibrate", "validate", "true_parameters"] {
            assert!(c.get(key).is_some(), "manifest case lacks {key}");
        }
    }
    assert!(
        cases
            .iter()
            .filter(|c| c["hidden"].as_array().unwrap().is_empty())
            .count()
            >= 3
    );
    let thesis = cases
        .iter()
        .find(|c| c["case"].as_str().unwrap().starts_with("thesis"))
        .unwrap();
    let file = |k: &str| {
        dir.join(thesis[k][0].as_str().unwrap())
            .display()
            .to_string()
    };
    let vehicle = dir
        .join(thesis["vehicle"].as_str().unwrap())
        .display()
        .to_string();
    let report_dir = dir.join("report");
    let out = success(&[
        "diagnose",
        "--vehicle",
        &vehicle,
        "--calibrate",
        &file("calibrate"),
        "--validate",
        &file("validate"),
        "--json",
        "--out",
        report_dir.to_str().unwrap(),
    ]);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON report");
    assert_eq!(r["verdict"], "explained");
    let names: Vec<&str> = r["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"battery_power_limit") && names.contains(&"fuel_map_scale"),
        "{names:?}"
    );
    assert_eq!(r["located"]["component"], "MGA torque (logged T_MGA)");
    assert!(!r["mismatches"].as_array().unwrap().is_empty());
    for e in r["effects"].as_array().unwrap() {
        assert!(e["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p.get("ci_low").is_some()));
        assert!(e["rmse_calibration"].is_object() && e["rmse_validation"].is_object());
    }
    assert!(report_dir.join("report.txt").is_file() && report_dir.join("report.json").is_file());
    let svgs = std::fs::read_dir(&report_dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(svgs, 2);
}

#[test]
fn a_bad_recording_is_refused_with_its_line() {
    let tmp = temp_dir("diagnose-bad");
    let dir = tmp.path();
    // A recording of `rows` samples with speed `v(k)` and everything else constant.
    let recording = |rows: usize, v: &dyn Fn(usize) -> &'static str| {
        let mut text = String::from("t_s,v_mps,w_ice_radps,t_mga_nm,t_mgb_nm,f_brake_n,p_aux_w,soc_pct,i_batt_a,v_batt_v,fuel_gps\n");
        for k in 0..rows {
            text.push_str(&format!("{k},{},0,0,0,0,600,50,1,350,0\n", v(k)));
        }
        text
    };
    let p = dir.join("bad.csv");
    std::fs::write(&p, recording(40, &|k| if k == 12 { "nan" } else { "1" })).unwrap();
    let err = failure(&["diagnose", "--calibrate", p.to_str().unwrap()]);
    assert!(err.contains("line 14") && err.contains("v_mps"), "{err}");

    // The same file to fit and to hold out is refused: the held-out test would prove nothing.
    let good = dir.join("good.csv");
    std::fs::write(&good, recording(80, &|_| "1")).unwrap();
    let g = good.to_str().unwrap();
    let err = failure(&["diagnose", "--calibrate", g, "--validate", g]);
    assert!(
        err.contains("both to --calibrate and to --validate"),
        "{err}"
    );
}

#[test]
fn a_campaign_vehicle_through_a_typical_logger_end_to_end() {
    // The compact PHEV's file (not the built-in van) generates, through the typical logger, a
    // case whose fuel rate lags; diagnosed from the files, the lag is a sensor model and the
    // fuel-map scale is the physics.
    let tmp = temp_dir("diagnose-compact");
    let dir = tmp.path();
    let d = dir.to_str().unwrap();
    let vehicle = repo_root().join("campaigns/vehicles/compact-phev.yaml");
    let vehicle = vehicle.to_str().unwrap();
    let args = [
        "scenarios",
        "--out",
        d,
        "--seed",
        "3",
        "--noise",
        "1",
        "--logger",
        "typical",
        "--vehicle",
        vehicle,
        "--case",
        "fuel_map_scale",
    ];
    success(&args);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let cases = manifest["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 1, "{cases:?}");
    let case = &cases[0];
    assert_eq!(case["logger"], "typical");
    assert_eq!(case["expected_verdict"], "explained");
    assert_eq!(case["logger_truth"]["fuel_gps"]["lag_s"], 1.2);
    let file = |k: &str| dir.join(case[k][0].as_str().unwrap()).display().to_string();
    let out = success(&[
        "diagnose",
        "--vehicle",
        vehicle,
        "--calibrate",
        &file("calibrate"),
        "--validate",
        &file("validate"),
        "--json",
    ]);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON report");
    assert_eq!(r["verdict"], "explained", "{}", r["verdict_reason"]);
    assert_eq!(r["effects"][0]["name"], "fuel_map_scale");
    let lag = r["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["channel"] == "fuel")
        .and_then(|s| s["lag_s"].as_f64())
        .expect("a fuel sensor model");
    assert!((0.5..=2.0).contains(&lag), "fuel lag {lag} s");

    // The report scored as another diagnoser's (`--score-reports`): the same recordings are
    // regenerated from the seed, the report is read from the folder, not recomputed.
    let reports = dir.join("reports");
    std::fs::create_dir_all(&reports).unwrap();
    let regenerated = dir.join("again");
    let mut again: Vec<&str> = args.to_vec();
    again[2] = regenerated.to_str().unwrap();
    let missing = failure(&[&again[..], &["--score-reports", reports.to_str().unwrap()]].concat());
    assert!(
        missing.contains("fuel_map_scale-noise1-typical.report.json"),
        "{missing}"
    );
    std::fs::write(
        reports.join("fuel_map_scale-noise1-typical.report.json"),
        &out.stdout,
    )
    .unwrap();
    let scored = success(&[&again[..], &["--score-reports", reports.to_str().unwrap()]].concat());
    let table = String::from_utf8_lossy(&scored.stdout);
    assert!(table.contains("named first: 1/1"), "{table}");
    assert!(
        !regenerated
            .join("fuel_map_scale-noise1-typical.report.json")
            .exists(),
        "--score-reports diagnosed instead of reading"
    );
    // A report that is not one is refused by name.
    std::fs::write(
        reports.join("fuel_map_scale-noise1-typical.report.json"),
        "{\"verdict\": 3}",
    )
    .unwrap();
    let bad = failure(&[&again[..], &["--score-reports", reports.to_str().unwrap()]].concat());
    assert!(bad.contains("is not a diagnosis report"), "{bad}");

    let err = failure(&["scenarios", "--out", d, "--case", "fuel_map"]);
    assert!(
        err.contains("no such case") && err.contains("fuel_map_scale"),
        "{err}"
    );
}
