//! The refined plan is a cheaper-or-equal plan of the same problem; refinement 1 is the plain
//! solve; the gap check solves the same range on a finer step.

use super::*;
use crate::problem::GridSpec;
use crate::route::Route;
use crate::vehicle::Vehicle;
use crate::{CostOptions, Scenario};

fn problem(gamma: f64) -> Problem {
    let route = Route::from_yaml_str(
        "name: band\nlength_m: 900\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n  - {from_m: 400, limit_mph: 40}\nstops:\n  - {at_m: 400, kind: stop_sign}\n",
        "band",
    )
    .unwrap();
    let scenario = Scenario::new(
        Vehicle::pacifica_hybrid(),
        GridSpec::thesis(),
        &CostOptions::new(gamma),
    )
    .unwrap();
    scenario.problem(scenario.course(&route).unwrap())
}

#[test]
fn a_refined_plan_is_never_dearer_and_keeps_the_original_constraints() {
    let p = problem(0.5);
    let soc0 = 0.27;
    let plain = solve_refined(&p, soc0, 1, Storage::All).unwrap();
    assert!(!plain.refined);
    assert_eq!(plain.trajectory.cost, plain.coarse_cost);
    let refined = solve_refined(&p, soc0, 5, Storage::All).unwrap();
    assert_eq!(refined.coarse_cost, plain.coarse_cost);
    assert!(refined.trajectory.cost <= plain.trajectory.cost);
    assert_eq!(refined.refined, refined.trajectory.cost < plain.coarse_cost);
    let (floor, top) = p.soc_window();
    for point in &refined.trajectory.points {
        assert!(
            point.soc >= floor - 1e-9 && point.soc <= top + 1e-9,
            "{point:?}"
        );
    }
    let last = refined.trajectory.points.last().unwrap();
    assert!(last.soc >= p.cost.soc_terminal - 1e-9, "{last:?}");
    if refined.refined {
        assert_eq!(refined.problem.grid.soc.step, p.grid.soc.step / 5.0);
    }
}

#[test]
fn the_gap_check_solves_the_same_range_on_a_finer_step() {
    let p = problem(0.5);
    let check = check_gap(&p, 0.4, 2, Storage::All).unwrap();
    assert_eq!(check.soc_step, p.grid.soc.step / 2.0);
    let (_, coarse) = solve(&p, 0.4, Storage::All).unwrap();
    // The finer grid's optimum is no worse than the coarse plan by more than the coarse plan's
    // own certified gap (interpolation error).
    let certified = (coarse.cost - coarse.backward_value).abs();
    assert!(
        check.fine_cost <= coarse.cost + certified + 1e-9,
        "fine {} coarse {} certified {certified}",
        check.fine_cost,
        coarse.cost
    );
}
