//! `phevlab pareto`, `phevlab study table31`, `phevlab compare`: the studies of thesis §3.3
//! (Pareto fronts of Figs. 3.7/3.12/3.17, Table 3.1, Table 3.2) on top of `shared::dp::studies`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use shared::dp::studies::{
    self, CompareSettings, DpLimits, Front, TimeBasis, TABLE31_GAMMAS, TABLE31_SOC0,
};
use shared::dp::Problem;
use shared::protocol::study::{Comparison, Reach, Table31Cell};

use crate::args::{self, load_problem, load_route, CommonArgs, DriverArg};
use crate::output::{Format, OutputFile};
use crate::say;

mod svg;

#[derive(Debug, clap::Args)]
pub struct ParetoArgs {
    /// Route file (.yaml or .csv).
    #[arg(long)]
    pub route: PathBuf,
    /// Initial SoC(s), fractions on the SoC grid; several (comma-separated) draw one front each,
    /// as Figs. 3.7/3.12/3.17.
    #[arg(long, value_delimiter = ',', required = true, allow_negative_numbers = true,
          value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: Vec<f64>,
    /// γ's of Eq. (3.4), comma-separated, each in [0, 1].
    #[arg(
        long,
        value_delimiter = ',',
        // `studies::PARETO_GAMMAS` (a test holds them equal), written out for the help line.
        default_value = "0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9",
        allow_negative_numbers = true,
        value_parser = args::number
    )]
    pub gammas: Vec<f64>,
    /// Grid file (default: the thesis grid).
    #[arg(long)]
    pub grid: Option<PathBuf>,
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the fronts as an SVG picture (travel time vs total energy, fuel, battery energy);
    /// .svg, or - for standard output.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

#[derive(Debug, clap::Subcommand)]
pub enum StudyCommand {
    /// Table 3.1: γ 0.1/0.4/0.7 × SoC0 70/35/26 %, beside the thesis's values for its route.
    Table31(Table31Args),
}

#[derive(Debug, clap::Args)]
pub struct Table31Args {
    /// Route file (.yaml or .csv).
    #[arg(long)]
    pub route: PathBuf,
    /// The band refinement of `phevlab solve --refine` (same default), so a cell is the plan
    /// `solve` reports for the same problem; 1 = off.
    #[arg(long, default_value_t = shared::dp::refine::DEFAULT_REFINEMENT, allow_negative_numbers = true,
          value_parser = |s: &str| args::REFINEMENT.parse(s))]
    pub refine: usize,
    /// Grid file (default: the thesis grid).
    #[arg(long)]
    pub grid: Option<PathBuf>,
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeBasisArg {
    /// Match the baseline's moving time (its standstill at stops left out; the DP's stops take no time).
    Moving,
    /// Match the baseline's whole travel time, standstill included.
    Total,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DpLimitsArg {
    /// The route's speed limits (the thesis's DP).
    Route,
    /// The route's limits × the baseline driver's desired-speed factor (aggressive 1.08, relaxed 0.92).
    DriverDesired,
}

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Route file (.yaml or .csv), driven by the baseline and optimised by the DP.
    #[arg(long)]
    pub route: PathBuf,
    /// Initial SoC, a fraction on the SoC grid and within the battery's window.
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: f64,
    /// Baseline route driver (IDM) style.
    #[arg(long, value_enum, default_value_t = DriverArg::Normal)]
    pub driver: DriverArg,
    /// Which baseline time the DP is matched to (and the baseline's J summed over).
    #[arg(long, value_enum, default_value_t = TimeBasisArg::Moving)]
    pub time_basis: TimeBasisArg,
    /// Speed limits the DP keeps to.
    #[arg(long, value_enum, default_value_t = DpLimitsArg::Route)]
    pub dp_limits: DpLimitsArg,
    /// Time step of the baseline simulation, s (0.1 s by default: the closer match to the DP's
    /// space-discretised model, see shared::dp::studies::DEFAULT_BASELINE_DT_S).
    #[arg(long, default_value_t = studies::DEFAULT_BASELINE_DT_S, allow_negative_numbers = true,
          value_parser = |s: &str| args::DT_S.parse(s))]
    pub baseline_dt_s: f64,
    /// Travel-time tolerance of the γ bisection, s.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true,
          value_parser = |s: &str| args::TOLERANCE_S.parse(s))]
    pub tol_s: f64,
    /// Grid file (default: the thesis grid).
    #[arg(long)]
    pub grid: Option<PathBuf>,
    /// (--aux-w also sets the baseline drive's auxiliary power, so both draw the same P_aux.)
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn template(route: &Path, grid: Option<&Path>, common: &CommonArgs) -> anyhow::Result<Problem> {
    // γ is replaced per solve; 0.5 only makes the template valid.
    load_problem(route, grid, common, 0.5)
}

pub fn run_pareto(args: ParetoArgs) -> anyhow::Result<()> {
    let svg_out = args
        .svg
        .as_deref()
        .map(|p| OutputFile::check("--svg", p, &[Format::Svg]))
        .transpose()?;
    // Every γ is checked before the first solve (the check `Problem::with_gamma` makes).
    for &gamma in &args.gammas {
        args.common.options(gamma).check()?;
    }
    let problem = template(&args.route, args.grid.as_deref(), &args.common)?;
    let mut fronts = Vec::with_capacity(args.soc0.len());
    let bar = crate::progress::bar(
        (args.soc0.len() * args.gammas.len()) as u64,
        "γ sweep, solves",
    );
    for &soc0 in &args.soc0 {
        let mut points = Vec::with_capacity(args.gammas.len());
        for &gamma in &args.gammas {
            bar.set_message(format!("γ sweep: SoC0 {soc0}, γ {gamma}"));
            points.extend(
                studies::gamma_sweep(&problem, soc0, &[gamma])
                    .with_context(|| format!("γ sweep from SoC0 = {soc0}"))?,
            );
            bar.inc(1);
        }
        fronts.push(Front { soc0, points });
    }
    bar.finish_and_clear();
    if let Some(out) = svg_out {
        let target = out.describe();
        let to_stdout = out.is_stdout();
        out.write(svg::pareto_svg(&problem.course.name, &fronts).as_bytes())?;
        if to_stdout {
            eprintln!("the table is left out: --svg - took standard output");
            return Ok(());
        }
        eprintln!("wrote {target}");
    }
    if args.json {
        // As a `Value`: sorted keys, the order this command has always printed.
        let report = serde_json::to_value(studies::pareto_report(&problem, &args.gammas, fronts))?;
        say!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    say!(
        "Pareto fronts of {} (ṁ_norm {} g/s, SoC_T {:.1} %, P_aux {:.0} W)",
        problem.course.name,
        problem.cost.fuel_norm_gps,
        100.0 * problem.cost.soc_terminal,
        problem.cost.aux_power_w
    );
    for front in &fronts {
        say!();
        say!("SoC0 = {:.1} %", 100.0 * front.soc0);
        say!(
            "  {:>5}  {:>15}  {:>8}  {:>13}  {:>14}  {:>13}  {:>8}  {:>9}",
            "γ",
            "travel time [s]",
            "fuel [g]",
            "battery [kWh]",
            "total [MJ]",
            "final SoC [%]",
            "J [s]",
            "engine on"
        );
        for p in &front.points {
            say!(
                "  {:>5}  {:>15.1}  {:>8.1}  {:>13.3}  {:>14.2}  {:>13.2}  {:>8.2}  {:>9}",
                p.gamma,
                p.travel_time_s,
                p.fuel_g,
                p.battery_kwh,
                p.total_mj,
                100.0 * p.soc_final,
                p.cost,
                p.engine_on_stages
            );
        }
    }
    Ok(())
}

pub fn run_study(cmd: StudyCommand) -> anyhow::Result<()> {
    match cmd {
        StudyCommand::Table31(args) => run_table31(args),
    }
}

fn driver_of_gamma(gamma: f64) -> &'static str {
    match gamma {
        g if g < 0.25 => "Aggressive",
        g if g < 0.55 => "Normal",
        _ => "Relaxed",
    }
}

fn run_table31(args: Table31Args) -> anyhow::Result<()> {
    let problem = template(&args.route, args.grid.as_deref(), &args.common)?;
    eprintln!(
        "solving {} × {} cells ...",
        TABLE31_SOC0.len(),
        TABLE31_GAMMAS.len()
    );
    let spinner = crate::progress::spinner("Table 3.1: 9 solves");
    let cells: Vec<Table31Cell> = studies::table31(&problem, args.refine).context("Table 3.1")?;
    spinner.finish_and_clear();
    if args.json {
        let out = serde_json::json!({
            "route": problem.course.name,
            "reference_note": "thesis_reference holds the thesis's Table 3.1 values for its surveyed Route 19, not results on this route",
            "cells": cells,
        });
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!(
        "Table 3.1 layout — OURS: DP on {} ({} stages of {:.2} m)",
        problem.course.name,
        problem.course.n_stages(),
        problem.course.ds_m
    );
    say!("REFERENCE: the thesis's Table 3.1 values, for ITS surveyed Route 19 (not this route, not our results)");
    let titles = ["Charge-Depleting", "CD-CS", "Charge-Sustaining"];
    for (row, (soc0, title)) in TABLE31_SOC0.iter().zip(titles).enumerate() {
        say!();
        say!("{title} (initial SoC = {:.0} %)", 100.0 * soc0);
        say!(
            "  {:<18} | {:>8} {:>13} {:>15} {:>13} | {:>8} {:>13} {:>15} {:>13}",
            "γ – driver",
            "fuel [g]",
            "battery [kWh]",
            "travel time [s]",
            "final SoC [%]",
            "REF fuel",
            "REF batt",
            "REF time",
            "REF SoC"
        );
        for cell in &cells[row * TABLE31_GAMMAS.len()..(row + 1) * TABLE31_GAMMAS.len()] {
            let (o, t) = (&cell.ours, &cell.thesis_reference);
            say!(
                "  {:<18} | {:>8.1} {:>13.2} {:>15.1} {:>13.2} | {:>8.1} {:>13.2} {:>15.1} {:>13.2}",
                format!("{} – {}", o.gamma, driver_of_gamma(o.gamma)),
                o.fuel_g,
                o.battery_kwh,
                o.travel_time_s,
                100.0 * o.soc_final,
                t.fuel_g,
                t.battery_kwh,
                t.travel_time_s,
                t.soc_final_percent
            );
        }
    }
    Ok(())
}

fn pct(x: Option<f64>) -> String {
    x.map_or_else(|| "—".to_owned(), |v| format!("{v:+.0} %"))
}

pub fn run_compare(args: CompareArgs) -> anyhow::Result<()> {
    let problem = template(&args.route, args.grid.as_deref(), &args.common)?;
    let route = load_route(&args.route)?;
    let driver = args.driver.style();
    let basis = match args.time_basis {
        TimeBasisArg::Moving => TimeBasis::Moving,
        TimeBasisArg::Total => TimeBasis::Total,
    };
    let limits = match args.dp_limits {
        DpLimitsArg::Route => DpLimits::Route,
        DpLimitsArg::DriverDesired => DpLimits::DriverDesired,
    };
    let settings = CompareSettings {
        driver,
        basis,
        limits,
        baseline_dt_s: args.baseline_dt_s,
        tol_s: args.tol_s,
    };
    let c = studies::compare_with_baseline(&problem, &route, args.soc0, &settings)
        .context("comparing the DP with the baseline")?;
    if c.dp_cost > c.baseline_cost {
        eprintln!(
            "warning: the DP's J ({:.2} s) is above the baseline's ({:.2} s) under γ = {:.4}{}",
            c.dp_cost,
            c.baseline_cost,
            c.gamma,
            if c.reach == Reach::ClampedFastest {
                ": the baseline drove faster than the DP's fastest legal driving (the IDM driver may exceed the limits; try --dp-limits driver-desired)"
            } else {
                ""
            }
        );
    }
    if args.json {
        say!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print_comparison(&c, &problem)?;
    }
    Ok(())
}

fn print_comparison(c: &Comparison, problem: &Problem) -> anyhow::Result<()> {
    let (b, d) = (&c.baseline, &c.dp);
    say!("Table 3.2 layout — {}, driver {}, SoC0 {:.2} %, P_aux {:.0} W, ṁ_norm {} g/s, SoC_T {:.1} %", c.route, c.driver, 100.0 * c.soc0, problem.cost.aux_power_w, problem.cost.fuel_norm_gps, 100.0 * problem.cost.soc_terminal);
    say!("  baseline: simulator + production-like CD-CS + IDM {} driver; Δt {} s; DP: γ matched to the baseline's {} time, {} speed limits", c.driver, c.baseline_dt_s, c.time_basis, c.dp_limits);
    say!(
        "  {:<22} {:>14} {:>14} {:>10}",
        "",
        "baseline",
        "DP",
        "change"
    );
    say!(
        "  {:<22} {:>14.1} {:>14.1}",
        "travel time [s]",
        b.travel_time_s,
        d.travel_time_s
    );
    say!(
        "  {:<22} {:>14.1} {:>14.1}",
        "moving time [s]",
        b.moving_time_s,
        d.moving_time_s
    );
    say!(
        "  {:<22} {:>14.1} {:>14.1} {:>10}",
        "fuel [g]",
        b.fuel_g,
        d.fuel_g,
        pct(c.savings.fuel_pct)
    );
    say!(
        "  {:<22} {:>14.3} {:>14.3} {:>10}",
        "battery energy [kWh]",
        b.battery_kwh,
        d.battery_kwh,
        pct(c.savings.battery_pct)
    );
    say!(
        "  {:<22} {:>14.2} {:>14.2} {:>10}",
        "total energy [MJ]",
        b.total_mj,
        d.total_mj,
        pct(c.savings.total_pct)
    );
    say!(
        "  {:<22} {:>14.2} {:>14.2}",
        "final SoC [%]",
        100.0 * b.soc_final,
        100.0 * d.soc_final
    );
    say!(
        "  {:<22} {:>14.2} {:>14.2} {:>10}",
        "J under γ [s]",
        c.baseline_cost,
        c.dp_cost,
        if c.dp_cost <= c.baseline_cost {
            "DP ≤ base"
        } else {
            "DP > base!"
        }
    );
    let reach = match c.reach {
        Reach::Matched => format!(
            "matched: {:+.2} s from the target {:.1} s",
            c.travel_time_miss_s, c.target_travel_time_s
        ),
        Reach::ClampedFastest => format!(
            "CLAMPED to 0: the target {:.1} s is faster than the DP's fastest ({:+.1} s)",
            c.target_travel_time_s, c.travel_time_miss_s
        ),
        Reach::ClampedSlowest => format!(
            "CLAMPED to 1: the target {:.1} s is slower than the DP at γ = 1 ({:+.1} s)",
            c.target_travel_time_s, c.travel_time_miss_s
        ),
        Reach::Closest => format!(
            "closest: the DP's time jumps over the target {:.1} s ({:+.2} s)",
            c.target_travel_time_s, c.travel_time_miss_s
        ),
    };
    say!(
        "  {:<22} {:>14.4}   {reach}; {} solves",
        "γ",
        c.gamma,
        c.solves
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    #[derive(Debug, clap::Parser)]
    struct Wrapper {
        #[command(flatten)]
        pareto: super::ParetoArgs,
    }

    #[test]
    fn the_default_gammas_of_pareto_are_the_librarys() {
        let w = Wrapper::try_parse_from(["x", "--route", "r.yaml", "--soc0", "0.5"]).unwrap();
        assert_eq!(w.pareto.gammas, shared::dp::studies::PARETO_GAMMAS.to_vec());
    }
}
