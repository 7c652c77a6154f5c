use super::charging::day_points;
use super::*;
use crate::protocol::campaign::LocationKind;

/// A small week with Table 4.1's shape (seven days, 36 trips, the same places) whose routes are
/// short synthetic ones (`len_m` each, one stop in the middle), so that tests solve fast.
fn table_4_1_manifest() -> String {
    let days: [(&str, bool, &[(&str, &str, &str)]); 7] = [
        (
            "Monday",
            false,
            &[
                ("H2W", "work", "work"),
                ("W2H", "home", "home"),
                ("H2Gym", "gym", "other"),
                ("Gym2H", "home", "home"),
            ],
        ),
        (
            "Tuesday",
            false,
            &[
                ("H2W", "work", "work"),
                ("W2L", "lunch", "other"),
                ("L2W", "work", "work"),
                ("W2H", "home", "home"),
                ("H2Gym", "gym", "other"),
                ("Gym2H", "home", "home"),
            ],
        ),
        (
            "Wednesday",
            false,
            &[
                ("H2W", "work", "work"),
                ("W2PT", "physical therapy", "other"),
                ("PT2W", "work", "work"),
                ("W2H", "home", "home"),
            ],
        ),
        (
            "Thursday",
            false,
            &[
                ("H2W", "work", "work"),
                ("W2L", "lunch", "other"),
                ("L2W", "work", "work"),
                ("W2H", "home", "home"),
                ("H2Ph", "pharmacy", "other"),
                ("Ph2H", "home", "home"),
            ],
        ),
        (
            "Friday",
            false,
            &[
                ("H2W", "work", "work"),
                ("W2L", "lunch", "other"),
                ("L2W", "work", "work"),
                ("W2H", "home", "home"),
                ("H2Gym", "gym", "other"),
                ("Gym2H", "home", "home"),
            ],
        ),
        (
            "Saturday",
            true,
            &[
                ("H2Park", "park", "public"),
                ("Park2H", "home", "home"),
                ("H2HW", "hardware store", "public"),
                ("HW2H", "home", "home"),
                ("H2Gym", "gym", "other"),
                ("Gym2H", "home", "home"),
            ],
        ),
        (
            "Sunday",
            true,
            &[
                ("H2Gr", "grocery store", "public"),
                ("Gr2H", "home", "home"),
                ("H2E", "event", "public"),
                ("E2H", "home", "home"),
            ],
        ),
    ];
    let mut m = String::from("name: test week\ndays:\n");
    let mut n = 0;
    for (name, weekend, trips) in days {
        m.push_str(&format!(
            "  - name: {name}\n    weekend: {weekend}\n    trips:\n"
        ));
        for (label, to, kind) in trips {
            n += 1;
            m.push_str(&format!(
                "      - {{label: {label}{n}, route: r{n}.yaml, to: {to}, to_kind: {kind}}}\n"
            ));
        }
    }
    m
}

/// Route r{n}: `len_m` long with a stop halfway, limit alternating 12/15 m/s.
fn route_text(name: &str, len_m: f64) -> String {
    let n: usize = name
        .trim_start_matches('r')
        .trim_end_matches(".yaml")
        .parse()
        .unwrap_or(1);
    let limit = if n % 2 == 0 { 12 } else { 15 };
    format!(
        "name: {name}\nlength_m: {len_m}\nspeed_limits:\n  - {{from_m: 0, limit_mps: {limit}}}\nstops:\n  - {{at_m: {}, kind: traffic_light}}\n",
        (len_m / 2.0).round()
    )
}

fn test_week(len_m: f64) -> Week {
    Week::from_manifest(&table_4_1_manifest(), "test", &|name| {
        Ok(route_text(name, len_m))
    })
    .expect("the test week is valid")
}

#[test]
fn the_table_4_1_week_has_36_routes_and_16_charge_points_on_14_daily_slots() {
    let week = test_week(300.0);
    assert_eq!(week.routes.len(), 36);
    let points = day_points(&week);
    // Monday: work after route 1 (H2W1), home after route 4.
    assert_eq!(points[0].work, Some(0));
    assert_eq!(points[0].home, Some(3));
    // Tuesday: the last arrival at work is L2W (route 7), home after route 10.
    assert_eq!(points[1].work, Some(6));
    assert_eq!(points[1].home, Some(9));
    // Saturday: park (route 27) or hardware store (route 29).
    assert_eq!(points[5].public, vec![26, 28]);
    assert_eq!(points[5].work, None);
    let distinct: usize = points
        .iter()
        .map(|p| usize::from(p.home.is_some()) + usize::from(p.work.is_some()) + p.public.len())
        .sum();
    assert_eq!(distinct, 16);
}

fn charging(
    seed: u64,
    realistic: Option<[usize; 2]>,
    per: usize,
    extended: Option<([usize; 2], usize)>,
) -> crate::protocol::campaign::ChargingFile {
    use crate::protocol::campaign::{ChargingFile, ExtendedFile, ProbabilitiesFile, RealisticFile};
    ChargingFile {
        seed,
        realistic: realistic.map(|frequencies| RealisticFile {
            frequencies,
            variations_per_frequency: per,
            probabilities: ProbabilitiesFile::default(),
        }),
        extended: extended.map(|(frequencies, variations)| ExtendedFile {
            frequencies,
            variations,
        }),
    }
}

#[test]
fn algorithm_4_1_gives_exactly_n_charges_at_most_two_a_day_and_two_means_one_at_home() {
    let week = test_week(300.0);
    let points = day_points(&week);
    let v = charging::variations(&charging(7, Some([1, 11]), 200, None), &week, "t").unwrap();
    assert_eq!(v.len(), 11 * 200);
    for var in &v {
        assert_eq!(var.charges.len(), var.frequency, "{var:?}");
        for (d, day) in week.days.iter().enumerate() {
            let today: Vec<usize> = var
                .charges
                .iter()
                .copied()
                .filter(|c| (day.first..day.first + day.count).contains(c))
                .collect();
            assert!(today.len() <= 2);
            let p = &points[d];
            for c in &today {
                let allowed = Some(*c) == p.home
                    || (!day.weekend && Some(*c) == p.work)
                    || (day.weekend && p.public.contains(c));
                assert!(allowed, "charge after route {c} on {}", day.name);
            }
            if today.len() == 2 {
                assert!(today.contains(&p.home.unwrap()));
            }
        }
    }
}

#[test]
fn single_daily_charges_follow_table_4_2_and_public_places_are_equally_likely() {
    let week = test_week(300.0);
    let points = day_points(&week);
    // n_ch = 1: one day, one location; over many draws home's share matches p_home.
    let v = charging::variations(&charging(11, Some([1, 1]), 10_000, None), &week, "t").unwrap();
    let (mut weekday, mut weekday_home, mut weekend, mut weekend_home) = (0, 0, 0, 0);
    let (mut park, mut hardware) = (0, 0);
    for var in &v {
        let c = var.charges[0];
        let d = week.routes[c].day;
        let home = Some(c) == points[d].home;
        if week.days[d].weekend {
            weekend += 1;
            weekend_home += usize::from(home);
            park += usize::from(c == 26);
            hardware += usize::from(c == 28);
        } else {
            weekday += 1;
            weekday_home += usize::from(home);
        }
    }
    // Days are equally likely: 5/7 of the draws fall on weekdays.
    let share = weekday as f64 / v.len() as f64;
    assert!((share - 5.0 / 7.0).abs() < 0.015, "{share}");
    let p_home_weekday = weekday_home as f64 / weekday as f64;
    let p_home_weekend = weekend_home as f64 / weekend as f64;
    assert!((p_home_weekday - 0.53).abs() < 0.02, "{p_home_weekday}");
    assert!((p_home_weekend - 0.83).abs() < 0.03, "{p_home_weekend}");
    let ratio = park as f64 / hardware as f64;
    assert!((ratio - 1.0).abs() < 0.3, "park {park} hardware {hardware}");
}

#[test]
fn variations_are_reproducible_and_independent_of_the_other_frequencies() {
    let week = test_week(300.0);
    let a = charging::variations(
        &charging(3, Some([1, 11]), 5, Some(([12, 36], 60))),
        &week,
        "t",
    )
    .unwrap();
    let b = charging::variations(
        &charging(3, Some([4, 4]), 5, Some(([20, 20], 1))),
        &week,
        "t",
    )
    .unwrap();
    let again = charging::variations(
        &charging(3, Some([1, 11]), 5, Some(([12, 36], 60))),
        &week,
        "t",
    )
    .unwrap();
    assert_eq!(a, again);
    let find = |v: &[ChargeVariation], kind, f, i| {
        v.iter()
            .find(|x| x.kind == kind && x.frequency == f && x.index == i)
            .cloned()
            .unwrap()
    };
    assert_eq!(
        find(&a, VariationKind::Realistic, 4, 2),
        find(&b, VariationKind::Realistic, 4, 2)
    );
    assert_eq!(
        find(&a, VariationKind::Extended, 20, 0),
        find(&b, VariationKind::Extended, 20, 0)
    );
    let other_seed =
        charging::variations(&charging(4, Some([1, 11]), 5, None), &week, "t").unwrap();
    assert_ne!(a[..55], other_seed[..]);
    // 60 over 25 frequencies: the first ten (12-21) get three, the rest two.
    let count = |f| {
        a.iter()
            .filter(|x| x.kind == VariationKind::Extended && x.frequency == f)
            .count()
    };
    assert_eq!((count(12), count(21), count(22), count(36)), (3, 3, 2, 2));
}

#[test]
fn extended_placement_is_uniform_over_the_route_ends() {
    let week = test_week(300.0);
    let v =
        charging::variations(&charging(5, None, 1, Some(([3, 3], 12_000))), &week, "t").unwrap();
    let mut hits = [0usize; 36];
    for var in &v {
        assert_eq!(var.charges.len(), 3);
        assert!(var.charges.windows(2).all(|w| w[0] < w[1]));
        for &c in &var.charges {
            hits[c] += 1;
        }
    }
    let expected = 12_000.0 * 3.0 / 36.0;
    for (r, h) in hits.iter().enumerate() {
        assert!(
            (*h as f64 - expected).abs() < 0.12 * expected,
            "route end {r}: {h}"
        );
    }
}

#[test]
fn regions_run_from_the_week_start_through_each_charge_to_the_end() {
    let v = ChargeVariation {
        kind: VariationKind::Realistic,
        frequency: 3,
        index: 0,
        charges: vec![0, 9, 35],
        n_routes: 36,
    };
    assert_eq!(v.regions(), vec![(0, 1), (1, 10), (10, 36)]);
}

#[test]
fn the_sample_charges_at_work_on_monday_and_at_home_on_tuesday_over_three_days() {
    let week = test_week(300.0);
    let s = charging::sample(&week).unwrap();
    assert_eq!(s.charges, vec![0, 9]);
    assert_eq!(s.n_routes, 14);
    assert_eq!(s.regions(), vec![(0, 1), (1, 10), (10, 14)]);
    let _ = LocationKind::Home;
}
