use super::*;

const SHORT: &str = "name: t\nlength_m: 1000\nspeed_limits:\n  - {from_m: 0, limit_mps: 10}\n  - {from_m: 400, limit_mps: 20}\nstops:\n  - {at_m: 600, kind: traffic_light, dwell_s: 5}\n";

/// Parses `yaml`; `expected` is Ok(()) for a valid route, or the fragments its error must contain.
fn check(yaml: &str, expected: Result<(), &[&str]>) {
    let result = Route::from_yaml_str(yaml, "test.yaml");
    match (result, expected) {
        (Ok(_), Ok(())) => {}
        (Ok(route), Err(fragments)) => {
            panic!("expected an error containing {fragments:?}, got {route:?}")
        }
        (Err(e), Ok(())) => panic!("expected a valid route, got: {e}"),
        (Err(e), Err(fragments)) => {
            let message = e.to_string();
            assert!(
                message.contains("test.yaml"),
                "the error names the file: {message}"
            );
            for f in fragments {
                assert!(message.contains(f), "`{message}` should contain `{f}`");
            }
        }
    }
}

fn check_csv(csv: &str, expected: Result<(), &[&str]>) -> Option<Route> {
    let result = Route::from_csv_str(csv, "test.csv", "t");
    match (result, expected) {
        (Ok(r), Ok(())) => Some(r),
        (Ok(route), Err(fragments)) => {
            panic!("expected an error containing {fragments:?}, got {route:?}")
        }
        (Err(e), Ok(())) => panic!("expected a valid route, got: {e}"),
        (Err(e), Err(fragments)) => {
            let message = e.to_string();
            assert!(
                message.contains("test.csv"),
                "the error names the file: {message}"
            );
            for f in fragments {
                assert!(message.contains(f), "`{message}` should contain `{f}`");
            }
            None
        }
    }
}

fn shipped(name: &str) -> Route {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../campaigns/routes")
        .join(name);
    Route::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_valid_route_reads_into_si() {
    let r = Route::from_yaml_str(SHORT, "test.yaml").unwrap();
    assert_eq!(r.length_m, 1000.0);
    assert_eq!(
        r.speed_limits,
        vec![
            SpeedLimitSegment {
                start_m: 0.0,
                limit_mps: 10.0
            },
            SpeedLimitSegment {
                start_m: 400.0,
                limit_mps: 20.0
            }
        ]
    );
    assert_eq!(
        r.stops,
        vec![Stop {
            position_m: 600.0,
            dwell_s: 5.0,
            kind: StopKind::TrafficLight
        }]
    );
    assert!(r.grade.is_empty());
}

#[test]
fn limits_in_mph_and_kmh_convert_to_mps() {
    let r = Route::from_yaml_str("name: t\nlength_m: 40\nspeed_limits: [{from_m: 0, limit_mph: 25}, {from_m: 5, limit_kmh: 36}]\n", "t").unwrap();
    assert!((r.speed_limit_mps(1.0) - 11.176).abs() < 1e-9);
    assert!((r.speed_limit_mps(6.0) - 10.0).abs() < 1e-12);
}

#[test]
fn the_speed_limit_is_piecewise_constant_and_clamped_outside_the_route() {
    let r = Route::from_yaml_str(SHORT, "test.yaml").unwrap();
    for (s, v) in [
        (-5.0, 10.0),
        (0.0, 10.0),
        (399.999, 10.0),
        (400.0, 20.0),
        (999.0, 20.0),
        (5000.0, 20.0),
    ] {
        assert_eq!(r.speed_limit_mps(s), v, "at {s} m");
    }
}

#[test]
fn grade_is_piecewise_linear_between_points_and_held_beyond_them() {
    let r = Route::from_yaml_str(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\ngrade: [{at_m: 100, percent: 0}, {at_m: 300, percent: 4}, {at_m: 500, rad: -0.02}]\n",
        "t",
    )
    .unwrap();
    let g4 = 0.04_f64.atan();
    assert_eq!(r.grade_rad(0.0), 0.0);
    assert!((r.grade_rad(200.0) - g4 / 2.0).abs() < 1e-12);
    assert!((r.grade_rad(300.0) - g4).abs() < 1e-12);
    assert!((r.grade_rad(400.0) - (g4 - 0.02) / 2.0).abs() < 1e-12);
    assert_eq!(r.grade_rad(900.0), -0.02);
    let flat = Route::from_yaml_str(SHORT, "t").unwrap();
    assert_eq!(flat.grade_rad(500.0), 0.0);
}

#[test]
fn a_negative_or_non_finite_speed_limit_is_refused_with_its_position() {
    let base = "name: t\nlength_m: 1000\nspeed_limits:\n  - {from_m: 0, limit_mps: 10}\n  - {from_m: 400, ";
    check(
        &format!("{base}limit_mps: -3}}\n"),
        Err(&[
            "speed_limits[1]",
            "from_m = 400",
            "-3",
            "allowed (0, 70.0] m/s",
        ]),
    );
    check(
        &format!("{base}limit_mps: .nan}}\n"),
        Err(&["speed_limits[1]", "NaN"]),
    );
    check(
        &format!("{base}limit_mph: .inf}}\n"),
        Err(&["speed_limits[1]", "inf", "mph"]),
    );
    check(
        &format!("{base}limit_mps: 0}}\n"),
        Err(&["speed_limits[1]", "out of range"]),
    );
}

#[test]
fn a_speed_limit_given_in_several_units_or_none_is_refused() {
    let base = "name: t\nlength_m: 1000\nspeed_limits:\n  - {from_m: 0, ";
    check(
        &format!("{base}limit_mps: 10, limit_mph: 25}}\n"),
        Err(&["speed_limits[0]", "exactly one"]),
    );
    check(
        &format!("{base}}}\n"),
        Err(&[
            "speed_limits[0]",
            "one of limit_mps, limit_kmh or limit_mph",
        ]),
    );
}

#[test]
fn an_implausibly_high_limit_is_refused_as_a_likely_unit_slip() {
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 100}]\n",
        Err(&["speed_limits[0]", "100 m/s"]),
    );
}

#[test]
fn segments_that_do_not_increase_are_refused() {
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}, {from_m: 500, limit_mps: 12}, {from_m: 500, limit_mps: 14}]\n",
        Err(&["speed_limits[2]", "strictly increasing", "500"]),
    );
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}, {from_m: 700, limit_mps: 12}, {from_m: 300, limit_mps: 14}]\n",
        Err(&["speed_limits[2]", "from_m = 300"]),
    );
}

#[test]
fn the_first_segment_must_start_at_zero_and_none_may_start_at_the_end() {
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 10, limit_mps: 10}]\n",
        Err(&["speed_limits[0]", "start at 0 m"]),
    );
    check(
        "name: t\nlength_m: 1000\nspeed_limits: []\n",
        Err(&["speed_limits", "at least one"]),
    );
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}, {from_m: 1000, limit_mps: 12}]\n",
        Err(&["speed_limits[1]", "beyond the route's end"]),
    );
}

#[test]
fn a_stop_beyond_the_end_or_at_a_negative_position_is_refused() {
    let base = "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\nstops: ";
    check(
        &format!("{base}[{{at_m: 1000.5, kind: stop_sign}}]\n"),
        Err(&[
            "stops[0]",
            "1000.5",
            "beyond the route's end",
            "(0, 1000] m",
        ]),
    );
    check(
        &format!("{base}[{{at_m: -20, kind: stop_sign}}]\n"),
        Err(&["stops[0]", "-20", "(0, 1000] m"]),
    );
    check(
        &format!("{base}[{{at_m: 0, kind: stop_sign}}]\n"),
        Err(&["stops[0]", "starts at rest"]),
    );
    check(
        &format!("{base}[{{at_m: 1000, kind: stop_sign}}]\n"),
        Ok(()),
    );
}

#[test]
fn stops_out_of_order_or_with_a_bad_dwell_are_refused() {
    let base = "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\nstops: ";
    check(
        &format!("{base}[{{at_m: 600, kind: stop_sign}}, {{at_m: 300, kind: stop_sign}}]\n"),
        Err(&["stops[1]", "strictly increasing"]),
    );
    check(
        &format!("{base}[{{at_m: 600, kind: stop_sign, dwell_s: -1}}]\n"),
        Err(&["stops[0]", "dwell_s", "[0, 3600] s"]),
    );
    check(
        &format!("{base}[{{at_m: 600, kind: stop_sign, dwell_s: .nan}}]\n"),
        Err(&["stops[0]", "dwell_s"]),
    );
    check(
        &format!("{base}[{{at_m: 600, kind: roundabout}}]\n"),
        Err(&["roundabout"]),
    );
}

#[test]
fn a_length_that_is_not_positive_is_refused() {
    for length in ["0", "-5", ".inf", ".nan"] {
        check(
            &format!("name: t\nlength_m: {length}\nspeed_limits: [{{from_m: 0, limit_mps: 10}}]\n"),
            Err(&["length_m", "[20, 10000000] m"]),
        );
    }
}

#[test]
fn a_grade_beyond_thirty_percent_is_refused() {
    let base = "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\ngrade: ";
    check(
        &format!("{base}[{{at_m: 200, percent: 31}}]\n"),
        Err(&["grade[0]", "at_m = 200", "31 %", "[-30, 30] %"]),
    );
    check(
        &format!("{base}[{{at_m: 200, rad: -0.3}}]\n"),
        Err(&["grade[0]", "±30 %"]),
    );
    check(&format!("{base}[{{at_m: 200, percent: 30}}]\n"), Ok(()));
    check(
        &format!("{base}[{{at_m: 200, percent: 1, rad: 0.01}}]\n"),
        Err(&["grade[0]", "exactly one"]),
    );
    check(
        &format!("{base}[{{at_m: 1200, percent: 1}}]\n"),
        Err(&["grade[0]", "[0, 1000] m"]),
    );
    check(
        &format!("{base}[{{at_m: 500, percent: 1}}, {{at_m: 500, percent: 2}}]\n"),
        Err(&["grade[1]", "strictly increasing"]),
    );
}

#[test]
fn unknown_fields_are_refused_naming_the_field() {
    check(
        "name: t\nlength_m: 1000\nlength_km: 1\nspeed_limits: [{from_m: 0, limit_mps: 10}]\n",
        Err(&["length_km"]),
    );
    check(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10, limt_mph: 3}]\n",
        Err(&["limt_mph"]),
    );
    check("name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\nstops: [{at_m: 5, kind: stop_sign, wait: 3}]\n", Err(&["wait"]));
}

#[test]
fn a_csv_route_reads_limits_stops_and_grade_per_row() {
    let csv = "distance_m,speed_limit_mps,stop,grade_rad\n0,10,,0\n200,10,,\n400,20,stop_sign,0.02\n\n600,,traffic_light:12,\n1000,,,0\n";
    let r = check_csv(csv, Ok(())).unwrap();
    assert_eq!(r.length_m, 1000.0);
    assert_eq!(
        r.speed_limits,
        vec![
            SpeedLimitSegment {
                start_m: 0.0,
                limit_mps: 10.0
            },
            SpeedLimitSegment {
                start_m: 400.0,
                limit_mps: 20.0
            }
        ]
    );
    assert_eq!(
        r.stops,
        vec![
            Stop {
                position_m: 400.0,
                dwell_s: 0.0,
                kind: StopKind::StopSign
            },
            Stop {
                position_m: 600.0,
                dwell_s: 12.0,
                kind: StopKind::TrafficLight
            }
        ]
    );
    assert!((r.grade_rad(200.0) - 0.01).abs() < 1e-12);
    assert!((r.grade_rad(700.0) - 0.02 * 0.5).abs() < 1e-12);
}

#[test]
fn csv_errors_name_the_line_and_the_column() {
    let h = "distance_m,speed_limit_mps,stop,grade_rad\n";
    check_csv(
        "distance,speed_limit_mps,stop,grade_rad\n0,1,,\n5,,,\n",
        Err(&["line 1", "header must be exactly"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,-2,,\n1000,,,\n"),
        Err(&["line 3", "speed_limit_mps", "-2"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,,,\n400,,,\n"),
        Err(&["line 4", "distance_m", "must exceed"]),
    );
    check_csv(
        &format!("{h}5,10,,\n500,,,\n"),
        Err(&["line 2", "first row must be at 0 m"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,,yield,\n1000,,,\n"),
        Err(&["line 3", "stop", "yield"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,,,0.5\n1000,,,\n"),
        Err(&["line 3", "grade_rad", "±30 %"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,,,\n1000,12,,\n"),
        Err(&["line 4", "would apply to no distance"]),
    );
    check_csv(
        &format!("{h}0,,,\n1000,,,\n"),
        Err(&["line 2", "first row must give the limit"]),
    );
    check_csv(
        &format!("{h}0,10,,\n1000,x,,\n"),
        Err(&["line 3", "`x` is not a number"]),
    );
    check_csv(
        &format!("{h}0,10,\n1000,,,\n"),
        Err(&["line 2", "expected 4 fields"]),
    );
    check_csv(
        &format!("{h}0,10,,\n500,,stop_sign:-4,\n1000,,,\n"),
        Err(&["line 3", "dwell"]),
    );
}

#[test]
fn a_file_of_unknown_type_is_refused() {
    let err = Route::from_file(Path::new("route.txt"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("route.txt") && err.contains(".yaml, .yml or .csv"),
        "{err}"
    );
    let err = Route::from_file(Path::new("/nonexistent/route.yaml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("/nonexistent/route.yaml") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn concatenated_routes_join_end_to_end_with_a_stop_at_each_join() {
    let a = Route::from_yaml_str(SHORT, "a").unwrap();
    let b = Route::from_yaml_str(
        "name: b\nlength_m: 500\nspeed_limits: [{from_m: 0, limit_mps: 20}, {from_m: 100, limit_mps: 8}]\nstops: [{at_m: 500, kind: traffic_light, dwell_s: 7}]\ngrade: [{at_m: 0, percent: 2}]\n",
        "b",
    )
    .unwrap();
    let c = Route::concat("abab", &[a.clone(), b.clone(), a.clone(), b.clone()]);
    assert_eq!(c.length_m, 3000.0);
    let starts: Vec<(f64, f64)> = c
        .speed_limits
        .iter()
        .map(|s| (s.start_m, s.limit_mps))
        .collect();
    // b's first limit equals a's last (20 m/s), so the segment runs on across the join.
    assert_eq!(
        starts,
        vec![
            (0.0, 10.0),
            (400.0, 20.0),
            (1100.0, 8.0),
            (1500.0, 10.0),
            (1900.0, 20.0),
            (2600.0, 8.0)
        ]
    );
    let stops: Vec<(f64, StopKind, f64)> = c
        .stops
        .iter()
        .map(|s| (s.position_m, s.kind, s.dwell_s))
        .collect();
    assert_eq!(
        stops,
        vec![
            (600.0, StopKind::TrafficLight, 5.0),
            (1000.0, StopKind::StopSign, 0.0),
            (1500.0, StopKind::TrafficLight, 7.0),
            (2100.0, StopKind::TrafficLight, 5.0),
            (2500.0, StopKind::StopSign, 0.0),
            (3000.0, StopKind::TrafficLight, 7.0),
        ]
    );
    // Each part keeps its own grade: a flat, b at 2 %.
    let g2 = 0.02_f64.atan();
    for (s, g) in [
        (500.0, 0.0),
        (999.0, 0.0),
        (1000.0, g2),
        (1400.0, g2),
        (1700.0, 0.0),
        (2800.0, g2),
    ] {
        assert!(
            (c.grade_rad(s) - g).abs() < 1e-12,
            "grade at {s} m: {} vs {g}",
            c.grade_rad(s)
        );
    }
    for s in [10.0, 399.0, 700.0] {
        assert_eq!(c.speed_limit_mps(s), a.speed_limit_mps(s));
        assert_eq!(c.speed_limit_mps(s + 1500.0), a.speed_limit_mps(s));
    }
    assert_eq!(c.interior_stops().len(), 5);
}

#[test]
fn the_limit_envelope_keeps_to_limits_stops_and_acceleration_bounds() {
    let r = Route::from_yaml_str(SHORT, "t").unwrap();
    let (a, d) = (1.5, 2.0);
    let env = r.limit_envelope(5.0, a, d).unwrap();
    let (s, v) = (&env.positions_m, &env.speeds_mps);
    assert_eq!((v[0], v[v.len() - 1]), (0.0, 0.0));
    for i in 0..s.len() {
        assert!(
            v[i] <= r.speed_limit_mps(s[i]) + 1e-12,
            "over the limit at {} m",
            s[i]
        );
        if i > 0 {
            let dv2 = v[i] * v[i] - v[i - 1] * v[i - 1];
            let ds = s[i] - s[i - 1];
            assert!(
                dv2 <= 2.0 * a * ds + 1e-9 && -dv2 <= 2.0 * d * ds + 1e-9,
                "acceleration bound broken at {} m",
                s[i]
            );
        }
    }
    let at_stop = s.iter().position(|&p| p == 600.0).unwrap();
    assert_eq!(v[at_stop], 0.0);
    // Speed reaches the 20 m/s limit on the long stretch, and time is at least length / max limit.
    assert!(v.iter().cloned().fold(0.0, f64::max) > 19.99);
    assert!(env.driving_time_s() > 1000.0 / 20.0);
    assert_eq!(env.travel_time_s(), env.driving_time_s() + 5.0);
    assert!(r.limit_envelope(0.0, a, d).is_err());
    assert!(r.limit_envelope(5.0, f64::NAN, d).is_err());
}

#[test]
fn the_envelope_time_matches_the_closed_form_for_a_single_segment() {
    // 0 → 10 m/s at 1 m/s² (50 m, 10 s), cruise 900 m (90 s), 10 → 0 at 1 m/s² (50 m, 10 s).
    let r = Route::from_yaml_str(
        "name: t\nlength_m: 1000\nspeed_limits: [{from_m: 0, limit_mps: 10}]\n",
        "t",
    )
    .unwrap();
    let t = r.limit_envelope(1.0, 1.0, 1.0).unwrap().driving_time_s();
    assert!((t - 110.0).abs() < 0.05, "{t}");
}

#[test]
fn the_shipped_route_19_has_the_thesis_distance_limits_stops_and_travel_time() {
    let r = shipped("route19.yaml");
    assert!(
        (8_600.0..=8_900.0).contains(&r.length_m),
        "length {} m",
        r.length_m
    );
    let limits_mph: Vec<i64> = r
        .speed_limits
        .iter()
        .map(|s| (s.limit_mps / MPS_PER_MPH).round() as i64)
        .collect();
    for mph in [25, 35, 45, 55] {
        assert!(
            limits_mph.contains(&mph),
            "Fig. 2.13a spread: {mph} mph missing from {limits_mph:?}"
        );
    }
    let n = r.interior_stops().len();
    assert!((8..=12).contains(&n), "{n} stops");
    assert!(
        r.stops.iter().any(|s| s.kind == StopKind::StopSign)
            && r.stops.iter().any(|s| s.kind == StopKind::TrafficLight)
    );
    let env = r.limit_envelope(2.0, 1.5, 1.5).unwrap();
    let t = env.travel_time_s();
    eprintln!("Route 19: {:.0} m, {n} stops, limits {limits_mph:?} mph, {t:.0} s at the limits (1.5 m/s²)", r.length_m);
    assert!(
        (550.0..=650.0).contains(&t),
        "driving Route 19 at the limits takes {t:.0} s; the thesis's DP takes 582-643 s"
    );
}

#[test]
fn the_shipped_short_and_highway_routes_are_what_their_names_say() {
    let short = shipped("short-urban.yaml");
    assert!((1_300.0..=1_700.0).contains(&short.length_m));
    assert_eq!(short.interior_stops().len(), 2);
    assert!(short
        .speed_limits
        .iter()
        .all(|s| s.limit_mps <= 35.0 * MPS_PER_MPH + 1e-9));
    let hwy = shipped("mixed-highway.yaml");
    assert!((14_000.0..=16_000.0).contains(&hwy.length_m));
    assert!(hwy
        .speed_limits
        .iter()
        .any(|s| (s.limit_mps - 65.0 * MPS_PER_MPH).abs() < 1e-9));
    assert!(hwy.interior_stops().len() <= 5);
    assert!(hwy.grade.iter().any(|g| g.grade_rad != 0.0));
    for r in [short, hwy] {
        let t = r.limit_envelope(2.0, 1.5, 1.5).unwrap().driving_time_s();
        eprintln!(
            "{}: {:.0} m, {} stops, {t:.0} s driving at the limits",
            r.name,
            r.length_m,
            r.interior_stops().len()
        );
        assert!(
            t > r.length_m / MAX_SPEED_LIMIT_MPS && t.is_finite(),
            "{}: {t}",
            r.name
        );
    }
}
