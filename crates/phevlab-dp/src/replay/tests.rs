//! A DP plan driven in the time-domain plant agrees with the plan.

use super::*;
use crate::problem::GridSpec;
use crate::route::Route;
use crate::{solve, Storage};
use crate::{CostOptions, Scenario};

#[test]
fn replayed_plans_agree_with_the_plan_on_route_19_and_the_mixed_highway_route() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../campaigns/routes");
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

/// The nine plans of Table 3.1 (γ 0.1/0.4/0.7 × SoC0 70/35/26 % on Route 19), solved as
/// `phevlab study table31` solves them (the thesis grid, `solve`'s default band refinement 10),
/// each replayed at Δt = 0.1 s: the replay reaches the end of the route, its battery energy is
/// within 1 % of the plan's (or, for a charge-sustaining plan whose net is near zero, within the
/// 0.032 kWh that 0.2 %pt of SoC holds), its final SoC within 0.2 %pt, and the fuel it burns
/// on the plan's engine stages within 1 % (+ 0.5 g) of the plan's fuel.
///
/// The fuel the replay burns beyond that is the named modelling step `engine_cover`: where the
/// replay reaches SoC_min before the plan does, the engine covers what the battery may no longer
/// deliver. The charge-depleting-then-sustaining plans (SoC0 35 %) end their depletion within
/// 0.01 %pt of SoC_min, while the replay's SoC runs up to about 0.03 %pt below the plan's by
/// then: a stage from rest (2.9 s at a = 2.2 m/s²) charges MGB's losses at the stage's mean
/// speed, the replay's 0.1 s steps at each step's (more loss at low speed), and the plan's
/// battery draws each stage's power at constant current where the replay's current varies
/// within the stage (more R_0·I² for the same energy). So the test measures that cover fuel:
/// it is burnt only at SoC_min (within 0.05 %pt). Measured: 0.6-2.0 g at SoC0 35 % (+1.4 to
/// +12.9 % of the plan's total, 11.4-91.3 g), 0-3.2 g at 26 % (within 1 % of 328-424 g in
/// total), none at 70 %. Nine refined solves on the thesis grid: about 25 s on two cores.
#[test]
fn every_table_3_1_plan_replays_to_the_end_and_agrees_with_its_totals() {
    use crate::studies::{solve_refined_at, TABLE31_GAMMAS, TABLE31_SOC0};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../campaigns/routes/route19.yaml");
    let route = Route::from_file(&path).unwrap();
    let course = Course::from_route(&route, 10.0).unwrap();
    let template = Scenario::new(
        Vehicle::pacifica_hybrid(),
        GridSpec::thesis(),
        &CostOptions::new(0.4),
    )
    .unwrap()
    .problem(course);
    let soc_min = template.vehicle.battery.soc_min;
    let soc_bound_kwh = 0.002 * template.vehicle.battery.nominal_energy_j / crate::units::J_PER_KWH;
    let dt_s = 0.1;
    let mut failures = Vec::new();
    for soc0 in TABLE31_SOC0 {
        for gamma in TABLE31_GAMMAS {
            let trajectory = solve_refined_at(&template, soc0, gamma, 10).unwrap();
            let plan = Plan::from_points(&trajectory.points);
            let want = plan.totals();
            let case = format!("γ {gamma} from SoC0 {soc0}");
            let course = &template.course;
            let run = match replay_plan(
                &template.vehicle,
                course,
                &plan,
                template.cost.aux_power_w,
                dt_s,
            ) {
                Ok(run) => run,
                Err(e) => {
                    failures.push(format!("{case}: {e}"));
                    continue;
                }
            };
            let got = &run.metrics;
            // The replay's fuel split by the plan's stage each step starts in (as the replay
            // picks its stage): on the plan's engine stages, and the engine's cover elsewhere.
            let (mut planned_stages_g, mut cover_g, mut cover_soc_low) = (0.0, 0.0, f64::INFINITY);
            let s = &run.series;
            for i in 0..s.len() {
                let k = ((s.distance_m[i] / course.ds_m + 1e-9).floor() as usize)
                    .min(course.n_stages() - 1);
                let fuel_g = s.fuel_rate_gps[i] * dt_s;
                if plan.nodes[k].p_ice_w > 0.0 {
                    planned_stages_g += fuel_g;
                } else if fuel_g > 0.0 {
                    cover_g += fuel_g;
                    cover_soc_low = cover_soc_low.min(s.soc[i]);
                }
            }
            eprintln!(
                "{case}: fuel {:.1} g plan {:.1} g (on the plan's engine stages {:.1} g, cover {:.1} g); battery {:.4} kWh plan {:.4} kWh; final SoC {:.3} % plan {:.3} %; time {:.1} s plan {:.1} s",
                got.fuel_g, want.fuel_g, planned_stages_g, cover_g, got.battery_kwh, want.battery_kwh,
                100.0 * got.soc_final, 100.0 * want.soc_final, got.travel_time_s, want.travel_time_s
            );
            let fuel_tol_g = 0.01 * want.fuel_g + 0.5;
            if (planned_stages_g - want.fuel_g).abs() > fuel_tol_g {
                failures.push(format!(
                    "{case}: fuel on the plan's engine stages {planned_stages_g:.2} g, plan {:.2} g",
                    want.fuel_g
                ));
            }
            // Cover fuel is burnt only at SoC_min (where the replay's SoC dips below the plan's).
            if cover_g > 0.0 && cover_soc_low > soc_min + 5e-4 {
                failures.push(format!(
                    "{case}: {cover_g:.2} g burnt off the plan's engine stages, at SoC ≥ {cover_soc_low:.5} (SoC_min {soc_min})"
                ));
            }
            if (got.battery_kwh - want.battery_kwh).abs()
                > (0.01 * want.battery_kwh.abs()).max(soc_bound_kwh)
            {
                failures.push(format!(
                    "{case}: battery {:.4} kWh, plan {:.4} kWh",
                    got.battery_kwh, want.battery_kwh
                ));
            }
            if (got.soc_final - want.soc_final).abs() > 0.002 {
                failures.push(format!(
                    "{case}: final SoC {:.4}, plan {:.4}",
                    got.soc_final, want.soc_final
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
