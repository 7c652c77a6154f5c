//! `phevlab validate`: the chapter-2 validation of the simulator and its CD-CS baseline, with the
//! reasons printed beside each number that differs from its reference.
//!
//! 1. Table 2.2 of the thesis: FTP-75 and the modified MCT at the thesis's SoC0, 5,730 lb,
//!    P_AUX = 35 W (the built-in cycles; no reference files needed).
//! 2. EPA's unadjusted charge-sustaining fuel economy at 5,250 lb, fuel at zero net battery
//!    energy by the SAE J1711-style regression of fuel on net battery energy over two runs
//!    starting at 26 % and 27 % SoC. EPA's results are read from the test car list in
//!    `<data-dir>/epa/` (`../shared/data` beside the repository); without it the model's numbers
//!    are printed alone, saying so.
//! 3. Charge-depleting consumption on UDDS, FTP-75 and HWFET from 90 % SoC, and the implied range.
//!
//! The numbers are the simulator's, computed in this run; the reasons are the ones established
//! when the model was built (see ARCHITECTURE.md) and are printed only where their condition holds.

use std::path::{Path, PathBuf};

use anyhow::Context;
use shared::cycle::Cycle;
use shared::sim::metrics::SimMetrics;
use shared::sim::{simulate_cycle, SimConfig};
use shared::units::{G_PER_GALLON_GASOLINE, M_PER_MILE};
use shared::vehicle::Vehicle;

use crate::say;
use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// Reference data folder holding epa/pacifica-hybrid-2022-test-car-list.csv (EPA's measured
    /// results); without it section 2 prints the model's numbers only.
    #[arg(long, default_value = "../shared/data")]
    pub data_dir: PathBuf,
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
}

/// Auxiliary load of the validation runs, W (accessories off, as instrumented).
const AUX_W: f64 = 35.0;
/// EPA's equivalent test weight of the MY2022 Pacifica Hybrid: 5,250 lb, kg.
const EPA_TEST_MASS_KG: f64 = 2381.4;

/// One row of the thesis's Table 2.2: cycle, EMS, SoC0 %, SoC_N %, fuel g, battery kWh, time s.
struct ThesisRow {
    cycle: &'static str,
    ems: &'static str,
    soc0_pct: f64,
    soc_final_pct: f64,
    fuel_g: f64,
    battery_kwh: f64,
    time_s: f64,
}

const TABLE_2_2: [ThesisRow; 6] = [
    ThesisRow {
        cycle: "ftp75",
        ems: "CD",
        soc0_pct: 85.79,
        soc_final_pct: 67.67,
        fuel_g: 0.0,
        battery_kwh: 2.90,
        time_s: 1760.0,
    },
    ThesisRow {
        cycle: "ftp75",
        ems: "CD",
        soc0_pct: 61.68,
        soc_final_pct: 41.68,
        fuel_g: 0.0,
        battery_kwh: 3.20,
        time_s: 1757.0,
    },
    ThesisRow {
        cycle: "ftp75",
        ems: "CD-CS",
        soc0_pct: 34.46,
        soc_final_pct: 25.66,
        fuel_g: 508.05,
        battery_kwh: 1.41,
        time_s: 1756.0,
    },
    ThesisRow {
        cycle: "mct",
        ems: "CS",
        soc0_pct: 26.43,
        soc_final_pct: 27.03,
        fuel_g: 3032.1,
        battery_kwh: -0.10,
        time_s: 2149.0,
    },
    ThesisRow {
        cycle: "mct",
        ems: "CD-CS",
        soc0_pct: 50.30,
        soc_final_pct: 27.01,
        fuel_g: 2053.4,
        battery_kwh: 3.73,
        time_s: 2162.0,
    },
    ThesisRow {
        cycle: "mct",
        ems: "CD-CS",
        soc0_pct: 86.35,
        soc_final_pct: 26.98,
        fuel_g: 513.78,
        battery_kwh: 9.50,
        time_s: 2149.0,
    },
];

fn simulate(vehicle: &Vehicle, cycle: &Cycle, soc0: f64) -> anyhow::Result<SimMetrics> {
    let config = SimConfig {
        aux_power_w: AUX_W,
        ..SimConfig::for_vehicle(vehicle)
    };
    let result = simulate_cycle(vehicle, cycle, soc0, &config)
        .with_context(|| format!("simulating {} from SoC0 {soc0}", cycle.name))?;
    Ok(result.metrics)
}

pub fn run(args: ValidateArgs) -> anyhow::Result<()> {
    let vehicle = load_vehicle(args.vehicle.as_deref())?;
    let cycle = |name: &str| Cycle::resolve(name, None).context("reading the built-in cycles");
    let epa = read_epa(&args.data_dir);
    table_2_2(&vehicle, &cycle("ftp75")?, &cycle("mct")?)?;
    epa_charge_sustaining(&vehicle, &cycle, epa.as_ref())?;
    charge_depleting(&vehicle, &cycle)?;
    Ok(())
}

fn table_2_2(vehicle: &Vehicle, ftp: &Cycle, mct: &Cycle) -> anyhow::Result<()> {
    say!(
        "1. Table 2.2 layout (model | thesis), {:.0} kg, aux {AUX_W} W",
        vehicle.body.mass_kg
    );
    say!(
        "{:6} {:6} {:>7} {:>15} {:>17} {:>15} {:>11} {:>7}",
        "cycle",
        "EMS",
        "SoC0 %",
        "SoC_N %",
        "fuel g",
        "battery kWh",
        "time s",
        "dist km"
    );
    let mut reasons: Vec<String> = Vec::new();
    for row in &TABLE_2_2 {
        let cycle = if row.cycle == "ftp75" { ftp } else { mct };
        let m = simulate(vehicle, cycle, row.soc0_pct / 100.0)?;
        say!(
            "{:6} {:6} {:7.2} {:7.2}|{:6.2} {:8.1}|{:7.1} {:7.2}|{:6.2} {:5.0}|{:4.0} {:7.2}",
            row.cycle,
            row.ems,
            row.soc0_pct,
            100.0 * m.soc_final,
            row.soc_final_pct,
            m.fuel_g,
            row.fuel_g,
            m.battery_kwh,
            row.battery_kwh,
            m.travel_time_s,
            row.time_s,
            m.distance_m / 1e3
        );
        let label = format!("{} {} from {:.2} %", row.cycle, row.ems, row.soc0_pct);
        let miles = m.distance_m / M_PER_MILE;
        if (m.travel_time_s - row.time_s).abs() > 30.0 && row.cycle == "ftp75" {
            reasons.push(format!(
                "{label}: time {:.0} s against {:.0} s. phevlab's FTP-75 is the regulatory UDDS plus its first 505 s ({:.0} s of driving, the 10-minute soak being key-off); the thesis's runs are {:.0} s shorter and it does not say how its FTP was cut.",
                m.travel_time_s, row.time_s, m.travel_time_s, m.travel_time_s - row.time_s
            ));
        }
        let relative = |model: f64, thesis: f64| (model - thesis) / thesis.abs().max(1e-9);
        let mut explained_fuel = false;
        let mut explained_battery = false;
        if m.fuel_g > 0.0 && row.fuel_g > 1.25 * m.fuel_g {
            explained_fuel = true;
            let thesis_mpg = miles / (row.fuel_g / G_PER_GALLON_GASOLINE);
            reasons.push(format!(
                "{label}: fuel {:.1} g against {:.1} g. The thesis's {:.1} g over these {:.1} km ({:.1} mi) is {thesis_mpg:.1} mpg from fuel alone{}, while EPA measured 42-43 mpg unadjusted charge sustaining for this van on the same schedules (section 2); phevlab is calibrated to EPA's results, not to these.",
                m.fuel_g,
                row.fuel_g,
                row.fuel_g,
                m.distance_m / 1e3,
                miles,
                if row.battery_kwh > 0.5 {
                    format!(" although {:.2} kWh of battery energy was used too", row.battery_kwh)
                } else {
                    String::new()
                }
            ));
        }
        if row.battery_kwh > 1.5 * m.battery_kwh.max(0.1) {
            explained_battery = true;
            explained_fuel |= m.fuel_g == 0.0;
            reasons.push(format!(
                "{label}: battery energy {:.2} kWh against {:.2} kWh. The thesis's {:.2} kWh over {:.1} mi is {:.0} Wh/mi, {:.1}× the model's {:.0} Wh/mi on the same cycle (section 3 has the model's consumption); with the model's consumption the pack ends at {:.1} % instead of {:.1} % and {}.",
                m.battery_kwh,
                row.battery_kwh,
                row.battery_kwh,
                miles,
                1e3 * row.battery_kwh / miles,
                row.battery_kwh / m.battery_kwh,
                1e3 * m.battery_kwh / miles,
                100.0 * m.soc_final,
                row.soc_final_pct,
                if m.fuel_g == 0.0 {
                    format!(
                        "never reaches charge sustaining, so it burns no fuel (the thesis: {:.1} g)",
                        row.fuel_g
                    )
                } else {
                    "charge sustaining starts later".to_owned()
                }
            ));
        }
        // Unexplained differences beyond 10 % and beyond the noise of a small number.
        for (what, model, thesis, unit, floor, explained) in [
            ("fuel", m.fuel_g, row.fuel_g, "g", 20.0, explained_fuel),
            (
                "battery energy",
                m.battery_kwh,
                row.battery_kwh,
                "kWh",
                0.2,
                explained_battery,
            ),
        ] {
            if !explained && (model - thesis).abs() > floor && relative(model, thesis).abs() > 0.10
            {
                reasons.push(format!(
                    "{label}: {what} {model:.2} {unit} against {thesis:.2} {unit} ({:+.0} %): no specific cause identified; the unpublished component maps and calibrations are assumptions (ARCHITECTURE.md, \"The default vehicle\").",
                    100.0 * relative(model, thesis)
                ));
            }
        }
    }
    if !reasons.is_empty() {
        say!("   Why the numbers differ:");
        for r in reasons {
            say!("   - {r}");
        }
    }
    Ok(())
}

/// EPA's unadjusted results (mpg) by test: FTP, HWFET, US06, as rows of the test car list.
#[derive(Debug)]
struct EpaResults {
    file: PathBuf,
    ftp: Vec<f64>,
    hwfet: Vec<f64>,
    us06: Vec<f64>,
}

fn read_epa(data_dir: &Path) -> Result<EpaResults, String> {
    let file = data_dir.join("epa/pacifica-hybrid-2022-test-car-list.csv");
    let mut reader = csv::Reader::from_path(&file)
        .map_err(|e| format!("{} could not be read ({e})", file.display()))?;
    let headers = reader
        .headers()
        .map_err(|e| format!("{}: {e}", file.display()))?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("{}: no column `{name}`", file.display()))
    };
    let (procedure, fe) = (column("Test Procedure Description")?, column("RND_ADJ_FE")?);
    let mut out = EpaResults {
        file: file.clone(),
        ftp: Vec::new(),
        hwfet: Vec::new(),
        us06: Vec::new(),
    };
    for record in reader.records() {
        let record = record.map_err(|e| format!("{}: {e}", file.display()))?;
        let Ok(mpg) = record[fe].trim().parse::<f64>() else {
            continue;
        };
        match &record[procedure] {
            "Federal fuel 2-day exhaust (w/can load)" => out.ftp.push(mpg),
            "HWFE" => out.hwfet.push(mpg),
            "US06" => out.us06.push(mpg),
            _ => {}
        }
    }
    Ok(out)
}

fn epa_charge_sustaining(
    vehicle: &Vehicle,
    cycle: &dyn Fn(&str) -> anyhow::Result<Cycle>,
    epa: Result<&EpaResults, &String>,
) -> anyhow::Result<()> {
    say!();
    say!("2. EPA unadjusted charge-sustaining fuel economy, {EPA_TEST_MASS_KG} kg (5,250 lb), aux {AUX_W} W");
    match epa {
        Ok(e) => say!("   EPA's results from {}", e.file.display()),
        Err(why) => {
            say!("   SKIP: EPA's measured results are not compared: {why}; the model's numbers alone follow (give --data-dir <folder with epa/>)");
            eprintln!("SKIP: phevlab validate section 2 has no EPA results: {why}");
        }
    }
    let test_vehicle = vehicle.with_mass_kg(EPA_TEST_MASS_KG)?;
    for name in ["ftp75", "hwfet", "us06"] {
        let c = cycle(name)?;
        let (a, b) = (
            simulate(&test_vehicle, &c, 0.26)?,
            simulate(&test_vehicle, &c, 0.27)?,
        );
        let slope = (b.fuel_g - a.fuel_g) / (b.battery_kwh - a.battery_kwh);
        let fuel0 = a.fuel_g - slope * a.battery_kwh;
        let mpg0 = a.distance_m / M_PER_MILE / (fuel0 / G_PER_GALLON_GASOLINE);
        for r in [&a, &b] {
            say!(
                "   {name:6} SoC0 {:5.2} % -> {:5.2} %, fuel {:6.1} g, net battery {:+6.3} kWh, fuel-only {:5.2} mpg",
                100.0 * r.soc_initial,
                100.0 * r.soc_final,
                r.fuel_g,
                r.battery_kwh,
                r.mpg.unwrap_or(f64::NAN)
            );
        }
        let reference = epa.ok().map(|e| match name {
            "ftp75" => &e.ftp,
            "hwfet" => &e.hwfet,
            _ => &e.us06,
        });
        let comparison = match reference {
            Some(values) if !values.is_empty() => {
                let mean = values.iter().sum::<f64>() / values.len() as f64;
                format!(
                    " against EPA {} (mean {mean:.2}): {:+.1} %",
                    values
                        .iter()
                        .map(|v| format!("{v}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    100.0 * (mpg0 / mean - 1.0)
                )
            }
            _ => String::new(),
        };
        say!(
            "   {name:6} at zero net battery energy: {fuel0:6.1} g = {mpg0:5.2} mpg{comparison} (slope {:.0} g/kWh)",
            -slope
        );
    }
    say!("   Where they differ: the model is always warm, as the thesis's is, while EPA's FTP includes a cold-start bag; the loss coefficients that are not published were calibrated to bring all three within ±10 %.");
    Ok(())
}

fn charge_depleting(
    vehicle: &Vehicle,
    cycle: &dyn Fn(&str) -> anyhow::Result<Cycle>,
) -> anyhow::Result<()> {
    say!();
    say!("3. Charge-depleting consumption from 90 % SoC, aux {AUX_W} W");
    for mass_kg in [vehicle.body.mass_kg, EPA_TEST_MASS_KG] {
        let v = vehicle.with_mass_kg(mass_kg)?;
        let mut per_km = [0.0; 3];
        let mut kwh_per_soc = 0.0;
        for (i, name) in ["udds", "ftp75", "hwfet"].into_iter().enumerate() {
            let m = simulate(&v, &cycle(name)?, 0.90)?;
            per_km[i] = m.battery_kwh / (m.distance_m / 1e3);
            if i == 0 {
                kwh_per_soc = m.battery_kwh / (m.soc_initial - m.soc_final);
            }
            say!(
                "   {mass_kg:>6.1} kg {name:6}: {:5.3} kWh for {:5.2} % SoC over {:5.2} km = {:5.1} Wh/km ({:5.1} Wh/mi), fuel {:.0} g",
                m.battery_kwh,
                100.0 * (m.soc_initial - m.soc_final),
                m.distance_m / 1e3,
                1e3 * per_km[i],
                M_PER_MILE * per_km[i],
                m.fuel_g
            );
        }
        let usable_kwh = kwh_per_soc * (0.90 - 0.26);
        let km_per_mile = M_PER_MILE / 1e3;
        let (city_mi, highway_mi) = (
            usable_kwh / per_km[0] / km_per_mile,
            usable_kwh / per_km[2] / km_per_mile,
        );
        say!(
            "   {mass_kg:>6.1} kg usable 90 % -> 26 %: {usable_kwh:5.2} kWh; unadjusted range UDDS {city_mi:5.1} mi, HWFET {highway_mi:5.1} mi; label-style 0.7 × (55/45) = {:5.1} mi (label: 33 mi)",
            0.7 * (0.55 * city_mi + 0.45 * highway_mi)
        );
    }
    say!("   Where the range differs from the label: the usable window 90 % -> 26 % is an assumption (it is not published), and the 0.7 label adjustment is EPA's generic one.");
    Ok(())
}
