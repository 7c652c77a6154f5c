//! `phevlab vehicle export`: every map the vehicle resolves to as CSV (axes in the first row and
//! column, SI units in the header) and every scalar as JSON, plus a `vehicle.yaml` that refers to
//! the CSVs, so that phevlab — or another tool — rebuilds exactly the same vehicle.
//!
//! Guarantee: `Vehicle::from_file(out/vehicle.yaml)` reproduces every table bit for bit (the CSV
//! numbers are printed in Rust's shortest round-trip form).

use std::path::Path;

use super::{engine, motor, split, transmission, Vehicle};
use crate::protocol::vehicle_file::{
    CurveFile, FuelMapFile, MeshLossFile, MotorLossFile, SpinLossFile,
};

/// A file written by the export, for the caller to report.
#[derive(Debug, Clone)]
pub struct Exported {
    pub file_name: String,
    pub what: &'static str,
}

pub fn export(vehicle: &Vehicle, dir: &Path) -> std::io::Result<Vec<Exported>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut put = |name: &str, what: &'static str, text: String| -> std::io::Result<()> {
        std::fs::write(dir.join(name), text)?;
        written.push(Exported {
            file_name: name.to_owned(),
            what,
        });
        Ok(())
    };
    let e = &vehicle.engine;
    put(
        "engine_fuel_map.csv",
        "ψ(ω, T) before the gain of Eq. (2.35)",
        e.fuel_map.to_csv(engine::FUEL_MAP_CORNER),
    )?;
    put(
        "engine_max_torque.csv",
        "T_ICE^max(ω)",
        e.max_torque.to_csv("speed_radps", "max_torque_nm"),
    )?;
    put(
        "engine_ool.csv",
        "optimal operating line: engine speed against power (derived)",
        e.ool().speed.to_csv("power_w", "speed_radps"),
    )?;
    let b = &vehicle.battery;
    put(
        "battery_ocv.csv",
        "V_oc(SoC)",
        b.open_circuit_voltage.to_csv("soc", "voltage_v"),
    )?;
    put(
        "battery_r0.csv",
        "R_0(SoC)",
        b.internal_resistance.to_csv("soc", "resistance_ohm"),
    )?;
    for (name, m) in [("mga", &vehicle.mga), ("mgb", &vehicle.mgb)] {
        put(
            &format!("{name}_loss_map.csv"),
            "Ploss(ω, T)",
            m.loss_map.to_csv(motor::LOSS_MAP_CORNER),
        )?;
        put(
            &format!("{name}_torque_limit.csv"),
            "T^max(|ω|); T^min = −T^max",
            m.torque_limit.to_csv("speed_radps", "max_torque_nm"),
        )?;
    }
    let t = &vehicle.transmission;
    put(
        "transmission_mesh_loss.csv",
        "P_meshlosses(P_OUT,IDEAL, ω_wheel)",
        t.mesh_loss.to_csv(transmission::MESH_LOSS_CORNER),
    )?;
    put(
        "transmission_spin_loss.csv",
        "P_spinlosses(ω_wheel, ω_ICE)",
        t.spin_loss.to_csv(transmission::SPIN_LOSS_CORNER),
    )?;
    put(
        "ev_split.csv",
        "EV-mode optimal MGA torque, Fig. 3.2 (derived)",
        vehicle.ev_split.mga_torque.to_csv(split::EV_SPLIT_CORNER),
    )?;

    let params = serde_json::json!({
        "name": vehicle.name,
        "units": "SI",
        "body": {
            "mass_kg": vehicle.body.mass_kg,
            "equivalent_mass_kg": vehicle.equivalent_mass_kg(),
            "road_load_a_n": vehicle.body.road_load_a_n,
            "road_load_b_nspm": vehicle.body.road_load_b_nspm,
            "road_load_c_ns2pm2": vehicle.body.road_load_c_ns2pm2,
            "wheel_radius_m": vehicle.body.wheel_radius_m,
            "wheel_inertia_kgm2": vehicle.body.wheel_inertia_kgm2,
        },
        "engine": {
            "idle_speed_radps": e.idle_speed_radps,
            "max_speed_radps": e.max_speed_radps,
            "inertia_kgm2": e.inertia_kgm2,
            "fuel_lhv_jpg": e.fuel_lhv_jpg,
            "fuel_gain": e.fuel_gain,
            "displacement_m3": e.displacement_m3,
            "ool_max_power_w": e.ool().max_power_w,
        },
        "battery": {
            "capacity_c": b.capacity_c,
            "nominal_energy_j": b.nominal_energy_j,
            "v_min_v": b.v_min,
            "v_max_v": b.v_max,
            "soc_min": b.soc_min,
            "soc_max": b.soc_max,
            "max_charge_current_a": b.max_charge_current_a,
            "max_discharge_current_a": b.max_discharge_current_a,
        },
        "mga": motor_json(&vehicle.mga),
        "mgb": motor_json(&vehicle.mgb),
        "transmission": {
            "sun_teeth": t.sun_teeth,
            "ring_teeth": t.ring_teeth,
            "ring_outer_teeth": t.ring_outer_teeth,
            "transfer_teeth": t.transfer_teeth,
            "mgb_gear_teeth": t.mgb_gear_teeth,
            "final_drive": t.final_drive,
        },
        "auxiliary_power_w": vehicle.aux_power_w,
        "controller": {
            "cs_soc_target": vehicle.controller.cs_soc_target,
            "cs_soc_band": vehicle.controller.cs_soc_band,
            "cs_engine_on_power_w": vehicle.controller.cs_engine_on_power_w,
            "cs_engine_off_power_w": vehicle.controller.cs_engine_off_power_w,
            "cs_charge_gain_w": vehicle.controller.cs_charge_gain_w,
            "engine_min_power_w": vehicle.controller.engine_min_power_w,
            "engine_min_on_time_s": vehicle.controller.engine_min_on_time_s,
        },
    });
    put(
        "parameters.json",
        "every scalar parameter, SI",
        serde_json::to_string_pretty(&params).expect("json of numbers"),
    )?;

    // The same vehicle, with every map replaced by its CSV.
    let mut f = vehicle.file.clone();
    f.engine.fuel_map = FuelMapFile::Csv("engine_fuel_map.csv".into());
    f.engine.max_torque = CurveFile::Csv("engine_max_torque.csv".into());
    f.battery.open_circuit_voltage = CurveFile::Csv("battery_ocv.csv".into());
    f.battery.internal_resistance = CurveFile::Csv("battery_r0.csv".into());
    f.mga.loss_map = MotorLossFile::Csv("mga_loss_map.csv".into());
    f.mga.torque_limit = Some(CurveFile::Csv("mga_torque_limit.csv".into()));
    f.mgb.loss_map = MotorLossFile::Csv("mgb_loss_map.csv".into());
    f.mgb.torque_limit = Some(CurveFile::Csv("mgb_torque_limit.csv".into()));
    f.transmission.mesh_loss = MeshLossFile::Csv("transmission_mesh_loss.csv".into());
    f.transmission.spin_loss = SpinLossFile::Csv("transmission_spin_loss.csv".into());
    let yaml = serde_saphyr::to_string(&f).map_err(|e| std::io::Error::other(e.to_string()))?;
    put(
        "vehicle.yaml",
        "this vehicle with every map read from the CSVs above",
        format!(
            "# Exported by phevlab vehicle export from: {}\n{yaml}",
            vehicle.name
        ),
    )?;
    Ok(written)
}

fn motor_json(m: &super::motor::Motor) -> serde_json::Value {
    serde_json::json!({
        "peak_power_w": m.peak_power_w,
        "peak_torque_nm": m.peak_torque_nm,
        "max_speed_radps": m.max_speed_radps,
        "inertia_kgm2": m.inertia_kgm2,
    })
}
