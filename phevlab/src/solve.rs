//! `phevlab solve`: co-optimise speed and power split over a route (thesis ch. 3).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use shared::dp::{self, refine, Storage};

use crate::args::{self, load_problem, CommonArgs};
use crate::output::{check_folder, Format, OutputFile};
use crate::say;

#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Route file (.yaml or .csv): distance-indexed speed limits, stops, optional grade.
    #[arg(long)]
    pub route: PathBuf,
    /// γ of Eq. (3.4): weight of energy against travel time, in [0, 1].
    #[arg(long, allow_negative_numbers = true, value_parser = args::number)]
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
    /// (created if missing): the problem the reported plan was solved on, so the band-refined
    /// grid when --refine kept its plan (--refine 1 exports the grid as given).
    #[arg(long)]
    pub export_problem: Option<PathBuf>,
    /// Draw the trajectory (speed against the limit, SoC, engine and battery power) as SVG (.svg,
    /// or - for standard output).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Also solve on a SoC grid this many times finer (same range) and report how far the plan
    /// is from that optimum (the convergence check of the optimality gap); 0 = off.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true,
          value_parser = |s: &str| args::REFINEMENT.parse(s))]
    pub check_gap: usize,
    /// Re-solve on a SoC grid this many times finer over the band the plan lives in (from the
    /// window's floor to the plan's highest SoC plus 2.5 %) and keep that plan when it is cheaper
    /// and stays clear of the band's top: the same problem on a finer grid where it matters, at
    /// the cost of about one more solve; 1 = off. (`shared::dp::refine`.)
    #[arg(long, default_value_t = shared::dp::refine::DEFAULT_REFINEMENT, allow_negative_numbers = true,
          value_parser = |s: &str| args::REFINEMENT.parse(s))]
    pub refine: usize,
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
    let storage = Storage::within(&problem, args.common.memory_mib << 20);
    let spinner = crate::progress::spinner(&format!(
        "solving {} stages of {} states × {} controls",
        problem.course.n_stages(),
        problem.grid.n_states(),
        problem.grid.n_controls()
    ));
    let started = Instant::now();
    let solved = refine::solve_refined(&problem, args.soc0, args.refine, storage);
    let solve_s = started.elapsed().as_secs_f64();
    spinner.finish_and_clear();
    if let Some(dir) = &export_dir {
        // The problem the reported plan was solved on, with its boundary knots (the problem
        // alone when there is no solution).
        let (exported, ctg, refined) = match &solved {
            Ok(s) => (&s.problem, Some(&s.cost_to_go), s.refined),
            Err(_) => (&problem, None, false),
        };
        let files = dp::export::export(exported, ctg, dir)
            .with_context(|| format!("--export-problem {}: writing", dir.display()))?;
        eprintln!(
            "exported the discretised problem{} to {} ({} files)",
            if refined {
                " (the band-refined SoC grid the reported plan was solved on; --refine 1 exports the grid as given)"
            } else {
                ""
            },
            dir.display(),
            files
        );
    }
    let solution = solved?;
    let (ctg, trajectory, coarse_cost) = (
        &solution.cost_to_go,
        &solution.trajectory,
        solution.coarse_cost,
    );
    let refined_grid = solution.refined.then_some(&solution.problem.grid);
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
    // The gap the solve certifies by itself: the plan's cost (exact dynamics, forward) against
    // the backward pass's interpolated value at the start.
    let certified_gap = refine::certified_gap(trajectory);
    let check = if args.check_gap > 1 {
        Some(
            refine::check_gap(&problem, args.soc0, args.check_gap, storage)
                .context("--check-gap: the finer solve")?,
        )
    } else {
        None
    };
    let summary = shared::dp::refine::solve_summary(
        &problem,
        &solution,
        check.as_ref().map(|c| (args.check_gap, c)),
        solve_s,
    );
    let text = if args.json {
        // As a `Value`: sorted keys, the order this command has always printed.
        serde_json::to_string_pretty(&serde_json::to_value(&summary)?)?
    } else {
        let mut lines = vec![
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
                "backward value   {:.3} s: what the backward pass predicted from the start, interpolated on the grid",
                trajectory.backward_value
            ),
        ];
        if let Some(g) = refined_grid {
            lines.push(format!(
                "refined          on SoC {:.2}-{:.2} % every {:.4} % (thesis-grid plan {:.3} s)",
                100.0 * g.soc.min,
                100.0 * g.soc.max(),
                100.0 * g.soc.step,
                coarse_cost
            ));
        }
        lines.push(format!(
            "optimality gap   {:.3} % certified (|J - backward value| / J)",
            100.0 * certified_gap
        ));
        if let Some(c) = &check {
            lines.push(format!(
                "check-gap        {:.3} % above the optimum on a {}× finer SoC grid (step {:.4} %: cost {:.3} s, backward value {:.3} s)",
                100.0 * (trajectory.cost - c.fine_cost) / c.fine_cost,
                args.check_gap,
                100.0 * c.soc_step,
                c.fine_cost,
                c.fine_backward_value
            ));
        }
        lines.push(format!(
            "solve            {:.2} s (backward {:.2} s, forward {:.2} s)",
            solve_s, ctg.stats.wall_s, trajectory.forward_wall_s
        ));
        lines.join("\n")
    };
    if summary_to_stderr {
        eprintln!("{text}");
    } else {
        say!("{text}");
    }
    Ok(())
}
