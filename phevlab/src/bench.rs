//! `phevlab bench`: timing commands (not tests). `bench sim` times the closed-loop simulator over
//! the thesis's modified MCT on one thread and, as the baseline measured in the same run, the
//! bare plant replaying that run's inputs open loop.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use shared::cycle::Cycle;
use shared::sim::run::simulate_open_loop;
use shared::sim::step::StepInput;
use shared::sim::{SimConfig, Simulator};

use crate::args;
use crate::bench_dp::DpBenchArgs;
use crate::say;
use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Time a full modified MCT (2,149 steps of 1 s) through driver, CD-CS EMS and plant (a few
    /// seconds with the default 2,000 runs).
    Sim(SimBenchArgs),
    /// Time the DP solver on the thesis grid over a week-long route, against the naive reference
    /// solver run in the same process (about a minute on two cores with the defaults, and up to
    /// three when they are shared: 0.9-3.8 ms a stage were measured; it prints its own estimate
    /// before it starts).
    Dp(DpBenchArgs),
    /// Claim+complete round trips per second of the coordinator (trivial jobs over loopback).
    Queue(crate::bench_queue::QueueBenchArgs),
    /// A campaign in this process and through the embedded service, one after the other in one
    /// run: wall, CPU, work per second and load for each, and their ratio.
    Campaign(crate::bench_campaign::CampaignBenchArgs),
}

#[derive(Debug, clap::Args)]
pub struct SimBenchArgs {
    /// Read udds.csv and hwfet.csv from this folder instead of the built-in EPA schedules.
    #[arg(long)]
    pub cycles_dir: Option<PathBuf>,
    /// Timed runs (after 10 % as many warm-up runs).
    #[arg(long, default_value_t = 2000, allow_negative_numbers = true,
          value_parser = |s: &str| args::RUNS.parse(s))]
    pub runs: usize,
    /// Initial SoC (0.5: CD then CS, both branches of the EMS run).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true,
          value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: f64,
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Sim(args) => bench_sim(args),
        BenchCommand::Dp(args) => crate::bench_dp::run(args),
        BenchCommand::Queue(args) => crate::bench_queue::run(args),
        BenchCommand::Campaign(args) => crate::bench_campaign::run(args),
    }
}

/// Median and minimum of `runs` timings of `f`, µs.
fn time_us(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..(runs / 10).max(1) {
        f();
    }
    let mut samples: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    (samples[samples.len() / 2], samples[0])
}

fn bench_sim(args: SimBenchArgs) -> anyhow::Result<()> {
    let vehicle = load_vehicle(args.vehicle.as_deref())?;
    let cycle =
        Cycle::resolve("mct", args.cycles_dir.as_deref()).context("reading the modified MCT")?;
    let config = SimConfig::for_vehicle(&vehicle);
    // Built once, as a study reuses it across runs; the runs below time only the loop.
    let simulator = Simulator::new(&vehicle);
    let reference = simulator.cycle(&cycle, args.soc0, &config)?;
    let s = &reference.series;
    let inputs: Vec<StepInput> = (0..s.len())
        .map(|i| StepInput {
            engine_radps: s.engine_radps[i],
            mga_torque_nm: s.mga_torque_nm[i],
            mgb_torque_nm: s.mgb_torque_nm[i],
            aux_w: config.aux_power_w,
            grade_rad: s.grade_rad[i],
            brake_n: s.brake_n[i],
        })
        .collect();
    let steps = s.len();
    let (load_before, cpu_before, started) = (
        crate::measure::load_average(),
        crate::measure::own_cpu_s(),
        Instant::now(),
    );
    let (closed_med, closed_min) = time_us(args.runs, || {
        let r = simulator.cycle(black_box(&cycle), black_box(args.soc0), &config);
        black_box(r.map(|r| r.metrics.fuel_g).unwrap_or(0.0));
    });
    let (open_med, open_min) = time_us(args.runs, || {
        let r = simulate_open_loop(
            &vehicle,
            black_box(&inputs),
            black_box(args.soc0),
            config.dt_s,
        );
        black_box(r.map(|r| r.metrics.fuel_g).unwrap_or(0.0));
    });
    let (wall_s, cpu_s) = (
        started.elapsed().as_secs_f64(),
        crate::measure::own_cpu_s() - cpu_before,
    );
    let load_after = crate::measure::load_average();
    if args.json {
        let out = serde_json::json!({
            "wall_s": wall_s,
            "cpu_s": cpu_s,
            "load_average_before": load_before,
            "load_average_after": load_after,
            "cycle": cycle.name,
            "steps": steps,
            "runs": args.runs,
            "closed_loop_us_per_run": closed_med,
            "closed_loop_us_per_run_min": closed_min,
            "closed_loop_ns_per_step": closed_med * 1e3 / steps as f64,
            "plant_only_us_per_run": open_med,
            "plant_only_us_per_run_min": open_min,
            "closed_over_plant": closed_med / open_med,
        });
        say!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        say!(
            "modified MCT, {steps} steps of {} s, {} runs on one thread (median, min):",
            config.dt_s,
            args.runs
        );
        say!("  closed loop (driver + CD-CS + plant)  {closed_med:8.1} µs/run  {closed_min:8.1} µs  ({:.0} ns/step)", closed_med * 1e3 / steps as f64);
        say!("  plant only (open-loop replay)         {open_med:8.1} µs/run  {open_min:8.1} µs  (baseline; ratio {:.2})", closed_med / open_med);
        say!("  both: {wall_s:.2} s wall, {cpu_s:.2} s CPU; load average {load_before} before, {load_after} after");
    }
    Ok(())
}
