//! The fast solver: backward recursion over stages with interpolated cost-to-go, rayon over the
//! speed nodes of a stage, and forward reconstruction at the continuous state.
//!
//! Guarantees:
//! - Exactness: it computes the same cost-to-go as the naive reference solver
//!   ([`super::naive`]) — the speed-ups are algebraic (split model, pruned arcs, a 1-D slice of
//!   the cost-to-go per (v, a)), never a coarser problem.
//! - Infeasible neighbours never bias the optimum. No large-penalty number ever enters an
//!   interpolation. Each stored table carries, per speed node, the feasibility boundary `b[j]`: the
//!   least SoC from which the end is reachable, propagated exactly backwards through the battery
//!   dynamics. A next state below the boundary is infeasible; between finite nodes the cost-to-go
//!   is interpolated; in the one cell that holds the boundary it is the line through the nearest
//!   finite nodes, extended down to the boundary. (Treating the whole cell as infeasible instead
//!   would forbid SoC from ever dipping below the first node above SoC_T — a charge-sustaining
//!   start at 26 % between the 25 % and 26.25 % nodes would be impossible.) Across speed, a slice
//!   between two speed rows is feasible where both are.
//! - Nothing is allocated inside a stage: per-stage buffers are allocated once per solve.
//!
//! Cost-to-go layout: `J[j·n_soc + i]` for speed node j, SoC node i (SoC contiguous), then the
//! n_speed boundaries (see `table_len`).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

pub(crate) use super::costfn::interp_table;
use super::costfn::{
    arcs_boundary, combine_rows, finish_boundary, fold_boundary, interp_rows_x, interp_slice,
    slice_knot, split_table, table_len, terminal_table, BoundaryArc, Knot,
    BOUNDARY_TOLERANCE_INDEX,
};
use super::model::StageModel;
use super::problem::Problem;
use super::table::{accel_of_slot, Condition, Entry, StageTable, SNAP};
use super::{SolveError, Trajectory, TrajectoryPoint};
use crate::vehicle::battery::{current_from, terminal_power_at_current_w};

/// What the last stage's cost-to-go is.
#[derive(Debug, Clone, PartialEq)]
pub enum Terminal {
    /// J_N = 0 at rest with SoC_N ≥ SoC_T of Eq. (3.6), infinite elsewhere; checked exactly,
    /// not interpolated.
    SocAtLeast(f64),
    /// J_N given on the grid (n_speed × n_soc, layout as above), e.g. the stage-0 cost-to-go of
    /// the route that follows: solving a concatenation in pieces is then exact.
    CostToGo(Vec<f64>),
}

/// How many per-stage cost-to-go tables to keep for the forward pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// All N + 1 tables (n_speed·n_soc·8 bytes each; 14 KB on the thesis grid).
    All,
    /// Every `every`-th table; the forward pass recomputes each segment from its end
    /// (about twice the backward work, memory N/every + every tables).
    Checkpoints { every: usize },
}

impl Storage {
    /// All tables when they fit in `budget_bytes`, else the checkpoint spacing that does.
    pub fn within(problem: &Problem, budget_bytes: usize) -> Storage {
        let table = problem.grid.n_states() * 8;
        let n = problem.course.n_stages() + 1;
        if n * table <= budget_bytes {
            return Storage::All;
        }
        let every = ((n as f64).sqrt().ceil() as usize).max(2);
        Storage::Checkpoints { every }
    }
}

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
fn current_of(c: &NodeCircuit, p_w: f64) -> Option<f64> {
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

/// The inner loop: relaxes one speed node's SoC row with the feasible arcs of one (j, q).
///
/// SoC is handled in grid-index units: the next state's fractional index is
/// x = i − I·dt/(C_nom·ΔSoC). Only the window's nodes (`first..=top`) are relaxed; the rest stay
/// infinite. `infs` is a buffer for the slice's infinite nodes, listed once here for every arc.
#[inline(always)]
fn relax(
    row: &mut [f64],
    nodes: &SocNodes,
    entries: &[Entry],
    slice: &[f64],
    knot: Knot,
    infs: &mut Vec<usize>,
    prune: bool,
) {
    infs.clear();
    infs.extend(
        slice
            .iter()
            .enumerate()
            .filter(|(_, v)| **v == f64::INFINITY)
            .map(|(i, _)| i),
    );
    if infs.len() == slice.len() && knot.value == f64::INFINITY {
        return;
    }
    for e in entries {
        relax_nodes(
            row,
            nodes.first..nodes.top + 1,
            nodes,
            e,
            slice,
            knot,
            infs,
            prune,
        );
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

/// Per-task buffers of the inner loop, sized once per solve.
#[derive(Debug)]
pub(crate) struct Scratch {
    /// The combined slice of two speed rows.
    pub slice: Vec<f64>,
    /// The slice's infinite nodes.
    pub infs: Vec<usize>,
    /// Each control's slice knot in the row being computed.
    pub knots: Vec<Knot>,
}

impl Scratch {
    pub fn new(n_soc: usize) -> Scratch {
        Scratch {
            slice: vec![0.0; n_soc],
            infs: Vec::with_capacity(n_soc),
            knots: Vec::new(),
        }
    }
}

/// SoC nodes the vectorised loop of [`relax_nodes`] processes at a time (eight f64 lanes: one
/// AVX-512 register, two AVX2, four SSE2).
const LANES: usize = 8;

/// Relative slack of [`relax_chunk`]'s skip test: far above the interpolation's rounding
/// (a few ulps, 1e-15 relative), far below any difference between arcs that matters.
const BOUND_MARGIN: f64 = 1e-12;
/// How far [`ArcConsts`]'s weight interval is widened, in cells: far above the rounding of a
/// node's current times di (1e-15 relative of a shift under one cell).
const WEIGHT_MARGIN: f64 = 1e-9;

/// What one arc's vectorised relaxation needs besides the nodes (see [`relax_nodes`]).
struct ArcConsts {
    p: f64,
    di: f64,
    x_low: f64,
    x_high: f64,
    cell_offset: f64,
    cost: f64,
    /// Bounds on the interpolation weight any node's landing takes in its cell, from the row's
    /// current bounds: w = cell_offset − I·di with I in [i_lo, i_hi], widened by WEIGHT_MARGIN.
    w_lo: f64,
    w_hi: f64,
    prune: bool,
}

/// The per-node inputs of [`relax_nodes`]'s vector loop, each cut to the same nodes.
struct NodeInputs<'a> {
    voc: &'a [f64],
    voc2: &'a [f64],
    r0x4: &'a [f64],
    inv_2r0: &'a [f64],
    i_max: &'a [f64],
    i_min: &'a [f64],
    index: &'a [f64],
    lows: &'a [f64],
    highs: &'a [f64],
}

/// Nodes k0..k0+N of one arc's vectorised relaxation: node k's arc lands in cell
/// [i − m − 1, i − m]; the update is kept only where the arc is feasible and cheaper. Infinite or
/// NaN totals (an infinite neighbour, which the scalar pass handles) never compare below `best`,
/// which is never NaN. Fixed-size arrays, so the loop has no bounds checks and vectorises.
#[inline(always)]
fn relax_chunk<const N: usize>(a: &ArcConsts, n: &NodeInputs<'_>, k0: usize, best: &mut [f64]) {
    let cut = |v: &[f64]| -> [f64; N] {
        v[k0..k0 + N]
            .try_into()
            .expect("the inputs cover the chunk")
    };
    let (lows, highs) = (cut(n.lows), cut(n.highs));
    let best: &mut [f64; N] = best.try_into().expect("the chunk has N nodes");
    // A node's total is the arc's cost plus its cell's interpolation at w = cell_offset − I·di,
    // linear in w, and every node's current lies within the row's bounds, so w lies in
    // [w_lo, w_hi] (see `ArcConsts`). Where no node of the chunk can beat its best at either
    // end of that interval, the chunk is left as it is, before any square root: exact, since the
    // update is a minimum. The interval is widened and the bound lowered by margins far above
    // the arithmetic's rounding, so that no update the full computation makes is skipped. A
    // NaN bound (an infinite cell end) skips only nodes whose total is not finite either.
    let mut any = !a.prune;
    for k in 0..N {
        let rise = highs[k] - lows[k];
        let bound = a.cost + (lows[k] + (a.w_lo * rise).min(a.w_hi * rise));
        any |= bound - bound.abs() * BOUND_MARGIN < best[k];
    }
    if !any {
        return;
    }
    // The node inputs only now: most chunks stop above.
    let (voc, voc2, r0x4, inv_2r0) = (cut(n.voc), cut(n.voc2), cut(n.r0x4), cut(n.inv_2r0));
    let (i_max, i_min, index) = (cut(n.i_max), cut(n.i_min), cut(n.index));
    for k in 0..N {
        let disc = voc2[k] - r0x4[k] * a.p;
        let current = (voc[k] - disc.sqrt()) * inv_2r0[k]; // NaN when disc < 0
        let x = index[k] - current * a.di;
        let ok = (current <= i_max[k]) & (current >= i_min[k]) & (x >= a.x_low) & (x <= a.x_high);
        let w = x - (index[k] - a.cell_offset);
        let total = a.cost + (lows[k] + w * (highs[k] - lows[k]));
        best[k] = if ok & (total < best[k]) {
            total
        } else {
            best[k]
        };
    }
}

/// Relaxes nodes `range` of a row with one arc.
///
/// The next state of node i lies at x = i − d with d within [d_lo, d_hi] for every node (from
/// [`current_bounds`]). When that spans at most one cell, every node's next state falls in the
/// cell [i − m − 1, i − m] with the same m: the interpolation needs no gather and the loop over the
/// nodes is straight-line arithmetic the compiler vectorises (square roots included). Nodes
/// whose cell touches an infeasible node, nodes whose cell would leave the window, nodes where
/// the arc charges harder than the battery may take, and arcs whose shift spans more than one
/// cell take the scalar path with the full rule ([`arc_battery`], [`interp_slice`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn relax_nodes(
    row: &mut [f64],
    range: std::ops::Range<usize>,
    nodes: &SocNodes,
    e: &Entry,
    slice: &[f64],
    knot: Knot,
    infs: &[usize],
    prune: bool,
) {
    let n = nodes.top + 1;
    let p = e.p_batt_w;
    let di = e.dt_over_c * nodes.inv_step;
    // The arc's current bounds over the row, from its table entry (`current_bounds` at build).
    let window = e.current_bounds().and_then(|(i_lo, i_hi)| {
        let (m_lo, m_hi) = ((i_lo * di).floor(), (i_hi * di).ceil());
        (m_hi - m_lo <= 1.0 && m_lo.abs() < n as f64).then_some((m_lo as i64, i_lo, i_hi))
    });
    let Some((m, i_lo, i_hi)) = window else {
        for i in range {
            relax_node_scalar(row, i, nodes, e, slice, knot);
        }
        return;
    };
    // Nodes whose cell [i − m − 1, i − m] lies within the window's nodes.
    let first = ((m + 1).max(range.start as i64) as usize).min(range.end);
    let last_excl = ((n as i64 + m).min(range.end as i64).max(first as i64)) as usize;
    for i in range.start..first {
        relax_node_scalar(row, i, nodes, e, slice, knot);
    }
    if last_excl > first {
        let len = last_excl - first;
        let lo_start = (first as i64 - m - 1) as usize;
        let x_low = knot.x.max(0.0) - BOUNDARY_TOLERANCE_INDEX.max(SNAP);
        let x_high = (n - 1) as f64 + SNAP;
        let cell_offset = (m + 1) as f64;
        let cost = e.cost;
        let lows = &slice[lo_start..lo_start + len];
        let highs = &slice[lo_start + 1..lo_start + 1 + len];
        // Equal-length slices so the loop carries no bounds checks and vectorises.
        let range_v = first..last_excl;
        let (voc, voc2, r0x4) = (
            &nodes.voc[range_v.clone()],
            &nodes.voc2[range_v.clone()],
            &nodes.r0x4[range_v.clone()],
        );
        let (inv_2r0, i_max, i_min) = (
            &nodes.inv_2r0[range_v.clone()],
            &nodes.i_max[range_v.clone()],
            &nodes.i_min[range_v.clone()],
        );
        let index = &nodes.index[range_v.clone()];
        let best = &mut row[range_v.clone()];
        let arc = ArcConsts {
            p,
            di,
            x_low,
            x_high,
            cell_offset,
            cost,
            w_lo: cell_offset - i_hi * di - WEIGHT_MARGIN,
            w_hi: cell_offset - i_lo * di + WEIGHT_MARGIN,
            prune,
        };
        let inputs = NodeInputs {
            voc,
            voc2,
            r0x4,
            inv_2r0,
            i_max,
            i_min,
            index,
            lows,
            highs,
        };
        // Whole chunks of LANES nodes (straight-line vector code, no remainder loop): the last
        // chunk is moved back to end at `len`, so a few nodes are relaxed twice — harmless, the
        // update is a minimum — and none takes a scalar remainder path.
        if len >= LANES {
            let mut k0 = 0;
            loop {
                relax_chunk::<LANES>(&arc, &inputs, k0, &mut best[k0..k0 + LANES]);
                if k0 + LANES == len {
                    break;
                }
                k0 = (k0 + LANES).min(len - LANES);
            }
        } else {
            for k in 0..len {
                relax_chunk::<1>(&arc, &inputs, k, &mut best[k..k + 1]);
            }
        }
        // The cells that touch an infeasible node (slice node f is cell k's low end at
        // k = f − lo_start, its high end at k = f − lo_start − 1) get the full boundary rule,
        // each once, in increasing order.
        let mut done = usize::MAX;
        for &f in infs {
            for k in [f.wrapping_sub(lo_start + 1), f.wrapping_sub(lo_start)] {
                if k < len && (done == usize::MAX || k > done) {
                    relax_node_scalar(row, first + k, nodes, e, slice, knot);
                    done = k;
                }
            }
        }
        // Nodes where the arc charges harder than the battery may take: regeneration is cut.
        if p < nodes.p_lo_max && e.p_floor_w > p {
            let p_lo = &nodes.p_lo[range_v];
            for k in 0..len {
                if p < p_lo[k] && lows[k] != f64::INFINITY && highs[k] != f64::INFINITY {
                    relax_node_scalar(row, first + k, nodes, e, slice, knot);
                }
            }
        }
    }
    for i in last_excl.max(first)..range.end {
        relax_node_scalar(row, i, nodes, e, slice, knot);
    }
}

/// One node, one arc, with the full rule of [`arc_battery`] and [`interp_slice`].
#[inline]
fn relax_node_scalar(
    row: &mut [f64],
    i: usize,
    nodes: &SocNodes,
    e: &Entry,
    slice: &[f64],
    knot: Knot,
) {
    let top = nodes.top as f64;
    let c = &nodes.circuit[i];
    let Some((x, p_eff)) = arc_battery(
        c,
        c.index,
        top,
        e.dt_over_c * nodes.inv_step,
        e.p_batt_w,
        e.p_floor_w,
    ) else {
        return;
    };
    let x_low = knot.x.max(0.0) - BOUNDARY_TOLERANCE_INDEX.max(SNAP);
    if !(x >= x_low && x <= top + SNAP) {
        return;
    }
    let total =
        e.cost + e.cost_per_w * (p_eff - e.p_batt_w) + interp_slice(slice, x.clamp(0.0, top), knot);
    if total < row[i] {
        row[i] = total;
    }
}

/// Counters of one backward pass.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BackwardStats {
    pub stages: usize,
    pub distinct_conditions: usize,
    /// State × control pairs of the full grid (what dpm.m evaluates every stage).
    pub grid_evaluations: u64,
    /// State × control pairs that survived the pruning and reached the inner loop.
    pub inner_evaluations: u64,
    pub wall_s: f64,
    /// Wall time of each stage computed, s, in stage order (table building included).
    pub stage_wall_s: Vec<f32>,
}

/// The stored cost-to-go of a backward pass.
#[derive(Debug, Clone)]
pub struct CostToGo {
    pub storage: Storage,
    pub terminal: Terminal,
    /// Stored tables by stage index.
    tables: HashMap<usize, Vec<f64>>,
    pub stats: BackwardStats,
}

impl CostToGo {
    pub(crate) fn from_tables(
        storage: Storage,
        terminal: Terminal,
        tables: HashMap<usize, Vec<f64>>,
        stats: BackwardStats,
    ) -> CostToGo {
        CostToGo {
            storage,
            terminal,
            tables,
            stats,
        }
    }
    /// J_k on the grid when stored.
    pub fn table(&self, k: usize) -> Option<&[f64]> {
        self.tables.get(&k).map(Vec::as_slice)
    }
    /// The cost-to-go at stage k interpolated at the continuous state (soc, v), when stage k is
    /// stored; infinite where infeasible.
    pub fn value(&self, problem: &Problem, k: usize, soc: f64, v: f64) -> Option<f64> {
        self.table(k).map(|t| interp_table(problem, t, soc, v))
    }
    /// J_0: the cost-to-go at the route's start, to chain into the route before it.
    pub fn initial(&self) -> &[f64] {
        self.tables.get(&0).expect("stage 0 is always stored")
    }
    /// Bytes held by the stored tables.
    pub fn bytes(&self) -> usize {
        self.tables.values().map(|t| t.len() * 8).sum()
    }
}

/// Shares stage tables between stages of equal condition within one pass.
struct TableCache<'p, 'v> {
    problem: &'p Problem,
    model: &'p StageModel<'v>,
    tables: HashMap<Condition, Arc<StageTable>>,
}

/// Distinct conditions kept at once (each table is a few hundred KB on the thesis grid).
const TABLE_CACHE_LIMIT: usize = 512;

impl TableCache<'_, '_> {
    fn get(&mut self, k: usize) -> Arc<StageTable> {
        let key = Condition::of_stage(self.problem, k);
        if let Some(t) = self.tables.get(&key) {
            return Arc::clone(t);
        }
        if self.tables.len() >= TABLE_CACHE_LIMIT {
            self.tables.clear();
        }
        let t = Arc::new(StageTable::build(self.problem, self.model, k));
        self.tables.insert(key, Arc::clone(&t));
        t
    }
}

pub(crate) fn stage_model(problem: &Problem) -> StageModel<'_> {
    StageModel::new(
        &problem.vehicle,
        problem.course.ds_m,
        problem.cost.aux_power_w,
        problem.soc_window().0,
        &problem.grid.engine_power_w,
    )
}

/// The 1-D slice of the next cost-to-go between speed rows lo and lo+1 at weight w: row lo
/// itself when w = 0, else combined into `buf`.
#[inline]
fn slice_of<'a>(buf: &'a mut [f64], rows: &'a [f64], n_soc: usize, lo: usize, w: f64) -> &'a [f64] {
    if w == 0.0 {
        &rows[lo * n_soc..(lo + 1) * n_soc]
    } else {
        combine_rows(
            buf,
            &rows[lo * n_soc..(lo + 1) * n_soc],
            &rows[(lo + 1) * n_soc..(lo + 2) * n_soc],
            w,
        );
        buf
    }
}

/// What every speed row of one stage reads: the problem, the stage's transition table and the
/// next stage's cost-to-go (split into rows, boundaries and knots).
struct RowContext<'a> {
    problem: &'a Problem,
    t: &'a StageTable,
    next_rows: &'a [f64],
    next_bounds: &'a [f64],
    next_knots: &'a [f64],
    nodes: &'a SocNodes,
    floor_soc: f64,
    top_soc: f64,
    /// Whether arcs that cannot improve a chunk of nodes are skipped (see [`relax_chunk`]).
    prune: bool,
}

/// What one speed row of a stage writes: its SoC row, its feasibility boundary and the value
/// at the boundary.
struct RowOut<'a> {
    row: &'a mut [f64],
    bound: &'a mut f64,
    knot_value: &'a mut f64,
}

/// The instruction set the stage rows are compiled for, chosen once per process from what the
/// CPU has. Every variant runs the same Rust code (`stage_row`) with the same IEEE operations in
/// the same order — no fused multiply-add is enabled, so no rounding changes — and therefore
/// gives the same cost-to-go bit for bit (tested); the wider ones only process more SoC nodes
/// per instruction in the vectorised loop of `relax_nodes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// The build's baseline (SSE2 on x86-64: two f64 lanes).
    Baseline,
    /// AVX2: four f64 lanes.
    Avx2,
    /// AVX-512F: eight f64 lanes.
    Avx512,
}

impl Kernel {
    /// The widest kernel this CPU runs, unless `PHEVLAB_DP_KERNEL` (`baseline`, `avx2`,
    /// `avx512`) asks for another it can run (benchmarks and tests compare them).
    pub fn get() -> Kernel {
        static CHOSEN: std::sync::OnceLock<Kernel> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let asked = std::env::var("PHEVLAB_DP_KERNEL").ok();
            let available = Kernel::available();
            asked
                .and_then(|name| available.iter().copied().find(|k| k.name() == name.trim()))
                .unwrap_or(*available.last().expect("the baseline is always available"))
        })
    }

    /// The kernels this CPU can run, narrowest first.
    pub fn available() -> Vec<Kernel> {
        let mut out = vec![Kernel::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                out.push(Kernel::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                out.push(Kernel::Avx512);
            }
        }
        out
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Baseline => "baseline",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    // The project's only unsafe code: calling a function compiled for AVX2 or AVX-512F, which
    // is sound exactly when the CPU has those features (checked at run time in `available`).
    #[allow(unsafe_code)]
    #[inline]
    fn stage_row(self, ctx: &RowContext<'_>, j: usize, out: RowOut<'_>, s: &mut Scratch) -> u64 {
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::get` offers Avx2 only where the CPU reports AVX2.
            Kernel::Avx2 => unsafe { stage_row_avx2(ctx, j, out, s) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::get` offers Avx512 only where the CPU reports AVX-512F.
            Kernel::Avx512 => unsafe { stage_row_avx512(ctx, j, out, s) },
            _ => stage_row(ctx, j, out, s),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn stage_row_avx2(ctx: &RowContext<'_>, j: usize, out: RowOut<'_>, s: &mut Scratch) -> u64 {
    stage_row(ctx, j, out, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn stage_row_avx512(ctx: &RowContext<'_>, j: usize, out: RowOut<'_>, s: &mut Scratch) -> u64 {
    stage_row(ctx, j, out, s)
}

/// One speed row j of one stage: its feasibility boundary and knot, then every arc relaxed into
/// its SoC row. Returns the inner evaluations (arcs × SoC nodes).
#[inline(always)]
fn stage_row(ctx: &RowContext<'_>, j: usize, out: RowOut<'_>, scratch: &mut Scratch) -> u64 {
    let RowContext {
        problem,
        t,
        next_rows,
        next_bounds,
        next_knots,
        nodes,
        floor_soc,
        top_soc,
        prune,
    } = *ctx;
    let RowOut {
        row,
        bound,
        knot_value,
    } = out;
    let battery = &problem.vehicle.battery;
    let n_soc = problem.grid.soc.n;
    let Scratch {
        slice: slice_buf,
        infs,
        knots,
    } = scratch;
    knots.clear();
    knots.resize(t.n_q, Knot::INFEASIBLE);
    row.fill(f64::INFINITY);
    *bound = f64::INFINITY;
    *knot_value = f64::INFINITY;
    if j >= t.n_speed_ok {
        return 0;
    }
    // First the row's feasibility boundary and its value (the boundary-line knot),
    // so that the pruning bound ignores the nodes below it.
    let mut least: Option<(f64, f64)> = None;
    for (q, slot) in knots.iter_mut().enumerate() {
        let jq = j * t.n_q + q;
        if !t.next_ok[jq] {
            continue;
        }
        let knot = slice_knot(
            problem,
            next_rows,
            next_bounds,
            next_knots,
            t.next_lo[jq] as usize,
            t.next_w[jq],
        );
        *slot = knot;
        if knot.x == f64::INFINITY {
            continue;
        }
        let soc_b = problem.grid.soc.min + knot.x * problem.grid.soc.step;
        let arc = arcs_boundary(
            battery,
            soc_b,
            top_soc,
            t.entries(jq).iter().map(|e| BoundaryArc {
                cost: e.cost,
                p_batt_w: e.p_batt_w,
                p_floor_w: e.p_floor_w,
                dt_over_c: e.dt_over_c,
                cost_per_w: e.cost_per_w,
            }),
        );
        fold_boundary(&mut least, arc.map(|(s, cost)| (s, cost + knot.value)));
    }
    if least.is_none() {
        return 0;
    }
    // Then the arcs, mildest acceleration first (they tend to be optimal, which
    // tightens the pruning bound early).
    let mut count = 0u64;
    for &q in &t.q_order {
        let jq = j * t.n_q + q;
        if !t.next_ok[jq] {
            continue;
        }
        let lo = t.next_lo[jq] as usize;
        let w = t.next_w[jq];
        let knot = knots[q];
        if knot.x == f64::INFINITY {
            continue;
        }
        let entries = t.entries(jq);
        count += entries.len() as u64;
        let slice = slice_of(slice_buf, next_rows, n_soc, lo, w);
        relax(row, nodes, entries, slice, knot, infs, prune);
    }
    let floor_value = || {
        // The row's value at the floor of the window, every arc, the full rule.
        let c = NodeCircuit::at(battery, floor_soc, nodes.floor_x);
        let top = nodes.top as f64;
        let mut best = f64::INFINITY;
        for (q, &knot) in knots.iter().enumerate() {
            let jq = j * t.n_q + q;
            if !t.next_ok[jq] {
                continue;
            }
            let (lo, w) = (t.next_lo[jq] as usize, t.next_w[jq]);
            for e in t.entries(jq) {
                let scale = e.dt_over_c * nodes.inv_step;
                let Some((x, p_eff)) =
                    arc_battery(&c, nodes.floor_x, top, scale, e.p_batt_w, e.p_floor_w)
                else {
                    continue;
                };
                let value = interp_rows_x(problem, next_rows, x, lo, w, knot);
                best = best.min(e.cost + e.cost_per_w * (p_eff - e.p_batt_w) + value);
            }
        }
        best
    };
    let (b, value) = finish_boundary(problem, least, row, floor_value);
    *bound = b;
    *knot_value = value;
    count * n_soc as u64
}

/// Runs the recursion for stages `k_end−1` down to `k_start` from `j_end` (the table at
/// k_end); calls `keep(k, table_k)` for each stage computed.
#[allow(clippy::too_many_arguments)]
fn backward_range(
    problem: &Problem,
    kernel: Kernel,
    prune: bool,
    cache: &mut TableCache<'_, '_>,
    k_start: usize,
    k_end: usize,
    j_end: &[f64],
    stats: &mut BackwardStats,
    mut keep: impl FnMut(usize, &[f64]),
) {
    let n_soc = problem.grid.soc.n;
    let n_v = problem.grid.speed_mps.len();
    let n_states = n_v * n_soc;
    let nodes = SocNodes::new(problem);
    let (floor_soc, top_soc) = problem.soc_window();
    let mut next = j_end.to_vec();
    let mut current = vec![f64::INFINITY; table_len(problem)];
    let mut scratch: Vec<Scratch> = (0..n_v).map(|_| Scratch::new(n_soc)).collect();
    let n_controls = problem.grid.n_controls() as u64;
    if stats.stage_wall_s.len() < k_end {
        stats.stage_wall_s.resize(k_end, 0.0);
    }
    for k in (k_start..k_end).rev() {
        let stage_started = Instant::now();
        let table = cache.get(k);
        let t = &*table;
        let (next_rows, next_bounds, next_knots) = split_table(problem, &next);
        let ctx = RowContext {
            problem,
            t,
            next_rows,
            next_bounds,
            next_knots,
            nodes: &nodes,
            floor_soc,
            top_soc,
            prune,
        };
        let (rows, rest) = current.split_at_mut(n_states);
        let (bounds, knots) = rest.split_at_mut(n_v);
        let inner: u64 = rows
            .par_chunks_mut(n_soc)
            .zip(bounds.par_iter_mut().zip(knots.par_iter_mut()))
            .zip(scratch.par_iter_mut())
            .enumerate()
            .map(|(j, ((row, (bound, knot_value)), scratch))| {
                let out = RowOut {
                    row,
                    bound,
                    knot_value,
                };
                kernel.stage_row(&ctx, j, out, scratch)
            })
            .sum();
        stats.inner_evaluations += inner;
        stats.grid_evaluations += n_states as u64 * n_controls;
        stats.stages += 1;
        stats.stage_wall_s[k] = stage_started.elapsed().as_secs_f32();
        keep(k, &current);
        std::mem::swap(&mut next, &mut current);
    }
    stats.distinct_conditions = stats.distinct_conditions.max(cache.tables.len());
}

/// The table the backward pass starts from.
fn terminal_start(problem: &Problem, terminal: &Terminal) -> Result<Vec<f64>, SolveError> {
    match terminal {
        Terminal::SocAtLeast(s) => Ok(terminal_table(problem, *s)),
        Terminal::CostToGo(j) => {
            if j.len() != table_len(problem) {
                return Err(SolveError::Settings(format!(
                    "terminal cost-to-go has {} values; this grid's tables have {} (n_speed·n_soc values, then n_speed boundaries)",
                    j.len(),
                    table_len(problem)
                )));
            }
            Ok(j.clone())
        }
    }
}

/// The backward pass of the whole course.
pub fn backward(
    problem: &Problem,
    terminal: Terminal,
    storage: Storage,
) -> Result<CostToGo, SolveError> {
    backward_with(problem, terminal, storage, Kernel::get())
}

/// [`backward`] on a given kernel (one of [`Kernel::available`]): all give the same tables.
pub fn backward_with(
    problem: &Problem,
    terminal: Terminal,
    storage: Storage,
    kernel: Kernel,
) -> Result<CostToGo, SolveError> {
    backward_pass(problem, terminal, storage, kernel, true)
}

/// [`backward_with`] without the bound that skips arcs which cannot improve a node (every arc
/// evaluated at every node): the reference the pruned pass must equal bit for bit.
#[cfg(test)]
pub(crate) fn backward_unpruned(
    problem: &Problem,
    terminal: Terminal,
    storage: Storage,
    kernel: Kernel,
) -> Result<CostToGo, SolveError> {
    backward_pass(problem, terminal, storage, kernel, false)
}

fn backward_pass(
    problem: &Problem,
    terminal: Terminal,
    storage: Storage,
    kernel: Kernel,
    prune: bool,
) -> Result<CostToGo, SolveError> {
    let started = Instant::now();
    let n = problem.course.n_stages();
    let model = stage_model(problem);
    let mut cache = TableCache {
        problem,
        model: &model,
        tables: HashMap::new(),
    };
    let mut stats = BackwardStats::default();
    let mut tables = HashMap::new();
    let start = terminal_start(problem, &terminal)?;
    tables.insert(n, start.clone());
    let n_states = problem.grid.n_states();
    // The backward pass runs from the end, so the first all-infinite table it meets is the
    // furthest stage from which nothing can reach the end: that is where the route is impossible.
    let mut dead_stage: Option<usize> = None;
    backward_range(
        problem,
        kernel,
        prune,
        &mut cache,
        0,
        n,
        &start,
        &mut stats,
        |k, jk| {
            if dead_stage.is_none() && jk[..n_states].iter().all(|v| *v == f64::INFINITY) {
                dead_stage = Some(k);
            }
            let keep = match storage {
                Storage::All => true,
                Storage::Checkpoints { every } => k % every.max(1) == 0,
            };
            if keep {
                tables.insert(k, jk.to_vec());
            }
        },
    );
    stats.wall_s = started.elapsed().as_secs_f64();
    if let Some(k) = dead_stage {
        return Err(SolveError::Infeasible(format!(
            "no state at {:.0} m (stage {k}) can reach the end of {} under the constraints \
             (speed limits and stops, acceleration bounds, motor and engine limits, SoC grid, terminal condition)",
            k as f64 * problem.course.ds_m,
            problem.course.name,
        )));
    }
    Ok(CostToGo {
        storage,
        terminal,
        tables,
        stats,
    })
}

/// One candidate control of the forward pass.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    total: f64,
    stage_cost: f64,
    accel_mps2: f64,
    engine_power_w: f64,
    transition: super::model::Transition,
    soc_next: f64,
}

/// Which of the feasible controls [`candidates`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// Only the best (the usual forward step).
    Best,
    /// All of them, best first: backing out of a dead end, or matching an imposed control.
    AllSorted,
}

/// Every feasible control from the continuous state (soc, v) at stage k with a finite value,
/// best first (ties: first control index); `keep` says whether all or only the best are kept.
#[allow(clippy::too_many_arguments)]
fn candidates(
    problem: &Problem,
    model: &StageModel<'_>,
    k: usize,
    soc: f64,
    v: f64,
    j_next: &[f64],
    out: &mut Vec<Candidate>,
    keep: Keep,
) {
    let battery = &problem.vehicle.battery;
    let grid = &problem.grid;
    let next_limit = problem.course.limit_mps[k + 1];
    let grade = problem.course.grade_rad[k];
    let circuit = NodeCircuit::at(battery, soc, f64::NAN);
    let top = problem.soc_window().1;
    out.clear();
    let slot = |q: usize| {
        let a = accel_of_slot(problem, model, q, v, next_limit);
        let v_ok = a
            .and_then(|a| model.next_speed_mps(v, a))
            .is_some_and(|vn| vn <= next_limit + 1e-9 && vn <= grid.speed_mps.last() + 1e-9);
        // What every engine power at this (v, a) shares, looked up once.
        let motion = a
            .filter(|_| v_ok)
            .and_then(|a| Some((a, model.motion(v, a, grade).ok()?)));
        grid.engine_power_w.iter().filter_map(move |&power| {
            let (a, motion) = motion.as_ref()?;
            let tr = model.transition_from(motion, power).ok()?;
            candidate(problem, model, &circuit, soc, top, j_next, *a, power, tr)
        })
    };
    // A pass called from inside the pool runs beside others (a job's passes, one per region or
    // chain, `campaign::exec`): a stage's few hundred controls are too little work to share
    // with a thread that has its own, so they stay on this one. A lone pass (`solve`, `bench
    // dp`) spreads them over the pool. The candidates come out in the same order either way.
    let slots = 0..=grid.accel_mps2.len();
    if rayon::current_thread_index().is_some() {
        out.extend(slots.flat_map(slot));
    } else {
        out.par_extend(slots.into_par_iter().flat_map_iter(slot));
    }
    if keep == Keep::AllSorted {
        // Stable: equal totals keep the control order.
        out.sort_by(|x, y| x.total.total_cmp(&y.total));
    } else if let Some(best) = (0..out.len()).min_by(|&x, &y| out[x].total.total_cmp(&out[y].total))
    {
        // Only the best is needed unless the pass is backing out of a dead end: the first of
        // equal totals, as the stable sort would give.
        out.swap(0, best);
        out.truncate(1);
    }
}

/// One control from the continuous state: the battery rule of [`arc_battery`] (regeneration
/// the battery may not take goes to the friction brake), the stage cost, and the interpolated
/// cost-to-go of the next state; None when infeasible or of infinite value.
#[expect(
    clippy::too_many_arguments,
    reason = "the state, the control and its transition"
)]
#[inline]
fn candidate(
    problem: &Problem,
    model: &StageModel<'_>,
    circuit: &NodeCircuit,
    soc: f64,
    top: f64,
    j_next: &[f64],
    accel_mps2: f64,
    engine_power_w: f64,
    tr: super::model::Transition,
) -> Option<Candidate> {
    let dt_over_c = tr.dt_s / problem.vehicle.battery.capacity_c;
    let (soc_next, p_eff) = arc_battery(circuit, soc, top, dt_over_c, tr.p_batt_w, tr.p_floor_w)?;
    let mut transition = tr;
    if p_eff != tr.p_batt_w {
        transition = model.with_battery_power(&tr, p_eff);
        transition.p_batt_w = p_eff;
    }
    let value = interp_table(problem, j_next, soc_next, tr.next_speed_mps);
    let stage_cost = problem.stage_cost(tr.fuel_gps, p_eff, tr.dt_s);
    let total = stage_cost + value;
    (total < f64::INFINITY).then_some(Candidate {
        total,
        stage_cost,
        accel_mps2,
        engine_power_w,
        transition,
        soc_next,
    })
}

/// Golden-section steps of the forward pass's engine-power refinement (the bracket shrinks to
/// 0.618^40 ≈ 4e-9 of a grid step).
const REFINE_STEPS: usize = 40;

/// The best grid control refined at the continuous state: with the engine on, the engine power
/// between the neighbouring grid powers that minimises stage cost + interpolated cost-to-go
/// (golden section on the same objective the grid control minimised; kept only if better). The
/// stage model takes any power on the optimal operating line, so this is the same problem with
/// a finer control, not an approximation; it lowers the forward cost by what the 7 kW grid
/// step of P_ICE costs.
fn refine(
    problem: &Problem,
    model: &StageModel<'_>,
    k: usize,
    soc: f64,
    v: f64,
    j_next: &[f64],
    best: Candidate,
) -> Candidate {
    if best.engine_power_w <= 0.0 {
        return best;
    }
    let powers = &problem.grid.engine_power_w;
    let Some(i) = powers.iter().position(|&p| p == best.engine_power_w) else {
        return best;
    };
    let lo = if i > 1 {
        powers[i - 1]
    } else {
        0.5 * powers[i]
    };
    let hi = powers.get(i + 1).copied().unwrap_or(powers[i]);
    let circuit = NodeCircuit::at(&problem.vehicle.battery, soc, f64::NAN);
    let top = problem.soc_window().1;
    let grade = problem.course.grade_rad[k];
    let a = best.accel_mps2;
    let Ok(motion) = model.motion(v, a, grade) else {
        return best;
    };
    let eval = |p: f64| {
        model
            .transition_from(&motion, p)
            .ok()
            .and_then(|tr| candidate(problem, model, &circuit, soc, top, j_next, a, p, tr))
    };
    let total = |c: &Option<Candidate>| c.as_ref().map_or(f64::INFINITY, |c| c.total);
    // The cheapest candidate evaluated anywhere, the grid's own included.
    let mut found = best;
    crate::search::golden_section(lo, hi, REFINE_STEPS, eval, total, |cand| {
        if let Some(cand) = cand {
            if cand.total < found.total {
                found = *cand;
            }
        }
    });
    found
}

/// Most dead ends the forward pass backs out of before giving up.
const MAX_BACKTRACKS: usize = 100_000;

/// Forward reconstruction from (SoC0, v = 0): at each stage, the grid control (plus the exact
/// stop) minimising stage cost + interpolated cost-to-go at the actual continuous state.
///
/// The cost-to-go is known on the speed nodes; between them a continuous state can, rarely, turn
/// out to have no feasible continuation although the nodes around it do. The pass then backs up
/// one stage and takes the next-best control there (depth-first, at most `MAX_BACKTRACKS`
/// times), so that the trajectory it returns obeys the exact continuous dynamics and every
/// constraint. The count is reported.
pub fn forward(problem: &Problem, ctg: &CostToGo, soc0: f64) -> Result<Trajectory, SolveError> {
    forward_from(problem, ctg, 0, (soc0, 0.0), &[])
}

/// A control (acceleration, engine power) imposed on a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    pub accel_mps2: f64,
    pub engine_power_w: f64,
}

/// The forward pass from state (soc, v) at stage `k0`, applying `prefix` on the first stages and
/// the optimal policy after them (a rollout). `forward` is `forward_from(.., 0, (soc0, 0), &[])`.
/// Stage k0's cost-to-go table must be stored (always true for `Storage::All` and for k0 = 0).
pub fn forward_from(
    problem: &Problem,
    ctg: &CostToGo,
    k0: usize,
    state: (f64, f64),
    prefix: &[Control],
) -> Result<Trajectory, SolveError> {
    let started = Instant::now();
    let n = problem.course.n_stages();
    let (soc0, v0) = state;
    if k0 >= n || k0 + prefix.len() > n {
        return Err(SolveError::Settings(format!(
            "rollout from stage {k0} with {} imposed controls exceeds the {n} stages",
            prefix.len()
        )));
    }
    let model = stage_model(problem);
    let Some(j0) = ctg.table(k0) else {
        return Err(SolveError::Settings(format!(
            "stage {k0}'s cost-to-go is not stored (use Storage::All for rollouts)"
        )));
    };
    let backward_value = interp_table(problem, j0, soc0, v0);
    if backward_value == f64::INFINITY && prefix.is_empty() {
        let lowest = j0[problem.grid.n_states()];
        return Err(SolveError::Infeasible(if lowest.is_finite() {
            format!("no feasible trajectory of {} from SoC0 = {soc0}: the least initial SoC from which one exists is {lowest:.5}", problem.course.name)
        } else {
            format!(
                "no feasible trajectory of {} from any initial SoC",
                problem.course.name
            )
        }));
    }
    // Segment buffer for checkpointed storage: the tables of the current segment.
    let mut segment: HashMap<usize, Vec<f64>> = HashMap::new();
    let mut cache = TableCache {
        problem,
        model: &model,
        tables: HashMap::new(),
    };
    let mut recompute_stats = BackwardStats::default();
    let mut next_table = |k: usize, segment: &mut HashMap<usize, Vec<f64>>| {
        if ctg.table(k + 1).is_some() {
            return;
        }
        if !segment.contains_key(&(k + 1)) {
            let Storage::Checkpoints { every } = ctg.storage else {
                unreachable!("Storage::All keeps every table")
            };
            let end = (((k + 1) / every + 1) * every).min(n);
            segment.clear();
            let j_end = ctg
                .table(end)
                .expect("checkpoints and the terminal table are stored")
                .to_vec();
            backward_range(
                problem,
                Kernel::get(),
                true,
                &mut cache,
                k + 1,
                end,
                &j_end,
                &mut recompute_stats,
                |kk, jk| {
                    segment.insert(kk, jk.to_vec());
                },
            );
        }
    };

    // The path: per stage, the state and the rank of the candidate taken.
    let mut states: Vec<(f64, f64)> = Vec::with_capacity(n + 1);
    let mut ranks: Vec<usize> = Vec::with_capacity(n);
    let mut chosen: Vec<Candidate> = Vec::with_capacity(n);
    let mut buf = Vec::new();
    let mut backtracks = 0usize;
    states.push((soc0, v0));
    let mut k = k0;
    let mut rank = 0;
    while k < n {
        let (soc, v) = states[k - k0];
        next_table(k, &mut segment);
        let table = ctg
            .table(k + 1)
            .or_else(|| segment.get(&(k + 1)).map(Vec::as_slice))
            .expect("stored or recomputed");
        let forced = prefix.get(k - k0);
        candidates(
            problem,
            &model,
            k,
            soc,
            v,
            table,
            &mut buf,
            if rank > 0 || forced.is_some() {
                Keep::AllSorted
            } else {
                Keep::Best
            },
        );
        if let Some(forced) = forced {
            // Imposed control: keep only that candidate (no backtracking into the prefix).
            buf.retain(|c| {
                c.accel_mps2 == forced.accel_mps2 && c.engine_power_w == forced.engine_power_w
            });
            if buf.is_empty() {
                return Err(SolveError::Infeasible(format!(
                    "imposed control a = {} m/s², P_ICE = {} W is infeasible at stage {k} from SoC {soc:.5}, v {v:.3} m/s",
                    forced.accel_mps2, forced.engine_power_w
                )));
            }
        }
        if rank == 0 && forced.is_none() && !buf.is_empty() {
            buf[0] = refine(problem, &model, k, soc, v, table, buf[0]);
        }
        if let Some(c) = buf.get(rank) {
            chosen.push(*c);
            ranks.push(rank);
            states.push((c.soc_next, c.transition.next_speed_mps));
            k += 1;
            rank = 0;
            continue;
        }
        // Dead end at stage k: back out to stage k − 1 and take its next candidate.
        backtracks += 1;
        if k <= k0 + prefix.len() || backtracks > MAX_BACKTRACKS {
            return Err(SolveError::Infeasible(format!(
                "forward pass: no feasible continuation at {:.0} m (stage {k}) from SoC {soc:.5}, v {v:.3} m/s after {backtracks} backtracks",
                k as f64 * problem.course.ds_m
            )));
        }
        k -= 1;
        states.truncate(k - k0 + 1);
        chosen.truncate(k - k0);
        rank = ranks.pop().expect("a rank per taken stage") + 1;
    }
    let mut points = Vec::with_capacity(n + 1);
    let mut total_cost = 0.0;
    for (idx, c) in chosen.iter().enumerate() {
        let (soc, v) = states[idx];
        points.push(super::model::trajectory_point(
            (k0 + idx) as f64 * problem.course.ds_m,
            soc,
            v,
            c.accel_mps2,
            c.engine_power_w,
            &c.transition,
            c.stage_cost,
        ));
        total_cost += c.stage_cost;
    }
    let (soc, v) = states[n - k0];
    points.push(TrajectoryPoint::terminal(problem.course.length_m(), soc, v));
    Ok(Trajectory {
        points,
        cost: total_cost,
        backward_value,
        forward_wall_s: started.elapsed().as_secs_f64(),
        recomputed_stages: recompute_stats.stages,
        backtracks,
    })
}
