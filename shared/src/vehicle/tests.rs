use super::*;

#[test]
fn the_shipped_vehicle_loads() {
    let v = Vehicle::pacifica_hybrid();
    assert!(v.equivalent_mass_kg() > v.body.mass_kg);
}
