//! `phevlab diagnose` (model-vs-recording diagnosis, see `shared::diagnose`) and `phevlab
//! scenarios` (concealed-effect recordings with a manifest; `--score` also diagnoses every case
//! and prints the suite's table).

use std::path::{Path, PathBuf};

use anyhow::Context;
use rayon::prelude::*;
use shared::diagnose::scenarios::logger::LoggerKind;
use shared::diagnose::scenarios::{self, CaseOut, Drives};
use shared::diagnose::{report, suite};
use shared::protocol::diagnosis::DiagnosisReport;
use shared::vehicle::Vehicle;

use crate::vehicle_cmd::load_vehicle;

#[derive(Debug, clap::Args)]
pub struct DiagnoseArgs {
    /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Recordings the candidate terms are fitted on (CSV, see the README for the columns).
    #[arg(long, num_args = 1.., required = true)]
    pub calibrate: Vec<PathBuf>,
    /// Held-out recordings the terms must improve (default: the last calibration recording, or
    /// the second half of a single one).
    #[arg(long, num_args = 1..)]
    pub validate: Vec<PathBuf>,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write report.txt, report.json and one SVG figure per recording here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Interpolate recordings with gaps or uneven steps onto a uniform grid instead of refusing them.
    #[arg(long)]
    pub resample: bool,
}

pub fn run_diagnose(args: DiagnoseArgs) -> anyhow::Result<()> {
    let vehicle = load_vehicle(args.vehicle.as_deref())?;
    let (cal, val) = shared::diagnose::read_recordings(
        &args.calibrate,
        &args.validate,
        args.resample,
        |path, r| {
            if !r.ignored_columns.is_empty() {
                // stderr, so that `--json` output stays parseable.
                eprintln!(
                    "warning: {}: ignoring columns the recording format does not know: {}",
                    path.display(),
                    r.ignored_columns.join(", ")
                );
            }
        },
    )?;
    let d = shared::diagnose::run(&vehicle, cal, val).context("diagnosing")?;
    let text = report::text(&d);
    let json = serde_json::to_string_pretty(&d.report)?;
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(dir.join("report.txt"), &text)?;
        std::fs::write(dir.join("report.json"), &json)?;
        let figures = report::figures(&d);
        for (name, svg) in &figures {
            std::fs::write(dir.join(name), svg).with_context(|| format!("writing {name}"))?;
        }
        // stderr, so that the report (or --json) on stdout stays clean.
        eprintln!(
            "wrote report.txt, report.json and {} figure(s) to {}",
            figures.len(),
            dir.display()
        );
    }
    if args.json {
        println!("{json}");
    } else {
        print!("{text}");
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct ScenariosArgs {
    /// Output folder (created if missing): recordings and manifest.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the hidden effects' parameters and of the sensor noise.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = |s: &str| crate::args::SEED.parse(s).map(|n| n as u64))]
    pub seed: u64,
    /// The model vehicle the truth is derived from (default: the built-in Pacifica Hybrid).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Noise levels (multiples of each sensor's base noise).
    #[arg(long, num_args = 1.., default_values_t = scenarios::NOISE_LEVELS.to_vec(),
          allow_negative_numbers = true, value_parser = |s: &str| crate::args::NOISE_LEVEL.parse(s))]
    pub noise: Vec<f64>,
    /// Read route19.yaml, mixed-highway.yaml and short-urban.yaml from this folder instead of the
    /// built-in copies of campaigns/routes
    #[arg(long)]
    pub routes_dir: Option<PathBuf>,
    /// Read udds.csv and hwfet.csv (for FTP-75 and the modified MCT) from this folder instead of
    /// the built-in EPA schedules.
    #[arg(long)]
    pub cycles_dir: Option<PathBuf>,
    /// Also diagnose every case against its manifest and print the suite's table.
    #[arg(long)]
    pub score: bool,
    /// Score the reports another diagnoser wrote instead of diagnosing: `<DIR>/<case>.report.json`
    /// per case, in the format of `phevlab diagnose --json` (an older build, another tool), with
    /// the case file names `--score` uses. Implies `--score`.
    #[arg(long, value_name = "DIR")]
    pub score_reports: Option<PathBuf>,
    /// Write only the timing case: a hidden HVAC load over two drives of about an hour each.
    #[arg(long)]
    pub hour: bool,
    /// Sample step of the recordings, s (the truth plant and its controller step at it, or a
    /// tenth of it behind a logger that is not ideal)
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true,
          value_parser = |s: &str| crate::args::SAMPLE_STEP.parse(s))]
    pub dt: f64,
    /// Loggers between the truth and the recordings: ideal (the truth at each tick), typical (CAN
    /// means, latencies, a lagged and polled fuel rate), harsh (last values, drifting device
    /// clocks, slow channels, lost frames and rows, coarse quanta)
    #[arg(long, num_args = 1.., default_values = ["ideal", "typical", "harsh"],
          value_parser = |s: &str| LoggerKind::parse(s).ok_or_else(|| format!("`{s}` is not a logger; allowed: ideal, typical, harsh")))]
    pub logger: Vec<LoggerKind>,
    /// Only these cases (their names without the noise level: `fuel_map_scale`, `null1`,
    /// `hidden_aux_load+fuel_map_scale`, `thesis`, ...)
    #[arg(long, num_args = 1..)]
    pub case: Vec<String>,
}

pub fn run_scenarios(args: ScenariosArgs) -> anyhow::Result<()> {
    let vehicle = load_vehicle(args.vehicle.as_deref())?;
    let drives = Drives::load(args.routes_dir.as_deref(), args.cycles_dir.as_deref())?;
    let mut specs: Vec<_> = Vec::new();
    for &logger in &args.logger {
        for &l in &args.noise {
            if args.hour {
                specs.push(scenarios::hour_case(l, logger));
            } else {
                specs.extend(scenarios::suite(l, logger));
            }
        }
    }
    if !args.case.is_empty() {
        let known: std::collections::BTreeSet<String> = specs
            .iter()
            .map(|s| s.name.split('@').next().unwrap_or("").to_owned())
            .collect();
        if let Some(c) = args.case.iter().find(|c| !known.contains(*c)) {
            anyhow::bail!(
                "--case {c}: no such case; the cases are: {}",
                known.into_iter().collect::<Vec<_>>().join(", ")
            );
        }
        specs.retain(|s| {
            args.case
                .iter()
                .any(|c| s.name.split('@').next() == Some(c.as_str()))
        });
    }
    for s in &mut specs {
        s.dt_s = args.dt;
    }
    let cases: Vec<CaseOut> = specs
        .par_iter()
        .map(|s| scenarios::generate_case(&vehicle, &drives, s, args.seed))
        .collect::<Result<_, _>>()?;
    let manifest = scenarios::write(&args.out, &vehicle, args.seed, &cases)?;
    println!("wrote {} cases to {}", cases.len(), manifest.display());
    if let Some(dir) = &args.score_reports {
        score_reports(&vehicle, &cases, dir)?;
    } else if args.score {
        score(&vehicle, &cases, &args.out)?;
    }
    Ok(())
}

/// The file stem `--score` gives a case's outputs.
fn case_stem(c: &CaseOut) -> String {
    c.manifest.case.replace(['+', '@'], "-")
}

/// Scores every case on the report `report_of` gives it, and prints the suite's table.
fn score_cases(
    vehicle: &Vehicle,
    cases: &[CaseOut],
    mut report_of: impl FnMut(&CaseOut, &Vehicle) -> anyhow::Result<DiagnosisReport>,
) -> anyhow::Result<()> {
    let mut scores = Vec::new();
    for c in cases {
        let v = c.model_vehicle.as_ref().unwrap_or(vehicle);
        let mut s = suite::score_report(c, &report_of(c, v)?);
        s.oracle_reduction = suite::oracle_reduction(v, c);
        scores.push(s);
    }
    print!("{}", suite::table(&scores));
    Ok(())
}

/// `--score-reports`: the reports another diagnoser wrote into `dir`.
fn score_reports(vehicle: &Vehicle, cases: &[CaseOut], dir: &Path) -> anyhow::Result<()> {
    score_cases(vehicle, cases, |c, _| {
        let path = dir.join(format!("{}.report.json", case_stem(c)));
        let text = shared::files::read_regular_file(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{} is not a diagnosis report", path.display()))
    })
}

/// `--score`: every case diagnosed here, its report and residuals written into `dir`.
fn score(vehicle: &Vehicle, cases: &[CaseOut], dir: &Path) -> anyhow::Result<()> {
    score_cases(vehicle, cases, |c, v| {
        let d = shared::diagnose::run(v, c.calibrate.clone(), c.validate.clone())?;
        write_residuals(&d, &dir.join(format!("{}.residuals.csv", case_stem(c))))?;
        std::fs::write(
            dir.join(format!("{}.report.json", case_stem(c))),
            serde_json::to_string_pretty(&d.report)?,
        )?;
        Ok(d.report)
    })
}

/// The component residuals of the model without terms, with physical features, for comparison
/// tools (scripts/pysindy_compare.py): `report::residuals_csv`.
fn write_residuals(d: &shared::diagnose::Diagnosis, path: &Path) -> anyhow::Result<()> {
    std::fs::write(path, report::residuals_csv(d))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
