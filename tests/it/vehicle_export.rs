//! `phevlab vehicle export` writes maps that rebuild exactly the same vehicle.

use crate::support::{success, temp_dir};
use shared::vehicle::Vehicle;

#[test]
fn exported_maps_rebuild_exactly_the_same_vehicle() {
    let dir = temp_dir("export");
    success(&["vehicle", "export", "--out", dir.path().to_str().unwrap()]);
    let original = Vehicle::pacifica_hybrid();
    let rebuilt =
        Vehicle::from_file(&dir.path().join("vehicle.yaml")).expect("exported vehicle loads");
    assert_eq!(rebuilt.engine.fuel_map, original.engine.fuel_map);
    assert_eq!(rebuilt.engine.max_torque, original.engine.max_torque);
    assert_eq!(
        rebuilt.battery.open_circuit_voltage,
        original.battery.open_circuit_voltage
    );
    assert_eq!(
        rebuilt.battery.internal_resistance,
        original.battery.internal_resistance
    );
    assert_eq!(rebuilt.mga.loss_map, original.mga.loss_map);
    assert_eq!(rebuilt.mgb.torque_limit, original.mgb.torque_limit);
    assert_eq!(
        rebuilt.transmission.mesh_loss,
        original.transmission.mesh_loss
    );
    assert_eq!(
        rebuilt.transmission.spin_loss,
        original.transmission.spin_loss
    );
    assert_eq!(rebuilt.ev_split.mga_torque, original.ev_split.mga_torque);
    assert_eq!(rebuilt.equivalent_mass_kg(), original.equivalent_mass_kg());
    let params: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("parameters.json")).unwrap())
            .unwrap();
    assert_eq!(
        params["body"]["mass_kg"].as_f64(),
        Some(original.body.mass_kg)
    );
}
