//! The stage kernel: one speed row of one backward stage — every feasible arc of the row's
//! transition table relaxed over the row's SoC nodes, eight lanes at a time where the arc's
//! shift stays within one cell (the chunk skip test leaves out chunks no node of which can
//! improve), the full scalar rule elsewhere — dispatched to the instruction set the CPU reports
//! (`Kernel`). Every kernel gives the same tables bit for bit.

use super::costfn::{
    arcs_boundary, combine_rows, finish_boundary, fold_boundary, interp_rows_x, interp_slice,
    slice_knot, BoundaryArc, Knot, BOUNDARY_TOLERANCE_INDEX,
};
use super::problem::Problem;
use super::table::{Entry, StageTable, SNAP};

use super::circuit::{arc_battery, NodeCircuit, SocNodes};

/// The inner loop: relaxes one speed node's SoC row with the feasible arcs of one (j, q).
///
/// SoC is handled in grid-index units: the next state's fractional index is
/// x = i − I·dt/(C_nom·ΔSoC). Only the window's nodes (`first..=top`) are relaxed; the rest stay
/// infinite. `infs` is a buffer for the slice's infinite nodes, listed once here for every arc.
#[inline(always)]
pub(crate) fn relax(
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
pub(crate) const LANES: usize = 8;

/// Relative slack of [`relax_chunk`]'s skip test: far above the interpolation's rounding
/// (a few ulps, 1e-15 relative), far below any difference between arcs that matters.
pub(crate) const BOUND_MARGIN: f64 = 1e-12;
/// How far [`ArcConsts`]'s weight interval is widened, in cells: far above the rounding of a
/// node's current times di (1e-15 relative of a shift under one cell).
pub(crate) const WEIGHT_MARGIN: f64 = 1e-9;

/// What one arc's vectorised relaxation needs besides the nodes (see [`relax_nodes`]).
pub(crate) struct ArcConsts {
    pub(crate) p: f64,
    pub(crate) di: f64,
    pub(crate) x_low: f64,
    pub(crate) x_high: f64,
    pub(crate) cell_offset: f64,
    pub(crate) cost: f64,
    /// Bounds on the interpolation weight any node's landing takes in its cell, from the row's
    /// current bounds: w = cell_offset − I·di with I in [i_lo, i_hi], widened by WEIGHT_MARGIN.
    pub(crate) w_lo: f64,
    pub(crate) w_hi: f64,
    pub(crate) prune: bool,
}

/// The per-node inputs of [`relax_nodes`]'s vector loop, each cut to the same nodes.
pub(crate) struct NodeInputs<'a> {
    pub(crate) voc: &'a [f64],
    pub(crate) voc2: &'a [f64],
    pub(crate) r0x4: &'a [f64],
    pub(crate) inv_2r0: &'a [f64],
    pub(crate) i_max: &'a [f64],
    pub(crate) i_min: &'a [f64],
    pub(crate) index: &'a [f64],
    pub(crate) lows: &'a [f64],
    pub(crate) highs: &'a [f64],
}

/// Nodes k0..k0+N of one arc's vectorised relaxation: node k's arc lands in cell
/// [i − m − 1, i − m]; the update is kept only where the arc is feasible and cheaper. Infinite or
/// NaN totals (an infinite neighbour, which the scalar pass handles) never compare below `best`,
/// which is never NaN. Fixed-size arrays, so the loop has no bounds checks and vectorises.
#[inline(always)]
pub(crate) fn relax_chunk<const N: usize>(
    a: &ArcConsts,
    n: &NodeInputs<'_>,
    k0: usize,
    best: &mut [f64],
) {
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
pub(crate) fn relax_nodes(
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
pub(crate) fn relax_node_scalar(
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

/// The 1-D slice of the next cost-to-go between speed rows lo and lo+1 at weight w: row lo
/// itself when w = 0, else combined into `buf`.
#[inline]
pub(crate) fn slice_of<'a>(
    buf: &'a mut [f64],
    rows: &'a [f64],
    n_soc: usize,
    lo: usize,
    w: f64,
) -> &'a [f64] {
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
pub(crate) struct RowContext<'a> {
    pub(crate) problem: &'a Problem,
    pub(crate) t: &'a StageTable,
    pub(crate) next_rows: &'a [f64],
    pub(crate) next_bounds: &'a [f64],
    pub(crate) next_knots: &'a [f64],
    pub(crate) nodes: &'a SocNodes,
    pub(crate) floor_soc: f64,
    pub(crate) top_soc: f64,
    /// Whether arcs that cannot improve a chunk of nodes are skipped (see [`relax_chunk`]).
    pub(crate) prune: bool,
}

/// What one speed row of a stage writes: its SoC row, its feasibility boundary and the value
/// at the boundary.
pub(crate) struct RowOut<'a> {
    pub(crate) row: &'a mut [f64],
    pub(crate) bound: &'a mut f64,
    pub(crate) knot_value: &'a mut f64,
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
    pub(crate) fn stage_row(
        self,
        ctx: &RowContext<'_>,
        j: usize,
        out: RowOut<'_>,
        s: &mut Scratch,
    ) -> u64 {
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
pub(crate) fn stage_row_avx2(
    ctx: &RowContext<'_>,
    j: usize,
    out: RowOut<'_>,
    s: &mut Scratch,
) -> u64 {
    stage_row(ctx, j, out, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) fn stage_row_avx512(
    ctx: &RowContext<'_>,
    j: usize,
    out: RowOut<'_>,
    s: &mut Scratch,
) -> u64 {
    stage_row(ctx, j, out, s)
}

/// One speed row j of one stage: its feasibility boundary and knot, then every arc relaxed into
/// its SoC row. Returns the inner evaluations (arcs × SoC nodes).
#[inline(always)]
pub(crate) fn stage_row(
    ctx: &RowContext<'_>,
    j: usize,
    out: RowOut<'_>,
    scratch: &mut Scratch,
) -> u64 {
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
