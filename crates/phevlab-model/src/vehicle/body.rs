//! The body: road load (Eqs. 2.21-2.23) and the longitudinal dynamics' equivalent mass (Eq. 2.20).

use super::read::{FieldReader, Range};
use super::VehicleError;
use crate::protocol::vehicle_file::BodyFile;
use crate::units::{Dimension as D, G_MPS2};

#[derive(Debug, Clone)]
pub struct Body {
    pub mass_kg: f64,
    pub road_load_a_n: f64,
    pub road_load_b_nspm: f64,
    pub road_load_c_ns2pm2: f64,
    pub wheel_radius_m: f64,
    pub wheel_inertia_kgm2: f64,
}

impl Body {
    /// F_aero + F_roll = C·v² + B·v + A, Eq. (2.23).
    #[inline]
    pub fn aero_roll_n(&self, speed_mps: f64) -> f64 {
        self.road_load_c_ns2pm2 * speed_mps * speed_mps
            + self.road_load_b_nspm * speed_mps
            + self.road_load_a_n
    }
    /// F_RL of Eq. (2.21) with F_grade = M_eq·g·sin α of Eq. (2.22).
    #[inline]
    pub fn road_load_n(&self, speed_mps: f64, grade_rad: f64, equivalent_mass_kg: f64) -> f64 {
        self.aero_roll_n(speed_mps) + equivalent_mass_kg * G_MPS2 * grade_rad.sin()
    }
}

impl Body {
    /// The `body` section of a vehicle file, in SI.
    pub(crate) fn read(r: &FieldReader<'_>, b: &BodyFile) -> Result<Body, VehicleError> {
        Ok(Body {
            mass_kg: r.scalar("mass", &b.mass, D::Mass, crate::limits::BODY_MASS_KG.into())?,
            road_load_a_n: r.scalar(
                "road_load_a",
                &b.road_load_a,
                D::Force,
                Range::non_negative(5_000.0),
            )?,
            road_load_b_nspm: r.scalar(
                "road_load_b",
                &b.road_load_b,
                D::ForcePerSpeed,
                Range::closed(-50.0, 200.0),
            )?,
            road_load_c_ns2pm2: r.scalar(
                "road_load_c",
                &b.road_load_c,
                D::ForcePerSpeedSquared,
                Range::non_negative(10.0),
            )?,
            wheel_radius_m: r.scalar(
                "wheel_radius",
                &b.wheel_radius,
                D::Length,
                Range::closed(0.15, 1.0),
            )?,
            wheel_inertia_kgm2: r.scalar(
                "wheel_inertia",
                &b.wheel_inertia,
                D::Inertia,
                Range::non_negative(50.0),
            )?,
        })
    }
}
