//! Per-stage-condition transition tables: everything of a stage that does not depend on SoC,
//! computed once per distinct (speed limit here, speed limit at the next node, grade) and shared
//! by every stage with that condition.
//!
//! Layout: controls `q` are the acceleration grid followed by one "exact stop" slot; for each
//! (speed node j, control q) — flat index `jq = j·n_q + q` — `next_*[jq]` locate v_{k+1} on the
//! speed grid and `entries[offsets[jq]..offsets[jq+1]]` hold only the feasible engine powers.
//! Infeasible arcs are pruned here, before the SoC loop ever sees them.

use super::model::StageModel;
use super::problem::Problem;

/// Weights within this of 0 or 1 snap to the node: a next state on a node uses that node alone.
pub(crate) const SNAP: f64 = 1e-9;

/// One feasible (j, q, p) arc.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Entry {
    /// Stage cost of Eqs. (3.4)-(3.5).
    pub cost: f64,
    pub p_batt_w: f64,
    /// The battery power with MGB's regeneration removed (see `Transition::p_floor_w`).
    pub p_floor_w: f64,
    /// dt / C_nom, so that SoC_{k+1} = SoC_k − I·dt_over_c (Eq. 2.3, explicit Euler).
    pub dt_over_c: f64,
    /// ∂(stage cost)/∂P_batt = γ·dt/(ṁ_norm·LHV): what cutting regeneration costs.
    pub cost_per_w: f64,
    /// Bounds on the current this arc draws at any SoC node (`circuit::current_bounds`),
    /// computed once per table; NaN where the power exceeds what some node can deliver.
    pub current_lo_a: f64,
    pub current_hi_a: f64,
}

impl Entry {
    /// `circuit::current_bounds` of this arc's battery power.
    #[inline]
    pub fn current_bounds(&self) -> Option<(f64, f64)> {
        (!self.current_lo_a.is_nan()).then_some((self.current_lo_a, self.current_hi_a))
    }
}

/// The stage condition a table is built for; bit patterns so that equal floats share a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Condition {
    pub limit_bits: u64,
    pub next_limit_bits: u64,
    pub grade_bits: u64,
}

impl Condition {
    pub fn of_stage(problem: &Problem, k: usize) -> Condition {
        let c = &problem.course;
        Condition {
            limit_bits: c.limit_mps[k].to_bits(),
            next_limit_bits: c.limit_mps[k + 1].to_bits(),
            grade_bits: c.grade_rad[k].to_bits(),
        }
    }
}

#[derive(Debug)]
pub(crate) struct StageTable {
    pub n_q: usize,
    /// Control slots in the order the solver tries them: mildest acceleration first.
    pub q_order: Vec<usize>,
    pub next_lo: Vec<u32>,
    pub next_w: Vec<f64>,
    pub next_ok: Vec<bool>,
    pub offsets: Vec<u32>,
    pub entries: Vec<Entry>,
    /// Speed nodes at or below this stage's limit; the rest are infeasible states.
    pub n_speed_ok: usize,
}

/// The acceleration of control slot `q` from speed `v`, or None when the slot does not apply:
/// slot n_a is the exact deceleration to rest, offered only before a stop (§ "Stops" in
/// ARCHITECTURE.md: from an off-grid speed no grid acceleration lands on v = 0).
#[inline]
pub(crate) fn accel_of_slot(
    problem: &Problem,
    model: &StageModel<'_>,
    q: usize,
    speed_mps: f64,
    next_limit_mps: f64,
) -> Option<f64> {
    let accels = &problem.grid.accel_mps2;
    if q < accels.len() {
        return Some(accels[q]);
    }
    if next_limit_mps == 0.0 && speed_mps > 0.0 {
        let a = -speed_mps * speed_mps / (2.0 * model.ds_m);
        if a >= accels[0] - 1e-12 && a <= accels[accels.len() - 1] {
            return Some(a);
        }
    }
    None
}

/// Locates v on the speed grid with snapping: (lower node, weight of the upper node).
#[inline]
pub(crate) fn locate_speed(problem: &Problem, v: f64) -> (usize, f64) {
    let axis = &problem.grid.speed_mps;
    let (mut lo, mut w) = axis.locate(v);
    if w < SNAP {
        w = 0.0;
    } else if w > 1.0 - SNAP {
        lo += 1;
        w = 0.0;
    }
    (lo, w)
}

impl StageTable {
    pub fn build(problem: &Problem, model: &StageModel<'_>, k: usize) -> StageTable {
        let course = &problem.course;
        let grid = &problem.grid;
        let (limit, next_limit, grade) = (
            course.limit_mps[k],
            course.limit_mps[k + 1],
            course.grade_rad[k],
        );
        let speeds = grid.speed_mps.values();
        let n_v = speeds.len();
        let n_a = grid.accel_mps2.len();
        let n_q = n_a + 1;
        let c_nom = problem.vehicle.battery.capacity_c;
        let ranges = super::circuit::circuit_ranges(problem);
        let v_top = grid.speed_mps.last();
        let n_speed_ok = speeds.iter().take_while(|&&v| v <= limit + 1e-9).count();
        let mut q_order: Vec<usize> = (0..n_q).collect();
        q_order.sort_by(|&x, &y| {
            let key = |q: usize| {
                if q < n_a {
                    grid.accel_mps2[q].abs()
                } else {
                    f64::INFINITY
                }
            };
            key(x).total_cmp(&key(y))
        });
        let mut t = StageTable {
            n_q,
            q_order,
            next_lo: vec![0; n_v * n_q],
            next_w: vec![0.0; n_v * n_q],
            next_ok: vec![false; n_v * n_q],
            offsets: Vec::with_capacity(n_v * n_q + 1),
            entries: Vec::new(),
            n_speed_ok,
        };
        t.offsets.push(0);
        for (j, &v) in speeds.iter().enumerate() {
            for q in 0..n_q {
                let jq = j * n_q + q;
                if j < n_speed_ok {
                    if let Some(a) = accel_of_slot(problem, model, q, v, next_limit) {
                        if let Some(v_next) = model.next_speed_mps(v, a) {
                            if v_next <= next_limit + 1e-9 && v_next <= v_top + 1e-9 {
                                let (lo, w) = locate_speed(problem, v_next);
                                t.next_lo[jq] = lo as u32;
                                t.next_w[jq] = w;
                                t.next_ok[jq] = true;
                                let motion = model.motion(v, a, grade).ok();
                                for &power in &grid.engine_power_w {
                                    let tr = motion
                                        .as_ref()
                                        .and_then(|m| model.transition_from(m, power).ok());
                                    if let Some(tr) = tr {
                                        let (current_lo_a, current_hi_a) =
                                            super::circuit::current_bounds(ranges, tr.p_batt_w)
                                                .unwrap_or((f64::NAN, f64::NAN));
                                        t.entries.push(Entry {
                                            current_lo_a,
                                            current_hi_a,
                                            cost: problem.stage_cost(
                                                tr.fuel_gps,
                                                tr.p_batt_w,
                                                tr.dt_s,
                                            ),
                                            p_batt_w: tr.p_batt_w,
                                            p_floor_w: tr.p_floor_w,
                                            dt_over_c: tr.dt_s / c_nom,
                                            cost_per_w: problem.cost_per_battery_joule() * tr.dt_s,
                                        });
                                    }
                                }
                                // Cheapest stage first: good arcs early tighten the pruning bound.
                                let from =
                                    *t.offsets.last().expect("offsets start with 0") as usize;
                                t.entries[from..].sort_by(|x, y| x.cost.total_cmp(&y.cost));
                                if t.entries.len() as u32
                                    == *t.offsets.last().expect("offsets start with 0")
                                {
                                    t.next_ok[jq] = false;
                                }
                            }
                        }
                    }
                }
                t.offsets.push(t.entries.len() as u32);
            }
        }
        t
    }

    #[inline]
    pub fn entries(&self, jq: usize) -> &[Entry] {
        &self.entries[self.offsets[jq] as usize..self.offsets[jq + 1] as usize]
    }
}
