//! A DP plan driven in the time-domain plant agrees with the plan.

use super::*;
use crate::dp::problem::GridSpec;
use crate::dp::{solve, Storage};
use crate::dp::{CostOptions, Scenario};
use crate::route::Route;

#[test]
fn replayed_plans_agree_with_the_plan_on_route_19_and_the_mixed_highway_route() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns/routes");
    for name in ["route19.yaml", "mixed-highway.yaml"] {
        let route = Route::from_file(&dir.join(name)).unwrap();
        for soc0 in [0.26, 0.70] {
            let vehicle = Vehicle::pacifica_hybrid();
            let course = Course::from_route(&route, 10.0).unwrap();
            let p = Scenario::new(vehicle, GridSpec::thesis(), &CostOptions::new(0.4))
                .unwrap()
                .problem(course);
            let (_, traj) = solve(&p, soc0, Storage::All).unwrap();
            let plan = Plan::from_points(&traj.points);
            let want = plan.totals();
            let run = replay_plan(&p.vehicle, &p.course, &plan, p.cost.aux_power_w, 0.1).unwrap();
            let got = &run.metrics;
            eprintln!(
                "{name} from {soc0}: fuel {:.1} g plan {:.1} g; battery {:.4} kWh plan {:.4} kWh; final SoC {:.4} plan {:.4}; time {:.1} s plan {:.1} s",
                got.fuel_g, want.fuel_g, got.battery_kwh, want.battery_kwh, got.soc_final, want.soc_final, got.travel_time_s, want.travel_time_s
            );
            assert!(
                (got.fuel_g - want.fuel_g).abs() <= 0.01 * want.fuel_g + 0.5,
                "{name} from {soc0}: fuel"
            );
            // 1 % of the net battery energy; a charge-sustaining plan's is near zero, so there it
            // is bounded by what 0.2 %pt of SoC holds (0.032 kWh of 16 kWh).
            let soc_bound_kwh =
                0.002 * p.vehicle.battery.nominal_energy_j / crate::units::J_PER_KWH;
            assert!(
                (got.battery_kwh - want.battery_kwh).abs()
                    <= (0.01 * want.battery_kwh.abs()).max(soc_bound_kwh),
                "{name} from {soc0}: battery energy"
            );
            assert!(
                (got.soc_final - want.soc_final).abs() <= 0.002,
                "{name} from {soc0}: final SoC"
            );
            assert!(
                (got.travel_time_s - want.travel_time_s).abs() <= 0.02 * want.travel_time_s,
                "{name} from {soc0}: travel time"
            );
        }
    }
}
