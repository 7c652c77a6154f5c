//! Tests of the chapter-3 studies on the 1.5 km short-urban route and the thesis grid (each
//! solve about 0.2 s): the γ trade-off, optimality against the simulated baseline, the γ bisection.

use super::*;
use crate::problem::GridSpec;
use crate::vehicle::Vehicle;
use crate::Course;
use crate::{CostOptions, Scenario};

fn short_urban() -> Route {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../campaigns/routes/short-urban.yaml");
    Route::from_file(&path).expect("campaigns/routes/short-urban.yaml is valid")
}

/// The thesis grid: on this 1.5 km route a solve takes about 0.2 s. (A much coarser grid — 2.5 %
/// SoC, 0.6 m/s², 8 engine powers — is not optimal enough to beat the baseline in CS: its
/// discretisation loses more than the baseline's driving does.)
fn problem(route: &Route) -> Problem {
    let course = Course::from_route(route, 10.0).expect("course");
    Scenario::new(
        Vehicle::pacifica_hybrid(),
        GridSpec::thesis(),
        &CostOptions::new(0.5),
    )
    .expect("scenario")
    .problem(course)
}

#[test]
fn a_gamma_sweep_trades_travel_time_for_energy() {
    let route = short_urban();
    let template = problem(&route);
    for soc0 in [0.26, 0.70] {
        let points = gamma_sweep(&template, soc0, &[0.1, 0.3, 0.5, 0.7, 0.9]).unwrap();
        // The weighted-sum optimum's time cannot fall and its equivalent energy cannot rise with γ;
        // the DP's forward pass at continuous states adds an interpolation error, allowed here as
        // 0.5 % of the travel time and of the total energy.
        for w in points.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            assert!(
                b.travel_time_s >= a.travel_time_s * (1.0 - 0.005),
                "SoC0 {soc0}: time fell from {:.1} s at γ {} to {:.1} s at γ {}",
                a.travel_time_s,
                a.gamma,
                b.travel_time_s,
                b.gamma
            );
            assert!(
                b.total_mj <= a.total_mj * (1.0 + 0.005),
                "SoC0 {soc0}: energy rose from {:.3} MJ at γ {} to {:.3} MJ at γ {}",
                a.total_mj,
                a.gamma,
                b.total_mj,
                b.gamma
            );
        }
        // On a 130-150 s trip: at least 10 % more time for at least 10 % less energy.
        let (first, last) = (points.first().unwrap(), points.last().unwrap());
        assert!(
            last.travel_time_s - first.travel_time_s > 15.0,
            "SoC0 {soc0}: γ 0.1 → 0.9 only moved the time from {:.1} s to {:.1} s",
            first.travel_time_s,
            last.travel_time_s
        );
        assert!(
            last.total_mj < 0.9 * first.total_mj,
            "SoC0 {soc0}: γ 0.1 → 0.9 only moved the energy from {:.3} MJ to {:.3} MJ",
            first.total_mj,
            last.total_mj
        );
    }
}

#[test]
fn the_baseline_cost_counts_time_and_equivalent_fuel_of_every_step() {
    let route = short_urban();
    let template = problem(&route);
    let run = baseline_drive(
        &template,
        &route,
        0.5,
        DriverStyle::Normal,
        DEFAULT_BASELINE_DT_S,
    )
    .unwrap();
    // γ = 0: J is the time alone.
    let time_only = with_gamma(&template, 0.0).unwrap();
    assert!(
        (baseline_cost(&time_only, &run, TimeBasis::Total) - run.metrics.travel_time_s).abs()
            < 1e-9
    );
    assert!(
        (baseline_cost(&time_only, &run, TimeBasis::Moving) - moving_time_s(&run)).abs() < 1e-9
    );
    // The driver stands at the two interior stops and at the end, so moving time is shorter.
    assert!(moving_time_s(&run) < run.metrics.travel_time_s - 10.0);
    // γ = 1: J is the equivalent fuel over ṁ_norm.
    let energy_only = with_gamma(&template, 1.0).unwrap();
    let eq_g = run.metrics.fuel_g + run.metrics.battery_j / template.vehicle.engine.fuel_lhv_jpg;
    let expected = eq_g / template.cost.fuel_norm_gps;
    assert!(
        (baseline_cost(&energy_only, &run, TimeBasis::Total) - expected).abs()
            < 1e-9 * expected.abs().max(1.0)
    );
}

#[test]
fn the_optimum_never_costs_more_than_the_baseline_controller() {
    let route = short_urban();
    let template = problem(&route);
    for soc0 in [0.26, 0.70] {
        let run = baseline_drive(
            &template,
            &route,
            soc0,
            DriverStyle::Normal,
            DEFAULT_BASELINE_DT_S,
        )
        .unwrap();
        for gamma in [0.3, 0.7] {
            let problem = with_gamma(&template, gamma).unwrap();
            let trajectory = solve_at(&template, soc0, gamma).unwrap();
            for basis in [TimeBasis::Moving, TimeBasis::Total] {
                let j_baseline = baseline_cost(&problem, &run, basis);
                assert!(trajectory.cost <= j_baseline, "SoC0 {soc0}, γ {gamma}, {}: DP J {:.3} s above the baseline's {j_baseline:.3} s", basis.name(), trajectory.cost);
            }
        }
    }
}

#[test]
fn the_bisection_finds_the_gamma_of_a_target_travel_time() {
    let route = short_urban();
    let template = problem(&route);
    let soc0 = 0.35;
    let slow = pareto_point(
        &template,
        soc0,
        0.8,
        &solve_at(&template, soc0, 0.8).unwrap(),
    );
    let fast = pareto_point(
        &template,
        soc0,
        0.2,
        &solve_at(&template, soc0, 0.2).unwrap(),
    );
    let target_s = 0.5 * (slow.travel_time_s + fast.travel_time_s);
    let m = gamma_for_travel_time(&template, soc0, target_s, 1.0).unwrap();
    assert_eq!(
        m.reach,
        Reach::Matched,
        "ended at γ {} with {:.2} s for {target_s:.2} s",
        m.gamma,
        m.travel_time_s
    );
    assert!((m.travel_time_s - target_s).abs() <= 1.0);
    assert!(m.gamma > 0.2 && m.gamma < 0.8, "γ {}", m.gamma);
    assert!(
        (m.trajectory
            .totals(template.vehicle.engine.fuel_lhv_jpg)
            .travel_time_s
            - m.travel_time_s)
            .abs()
            < 1e-9
    );
    // Out of reach: clamped and said so.
    let too_fast = gamma_for_travel_time(&template, soc0, 10.0, 1.0).unwrap();
    assert_eq!(
        (too_fast.reach, too_fast.gamma, too_fast.solves),
        (Reach::ClampedFastest, 0.0, 1)
    );
}

#[test]
fn the_comparison_matches_the_baseline_time_and_beats_its_cost() {
    let route = short_urban();
    let template = problem(&route);
    let c = compare_with_baseline(
        &template,
        &route,
        0.26,
        &CompareSettings::new(DriverStyle::Normal),
    )
    .unwrap();
    assert_eq!(c.reach, Reach::Matched);
    assert!(
        c.travel_time_miss_s.abs() <= 1.0
            && (c.dp.travel_time_s - c.baseline.moving_time_s).abs() <= 1.0,
        "{c:?}"
    );
    assert!(
        c.dp_cost <= c.baseline_cost,
        "DP J {} above the baseline's {}",
        c.dp_cost,
        c.baseline_cost
    );
    assert!(
        c.savings.total_pct.is_some_and(|p| p < 0.0),
        "{:?}",
        c.savings
    );
}
