//! `phevlab scenarios` and `phevlab diagnose` end to end: the thesis's case from the generated
//! files, through the real binary, with `--vehicle`, `--json` and `--out`; strict parsing errors.

use crate::support::{failure, success, temp_dir};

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
