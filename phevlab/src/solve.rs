//! `phevlab solve`: co-optimise speed and power split over a route (thesis ch. 3).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use shared::dp::{self, Storage};

use crate::args::{self, load_problem, CommonArgs};
use crate::output::{check_folder, Format, OutputFile};
use crate::say;

#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Route file (.yaml or .csv): distance-indexed speed limits, stops, optional grade.
    #[arg(long)]
    pub route: PathBuf,
    /// γ of Eq. (3.4): weight of energy against travel time, in [0, 1].
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| args::GAMMA.parse(s))]
    pub gamma: f64,
    /// Initial SoC, a fraction on the SoC grid.
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: f64,
    /// Grid file (default: the thesis grid, campaigns/grids/thesis.yaml).
    #[arg(long)]
    pub grid: Option<PathBuf>,
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the per-stage trajectory (.csv or .json by extension; - for standard output as CSV,
    /// the summary then goes to standard error).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the discretised problem (grids and per-condition transition tables) to this folder
    /// (created if missing).
    #[arg(long)]
    pub export_problem: Option<PathBuf>,
    /// Draw the trajectory (speed against the limit, SoC, engine and battery power) as SVG (.svg,
    /// or - for standard output).
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

pub fn run(args: SolveArgs) -> anyhow::Result<()> {
    // Every output is checked before the work starts.
    let out = args
        .out
        .as_deref()
        .map(|p| OutputFile::check("--out", p, &[Format::Csv, Format::Json]))
        .transpose()?;
    let svg = args
        .svg
        .as_deref()
        .map(|p| OutputFile::check("--svg", p, &[Format::Svg]))
        .transpose()?;
    if out.as_ref().is_some_and(OutputFile::is_stdout)
        && svg.as_ref().is_some_and(OutputFile::is_stdout)
    {
        anyhow::bail!("--out - and --svg - cannot both take standard output");
    }
    let export_dir = args
        .export_problem
        .as_deref()
        .map(|p| check_folder("--export-problem", p))
        .transpose()?;
    let problem = load_problem(&args.route, args.grid.as_deref(), &args.common, args.gamma)?;
    if let Some(dir) = &export_dir {
        let files = dp::export::export(&problem, dir)
            .with_context(|| format!("--export-problem {}: writing", dir.display()))?;
        eprintln!(
            "exported the discretised problem to {} ({} files)",
            dir.display(),
            files
        );
    }
    let storage = Storage::within(&problem, args.common.memory_mib << 20);
    let spinner = crate::progress::spinner(&format!(
        "solving {} stages of {} states × {} controls",
        problem.course.n_stages(),
        problem.grid.n_states(),
        problem.grid.n_controls()
    ));
    let started = Instant::now();
    let (ctg, trajectory) = dp::solve(&problem, args.soc0, storage)?;
    let solve_s = started.elapsed().as_secs_f64();
    spinner.finish_and_clear();
    let totals = trajectory.totals(problem.vehicle.engine.fuel_lhv_jpg);
    let summary_to_stderr = out.as_ref().is_some_and(OutputFile::is_stdout)
        || svg.as_ref().is_some_and(OutputFile::is_stdout);
    if let Some(out) = out {
        let text = match out.format() {
            Format::Json => serde_json::to_string_pretty(&trajectory.points)?,
            _ => trajectory.to_csv(),
        };
        out.write(text.as_bytes())?;
    }
    if let Some(svg) = svg {
        let title = format!(
            "{}: γ = {}, SoC0 = {:.1} %",
            problem.course.name,
            problem.cost.gamma,
            100.0 * args.soc0
        );
        svg.write(
            crate::plot::trajectory_svg(&title, &trajectory.points, &problem.course.limit_mps)
                .as_bytes(),
        )?;
    }
    let summary = serde_json::json!({
        "route": problem.course.name,
        "gamma": problem.cost.gamma,
        "fuel_g": totals.fuel_g,
        "battery_kwh": totals.battery_kwh,
        "total_mj": totals.total_mj,
        "travel_time_s": totals.travel_time_s,
        "distance_m": totals.distance_m,
        "soc_initial": totals.soc_initial,
        "soc_final": totals.soc_final,
        "cost": trajectory.cost,
        "backward_value": trajectory.backward_value,
        "stages": problem.course.n_stages(),
        "engine_on_stages": totals.engine_on_stages,
        "forward_backtracks": trajectory.backtracks,
        "distinct_conditions": ctg.stats.distinct_conditions,
        "backward_s": ctg.stats.wall_s,
        "forward_s": trajectory.forward_wall_s,
        "solve_s": solve_s,
        "cost_to_go_mib": ctg.bytes() as f64 / (1u64 << 20) as f64,
    });
    let text = if args.json {
        serde_json::to_string_pretty(&summary)?
    } else {
        let gap_pct = 100.0 * (trajectory.cost - trajectory.backward_value)
            / trajectory.backward_value.abs().max(f64::MIN_POSITIVE);
        [
            format!(
                "route            {}  ({} stages of {:.2} m)",
                problem.course.name,
                problem.course.n_stages(),
                problem.course.ds_m
            ),
            format!("gamma            {}", problem.cost.gamma),
            format!("fuel             {:.1} g", totals.fuel_g),
            format!("battery energy   {:.3} kWh", totals.battery_kwh),
            format!("total energy     {:.2} MJ", totals.total_mj),
            format!("travel time      {:.1} s", totals.travel_time_s),
            format!(
                "SoC              {:.2} % -> {:.2} %",
                100.0 * totals.soc_initial,
                100.0 * totals.soc_final
            ),
            format!(
                "cost J           {:.3} s: Eq. (3.4) summed along the trajectory driven above (the forward pass, at the exact state)",
                trajectory.cost
            ),
            format!(
                "backward value   {:.3} s: what the backward pass predicted from the start, interpolated on the grid ({gap_pct:+.2} % from J; finer grids close the gap)",
                trajectory.backward_value
            ),
            format!(
                "solve            {:.2} s (backward {:.2} s, forward {:.2} s)",
                solve_s, ctg.stats.wall_s, trajectory.forward_wall_s
            ),
        ]
        .join("\n")
    };
    if summary_to_stderr {
        eprintln!("{text}");
    } else {
        say!("{text}");
    }
    Ok(())
}
