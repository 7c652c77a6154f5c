//! The executor: one job's backward and forward passes, and the per-region results read off them.
//!
//! Guarantees: pure and deterministic (same campaign content and job, same result bit for bit);
//! rayon is used inside (speed rows of the solver, the forward passes of a job), never across
//! jobs here. Memory: a grouped job keeps every table of its backward pass (n_states·8 bytes a
//! stage, about 14 KB on the thesis grid: 0.55 GB for a whole 393 km week) up to
//! [`KEEP_ALL_TABLES_BYTES`], checkpoints beyond; a route-by-route job keeps one route's tables
//! at a time. `super::resources` estimates what a job needs before it runs.

use std::time::Instant;

use rayon::prelude::*;

use super::{Campaign, CampaignError, JobResult, JobSpec, LegResult, Mode, RegionResult};
use crate::dp::refine::refine_in_band;
use crate::dp::{
    backward, forward_from, Problem, SolveError, Storage, Terminal, Trajectory, TrajectoryPoint,
};
use crate::protocol::campaign::{JobStats, RegionSpec, TracePoint};
use crate::units::J_PER_KWH;

/// SoC above SoC_T below which a region counts as charge sustaining (for the utility factor).
pub const CD_MARGIN: f64 = 0.005;

/// Runs one job of `campaign.plan()`.
pub fn execute(campaign: &Campaign, job: &JobSpec) -> Result<JobResult, CampaignError> {
    let started = Instant::now();
    campaign.check_job(job)?;
    let (regions, backward_stages, forward_stages) = match job.mode {
        Mode::Grouped => grouped(campaign, &job.regions)?,
        Mode::RouteByRoute => route_by_route(campaign, &job.regions)?,
    };
    Ok(JobResult {
        key: job.key.clone(),
        regions,
        stats: JobStats {
            backward_stages,
            forward_stages,
            wall_s: started.elapsed().as_secs_f64(),
        },
    })
}

fn labels(campaign: &Campaign, start: usize, end: usize) -> String {
    let routes = &campaign.week.routes;
    if end == start + 1 {
        format!("route {} ({})", start + 1, routes[start].label)
    } else {
        format!(
            "routes {}-{} ({} to {})",
            start + 1,
            end,
            routes[start].label,
            routes[end - 1].label
        )
    }
}

fn solve_error(campaign: &Campaign, start: usize, end: usize, e: SolveError) -> CampaignError {
    match e {
        SolveError::Infeasible(reason) => CampaignError::Infeasible {
            what: labels(campaign, start, end),
            reason,
        },
        other => CampaignError::Solve(format!("{}: {other}", labels(campaign, start, end))),
    }
}

/// Cost-to-go tables a job keeps for its forward passes, bytes: every table while they fit
/// (a whole week on the thesis grid is 0.57 GB), checkpoints beyond. A constant, not the
/// machine's memory, so that a job's result and its stage counts are the same on every worker.
pub const KEEP_ALL_TABLES_BYTES: usize = 1 << 30;

/// How a backward pass over `p` stores its tables ([`KEEP_ALL_TABLES_BYTES`]).
pub(super) fn storage_for(p: &Problem) -> Storage {
    Storage::within(p, KEEP_ALL_TABLES_BYTES)
}

/// The problem over routes `start..end`, ending at SoC ≥ SoC_T at rest.
fn problem(campaign: &Campaign, start: usize, end: usize) -> Problem {
    let course = campaign
        .course
        .slice(campaign.joins[start], campaign.joins[end]);
    campaign.scenario.problem(course)
}

/// Totals of trajectory points (each with the stage that follows it).
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    fuel_g: f64,
    battery_j: f64,
    time_s: f64,
    cost: f64,
}

fn sums(points: &[TrajectoryPoint]) -> Sums {
    let mut s = Sums::default();
    for p in points {
        s.fuel_g += p.fuel_gps * p.dt_s;
        s.battery_j += p.p_batt_w * p.dt_s;
        s.time_s += p.dt_s;
        s.cost += p.stage_cost;
    }
    s
}

/// A region's trajectory over its routes: `points` has one point per node of the region (the
/// last is the terminal node), `nodes[i]` the region-relative node where its i-th route starts.
fn region_result(
    campaign: &Campaign,
    mode: Mode,
    spec: &RegionSpec,
    points: &[TrajectoryPoint],
    backward_value: f64,
) -> RegionResult {
    let lhv = campaign.scenario.vehicle().engine.fuel_lhv_jpg;
    let ds = campaign.course.ds_m;
    let base = campaign.joins[spec.start];
    let mut legs = Vec::with_capacity(spec.end - spec.start);
    let mut total = Sums::default();
    for r in spec.start..spec.end {
        let (a, b) = (campaign.joins[r] - base, campaign.joins[r + 1] - base);
        let s = sums(&points[a..b]);
        total.fuel_g += s.fuel_g;
        total.battery_j += s.battery_j;
        total.time_s += s.time_s;
        total.cost += s.cost;
        legs.push(LegResult {
            route: r,
            fuel_g: s.fuel_g,
            battery_kwh: s.battery_j / J_PER_KWH,
            travel_time_s: s.time_s,
            distance_m: (b - a) as f64 * ds,
            soc_end: points[b].soc,
        });
    }
    let threshold = campaign.scenario.cost().soc_terminal + CD_MARGIN;
    let n = points.len() - 1;
    let cd_nodes = points.iter().position(|p| p.soc <= threshold).unwrap_or(n);
    let trace = if spec.trace {
        let mut energy_j = 0.0;
        points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let point = TracePoint {
                    s_m: i as f64 * ds,
                    v_mps: p.v_mps,
                    soc: p.soc,
                    energy_j,
                };
                energy_j += (p.fuel_gps * lhv + p.p_batt_w) * p.dt_s;
                point
            })
            .collect()
    } else {
        Vec::new()
    };
    RegionResult {
        key: spec.key.clone(),
        mode,
        start: spec.start,
        end: spec.end,
        energy_j: total.fuel_g * lhv + total.battery_j,
        fuel_g: total.fuel_g,
        battery_kwh: total.battery_j / J_PER_KWH,
        soc_end: points[n].soc,
        travel_time_s: total.time_s,
        distance_m: n as f64 * ds,
        cost: total.cost,
        backward_value,
        cd_distance_m: cd_nodes as f64 * ds,
        legs,
        trace,
    }
}

type Solved = (Vec<RegionResult>, u64, u64);
/// A chain's leg over one route: its points, backward value and refined backward work.
type LegSolved = Result<(Vec<TrajectoryPoint>, f64, u64), CampaignError>;

/// With the campaign's `refine` N > 1, the plan over routes `start..end` from `soc0` re-solved
/// on a SoC grid N times finer over its band (`dp::refine::refine_in_band`, as `phevlab solve
/// --refine N`), kept when cheaper; and the refined backward pass's work in coarse-stage
/// equivalents (stages × its SoC nodes / the coarse grid's). N = 1 returns `plan` unchanged.
fn refined(
    campaign: &Campaign,
    start: usize,
    end: usize,
    soc0: f64,
    plan: Trajectory,
) -> Result<(Trajectory, u64), CampaignError> {
    let n = campaign.file.refine;
    if n <= 1 {
        return Ok((plan, 0));
    }
    let p = problem(campaign, start, end);
    let band =
        refine_in_band(&p, soc0, n, &plan).map_err(|e| solve_error(campaign, start, end, e))?;
    let Some((fine, ctg, t)) = band else {
        return Ok((plan, 0));
    };
    let work = ctg.stats.stages as u64 * fine.grid.soc.n as u64 / p.grid.soc.n.max(1) as u64;
    Ok(if t.cost < plan.cost {
        (t, work)
    } else {
        (plan, work)
    })
}

/// One backward pass over `min(start)..end`, one forward pass from the full SoC at every start.
fn grouped(campaign: &Campaign, regions: &[RegionSpec]) -> Result<Solved, CampaignError> {
    let end = regions[0].end;
    let first = regions.iter().map(|r| r.start).min().expect("one region");
    let p = problem(campaign, first, end);
    let ctg = backward(
        &p,
        Terminal::SocAtLeast(campaign.scenario.cost().soc_terminal),
        storage_for(&p),
    )
    .map_err(|e| solve_error(campaign, first, end, e))?;
    let base = campaign.joins[first];
    let results: Vec<Result<(RegionResult, u64), CampaignError>> = regions
        .par_iter()
        .map(|spec| {
            let k0 = campaign.joins[spec.start] - base;
            let t = forward_from(&p, &ctg, k0, (campaign.soc_full, 0.0), &[])
                .map_err(|e| solve_error(campaign, spec.start, end, e))?;
            let stages = (t.points.len() - 1 + t.recomputed_stages) as u64;
            let (t, refined_stages) = refined(campaign, spec.start, end, campaign.soc_full, t)?;
            Ok((
                region_result(campaign, Mode::Grouped, spec, &t.points, t.backward_value),
                stages + refined_stages,
            ))
        })
        .collect();
    let mut out = Vec::with_capacity(regions.len());
    let mut stages = 0;
    for r in results {
        let (region, s) = r?;
        out.push(region);
        stages += s;
    }
    // Refined legs' backward stages count with the forward ones (in coarse-stage equivalents).
    Ok((out, ctg.stats.stages as u64, stages))
}

/// One chain per start, advanced together route by route: each route's backward pass is solved
/// once, then every chain that drives it runs its forward pass from its own SoC.
fn route_by_route(campaign: &Campaign, regions: &[RegionSpec]) -> Result<Solved, CampaignError> {
    // Chains: start → the furthest end asked for.
    let mut chains: Vec<(usize, usize)> = Vec::new();
    for r in regions {
        match chains.iter_mut().find(|(s, _)| *s == r.start) {
            Some(c) => c.1 = c.1.max(r.end),
            None => chains.push((r.start, r.end)),
        }
    }
    chains.sort_unstable();
    let first = chains.iter().map(|c| c.0).min().expect("one region");
    let last = chains.iter().map(|c| c.1).max().expect("one region");
    // Per chain: the points driven so far (the last is the current node).
    let mut driven: Vec<Vec<TrajectoryPoint>> = vec![Vec::new(); chains.len()];
    // Per chain: each route's backward value at the SoC it started from.
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); chains.len()];
    let mut backward_stages = 0u64;
    let mut forward_stages = 0u64;
    for route in first..last {
        let active: Vec<usize> = (0..chains.len())
            .filter(|&c| chains[c].0 <= route && route < chains[c].1)
            .collect();
        if active.is_empty() {
            continue;
        }
        let p = problem(campaign, route, route + 1);
        let ctg = backward(
            &p,
            Terminal::SocAtLeast(campaign.scenario.cost().soc_terminal),
            storage_for(&p),
        )
        .map_err(|e| solve_error(campaign, route, route + 1, e))?;
        backward_stages += ctg.stats.stages as u64;
        let legs: Vec<LegSolved> = active
            .par_iter()
            .map(|&c| {
                let soc = driven[c].last().map_or(campaign.soc_full, |p| p.soc);
                let t = forward_from(&p, &ctg, 0, (soc, 0.0), &[])
                    .map_err(|e| solve_error(campaign, route, route + 1, e))?;
                let (t, refined_stages) = refined(campaign, route, route + 1, soc, t)?;
                Ok((t.points, t.backward_value, refined_stages))
            })
            .collect();
        for (&c, leg) in active.iter().zip(legs) {
            let (leg, value, refined_stages) = leg?;
            values[c].push(value);
            forward_stages += (leg.len() - 1) as u64 + refined_stages;
            let chain = &mut driven[c];
            chain.pop(); // the previous route's terminal node is this route's first node
            chain.extend(leg);
        }
    }
    let out = regions
        .iter()
        .map(|spec| {
            let c = chains
                .iter()
                .position(|&(s, _)| s == spec.start)
                .expect("a chain per start");
            let n = campaign.joins[spec.end] - campaign.joins[spec.start];
            let value = values[c][..spec.end - spec.start].iter().sum();
            region_result(campaign, Mode::RouteByRoute, spec, &driven[c][..=n], value)
        })
        .collect();
    Ok((out, backward_stages, forward_stages))
}
