//! `phevlab vehicle export`: write every map and scalar of a vehicle (see `shared::vehicle::export`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use shared::vehicle::Vehicle;

use crate::output::check_folder;
use crate::say;

#[derive(Debug, clap::Subcommand)]
pub enum VehicleCommand {
    /// Write every map as CSV, every scalar as JSON, and a vehicle.yaml that reads them back.
    Export {
        /// Vehicle file (default: the built-in 2017 Pacifica Hybrid).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Output folder (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Loads `--vehicle`, or the built-in Pacifica Hybrid when none is given.
pub fn load_vehicle(path: Option<&Path>) -> anyhow::Result<Vehicle> {
    match path {
        Some(p) => Vehicle::from_file(p).context("reading the vehicle"),
        None => Ok(Vehicle::pacifica_hybrid()),
    }
}

pub fn run(cmd: VehicleCommand) -> anyhow::Result<()> {
    match cmd {
        VehicleCommand::Export { vehicle, out } => {
            let out = check_folder("--out", &out)?;
            let v = load_vehicle(vehicle.as_deref())?;
            let files = shared::vehicle::export::export(&v, &out)
                .with_context(|| format!("--out {}: writing", out.display()))?;
            say!("exported {} to {}", v.name, out.display());
            for f in files {
                say!("  {:<28} {}", f.file_name, f.what);
            }
            Ok(())
        }
    }
}
