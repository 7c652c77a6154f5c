//! The vehicle: every component model of thesis ch. 2, resolved from a vehicle file into SI.
//!
//! Invariant: a [`Vehicle`] has passed validation — every scalar finite and in range, every map
//! finite on a strictly increasing grid, fuel rising with torque, V_oc rising with SoC — so the
//! models never check their inputs in hot loops. Construction is the only place that can fail.
//!
//! # The default vehicle: what is published, what is assumed
//!
//! (Moved here from ARCHITECTURE.md, which keeps the map; this is the detail beside the code.)
//!
//!
//! Published and used as is: test mass 2,599 kg (5,730 lb, thesis), EPA target road load A/B/C,
//! axle ratio 3.59 and the rolling radius 0.354 m implied by N/V 43.3, 3.6 L, idle 1,100 rpm, redline
//! 5,792 rpm, 16 kWh / 47.7 Ah, V_BATT,min 259.2 V, SoC_min 25.83 %, LHV 42,761 J/g, fuel gain 1.155,
//! P_AUX 600 W. Everything else is marked `assumption: true` in the YAML with its reasoning: tooth
//! counts (n_S 30, n_R 66, n_R̄ 60, n_T 60, n_B 24: MGA stays under 15,000 rpm on the operating line,
//! MGB reaches 50 m/s), motor ratings (MGA 67 kW / 160 N·m, MGB 85 kW / 315 N·m), inertias, the
//! Willans engine map (raw peak brake efficiency about 41 %), the motor loss coefficients, the
//! transmission loss coefficients, V_oc(SoC) (96 cells, C_nom·∫V_oc dSoC = 16.0 kWh) and R_0(SoC), and
//! the CD-CS calibration. The assumed loss coefficients were calibrated so that charge-sustaining
//! FTP, HWFET and US06 fuel economy at 5,250 lb fall within ±10 % of EPA's unadjusted results
//! (`phevlab validate`), and the maps' shapes are checked against measured ADVISOR maps
//! (`tests/it/advisor_maps.rs`). A user replaces any map by a CSV (`{csv: file.csv}`).

pub mod battery;
pub mod body;
pub mod controller;
pub mod engine;
pub mod export;
pub mod motor;
mod read;
pub mod split;
pub mod transmission;

use std::path::Path;

pub use read::VehicleError;

use crate::files::FileSource;
use crate::protocol::vehicle_file::VehicleFile;
use crate::units::Dimension;
use battery::Battery;
use body::Body;
pub use controller::CdCsCalibration;
use engine::Engine;
use motor::Motor;
use read::FieldReader;
use split::EvSplitMap;
use transmission::Transmission;

/// The default vehicle, as shipped in `campaigns/vehicles/pacifica-hybrid.yaml`.
pub const PACIFICA_HYBRID_YAML: &str =
    include_str!("../../../campaigns/vehicles/pacifica-hybrid.yaml");

#[derive(Debug, Clone)]
pub struct Vehicle {
    pub name: String,
    pub body: Body,
    pub engine: Engine,
    pub battery: Battery,
    pub mga: Motor,
    pub mgb: Motor,
    pub transmission: Transmission,
    pub aux_power_w: f64,
    pub controller: CdCsCalibration,
    /// The EV-mode MGA torque that minimises battery power (Fig. 3.2).
    pub ev_split: EvSplitMap,
    /// The file as read, for export and provenance.
    pub file: VehicleFile,
}

impl Vehicle {
    /// The shipped 2017 Pacifica Hybrid reconstruction.
    pub fn pacifica_hybrid() -> Vehicle {
        Vehicle::from_yaml_str(
            PACIFICA_HYBRID_YAML,
            "campaigns/vehicles/pacifica-hybrid.yaml (built in)",
            Path::new("."),
        )
        .expect("the shipped vehicle file is valid (checked by tests)")
    }

    /// Reads and validates a vehicle file; CSV maps are found relative to its folder.
    pub fn from_file(path: &Path) -> Result<Vehicle, VehicleError> {
        Vehicle::from_source(&crate::files::Disk::here(), &path.display().to_string())
    }

    /// Reads and validates the vehicle file at logical path `path` of `files` (see
    /// [`crate::files`]); the CSV maps it names are read from `files` too.
    pub fn from_source(files: &dyn FileSource, path: &str) -> Result<Vehicle, VehicleError> {
        let text = files.read(path).map_err(|source| VehicleError::Io {
            file: path.to_owned(),
            source,
        })?;
        Vehicle::from_yaml_in(&text, path, files, crate::files::parent(path))
    }

    /// A vehicle file's text; CSV maps are read from the disk, relative to `base_dir`.
    pub fn from_yaml_str(text: &str, file: &str, base_dir: &Path) -> Result<Vehicle, VehicleError> {
        Vehicle::from_yaml_in(
            text,
            file,
            &crate::files::Disk::here(),
            &base_dir.display().to_string(),
        )
    }

    /// A vehicle file's text; the CSV maps it names are read from `files`, relative to the
    /// logical folder `base`.
    pub fn from_yaml_in(
        text: &str,
        file: &str,
        files: &dyn FileSource,
        base: &str,
    ) -> Result<Vehicle, VehicleError> {
        let parsed: VehicleFile =
            serde_saphyr::from_str(text).map_err(|e| VehicleError::Parse {
                file: file.to_owned(),
                message: read::with_yaml_path(text, crate::protocol::yaml_error(&e, file)),
            })?;
        Vehicle::from_parsed_in(parsed, file, files, base)
    }

    /// A parsed vehicle file; CSV maps are read from the disk, relative to `base_dir`.
    pub fn from_parsed(
        f: VehicleFile,
        file: &str,
        base_dir: &Path,
    ) -> Result<Vehicle, VehicleError> {
        Vehicle::from_parsed_in(
            f,
            file,
            &crate::files::Disk::here(),
            &base_dir.display().to_string(),
        )
    }

    pub fn from_parsed_in(
        f: VehicleFile,
        file: &str,
        files: &dyn FileSource,
        base: &str,
    ) -> Result<Vehicle, VehicleError> {
        let r = FieldReader::new(file, files, base);
        let body = Body::read(&r.section("body"), &f.body)?;
        let engine = Engine::read(&r.section("engine"), &f.engine)?;
        let battery = Battery::read(&r.section("battery"), &f.battery)?;
        let mga = Motor::read(&r.section("mga"), &f.mga)?;
        let mgb = Motor::read(&r.section("mgb"), &f.mgb)?;
        let transmission = Transmission::read(&r.section("transmission"), &f.transmission)?;
        let aux_power_w = r.scalar(
            "auxiliary_power",
            &f.auxiliary_power,
            Dimension::Power,
            crate::limits::AUX_POWER_W.into(),
        )?;
        let controller =
            CdCsCalibration::read(&r.section("controller"), &f.controller, battery.soc_min)?;
        let ev_split = EvSplitMap::compute(&mga, &mgb, &transmission)
            .map_err(|e| r.error("mga/mgb", e.to_string()))?;

        Ok(Vehicle {
            name: f.name.clone(),
            body,
            engine,
            battery,
            mga,
            mgb,
            transmission,
            aux_power_w,
            controller,
            ev_split,
            file: f,
        })
    }

    /// M_eq of Eq. (2.20): vehicle mass plus the rotating inertias reflected to the wheels.
    pub fn equivalent_mass_kg(&self) -> f64 {
        let t = &self.transmission;
        let r2 = self.body.wheel_radius_m * self.body.wheel_radius_m;
        self.body.mass_kg
            + 4.0 * self.body.wheel_inertia_kgm2 / r2
            + self.engine.inertia_kgm2 / r2
                * (t.transfer_teeth / (t.ring_teeth + t.sun_teeth) * t.final_drive).powi(2)
            + self.mga.inertia_kgm2 / r2 * (t.transfer_teeth / t.sun_teeth * t.final_drive).powi(2)
            + self.mgb.inertia_kgm2 / r2
                * (t.transfer_teeth / t.mgb_gear_teeth * t.final_drive).powi(2)
    }

    /// The same vehicle at another test mass (e.g. EPA's 5,250 lb equivalent test weight).
    pub fn with_mass_kg(&self, mass_kg: f64) -> Result<Vehicle, VehicleError> {
        let allowed = crate::limits::BODY_MASS_KG;
        if !allowed.contains(mass_kg) {
            return Err(VehicleError::Field {
                file: "--mass-kg".into(),
                field: "body.mass".into(),
                message: format!("value {mass_kg} kg is out of range; allowed {allowed}"),
            });
        }
        let mut v = self.clone();
        v.body.mass_kg = mass_kg;
        v.file.body.mass = crate::protocol::vehicle_file::Quantity {
            value: mass_kg,
            unit: "kg".into(),
            source: "overridden on the command line".into(),
            assumption: false,
        };
        Ok(v)
    }

    /// ω_wheel = v / R_wheel, Eq. (2.10).
    #[inline]
    pub fn wheel_speed_radps(&self, speed_mps: f64) -> f64 {
        speed_mps / self.body.wheel_radius_m
    }
}

#[cfg(test)]
mod tests;
