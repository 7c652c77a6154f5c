//! `phevlab pareto`, `study table31` and `compare` end to end on the short-urban route (the
//! thesis grid solves it in about 0.2 s): the JSON fields scripts read, and a well-formed SVG.

use crate::support::{phevlab, success, temp_dir};

const ROUTE: &str = "campaigns/routes/short-urban.yaml";

fn json_of(args: &[&str]) -> serde_json::Value {
    let out = success(args);
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[test]
fn pareto_prints_one_point_per_gamma_and_draws_them() {
    let dir = temp_dir("pareto");
    let svg_path = dir.path().join("front.svg");
    let svg_arg = svg_path.to_str().unwrap();
    let v = json_of(&[
        "pareto",
        "--route",
        ROUTE,
        "--soc0",
        "0.3,0.7",
        "--gammas",
        "0.2,0.5,0.8",
        "--json",
        "--svg",
        svg_arg,
    ]);
    let fronts = v["fronts"].as_array().unwrap();
    assert_eq!(fronts.len(), 2);
    for front in fronts {
        let points = front["points"].as_array().unwrap();
        let gammas: Vec<f64> = points
            .iter()
            .map(|p| p["gamma"].as_f64().unwrap())
            .collect();
        assert_eq!(gammas, [0.2, 0.5, 0.8]);
        for p in points {
            for field in [
                "travel_time_s",
                "fuel_g",
                "battery_kwh",
                "total_mj",
                "soc_final",
                "cost",
            ] {
                assert!(
                    p[field].as_f64().is_some_and(f64::is_finite),
                    "{field} missing in {p}"
                );
            }
        }
        let time = |i: usize| points[i]["travel_time_s"].as_f64().unwrap();
        assert!(
            time(2) > time(0),
            "γ 0.8 should drive slower than γ 0.2: {front}"
        );
    }
    assert_eq!(v["points"].as_array().unwrap().len(), 6);

    let svg = std::fs::read_to_string(&svg_path).expect("the SVG was written");
    assert!(
        svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
        "{}",
        &svg[..svg.len().min(200)]
    );
    // One point per γ and initial SoC in each panel.
    assert_eq!(svg.matches(r#"data-panel="total_energy""#).count(), 6);
    for gamma in ["0.2", "0.5", "0.8"] {
        assert_eq!(
            svg.matches(&format!(
                r#"data-panel="fuel" data-soc0="0.3" data-gamma="{gamma}""#
            ))
            .count(),
            1,
            "γ {gamma}"
        );
    }
    check_tags_nest(&svg);
    assert!(svg.contains("travel time [s]") && svg.contains("total energy [MJ]"));
}

#[test]
fn table31_prints_nine_cells_beside_the_thesis_reference() {
    let v = json_of(&[
        "study", "table31", "--route", ROUTE, "--refine", "3", "--json",
    ]);
    let cells = v["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 9);
    let first = &cells[0];
    assert_eq!(
        (
            first["ours"]["soc0"].as_f64(),
            first["ours"]["gamma"].as_f64()
        ),
        (Some(0.7), Some(0.1))
    );
    // The thesis's CD, γ 0.1 cell: 12.3 g, 1.79 kWh, 582.9 s, 58.98 %.
    assert_eq!(
        first["thesis_reference"]["travel_time_s"].as_f64(),
        Some(582.9)
    );
    assert_eq!(cells[8]["thesis_reference"]["fuel_g"].as_f64(), Some(524.4));
    // A cell is the plan `solve` reports for the same problem and refinement (CS from 26 %,
    // γ 0.4: a cell where the band refinement keeps a cheaper plan than the thesis grid's).
    let cell = &cells[7]["ours"];
    assert_eq!(
        (cell["soc0"].as_f64(), cell["gamma"].as_f64()),
        (Some(0.26), Some(0.4))
    );
    let solved = json_of(&[
        "solve", "--route", ROUTE, "--soc0", "0.26", "--gamma", "0.4", "--refine", "3", "--json",
    ]);
    assert!(solved["refined_soc_grid"].is_object(), "{solved}");
    for field in ["cost", "fuel_g", "travel_time_s", "soc_final"] {
        assert_eq!(cell[field].as_f64(), solved[field].as_f64(), "{field}");
    }
}

#[test]
fn compare_matches_the_baseline_travel_time_and_reports_the_savings() {
    let v = json_of(&[
        "compare", "--route", ROUTE, "--soc0", "0.26", "--driver", "relaxed", "--json",
    ]);
    assert_eq!(v["reach"], "matched", "{v}");
    let target = v["target_travel_time_s"].as_f64().unwrap();
    assert!(
        (v["dp"]["travel_time_s"].as_f64().unwrap() - target).abs() <= 1.0,
        "{v}"
    );
    assert!((v["baseline"]["moving_time_s"].as_f64().unwrap() - target).abs() < 1e-9);
    for side in ["baseline", "dp"] {
        for field in [
            "travel_time_s",
            "fuel_g",
            "battery_kwh",
            "total_mj",
            "soc_final",
        ] {
            assert!(
                v[side][field].as_f64().is_some(),
                "{side}.{field} missing: {v}"
            );
        }
    }
    let gamma = v["gamma"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&gamma));
    assert!(
        v["dp_cost"].as_f64().unwrap() <= v["baseline_cost"].as_f64().unwrap(),
        "{v}"
    );
    assert!(
        v["savings"]["fuel_pct"].as_f64().is_some_and(|p| p < 0.0),
        "{v}"
    );
    assert!(v["savings"]["total_pct"].as_f64().is_some(), "{v}");
}

#[test]
fn pareto_refuses_a_gamma_outside_zero_to_one() {
    let out = phevlab(&[
        "pareto", "--route", ROUTE, "--soc0", "0.5", "--gammas", "0.5,1.5",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("[0, 1]"));
}

/// Every element that opens closes, in order, and one root holds everything (the SVG has no
/// comments, CDATA or `>` inside attribute values).
fn check_tags_nest(xml: &str) {
    let mut open: Vec<&str> = Vec::new();
    let mut roots = 0;
    let mut rest = xml;
    while let Some(start) = rest.find('<') {
        let end = start + rest[start..].find('>').expect("every tag ends");
        let tag = &rest[start + 1..end];
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                open.pop(),
                Some(name.trim()),
                "</{name}> closes the wrong element"
            );
        } else if !tag.ends_with('/') {
            if open.is_empty() {
                roots += 1;
            }
            open.push(tag.split_whitespace().next().expect("a tag name"));
        } else if open.is_empty() {
            roots += 1;
        }
        rest = &rest[end + 1..];
    }
    assert!(open.is_empty(), "unclosed: {open:?}");
    assert_eq!(roots, 1);
}
