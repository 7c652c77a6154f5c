# A compact plug-in hybrid, made up for diagnosis tests: a vehicle file that is not the built-in
# van, with its own maps (an LFP-like flat OCV curve, another resistance curve, a smaller engine's
# torque curve and Willans fuel map, other loss maps) and its own limits (104 cells in series,
# V_min = 104 × 2.5 V, other currents, SoC window and EMS thresholds). It is not a real car: the
# numbers are plausible for the class, not measured, and every one is marked as an assumption.
name: compact PHEV (made-up test vehicle)

body:
  mass: {value: 1780, unit: kg, source: "test vehicle: compact crossover with driver", assumption: true}
  road_load_a: {value: 24.0, unit: lbf, source: "test vehicle", assumption: true}
  road_load_b: {value: 0.21, unit: lbf/mph, source: "test vehicle", assumption: true}
  road_load_c: {value: 0.0185, unit: lbf/mph^2, source: "test vehicle", assumption: true}
  wheel_radius: {value: 0.325, unit: m, source: "225/55R18-like tyre", assumption: true}
  wheel_inertia: {value: 0.9, unit: kg*m^2, source: "test vehicle", assumption: true}

engine:
  displacement: {value: 2.0, unit: L, source: "test vehicle: 2.0 L Atkinson I4", assumption: true}
  idle_speed: {value: 1000, unit: rpm, source: "test vehicle", assumption: true}
  max_speed: {value: 6000, unit: rpm, source: "test vehicle", assumption: true}
  inertia: {value: 0.12, unit: kg*m^2, source: "test vehicle", assumption: true}
  fuel_lhv: {value: 42761, unit: J/g, source: "gasoline, as the thesis's Eq. (2.37)"}
  fuel_gain: {value: 1.0, unit: "1", source: "test vehicle: map not recalibrated", assumption: true}
  max_torque:
    points:
      x: {values: [1000, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 5000, 5500, 6000], unit: rpm}
      y: {values: [150, 165, 178, 186, 190, 192, 192, 189, 184, 176, 166], unit: N*m}
      source: "test vehicle: 2.0 L Atkinson I4 shape"
      assumption: true
  fuel_map:
    willans:
      peak_indicated_efficiency: {value: 0.455, unit: "1", source: "test vehicle", assumption: true}
      best_efficiency_speed: {value: 2600, unit: rpm, source: "test vehicle", assumption: true}
      efficiency_speed_curvature: {value: 0.08, unit: "1", source: "test vehicle", assumption: true}
      fmep_0: {value: 0.9, unit: bar, source: "test vehicle", assumption: true}
      fmep_1: {value: 0.15, unit: bar, source: "per 1000 rpm", assumption: true}
      fmep_2: {value: 0.04, unit: bar, source: "per (1000 rpm)^2", assumption: true}
      enrichment_onset: {value: 0.9, unit: "1", source: "test vehicle", assumption: true}
      enrichment_loss: {value: 0.1, unit: "1", source: "test vehicle", assumption: true}
      speed_points: 25
      torque_step: {value: 5, unit: N*m, source: "map resolution"}

battery:
  nominal_energy: {value: 12, unit: kWh, source: "test vehicle", assumption: true}
  capacity: {value: 36.5, unit: Ah, source: "12 kWh at about 329 V nominal", assumption: true}
  cells_in_series: {value: 104, unit: "1", source: "test vehicle: LFP cells", assumption: true}
  v_min: {value: 260, unit: V, source: "104 × 2.5 V (LFP cell floor)", assumption: true}
  v_max: {value: 379.6, unit: V, source: "104 × 3.65 V", assumption: true}
  soc_min: {value: 18, unit: "%", source: "test vehicle", assumption: true}
  soc_max: {value: 95, unit: "%", source: "test vehicle", assumption: true}
  max_charge_current: {value: 150, unit: A, source: "about 4C pulse", assumption: true}
  max_discharge_current: {value: 280, unit: A, source: "about 7.7C pulse", assumption: true}
  open_circuit_voltage:
    points:
      x: {values: [0, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 95, 100], unit: "%"}
      y: {values: [291.2, 312.0, 319.3, 324.5, 327.6, 329.2, 330.2, 331.2, 332.8, 334.9, 338.0, 343.2, 353.6], unit: V}
      source: "104 LFP-like cells: a flat plateau near 3.2 V, steep ends"
      assumption: true
  internal_resistance:
    points:
      x: {values: [0, 10, 20, 40, 60, 80, 100], unit: "%"}
      y: {values: [0.230, 0.170, 0.140, 0.125, 0.120, 0.122, 0.130], unit: ohm}
      source: "104 × ~1.1 mΩ cells plus busbars"
      assumption: true

mga:
  peak_power: {value: 50, unit: kW, source: "test vehicle", assumption: true}
  peak_torque: {value: 110, unit: N*m, source: "reacts 192 N·m through 3.2 with margin", assumption: true}
  max_speed: {value: 15000, unit: rpm, source: "test vehicle", assumption: true}
  inertia: {value: 0.02, unit: kg*m^2, source: "test vehicle", assumption: true}
  loss_map:
    physical:
      copper: {value: 0.22, unit: "1", source: "W per (N·m)^2", assumption: true}
      iron: {value: 0.08, unit: "1", source: "W per (rad/s)^1.5", assumption: true}
      mechanical: {value: 0.0005, unit: "1", source: "W per (rad/s)^2", assumption: true}
      constant: {value: 250, unit: W, source: "inverter and electronics", assumption: true}
      speed_points: 41
      torque_points: 41

mgb:
  peak_power: {value: 70, unit: kW, source: "test vehicle", assumption: true}
  peak_torque: {value: 240, unit: N*m, source: "test vehicle", assumption: true}
  max_speed: {value: 13000, unit: rpm, source: "test vehicle", assumption: true}
  inertia: {value: 0.035, unit: kg*m^2, source: "test vehicle", assumption: true}
  loss_map:
    physical:
      copper: {value: 0.18, unit: "1", source: "W per (N·m)^2", assumption: true}
      iron: {value: 0.04, unit: "1", source: "W per (rad/s)^1.5", assumption: true}
      mechanical: {value: 0.0004, unit: "1", source: "W per (rad/s)^2", assumption: true}
      constant: {value: 400, unit: W, source: "traction inverter and electronics", assumption: true}
      speed_points: 41
      torque_points: 41

transmission:
  sun_teeth: {value: 30, unit: "1", source: "input planetary (not published)", assumption: true}
  ring_teeth: {value: 66, unit: "1", source: "n_R/n_S = 2.2 keeps MGA below 15,000 rpm at engine speeds of the OOL", assumption: true}
  ring_outer_teeth: {value: 60, unit: "1", source: "transfer mesh (not published)", assumption: true}
  transfer_teeth: {value: 60, unit: "1", source: "n_T/n_R̄ = 1", assumption: true}
  mgb_gear_teeth: {value: 24, unit: "1", source: "n_T/n_B = 2.5", assumption: true}
  final_drive: {value: 3.9, unit: "1", source: "test vehicle", assumption: true}
  mesh_loss:
    model:
      efficiency: {value: 0.975, unit: "1", source: "two gear meshes and the differential", assumption: true}
      load_drag_torque: {value: 1.5, unit: N*m, source: "load-dependent bearing friction at the output", assumption: true}
      reference_power: {value: 10, unit: kW, source: "power at which the load drag reaches half its value", assumption: true}
      max_power: {value: 250, unit: kW, source: "map range"}
      max_wheel_speed: {value: 160, unit: rad/s, source: "map range (56 m/s)"}
  spin_loss:
    model:
      wheel_drag_torque: {value: 0.9, unit: N*m, source: "oil churning and seal drag at the output, halved: the EPA coast-down (gears turning) already contains part of it; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      wheel_viscous: {value: 0.006, unit: "1", source: "N·m per rad/s, halved for the same coast-down reason; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      carrier_drag_torque: {value: 0.6, unit: N*m, source: "carrier lubrication pump effect", assumption: true}
      carrier_viscous: {value: 0.0015, unit: "1", source: "N·m per rad/s", assumption: true}
      max_wheel_speed: {value: 160, unit: rad/s, source: "map range"}
      max_engine_speed: {value: 610, unit: rad/s, source: "map range (5,825 rpm)"}

auxiliary_power: {value: 450, unit: W, source: "test vehicle", assumption: true}

controller:
  cs_soc_target: {value: 20.0, unit: "%", source: "test vehicle: 2 % above SoC_min", assumption: true}
  cs_soc_band: {value: 1.0, unit: "%", source: "hysteresis above the set point", assumption: true}
  cs_engine_on_power: {value: 8, unit: kW, source: "test vehicle", assumption: true}
  cs_engine_off_power: {value: 6, unit: kW, source: "test vehicle", assumption: true}
  cs_charge_gain: {value: 1000, unit: kW, source: "engine power added per unit SoC below the set point", assumption: true}
  engine_min_power: {value: 6, unit: kW, source: "test vehicle", assumption: true}
  engine_min_on_time: {value: 12, unit: s, source: "test vehicle", assumption: true}
