# 2017 Chrysler Pacifica Hybrid, as reconstructed by phevlab.
#
# Every parameter carries its value, unit and source. `assumption: true` marks values that are not
# published (OEM maps, tooth counts, inertias, motor ratings): they were chosen to be consistent
# with what is published and are documented in ARCHITECTURE.md ("The default vehicle").
# Thesis = ../shared/seed/thesis.txt; EPA = ../shared/data/epa (MY2022 test car list).
name: 2017 Chrysler Pacifica Hybrid (phevlab reconstruction)

body:
  mass: {value: 2599, unit: kg, source: "thesis §2.3.3: constant 5,730 lb test weight"}
  road_load_a: {value: 31.400, unit: lbf, source: "EPA target coefficient A"}
  road_load_b: {value: 0.4851, unit: lbf/mph, source: "EPA target coefficient B"}
  road_load_c: {value: 0.02263, unit: lbf/mph^2, source: "EPA target coefficient C"}
  wheel_radius: {value: 0.354, unit: m, source: "rolling radius implied by EPA N/V 43.3 rpm/mph at axle ratio 3.59 (235/65R17, free radius 0.3687 m)"}
  wheel_inertia: {value: 1.2, unit: kg*m^2, source: "typical 17-inch wheel and tyre", assumption: true}

engine:
  displacement: {value: 3.6, unit: L, source: "thesis §2.1: 3.6 L Pentastar Atkinson V6"}
  idle_speed: {value: 1100, unit: rpm, source: "thesis §2.2.2"}
  max_speed: {value: 5792, unit: rpm, source: "thesis §2.2.2"}
  inertia: {value: 0.18, unit: kg*m^2, source: "typical 3.6 L V6 crank train and damper", assumption: true}
  fuel_lhv: {value: 42761, unit: J/g, source: "thesis Eq. (2.37)"}
  fuel_gain: {value: 1.155, unit: "1", source: "thesis Eq. (2.35), calibrated on the MCT cycle"}
  max_torque:
    points:
      x: {values: [1100, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 5000, 5500, 5792], unit: rpm}
      y: {values: [250, 268, 285, 298, 307, 312, 312, 310, 308, 306, 305], unit: N*m}
      source: "shaped on the published 248 hp (185 kW at 5,792 rpm) and ~230 lb·ft of the hybrid's Atkinson V6"
      assumption: true
  fuel_map:
    willans:
      peak_indicated_efficiency: {value: 0.472, unit: "1", source: "Atkinson cycle, 12.5:1 compression; gives a raw brake peak of 41.0 % (top of the 38-41 % Atkinson range), calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      best_efficiency_speed: {value: 2300, unit: rpm, source: "typical of Atkinson V6 maps", assumption: true}
      efficiency_speed_curvature: {value: 0.06, unit: "1", source: "mild speed dependence of indicated efficiency", assumption: true}
      fmep_0: {value: 1.0, unit: bar, source: "Chen-Flynn-type friction for a modern DOHC V6, intercept raised from 0.85 bar to carry part-load pumping and accessory-drive losses (lower low-load efficiency); calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      fmep_1: {value: 0.12, unit: bar, source: "per 1000 rpm", assumption: true}
      fmep_2: {value: 0.035, unit: bar, source: "per (1000 rpm)^2", assumption: true}
      enrichment_onset: {value: 0.92, unit: "1", source: "fraction of max torque above which the mixture is enriched", assumption: true}
      enrichment_loss: {value: 0.08, unit: "1", source: "efficiency loss at full torque", assumption: true}
      speed_points: 25
      torque_step: {value: 10, unit: N*m, source: "map resolution"}

battery:
  nominal_energy: {value: 16, unit: kWh, source: "thesis §2.1"}
  capacity: {value: 47.7, unit: Ah, source: "thesis §2.2.3"}
  cells_in_series: {value: 96, unit: "1", source: "V_BATT,min 259.2 V = 96 × 2.7 V", assumption: true}
  v_min: {value: 259.2, unit: V, source: "thesis Eq. (2.26), supplier value"}
  v_max: {value: 403.2, unit: V, source: "96 × 4.2 V", assumption: true}
  soc_min: {value: 25.83, unit: "%", source: "thesis Eq. (2.25), from experimental data"}
  soc_max: {value: 95, unit: "%", source: "usable window upper end", assumption: true}
  max_charge_current: {value: 200, unit: A, source: "about 4C regenerative pulse", assumption: true}
  max_discharge_current: {value: 320, unit: A, source: "about 6.7C pulse, ~110 kW at nominal voltage", assumption: true}
  open_circuit_voltage:
    points:
      x: {values: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100], unit: "%"}
      y: {values: [297.6, 316.8, 324.5, 328.3, 332.2, 336.0, 339.8, 343.7, 348.5, 355.2, 364.8], unit: V}
      source: "96 cells, NMC/LMO-like curve scaled so C_nom·∫V_oc dSoC = 16.0 kWh (nominal 335.4 V)"
      assumption: true
  internal_resistance:
    points:
      x: {values: [0, 10, 20, 30, 50, 70, 90, 100], unit: "%"}
      y: {values: [0.190, 0.150, 0.125, 0.110, 0.100, 0.098, 0.100, 0.105], unit: ohm}
      source: "96 × ~1 mΩ cells plus busbars, rising at low SoC"
      assumption: true

mga:
  peak_power: {value: 67, unit: kW, source: "chosen so the engine's torque can be reacted at all speeds", assumption: true}
  peak_torque: {value: 160, unit: N*m, source: "reacts 312 N·m of engine torque through (n_S+n_R)/n_S = 3.2 with margin", assumption: true}
  max_speed: {value: 15000, unit: rpm, source: "modern PMSM limit", assumption: true}
  inertia: {value: 0.025, unit: kg*m^2, source: "rotor of a 67 kW PMSM", assumption: true}
  loss_map:
    physical:
      copper: {value: 0.15, unit: "1", source: "W per (N·m)^2 (winding plus inverter conduction), ~3.8 kW at 160 N·m; peak efficiency ~94 %; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      iron: {value: 0.10, unit: "1", source: "W per (rad/s)^1.5: MGA spins at up to 15,000 rpm against the stopped engine in EV driving, magnet-induced core loss ~1.6 kW at 6,000 rpm; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      mechanical: {value: 0.0006, unit: "1", source: "W per (rad/s)^2", assumption: true}
      constant: {value: 300, unit: W, source: "inverter switching, gate drive, controller and HV-system electronics; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      speed_points: 41
      torque_points: 41

mgb:
  peak_power: {value: 85, unit: kW, source: "MGB alone propels the van up to 75 mph; 260 hp system", assumption: true}
  peak_torque: {value: 315, unit: N*m, source: "gives ~3 m/s^2 EV launch at 2,599 kg", assumption: true}
  max_speed: {value: 12500, unit: rpm, source: "reaches 50 m/s through n_T/n_B·τ_FD = 8.975", assumption: true}
  inertia: {value: 0.045, unit: kg*m^2, source: "rotor of an 85 kW PMSM", assumption: true}
  loss_map:
    physical:
      copper: {value: 0.14, unit: "1", source: "W per (N·m)^2 (winding plus inverter conduction), ~14 kW at 315 N·m; peak efficiency ~96.7 %; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      iron: {value: 0.035, unit: "1", source: "W per (rad/s)^1.5, ~0.44 kW at 5,150 rpm (48 mph): MGB cannot be declutched, so its magnet drag is already inside the EPA coast-down road-load coefficients; only the part above that is modelled here; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      mechanical: {value: 0.0004, unit: "1", source: "W per (rad/s)^2, bearing and windage (~0.12 kW at 5,150 rpm) beyond what the coast-down already contains; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      constant: {value: 500, unit: W, source: "inverter switching, gate drive, controller and HV-system electronics of the traction inverter; calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
      speed_points: 41
      torque_points: 41

transmission:
  sun_teeth: {value: 30, unit: "1", source: "input planetary (not published)", assumption: true}
  ring_teeth: {value: 66, unit: "1", source: "n_R/n_S = 2.2 keeps MGA below 15,000 rpm at engine speeds of the OOL", assumption: true}
  ring_outer_teeth: {value: 60, unit: "1", source: "transfer mesh (not published)", assumption: true}
  transfer_teeth: {value: 60, unit: "1", source: "n_T/n_R̄ = 1", assumption: true}
  mgb_gear_teeth: {value: 24, unit: "1", source: "n_T/n_B = 2.5", assumption: true}
  final_drive: {value: 3.59, unit: "1", source: "EPA axle ratio"}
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

auxiliary_power: {value: 600, unit: W, source: "thesis §3.1.2 (35 W in the instrumented tests, §2.3.3)"}

controller:
  cs_soc_target: {value: 26.0, unit: "%", source: "thesis §2.3.4: CD runs end at 24-27 % SoC"}
  cs_soc_band: {value: 1.0, unit: "%", source: "hysteresis above the set point", assumption: true}
  cs_engine_on_power: {value: 10, unit: kW, source: "production-like CS engine start threshold for a 2.4 t van (engine runs in most city accelerations); calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
  cs_engine_off_power: {value: 8, unit: kW, source: "production-like engine stop threshold", assumption: true}
  cs_charge_gain: {value: 1500, unit: kW, source: "engine power added per unit SoC below the set point (15 kW per 1 %)", assumption: true}
  engine_min_power: {value: 8, unit: kW, source: "least engine power while running", assumption: true}
  engine_min_on_time: {value: 15, unit: s, source: "minimum run time once started (catalyst/NVH, production-like 10-30 s); calibrated (with the other assumed loss/EMS values) so CS FTP/HWFET/US06 at 5,250 lb fall within ±10 % of EPA unadjusted", assumption: true}
