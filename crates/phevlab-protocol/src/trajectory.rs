//! The optimiser's output rows and totals, as written to CSV and JSON. Plain data: the row of a
//! model transition is built beside the model (`dp::model`), so this module depends on nothing
//! above `units`.

use serde::Serialize;

use crate::units::J_PER_KWH;

/// One node of an optimal trajectory with the control applied over the stage that follows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryPoint {
    pub s_m: f64,
    pub v_mps: f64,
    pub soc: f64,
    pub a_mps2: f64,
    pub p_ice_w: f64,
    /// `ev`, `hev`, or `end` on the last node.
    pub mode: &'static str,
    pub engine_speed_radps: f64,
    pub engine_torque_nm: f64,
    pub mga_speed_radps: f64,
    pub mga_torque_nm: f64,
    pub mgb_speed_radps: f64,
    pub mgb_torque_nm: f64,
    pub fuel_gps: f64,
    pub p_batt_w: f64,
    pub dt_s: f64,
    pub brake_force_n: f64,
    /// Stage cost of Eqs. (3.4)-(3.5), s.
    pub stage_cost: f64,
}

impl TrajectoryPoint {
    pub fn terminal(s_m: f64, soc: f64, v_mps: f64) -> TrajectoryPoint {
        TrajectoryPoint {
            s_m,
            v_mps,
            soc,
            a_mps2: 0.0,
            p_ice_w: 0.0,
            mode: "end",
            engine_speed_radps: 0.0,
            engine_torque_nm: 0.0,
            mga_speed_radps: 0.0,
            mga_torque_nm: 0.0,
            mgb_speed_radps: 0.0,
            mgb_torque_nm: 0.0,
            fuel_gps: 0.0,
            p_batt_w: 0.0,
            dt_s: 0.0,
            brake_force_n: 0.0,
            stage_cost: 0.0,
        }
    }
}

/// An optimal trajectory from the forward pass.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub points: Vec<TrajectoryPoint>,
    /// Σ stage cost along the trajectory (forward-simulated), s.
    pub cost: f64,
    /// The backward pass's cost-to-go interpolated at the initial state, s.
    pub backward_value: f64,
    pub forward_wall_s: f64,
    /// Stages whose cost-to-go was recomputed from checkpoints.
    pub recomputed_stages: usize,
    /// Dead ends the forward pass backed out of (see `dp::solver::forward`).
    pub backtracks: usize,
}

/// Totals of a trajectory in the units of Table 3.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Totals {
    pub fuel_g: f64,
    /// Eq. (2.36).
    pub battery_kwh: f64,
    /// Eq. (2.37).
    pub total_mj: f64,
    pub travel_time_s: f64,
    pub distance_m: f64,
    pub soc_initial: f64,
    pub soc_final: f64,
    pub engine_on_stages: usize,
    pub brake_energy_kj: f64,
}

impl Trajectory {
    pub fn totals(&self, lhv_jpg: f64) -> Totals {
        let mut fuel_g = 0.0;
        let mut batt_j = 0.0;
        let mut time_s = 0.0;
        let mut brake_j = 0.0;
        let mut on = 0;
        for w in self.points.windows(2) {
            let p = &w[0];
            fuel_g += p.fuel_gps * p.dt_s;
            batt_j += p.p_batt_w * p.dt_s;
            time_s += p.dt_s;
            brake_j += p.brake_force_n * (w[1].s_m - p.s_m);
            if p.mode == "hev" {
                on += 1;
            }
        }
        let first = self.points.first().expect("a trajectory has its start");
        let last = self.points.last().expect("a trajectory has its end");
        Totals {
            fuel_g,
            battery_kwh: batt_j / J_PER_KWH,
            total_mj: (fuel_g * lhv_jpg + batt_j) / 1e6,
            travel_time_s: time_s,
            distance_m: last.s_m - first.s_m,
            soc_initial: first.soc,
            soc_final: last.soc,
            engine_on_stages: on,
            brake_energy_kj: brake_j / 1e3,
        }
    }

    /// The real-valued columns of the trajectory with their names, one value per node, in the
    /// CSV's order (`mode`, text, stands between `p_ice_w` and `engine_speed_radps` there).
    pub fn columns(&self) -> Vec<(&'static str, Vec<f64>)> {
        let column = |f: fn(&TrajectoryPoint) -> f64| self.points.iter().map(f).collect();
        vec![
            ("s_m", column(|p| p.s_m)),
            ("v_mps", column(|p| p.v_mps)),
            ("soc", column(|p| p.soc)),
            ("a_mps2", column(|p| p.a_mps2)),
            ("p_ice_w", column(|p| p.p_ice_w)),
            ("engine_speed_radps", column(|p| p.engine_speed_radps)),
            ("engine_torque_nm", column(|p| p.engine_torque_nm)),
            ("mga_speed_radps", column(|p| p.mga_speed_radps)),
            ("mga_torque_nm", column(|p| p.mga_torque_nm)),
            ("mgb_speed_radps", column(|p| p.mgb_speed_radps)),
            ("mgb_torque_nm", column(|p| p.mgb_torque_nm)),
            ("fuel_gps", column(|p| p.fuel_gps)),
            ("p_batt_w", column(|p| p.p_batt_w)),
            ("dt_s", column(|p| p.dt_s)),
            ("brake_force_n", column(|p| p.brake_force_n)),
            ("stage_cost", column(|p| p.stage_cost)),
        ]
    }

    /// Each node's mode (`ev`, `hev`, `end`), the CSV's `mode` column.
    pub fn modes(&self) -> Vec<&'static str> {
        self.points.iter().map(|p| p.mode).collect()
    }

    /// The trajectory as CSV, one row per node.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::from(
            "s_m,v_mps,soc,a_mps2,p_ice_w,mode,engine_speed_radps,engine_torque_nm,mga_speed_radps,mga_torque_nm,\
             mgb_speed_radps,mgb_torque_nm,fuel_gps,p_batt_w,dt_s,brake_force_n,stage_cost\n",
        );
        for p in &self.points {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                p.s_m,
                p.v_mps,
                p.soc,
                p.a_mps2,
                p.p_ice_w,
                p.mode,
                p.engine_speed_radps,
                p.engine_torque_nm,
                p.mga_speed_radps,
                p.mga_torque_nm,
                p.mgb_speed_radps,
                p.mgb_torque_nm,
                p.fuel_gps,
                p.p_batt_w,
                p.dt_s,
                p.brake_force_n,
                p.stage_cost
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_columns_are_the_csv_header_with_mode_in_its_place() {
        let t = Trajectory {
            points: vec![TrajectoryPoint::terminal(0.0, 0.5, 0.0)],
            cost: 0.0,
            backward_value: 0.0,
            forward_wall_s: 0.0,
            recomputed_stages: 0,
            backtracks: 0,
        };
        let mut names: Vec<&str> = t.columns().iter().map(|(n, _)| *n).collect();
        names.insert(5, "mode");
        let csv = t.to_csv();
        assert_eq!(csv.lines().next(), Some(names.join(",").as_str()));
        assert_eq!(t.modes(), vec!["end"]);
    }
}
