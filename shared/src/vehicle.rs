//! The vehicle: every component model of thesis ch. 2, resolved from a vehicle file into SI.
//!
//! Invariant: a [`Vehicle`] has passed validation — every scalar finite and in range, every map
//! finite on a strictly increasing grid, fuel rising with torque, V_oc rising with SoC — so the
//! models never check their inputs in hot loops. Construction is the only place that can fail.

pub mod battery;
pub mod body;
pub mod engine;
pub mod export;
pub mod motor;
mod read;
pub mod split;
pub mod transmission;

use std::path::Path;

pub use read::VehicleError;

use crate::files::FileSource;
use crate::grid::{Table1, Table2};
use crate::protocol::vehicle_file::{
    ControllerFile, FuelMapFile, MeshLossFile, MotorFile, MotorLossFile, SpinLossFile, VehicleFile,
};
use crate::units::Dimension;
use battery::Battery;
use body::Body;
use engine::{Engine, WillansModel};
use motor::{Motor, MotorLossModel};
use read::{FieldReader, Range};
use split::EvSplitMap;
use transmission::{MeshLossModel, SpinLossModel, Transmission};

/// The default vehicle, as shipped in `campaigns/vehicles/pacifica-hybrid.yaml`.
pub const PACIFICA_HYBRID_YAML: &str =
    include_str!("../../campaigns/vehicles/pacifica-hybrid.yaml");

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

/// Calibration of the production-like CD-CS strategy (see `sim::ems`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CdCsCalibration {
    pub cs_soc_target: f64,
    pub cs_soc_band: f64,
    pub cs_engine_on_power_w: f64,
    pub cs_engine_off_power_w: f64,
    pub cs_charge_gain_w: f64,
    pub engine_min_power_w: f64,
    pub engine_min_on_time_s: f64,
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
        let r = FieldReader { file, files, base };
        use Dimension as D;

        let b = &f.body;
        let body = Body {
            mass_kg: r.scalar(
                "body.mass",
                &b.mass,
                D::Mass,
                Range::closed(300.0, 20_000.0),
            )?,
            road_load_a_n: r.scalar(
                "body.road_load_a",
                &b.road_load_a,
                D::Force,
                Range::non_negative(5_000.0),
            )?,
            road_load_b_nspm: r.scalar(
                "body.road_load_b",
                &b.road_load_b,
                D::ForcePerSpeed,
                Range::closed(-50.0, 200.0),
            )?,
            road_load_c_ns2pm2: r.scalar(
                "body.road_load_c",
                &b.road_load_c,
                D::ForcePerSpeedSquared,
                Range::non_negative(10.0),
            )?,
            wheel_radius_m: r.scalar(
                "body.wheel_radius",
                &b.wheel_radius,
                D::Length,
                Range::closed(0.15, 1.0),
            )?,
            wheel_inertia_kgm2: r.scalar(
                "body.wheel_inertia",
                &b.wheel_inertia,
                D::Inertia,
                Range::non_negative(50.0),
            )?,
        };

        let e = &f.engine;
        let idle = r.scalar(
            "engine.idle_speed",
            &e.idle_speed,
            D::AngularSpeed,
            Range::positive(2_000.0),
        )?;
        let max = r.scalar(
            "engine.max_speed",
            &e.max_speed,
            D::AngularSpeed,
            Range::positive(2_000.0),
        )?;
        if max <= idle {
            return Err(r.error(
                "engine.max_speed",
                format!(
                    "must exceed engine.idle_speed ({} {} = {idle:.2} rad/s), got {} {} = {max:.2} rad/s",
                    e.idle_speed.value, e.idle_speed.unit, e.max_speed.value, e.max_speed.unit
                ),
            ));
        }
        let displacement = r.scalar(
            "engine.displacement",
            &e.displacement,
            D::Volume,
            Range::positive(0.02),
        )?;
        let lhv = r.scalar(
            "engine.fuel_lhv",
            &e.fuel_lhv,
            D::SpecificEnergy,
            Range::closed(10_000.0, 150_000.0),
        )?;
        let max_torque = r.curve(
            "engine.max_torque",
            &e.max_torque,
            (D::AngularSpeed, "speed_radps"),
            (D::Torque, "max_torque_nm", Range::positive(5_000.0)),
        )?;
        let fuel_map = match &e.fuel_map {
            FuelMapFile::Willans(w) => {
                let p = "engine.fuel_map.willans";
                let model = WillansModel {
                    displacement_m3: displacement,
                    fuel_lhv_jpg: lhv,
                    peak_indicated_efficiency: r.scalar(
                        &format!("{p}.peak_indicated_efficiency"),
                        &w.peak_indicated_efficiency,
                        D::Fraction,
                        Range::positive(0.6),
                    )?,
                    best_efficiency_speed_radps: r.scalar(
                        &format!("{p}.best_efficiency_speed"),
                        &w.best_efficiency_speed,
                        D::AngularSpeed,
                        Range::closed(idle, max),
                    )?,
                    efficiency_speed_curvature: r.scalar(
                        &format!("{p}.efficiency_speed_curvature"),
                        &w.efficiency_speed_curvature,
                        D::Dimensionless,
                        Range::non_negative(0.9),
                    )?,
                    fmep_pa: [
                        r.scalar(
                            &format!("{p}.fmep_0"),
                            &w.fmep_0,
                            D::Pressure,
                            Range::non_negative(5e5),
                        )?,
                        r.scalar(
                            &format!("{p}.fmep_1"),
                            &w.fmep_1,
                            D::Pressure,
                            Range::non_negative(5e5),
                        )?,
                        r.scalar(
                            &format!("{p}.fmep_2"),
                            &w.fmep_2,
                            D::Pressure,
                            Range::non_negative(5e5),
                        )?,
                    ],
                    enrichment_onset: r.scalar(
                        &format!("{p}.enrichment_onset"),
                        &w.enrichment_onset,
                        D::Fraction,
                        Range::closed(0.0, 0.99),
                    )?,
                    enrichment_loss: r.scalar(
                        &format!("{p}.enrichment_loss"),
                        &w.enrichment_loss,
                        D::Fraction,
                        Range::closed(0.0, 0.5),
                    )?,
                };
                if w.speed_points < 2 || w.speed_points > 1000 {
                    return Err(r.error(
                        &format!("{p}.speed_points"),
                        format!("must be in [2, 1000], got {}", w.speed_points),
                    ));
                }
                let step = r.scalar(
                    &format!("{p}.torque_step"),
                    &w.torque_step,
                    D::Torque,
                    Range::closed(0.1, 100.0),
                )?;
                engine::willans_fuel_map(&model, &max_torque, idle, max, w.speed_points, step)
                    .map_err(|e| r.error(p, e.to_string()))?
            }
            FuelMapFile::Csv(rel) => r
                .table2(rel, engine::FUEL_MAP_CORNER)
                .map_err(|e| r.error("engine.fuel_map.csv", e.to_string()))?,
        };
        let fuel_map_csv = match &e.fuel_map {
            FuelMapFile::Csv(rel) => Some(r.path(rel)),
            FuelMapFile::Willans(_) => None,
        };
        check_fuel_map(&r, &fuel_map, fuel_map_csv.as_deref())?;
        let engine = Engine::new(
            fuel_map,
            max_torque,
            idle,
            max,
            r.scalar(
                "engine.inertia",
                &e.inertia,
                D::Inertia,
                Range::non_negative(10.0),
            )?,
            lhv,
            r.scalar(
                "engine.fuel_gain",
                &e.fuel_gain,
                D::Dimensionless,
                Range::closed(0.5, 2.0),
            )?,
            displacement,
        )
        .map_err(|err| r.error("engine", err.to_string()))?;

        let bt = &f.battery;
        let soc_min = r.scalar(
            "battery.soc_min",
            &bt.soc_min,
            D::Fraction,
            Range::closed(0.0, 1.0),
        )?;
        let soc_max = r.scalar(
            "battery.soc_max",
            &bt.soc_max,
            D::Fraction,
            Range::closed(0.0, 1.0),
        )?;
        if soc_max <= soc_min {
            return Err(r.error(
                "battery.soc_max",
                format!("must exceed battery.soc_min ({soc_min}), got {soc_max}"),
            ));
        }
        let v_min = r.scalar(
            "battery.v_min",
            &bt.v_min,
            D::Voltage,
            Range::positive(2_000.0),
        )?;
        let v_max = r.scalar(
            "battery.v_max",
            &bt.v_max,
            D::Voltage,
            Range::positive(2_000.0),
        )?;
        if v_max <= v_min {
            return Err(r.error(
                "battery.v_max",
                format!("must exceed battery.v_min ({v_min} V), got {v_max} V"),
            ));
        }
        let ocv = r.curve(
            "battery.open_circuit_voltage",
            &bt.open_circuit_voltage,
            (D::Fraction, "soc"),
            (D::Voltage, "voltage_v", Range::positive(2_000.0)),
        )?;
        if let Some(i) = (1..ocv.values().len()).find(|&i| ocv.values()[i] < ocv.values()[i - 1]) {
            let (soc, v) = (ocv.axis().values(), ocv.values());
            return Err(r.error(
                "battery.open_circuit_voltage",
                format!(
                    "V_oc must not decrease as SoC rises, but falls from {} V at SoC {} % (point {}) to {} V at SoC {} % (point {i})",
                    v[i - 1],
                    soc[i - 1] * 100.0,
                    i - 1,
                    v[i],
                    soc[i] * 100.0
                ),
            ));
        }
        check_covers_unit_interval(&r, "battery.open_circuit_voltage", &ocv)?;
        let r0 = r.curve(
            "battery.internal_resistance",
            &bt.internal_resistance,
            (D::Fraction, "soc"),
            (D::Resistance, "resistance_ohm", Range::positive(10.0)),
        )?;
        check_covers_unit_interval(&r, "battery.internal_resistance", &r0)?;
        let cells_in_series = r.count("battery.cells_in_series", &bt.cells_in_series, 1_000.0)?;
        let battery = Battery {
            open_circuit_voltage: ocv,
            internal_resistance: r0,
            cells_in_series,
            capacity_c: r.scalar(
                "battery.capacity",
                &bt.capacity,
                D::Charge,
                Range::positive(1e7),
            )?,
            nominal_energy_j: r.scalar(
                "battery.nominal_energy",
                &bt.nominal_energy,
                D::Energy,
                Range::positive(1e10),
            )?,
            v_min,
            v_max,
            soc_min,
            soc_max,
            max_charge_current_a: r.scalar(
                "battery.max_charge_current",
                &bt.max_charge_current,
                D::Current,
                Range::positive(5_000.0),
            )?,
            max_discharge_current_a: r.scalar(
                "battery.max_discharge_current",
                &bt.max_discharge_current,
                D::Current,
                Range::positive(5_000.0),
            )?,
        };

        let mga = read_motor(&r, "mga", &f.mga)?;
        let mgb = read_motor(&r, "mgb", &f.mgb)?;

        let t = &f.transmission;
        let transmission = Transmission {
            sun_teeth: r.count("transmission.sun_teeth", &t.sun_teeth, 500.0)?,
            ring_teeth: r.count("transmission.ring_teeth", &t.ring_teeth, 500.0)?,
            ring_outer_teeth: r.count(
                "transmission.ring_outer_teeth",
                &t.ring_outer_teeth,
                500.0,
            )?,
            transfer_teeth: r.count("transmission.transfer_teeth", &t.transfer_teeth, 500.0)?,
            mgb_gear_teeth: r.count("transmission.mgb_gear_teeth", &t.mgb_gear_teeth, 500.0)?,
            final_drive: r.scalar(
                "transmission.final_drive",
                &t.final_drive,
                D::Dimensionless,
                Range::positive(20.0),
            )?,
            mesh_loss: match &t.mesh_loss {
                MeshLossFile::Model {
                    efficiency,
                    load_drag_torque,
                    reference_power,
                    max_power,
                    max_wheel_speed,
                } => {
                    let p = "transmission.mesh_loss.model";
                    let m = MeshLossModel {
                        efficiency: r.scalar(
                            &format!("{p}.efficiency"),
                            efficiency,
                            D::Fraction,
                            Range::closed(0.5, 1.0),
                        )?,
                        load_drag_torque_nm: r.scalar(
                            &format!("{p}.load_drag_torque"),
                            load_drag_torque,
                            D::Torque,
                            Range::non_negative(100.0),
                        )?,
                        reference_power_w: r.scalar(
                            &format!("{p}.reference_power"),
                            reference_power,
                            D::Power,
                            Range::positive(1e6),
                        )?,
                    };
                    let pmax = r.scalar(
                        &format!("{p}.max_power"),
                        max_power,
                        D::Power,
                        Range::positive(2e6),
                    )?;
                    let wmax = r.scalar(
                        &format!("{p}.max_wheel_speed"),
                        max_wheel_speed,
                        D::AngularSpeed,
                        Range::positive(1e4),
                    )?;
                    transmission::mesh_loss_map(&m, pmax, wmax)
                        .map_err(|e| r.error(p, e.to_string()))?
                }
                MeshLossFile::Csv(rel) => r
                    .table2(rel, transmission::MESH_LOSS_CORNER)
                    .map_err(|e| r.error("transmission.mesh_loss.csv", e.to_string()))?,
            },
            spin_loss: match &t.spin_loss {
                SpinLossFile::Model {
                    wheel_drag_torque,
                    wheel_viscous,
                    carrier_drag_torque,
                    carrier_viscous,
                    max_wheel_speed,
                    max_engine_speed,
                } => {
                    let p = "transmission.spin_loss.model";
                    let m = SpinLossModel {
                        wheel_drag_torque_nm: r.scalar(
                            &format!("{p}.wheel_drag_torque"),
                            wheel_drag_torque,
                            D::Torque,
                            Range::non_negative(100.0),
                        )?,
                        wheel_viscous_nms: r.scalar(
                            &format!("{p}.wheel_viscous"),
                            wheel_viscous,
                            D::Dimensionless,
                            Range::non_negative(10.0),
                        )?,
                        carrier_drag_torque_nm: r.scalar(
                            &format!("{p}.carrier_drag_torque"),
                            carrier_drag_torque,
                            D::Torque,
                            Range::non_negative(100.0),
                        )?,
                        carrier_viscous_nms: r.scalar(
                            &format!("{p}.carrier_viscous"),
                            carrier_viscous,
                            D::Dimensionless,
                            Range::non_negative(10.0),
                        )?,
                    };
                    let wmax = r.scalar(
                        &format!("{p}.max_wheel_speed"),
                        max_wheel_speed,
                        D::AngularSpeed,
                        Range::positive(1e4),
                    )?;
                    let emax = r.scalar(
                        &format!("{p}.max_engine_speed"),
                        max_engine_speed,
                        D::AngularSpeed,
                        Range::positive(1e4),
                    )?;
                    transmission::spin_loss_map(&m, wmax, emax)
                        .map_err(|e| r.error(p, e.to_string()))?
                }
                SpinLossFile::Csv(rel) => r
                    .table2(rel, transmission::SPIN_LOSS_CORNER)
                    .map_err(|e| r.error("transmission.spin_loss.csv", e.to_string()))?,
            },
        };
        for (field, table) in [
            ("transmission.mesh_loss", &transmission.mesh_loss),
            ("transmission.spin_loss", &transmission.spin_loss),
        ] {
            if let Some(v) = table.values().iter().find(|v| **v < 0.0) {
                return Err(r.error(field, format!("losses must be ≥ 0 W, found {v} W")));
            }
        }

        let aux_power_w = r.scalar(
            "auxiliary_power",
            &f.auxiliary_power,
            D::Power,
            Range::non_negative(20_000.0),
        )?;
        let controller = read_controller(&r, &f.controller, soc_min)?;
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
        if !(300.0..=20_000.0).contains(&mass_kg) {
            return Err(VehicleError::Field {
                file: "--mass-kg".into(),
                field: "body.mass".into(),
                message: format!("value {mass_kg} kg is out of range; allowed [300, 20000] kg"),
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

fn read_motor(r: &FieldReader<'_>, name: &str, m: &MotorFile) -> Result<Motor, VehicleError> {
    use Dimension as D;
    let peak_power_w = r.scalar(
        &format!("{name}.peak_power"),
        &m.peak_power,
        D::Power,
        Range::positive(1e6),
    )?;
    let peak_torque_nm = r.scalar(
        &format!("{name}.peak_torque"),
        &m.peak_torque,
        D::Torque,
        Range::positive(5_000.0),
    )?;
    let max_speed_radps = r.scalar(
        &format!("{name}.max_speed"),
        &m.max_speed,
        D::AngularSpeed,
        Range::positive(5_000.0),
    )?;
    let torque_limit = match &m.torque_limit {
        Some(curve) => r.curve(
            &format!("{name}.torque_limit"),
            curve,
            (D::AngularSpeed, "speed_radps"),
            (D::Torque, "max_torque_nm", Range::non_negative(5_000.0)),
        )?,
        None => motor::default_torque_limit(peak_torque_nm, peak_power_w, max_speed_radps, 41)
            .map_err(|e| r.error(name, e.to_string()))?,
    };
    let loss_map = match &m.loss_map {
        MotorLossFile::Physical(p) => {
            let f = format!("{name}.loss_map.physical");
            let model = MotorLossModel {
                copper_w_per_nm2: r.scalar(
                    &format!("{f}.copper"),
                    &p.copper,
                    D::Dimensionless,
                    Range::non_negative(10.0),
                )?,
                iron_w_per_radps15: r.scalar(
                    &format!("{f}.iron"),
                    &p.iron,
                    D::Dimensionless,
                    Range::non_negative(10.0),
                )?,
                mechanical_w_per_radps2: r.scalar(
                    &format!("{f}.mechanical"),
                    &p.mechanical,
                    D::Dimensionless,
                    Range::non_negative(1.0),
                )?,
                constant_w: r.scalar(
                    &format!("{f}.constant"),
                    &p.constant,
                    D::Power,
                    Range::non_negative(10_000.0),
                )?,
            };
            for (field, n) in [
                ("speed_points", p.speed_points),
                ("torque_points", p.torque_points),
            ] {
                if !(3..=1000).contains(&n) {
                    return Err(r.error(
                        &format!("{f}.{field}"),
                        format!("must be in [3, 1000], got {n}"),
                    ));
                }
            }
            motor::physical_loss_map(
                &model,
                peak_torque_nm,
                max_speed_radps,
                p.speed_points,
                p.torque_points,
            )
            .map_err(|e| r.error(&f, e.to_string()))?
        }
        MotorLossFile::Csv(rel) => r
            .table2(rel, motor::LOSS_MAP_CORNER)
            .map_err(|e| r.error(&format!("{name}.loss_map.csv"), e.to_string()))?,
    };
    if let Some(v) = loss_map.values().iter().find(|v| **v < 0.0) {
        return Err(r.error(
            &format!("{name}.loss_map"),
            format!("losses must be ≥ 0 W, found {v} W"),
        ));
    }
    Ok(Motor {
        loss_map,
        torque_limit,
        max_speed_radps,
        peak_power_w,
        peak_torque_nm,
        inertia_kgm2: r.scalar(
            &format!("{name}.inertia"),
            &m.inertia,
            D::Inertia,
            Range::non_negative(10.0),
        )?,
    })
}

fn read_controller(
    r: &FieldReader<'_>,
    c: &ControllerFile,
    soc_min: f64,
) -> Result<CdCsCalibration, VehicleError> {
    use Dimension as D;
    let target = r.scalar(
        "controller.cs_soc_target",
        &c.cs_soc_target,
        D::Fraction,
        Range::closed(soc_min, 1.0),
    )?;
    let on = r.scalar(
        "controller.cs_engine_on_power",
        &c.cs_engine_on_power,
        D::Power,
        Range::non_negative(1e6),
    )?;
    let off = r.scalar(
        "controller.cs_engine_off_power",
        &c.cs_engine_off_power,
        D::Power,
        Range::non_negative(1e6),
    )?;
    if off > on {
        return Err(r.error(
            "controller.cs_engine_off_power",
            format!("must not exceed cs_engine_on_power ({on} W), got {off} W"),
        ));
    }
    Ok(CdCsCalibration {
        cs_soc_target: target,
        cs_soc_band: r.scalar(
            "controller.cs_soc_band",
            &c.cs_soc_band,
            D::Fraction,
            Range::closed(0.0, 0.5),
        )?,
        cs_engine_on_power_w: on,
        cs_engine_off_power_w: off,
        cs_charge_gain_w: r.scalar(
            "controller.cs_charge_gain",
            &c.cs_charge_gain,
            D::Power,
            Range::non_negative(1e8),
        )?,
        engine_min_power_w: r.scalar(
            "controller.engine_min_power",
            &c.engine_min_power,
            D::Power,
            Range::non_negative(1e6),
        )?,
        engine_min_on_time_s: r.scalar(
            "controller.engine_min_on_time",
            &c.engine_min_on_time,
            D::Time,
            Range::non_negative(600.0),
        )?,
    })
}

/// Fuel must not fall as torque rises at a fixed speed; a map that does is mis-built or mis-read.
/// When the map came from `csv`, the error gives its line and column (row ix is line ix + 2).
fn check_fuel_map(
    r: &FieldReader<'_>,
    map: &Table2,
    csv: Option<&str>,
) -> Result<(), VehicleError> {
    let ny = map.y_axis().len();
    let place = |ix: usize, iy: usize| match csv {
        Some(path) => format!(" ({path}, line {}, column {})", ix + 2, iy + 2),
        None => String::new(),
    };
    if let Some(i) = map.values().iter().position(|v| *v < 0.0) {
        let (ix, iy) = (i / ny, i % ny);
        return Err(r.error(
            "engine.fuel_map",
            format!(
                "fuel rates must be ≥ 0 g/s, found {} g/s{}",
                map.values()[i],
                place(ix, iy)
            ),
        ));
    }
    for (ix, w) in map.x_axis().values().iter().enumerate() {
        for iy in 1..ny {
            let (a, b) = (map.at(ix, iy - 1), map.at(ix, iy));
            if b < a {
                return Err(r.error(
                    "engine.fuel_map",
                    format!(
                        "fuel rate must not decrease with torque, but at {w} rad/s it falls from {a} g/s at {} N·m to {b} g/s at {} N·m{}",
                        map.y_axis().values()[iy - 1],
                        map.y_axis().values()[iy],
                        place(ix, iy)
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn check_covers_unit_interval(
    r: &FieldReader<'_>,
    field: &str,
    t: &Table1,
) -> Result<(), VehicleError> {
    let a = t.axis();
    if a.first() > 0.0 || a.last() < 1.0 {
        return Err(r.error(
            field,
            format!(
                "SoC axis must cover [0, 1], covers [{}, {}]",
                a.first(),
                a.last()
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
