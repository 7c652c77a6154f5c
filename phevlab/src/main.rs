//! `phevlab`: the one user-facing binary. Each subcommand lives in its own module and turns
//! command-line arguments into calls of the `shared` library; errors carry context and exit 1.

use clap::{Parser, Subcommand};

mod args;
mod bench;
mod bench_campaign;
mod bench_dp;
mod bench_queue;
mod diagnose_cmd;
mod embedded;
mod measure;
mod output;
mod plot;
mod progress;
mod route_cmd;
mod run;
mod serve;
mod simulate;
mod solve;
mod study;
mod sumo;
mod validate;
mod vehicle_cmd;

#[derive(Debug, Parser)]
#[command(
    name = "phevlab",
    version,
    about = "Energy studies of plug-in hybrid electric vehicles"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Drive a cycle or a route through the forward simulator with the CD-CS baseline.
    Simulate(simulate::SimulateArgs),
    /// Timing commands (not tests).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Export a vehicle: every map as CSV, every scalar as JSON.
    #[command(subcommand)]
    Vehicle(vehicle_cmd::VehicleCommand),
    /// Co-optimise speed and power split over a route by dynamic programming (thesis ch. 3).
    Solve(solve::SolveArgs),
    /// Pareto fronts of travel time vs energy over γ (thesis Figs. 3.7/3.12/3.17).
    Pareto(study::ParetoArgs),
    /// Tables of thesis §3.3.
    #[command(subcommand)]
    Study(study::StudyCommand),
    /// The DP against the simulated CD-CS baseline at the γ matching its travel time (Table 3.2).
    Compare(study::CompareArgs),
    /// Chapter-2 validation: Table 2.2 beside the thesis, EPA charge-sustaining fuel economy,
    /// charge-depleting consumption and range, with the reasons where the numbers differ.
    Validate(validate::ValidateArgs),
    /// Replay recordings through the model, locate the mismatch, name and fit the missing physics.
    Diagnose(diagnose_cmd::DiagnoseArgs),
    /// Write concealed-effect recordings (hidden effects, sensor noise) with a manifest.
    Scenarios(diagnose_cmd::ScenariosArgs),
    /// Routes: import from SUMO.
    #[command(subcommand)]
    Route(route_cmd::RouteCommand),
    /// Run a charging campaign (thesis ch. 4-5) on an embedded service (coordinator on loopback,
    /// local workers) and write its tables and figures; `--in-process` skips the service.
    Run(embedded::RunArgs),
    /// The campaign coordinator: REST API and job queue on a SQLite file.
    Serve(serve::ServeArgs),
    /// Submit a campaign (its spec and every file it names) to a coordinator; prints its id and URL.
    Submit(serve::SubmitArgs),
    /// A worker: pulls jobs from a coordinator until stopped (SIGTERM releases or finishes its job).
    Work(serve::WorkArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Bench(cmd) => bench::run(cmd),
        Command::Vehicle(cmd) => vehicle_cmd::run(cmd),
        Command::Solve(args) => solve::run(args),
        Command::Pareto(args) => study::run_pareto(args),
        Command::Study(cmd) => study::run_study(cmd),
        Command::Compare(args) => study::run_compare(args),
        Command::Validate(args) => validate::run(args),
        Command::Diagnose(args) => diagnose_cmd::run_diagnose(args),
        Command::Scenarios(args) => diagnose_cmd::run_scenarios(args),
        Command::Route(cmd) => route_cmd::run(cmd),
        Command::Run(args) => embedded::run_command(args),
        Command::Serve(args) => serve::run_serve(args),
        Command::Submit(args) => serve::run_submit(args),
        Command::Work(args) => serve::run_work(args),
    };
    if let Err(err) = result {
        // `phevlab … | head` closes standard output early: the write that fails ends the
        // program quietly, as in other Unix tools (every write to stdout returns its error).
        if is_closed_stdout(&err) {
            std::process::exit(0);
        }
        eprintln!("error: {}", error_chain(&err));
        std::process::exit(1);
    }
}

/// Whether `err` is a write to a closed pipe.
fn is_closed_stdout(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message already
/// holds (library errors often quote their source, e.g. the OS error of a missing file).
fn error_chain(err: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every subcommand, with the path of subcommands leading to it.
    fn all_args() -> Vec<(String, clap::Arg)> {
        fn walk(cmd: &clap::Command, path: &str, out: &mut Vec<(String, clap::Arg)>) {
            let path = format!("{path} {}", cmd.get_name());
            for arg in cmd.get_arguments() {
                out.push((path.clone(), arg.clone()));
            }
            for sub in cmd.get_subcommands() {
                walk(sub, &path, out);
            }
        }
        let mut out = Vec::new();
        walk(&Cli::command(), "", &mut out);
        out
    }

    #[test]
    fn every_flag_has_a_help_line() {
        let missing: Vec<String> = all_args()
            .iter()
            .filter(|(_, a)| !["help", "version"].contains(&a.get_id().as_str()))
            .filter(|(_, a)| a.get_help().is_none())
            .map(|(p, a)| format!("{p} --{}", a.get_id()))
            .collect();
        assert!(missing.is_empty(), "flags without help: {missing:?}");
    }

    /// Flags whose ranges the library checks where the value enters a model.
    const LIBRARY_CHECKED: [&str; 5] = [
        "gamma",
        "gammas",
        "soc_terminal",
        "fuel_norm_gps",
        "aux_power_w",
    ];

    #[test]
    fn every_numeric_flag_takes_a_negative_number_and_answers_with_its_range() {
        use std::any::TypeId;
        let mut numeric = 0;
        for (path, arg) in all_args() {
            let parser = arg.get_value_parser();
            let id = parser.type_id();
            if !(id == TypeId::of::<f64>() || id == TypeId::of::<usize>()) {
                continue;
            }
            numeric += 1;
            let flag = format!("{path} --{}", arg.get_id());
            assert!(
                arg.is_allow_negative_numbers_set(),
                "{flag} refuses a negative number as an unknown argument"
            );
            let long = arg.get_long().expect("numeric flags are long flags");
            // A scenario's settings are plain numbers here: `shared::dp::Scenario` (and the
            // simulator, for P_aux) checks their ranges, once, with the same message in every
            // command (tests/it/cli.rs holds the messages).
            if LIBRARY_CHECKED.contains(&arg.get_id().as_str()) {
                continue;
            }
            for bad in ["-6", "1e300"] {
                let mut words: Vec<String> = path.split_whitespace().map(str::to_owned).collect();
                words.push(format!("--{long}"));
                words.push(bad.to_owned());
                let err = Cli::try_parse_from(&words)
                    .expect_err(&format!("{flag} {bad} must be refused"));
                assert_eq!(
                    err.kind(),
                    clap::error::ErrorKind::ValueValidation,
                    "{flag} {bad}: {err}"
                );
                assert!(err.to_string().contains("allowed"), "{flag} {bad}: {err}");
            }
        }
        assert!(numeric >= 25, "only {numeric} numeric flags found");
    }
}
