//! The candidate library: each term the vehicle model may have left out, as a model extension
//! with named parameters, bounds from physics (not from the vehicle file's values), a one-line
//! physical description, what drives it and the operating regimes it claims to act in, and the
//! map from its parameters onto the extended model's [`Terms`].
//!
//! Guarantee: every identifier the diagnosis can name is in [`CANDIDATES`]; a term's nominal
//! parameters reproduce the unextended model exactly (the term is then absent).

use super::model::Terms;
use crate::vehicle::Vehicle;

/// One parameter of a candidate term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub unit: &'static str,
    /// Bounds as absolute values, or relative to the vehicle where `relative` says so.
    pub lo: f64,
    pub hi: f64,
}

/// A candidate missing-physics term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub id: &'static str,
    pub description: &'static str,
    pub params: &'static [ParamSpec],
    /// What physics drives it: the signal its effect follows and why (reports print it).
    pub driven_by: &'static str,
    /// Needs the optional `temp_c` column.
    pub needs_temperature: bool,
    /// A distance-indexed profile rather than fixed parameters (its knots are added per fit).
    pub profile: bool,
}

const fn p(name: &'static str, unit: &'static str, lo: f64, hi: f64) -> ParamSpec {
    ParamSpec { name, unit, lo, hi }
}

/// Every candidate, in a fixed order (reports list them so).
pub const CANDIDATES: [Candidate; 14] = [
    Candidate {
        id: "battery_power_limit",
        driven_by: "SoC and terminal voltage near their floors: the BMS protects the cells while discharging, so it acts only while discharging, near SoC_min or V_min (V_min bounded by 1.5-3.5 V a cell times the cells in series)",
        description: "the BMS caps discharge power near minimum SoC and minimum voltage (Eqs. 2.25-2.33), derating it over a taper above SoC_min; the logged MGA torque is the request before that cap",
        params: &[
            p("soc_min", "fraction", 0.0, 0.6),
            // Per cell (see [`bounds`]): 1.5 V (LTO's floor) to 3.5 V (a BMS floor above any
            // chemistry's cut-off), times the cells in series.
            p("v_min", "V", 1.5, 3.5),
            p("taper_width", "fraction", 0.0, 0.1),
        ],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "fuel_map_scale",
        driven_by: "the engine's operating point (ω_ICE, T_ICE): a constant factor on the map wherever the engine runs",
        description: "the engine burns a constant factor more (or less) fuel than its map (Eq. 2.35 fuel gain)",
        params: &[p("fuel_gain", "1", 0.5, 2.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "hidden_aux_load",
        driven_by: "nothing but time: an electrical consumer draws from the pack whether it charges or discharges, engine on or off",
        description: "an electrical load on the pack (HVAC, heater) missing from the logged auxiliary power",
        params: &[p("power", "W", -2_000.0, 8_000.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "capacity_fade",
        driven_by: "the charge moved through the pack: SoC moves by ∫I/C both when charging and discharging",
        description: "the pack holds less charge than its nominal capacity, so SoC moves faster per ampere (Eq. 2.3)",
        params: &[p("capacity_factor", "1", 0.4, 1.3)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "resistance_scale",
        driven_by: "the current: the ohmic drop I·R0 both ways (charge and discharge), the same factor at every SoC",
        description: "the pack's internal resistance is a constant factor off its map (ageing), Eqs. 2.2, 2.4",
        params: &[p("resistance_factor", "1", 0.2, 5.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "resistance_temperature",
        driven_by: "the pack temperature (temp_c): electrolyte conductivity falls as it cools, both ways",
        description: "the internal resistance rises as the pack gets colder: R0·(1 + β·(25 °C − T))",
        params: &[p("beta", "1/K", -0.02, 0.2)],
        needs_temperature: true,
        profile: false,
    },
    Candidate {
        id: "ocv_offset",
        driven_by: "nothing but the SoC curve: a constant shift of V_oc whatever the current",
        description: "the open-circuit voltage curve is shifted by a constant (cell chemistry, calibration)",
        params: &[p("offset", "V", -40.0, 40.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "regen_limit",
        driven_by: "the charge power: the pack accepts only so much while charging, so it acts only while charging (regenerative braking or engine charging)",
        description: "regeneration saturates at a charge power below the model's current limit, sharply or over a soft knee; the rest goes to the friction brake",
        params: &[
            p("max_charge_power", "W", 1_000.0, 200_000.0),
            p("knee", "1", 0.0, 3.0),
        ],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "road_grade",
        driven_by: "distance along the road: gravity m·g·sin α at each place, whatever the speed or the powertrain",
        description: "the road is not level: a grade profile along the distance driven (Eq. 2.22), restricted to covered distances",
        params: &[],
        needs_temperature: false,
        profile: true,
    },
    Candidate {
        id: "mass_error",
        driven_by: "acceleration and grade: inertia m·a at every speed",
        description: "the vehicle is heavier or lighter than its file says (passengers, cargo), Eqs. 2.19-2.22",
        params: &[p("mass_delta", "kg", -800.0, 2_000.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "road_load_error",
        driven_by: "speed: rolling resistance (A + B·v) and aerodynamic drag (C·v²)",
        description: "the rolling (A + B·v) and aerodynamic (C·v²) road-load terms are off by factors, Eq. 2.23",
        params: &[p("rolling_factor", "1", 0.3, 3.0), p("aero_factor", "1", 0.3, 3.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "motor_loss_scale",
        driven_by: "machine torque and speed: the loss maps' factor both motoring and generating",
        description: "both machines and inverters lose a constant factor more than their loss maps, Eqs. 2.6-2.7",
        params: &[p("loss_factor", "1", 0.2, 4.0)],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "engine_warmup",
        driven_by: "the fuel energy burned since the recording began (the heat that warms the engine), so minutes of electric driving do not warm it; acts only while the engine runs",
        description: "a cold engine burns extra fuel that decays as the fuel it burns warms it: ṁ·(1 + a·e^(−E/E_τ)), E the fuel energy burned so far",
        params: &[
            p("extra_fraction", "1", 0.0, 1.5),
            p("energy_tau", "MJ", 0.5, 200.0),
        ],
        needs_temperature: false,
        profile: false,
    },
    Candidate {
        id: "current_sensor_bias",
        driven_by: "nothing but the sensor: a constant offset of the logged current, both ways, which the SoC integrates",
        description: "the logged battery current carries a constant offset from the current that moves the SoC",
        params: &[p("bias", "A", -15.0, 15.0)],
        needs_temperature: false,
        profile: false,
    },
];

/// The candidate with identifier `id`.
pub fn candidate(id: &str) -> Option<&'static Candidate> {
    CANDIDATES.iter().find(|c| c.id == id)
}

/// The cells in series that bound a pack's voltage floor: the vehicle file's count where its
/// declared V_min lies in the physical window of that many cells (1.5-3.5 V each), else the count
/// its nominal OCV implies at 3.6 V a cell (a file converted from elsewhere may not know it).
pub fn cells_in_series(vehicle: &Vehicle) -> f64 {
    let b = &vehicle.battery;
    let n = b.cells_in_series;
    if n >= 1.0 && (1.5 * n..=3.5 * n).contains(&b.v_min) {
        n
    } else {
        (b.voc_v(0.5) / 3.6).round().max(1.0)
    }
}

/// The bounds of each parameter of `c`: its physical range, and where a bound depends on the
/// vehicle (a voltage floor is per cell), scaled to it.
pub fn bounds(c: &Candidate, vehicle: &Vehicle) -> Vec<(f64, f64)> {
    c.params
        .iter()
        .map(|p| match (c.id, p.name) {
            ("battery_power_limit", "v_min") => {
                let n = cells_in_series(vehicle);
                (p.lo * n, p.hi * n)
            }
            _ => (p.lo, p.hi),
        })
        .collect()
}

/// The nominal value of each parameter of `c` (the unextended model).
pub fn nominal(c: &Candidate, vehicle: &Vehicle) -> Vec<f64> {
    match c.id {
        "battery_power_limit" => vec![vehicle.battery.soc_min, vehicle.battery.v_min, 0.0],
        "fuel_map_scale" => vec![1.0],
        "hidden_aux_load" => vec![0.0],
        "capacity_fade" | "resistance_scale" | "motor_loss_scale" => vec![1.0],
        "resistance_temperature" | "ocv_offset" | "current_sensor_bias" => vec![0.0],
        "regen_limit" => vec![c.params[0].hi, 0.0],
        "mass_error" => vec![0.0],
        "road_load_error" => vec![1.0, 1.0],
        "engine_warmup" => vec![0.0, 20.0],
        _ => vec![0.0; c.params.len()],
    }
}

/// Writes the parameters `x` of candidate `c` into `terms`.
pub fn apply(c: &Candidate, x: &[f64], terms: &mut Terms) {
    match c.id {
        "battery_power_limit" => {
            terms.soc_min = x[0];
            terms.v_min_v = x[1];
            terms.soc_taper_width = x[2];
        }
        "fuel_map_scale" => terms.fuel_scale = x[0],
        "hidden_aux_load" => terms.hidden_aux_w = x[0],
        "capacity_fade" => terms.capacity_scale = x[0],
        "resistance_scale" => terms.resistance_scale = x[0],
        "resistance_temperature" => terms.resistance_beta_per_k = x[0],
        "ocv_offset" => terms.ocv_offset_v = x[0],
        "regen_limit" => {
            terms.regen_max_w = x[0];
            terms.regen_knee = x[1];
        }
        "road_grade" => terms.grade_knots_rad = x.to_vec(),
        "mass_error" => terms.mass_delta_kg = x[0],
        "road_load_error" => {
            terms.rolling_scale = x[0];
            terms.aero_scale = x[1];
        }
        "motor_loss_scale" => terms.motor_loss_scale = x[0],
        "engine_warmup" => {
            terms.warmup_fraction = x[0];
            terms.warmup_energy_mj = x[1];
        }
        "current_sensor_bias" => terms.current_bias_a = x[0],
        _ => {}
    }
}
