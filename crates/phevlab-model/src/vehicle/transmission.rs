//! The eFlite-like transmission: planetary gear set (Eqs. 2.8-2.9), transfer gears and final
//! drive (Eqs. 2.10-2.15), and mesh plus spin losses (Eqs. 2.16-2.18).
//!
//! Carrier = engine, sun = MGA, ring (outer teeth n_R̄) meshes with the transfer gear n_T, which
//! also meshes with MGB's gear n_B; the final drive τ_FD follows the transfer gear.

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::grid::{Axis, GridError, Table2};
use crate::protocol::vehicle_file::{MeshLossFile, SpinLossFile, TransmissionFile};
use crate::units::Dimension as D;

pub const MESH_LOSS_CORNER: &str = "p_out_ideal_w\\wheel_speed_radps:mesh_loss_w";
pub const SPIN_LOSS_CORNER: &str = "wheel_speed_radps\\engine_speed_radps:spin_loss_w";

/// Below this wheel speed (rad/s) losses are not converted to a wheel torque (Eq. 2.17 would
/// divide by zero); the vehicle is then at rest and the spin losses load the engine instead.
pub const MIN_WHEEL_SPEED_FOR_LOSSES_RADPS: f64 = 0.1;

#[derive(Debug, Clone)]
pub struct Transmission {
    pub sun_teeth: f64,
    pub ring_teeth: f64,
    pub ring_outer_teeth: f64,
    pub transfer_teeth: f64,
    pub mgb_gear_teeth: f64,
    pub final_drive: f64,
    /// P_meshlosses(P_OUT,IDEAL, ω_wheel), W.
    pub mesh_loss: Table2,
    /// P_spinlosses(ω_wheel, ω_ICE), W.
    pub spin_loss: Table2,
}

impl Transmission {
    /// (n_S + n_R)/n_S: carrier-to-sun speed factor of Eq. (2.8).
    #[inline]
    pub fn carrier_factor(&self) -> f64 {
        (self.sun_teeth + self.ring_teeth) / self.sun_teeth
    }
    /// (n_R/n_S)·(n_T/n_R̄)·τ_FD: wheel-to-MGA factor of Eqs. (2.12), (2.14).
    #[inline]
    pub fn ring_to_wheel_factor(&self) -> f64 {
        self.ring_teeth / self.sun_teeth * self.transfer_teeth / self.ring_outer_teeth
            * self.final_drive
    }
    /// (n_T/n_B)·τ_FD: wheel-to-MGB factor of Eq. (2.11).
    #[inline]
    pub fn mgb_factor(&self) -> f64 {
        self.transfer_teeth / self.mgb_gear_teeth * self.final_drive
    }

    /// ω_MGB, Eq. (2.11).
    #[inline]
    pub fn mgb_speed_radps(&self, wheel_radps: f64) -> f64 {
        self.mgb_factor() * wheel_radps
    }
    /// ω_MGA, Eq. (2.12).
    #[inline]
    pub fn mga_speed_radps(&self, engine_radps: f64, wheel_radps: f64) -> f64 {
        self.carrier_factor() * engine_radps - self.ring_to_wheel_factor() * wheel_radps
    }
    /// T_ICE from the MGA reaction torque, Eq. (2.13).
    #[inline]
    pub fn engine_torque_nm(&self, mga_torque_nm: f64, engine_radps: f64) -> f64 {
        if engine_radps > 0.1 {
            -self.carrier_factor() * mga_torque_nm
        } else {
            0.0
        }
    }
    /// T_MGA reacting an engine torque, Eq. (3.22).
    #[inline]
    pub fn mga_torque_for_engine_nm(&self, engine_torque_nm: f64) -> f64 {
        -engine_torque_nm / self.carrier_factor()
    }
    /// T_OUT,IDEAL, Eq. (2.14).
    #[inline]
    pub fn ideal_output_torque_nm(&self, mga_torque_nm: f64, mgb_torque_nm: f64) -> f64 {
        self.mgb_factor() * mgb_torque_nm - self.ring_to_wheel_factor() * mga_torque_nm
    }
    /// T_MGB delivering an ideal output torque with a given T_MGA, Eq. (3.23).
    #[inline]
    pub fn mgb_torque_for_nm(&self, ideal_output_torque_nm: f64, mga_torque_nm: f64) -> f64 {
        (ideal_output_torque_nm + self.ring_to_wheel_factor() * mga_torque_nm) / self.mgb_factor()
    }
    /// P_losses, Eq. (2.16).
    #[inline]
    pub fn losses_w(&self, ideal_output_power_w: f64, wheel_radps: f64, engine_radps: f64) -> f64 {
        self.losses_after_mesh_w(
            self.mesh_loss_w(ideal_output_power_w, wheel_radps),
            wheel_radps,
            engine_radps,
        )
    }
    /// The mesh-loss term of Eq. (2.16): it depends on the wheel alone, so a caller trying
    /// several engine speeds at one wheel state looks it up once.
    #[inline]
    pub fn mesh_loss_w(&self, ideal_output_power_w: f64, wheel_radps: f64) -> f64 {
        self.mesh_loss.eval(ideal_output_power_w, wheel_radps)
    }
    /// P_losses of Eq. (2.16) from its mesh-loss term ([`Transmission::mesh_loss_w`]).
    #[inline]
    pub fn losses_after_mesh_w(
        &self,
        mesh_loss_w: f64,
        wheel_radps: f64,
        engine_radps: f64,
    ) -> f64 {
        (mesh_loss_w + self.spin_loss.eval(wheel_radps, engine_radps)).max(0.0)
    }
    /// T_losses, Eq. (2.17); zero at rest (see [`MIN_WHEEL_SPEED_FOR_LOSSES_RADPS`]).
    #[inline]
    pub fn loss_torque_nm(
        &self,
        ideal_output_power_w: f64,
        wheel_radps: f64,
        engine_radps: f64,
    ) -> f64 {
        if wheel_radps < MIN_WHEEL_SPEED_FOR_LOSSES_RADPS {
            return 0.0;
        }
        self.losses_w(ideal_output_power_w, wheel_radps, engine_radps) / wheel_radps
    }
    /// T_OUT, Eq. (2.18).
    #[inline]
    pub fn output_torque_nm(
        &self,
        mga_torque_nm: f64,
        mgb_torque_nm: f64,
        wheel_radps: f64,
        engine_radps: f64,
    ) -> f64 {
        let ideal = self.ideal_output_torque_nm(mga_torque_nm, mgb_torque_nm);
        ideal - self.loss_torque_nm(ideal * wheel_radps, wheel_radps, engine_radps)
    }
}

/// The mesh-loss model: a constant mesh efficiency on |P| plus a load-dependent drag torque.
#[derive(Debug, Clone, Copy)]
pub struct MeshLossModel {
    pub efficiency: f64,
    pub load_drag_torque_nm: f64,
    pub reference_power_w: f64,
}

impl MeshLossModel {
    pub fn loss_w(&self, p_out_ideal_w: f64, wheel_radps: f64) -> f64 {
        let p = p_out_ideal_w.abs();
        (1.0 - self.efficiency) * p
            + self.load_drag_torque_nm * wheel_radps.abs() * p / (p + self.reference_power_w)
    }
}

/// The spin-loss model: drag and viscous torques on the output and on the carrier.
#[derive(Debug, Clone, Copy)]
pub struct SpinLossModel {
    pub wheel_drag_torque_nm: f64,
    pub wheel_viscous_nms: f64,
    pub carrier_drag_torque_nm: f64,
    pub carrier_viscous_nms: f64,
}

impl SpinLossModel {
    pub fn loss_w(&self, wheel_radps: f64, engine_radps: f64) -> f64 {
        let w = wheel_radps.abs();
        let e = engine_radps.abs();
        (self.wheel_drag_torque_nm + self.wheel_viscous_nms * w) * w
            + (self.carrier_drag_torque_nm + self.carrier_viscous_nms * e) * e
    }
}

pub fn mesh_loss_map(
    model: &MeshLossModel,
    max_power_w: f64,
    max_wheel_radps: f64,
) -> Result<Table2, GridError> {
    // Dense near zero power where the drag term bends; symmetric in power (traction and regen).
    let mut powers: Vec<f64> = [0.0, 1e3, 2e3, 5e3, 1e4, 2e4, 4e4, 7e4, 1e5, 1.5e5, 2e5, 3e5]
        .into_iter()
        .filter(|&p| p < max_power_w)
        .chain(std::iter::once(max_power_w))
        .collect();
    let negatives: Vec<f64> = powers.iter().skip(1).map(|p| -p).rev().collect();
    powers.splice(0..0, negatives);
    let x = Axis::new("mesh loss power", powers)?;
    let y = Axis::linspace("mesh loss wheel speed", 0.0, max_wheel_radps, 16)?;
    Table2::from_fn("mesh loss map", x, y, |p, w| model.loss_w(p, w))
}

pub fn spin_loss_map(
    model: &SpinLossModel,
    max_wheel_radps: f64,
    max_engine_radps: f64,
) -> Result<Table2, GridError> {
    let x = Axis::linspace("spin loss wheel speed", 0.0, max_wheel_radps, 16)?;
    let y = Axis::linspace("spin loss engine speed", 0.0, max_engine_radps, 13)?;
    Table2::from_fn("spin loss map", x, y, |w, e| model.loss_w(w, e))
}

impl Transmission {
    /// The `transmission` section of a vehicle file, in SI: tooth counts whole, both loss maps
    /// generated from their models or read from CSV, losses ≥ 0.
    pub(crate) fn read(
        r: &FieldReader<'_>,
        t: &TransmissionFile,
    ) -> Result<Transmission, VehicleError> {
        let teeth = |name: &str, q| r.count(name, q, 500.0);
        let sun_teeth = teeth("sun_teeth", &t.sun_teeth)?;
        let ring_teeth = teeth("ring_teeth", &t.ring_teeth)?;
        let ring_outer_teeth = teeth("ring_outer_teeth", &t.ring_outer_teeth)?;
        let transfer_teeth = teeth("transfer_teeth", &t.transfer_teeth)?;
        let mgb_gear_teeth = teeth("mgb_gear_teeth", &t.mgb_gear_teeth)?;
        let final_drive = r.scalar(
            "final_drive",
            &t.final_drive,
            D::Dimensionless,
            Range::positive(20.0),
        )?;
        let mesh_loss = match &t.mesh_loss {
            MeshLossFile::Model {
                efficiency,
                load_drag_torque,
                reference_power,
                max_power,
                max_wheel_speed,
            } => {
                let m = r.section("mesh_loss").section("model");
                let model = MeshLossModel {
                    efficiency: m.scalar(
                        "efficiency",
                        efficiency,
                        D::Fraction,
                        Range::closed(0.5, 1.0),
                    )?,
                    load_drag_torque_nm: m.scalar(
                        "load_drag_torque",
                        load_drag_torque,
                        D::Torque,
                        Range::non_negative(100.0),
                    )?,
                    reference_power_w: m.scalar(
                        "reference_power",
                        reference_power,
                        D::Power,
                        Range::positive(1e6),
                    )?,
                };
                mesh_loss_map(
                    &model,
                    m.scalar("max_power", max_power, D::Power, Range::positive(2e6))?,
                    m.scalar(
                        "max_wheel_speed",
                        max_wheel_speed,
                        D::AngularSpeed,
                        Range::positive(1e4),
                    )?,
                )
                .map_err(|e| m.error("", e.to_string()))?
            }
            MeshLossFile::Csv(rel) => r.section("mesh_loss").csv_map("", rel, MESH_LOSS_CORNER)?,
        };
        let spin_loss = match &t.spin_loss {
            SpinLossFile::Model {
                wheel_drag_torque,
                wheel_viscous,
                carrier_drag_torque,
                carrier_viscous,
                max_wheel_speed,
                max_engine_speed,
            } => {
                let m = r.section("spin_loss").section("model");
                let drag = |name: &str, q| m.scalar(name, q, D::Torque, Range::non_negative(100.0));
                let viscous =
                    |name: &str, q| m.scalar(name, q, D::Dimensionless, Range::non_negative(10.0));
                let speed =
                    |name: &str, q| m.scalar(name, q, D::AngularSpeed, Range::positive(1e4));
                let model = SpinLossModel {
                    wheel_drag_torque_nm: drag("wheel_drag_torque", wheel_drag_torque)?,
                    wheel_viscous_nms: viscous("wheel_viscous", wheel_viscous)?,
                    carrier_drag_torque_nm: drag("carrier_drag_torque", carrier_drag_torque)?,
                    carrier_viscous_nms: viscous("carrier_viscous", carrier_viscous)?,
                };
                spin_loss_map(
                    &model,
                    speed("max_wheel_speed", max_wheel_speed)?,
                    speed("max_engine_speed", max_engine_speed)?,
                )
                .map_err(|e| m.error("", e.to_string()))?
            }
            SpinLossFile::Csv(rel) => r.section("spin_loss").csv_map("", rel, SPIN_LOSS_CORNER)?,
        };
        r.non_negative_losses("mesh_loss", &mesh_loss)?;
        r.non_negative_losses("spin_loss", &spin_loss)?;
        Ok(Transmission {
            sun_teeth,
            ring_teeth,
            ring_outer_teeth,
            transfer_teeth,
            mgb_gear_teeth,
            final_drive,
            mesh_loss,
            spin_loss,
        })
    }
}
