//! The vehicle file (YAML): every parameter with its value, unit and source.
//!
//! This is the on-disk form only; [`phevlab_model::vehicle::Vehicle::from_file`] validates it (units,
//! ranges, monotone maps) and resolves it into SI component models. Unknown fields are refused so
//! that a misspelt parameter cannot silently fall back to a default.

use serde::{Deserialize, Serialize};

/// One scalar parameter: `{value: 2599, unit: kg, source: "…", assumption: false}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quantity {
    pub value: f64,
    pub unit: String,
    /// Where the number comes from (a document, a measurement, a derivation).
    #[serde(default)]
    pub source: String,
    /// True when the value is not published and was chosen to be consistent with what is.
    #[serde(default)]
    pub assumption: bool,
}

/// A list of values in one unit: `{values: [1100, 2000], unit: rpm}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Series {
    pub values: Vec<f64>,
    pub unit: String,
}

/// A 1-D curve, given by points or read from a two-column CSV (path relative to the vehicle file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum CurveFile {
    Points {
        x: Series,
        y: Series,
        #[serde(default)]
        source: String,
        #[serde(default)]
        assumption: bool,
    },
    Csv(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    pub name: String,
    pub body: BodyFile,
    pub engine: EngineFile,
    pub battery: BatteryFile,
    pub mga: MotorFile,
    pub mgb: MotorFile,
    pub transmission: TransmissionFile,
    /// Electrical auxiliary load P_AUX of Eq. (2.5).
    pub auxiliary_power: Quantity,
    pub controller: ControllerFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyFile {
    pub mass: Quantity,
    pub road_load_a: Quantity,
    pub road_load_b: Quantity,
    pub road_load_c: Quantity,
    pub wheel_radius: Quantity,
    /// Rotational inertia of one wheel (Eq. 2.20 counts four).
    pub wheel_inertia: Quantity,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineFile {
    pub displacement: Quantity,
    pub idle_speed: Quantity,
    pub max_speed: Quantity,
    pub inertia: Quantity,
    pub fuel_lhv: Quantity,
    /// Calibration gain on the fuel map, Eq. (2.35).
    pub fuel_gain: Quantity,
    /// Maximum torque against speed (x: speed, y: torque).
    pub max_torque: CurveFile,
    pub fuel_map: FuelMapFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
#[expect(
    clippy::large_enum_variant,
    reason = "a file's parsed form, read once: boxing would only complicate the schema"
)]
pub enum FuelMapFile {
    /// Generated from a Willans-line model (see `vehicle::engine`).
    Willans(WillansFile),
    /// Read from CSV, corner `speed_radps\torque_nm:fuel_gps`.
    Csv(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WillansFile {
    /// Peak indicated efficiency e_i at the best speed.
    pub peak_indicated_efficiency: Quantity,
    pub best_efficiency_speed: Quantity,
    /// Relative loss of e_i per squared relative speed deviation from the best speed.
    pub efficiency_speed_curvature: Quantity,
    /// Friction mean effective pressure FMEP(ω) = fmep_0 + fmep_1·(ω/ω_ref) + fmep_2·(ω/ω_ref)², ω_ref = 1000 rpm.
    pub fmep_0: Quantity,
    pub fmep_1: Quantity,
    pub fmep_2: Quantity,
    /// Fraction of maximum torque above which the mixture is enriched.
    pub enrichment_onset: Quantity,
    /// Relative loss of e_i at full torque due to enrichment.
    pub enrichment_loss: Quantity,
    pub speed_points: usize,
    pub torque_step: Quantity,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatteryFile {
    pub nominal_energy: Quantity,
    /// C_nom of Eq. (2.3).
    pub capacity: Quantity,
    pub cells_in_series: Quantity,
    pub v_min: Quantity,
    pub v_max: Quantity,
    pub soc_min: Quantity,
    pub soc_max: Quantity,
    pub max_charge_current: Quantity,
    pub max_discharge_current: Quantity,
    /// Pack open-circuit voltage against SoC (x: SoC, y: voltage).
    pub open_circuit_voltage: CurveFile,
    /// Pack internal resistance R0 against SoC (x: SoC, y: resistance).
    pub internal_resistance: CurveFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorFile {
    pub peak_power: Quantity,
    pub peak_torque: Quantity,
    pub max_speed: Quantity,
    pub inertia: Quantity,
    /// Optional measured torque limit against |speed| (x: speed, y: torque); default
    /// min(peak torque, peak power / |ω|).
    #[serde(default)]
    pub torque_limit: Option<CurveFile>,
    pub loss_map: MotorLossFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
#[expect(
    clippy::large_enum_variant,
    reason = "a file's parsed form, read once: boxing would only complicate the schema"
)]
pub enum MotorLossFile {
    /// P_loss = k_cu·T² + k_fe·|ω|^1.5 + k_mech·ω² + P_0 (copper, iron, mechanical, inverter).
    Physical(MotorLossModelFile),
    /// Read from CSV, corner `speed_radps\torque_nm:loss_w`.
    Csv(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorLossModelFile {
    pub copper: Quantity,
    pub iron: Quantity,
    pub mechanical: Quantity,
    pub constant: Quantity,
    pub speed_points: usize,
    pub torque_points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransmissionFile {
    pub sun_teeth: Quantity,
    pub ring_teeth: Quantity,
    pub ring_outer_teeth: Quantity,
    pub transfer_teeth: Quantity,
    pub mgb_gear_teeth: Quantity,
    pub final_drive: Quantity,
    pub mesh_loss: MeshLossFile,
    pub spin_loss: SpinLossFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
#[expect(
    clippy::large_enum_variant,
    reason = "a file's parsed form, read once: boxing would only complicate the schema"
)]
pub enum MeshLossFile {
    /// P_mesh = (1 − η_mesh)·|P_OUT,IDEAL| + T_drag·ω_wheel·|P|/(|P| + P_ref): load-dependent friction.
    Model {
        efficiency: Quantity,
        load_drag_torque: Quantity,
        reference_power: Quantity,
        max_power: Quantity,
        max_wheel_speed: Quantity,
    },
    /// Read from CSV, corner `p_out_ideal_w\wheel_speed_radps:mesh_loss_w`.
    Csv(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
#[expect(
    clippy::large_enum_variant,
    reason = "a file's parsed form, read once: boxing would only complicate the schema"
)]
pub enum SpinLossFile {
    /// P_spin = (c0 + c1·ω_wheel)·ω_wheel + (d0 + d1·ω_ICE)·ω_ICE.
    Model {
        wheel_drag_torque: Quantity,
        wheel_viscous: Quantity,
        carrier_drag_torque: Quantity,
        carrier_viscous: Quantity,
        max_wheel_speed: Quantity,
        max_engine_speed: Quantity,
    },
    /// Read from CSV, corner `wheel_speed_radps\engine_speed_radps:spin_loss_w`.
    Csv(String),
}

/// Calibration of the production-like CD-CS energy management (the baseline controller).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerFile {
    /// Charge-sustaining set point.
    pub cs_soc_target: Quantity,
    /// SoC band above the set point within which CS continues after entering it.
    pub cs_soc_band: Quantity,
    /// Wheel power above which the engine starts in CS.
    pub cs_engine_on_power: Quantity,
    /// Wheel power below which a running engine may stop in CS.
    pub cs_engine_off_power: Quantity,
    /// Extra engine power per unit SoC below the set point (charge-sustaining feedback).
    pub cs_charge_gain: Quantity,
    /// Minimum engine power while it runs.
    pub engine_min_power: Quantity,
    /// Minimum time an engine start lasts.
    pub engine_min_on_time: Quantity,
}
