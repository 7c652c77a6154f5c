//! `phevlab`: the one user-facing binary. Each subcommand lives in its own module and turns
//! command-line arguments into calls of the `shared` library; errors carry context and exit 1.

use clap::{Parser, Subcommand};

mod bench;
mod bench_dp;
mod bench_queue;
mod embedded;
mod plot;
mod route_cmd;
mod run;
mod serve;
mod simulate;
mod solve;
mod study;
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
    /// Routes: import from SUMO.
    #[command(subcommand)]
    Route(route_cmd::RouteCommand),
    /// Run a charging campaign (thesis ch. 4-5) on an embedded service (coordinator on loopback,
    /// local workers) and write its tables and figures; `--in-process` skips the service.
    Run(embedded::RunArgs),
    /// The campaign coordinator: REST API and job queue on a SQLite file.
    Serve(serve::ServeArgs),
    /// A worker: pulls jobs from a coordinator until stopped (SIGTERM releases or finishes its job).
    Work(serve::WorkArgs),
}

fn main() {
    // `phevlab … | head` closes stdout early: that ends the program quietly, as in other Unix
    // tools, rather than as a panic with a backtrace.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied());
        if message.is_some_and(|m| m.contains("Broken pipe")) {
            std::process::exit(0);
        }
        default_hook(info);
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Bench(cmd) => bench::run(cmd),
        Command::Vehicle(cmd) => vehicle_cmd::run(cmd),
        Command::Solve(args) => solve::run(args),
        Command::Pareto(args) => study::run_pareto(args),
        Command::Study(cmd) => study::run_study(cmd),
        Command::Compare(args) => study::run_compare(args),
        Command::Route(cmd) => route_cmd::run(cmd),
        Command::Run(args) => embedded::run_command(args),
        Command::Serve(args) => serve::run_serve(args),
        Command::Work(args) => serve::run_work(args),
    };
    if let Err(err) = result {
        eprintln!("error: {}", error_chain(&err));
        std::process::exit(1);
    }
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
