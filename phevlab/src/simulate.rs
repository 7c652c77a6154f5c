//! `phevlab simulate`: drive a cycle or a route through the forward simulator with the CD-CS
//! baseline, print the energy summary (table or one JSON object), optionally the time series.

use std::path::PathBuf;

use anyhow::{bail, Context};
use shared::cycle::Cycle;
use shared::protocol::sim_summary::{RunLabels, SimSummary};
use shared::route::Route;
use shared::sim::{simulate_cycle, simulate_route, DriverStyle, SimConfig, Strategy};

use crate::vehicle_cmd::load_vehicle;

/// Default folder of the named cycles, relative to the working directory (the repository root).
pub const DEFAULT_CYCLES_DIR: &str = "../shared/data/cycles";

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverArg {
    Aggressive,
    Normal,
    Relaxed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyArg {
    /// Production-like charge depleting, then charge sustaining.
    CdCs,
    /// Never start the engine (power-limit studies).
    ElectricOnly,
}

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Drive cycle: a CSV path, or ftp75, mct, udds, hwfet, us06 (resolved in --cycles-dir).
    #[arg(long, conflicts_with = "route", required_unless_present = "route")]
    pub cycle: Option<String>,
    /// Folder holding udds.csv, hwfet.csv, us06.csv.
    #[arg(long, default_value = DEFAULT_CYCLES_DIR)]
    pub cycles_dir: PathBuf,
    /// Route file (.yaml or .csv); the route driver makes the speed profile.
    #[arg(long)]
    pub route: Option<PathBuf>,
    /// Initial state of charge, a fraction within the battery's window [SoC_min, SoC_max].
    #[arg(long, allow_negative_numbers = true)]
    pub soc0: f64,
    /// Route driver style.
    #[arg(long, value_enum, default_value_t = DriverArg::Normal)]
    pub driver: DriverArg,
    #[arg(long, value_enum, default_value_t = StrategyArg::CdCs)]
    pub strategy: StrategyArg,
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Test mass, kg (default: the vehicle file's, 2,599 kg = 5,730 lb).
    #[arg(long, allow_negative_numbers = true)]
    pub mass_kg: Option<f64>,
    /// Auxiliary electrical load, W (default: the vehicle file's).
    #[arg(long, allow_negative_numbers = true)]
    pub aux_w: Option<f64>,
    /// Time step, s (at most 2 s: the driver and the explicit Euler steps of Eqs. 2.3 and 2.19
    /// stop tracking the trace beyond that).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub dt_s: f64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the per-step signals as CSV.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replay a solved plan (`phevlab solve --out plan.csv|json`) on --route in the time-domain
    /// plant, instead of the CD-CS controller, and report it beside the plan's own totals
    /// (--soc0 must be the plan's; steps of at most 0.1 s, so that every stop node is met).
    #[arg(long, requires = "route")]
    pub plan: Option<PathBuf>,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    if !(0.0..=1.0).contains(&args.soc0) {
        bail!(
            "--soc0 {} is out of range; give a fraction in [0, 1] (e.g. 0.85 for 85 %)",
            args.soc0
        );
    }
    if let Some(aux) = args.aux_w {
        if !(0.0..=20_000.0).contains(&aux) {
            bail!("--aux-w {aux} is out of range; allowed [0, 20000] W");
        }
    }
    if !(args.dt_s > 0.0 && args.dt_s <= 2.0) {
        bail!("--dt-s {} is out of range; allowed (0, 2] s", args.dt_s);
    }
    let mut vehicle = load_vehicle(args.vehicle.as_deref())?;
    let (soc_min, soc_max) = (vehicle.battery.soc_min, vehicle.battery.soc_max);
    if !(soc_min..=soc_max).contains(&args.soc0) {
        bail!(
            "--soc0 {} lies outside the battery's window [{:.4}, {:.4}] (SoC_min of Eq. 2.25 and soc_max of the vehicle file)",
            args.soc0,
            soc_min,
            soc_max
        );
    }
    if let Some(mass) = args.mass_kg {
        vehicle = vehicle.with_mass_kg(mass)?;
    }
    let config = SimConfig {
        dt_s: args.dt_s,
        aux_w: args.aux_w.unwrap_or(vehicle.aux_power_w),
        strategy: match args.strategy {
            StrategyArg::CdCs => Strategy::CdCs,
            StrategyArg::ElectricOnly => Strategy::ElectricOnly,
        },
        driver: match args.driver {
            DriverArg::Aggressive => DriverStyle::Aggressive,
            DriverArg::Normal => DriverStyle::Normal,
            DriverArg::Relaxed => DriverStyle::Relaxed,
        },
    };
    if let (Some(plan), Some(route)) = (&args.plan, &args.route) {
        return replay(&args, &vehicle, plan, route, config.aux_w);
    }
    let (result, trace, trace_kind, driver, key_off_s) = match (&args.cycle, &args.route) {
        (Some(spec), None) => {
            let cycle = Cycle::resolve(spec, &args.cycles_dir)
                .with_context(|| format!("reading cycle `{spec}`"))?;
            let result = simulate_cycle(&vehicle, &cycle, args.soc0, &config)?;
            let key_off = cycle
                .key_off_pauses
                .iter()
                .fold(0.0, |acc, p| acc + p.duration_s);
            (
                result,
                cycle.name.clone(),
                "cycle",
                "trace".to_owned(),
                key_off,
            )
        }
        (None, Some(path)) => {
            let route = Route::from_file(path)
                .with_context(|| format!("reading route {}", path.display()))?;
            let result = simulate_route(&vehicle, &route, args.soc0, &config)?;
            (
                result,
                route.name.clone(),
                "route",
                config.driver.name().to_owned(),
                0.0,
            )
        }
        _ => bail!("give exactly one of --cycle or --route"),
    };
    if let Some(out) = &args.out {
        result
            .series
            .write_csv(out)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    let summary = SimSummary::new(
        RunLabels {
            trace,
            trace_kind: trace_kind.to_owned(),
            vehicle: vehicle.name.clone(),
            strategy: config.strategy.name().to_owned(),
            driver,
            mass_kg: vehicle.body.mass_kg,
            aux_w: config.aux_w,
            dt_s: config.dt_s,
            key_off_s,
        },
        &result.metrics,
    );
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary);
    }
    Ok(())
}

fn print_table(s: &SimSummary) {
    let opt = |x: Option<f64>, digits: usize| {
        x.map_or_else(|| "—".to_owned(), |v| format!("{v:.digits$}"))
    };
    println!(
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
        ("fuel economy", format!("{} mpg", opt(s.mpg, 1))),
        ("energy economy", format!("{} MPGe", opt(s.mpge, 1))),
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
        println!("  {name:<30} {value}");
    }
}

/// `simulate --plan`: the plan driven in the plant, beside the plan's own totals.
fn replay(
    args: &SimulateArgs,
    vehicle: &shared::vehicle::Vehicle,
    plan_path: &std::path::Path,
    route_path: &std::path::Path,
    aux_w: f64,
) -> anyhow::Result<()> {
    use shared::sim::replay::{replay_plan, Plan};
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("reading plan {}", plan_path.display()))?;
    let name = plan_path.display().to_string();
    let plan = if plan_path.extension().is_some_and(|e| e == "json") {
        Plan::from_json_str(&text, &name)?
    } else {
        Plan::from_csv_str(&text, &name)?
    };
    let want = plan.totals();
    if (want.soc_initial - args.soc0).abs() > 1e-6 {
        bail!(
            "--soc0 {} differs from the plan's initial SoC {:.6}",
            args.soc0,
            want.soc_initial
        );
    }
    let route = Route::from_file(route_path)
        .with_context(|| format!("reading route {}", route_path.display()))?;
    let ds = plan.nodes[1].s_m - plan.nodes[0].s_m;
    let course = shared::dp::Course::from_route(&route, ds)?;
    // A 10 m stage lasts 0.4-3 s: the replay steps at most 0.1 s so that it meets every stop node.
    let dt_s = args.dt_s.min(0.1);
    let run = replay_plan(vehicle, &course, &plan, aux_w, dt_s)?;
    let got = &run.metrics;
    if let Some(out) = &args.out {
        run.series
            .write_csv(out)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        let out = serde_json::json!({
            "route": route.name,
            "dt_s": dt_s,
            "aux_w": aux_w,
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
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "plan `{}` on `{}` replayed in the plant (Δt {} s, aux {:.0} W)",
            name, route.name, dt_s, aux_w
        );
        println!("  {:<22} {:>12} {:>12}", "", "replay", "plan");
        println!(
            "  {:<22} {:>12.1} {:>12.1}",
            "fuel, g", got.fuel_g, want.fuel_g
        );
        println!(
            "  {:<22} {:>12.4} {:>12.4}",
            "battery energy, kWh", got.battery_kwh, want.battery_kwh
        );
        println!(
            "  {:<22} {:>12.3} {:>12.3}",
            "final SoC, %",
            100.0 * got.soc_final,
            100.0 * want.soc_final
        );
        println!(
            "  {:<22} {:>12.1} {:>12.1}",
            "travel time, s", got.travel_time_s, want.travel_time_s
        );
        println!(
            "  limit steps            discharge {}, charge {}",
            got.discharge_limit_steps, got.charge_limit_steps
        );
    }
    Ok(())
}
