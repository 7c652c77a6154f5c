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

use crate::simulate::DEFAULT_CYCLES_DIR;
use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Time a full modified MCT (2,149 steps of 1 s) through driver, CD-CS EMS and plant.
    Sim(SimBenchArgs),
    /// Time the DP solver on the thesis grid over a week-long route, against the naive reference
    /// solver run in the same process.
    Dp(DpBenchArgs),
    /// Claim+complete round trips per second of the coordinator (trivial jobs over loopback).
    Queue(crate::bench_queue::QueueBenchArgs),
}

#[derive(Debug, clap::Args)]
pub struct DpBenchArgs {
    /// Stages of the benchmark route (39,300 ≈ the thesis's week of driving at ds = 10 m).
    #[arg(long, default_value_t = 39_300)]
    pub stages: usize,
    /// Stages the naive reference solver runs, split over three windows a quarter, half and
    /// three quarters into the week (it is about two orders of magnitude slower).
    #[arg(long, default_value_t = 6)]
    pub naive_stages: usize,
    /// γ of the benchmark problem.
    #[arg(long, default_value_t = 0.5)]
    pub gamma: f64,
    /// Initial SoC of the forward pass (70 %: where the campaigns and Table 3.1's CD runs start).
    #[arg(long, default_value_t = 0.7)]
    pub soc0: f64,
    /// Folder of the shipped routes the week is built from.
    #[arg(long, default_value = "campaigns/routes")]
    pub routes_dir: PathBuf,
    /// Memory for stored cost-to-go tables, MiB (beyond it: checkpoints).
    #[arg(long, default_value_t = 1024)]
    pub memory_mib: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct SimBenchArgs {
    /// Folder holding udds.csv and hwfet.csv.
    #[arg(long, default_value = DEFAULT_CYCLES_DIR)]
    pub cycles_dir: PathBuf,
    /// Timed runs (after 10 % as many warm-up runs).
    #[arg(long, default_value_t = 2000)]
    pub runs: usize,
    /// Initial SoC (0.5: CD then CS, both branches of the EMS run).
    #[arg(long, default_value_t = 0.5)]
    pub soc0: f64,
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
    let cycle = Cycle::resolve("mct", &args.cycles_dir).context("reading the modified MCT")?;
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
            aux_w: config.aux_w,
            grade_rad: s.grade_rad[i],
            brake_n: s.brake_n[i],
        })
        .collect();
    let steps = s.len();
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
    if args.json {
        let out = serde_json::json!({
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
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "modified MCT, {steps} steps of {} s, {} runs on one thread (median, min):",
            config.dt_s, args.runs
        );
        println!("  closed loop (driver + CD-CS + plant)  {closed_med:8.1} µs/run  {closed_min:8.1} µs  ({:.0} ns/step)", closed_med * 1e3 / steps as f64);
        println!("  plant only (open-loop replay)         {open_med:8.1} µs/run  {open_min:8.1} µs  (baseline; ratio {:.2})", closed_med / open_med);
    }
    Ok(())
}
