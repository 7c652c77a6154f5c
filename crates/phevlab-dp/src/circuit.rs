//! The battery circuit over one arc (Eqs. 2.2-2.4 with the limits of Eqs. 2.25-2.27): per-node
//! circuit values precomputed once per solve, the arc's next SoC and the power it takes, and
//! bounds on the current an arc draws anywhere on a row. Shared by the stage kernel, the
//! transition tables, the cost-to-go's boundary, the naive reference and the export: the
//! arithmetic every exact comparison depends on lives once, here.

use super::costfn::BOUNDARY_TOLERANCE_INDEX;
use super::problem::Problem;
use crate::vehicle::battery::{current_from, terminal_power_at_current_w};

/// Extremes of V_oc and R_0 over a problem's SoC nodes, (lo, hi) each.
pub(crate) type CircuitRanges = ((f64, f64), (f64, f64));

/// [`CircuitRanges`] of a problem's SoC grid: what bounds an arc's current at every node.
pub(crate) fn circuit_ranges(problem: &Problem) -> CircuitRanges {
    let b = &problem.vehicle.battery;
    let g = &problem.grid.soc;
    let extremes = |f: &dyn Fn(f64) -> f64| {
        (0..g.n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), i| {
            let x = f(g.value(i));
            (lo.min(x), hi.max(x))
        })
    };
    (extremes(&|s| b.voc_v(s)), extremes(&|s| b.r0_ohm(s)))
}

/// Per-SoC-node battery circuit values, precomputed once per solve (Eq. 2.2 pieces).
#[derive(Debug)]
pub(crate) struct SocNodes {
    pub soc: Vec<f64>,
    pub voc: Vec<f64>,
    pub voc2: Vec<f64>,
    pub r0x4: Vec<f64>,
    pub inv_2r0: Vec<f64>,
    /// Largest discharge current: the current limit and V_BATT ≥ V_BATT,min (cf. Eq. 2.26).
    pub i_max: Vec<f64>,
    /// Largest charge current (negative): the current limit and V_BATT ≤ V_max.
    pub i_min: Vec<f64>,
    /// The terminal power at `i_min` (negative): an arc charging harder at this node has its
    /// regeneration cut to it (the rest to the friction brake), or is infeasible.
    pub p_lo: Vec<f64>,
    /// max over the nodes of `p_lo`: arcs charging harder than this need the per-node rule.
    pub p_lo_max: f64,
    pub inv_step: f64,
    /// Node indices as floats (the inner loop's SoC coordinate).
    pub index: Vec<f64>,
    /// The same values node by node, for the scalar path.
    pub circuit: Vec<NodeCircuit>,
    /// The SoC window (see [`Problem::soc_window`]) as node indices: the first node at or above
    /// the floor, the top node, and the floor as a fractional index.
    pub first: usize,
    pub top: usize,
    pub floor_x: f64,
}

/// One SoC node's circuit values; `index` is the node index as a float.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NodeCircuit {
    pub voc: f64,
    pub voc2: f64,
    pub r0x4: f64,
    pub inv_2r0: f64,
    pub i_max: f64,
    pub i_min: f64,
    pub index: f64,
}

impl NodeCircuit {
    /// The circuit at a continuous SoC (the forward pass, the boundary knots).
    pub fn at(battery: &crate::vehicle::battery::Battery, soc: f64, index: f64) -> NodeCircuit {
        let (voc, r0) = (battery.voc_v(soc), battery.r0_ohm(soc));
        let (i_min, i_max) = battery.current_window_a(voc, r0);
        NodeCircuit {
            voc,
            voc2: voc * voc,
            r0x4: 4.0 * r0,
            inv_2r0: 1.0 / (2.0 * r0),
            i_max,
            i_min,
            index,
        }
    }
}

/// The battery over one arc (Eqs. 2.2-2.3 with the limits of Eqs. 2.25-2.27 and the charge
/// limit), in a position coordinate `pos` (SoC, or a fractional grid index) that moves by
/// −I·`scale` (scale = dt/C_nom in SoC, dt/(C_nom·ΔSoC) in index units); `top` is the window's
/// top in the same coordinate. Returns (next position, battery power taken), or None:
///
/// - the circuit cannot deliver `p_w` (V_oc² < 4·P·R_0), or its current exceeds `i_max`;
/// - the arc charges harder than the battery may take here — below `i_min` (charge-current and
///   V_max limits) or beyond the top of the window — and cutting MGB's regeneration (down to
///   `p_floor_w`, the rest to the friction brake) cannot bring it within: then the current is
///   the most the battery may take, I_low = max(i_min, −(top − pos)/scale), and the power its
///   terminal power V_oc·I_low − R_0·I_low².
///
/// The floor of the window (SoC ≥ SoC_min, the exact Eq. 2.25 over the stage) is not checked
/// here: the cost-to-go is infinite below its boundary knot, which never lies below the floor.
#[inline(always)]
pub(crate) fn arc_battery(
    c: &NodeCircuit,
    pos: f64,
    top: f64,
    scale: f64,
    p_w: f64,
    p_floor_w: f64,
) -> Option<(f64, f64)> {
    let current = current_of(c, p_w)?;
    if current > c.i_max {
        return None;
    }
    let next = pos - current * scale;
    if current >= c.i_min && next <= top {
        return Some((next, p_w));
    }
    if p_floor_w <= p_w {
        return None;
    }
    let i_low = c.i_min.max(-(top - pos) / scale).min(0.0);
    if current_of(c, p_floor_w).is_none_or(|i_floor| i_floor < i_low) {
        return None;
    }
    let r0 = 0.25 * c.r0x4;
    let p_eff = terminal_power_at_current_w(c.voc, r0, i_low);
    Some(((pos - i_low * scale).min(top), p_eff.max(p_w)))
}

/// I_BATT of Eq. (2.2) at a node's circuit, or None when the power cannot be delivered.
#[inline(always)]
pub(crate) fn current_of(c: &NodeCircuit, p_w: f64) -> Option<f64> {
    let disc = c.voc2 - c.r0x4 * p_w;
    (disc >= 0.0).then(|| (c.voc - disc.sqrt()) * c.inv_2r0)
}

impl SocNodes {
    pub fn new(problem: &Problem) -> SocNodes {
        let b = &problem.vehicle.battery;
        let g = &problem.grid.soc;
        let soc: Vec<f64> = (0..g.n).map(|i| g.value(i)).collect();
        let voc: Vec<f64> = soc.iter().map(|&s| b.voc_v(s)).collect();
        let r0: Vec<f64> = soc.iter().map(|&s| b.r0_ohm(s)).collect();
        let i_min: Vec<f64> = voc
            .iter()
            .zip(&r0)
            .map(|(v, r)| b.current_window_a(*v, *r).0)
            .collect();
        let p_lo: Vec<f64> = (0..g.n)
            .map(|i| terminal_power_at_current_w(voc[i], r0[i], i_min[i]))
            .collect();
        let (floor, _) = problem.soc_window();
        let floor_x = (floor - g.min) / g.step;
        let mut nodes = SocNodes {
            index: (0..g.n).map(|i| i as f64).collect(),
            circuit: Vec::new(),
            voc2: voc.iter().map(|v| v * v).collect(),
            r0x4: r0.iter().map(|r| 4.0 * r).collect(),
            inv_2r0: r0.iter().map(|r| 1.0 / (2.0 * r)).collect(),
            i_max: voc
                .iter()
                .zip(&r0)
                .map(|(v, r)| b.current_window_a(*v, *r).1)
                .collect(),
            p_lo_max: p_lo.iter().fold(f64::NEG_INFINITY, |a, &p| a.max(p)),
            p_lo,
            i_min,
            voc,
            soc,
            inv_step: 1.0 / g.step,
            first: ((floor_x - BOUNDARY_TOLERANCE_INDEX).ceil().max(0.0) as usize).min(g.n - 1),
            top: problem.soc_top_index(),
            floor_x,
        };
        nodes.circuit = (0..g.n)
            .map(|i| NodeCircuit {
                voc: nodes.voc[i],
                voc2: nodes.voc2[i],
                r0x4: nodes.r0x4[i],
                inv_2r0: nodes.inv_2r0[i],
                i_max: nodes.i_max[i],
                i_min: nodes.i_min[i],
                index: i as f64,
            })
            .collect();
        nodes
    }

    /// SoC_{k+1} from node i under battery power p (regeneration down to p_floor) over dt
    /// (Eqs. 2.2-2.3, [`arc_battery`]), with the battery power taken; None when infeasible.
    #[inline(always)]
    pub fn next_soc(
        &self,
        i: usize,
        p_batt_w: f64,
        p_floor_w: f64,
        dt_over_c: f64,
    ) -> Option<(f64, f64)> {
        arc_battery(
            &self.circuit[i],
            self.soc[i],
            self.soc[self.top],
            dt_over_c,
            p_batt_w,
            p_floor_w,
        )
    }
}

/// Bounds on the current an arc draws at any node of the row (Eq. 2.2 is monotone in V_oc and
/// R_0: it rises with R_0, and falls with V_oc when discharging, rises when charging).
#[inline]
pub(crate) fn current_bounds(
    (voc_range, r0_range): CircuitRanges,
    p_batt_w: f64,
) -> Option<(f64, f64)> {
    let (v_lo, v_hi) = voc_range;
    let (r_lo, r_hi) = r0_range;
    let (lo, hi) = if p_batt_w >= 0.0 {
        ((v_hi, r_lo), (v_lo, r_hi))
    } else {
        ((v_lo, r_lo), (v_hi, r_hi))
    };
    Some((
        current_from(lo.0, lo.1, p_batt_w)?,
        current_from(hi.0, hi.1, p_batt_w)?,
    ))
}
