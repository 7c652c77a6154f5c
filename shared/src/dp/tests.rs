//! Tests of the DP solver: optimality properties, not snapshots.

use super::problem::{CostSettings, DpGrid, SocAxis};
use super::*;
use crate::route::Route;
use crate::vehicle::Vehicle;

/// A short urban course: 600 m, a stop sign at 250 m, 25 then 35 mph.
fn short_route() -> Route {
    Route::from_yaml_str(
        "name: test street\nlength_m: 600\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n  - {from_m: 300, limit_mph: 35}\nstops:\n  - {at_m: 250, kind: stop_sign}\n",
        "test street",
    )
    .expect("test route is valid")
}

fn problem(route: &Route, grid: DpGrid, gamma: f64) -> Problem {
    let course = Course::from_route(route, 10.0).expect("course");
    Problem::new(Vehicle::pacifica_hybrid(), course, grid, CostSettings::new(gamma)).expect("problem")
}

/// A coarse grid that keeps the naive solver quick.
fn coarse_grid() -> DpGrid {
    DpGrid::new(
        SocAxis::new(0.22, 0.34, 0.01).unwrap(),
        (0..=16).map(f64::from).collect(),
        vec![-3.0, -2.0, -1.2, -0.6, -0.2, 0.0, 0.2, 0.6, 1.2, 2.0],
        vec![0.0, 20e3, 45e3, 70e3],
    )
    .unwrap()
}

fn assert_tables_agree(p: &Problem, a: &CostToGo, b: &CostToGo) {
    for k in (0..=p.course.n_stages()).rev() {
        let (ta, tb) = (a.table(k).unwrap(), b.table(k).unwrap());
        for (idx, (x, y)) in ta.iter().zip(tb).enumerate() {
            let same = (x.is_infinite() && y.is_infinite() && x.signum() == y.signum()) || (x - y).abs() <= 1e-9 * x.abs().max(1.0);
            let n_states = p.grid.n_states();
            let what = if idx < n_states { format!("v node {}, SoC node {}", idx / p.grid.soc.n, idx % p.grid.soc.n) } else if idx < n_states + p.grid.speed_mps.len() { format!("boundary of v node {}", idx - n_states) } else { format!("knot value of v node {}", idx - n_states - p.grid.speed_mps.len()) };
            assert!(same, "stage {k} (of {}), {what}: fast {x} vs naive {y}", p.course.n_stages());
        }
    }
}

#[test]
fn the_fast_solver_reproduces_the_naive_reference_cost_to_go() {
    let route = short_route();
    for (gamma, terminal) in [(0.3, 0.26), (0.8, 0.30)] {
        let mut p = problem(&route, coarse_grid(), gamma);
        p.cost.soc_terminal = terminal;
        let fast = backward(&p, Terminal::SocAtLeast(terminal), Storage::All).unwrap();
        let slow = naive::backward(&p, 0).unwrap();
        assert_tables_agree(&p, &fast, &slow);
    }
}

