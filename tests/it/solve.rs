//! `phevlab solve` end to end: the JSON summary, the trajectory files, the exported problem and
//! the errors a careless user gets.

use crate::support::{phevlab, success, temp_dir};

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[test]
fn the_json_summary_has_every_field_and_its_totals_agree() {
    let out = phevlab(&[
        "solve",
        "--route",
        "campaigns/routes/short-urban.yaml",
        "--gamma",
        "0.5",
        "--soc0",
        "0.5",
        "--json",
    ]);
    let d = json(&out);
    for key in [
        "fuel_g",
        "battery_kwh",
        "total_mj",
        "travel_time_s",
        "soc_final",
        "cost",
        "stages",
        "solve_s",
        "backward_value",
    ] {
        assert!(d[key].is_number(), "{key} missing in {d}");
    }
    let (fuel, kwh, total) = (
        d["fuel_g"].as_f64().unwrap(),
        d["battery_kwh"].as_f64().unwrap(),
        d["total_mj"].as_f64().unwrap(),
    );
    assert!(
        (total - (fuel * 42761.0 + kwh * 3.6e6) / 1e6).abs() < 1e-9,
        "Eq. (2.37)"
    );
    assert_eq!(d["stages"].as_u64(), Some(150));
    assert!(d["soc_final"].as_f64().unwrap() >= 0.26 - 1e-12);
    let (cost, back) = (
        d["cost"].as_f64().unwrap(),
        d["backward_value"].as_f64().unwrap(),
    );
    assert!(
        (cost - back).abs() / cost < 0.02,
        "forward cost {cost} vs backward value {back}"
    );
}

#[test]
fn trajectories_are_written_as_csv_and_json_with_a_row_per_node() {
    let dir = temp_dir("solve-out");
    let (csv, js) = (dir.path().join("t.csv"), dir.path().join("t.json"));
    for path in [&csv, &js] {
        success(&[
            "solve",
            "--route",
            "campaigns/routes/short-urban.yaml",
            "--gamma",
            "0.4",
            "--soc0",
            "0.3",
            "--out",
            path.to_str().unwrap(),
        ]);
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("s_m,v_mps,soc,a_mps2,p_ice_w,mode,"));
    assert_eq!(text.lines().count(), 1 + 151);
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&js).unwrap()).unwrap();
    assert_eq!(rows.len(), 151);
    assert_eq!(rows.last().unwrap()["mode"], "end");
    assert_eq!(rows.last().unwrap()["v_mps"].as_f64(), Some(0.0));
}

#[test]
fn the_exported_problem_is_complete_and_its_stage_costs_follow_the_documented_formula() {
    let dir = temp_dir("export-problem");
    success(&[
        "solve",
        "--route",
        "campaigns/routes/short-urban.yaml",
        "--gamma",
        "0.3",
        "--soc0",
        "0.5",
        // The thesis grid as given (the band refinement would export the grid it solved on).
        "--refine",
        "1",
        "--export-problem",
        dir.path().to_str().unwrap(),
    ]);
    let problem: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("problem.json")).unwrap())
            .unwrap();
    assert_eq!(problem["soc_nodes"].as_array().unwrap().len(), 57);
    assert_eq!(problem["speed_nodes_mps"].as_array().unwrap().len(), 31);
    let (gamma, norm, lhv) = (
        problem["gamma"].as_f64().unwrap(),
        problem["fuel_norm_gps"].as_f64().unwrap(),
        problem["fuel_lhv_jpg"].as_f64().unwrap(),
    );
    let stages = std::fs::read_to_string(dir.path().join("stages.csv")).unwrap();
    assert_eq!(stages.lines().count(), 1 + 150);
    let conditions: std::collections::BTreeSet<&str> = stages
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    let mut feasible = 0;
    for c in conditions {
        let text = std::fs::read_to_string(dir.path().join(format!("transitions_{c}.csv")))
            .expect("a table per condition");
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            if f[4] != "1" {
                assert!(!f[5].is_empty(), "an infeasible arc says why: {line}");
                continue;
            }
            feasible += 1;
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            let (dt, fuel, pb, cost) = (num(7), num(8), num(9), num(10));
            let expected = (gamma * (fuel + pb / lhv) / norm + (1.0 - gamma)) * dt;
            assert!(
                (cost - expected).abs() <= 1e-9 * expected.abs().max(1.0),
                "{line}"
            );
        }
    }
    assert!(feasible > 1000);
}

#[test]
fn bad_inputs_are_refused_with_what_and_where() {
    let dir = temp_dir("solve-bad");
    let beyond = dir.path().join("beyond.yaml");
    std::fs::write(&beyond, "name: beyond\nlength_m: 500\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\nstops:\n  - {at_m: 700, kind: stop_sign}\n").unwrap();
    let negative = dir.path().join("negative.yaml");
    std::fs::write(
        &negative,
        "name: negative\nlength_m: 500\nspeed_limits:\n  - {from_m: 0, limit_mph: -25}\n",
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            vec![
                "--route",
                "campaigns/routes/short-urban.yaml",
                "--gamma",
                "0.5",
                "--soc0",
                "1.5",
            ],
            &["--soc0", "[0, 1]"],
        ),
        (
            vec![
                "--route",
                "campaigns/routes/short-urban.yaml",
                "--gamma",
                "-1",
                "--soc0",
                "0.5",
            ],
            &["gamma", "[0, 1]"],
        ),
        (
            vec![
                "--route",
                "no/such/route.yaml",
                "--gamma",
                "0.5",
                "--soc0",
                "0.5",
            ],
            &["no/such/route.yaml"],
        ),
        (
            vec![
                "--route",
                beyond.to_str().unwrap(),
                "--gamma",
                "0.5",
                "--soc0",
                "0.5",
            ],
            &["700"],
        ),
        (
            vec![
                "--route",
                negative.to_str().unwrap(),
                "--gamma",
                "0.5",
                "--soc0",
                "0.5",
            ],
            &["negative.yaml"],
        ),
    ];
    for (args, needles) in cases {
        let mut full = vec!["solve"];
        full.extend(&args);
        let out = phevlab(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
    }
}

#[test]
fn the_trajectory_picture_is_a_standalone_svg_with_four_panels_and_the_limit() {
    let dir = temp_dir("solve-svg");
    let svg = dir.path().join("t.svg");
    success(&[
        "solve",
        "--route",
        "campaigns/routes/short-urban.yaml",
        "--gamma",
        "0.4",
        "--soc0",
        "0.3",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
    assert_eq!(text.matches(r#"class="series""#).count(), 4);
    assert_eq!(text.matches(r#"class="limit""#).count(), 1);
}
