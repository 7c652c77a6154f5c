//! Tests of the DP solver: optimality properties, not snapshots.

use super::problem::{DpGrid, SocAxis};
use super::*;
use crate::route::Route;
use crate::test_support::{vehicle_yaml_with, STAGE_MODEL_SCALARS};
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
    let grid = problem::GridSpec { grid, ds_m: 10.0 };
    Scenario::new(Vehicle::pacifica_hybrid(), grid, &CostOptions::new(gamma))
        .expect("scenario")
        .problem(course)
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
            let same = (x.is_infinite() && y.is_infinite() && x.signum() == y.signum())
                || (x - y).abs() <= 1e-9 * x.abs().max(1.0);
            let n_states = p.grid.n_states();
            let what = if idx < n_states {
                format!(
                    "v node {}, SoC node {}",
                    idx / p.grid.soc.n,
                    idx % p.grid.soc.n
                )
            } else if idx < n_states + p.grid.speed_mps.len() {
                format!("boundary of v node {}", idx - n_states)
            } else {
                format!(
                    "knot value of v node {}",
                    idx - n_states - p.grid.speed_mps.len()
                )
            };
            assert!(
                same,
                "stage {k} (of {}), {what}: fast {x} vs naive {y}",
                p.course.n_stages()
            );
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

/// Every instruction-set kernel this CPU runs (baseline, AVX2, AVX-512F) gives the same
/// cost-to-go bit for bit, on the thesis's grid (SoC rows of 57 nodes: whole vector chunks and
/// the moved-back last chunk alike) and on a coarse one (rows shorter than a chunk), and the
/// fast solver still meets the naive reference on every kernel.
#[test]
fn every_kernel_gives_the_same_cost_to_go_bit_for_bit() {
    let kernels = Kernel::available();
    eprintln!(
        "kernels on this CPU: {:?}",
        kernels.iter().map(|k| k.name()).collect::<Vec<_>>()
    );
    let route = short_route();
    for grid in [DpGrid::thesis(), coarse_grid()] {
        let p = problem(&route, grid, 0.5);
        let terminal = Terminal::SocAtLeast(p.cost.soc_terminal);
        let tables: Vec<CostToGo> = kernels
            .iter()
            .map(|&k| backward_with(&p, terminal.clone(), Storage::All, k).unwrap())
            .collect();
        for (k, t) in kernels.iter().zip(&tables).skip(1) {
            assert_same_bits(&p, &tables[0], t, &format!("{} against baseline", k.name()));
        }
    }
    let p = problem(&route, coarse_grid(), 0.3);
    let slow = naive::backward(&p, 0).unwrap();
    for &k in &kernels {
        let fast = backward_with(
            &p,
            Terminal::SocAtLeast(p.cost.soc_terminal),
            Storage::All,
            k,
        )
        .unwrap();
        assert_tables_agree(&p, &fast, &slow);
    }
}

/// Every stored table of `a` equals `b`'s bit for bit.
fn assert_same_bits(p: &Problem, a: &CostToGo, b: &CostToGo, what: &str) {
    for stage in 0..=p.course.n_stages() {
        let (x, y) = (a.table(stage).unwrap(), b.table(stage).unwrap());
        let differ = x
            .iter()
            .zip(y)
            .position(|(u, v)| u.to_bits() != v.to_bits());
        assert_eq!(
            differ, None,
            "{what}: stage {stage} differs at node {differ:?}"
        );
    }
}

#[test]
fn skipping_arcs_that_cannot_improve_a_node_changes_no_table_bit() {
    // The bound test of `relax_chunk` leaves out (arc, chunk) pairs before their square roots;
    // the tables must equal those of every arc at every node, bit for bit, on every kernel, at
    // the γ where the engine, the battery and both mix.
    let highway = Route::from_yaml_str(
        "name: test highway\nlength_m: 1200\nspeed_limits:\n  - {from_m: 0, limit_mph: 70}\nstops: []\n",
        "test highway",
    )
    .expect("test route is valid");
    for (route, grid) in [
        (short_route(), DpGrid::thesis()),
        (short_route(), coarse_grid()),
        (highway, DpGrid::thesis()),
    ] {
        for gamma in [0.1, 0.5, 0.9] {
            let p = problem(&route, grid.clone(), gamma);
            let terminal = Terminal::SocAtLeast(p.cost.soc_terminal);
            for &k in &Kernel::available() {
                let pruned = backward_with(&p, terminal.clone(), Storage::All, k).unwrap();
                let full =
                    super::backward::backward_unpruned(&p, terminal.clone(), Storage::All, k)
                        .unwrap();
                assert_same_bits(&p, &pruned, &full, &format!("γ {gamma}, {}", k.name()));
                assert!(
                    pruned.stats.inner_evaluations == full.stats.inner_evaluations,
                    "the evaluation count is the work asked for, not the work done"
                );
            }
        }
    }
}

/// A grid whose speed nodes are √(4m): from a node, every acceleration that is a multiple of
/// 0.2 m/s² lands exactly on a node over ds = 10 m (v'² = v² + 2·a·ds), so speed is never
/// interpolated and only SoC is.
fn aligned_grid(soc: (f64, f64, f64), accels: Vec<f64>, powers: Vec<f64>) -> DpGrid {
    DpGrid::new(
        SocAxis::new(soc.0, soc.1, soc.2).unwrap(),
        (0..=16).map(|m| 2.0 * f64::from(m).sqrt()).collect(),
        accels,
        powers,
    )
    .unwrap()
}

/// Every control sequence of a tiny problem, simulated with the exact continuous dynamics; the
/// least cost among those that meet every constraint.
fn exhaustive_optimum(p: &Problem, soc0: f64) -> (f64, Vec<(f64, f64)>) {
    let model = super::backward::stage_model(p);
    let battery = &p.vehicle.battery;
    let n = p.course.n_stages();
    let mut best = (f64::INFINITY, Vec::new());
    #[expect(clippy::too_many_arguments, reason = "a plain recursive search")]
    fn recurse(
        p: &Problem,
        model: &model::StageModel<'_>,
        battery: &crate::vehicle::battery::Battery,
        k: usize,
        n: usize,
        soc: f64,
        v: f64,
        cost: f64,
        path: &mut Vec<(f64, f64)>,
        best: &mut (f64, Vec<(f64, f64)>),
    ) {
        if k == n {
            if v <= 1e-9 && soc >= p.cost.soc_terminal - 1e-12 && cost < best.0 {
                *best = (cost, path.clone());
            }
            return;
        }
        let next_limit = p.course.limit_mps[k + 1];
        for q in 0..=p.grid.accel_mps2.len() {
            let Some(a) = table::accel_of_slot(p, model, q, v, next_limit) else {
                continue;
            };
            let Some(vn) = model.next_speed_mps(v, a) else {
                continue;
            };
            if vn > next_limit + 1e-9 || vn > p.grid.speed_mps.last() + 1e-9 {
                continue;
            }
            for &power in &p.grid.engine_power_w {
                let Ok(tr) = model.transition(v, a, power, p.course.grade_rad[k]) else {
                    continue;
                };
                let Some(i) = battery.current_a(soc, tr.p_batt_w) else {
                    continue;
                };
                let (voc, r0) = (battery.voc_v(soc), battery.r0_ohm(soc));
                let (i_min, i_max) = battery.current_window_a(voc, r0);
                if i > i_max || i < i_min {
                    continue;
                }
                let soc_next = soc - i * tr.dt_s / battery.capacity_c;
                // Eq. (3.6): the battery's SoC_min (the exact Eq. 2.25 over the stage) and the
                // window's top (never reached from these starts).
                if soc_next < battery.soc_min || soc_next > p.soc_window().1 {
                    continue;
                }
                path.push((a, power));
                recurse(
                    p,
                    model,
                    battery,
                    k + 1,
                    n,
                    soc_next,
                    vn,
                    cost + p.stage_cost(tr.fuel_gps, tr.p_batt_w, tr.dt_s),
                    path,
                    best,
                );
                path.pop();
            }
        }
    }
    recurse(
        p,
        &model,
        battery,
        0,
        n,
        soc0,
        0.0,
        0.0,
        &mut Vec::new(),
        &mut best,
    );
    best
}

fn tiny_problem(gamma: f64, length_m: f64, soc: (f64, f64, f64)) -> Problem {
    let route = Route::from_yaml_str(
        &format!(
            "name: tiny\nlength_m: {length_m}\nspeed_limits:\n  - {{from_m: 0, limit_mps: 8}}\n"
        ),
        "tiny",
    )
    .unwrap();
    let grid = aligned_grid(
        soc,
        (-5..=5).map(|k| 0.2 * f64::from(k)).collect(),
        vec![0.0, 15e3, 40e3],
    );
    problem(&route, grid, gamma)
}

#[test]
fn the_solver_meets_exhaustive_search_on_a_tiny_instance_within_its_certified_gap() {
    // Four stages of 10 m, 11 accelerations × 3 engine powers: 33^4 ≈ 1.2 million sequences,
    // simulated with the exact continuous dynamics and no interpolation or boundary code.
    for (gamma, soc0) in [(0.2, 0.27), (0.7, 0.27), (0.5, 0.2605)] {
        let fine = tiny_problem(gamma, 40.0, (0.24, 0.30, 0.00025));
        let (best_cost, _) = exhaustive_optimum(&fine, soc0);
        assert!(best_cost.is_finite(), "the tiny instance is feasible");
        // Speed is never interpolated on this grid and SoC only over 0.025 % cells: the forward
        // cost is the exhaustive optimum to 1e-6 relative (or below it by what refining the
        // engine power between grid points gains: 0.23 % from 26.05 %, where 15 kW is more than
        // sustaining needs). (From 26.05 %, 0.05 % above SoC_T, a 0.05 %
        // SoC grid still picks a 3.8 % dearer sequence.)
        let (_, traj) = solve(&fine, soc0, Storage::All).unwrap();
        assert!(
            traj.cost <= best_cost * (1.0 + 1e-6) && traj.cost >= best_cost * (1.0 - 1e-2),
            "γ {gamma}: DP {} vs exhaustive {best_cost}",
            traj.cost
        );
        assert!(
            (traj.backward_value - best_cost).abs() <= 0.02 * best_cost,
            "γ {gamma}: backward value {} vs {best_cost}",
            traj.backward_value
        );
        // The thesis's own SoC step (1.25 %, §3.2): the plan is within the gap it certifies
        // (forward cost against backward value) of the exhaustive optimum.
        let thesis = tiny_problem(gamma, 40.0, (0.20, 0.90, 0.0125));
        let (_, traj) = solve(&thesis, soc0, Storage::All).unwrap();
        let gap = (traj.cost - traj.backward_value).abs() / traj.cost;
        eprintln!(
            "γ {gamma}, SoC0 {soc0}: exhaustive {best_cost:.6}, thesis grid plan {:.6} (backward {:.6}, certified gap {:.3} %)",
            traj.cost,
            traj.backward_value,
            100.0 * gap
        );
        assert!(
            (traj.cost - best_cost).abs() <= gap * traj.cost + 1e-9 * best_cost,
            "γ {gamma}: thesis-grid plan {} vs exhaustive {best_cost}, certified gap {gap}",
            traj.cost
        );
    }
}

/// The trajectory obeys every constraint of Eq. (3.6) and the machine limits of Eqs. (3.24)-(3.29).
fn assert_constraints_hold(p: &Problem, traj: &Trajectory) {
    let v = &p.vehicle;
    let n = p.course.n_stages();
    assert_eq!(traj.points.len(), n + 1);
    for (k, pt) in traj.points.iter().enumerate() {
        let limit = p.course.limit_mps[k];
        assert!(
            pt.v_mps <= limit + 1e-9,
            "node {k}: v {} above the limit {limit}",
            pt.v_mps
        );
        if limit == 0.0 {
            assert!(pt.v_mps <= 1e-9, "node {k} is a stop but v = {}", pt.v_mps);
        }
        // Eq. (3.6): the battery's window (SoC_min of Eq. 2.25 that the simulator enforces),
        // not the grid's edge; to the boundary test's tolerance (1e-10 of a grid step).
        let (floor, top) = p.soc_window();
        assert!(
            pt.soc >= v.battery.soc_min.max(floor) - 1e-11 && pt.soc <= top + 1e-12,
            "node {k}: SoC {} outside the window [{floor}, {top}]",
            pt.soc
        );
        if k == n {
            assert!(
                pt.soc >= p.cost.soc_terminal - 1e-11,
                "terminal SoC {} below SoC_T {}",
                pt.soc,
                p.cost.soc_terminal
            );
            continue;
        }
        let a = &p.grid.accel_mps2;
        assert!(
            pt.a_mps2 >= a[0] - 1e-12 && pt.a_mps2 <= a[a.len() - 1] + 1e-12,
            "node {k}: a {}",
            pt.a_mps2
        );
        // The forward pass refines the engine power between grid points (within the grid's range).
        let powers = &p.grid.engine_power_w;
        assert!(
            pt.p_ice_w >= 0.0 && pt.p_ice_w <= powers[powers.len() - 1] + 1e-9,
            "node {k}: P_ICE {} outside the grid's range",
            pt.p_ice_w
        );
        if pt.mode == "hev" {
            assert!(
                pt.engine_speed_radps >= v.engine.idle_speed_radps - 1e-9
                    && pt.engine_speed_radps <= v.engine.max_speed_radps + 1e-9
            );
            assert!(pt.engine_torque_nm <= v.engine.max_torque_nm(pt.engine_speed_radps) + 1e-6);
        } else {
            assert_eq!(pt.engine_speed_radps, 0.0);
        }
        assert!(
            v.mga.speed_ok(pt.mga_speed_radps) && v.mgb.speed_ok(pt.mgb_speed_radps),
            "node {k}: motor speed"
        );
        assert!(
            pt.mga_torque_nm <= 1e-9
                && pt.mga_torque_nm >= v.mga.min_torque_nm(pt.mga_speed_radps) - 1e-6,
            "node {k}: T_MGA {}",
            pt.mga_torque_nm
        );
        assert!(
            pt.mgb_torque_nm <= v.mgb.max_torque_nm(pt.mgb_speed_radps) + 1e-6
                && pt.mgb_torque_nm >= v.mgb.min_torque_nm(pt.mgb_speed_radps) - 1e-6
        );
        assert!(pt.brake_force_n >= 0.0 && pt.dt_s > 0.0);
        // The next node's speed follows Eq. (3.14).
        let next = &traj.points[k + 1];
        assert!(
            (next.v_mps * next.v_mps - (pt.v_mps * pt.v_mps + 2.0 * pt.a_mps2 * p.course.ds_m))
                .abs()
                < 1e-6,
            "node {k}: Eq. (3.14)"
        );
    }
}

#[test]
fn route_19_solutions_obey_every_constraint_from_cd_and_cs_starts() {
    let route = Route::from_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../campaigns/routes/route19.yaml"),
    )
    .unwrap();
    // The CS and blended cases used to dip to 23-25 % (below SoC_min = 25.83 %).
    for (gamma, soc0) in [(0.4, 0.70), (0.1, 0.26), (0.7, 0.26), (0.4, 0.35)] {
        let p = problem(&route, DpGrid::thesis(), gamma);
        let (_, traj) = solve(&p, soc0, Storage::All).unwrap();
        assert_constraints_hold(&p, &traj);
        let lowest = traj.points.iter().map(|pt| pt.soc).fold(1.0, f64::min);
        assert!(
            lowest >= p.vehicle.battery.soc_min - 1e-11,
            "γ {gamma}, SoC0 {soc0}: the plan dips to {lowest}"
        );
        let totals = traj.totals(p.vehicle.engine.fuel_lhv_jpg);
        assert!((totals.distance_m - 8700.0).abs() < 1e-6);
    }
}

#[test]
fn a_route_with_a_stop_every_hundred_metres_is_solved_with_rest_at_every_stop() {
    let stops: String = (1..15)
        .map(|k| format!("  - {{at_m: {}, kind: traffic_light}}\n", k * 100))
        .collect();
    let route = Route::from_yaml_str(&format!("name: many stops\nlength_m: 1500\nspeed_limits:\n  - {{from_m: 0, limit_mph: 30}}\nstops:\n{stops}"), "many stops").unwrap();
    let p = problem(&route, DpGrid::thesis(), 0.5);
    let (_, traj) = solve(&p, 0.5, Storage::All).unwrap();
    assert_constraints_hold(&p, &traj);
    for k in 1..15 {
        assert_eq!(traj.points[k * 10].v_mps, 0.0, "stop at {} m", k * 100);
    }
}

#[test]
fn the_forward_cost_meets_the_backward_value_and_both_converge_as_the_soc_grid_is_refined() {
    let route = short_route();
    let mut results = Vec::new();
    for step in [0.02, 0.01, 0.005, 0.0025] {
        let grid = DpGrid::uniform(
            (0.20, 0.90, step),
            (0.0, 30.0, 1.0),
            (-3.0, 2.4, 0.2),
            (133e3, 20),
        )
        .unwrap();
        let p = problem(&route, grid, 0.5);
        let (_, traj) = solve(&p, 0.30, Storage::All).unwrap();
        assert_constraints_hold(&p, &traj);
        results.push((step, traj.cost, traj.backward_value));
    }
    for (step, cost, back) in &results {
        eprintln!(
            "SoC step {step}: forward cost {cost:.4}, backward value {back:.4}, gap {:.3} %",
            100.0 * (cost - back).abs() / cost
        );
    }
    // Within the interpolation error: a few percent on the coarsest grid, shrinking.
    let gaps: Vec<f64> = results.iter().map(|(_, c, b)| (c - b).abs() / c).collect();
    assert!(gaps[0] < 0.05 && gaps[3] < 0.01, "gaps {gaps:?}");
    assert!(gaps[3] < gaps[0], "the gap shrinks: {gaps:?}");
    // Successive costs settle: the last change is smaller than the first.
    let d_first = (results[1].1 - results[0].1).abs();
    let d_last = (results[3].1 - results[2].1).abs();
    assert!(
        d_last <= d_first + 1e-9,
        "cost changes {d_first} then {d_last}"
    );
}

#[test]
fn no_feasible_perturbation_on_route_19_beats_the_plan_by_more_than_its_certified_gap() {
    let route = Route::from_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../campaigns/routes/route19.yaml"),
    )
    .unwrap();
    let p = problem(&route, DpGrid::thesis(), 0.4);
    let soc0 = 0.35;
    let (ctg, traj) = solve(&p, soc0, Storage::All).unwrap();
    let gap = (traj.cost - traj.backward_value).abs() / traj.cost;
    let n = p.course.n_stages();
    // A small deterministic generator (xorshift) so the test is reproducible.
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let grid_control = |q: u64, e: u64| Control {
        accel_mps2: p.grid.accel_mps2[(q % p.grid.accel_mps2.len() as u64) as usize],
        engine_power_w: p.grid.engine_power_w[(e % p.grid.engine_power_w.len() as u64) as usize],
    };
    // Random perturbations of 1-3 stages anywhere, then every single-stage change of the engine
    // power at stage 820 (where a lower engine power once beat the plan by 0.65 %).
    let mut trials: Vec<(usize, Vec<Control>)> = (0..40)
        .map(|_| {
            let k0 = (next() % (n as u64 - 5)) as usize;
            let len = 1 + (next() % 3) as usize;
            (k0, (0..len).map(|_| grid_control(next(), next())).collect())
        })
        .collect();
    let at = &traj.points[820];
    for &power in &p.grid.engine_power_w {
        trials.push((
            820,
            vec![Control {
                accel_mps2: at.a_mps2,
                engine_power_w: power,
            }],
        ));
    }
    let (mut feasible, mut best) = (0, f64::INFINITY);
    for (k0, prefix) in &trials {
        let start = &traj.points[*k0];
        let Ok(rollout) = forward_from(&p, &ctg, *k0, (start.soc, start.v_mps), prefix) else {
            continue;
        };
        feasible += 1;
        let before: f64 = traj.points[..*k0].iter().map(|pt| pt.stage_cost).sum();
        let perturbed = before + rollout.cost;
        best = best.min(perturbed);
        assert!(
            perturbed >= traj.cost * (1.0 - gap),
            "perturbing {} controls at stage {k0} gives {perturbed} < {} by more than the certified gap {gap}",
            prefix.len(),
            traj.cost
        );
    }
    eprintln!(
        "Route 19, γ 0.4 from 35 %: plan {:.4}, best of {feasible} perturbations {best:.4}, certified gap {:.3} %",
        traj.cost,
        100.0 * gap
    );
    assert!(
        feasible > 20,
        "only {feasible} of {} perturbations were feasible",
        trials.len()
    );
}

#[test]
fn checkpointed_storage_reproduces_the_full_storage_trajectory() {
    let route = short_route();
    let p = problem(&route, DpGrid::thesis(), 0.6);
    let (_, full) = solve(&p, 0.4, Storage::All).unwrap();
    let (ctg, checkpointed) = solve(&p, 0.4, Storage::Checkpoints { every: 7 }).unwrap();
    assert!(
        ctg.bytes() * 4 < (p.course.n_stages() + 1) * super::costfn::table_len(&p) * 8,
        "checkpoints hold fewer tables"
    );
    assert_eq!(full.points, checkpointed.points);
    assert!(checkpointed.recomputed_stages > 0);
}

#[test]
fn chaining_cost_to_go_across_routes_equals_solving_their_concatenation() {
    let a = short_route();
    let b = Route::from_yaml_str(
        "name: second\nlength_m: 400\nspeed_limits:\n  - {from_m: 0, limit_mph: 30}\n",
        "second",
    )
    .unwrap();
    let joined = Route::concat("both", &[a.clone(), b.clone()]);
    let grid = coarse_grid();
    let (pa, pb, pj) = (
        problem(&a, grid.clone(), 0.5),
        problem(&b, grid.clone(), 0.5),
        problem(&joined, grid, 0.5),
    );
    let tail = backward(&pb, Terminal::SocAtLeast(0.26), Storage::All).unwrap();
    let chained = backward(
        &pa,
        Terminal::CostToGo(tail.initial().to_vec()),
        Storage::All,
    )
    .unwrap();
    let whole = backward(&pj, Terminal::SocAtLeast(0.26), Storage::All).unwrap();
    assert_eq!(
        chained.initial(),
        whole.initial(),
        "J_0 of the chained pass equals the concatenation's"
    );
}

#[test]
fn an_impossible_start_is_rejected_with_the_least_feasible_soc() {
    // 100 m cannot lift SoC from 30 % to 85 % (crawling with the engine charging at 60 kW gains
    // about 1 % per 10 m stage).
    let route = Route::from_yaml_str(
        "name: lot\nlength_m: 100\nspeed_limits:\n  - {from_m: 0, limit_mph: 15}\n",
        "lot",
    )
    .unwrap();
    let mut p = problem(&route, DpGrid::thesis(), 0.5);
    p.cost.soc_terminal = 0.85;
    let err = match solve(&p, 0.30, Storage::All) {
        Ok((_, t)) => panic!(
            "solved although impossible: final SoC {}",
            t.points.last().unwrap().soc
        ),
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains("no feasible trajectory") && err.contains("least initial SoC"),
        "{err}"
    );
}

#[test]
fn stops_closer_than_two_stages_are_rejected_with_their_positions() {
    // 30 m apart is a valid route (`route::MIN_STOP_SPACING_M` is 20 m) but less than two
    // stages of a coarse 25 m grid.
    let route = Route::from_yaml_str(
        "name: close stops\nlength_m: 500\nspeed_limits:\n  - {from_m: 0, limit_mph: 25}\nstops:\n  - {at_m: 200, kind: stop_sign}\n  - {at_m: 230, kind: stop_sign}\n",
        "close stops",
    )
    .unwrap();
    let err = Course::from_route(&route, 25.0).unwrap_err().to_string();
    assert!(err.contains("200.0 m") && err.contains("225.0 m"), "{err}");
}

#[test]
fn every_scalar_of_the_vehicle_file_that_the_stage_model_uses_moves_the_optimum() {
    // Three short problems on a coarse grid: the fastest drive (γ = 0, engine and motors at their
    // limits), a charge-sustaining drive at the floor of the SoC window, and a drive from the top
    // of a lowered window (regeneration cut). A change of any scalar the optimiser uses must move
    // one of the three costs; the file is edited as text, so the whole path from the file counts.
    let route = Route::from_yaml_str(
        "name: scalars\nlength_m: 700\nspeed_limits:\n  - {from_m: 0, limit_mps: 28}\n  - {from_m: 450, limit_mps: 12}\nstops:\n  - {at_m: 450, kind: stop_sign}\n",
        "scalars",
    )
    .unwrap();
    let grid = DpGrid::uniform(
        (0.2, 0.9, 0.025),
        (0.0, 28.0, 2.0),
        (-3.0, 2.4, 0.2),
        (133e3, 20),
    )
    .unwrap();
    let scenarios = [(0.0, 0.5), (0.5, 0.262), (0.5, 0.6)];
    let costs = |yaml: &str| -> Vec<f64> {
        let vehicle = Vehicle::from_yaml_str(yaml, "edited", std::path::Path::new(".")).unwrap();
        scenarios
            .iter()
            .map(|&(gamma, soc0)| {
                let course = Course::from_route(&route, 10.0).unwrap();
                let spec = problem::GridSpec {
                    grid: grid.clone(),
                    ds_m: 10.0,
                };
                let p = Scenario::new(vehicle.clone(), spec, &CostOptions::new(gamma))
                    .unwrap()
                    .problem(course);
                solve(&p, soc0, Storage::All).map_or(f64::INFINITY, |(_, t)| t.cost)
            })
            .collect()
    };
    let base = costs(crate::vehicle::PACIFICA_HYBRID_YAML);
    assert!(base.iter().all(|c| c.is_finite()), "{base:?}");
    let edits = STAGE_MODEL_SCALARS;
    let mut still = Vec::new();
    for &(path, value) in edits {
        let edited = costs(&vehicle_yaml_with(path, value));
        let moved = edited
            .iter()
            .zip(&base)
            .any(|(e, b)| (e - b).abs() > 1e-9 * b.abs() || e.is_nan());
        if !moved {
            still.push(format!("{path} = {value}: {edited:?}"));
        }
    }
    assert!(
        still.is_empty(),
        "these scalars do not reach the optimiser (base {base:?}):\n{}",
        still.join("\n")
    );
}

#[test]
fn a_start_below_soc_min_is_refused_with_the_window() {
    let p = problem(&short_route(), DpGrid::thesis(), 0.5);
    let err = solve(&p, 0.25, Storage::All).unwrap_err().to_string();
    assert!(
        err.contains("outside the SoC window [0.2583, 0.9000]"),
        "{err}"
    );
}

#[test]
fn a_start_at_the_top_of_the_soc_window_is_never_slower_than_one_just_below() {
    // Regeneration the battery may not take at the top goes to the friction brake, as Eq. (3.30)
    // does at T_MGB^min: from 90 % the van drives as from 89 % (it used to crawl: 1,016 s on
    // Route 19 at γ 0.4, 419 s on the short urban route at γ 0). At γ = 0 the cost is the time
    // alone, so the top may not be slower at all; at γ = 0.4 braking energy that cannot be stored
    // may make slightly slower driving optimal (a genuine trade, bounded here by 1 %).
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../campaigns/routes");
    for name in ["route19.yaml", "short-urban.yaml"] {
        let route = Route::from_file(&dir.join(name)).unwrap();
        for gamma in [0.0, 0.4] {
            let p = problem(&route, DpGrid::thesis(), gamma);
            let ctg = backward(&p, Terminal::SocAtLeast(0.26), Storage::All).unwrap();
            let time = |soc0: f64| {
                let t = forward(&p, &ctg, soc0).unwrap();
                assert_constraints_hold(&p, &t);
                (
                    t.totals(p.vehicle.engine.fuel_lhv_jpg).travel_time_s,
                    t.cost,
                )
            };
            let (top, below) = (time(p.soc_window().1), time(0.89));
            let slack = if gamma == 0.0 { 1e-9 } else { 0.01 };
            assert!(
                top.0 <= below.0 * (1.0 + slack) && top.1 <= below.1 * 1.01,
                "{name}, γ {gamma}: from the top {top:?} (time, cost), from 89 % {below:?}"
            );
        }
    }
}
