//! `phevlab bench dp`: the DP solver on the thesis grid over a week-long route built from the
//! shipped routes, timed against the naive reference solver in the same process.
//!
//! The week: Route 19, the short urban route and the mixed highway route in turn (urban,
//! suburban and 65-mph driving, stops every few hundred metres), concatenated until the requested
//! number of stages and cut there (the cut is an end at rest).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use shared::dp::problem::GridSpec;
use shared::dp::{self, naive, CostOptions, Course, Scenario, Storage, Terminal};
use shared::route::Route;

use crate::args;
use crate::say;
use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, clap::Args)]
pub struct DpBenchArgs {
    /// Stages of the benchmark route (39,300 ≈ the thesis's week of driving at ds = 10 m).
    #[arg(long, default_value_t = 39_300, allow_negative_numbers = true,
          value_parser = |s: &str| args::BENCH_STAGES.parse(s))]
    pub stages: usize,
    /// Stages the naive reference solver runs, split over three windows a quarter, half and
    /// three quarters into the week (it is about two orders of magnitude slower).
    #[arg(long, default_value_t = 6, allow_negative_numbers = true,
          value_parser = |s: &str| args::NAIVE_STAGES.parse(s))]
    pub naive_stages: usize,
    /// γ of the benchmark problem.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true,
          value_parser = args::number)]
    pub gamma: f64,
    /// Initial SoC of the forward pass (70 %: where the campaigns and Table 3.1's CD runs start).
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true,
          value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: f64,
    /// Folder of the shipped routes the week is built from.
    #[arg(long, default_value = "campaigns/routes")]
    pub routes_dir: PathBuf,
    /// Memory for stored cost-to-go tables, MiB (beyond it: checkpoints).
    #[arg(long, default_value_t = 1024, allow_negative_numbers = true,
          value_parser = |s: &str| args::MEMORY_MIB.parse(s))]
    pub memory_mib: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The benchmark week: shipped routes in turn until `stages` stages of 10 m.
pub fn week_course(dir: &std::path::Path, stages: usize) -> anyhow::Result<Course> {
    let names = [
        "route19.yaml",
        "short-urban.yaml",
        "mixed-highway.yaml",
        "short-urban.yaml",
    ];
    let parts: Vec<Route> = names
        .iter()
        .map(|n| {
            Route::from_file(&dir.join(n))
                .with_context(|| format!("loading {}", dir.join(n).display()))
        })
        .collect::<Result<_, _>>()?;
    let mut week = Vec::new();
    let mut length = 0.0;
    while length < stages as f64 * 10.0 {
        let part = &parts[week.len() % parts.len()];
        length += part.length_m;
        week.push(part.clone());
    }
    let route = Route::concat("benchmark week", &week);
    let full = Course::from_route(&route, 10.0)?;
    let mut course = full.slice(0, stages.min(full.n_stages()));
    *course.limit_mps.last_mut().expect("a course has nodes") = 0.0;
    course.name = format!(
        "benchmark week ({stages} stages, {:.0} km)",
        course.length_m() / 1e3
    );
    Ok(course)
}

/// The naive reference's time per stage over the fast solver's, roughly (for the estimate only;
/// the run measures the real ratio).
const NAIVE_OVER_FAST: usize = 100;

/// Peak resident memory of this process, MiB (Linux), if known.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub fn run(args: DpBenchArgs) -> anyhow::Result<()> {
    if args.naive_stages > args.stages {
        bail!(
            "--naive-stages {} exceeds --stages {}; the naive windows lie inside the week",
            args.naive_stages,
            args.stages
        );
    }
    let vehicle = load_vehicle(None)?;
    let course = week_course(&args.routes_dir, args.stages)?;
    let scenario = Scenario::new(vehicle, GridSpec::thesis(), &CostOptions::new(args.gamma))?;
    let problem = scenario.problem(course);
    let threads = rayon::current_num_threads();
    let storage = Storage::within(&problem, args.memory_mib << 20);

    // How long it will take, from short passes over four windows spread over the week (the
    // routes differ: urban stages are cheaper than 65-mph ones), extrapolated to every stage.
    let n = problem.course.n_stages();
    let window = (n / 4).clamp(1, 50);
    let t = Instant::now();
    let mut sampled = 0;
    for quarter in 0..4 {
        let start = (n * quarter / 4).min(n - window);
        let mut course = problem.course.slice(start, start + window);
        if let Some(end) = course.limit_mps.last_mut() {
            *end = 0.0;
        }
        let sample = scenario.problem(course);
        dp::backward(
            &sample,
            Terminal::SocAtLeast(problem.cost.soc_terminal),
            Storage::within(&sample, args.memory_mib << 20),
        )?;
        sampled += window;
    }
    let per_stage_s = t.elapsed().as_secs_f64() / sampled as f64;
    let estimate_s = per_stage_s * (n + NAIVE_OVER_FAST * args.naive_stages) as f64;
    eprintln!(
        "bench dp: {n} stages on {threads} threads; about {estimate_s:.0} s at the present load (from {sampled} stages in four windows at {:.2} ms a stage; a busier machine takes longer)",
        per_stage_s * 1e3
    );

    let spinner = crate::progress::spinner(&format!(
        "backward and forward pass over {} stages (about {estimate_s:.0} s in all)",
        problem.course.n_stages()
    ));
    let load_before = crate::measure::load_average();
    let cpu_before = crate::measure::own_cpu_s();
    let started = Instant::now();
    let ctg = dp::backward(
        &problem,
        Terminal::SocAtLeast(problem.cost.soc_terminal),
        storage,
    )?;
    let backward_s = started.elapsed().as_secs_f64();
    let trajectory = dp::forward(&problem, &ctg, args.soc0)?;
    let wall_s = started.elapsed().as_secs_f64();
    let cpu_s = crate::measure::own_cpu_s() - cpu_before;
    let load_after = crate::measure::load_average();
    spinner.set_message(format!("naive reference over {} stages", args.naive_stages));
    let totals = trajectory.totals(problem.vehicle.engine.fuel_lhv_jpg);

    // The naive reference over windows spread over the week (a quarter, half and three
    // quarters in), each started from the fast solver's table at the window's end: same problem,
    // same inputs, so the tables must agree. The fast solver's time on the same stages comes from
    // the week's pass, so the ratio compares like with like.
    let per_window = args.naive_stages.div_ceil(3).max(1);
    let mut naive_s = 0.0;
    let mut fast_window_s = 0.0;
    let mut max_rel_diff: f64 = 0.0;
    let mut windows = Vec::new();
    for quarter in 1..=3 {
        let k_start = n * quarter / 4;
        let k_end = (k_start + per_window).min(n);
        let Some(at_end) = ctg.table(k_end) else {
            bail!("the benchmark needs every table stored: raise --memory-mib")
        };
        let t = Instant::now();
        let naive_ctg = naive::backward_window(&problem, k_start, k_end, at_end.to_vec())?;
        naive_s += t.elapsed().as_secs_f64();
        // The fast solver's own time on the same stages, from the week's pass.
        fast_window_s += ctg.stats.stage_wall_s[k_start..k_end]
            .iter()
            .map(|&t| f64::from(t))
            .sum::<f64>();
        for k in k_start..k_end {
            let (a, b) = (
                naive_ctg.table(k).expect("naive keeps all"),
                ctg.table(k).expect("stored"),
            );
            for (x, y) in a.iter().zip(b) {
                if x.is_finite() || y.is_finite() {
                    max_rel_diff = max_rel_diff.max((x - y).abs() / x.abs().max(1.0));
                }
            }
        }
        windows.push([k_start, k_end]);
    }
    spinner.finish_and_clear();
    let window_stages = (per_window * 3) as f64;
    let grid_evals = ctg.stats.grid_evaluations as f64;
    let fast_per_stage = ctg.stats.wall_s / ctg.stats.stages as f64;
    let naive_per_stage = naive_s / window_stages;
    let fast_window_per_stage = fast_window_s / window_stages;
    let out = serde_json::json!({
        "route": problem.course.name,
        "stages": n,
        "soc0": args.soc0,
        "gamma": problem.cost.gamma,
        "threads": threads,
        "grid": "thesis (§3.2): 57 SoC × 31 speed states, 28 accelerations (+ exact stop) × 20 engine powers",
        "kernel": dp::Kernel::get().name(),
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "load_average_before": load_before,
        "load_average_after": load_after,
        "backward_s": backward_s,
        "forward_s": trajectory.forward_wall_s,
        "forward_backtracks": trajectory.backtracks,
        "recomputed_stages": trajectory.recomputed_stages,
        "distinct_conditions": ctg.stats.distinct_conditions,
        "ns_per_eval": ctg.stats.wall_s * 1e9 / grid_evals,
        "ns_per_inner_eval": ctg.stats.wall_s * 1e9 / ctg.stats.inner_evaluations as f64,
        "inner_fraction": ctg.stats.inner_evaluations as f64 / grid_evals,
        "fast_s_per_stage": fast_per_stage,
        "naive_stages": args.naive_stages,
        "naive_windows": windows,
        "fast_window_s_per_stage": fast_window_per_stage,
        "naive_max_relative_difference": max_rel_diff,
        "naive_s_per_stage": naive_per_stage,
        "ratio_to_naive": naive_per_stage / fast_window_per_stage,
        "cost_to_go_mib": ctg.bytes() as f64 / (1u64 << 20) as f64,
        "peak_rss_mib": peak_rss_mib(),
        "fuel_g": totals.fuel_g,
        "battery_kwh": totals.battery_kwh,
        "travel_time_s": totals.travel_time_s,
        "cost": trajectory.cost,
        "backward_value": trajectory.backward_value,
    });
    if args.json {
        say!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        say!(
            "{}: γ {}, from rest at SoC0 {:.0} % (where campaigns start)",
            problem.course.name,
            problem.cost.gamma,
            100.0 * args.soc0
        );
        say!(
            "  threads                {threads} (kernel {})",
            dp::Kernel::get().name()
        );
        say!(
            "  wall                   {wall_s:.2} s (backward {backward_s:.2} s, forward {:.2} s)",
            trajectory.forward_wall_s
        );
        say!(
            "  CPU                    {cpu_s:.2} s user + system ({:.2} cores busy); load average {load_before} before, {load_after} after",
            cpu_s / wall_s
        );
        say!("  per stage, whole week  {:.3} ms", fast_per_stage * 1e3);
        say!(
            "  per stage, {} windows  {:.3} ms fast, {:.1} ms naive: ratio {:.0}×; tables agree to {:.1e}",
            windows.len(),
            fast_window_per_stage * 1e3,
            naive_per_stage * 1e3,
            naive_per_stage / fast_window_per_stage,
            max_rel_diff
        );
        say!(
            "  ns per grid evaluation {:.2} (dpm.m evaluates {} a stage)",
            ctg.stats.wall_s * 1e9 / grid_evals,
            problem.grid.n_states() * problem.grid.n_controls()
        );
        say!(
            "  cost-to-go stored      {:.0} MiB; peak RSS {:.0} MiB",
            ctg.bytes() as f64 / (1u64 << 20) as f64,
            peak_rss_mib().unwrap_or(f64::NAN)
        );
        say!(
            "  trajectory             {:.0} g fuel, {:.2} kWh, {:.0} s",
            totals.fuel_g,
            totals.battery_kwh,
            totals.travel_time_s
        );
    }
    Ok(())
}
