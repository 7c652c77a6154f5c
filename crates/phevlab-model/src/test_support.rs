//! Helpers shared by the unit tests of several modules.

/// The shipped vehicle file with the `value:` of the scalar at `path` (keys from the top, e.g.
/// `battery.soc_min`) replaced by `value`.
pub fn vehicle_yaml_with(path: &str, value: f64) -> String {
    let text = crate::vehicle::PACIFICA_HYBRID_YAML;
    let target: Vec<&str> = path.split('.').collect();
    let mut stack: Vec<(usize, String)> = Vec::new();
    let mut out = String::new();
    let mut hits = 0;
    for line in text.lines() {
        let indent = line.len() - line.trim_start().len();
        let trimmed = line.trim_start();
        let key = trimmed.split(':').next().unwrap_or("");
        let is_key = !trimmed.starts_with('#')
            && !trimmed.starts_with('-')
            && trimmed.contains(':')
            && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !key.is_empty();
        if is_key {
            while stack.last().is_some_and(|(i, _)| *i >= indent) {
                stack.pop();
            }
            stack.push((indent, key.to_owned()));
            let here: Vec<&str> = stack.iter().map(|(_, k)| k.as_str()).collect();
            if here == target {
                let start = line.find("value: ").expect("a scalar line") + "value: ".len();
                let end = start + line[start..].find(',').expect("value, unit");
                out.push_str(&format!("{}{value}{}\n", &line[..start], &line[end..]));
                hits += 1;
                continue;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    assert_eq!(hits, 1, "{path} occurs {hits} times in the vehicle file");
    out
}

/// A new value for every scalar of the vehicle file that the DP's stage model uses (path, value).
/// Not here, because the stage model does not use them: the battery's nominal energy and cell
/// count (checks of the file only), the CD-CS controller's calibration (the baseline EMS), and
/// tables (maps and curves, not scalars).
pub const STAGE_MODEL_SCALARS: &[(&str, f64)] = &[
    ("body.mass", 2900.0),
    ("body.road_load_a", 60.0),
    ("body.road_load_b", 1.0),
    ("body.road_load_c", 0.04),
    ("body.wheel_radius", 0.37),
    ("body.wheel_inertia", 4.0),
    ("engine.displacement", 3.0),
    ("engine.idle_speed", 1600.0),
    ("engine.max_speed", 3000.0),
    ("engine.inertia", 1.0),
    ("engine.fuel_lhv", 40000.0),
    ("engine.fuel_gain", 1.3),
    ("engine.fuel_map.willans.peak_indicated_efficiency", 0.42),
    ("engine.fuel_map.willans.best_efficiency_speed", 3000.0),
    ("engine.fuel_map.willans.efficiency_speed_curvature", 0.12),
    ("engine.fuel_map.willans.fmep_0", 1.5),
    ("engine.fuel_map.willans.fmep_1", 0.3),
    ("engine.fuel_map.willans.fmep_2", 0.08),
    ("engine.fuel_map.willans.enrichment_onset", 0.7),
    ("engine.fuel_map.willans.enrichment_loss", 0.2),
    ("engine.fuel_map.willans.torque_step", 25.0),
    ("battery.capacity", 40.0),
    ("battery.v_min", 315.0),
    ("battery.v_max", 352.0),
    ("battery.soc_min", 22.0),
    ("battery.soc_max", 60.0),
    ("battery.max_charge_current", 60.0),
    ("battery.max_discharge_current", 120.0),
    ("mga.peak_power", 30.0),
    ("mga.peak_torque", 90.0),
    ("mga.max_speed", 9000.0),
    ("mga.inertia", 0.3),
    ("mga.loss_map.physical.copper", 0.3),
    ("mga.loss_map.physical.iron", 0.2),
    ("mga.loss_map.physical.mechanical", 0.002),
    ("mga.loss_map.physical.constant", 600.0),
    ("mgb.peak_power", 50.0),
    ("mgb.peak_torque", 200.0),
    ("mgb.max_speed", 7000.0),
    ("mgb.inertia", 0.3),
    ("mgb.loss_map.physical.copper", 0.3),
    ("mgb.loss_map.physical.iron", 0.07),
    ("mgb.loss_map.physical.mechanical", 0.001),
    ("mgb.loss_map.physical.constant", 900.0),
    ("transmission.sun_teeth", 33.0),
    ("transmission.ring_teeth", 60.0),
    ("transmission.ring_outer_teeth", 66.0),
    ("transmission.transfer_teeth", 55.0),
    ("transmission.mgb_gear_teeth", 27.0),
    ("transmission.final_drive", 3.2),
    ("transmission.mesh_loss.model.efficiency", 0.94),
    ("transmission.mesh_loss.model.load_drag_torque", 5.0),
    ("transmission.mesh_loss.model.reference_power", 30.0),
    ("transmission.mesh_loss.model.max_power", 60.0),
    ("transmission.mesh_loss.model.max_wheel_speed", 40.0),
    ("transmission.spin_loss.model.wheel_drag_torque", 3.0),
    ("transmission.spin_loss.model.wheel_viscous", 0.02),
    ("transmission.spin_loss.model.carrier_drag_torque", 2.0),
    ("transmission.spin_loss.model.carrier_viscous", 0.006),
    ("transmission.spin_loss.model.max_wheel_speed", 60.0),
    ("transmission.spin_loss.model.max_engine_speed", 300.0),
    ("auxiliary_power", 35.0),
];
