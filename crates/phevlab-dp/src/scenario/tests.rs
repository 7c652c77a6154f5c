//! The scenario resolves P_aux from the vehicle and refuses every setting outside its range,
//! naming the quantity and the interval.

use super::*;
use crate::test_support::vehicle_yaml_with;

fn vehicle_with_aux(aux_w: f64) -> Vehicle {
    let yaml = vehicle_yaml_with("auxiliary_power", aux_w);
    Vehicle::from_yaml_str(&yaml, "edited", std::path::Path::new(".")).unwrap()
}

fn check_refused(options: CostOptions, grid: GridSpec, expected: &str) {
    let err = Scenario::new(Vehicle::pacifica_hybrid(), grid, &options)
        .unwrap_err()
        .to_string();
    assert!(err.contains(expected), "`{expected}` in {err}");
}

#[test]
fn the_auxiliary_power_is_the_vehicle_files_unless_the_options_give_one() {
    let vehicle = vehicle_with_aux(35.0);
    let from_file =
        Scenario::new(vehicle.clone(), GridSpec::thesis(), &CostOptions::new(0.4)).unwrap();
    assert_eq!(from_file.cost().aux_power_w, 35.0);
    let options = CostOptions {
        aux_power_w: Some(900.0),
        ..CostOptions::new(0.4)
    };
    let given = Scenario::new(vehicle, GridSpec::thesis(), &options).unwrap();
    assert_eq!(given.cost().aux_power_w, 900.0);
}

#[test]
fn settings_outside_their_ranges_are_refused_with_the_quantity_and_the_interval() {
    let thesis = GridSpec::thesis;
    check_refused(
        CostOptions::new(1.5),
        thesis(),
        "gamma: 1.5 is out of range; allowed [0, 1]",
    );
    check_refused(
        CostOptions {
            fuel_norm_gps: 0.0,
            ..CostOptions::new(0.5)
        },
        thesis(),
        "fuel_norm_gps: 0 is out of range; allowed (0, 100] g/s",
    );
    check_refused(
        CostOptions {
            aux_power_w: Some(-6.0),
            ..CostOptions::new(0.5)
        },
        thesis(),
        "aux_power_w: -6 is out of range; allowed [0, 20000] W",
    );
    // SoC_T: the battery's window (SoC_min 25.83 %, SoC_max 95 %) within the grid (20-90 %).
    for soc_terminal in [0.95, 0.25, f64::NAN] {
        check_refused(
            CostOptions {
                soc_terminal,
                ..CostOptions::new(0.5)
            },
            thesis(),
            "allowed [0.2583, 0.9] (a fraction): the battery's SoC_min and SoC_max",
        );
    }
    // A grid that stops below SoC_T.
    let low = GridSpec {
        grid: DpGrid::uniform(
            (0.2, 0.25, 0.0125),
            (0.0, 30.0, 1.0),
            (-3.0, 2.4, 0.2),
            (133e3, 20),
        )
        .unwrap(),
        ds_m: 10.0,
    };
    check_refused(
        CostOptions::new(0.5),
        low,
        "soc_terminal: 0.26 is out of range",
    );
}

#[test]
fn a_problem_at_another_gamma_or_soc_axis_is_checked_like_a_new_one() {
    let scenario = Scenario::new(
        Vehicle::pacifica_hybrid(),
        GridSpec::thesis(),
        &CostOptions::new(0.5),
    )
    .unwrap();
    let route = Route::from_yaml_str(
        "name: t\nlength_m: 300\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\n",
        "t",
    )
    .unwrap();
    let problem = scenario.problem(scenario.course(&route).unwrap());
    assert_eq!(problem.with_gamma(0.9).unwrap().cost.gamma, 0.9);
    assert!(problem.with_gamma(-0.1).is_err());
    let band = SocAxis::new(0.25, 0.3, 0.00125).unwrap();
    assert_eq!(problem.with_soc_axis(band.clone()).unwrap().grid.soc, band);
    let below = SocAxis::new(0.2, 0.25, 0.00125).unwrap();
    let err = problem.with_soc_axis(below).unwrap_err().to_string();
    assert!(err.contains("soc_terminal: 0.26 is out of range"), "{err}");
}
