//! `phevlab simulate`: drive a cycle or a route through the forward simulator with the CD-CS
//! baseline, print the energy summary (table or one JSON object), optionally the time series.

use std::path::PathBuf;

use anyhow::Context;
use shared::cycle::Cycle;
use shared::protocol::sim_summary::SimSummary;
use shared::sim::{check_initial_soc, simulate_trace, SimConfig, SimRun, Strategy, Trace};

use crate::args::{self, DriverArg};
use crate::output::{Format, OutputFile};
use crate::say;
use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyArg {
    /// Production-like charge depleting, then charge sustaining.
    CdCs,
    /// Never start the engine (power-limit studies).
    ElectricOnly,
}

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("trace").required(true).args(["cycle", "route"])))]
pub struct SimulateArgs {
    /// Drive cycle: ftp75, mct, udds, hwfet, us06 (EPA schedules built into the binary), or a CSV
    /// path. The other choice is --route.
    #[arg(long)]
    pub cycle: Option<String>,
    /// Read the named cycles' udds.csv, hwfet.csv and us06.csv from this folder instead of the
    /// built-in schedules.
    #[arg(long, requires = "cycle")]
    pub cycles_dir: Option<PathBuf>,
    /// Route file (.yaml or .csv); the route driver makes the speed profile. The other choice is
    /// --cycle.
    #[arg(long)]
    pub route: Option<PathBuf>,
    /// Initial state of charge, a fraction within the battery's window [SoC_min, SoC_max].
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| args::SOC.parse(s))]
    pub soc0: f64,
    /// Route driver style.
    #[arg(long, value_enum, default_value_t = DriverArg::Normal)]
    pub driver: DriverArg,
    /// Energy management strategy.
    #[arg(long, value_enum, default_value_t = StrategyArg::CdCs)]
    pub strategy: StrategyArg,
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Test mass, kg (default: the vehicle file's, 2,599 kg = 5,730 lb).
    #[arg(long, allow_negative_numbers = true, value_parser = |s: &str| args::MASS_KG.parse(s))]
    pub mass_kg: Option<f64>,
    /// Auxiliary electrical load, W, in [0, 20000] (default: the vehicle file's).
    #[arg(long = "aux-w", allow_negative_numbers = true, value_parser = args::number)]
    pub aux_power_w: Option<f64>,
    /// Time step, s (at most 2 s: the driver and the explicit Euler steps of Eqs. 2.3 and 2.19
    /// stop tracking the trace beyond that).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true,
          value_parser = |s: &str| args::DT_S.parse(s))]
    pub dt_s: f64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the per-step signals as CSV (.csv; - for standard output, the summary then goes to
    /// standard error).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replay a solved plan (`phevlab solve --out plan.csv|json`) on --route in the time-domain
    /// plant, instead of the CD-CS controller, and report it beside the plan's own totals
    /// (--soc0 must be the plan's; steps of at most 0.1 s, so that every stop node is met).
    #[arg(long, requires = "route")]
    pub plan: Option<PathBuf>,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let out = args
        .out
        .as_deref()
        .map(|p| OutputFile::check("--out", p, &[Format::Csv]))
        .transpose()?;
    let mut vehicle = load_vehicle(args.vehicle.as_deref())?;
    check_initial_soc(&vehicle, "--soc0", args.soc0)?;
    if let Some(mass) = args.mass_kg {
        vehicle = vehicle.with_mass_kg(mass)?;
    }
    let config = SimConfig {
        dt_s: args.dt_s,
        aux_power_w: args.aux_power_w.unwrap_or(vehicle.aux_power_w),
        strategy: match args.strategy {
            StrategyArg::CdCs => Strategy::CdCs,
            StrategyArg::ElectricOnly => Strategy::ElectricOnly,
        },
        driver: args.driver.style(),
    };
    if let (Some(plan), Some(route)) = (&args.plan, &args.route) {
        return replay(&args, &vehicle, plan, route, config.aux_power_w, out);
    }
    let trace = match (&args.cycle, &args.route) {
        (Some(spec), _) => Trace::Cycle(
            Cycle::resolve(spec, args.cycles_dir.as_deref()).context("reading the cycle")?,
        ),
        (None, Some(path)) => Trace::Route(args::load_route(path)?),
        (None, None) => anyhow::bail!("give --cycle <name or CSV> or --route <file>"),
    };
    let SimRun { result, summary } = simulate_trace(&vehicle, &trace, args.soc0, &config)?;
    let summary_to_stderr = out.as_ref().is_some_and(OutputFile::is_stdout);
    if let Some(out) = out {
        let mut bytes = Vec::new();
        result.series.write_csv(&mut bytes)?;
        out.write(&bytes)?;
    }
    let text = if args.json {
        serde_json::to_string_pretty(&summary)?
    } else {
        table(&summary)
    };
    if summary_to_stderr {
        eprintln!("{text}");
    } else {
        say!("{text}");
    }
    Ok(())
}

/// The summary as a readable table.
fn table(s: &SimSummary) -> String {
    use std::fmt::Write as _;
    let mut text = String::new();
    let opt = |x: Option<f64>, digits: usize| {
        x.map_or_else(|| "—".to_owned(), |v| format!("{v:.digits$}"))
    };
    let _ = write!(
        text,
        "{} `{}` — {} ({}), driver {}, {:.0} kg, aux {:.0} W, Δt {} s",
        s.trace_kind, s.trace, s.vehicle, s.strategy, s.driver, s.mass_kg, s.aux_w, s.dt_s
    );
    let rows: [(&str, String); 14] = [
        (
            "SoC initial / final",
            format!(
                "{:.2} % / {:.2} %",
                100.0 * s.soc_initial,
                100.0 * s.soc_final
            ),
        ),
        (
            "fuel (Eq. 2.34)",
            format!("{:.1} g ({:.3} gal)", s.fuel_g, s.fuel_gallons),
        ),
        (
            "net battery energy (Eq. 2.36)",
            format!("{:.3} kWh", s.battery_kwh),
        ),
        ("total energy (Eq. 2.37)", format!("{:.2} MJ", s.total_mj)),
        (
            "distance",
            format!(
                "{:.0} m ({:.2} mi)",
                s.distance_m,
                s.distance_m / shared::units::M_PER_MILE
            ),
        ),
        (
            "travel time",
            format!("{:.0} s (+{:.0} s key-off)", s.travel_time_s, s.key_off_s),
        ),
        (
            "fuel-only economy",
            format!(
                "{} mpg (miles per gallon of fuel alone; battery energy not counted)",
                opt(s.mpg, 1)
            ),
        ),
        (
            "energy economy",
            format!(
                "{} MPGe (fuel and battery energy, 33.705 kWh a gallon)",
                opt(s.mpge, 1)
            ),
        ),
        (
            "tracking error max / rms",
            format!(
                "{} / {} m/s",
                opt(s.tracking_error_max_mps, 3),
                opt(s.tracking_error_rms_mps, 3)
            ),
        ),
        ("engine on time", format!("{:.0} s", s.engine_on_time_s)),
        ("engine starts", s.engine_starts.to_string()),
        ("discharge-limit steps", s.discharge_limit_steps.to_string()),
        ("charge-limit steps", s.charge_limit_steps.to_string()),
        (
            "friction braking",
            format!("{:.3} kWh", s.friction_brake_kwh),
        ),
    ];
    for (name, value) in rows {
        let _ = write!(text, "\n  {name:<30} {value}");
    }
    text
}

/// `simulate --plan`: the plan driven in the plant, beside the plan's own totals.
fn replay(
    args: &SimulateArgs,
    vehicle: &shared::vehicle::Vehicle,
    plan_path: &std::path::Path,
    route_path: &std::path::Path,
    aux_power_w: f64,
    out: Option<OutputFile>,
) -> anyhow::Result<()> {
    use shared::replay::{replay_plan, Plan};
    let text = shared::files::read_regular_file(plan_path)
        .with_context(|| format!("reading plan {}", plan_path.display()))?;
    let name = plan_path.display().to_string();
    let plan = if plan_path.extension().is_some_and(|e| e == "json") {
        Plan::from_json_str(&text, &name)?
    } else {
        Plan::from_csv_str(&text, &name)?
    };
    let want = plan.totals();
    if (want.soc_initial - args.soc0).abs() > 1e-6 {
        anyhow::bail!(
            "--soc0 {} differs from the plan's initial SoC {:.6}",
            args.soc0,
            want.soc_initial
        );
    }
    let route = args::load_route(route_path)?;
    let ds = plan.nodes[1].s_m - plan.nodes[0].s_m;
    let course = shared::dp::Course::from_route(&route, ds)?;
    // A 10 m stage lasts 0.4-3 s: the replay steps at most 0.1 s so that it meets every stop node.
    let dt_s = args.dt_s.min(0.1);
    let run = replay_plan(vehicle, &course, &plan, aux_power_w, dt_s)?;
    let got = &run.metrics;
    let summary_to_stderr = out.as_ref().is_some_and(OutputFile::is_stdout);
    if let Some(out) = out {
        let mut bytes = Vec::new();
        run.series.write_csv(&mut bytes)?;
        out.write(&bytes)?;
    }
    let mut text = String::new();
    use std::fmt::Write as _;
    if args.json {
        let out = serde_json::json!({
            "route": route.name,
            "dt_s": dt_s,
            "aux_w": aux_power_w,
            "replay": {
                "fuel_g": got.fuel_g,
                "battery_kwh": got.battery_kwh,
                "soc_final": got.soc_final,
                "travel_time_s": got.travel_time_s,
                "discharge_limit_steps": got.discharge_limit_steps,
                "charge_limit_steps": got.charge_limit_steps,
            },
            "plan": {
                "fuel_g": want.fuel_g,
                "battery_kwh": want.battery_kwh,
                "soc_final": want.soc_final,
                "travel_time_s": want.travel_time_s,
            },
        });
        writeln!(text, "{}", serde_json::to_string_pretty(&out)?)?;
    } else {
        writeln!(
            text,
            "plan `{}` on `{}` replayed in the plant (Δt {} s, aux {:.0} W)",
            name, route.name, dt_s, aux_power_w
        )?;
        writeln!(text, "  {:<22} {:>12} {:>12}", "", "replay", "plan")?;
        writeln!(
            text,
            "  {:<22} {:>12.1} {:>12.1}",
            "fuel, g", got.fuel_g, want.fuel_g
        )?;
        writeln!(
            text,
            "  {:<22} {:>12.4} {:>12.4}",
            "battery energy, kWh", got.battery_kwh, want.battery_kwh
        )?;
        writeln!(
            text,
            "  {:<22} {:>12.3} {:>12.3}",
            "final SoC, %",
            100.0 * got.soc_final,
            100.0 * want.soc_final
        )?;
        writeln!(
            text,
            "  {:<22} {:>12.1} {:>12.1}",
            "travel time, s", got.travel_time_s, want.travel_time_s
        )?;
        writeln!(
            text,
            "  limit steps            discharge {}, charge {}",
            got.discharge_limit_steps, got.charge_limit_steps
        )?;
    }
    if summary_to_stderr {
        eprint!("{text}");
    } else {
        say!("{}", text.trim_end());
    }
    Ok(())
}
