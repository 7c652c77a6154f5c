use super::charging::day_points;
use super::*;
use crate::protocol::campaign::LocationKind;
use std::path::Path;

/// A small week with Table 4.1's shape (seven days, 36 trips, the same places) whose routes are
/// short synthetic ones (`len_m` each, one stop in the middle), so that tests solve fast.
/// (label, destination, charging kind) of one trip.
type Trip = (&'static str, &'static str, &'static str);

fn table_4_1_manifest() -> String {
    let days: [(&str, bool, &[Trip]); 7] = [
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
    let limit = if n.is_multiple_of(2) { 12 } else { 15 };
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

/// A small campaign on the first three days of the test week (14 routes of `len_m`), a coarse
/// grid and a low full SoC, so that regions deplete the battery and use the engine.
fn small_campaign(len_m: f64, modes: &str, extra: &str) -> Campaign {
    let text = format!(
        "name: small\n\
         grid:\n  ds_m: 25\n  soc: {{min_percent: 20, max_percent: 40, step_percent: 1}}\n  speed: {{min_mps: 0, max_mps: 16, step_mps: 2}}\n  accel: {{min_mps2: -2, max_mps2: 2, step_mps2: 0.5}}\n  engine_power: {{max_kw: 60, points: 5}}\n\
         gamma: 0.3\nsoc_full_percent: 31\nsoc_terminal_percent: 26\n\
         week: {{routes: test, days: 3}}\n\
         charging:\n  seed: 9\n  realistic: {{frequencies: [1, 4], variations_per_frequency: 3}}\n  extended: {{frequencies: [5, 9], variations: 5}}\n\
         modes: {modes}\n{extra}"
    );
    let f: CampaignFile = serde_saphyr::from_str(&text).expect("valid test campaign");
    let week = test_week(len_m).first_days(3);
    Campaign::with_week(f, week, "small.yaml", Path::new(".")).expect("valid test campaign")
}

fn run_all(c: &Campaign) -> Vec<(JobSpec, JobResult)> {
    c.plan()
        .into_iter()
        .map(|j| {
            let r = execute(c, &j).expect("feasible");
            (j, r)
        })
        .collect()
}

#[test]
fn each_region_is_answered_by_exactly_one_job_and_grouped_jobs_share_one_end() {
    let c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let jobs = c.plan();
    let need = c.regions_needed();
    for mode in [Mode::Grouped, Mode::RouteByRoute] {
        let mut seen = std::collections::BTreeSet::new();
        for j in jobs.iter().filter(|j| j.mode == mode) {
            for r in &j.regions {
                assert!(seen.insert((r.start, r.end)), "{mode:?} {r:?} twice");
            }
        }
        assert_eq!(seen.len(), need.len());
    }
    let route_by_route = jobs.iter().filter(|j| j.mode == Mode::RouteByRoute).count();
    assert_eq!(route_by_route, 1);
    assert!(jobs
        .windows(2)
        .all(|w| w[0].backward_stages >= w[1].backward_stages));
    // The plan is deterministic.
    assert_eq!(
        jobs,
        small_campaign(1200.0, "[route_by_route, grouped]", "").plan()
    );
}

#[test]
fn a_split_plan_answers_every_region_once_within_the_cap_unless_one_region_exceeds_it() {
    let whole = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let split = small_campaign(1200.0, "[route_by_route, grouped]", "max_job_percent: 12\n");
    let (whole_jobs, split_jobs) = (whole.plan(), split.plan());
    let total: u64 = whole_jobs.iter().map(JobSpec::work).sum();
    let cap = (total as f64 * 0.12) as u64;
    assert!(
        whole_jobs.iter().any(|j| j.work() > cap),
        "the test must need a split"
    );
    assert!(split_jobs.len() > whole_jobs.len());
    // The same regions with the same keys, each in exactly one job. (Keys hash content, and
    // the test week's routes are alike, so the position names a region here.)
    let regions = |jobs: &[JobSpec]| {
        let mut keys: Vec<(Mode, usize, usize, String)> = jobs
            .iter()
            .flat_map(|j| {
                j.regions
                    .iter()
                    .map(move |r| (j.mode, r.start, r.end, r.key.clone()))
            })
            .collect();
        keys.sort();
        keys
    };
    let split_regions = regions(&split_jobs);
    assert_eq!(split_regions, regions(&whole_jobs));
    assert!(split_regions.windows(2).all(|w| w[0] != w[1]));
    for j in &split_jobs {
        let starts: std::collections::BTreeSet<usize> = j.regions.iter().map(|r| r.start).collect();
        // Over the cap only as one unit: a grouped region, or one route-by-route chain.
        let one_unit = match j.mode {
            Mode::Grouped => j.regions.len() == 1,
            Mode::RouteByRoute => starts.len() == 1,
        };
        assert!(
            j.work() <= cap || one_unit,
            "{} work {} > cap {cap}",
            j.key,
            j.work()
        );
        if j.mode == Mode::Grouped {
            assert!(j.regions.windows(2).all(|w| w[0].end == w[1].end));
        }
    }
    // A chain is never cut: all regions of one route-by-route start share a job.
    let mut chain_job = std::collections::BTreeMap::new();
    for j in split_jobs.iter().filter(|j| j.mode == Mode::RouteByRoute) {
        for r in &j.regions {
            assert_eq!(*chain_job.entry(r.start).or_insert(&j.key), &j.key);
        }
    }
    // Splitting costs recomputed backward stages, never fewer.
    let backward = |jobs: &[JobSpec]| jobs.iter().map(|j| j.backward_stages).sum::<u64>();
    assert!(backward(&split_jobs) > backward(&whole_jobs));
    assert_eq!(split_jobs, split.plan(), "the plan is deterministic");
}

#[test]
fn a_split_plan_gives_every_region_the_same_result_bit_for_bit() {
    let whole = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let split = small_campaign(1200.0, "[route_by_route, grouped]", "max_job_percent: 12\n");
    let by_key = |c: &Campaign| -> std::collections::BTreeMap<String, String> {
        run_all(c)
            .into_iter()
            .flat_map(|(_, r)| r.regions)
            .map(|r| {
                (
                    r.key.clone(),
                    serde_json::to_string(&r).expect("serialises"),
                )
            })
            .collect()
    };
    let (a, b) = (by_key(&whole), by_key(&split));
    assert!(a.len() >= 10, "{} regions", a.len());
    assert_eq!(a, b);
    // And the assembled outputs are the same files.
    let out = |c: &Campaign, name: &str| {
        let dir = std::env::temp_dir().join(format!("phevlab-split-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let outputs = c
            .run_in_process(&c.plan(), &[], 2, |_, _| Ok::<(), CampaignError>(()))
            .expect("runs");
        outputs.write(&dir).expect("writes");
        dir
    };
    let (da, db) = (out(&whole, "whole"), out(&split, "split"));
    for file in ["variations.csv", "regions.csv"] {
        assert_eq!(
            std::fs::read(da.join(file)).expect("written"),
            std::fs::read(db.join(file)).expect("written"),
            "{file}"
        );
    }
    let _ = std::fs::remove_dir_all(&da);
    let _ = std::fs::remove_dir_all(&db);
}

#[test]
fn region_rows_name_the_variations_own_routes_whatever_order_shared_results_arrive_in() {
    // The test week drives alike routes, so regions at different positions share a key and a
    // result; the rows must still name each variation's own routes, in any arrival order.
    let c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let results = run_all(&c);
    let mut reversed = results.clone();
    reversed.reverse();
    let (a, b) = (
        c.assemble(&results).expect("assembles"),
        c.assemble(&reversed).expect("assembles"),
    );
    let rows = |o: &Outputs| -> Vec<(usize, usize, String, usize, String, String)> {
        o.regions
            .iter()
            .map(|r| {
                (
                    r.frequency,
                    r.variation,
                    r.mode.as_str().to_owned(),
                    r.region,
                    r.first_route.clone(),
                    r.last_route.clone(),
                )
            })
            .collect()
    };
    assert_eq!(rows(&a), rows(&b));
    let shared_keys = {
        let mut keys: Vec<&str> = results
            .iter()
            .flat_map(|(_, r)| r.regions.iter().map(|x| x.key.as_str()))
            .collect();
        let n = keys.len();
        keys.sort_unstable();
        keys.dedup();
        keys.len() < n
    };
    assert!(shared_keys, "the test needs regions that share a result");
    for v in c.variations.iter() {
        let spans = v.regions();
        for row in a
            .regions
            .iter()
            .filter(|r| r.frequency == v.frequency && r.variation == v.index)
        {
            let (start, end) = spans[row.region];
            assert_eq!(row.first_route, c.week.routes[start].label, "{row:?}");
            assert_eq!(row.last_route, c.week.routes[end - 1].label, "{row:?}");
        }
    }
}

#[test]
fn max_job_percent_outside_its_range_is_refused_with_the_range() {
    for bad in ["0", "-3", "150", ".nan"] {
        check_invalid(
            &format!(
                "max_job_percent: {bad}\ncharging: {{seed: 1, extended: {{frequencies: [1, 2], variations: 2}}}}\n"
            ),
            "max_job_percent",
            "(0, 100] %",
        );
    }
}

/// A plain solve of one region: grouped = one problem over its routes from the full SoC;
/// route by route = each route solved on its own from the previous route's end.
fn plain(c: &Campaign, mode: Mode, s: usize, e: usize) -> (f64, f64, f64, f64, f64, f64) {
    use crate::dp::{solve, Storage};
    let solve_slice = |a: usize, b: usize, soc0: f64| {
        let p = c.scenario.problem(c.course.slice(c.joins[a], c.joins[b]));
        solve(&p, soc0, Storage::All).unwrap().1
    };
    let lhv = c.scenario.vehicle().engine.fuel_lhv_jpg;
    let trajectories = match mode {
        Mode::Grouped => vec![solve_slice(s, e, c.soc_full)],
        Mode::RouteByRoute => {
            let mut soc = c.soc_full;
            (s..e)
                .map(|r| {
                    let t = solve_slice(r, r + 1, soc);
                    soc = t.points.last().unwrap().soc;
                    t
                })
                .collect()
        }
    };
    let (mut fuel, mut batt, mut time, mut cost) = (0.0, 0.0, 0.0, 0.0);
    for t in &trajectories {
        for p in &t.points {
            fuel += p.fuel_gps * p.dt_s;
            batt += p.p_batt_w * p.dt_s;
            time += p.dt_s;
            cost += p.stage_cost;
        }
    }
    let soc_end = trajectories.last().unwrap().points.last().unwrap().soc;
    (fuel * lhv + batt, fuel, batt / 3.6e6, time, cost, soc_end)
}

#[test]
fn results_with_reuse_equal_a_plain_per_region_solve_bit_for_bit() {
    let c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let results = run_all(&c);
    let mut checked = 0;
    for (job, result) in &results {
        for r in &result.regions {
            let (energy, fuel, batt, time, cost, soc_end) = plain(&c, job.mode, r.start, r.end);
            let ours = (
                r.energy_j,
                r.fuel_g,
                r.battery_kwh,
                r.travel_time_s,
                r.cost,
                r.soc_end,
            );
            // Sums in the same order over the same stage values: equal bit for bit, except that
            // route by route adds leg by leg; allow 1e-12 relative for that reordering.
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-9);
            assert!(
                close(ours.0, energy)
                    && close(ours.1, fuel)
                    && close(ours.2, batt)
                    && close(ours.3, time)
                    && close(ours.4, cost)
                    && ours.5 == soc_end,
                "{:?} {}..{}: reuse {ours:?}, plain {:?}",
                job.mode,
                r.start,
                r.end,
                (energy, fuel, batt, time, cost, soc_end)
            );
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked} regions");
    // Some region must use the engine, or the test would not exercise the trade-off.
    assert!(results
        .iter()
        .flat_map(|(_, r)| &r.regions)
        .any(|r| r.fuel_g > 1.0));
}

#[test]
fn the_grouped_cost_is_never_above_the_route_by_route_cost_of_the_same_week() {
    let c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let results = run_all(&c);
    let by_key: std::collections::HashMap<&str, &RegionResult> = results
        .iter()
        .flat_map(|(_, r)| &r.regions)
        .map(|r| (r.key.as_str(), r))
        .collect();
    let (mut compared, mut strictly) = (0, 0);
    for v in &c.variations {
        let week = |mode: Mode| -> Vec<&RegionResult> {
            v.regions()
                .into_iter()
                .map(|(s, e)| by_key[c.region_key(mode, s, e, false).as_str()])
                .collect()
        };
        let (g, r) = (week(Mode::Grouped), week(Mode::RouteByRoute));
        let j_g: f64 = g.iter().map(|x| x.cost).sum();
        let j_r: f64 = r.iter().map(|x| x.cost).sum();
        // Route by route is a feasible plan of the grouped problem, so the grouped optimum J* is
        // not above it. The grouped plan is within its certified gap |J − V| of J* (V: the
        // backward value at the start; the DP's interpolation error), so J_g ≤ J_r + gap.
        let gap: f64 = g.iter().map(|x| (x.cost - x.backward_value).abs()).sum();
        assert!(
            j_g <= j_r + gap,
            "{} charges #{}: grouped J {j_g} > route by route J {j_r} + certified gap {gap}",
            v.frequency,
            v.index
        );
        compared += 1;
        strictly += usize::from(j_g < j_r);
    }
    assert!(compared >= 15);
    // The look-ahead pays off in most weeks.
    assert!(
        2 * strictly > compared,
        "grouped better in only {strictly} of {compared} weeks"
    );
}

#[test]
fn assembled_outputs_cover_every_variation_and_mode_and_write_their_files() {
    let c = small_campaign(
        1200.0,
        "[route_by_route, grouped]",
        "outputs: {figures: true, sample: true}\n",
    );
    let results = run_all(&c);
    let out = c.assemble(&results).unwrap();
    assert_eq!(out.variations.len(), 2 * c.variations.len());
    assert!(!out.sample.is_empty());
    assert_eq!(out.sample.len(), 15, "14 routes and the total");
    // The utility factor is route by route's; grouped rows leave it blank.
    for row in &out.variations {
        match row.mode {
            Mode::RouteByRoute => assert!((0.0..=1.0).contains(&row.utility_factor), "{row:?}"),
            Mode::Grouped => assert!(row.utility_factor.is_nan(), "{row:?}"),
        }
    }
    for row in &out.regions {
        assert_eq!(
            row.utility_factor.is_nan(),
            row.mode == Mode::Grouped,
            "{row:?}"
        );
    }
    let w = &out.summary.work;
    assert!(w.backward_stages_solved < w.backward_stages_plain, "{w:?}");
    let dir = std::env::temp_dir().join(format!("phevlab-campaign-test-{}", std::process::id()));
    out.write(&dir).unwrap();
    for f in [
        "summary.json",
        "variations.csv",
        "regions.csv",
        "sample.csv",
        "figures/fig5_1_energy.svg",
        "figures/fig5_1_energy.png",
        "figures/fig4_4_sample.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let png = std::fs::read(dir.join("figures/fig5_1_energy.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
    // A missing result is named.
    let err = c.assemble(&results[1..]).unwrap_err().to_string();
    assert!(err.contains("no result for the"), "{err}");
}

/// Every cell of `summary` serialised, so NaN statistics (grouped utility factor) compare equal.
fn cells_json(cells: &[SummaryCell]) -> Vec<String> {
    cells
        .iter()
        .map(|c| serde_json::to_string(c).expect("cells serialise"))
        .collect()
}

#[test]
fn the_summary_so_far_gives_a_cell_once_its_weeks_are_solved_and_then_the_final_cell() {
    let c = small_campaign(
        1200.0,
        "[route_by_route, grouped]",
        "outputs: {figures: false, sample: true}\n",
    );
    let results = run_all(&c);
    let done = c.assemble(&results).unwrap();
    let final_cells = cells_json(&done.summary.cells);
    let all = c.summary_so_far(&results);
    assert!(all.complete && all.pending.is_empty(), "{:?}", all.pending);
    assert_eq!(cells_json(&all.cells), final_cells);
    let nothing = c.summary_so_far(&[]);
    assert!(!nothing.complete && nothing.cells.is_empty());
    assert_eq!(nothing.pending.len(), final_cells.len());
    assert!(nothing
        .pending
        .iter()
        .all(|p| p.weeks_known == 0 && p.weeks > 0));
    // With results arriving in plan order, every prefix gives only final cells, and cells only
    // ever fill in.
    let mut given = 0;
    for n in 0..=results.len() {
        let so_far = c.summary_so_far(&results[..n]);
        let cells = cells_json(&so_far.cells);
        assert!(
            cells.iter().all(|cell| final_cells.contains(cell)),
            "prefix {n}"
        );
        assert_eq!(
            cells.len() + so_far.pending.len(),
            final_cells.len(),
            "prefix {n}"
        );
        assert!(cells.len() >= given, "prefix {n}: a cell went away");
        given = cells.len();
        assert_eq!(so_far.complete, n == results.len(), "prefix {n}");
    }
}

#[test]
fn an_infeasible_route_is_named_with_the_reason() {
    // EV only (one engine-power point), and a terminal SoC the battery cannot keep.
    let text = "name: ev only\n\
        grid:\n  ds_m: 25\n  soc: {min_percent: 20, max_percent: 40, step_percent: 1}\n  speed: {min_mps: 0, max_mps: 16, step_mps: 2}\n  accel: {min_mps2: -2, max_mps2: 2, step_mps2: 0.5}\n  engine_power: {max_kw: 0, points: 1}\n\
        soc_full_percent: 27\nsoc_terminal_percent: 26.5\nweek: {routes: test, days: 1}\n\
        charging: {seed: 1, extended: {frequencies: [1, 1], variations: 1}}\nmodes: [route_by_route]\noutputs: {figures: false, sample: false}\n";
    let f: CampaignFile = serde_saphyr::from_str(text).unwrap();
    let c = Campaign::with_week(
        f,
        test_week(3000.0).first_days(1),
        "ev.yaml",
        Path::new("."),
    )
    .unwrap();
    let job = &c.plan()[0];
    let err = execute(&c, job).unwrap_err().to_string();
    assert!(err.starts_with("infeasible: route 1 (H2W1)"), "{err}");
}

fn check_invalid(yaml_tail: &str, field: &str, range: &str) {
    let text = format!("name: bad\nweek: {{routes: representative}}\n{yaml_tail}");
    let err = Campaign::from_yaml_str(&text, "bad.yaml")
        .unwrap_err()
        .to_string();
    assert!(err.contains(field) && err.contains(range), "{err}");
}

#[test]
fn bad_specs_are_refused_with_the_field_path_and_the_allowed_range() {
    check_invalid(
        "gamma: 1.5\ncharging: {seed: 1, extended: {frequencies: [1, 2], variations: 2}}\n",
        "gamma",
        "[0, 1]",
    );
    check_invalid(
        "charging: {seed: 1, realistic: {frequencies: [1, 15], variations_per_frequency: 2}}\n",
        "charging.realistic.frequencies[1]",
        "[1, 14]",
    );
    check_invalid(
        "charging: {seed: 1, extended: {frequencies: [1, 37], variations: 40}}\n",
        "charging.extended.frequencies[1]",
        "[1, 36]",
    );
    check_invalid(
        "charging: {seed: 1, realistic: {frequencies: [1, 6], variations_per_frequency: 2}, extended: {frequencies: [5, 12], variations: 8}}\n",
        "charging.extended.frequencies: [5, 12] overlaps charging.realistic.frequencies [1, 6] at 5-6 charges",
        "disjoint",
    );
    check_invalid(
        "charging: {seed: 1, realistic: {frequencies: [3, 4], variations_per_frequency: 2}, extended: {frequencies: [4, 4], variations: 1}}\n",
        "at 4-4 charges",
        "charging.realistic.frequencies [3, 4]",
    );
    check_invalid("soc_full_percent: 95\ncharging: {seed: 1, extended: {frequencies: [1, 2], variations: 2}}\n", "soc_full_percent", "90.00]");
    let text = "name: bad\nweek: {routes: representative, days: 8}\ncharging: {seed: 1}\n";
    let err = Campaign::from_yaml_str(text, "bad.yaml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("week.days") && err.contains("[1, 7]"), "{err}");
    // Unknown fields and malformed YAML: the line and column.
    let err = Campaign::from_yaml_str(
        "name: x\nweek: {routes: representative}\ncharging: {seed: 1}\ngama: 0.3\n",
        "bad.yaml",
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("gama") && err.contains("line 4"), "{err}");
    let err = Campaign::from_yaml_str("name: x\nweek: [\n", "bad.yaml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("line"), "{err}");
}

#[test]
fn the_first_days_of_a_week_share_result_keys_with_the_whole_week() {
    let text = "name: w\nweek: {routes: test}\ncharging: {seed: 1, extended: {frequencies: [2, 2], variations: 1}}\n";
    let f: CampaignFile = serde_saphyr::from_str(text).unwrap();
    let whole = Campaign::with_week(f.clone(), test_week(600.0), "w.yaml", Path::new(".")).unwrap();
    let part =
        Campaign::with_week(f, test_week(600.0).first_days(3), "w.yaml", Path::new(".")).unwrap();
    assert_eq!(part.joins[..], whole.joins[..15]);
    for (s, e) in [(0, 1), (1, 10), (10, 14), (0, 14)] {
        for mode in [Mode::Grouped, Mode::RouteByRoute] {
            assert_eq!(
                part.region_key(mode, s, e, false),
                whole.region_key(mode, s, e, false)
            );
        }
    }
    // Other content, other keys: a different γ.
    let text = "name: w\ngamma: 0.31\nweek: {routes: test}\ncharging: {seed: 1, extended: {frequencies: [2, 2], variations: 1}}\n";
    let f: CampaignFile = serde_saphyr::from_str(text).unwrap();
    let other = Campaign::with_week(f, test_week(600.0), "w.yaml", Path::new(".")).unwrap();
    assert_ne!(
        other.region_key(Mode::Grouped, 0, 1, false),
        whole.region_key(Mode::Grouped, 0, 1, false)
    );
}

/// What a one-day campaign gives on the vehicle file `vehicle_yaml` (written beside the spec and
/// read as a campaign reads it): the plan's shape (mode and routes of every region), its region
/// keys, and every region's numbers (the result without its key), in the order of the shape
/// (jobs of equal size are ordered by key, so the plan's own order may change with the keys).
struct OneDay {
    shape: Vec<(&'static str, usize, usize)>,
    keys: Vec<String>,
    numbers: Vec<String>,
}

fn one_day_on(vehicle_yaml: &str) -> OneDay {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("vehicle.yaml"), vehicle_yaml).unwrap();
    // Monday of the test week (four 1.5 km routes), two charges, a coarse grid and a low full
    // SoC, so that the battery reaches its floor and the engine runs.
    let text = "name: scalars\nvehicle: vehicle.yaml\n\
         grid:\n  ds_m: 25\n  soc: {min_percent: 20, max_percent: 40, step_percent: 1}\n  speed: {min_mps: 0, max_mps: 16, step_mps: 2}\n  accel: {min_mps2: -2, max_mps2: 2, step_mps2: 0.5}\n  engine_power: {max_kw: 60, points: 5}\n\
         gamma: 0.3\nsoc_full_percent: 31\nsoc_terminal_percent: 26\n\
         week: {routes: test, days: 1}\n\
         charging: {seed: 3, realistic: {frequencies: [2, 2], variations_per_frequency: 1}}\n\
         modes: [route_by_route, grouped]\n";
    let f: CampaignFile = serde_saphyr::from_str(text).unwrap();
    let spec = dir.path().join("scalars.yaml");
    let c = Campaign::with_week(
        f,
        test_week(1500.0).first_days(1),
        &spec.display().to_string(),
        dir.path(),
    )
    .unwrap();
    let mut rows = Vec::new();
    for (job, result) in run_all(&c) {
        for (spec, region) in job.regions.iter().zip(result.regions) {
            assert_eq!(
                spec.key,
                c.region_key(job.mode, spec.start, spec.end, spec.trace)
            );
            let numbers = serde_json::to_string(&RegionResult {
                key: String::new(),
                ..region
            })
            .unwrap();
            rows.push((
                (job.mode.as_str(), spec.start, spec.end),
                spec.key.clone(),
                numbers,
            ));
        }
    }
    rows.sort();
    OneDay {
        shape: rows.iter().map(|r| r.0).collect(),
        keys: rows.iter().map(|r| r.1.clone()).collect(),
        numbers: rows.into_iter().map(|r| r.2).collect(),
    }
}

#[test]
fn a_vehicle_scalar_moves_a_campaigns_numbers_exactly_when_it_moves_its_keys() {
    use crate::test_support::{vehicle_yaml_with, STAGE_MODEL_SCALARS};
    let base = one_day_on(crate::vehicle::PACIFICA_HYBRID_YAML);
    assert!(!base.keys.is_empty());
    // Every scalar the optimiser uses (the auxiliary power among them: campaigns had used a fixed
    // 600 W while keying on the file's value) moves both; the CD-CS controller's calibration,
    // which only the simulator uses, moves neither.
    let controller = [
        ("controller.cs_soc_target", 30.0),
        ("controller.cs_engine_on_power", 20.0),
    ];
    // Values the DP test uses that this small campaign does not reach (its SoC grid ends at
    // 40 %, its speeds at 16 m/s, its engine at 60 kW), moved to where it does.
    let reach = |path: &str, value: f64| match path {
        "battery.soc_max" => 33.0,
        "battery.v_max" => 336.0,
        "transmission.mesh_loss.model.max_wheel_speed" => 20.0,
        _ => value,
    };
    let mut wrong = Vec::new();
    for &(path, value) in STAGE_MODEL_SCALARS.iter().chain(&controller) {
        let value = reach(path, value);
        let edited = one_day_on(&vehicle_yaml_with(path, value));
        assert_eq!(edited.shape, base.shape, "{path}: the plan's shape moved");
        let keys_moved = edited.keys.iter().zip(&base.keys).all(|(e, b)| e != b);
        let keys_kept = edited.keys == base.keys;
        let numbers_moved = edited.numbers != base.numbers;
        let expected = !path.starts_with("controller.");
        // The optimum of this small campaign never runs the engine into enrichment (the DP
        // avoids it at these loads), so that loss cannot move its numbers; its keys must still
        // move (a cache miss, never a wrong hit).
        let numbers_expected = expected && path != "engine.fuel_map.willans.enrichment_loss";
        if keys_moved != expected || keys_kept == expected || numbers_moved != numbers_expected {
            wrong.push(format!(
                "{path} = {value}: keys moved {keys_moved} (all) / kept {keys_kept}, numbers moved {numbers_moved}"
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// `refine: N` gives each region the plan `phevlab solve --refine N` would: the band-refined
/// plan where it is cheaper. Grouped regions are single solves from the full SoC, so each must
/// equal `dp::refine::solve_refined` on its own problem; no region may cost more than the plain
/// campaign's, and the keys differ (a cache never mixes them).
#[test]
fn a_refined_campaign_reports_solves_refined_plans_and_keys_them_apart() {
    use crate::dp::{refine::solve_refined, Storage};
    let plain_c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    let fine_c = small_campaign(1200.0, "[route_by_route, grouped]", "refine: 4\n");
    let plain_results = run_all(&plain_c);
    let fine_results = run_all(&fine_c);
    let plain_cost: std::collections::HashMap<(Mode, usize, usize), f64> = plain_results
        .iter()
        .flat_map(|(_, r)| &r.regions)
        .map(|r| ((r.mode, r.start, r.end), r.cost))
        .collect();
    let (mut cheaper, mut grouped_checked) = (0, 0);
    for (job, result) in &fine_results {
        assert!(job.backward_stages > 0);
        for r in &result.regions {
            let plain = plain_cost[&(r.mode, r.start, r.end)];
            assert_ne!(r.key, plain_c.region_key(r.mode, r.start, r.end, false));
            if r.mode == Mode::Grouped {
                let p = fine_c.scenario.problem(
                    fine_c
                        .course
                        .slice(fine_c.joins[r.start], fine_c.joins[r.end]),
                );
                let s = solve_refined(&p, fine_c.soc_full, 4, Storage::All).unwrap();
                assert!(
                    (s.trajectory.cost - r.cost).abs() <= 1e-9 * r.cost.abs().max(1.0),
                    "grouped {}..{}: campaign {} vs solve --refine 4 {}",
                    r.start,
                    r.end,
                    r.cost,
                    s.trajectory.cost
                );
                grouped_checked += 1;
                assert!(r.cost <= plain + 1e-9 * plain.abs().max(1.0));
            }
            if r.cost < plain - 1e-9 * plain.abs().max(1.0) {
                cheaper += 1;
            }
        }
    }
    assert!(grouped_checked >= 5, "{grouped_checked} grouped regions");
    assert!(cheaper > 0, "refinement 4 found no cheaper plan anywhere");
}

#[test]
fn refine_outside_its_range_is_refused_with_the_range() {
    check_invalid(
        "refine: 0\ncharging: {seed: 1, extended: {frequencies: [1, 2], variations: 2}}\n",
        "refine",
        "[1, 20]",
    );
    check_invalid(
        "refine: 21\ncharging: {seed: 1, extended: {frequencies: [1, 2], variations: 2}}\n",
        "refine",
        "[1, 20]",
    );
}

#[test]
fn every_honest_result_passes_the_result_check_and_each_kind_of_lie_fails_it() {
    // Both modes, the sample's traced regions among them.
    let c = small_campaign(
        1200.0,
        "[route_by_route, grouped]",
        "outputs: {sample: true}\n",
    );
    let all = run_all(&c);
    assert!(all.iter().any(|(j, _)| j.regions.iter().any(|r| r.trace)));
    for (job, result) in &all {
        c.check_result(job, result)
            .unwrap_or_else(|e| panic!("job {}: {e}", job.key));
    }
    let (job, honest) = all
        .iter()
        .find(|(j, _)| j.regions.iter().any(|r| r.trace))
        .expect("a traced job");
    let traced = job.regions.iter().position(|r| r.trace).expect("traced");
    let lie = |f: &dyn Fn(&mut JobResult)| {
        let mut r = honest.clone();
        f(&mut r);
        c.check_result(job, &r).expect_err("a lie passed")
    };
    let said = [
        lie(&|r| r.regions[0].soc_end = 55.0),
        lie(&|r| r.regions[0].distance_m = -1.0),
        lie(&|r| r.regions[0].fuel_g = -1e300),
        lie(&|r| r.regions[0].cost = f64::NAN),
        lie(&|r| r.regions[0].legs[0].route += 1),
        lie(&|r| {
            let legs = r.regions[0].legs.clone();
            r.regions[0].legs = legs.iter().cycle().take(legs.len() * 50).cloned().collect();
        }),
        lie(&|r| r.regions[0].legs[0].fuel_g += 1.0),
        lie(&|r| r.regions[traced].trace.truncate(3)),
        lie(&|r| r.regions[traced].trace[1].soc = 2.0),
        lie(&|r| r.regions[0].cd_distance_m = r.regions[0].distance_m + 1.0),
        lie(&|r| r.regions[0].key = "x".into()),
        lie(&|r| r.key = "0".repeat(64)),
        lie(&|r| r.stats.wall_s = -1.0),
    ];
    for message in said {
        assert!(!message.is_empty());
    }
    let mut empty = job.clone();
    empty.regions.clear();
    assert!(c.check_job(&empty).is_err(), "a job without regions");
}

#[test]
fn a_job_estimates_its_memory_and_work_and_keeps_every_table_below_the_limit() {
    let c = small_campaign(1200.0, "[route_by_route, grouped]", "");
    for job in c.plan() {
        let needs = c.resources(&job);
        assert!(needs.work > 0 && needs.memory_bytes > 64 << 20, "{needs:?}");
        assert!(needs.memory_bytes < 1 << 30, "{needs:?}");
    }
}
