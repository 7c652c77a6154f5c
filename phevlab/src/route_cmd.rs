//! `phevlab route import-sumo`: a SUMO network and one vehicle's FCD output as a route file.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};
use shared::protocol::route_file::RouteFile;

#[derive(Debug, Subcommand)]
pub enum RouteCommand {
    /// Turn a SUMO network (.net.xml) and an FCD trace (sumo --fcd-output, with
    /// --fcd-output.distance) into a distance-indexed route: lane speed limits, every standstill
    /// a stop sign (thesis §4.2.1).
    ImportSumo(ImportSumoArgs),
}

#[derive(Debug, Args)]
pub struct ImportSumoArgs {
    /// The network the vehicle drove (.net.xml).
    #[arg(long)]
    net: PathBuf,
    /// The FCD output of the run (.xml).
    #[arg(long)]
    fcd: PathBuf,
    /// The vehicle to import, when the FCD holds several.
    #[arg(long)]
    vehicle: Option<String>,
    /// The route's name.
    #[arg(long)]
    name: String,
    /// Where to write the route (YAML).
    #[arg(long)]
    out: PathBuf,
    /// A comment block put at the top of the file (the assumptions behind the trip).
    #[arg(long, default_value = "")]
    comment: String,
}

pub fn run(cmd: RouteCommand) -> anyhow::Result<()> {
    match cmd {
        RouteCommand::ImportSumo(a) => {
            let read = |p: &PathBuf| {
                shared::files::read_regular_file_max(p, shared::files::MAX_SUMO_BYTES)
                    .with_context(|| format!("reading {}", p.display()))
            };
            let (net, fcd) = (read(&a.net)?, read(&a.fcd)?);
            let (file, route) = crate::sumo::import(
                &a.name,
                &net,
                &a.net.display().to_string(),
                &fcd,
                &a.fcd.display().to_string(),
                a.vehicle.as_deref(),
            )?;
            std::fs::write(&a.out, yaml(&file, &a.comment))
                .with_context(|| format!("writing {}", a.out.display()))?;
            println!(
                "{}: {:.0} m, {} speed-limit segments, {} stops",
                a.out.display(),
                route.length_m,
                route.speed_limits.len(),
                route.stops.len()
            );
            Ok(())
        }
    }
}

/// The route file in the flow style of the hand-written routes.
fn yaml(f: &RouteFile, comment: &str) -> String {
    let mut s = String::new();
    for line in comment.lines() {
        s.push_str(&format!("# {line}\n"));
    }
    let quote = |t: &str| serde_json::to_string(t).expect("a string serialises");
    s.push_str(&format!("name: {}\n", quote(&f.name)));
    s.push_str(&format!("description: {}\n", quote(&f.description)));
    s.push_str(&format!("length_m: {}\n", f.length_m));
    s.push_str("speed_limits:\n");
    for l in &f.speed_limits {
        let limit = l.limit_mps.expect("the importer writes m/s");
        s.push_str(&format!(
            "  - {{from_m: {}, limit_mps: {limit}}}\n",
            l.from_m
        ));
    }
    if !f.stops.is_empty() {
        s.push_str("stops:\n");
        for st in &f.stops {
            s.push_str(&format!("  - {{at_m: {}, kind: stop_sign}}\n", st.at_m));
        }
    }
    s
}
