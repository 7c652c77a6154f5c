//! What a campaign knows about its jobs and their results before it trusts them: a job (a
//! payload a coordinator stored, or one a worker was handed) must name regions of this week
//! with this campaign's keys; a result must answer its job exactly — its key, its regions in
//! order, one leg per route with the route's own length — with numbers that are finite,
//! non-negative where physics says so, within the SoC grid and within generous physical
//! bounds. The coordinator refuses any other completion (400) and re-checks what it stored
//! before assembling, so no stored result can make assembly index out of bounds.

use super::{Campaign, CampaignError, JobResult, JobSpec, Mode, RegionResult, RegionSpec};
use crate::units::J_PER_KWH;

/// Relative tolerance of quantities a result recomputes from its own parts (sums of legs,
/// energy from fuel and battery energy): the worker's arithmetic in another order.
const REL_TOL: f64 = 1e-9;

/// SoC tolerance at the grid's ends (the continuous state lands on a node within rounding).
const SOC_TOL: f64 = 1e-6;

/// A generous bound on any battery power, W (the pack of a heavy truck delivers less).
const MAX_BATTERY_POWER_W: f64 = 2e6;

/// A generous bound on the fuel rate, g/s (a 2 MW engine at 10 % efficiency).
const MAX_FUEL_RATE_GPS: f64 = 500.0;

/// A generous bound on one stage's duration, s.
const MAX_STAGE_S: f64 = 3_600.0;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= REL_TOL * a.abs().max(b.abs()) + 1e-9
}

impl Campaign {
    /// A job fits this campaign: at least one region, each within the week and keyed by this
    /// campaign's content, sorted, and a grouped job's regions sharing one end.
    pub fn check_job(&self, job: &JobSpec) -> Result<(), CampaignError> {
        let bad = |m: String| CampaignError::Results(format!("job {}: {m}", job.key));
        let n = self.week.routes.len();
        if job.regions.is_empty() {
            return Err(bad("a job with no regions".into()));
        }
        for r in &job.regions {
            if !(r.start < r.end && r.end <= n) {
                return Err(bad(format!(
                    "region {}..{} lies outside the week's {n} routes",
                    r.start, r.end
                )));
            }
            if r.key != self.region_key(job.mode, r.start, r.end, r.trace) {
                return Err(bad(format!(
                    "region {}..{} has a key of other content (a job of another campaign?)",
                    r.start, r.end
                )));
            }
        }
        if job.mode == Mode::Grouped && job.regions.windows(2).any(|w| w[0].end != w[1].end) {
            return Err(bad("a grouped job's regions share one end".into()));
        }
        Ok(())
    }

    /// Whether `result` answers `job` (checked with [`Campaign::check_job`] first) with
    /// physically possible numbers; the message names the first fault and where it is.
    pub fn check_result(&self, job: &JobSpec, result: &JobResult) -> Result<(), String> {
        self.check_job(job).map_err(|e| e.to_string())?;
        if result.key != job.key {
            return Err(format!(
                "key `{}` is not this job's `{}`",
                result.key, job.key
            ));
        }
        if result.regions.len() != job.regions.len() {
            return Err(format!(
                "{} region results for the job's {} regions",
                result.regions.len(),
                job.regions.len()
            ));
        }
        for (i, (got, want)) in result.regions.iter().zip(&job.regions).enumerate() {
            self.check_region(job.mode, want, got)
                .map_err(|m| format!("regions[{i}] ({}..{}): {m}", want.start, want.end))?;
        }
        let s = &result.stats;
        if !(s.wall_s.is_finite() && s.wall_s >= 0.0) {
            return Err(format!("stats.wall_s = {} is not a duration", s.wall_s));
        }
        Ok(())
    }

    fn check_region(
        &self,
        mode: Mode,
        want: &RegionSpec,
        got: &RegionResult,
    ) -> Result<(), String> {
        if got.key != want.key || got.start != want.start || got.end != want.end || got.mode != mode
        {
            return Err(format!(
                "answers region {} ({}..{}, {}), the job asked for {} ({}..{}, {})",
                got.key,
                got.start,
                got.end,
                got.mode.as_str(),
                want.key,
                want.start,
                want.end,
                mode.as_str()
            ));
        }
        let ds = self.course.ds_m;
        let grid = &self.scenario.grid().grid;
        let (soc_lo, soc_hi) = (
            grid.soc.min - SOC_TOL,
            grid.soc.value(grid.soc.n - 1) + SOC_TOL,
        );
        let v_max = grid.speed_mps.last();
        let lhv = self.scenario.vehicle().engine.fuel_lhv_jpg;
        let finite = [
            ("energy_j", got.energy_j),
            ("fuel_g", got.fuel_g),
            ("battery_kwh", got.battery_kwh),
            ("soc_end", got.soc_end),
            ("travel_time_s", got.travel_time_s),
            ("distance_m", got.distance_m),
            ("cost", got.cost),
            ("backward_value", got.backward_value),
            ("cd_distance_m", got.cd_distance_m),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!("{name} = {v} is not finite"));
        }
        let stages = self.joins[want.end] - self.joins[want.start];
        let distance = stages as f64 * ds;
        if !close(got.distance_m, distance) {
            return Err(format!(
                "distance_m = {} but its routes are {distance} m ({stages} stages of {ds} m)",
                got.distance_m
            ));
        }
        plausible(
            "",
            got.fuel_g,
            got.battery_kwh,
            got.travel_time_s,
            distance,
            stages,
            v_max,
        )?;
        soc_in("soc_end", got.soc_end, soc_lo, soc_hi)?;
        if !(0.0..=distance).contains(&got.cd_distance_m) {
            return Err(format!(
                "cd_distance_m = {} is outside [0, {distance}] m",
                got.cd_distance_m
            ));
        }
        let energy = got.fuel_g * lhv + got.battery_kwh * J_PER_KWH;
        if !close(got.energy_j, energy) {
            return Err(format!(
                "energy_j = {} is not fuel·LHV + battery energy ({energy} J)",
                got.energy_j
            ));
        }
        let routes = want.end - want.start;
        if got.legs.len() != routes {
            return Err(format!("{} legs for its {routes} routes", got.legs.len()));
        }
        let (mut fuel, mut battery, mut time) = (0.0, 0.0, 0.0);
        for (l, (leg, route)) in got.legs.iter().zip(want.start..want.end).enumerate() {
            let at = |m: String| format!("legs[{l}]: {m}");
            if leg.route != route {
                return Err(at(format!(
                    "route {} where route {route} is driven",
                    leg.route
                )));
            }
            let leg_stages = self.joins[route + 1] - self.joins[route];
            let leg_distance = leg_stages as f64 * ds;
            for (name, v) in [
                ("fuel_g", leg.fuel_g),
                ("battery_kwh", leg.battery_kwh),
                ("travel_time_s", leg.travel_time_s),
                ("distance_m", leg.distance_m),
                ("soc_end", leg.soc_end),
            ] {
                if !v.is_finite() {
                    return Err(at(format!("{name} = {v} is not finite")));
                }
            }
            if !close(leg.distance_m, leg_distance) {
                return Err(at(format!(
                    "distance_m = {} but route {route} is {leg_distance} m",
                    leg.distance_m
                )));
            }
            plausible(
                "",
                leg.fuel_g,
                leg.battery_kwh,
                leg.travel_time_s,
                leg_distance,
                leg_stages,
                v_max,
            )
            .map_err(at)?;
            soc_in("soc_end", leg.soc_end, soc_lo, soc_hi).map_err(at)?;
            fuel += leg.fuel_g;
            battery += leg.battery_kwh;
            time += leg.travel_time_s;
        }
        for (name, total, sum) in [
            ("fuel_g", got.fuel_g, fuel),
            ("battery_kwh", got.battery_kwh, battery),
            ("travel_time_s", got.travel_time_s, time),
        ] {
            if !close(total, sum) {
                return Err(format!(
                    "{name} = {total} is not the sum of its legs ({sum})"
                ));
            }
        }
        let last = got.legs.last().map_or(got.soc_end, |l| l.soc_end);
        if got.soc_end != last {
            return Err(format!(
                "soc_end = {} is not its last leg's ({last})",
                got.soc_end
            ));
        }
        if want.trace {
            if got.trace.len() != stages + 1 {
                return Err(format!(
                    "a trace of {} points for its {} nodes",
                    got.trace.len(),
                    stages + 1
                ));
            }
            for (k, p) in got.trace.iter().enumerate() {
                let at = |m: String| format!("trace[{k}]: {m}");
                if !close(p.s_m, k as f64 * ds) {
                    return Err(at(format!(
                        "s_m = {} is not node {k} ({} m)",
                        p.s_m,
                        k as f64 * ds
                    )));
                }
                if !(p.v_mps >= 0.0 && p.v_mps <= v_max * (1.0 + REL_TOL) + 1e-9) {
                    return Err(at(format!("v_mps = {} is outside [0, {v_max}]", p.v_mps)));
                }
                soc_in("soc", p.soc, soc_lo, soc_hi).map_err(at)?;
                if !p.energy_j.is_finite() {
                    return Err(at(format!("energy_j = {} is not finite", p.energy_j)));
                }
            }
        } else if !got.trace.is_empty() {
            return Err(format!(
                "a trace of {} points the job did not ask for",
                got.trace.len()
            ));
        }
        Ok(())
    }
}

fn soc_in(name: &str, soc: f64, lo: f64, hi: f64) -> Result<(), String> {
    if soc >= lo && soc <= hi {
        Ok(())
    } else {
        Err(format!(
            "{name} = {soc} is outside the SoC grid [{:.4}, {:.4}]",
            lo + SOC_TOL,
            hi - SOC_TOL
        ))
    }
}

/// Totals of `stages` stages over `distance_m` are physically possible: no negative fuel or
/// time, no speed above the grid's, no stage longer than an hour, no fuel rate or battery
/// power beyond generous bounds.
fn plausible(
    at: &str,
    fuel_g: f64,
    battery_kwh: f64,
    time_s: f64,
    distance_m: f64,
    stages: usize,
    v_max_mps: f64,
) -> Result<(), String> {
    if fuel_g < 0.0 {
        return Err(format!("{at}fuel_g = {fuel_g} is negative"));
    }
    let fastest = distance_m / v_max_mps.max(f64::MIN_POSITIVE) * (1.0 - 1e-6);
    let slowest = stages as f64 * MAX_STAGE_S;
    if !(time_s >= fastest && time_s <= slowest) {
        return Err(format!(
            "{at}travel_time_s = {time_s} is outside [{fastest:.3}, {slowest}] s (its distance at \
             the grid's top speed, an hour a stage)"
        ));
    }
    if fuel_g > MAX_FUEL_RATE_GPS * time_s {
        return Err(format!(
            "{at}fuel_g = {fuel_g} is more than {MAX_FUEL_RATE_GPS} g/s over {time_s} s"
        ));
    }
    if battery_kwh.abs() * J_PER_KWH > MAX_BATTERY_POWER_W * time_s {
        return Err(format!(
            "{at}battery_kwh = {battery_kwh} is more than {} kW over {time_s} s",
            MAX_BATTERY_POWER_W / 1e3
        ));
    }
    Ok(())
}
