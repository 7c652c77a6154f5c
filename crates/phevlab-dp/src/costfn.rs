//! The cost-to-go as a function of SoC along one speed row, and the boundary-line rule that keeps
//! infeasible neighbours from biasing it.
//!
//! A stored table holds, per speed node j, the values J at the SoC nodes and a *knot*: the
//! feasibility boundary b_j (the least SoC from which the end can be reached, propagated exactly
//! backwards through the battery dynamics) with the cost-to-go J_b there. Along the row, J is
//! infinite below b_j, linear between (b_j, J_b) and the first finite node above it, and linear
//! between finite nodes — the boundary-line method of dpm.m, here per speed row. No penalty value
//! ever enters an interpolation. Across speed, the slice between rows lo and lo+1 at weight w is
//! feasible where both are: its boundary is max(b_lo, b_hi), its knot value the weighted sum of
//! the two rows at that SoC, its nodes the weighted sums of finite node pairs.
//!
//! Table layout (`table_len`): `n_v·n_soc` values (SoC contiguous per speed node), then `n_v`
//! boundaries (SoC), then `n_v` knot values.
//!
//! SoC coordinates here are fractional grid indices x = (SoC − SoC_min)/ΔSoC.

use super::circuit::{arc_battery, NodeCircuit};
use super::problem::Problem;
use super::table::SNAP;
use crate::vehicle::battery::Battery;

/// Tolerance of the boundary test in grid-index units (1e-12 in SoC on the thesis grid is 8e-11).
pub(crate) const BOUNDARY_TOLERANCE_INDEX: f64 = 1e-10;

/// A row's or slice's feasibility boundary (fractional index) and the value there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Knot {
    pub x: f64,
    pub value: f64,
}

impl Knot {
    pub const INFEASIBLE: Knot = Knot {
        x: f64::INFINITY,
        value: f64::INFINITY,
    };
}

#[inline]
pub(crate) fn table_len(problem: &Problem) -> usize {
    problem.grid.n_states() + 2 * problem.grid.speed_mps.len()
}

/// Splits a table into (values, boundaries as SoC, knot values).
#[inline]
pub(crate) fn split_table<'t>(
    problem: &Problem,
    table: &'t [f64],
) -> (&'t [f64], &'t [f64], &'t [f64]) {
    let n_states = problem.grid.n_states();
    let n_v = problem.grid.speed_mps.len();
    let (rows, rest) = table.split_at(n_states);
    let (bounds, knots) = rest.split_at(n_v);
    (rows, bounds, knots)
}

/// SoC → fractional grid index.
#[inline]
pub(crate) fn soc_to_x(problem: &Problem, soc: f64) -> f64 {
    (soc - problem.grid.soc.min) * (1.0 / problem.grid.soc.step)
}

/// J_N for the terminal rule of Eq. (3.6): 0 at rest with SoC ≥ SoC_T within the window,
/// infinite elsewhere, with the knot (max(SoC_T, floor), 0) on the rest row so that
/// SoC_N ≥ SoC_T is checked exactly.
pub(crate) fn terminal_table(problem: &Problem, soc_terminal: f64) -> Vec<f64> {
    let g = &problem.grid.soc;
    let n_v = problem.grid.speed_mps.len();
    let (floor, top) = problem.soc_window();
    let least = soc_terminal.max(floor);
    let mut t = vec![f64::INFINITY; table_len(problem)];
    for (i, value) in t.iter_mut().enumerate().take(g.n) {
        if g.value(i) >= least - 1e-12 && g.value(i) <= top + 1e-12 {
            *value = 0.0;
        }
    }
    t[g.n * n_v] = least;
    t[g.n * n_v + n_v] = 0.0;
    t
}

/// The 1-D function (nodes + knot) at fractional index x: see the module docs.
#[inline(always)]
pub(crate) fn interp_slice(slice: &[f64], x: f64, knot: Knot) -> f64 {
    if x < knot.x - BOUNDARY_TOLERANCE_INDEX {
        return f64::INFINITY;
    }
    let n = slice.len();
    let i0 = x as usize;
    let w = x - i0 as f64;
    let a = slice[i0];
    if i0 + 1 >= n {
        return if a != f64::INFINITY {
            a
        } else {
            at_knot(x, knot)
        };
    }
    let b = slice[i0 + 1];
    match (a != f64::INFINITY, b != f64::INFINITY) {
        (true, true) => a + w * (b - a),
        (true, false) if w < SNAP => a,
        (false, true) if w > 1.0 - SNAP => b,
        (false, true) => {
            // The boundary cell: the line from the knot to the first finite node.
            let span = (i0 + 1) as f64 - knot.x;
            if span <= SNAP {
                b
            } else {
                knot.value + (x - knot.x).max(0.0) / span * (b - knot.value)
            }
        }
        (false, false) => at_knot(x, knot),
        _ => f64::INFINITY,
    }
}

/// A query within tolerance of a knot that has no finite node above it in reach.
#[inline]
fn at_knot(x: f64, knot: Knot) -> f64 {
    if (x - knot.x).abs() <= BOUNDARY_TOLERANCE_INDEX.max(SNAP) {
        knot.value
    } else {
        f64::INFINITY
    }
}

/// Combines two speed rows into the slice at weight w of the upper row: nodal weighted sums,
/// infinite where either row is.
#[inline]
pub(crate) fn combine_rows(out: &mut [f64], lo: &[f64], hi: &[f64], w: f64) {
    for ((o, &a), &b) in out.iter_mut().zip(lo).zip(hi) {
        *o = if a == f64::INFINITY || b == f64::INFINITY {
            f64::INFINITY
        } else {
            a + w * (b - a)
        };
    }
}

/// The knot of the slice between rows lo and lo+1 at weight w (w = 0: row lo's own knot).
#[inline]
pub(crate) fn slice_knot(
    problem: &Problem,
    rows: &[f64],
    bounds: &[f64],
    knots: &[f64],
    lo: usize,
    w: f64,
) -> Knot {
    let n = problem.grid.soc.n;
    let own = |j: usize| Knot {
        x: soc_to_x(problem, bounds[j]),
        value: knots[j],
    };
    if w == 0.0 {
        return own(lo);
    }
    let (k_lo, k_hi) = (own(lo), own(lo + 1));
    if k_lo.x == f64::INFINITY || k_hi.x == f64::INFINITY {
        return Knot::INFEASIBLE;
    }
    let x = k_lo.x.max(k_hi.x);
    let f_lo = interp_slice(&rows[lo * n..(lo + 1) * n], x.min((n - 1) as f64), k_lo);
    let f_hi = interp_slice(
        &rows[(lo + 1) * n..(lo + 2) * n],
        x.min((n - 1) as f64),
        k_hi,
    );
    if f_lo == f64::INFINITY || f_hi == f64::INFINITY {
        return Knot::INFEASIBLE;
    }
    Knot {
        x,
        value: f_lo + w * (f_hi - f_lo),
    }
}

/// One arc as the boundary search sees it (see `table::Entry`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct BoundaryArc {
    pub cost: f64,
    pub p_batt_w: f64,
    pub p_floor_w: f64,
    pub dt_over_c: f64,
    pub cost_per_w: f64,
}

/// The least SoC from which one of `arcs` lands exactly on the next slice's boundary
/// `soc_boundary`, with that arc's stage cost: SoC = B + I(SoC)·dt/C_nom, with the battery rule
/// of `circuit::arc_battery` (regeneration the battery may not take is cut), solved by one
/// fixed-point step from I at B (a second step changes it by under 1e-9 SoC).
/// Returns (SoC, stage cost of the arc), or None.
pub(crate) fn arcs_boundary(
    battery: &Battery,
    soc_boundary: f64,
    soc_top: f64,
    arcs: impl Iterator<Item = BoundaryArc>,
) -> Option<(f64, f64)> {
    if soc_boundary == f64::INFINITY {
        return None;
    }
    // The current an arc draws from `soc` under the battery rule, and the power taken.
    let current_at = |c: &NodeCircuit, soc: f64, a: &BoundaryArc| {
        arc_battery(c, soc, soc_top, a.dt_over_c, a.p_batt_w, a.p_floor_w)
            .map(|(next, p_eff)| ((soc - next) / a.dt_over_c, p_eff))
    };
    let at_b = NodeCircuit::at(battery, soc_boundary, f64::NAN);
    let mut best: Option<(f64, f64, BoundaryArc)> = None;
    for a in arcs {
        let Some((i, p_eff)) = current_at(&at_b, soc_boundary, &a) else {
            continue;
        };
        let s = soc_boundary + i * a.dt_over_c;
        let cost = a.cost + a.cost_per_w * (p_eff - a.p_batt_w);
        if best.is_none_or(|b| s < b.0 || (s == b.0 && cost < b.1)) {
            best = Some((s, cost, a));
        }
    }
    let (s, _, a) = best?;
    let (i, p_eff) = current_at(&NodeCircuit::at(battery, s, f64::NAN), s, &a)?;
    Some((
        soc_boundary + i * a.dt_over_c,
        a.cost + a.cost_per_w * (p_eff - a.p_batt_w),
    ))
}

/// Folds a candidate row boundary (SoC, value) into the running least one.
#[inline]
pub(crate) fn fold_boundary(best: &mut Option<(f64, f64)>, candidate: Option<(f64, f64)>) {
    if let Some(c) = candidate {
        if best.is_none_or(|b| c.0 < b.0 || (c.0 == b.0 && c.1 < b.1)) {
            *best = Some(c);
        }
    }
}

/// The row's stored boundary and knot value from its least boundary: above the window's top,
/// infeasible; at or below the window's floor (SoC_min, Eq. 3.6), the floor with the row's value
/// there (`floor_value`, every arc evaluated at the floor), or, where that is infinite, the first
/// finite node, so that a knot is finite whenever its boundary is (the invariant
/// [`interp_slice`] relies on) and never lies below the floor.
pub(crate) fn finish_boundary(
    problem: &Problem,
    best: Option<(f64, f64)>,
    row: &[f64],
    floor_value: impl FnOnce() -> f64,
) -> (f64, f64) {
    let g = &problem.grid.soc;
    let (floor, top) = problem.soc_window();
    let first_finite = || {
        row.iter()
            .position(|v| *v != f64::INFINITY)
            .map_or((f64::INFINITY, f64::INFINITY), |i| (g.value(i), row[i]))
    };
    match best {
        None => (f64::INFINITY, f64::INFINITY),
        Some((b, _)) if b > top + 1e-12 => (f64::INFINITY, f64::INFINITY),
        Some((b, _)) if b <= floor + 1e-12 => {
            let v = floor_value();
            if v < f64::INFINITY {
                (floor, v)
            } else {
                first_finite()
            }
        }
        Some((b, v)) if v == f64::INFINITY || v.is_nan() => {
            let (fb, fv) = first_finite();
            if fb >= b {
                (fb, fv)
            } else {
                (f64::INFINITY, f64::INFINITY)
            }
        }
        Some(bv) => bv,
    }
}

/// Bilinear interpolation of a stored table at (soc, v) under the boundary rule, with the same
/// arithmetic as the backward pass (combine speed rows, then SoC); infinite outside the grid.
pub(crate) fn interp_table(problem: &Problem, table: &[f64], soc: f64, v: f64) -> f64 {
    let x = soc_to_x(problem, soc);
    if v > problem.grid.speed_mps.last() + 1e-9 || v < 0.0 {
        return f64::INFINITY;
    }
    let (lo, w) = super::table::locate_speed(problem, v);
    interp_table_x(problem, table, x, lo, w)
}

/// [`interp_table`] at fractional SoC index x and located speed (lower row, weight).
pub(crate) fn interp_table_x(problem: &Problem, table: &[f64], x: f64, lo: usize, w: f64) -> f64 {
    let g = &problem.grid.soc;
    let n = g.n;
    let top = (n - 1) as f64;
    if !(x >= -SNAP && x <= top + SNAP) {
        return f64::INFINITY;
    }
    let (rows, bounds, knots) = split_table(problem, table);
    let knot = slice_knot(problem, rows, bounds, knots, lo, w);
    interp_rows_x(problem, rows, x, lo, w, knot)
}

/// [`interp_table_x`] on a table's rows with the slice's knot already known (the backward
/// pass's floor value computes each knot once per control, not once per arc).
#[inline]
pub(crate) fn interp_rows_x(
    problem: &Problem,
    rows: &[f64],
    x: f64,
    lo: usize,
    w: f64,
    knot: Knot,
) -> f64 {
    let n = problem.grid.soc.n;
    let top = (n - 1) as f64;
    if !(x >= -SNAP && x <= top + SNAP) {
        return f64::INFINITY;
    }
    let x = x.clamp(0.0, top);
    let row = |j: usize| &rows[j * n..(j + 1) * n];
    if w == 0.0 {
        return interp_slice(row(lo), x, knot);
    }
    // Only the slice values around x are needed (three, so that nothing differs from the full slice).
    let i0 = x as usize;
    let shift = i0 as f64;
    // Below the knot the slice is infinite: `interp_slice`'s first test, in its own arithmetic,
    // before the rows are combined (most discharging arcs from the window's floor land there).
    if x - shift < (knot.x - shift) - BOUNDARY_TOLERANCE_INDEX {
        return f64::INFINITY;
    }
    let len = (n - i0).min(3);
    let mut local = [f64::INFINITY; 3];
    combine_rows(
        &mut local[..len],
        &row(lo)[i0..i0 + len],
        &row(lo + 1)[i0..i0 + len],
        w,
    );
    interp_slice(
        &local[..len],
        x - shift,
        Knot {
            x: knot.x - shift,
            value: knot.value,
        },
    )
}
