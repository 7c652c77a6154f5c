//! The fast solver: backward recursion over stages with interpolated cost-to-go, rayon over the
//! speed nodes of a stage, and forward reconstruction at the continuous state.
//!
//! Guarantees:
//! - Exactness: it computes the same cost-to-go as the naive reference solver
//!   ([`super::naive`]) — the speed-ups are algebraic (split model, pruned arcs, a 1-D slice of
//!   the cost-to-go per (v, a)), never a coarser problem.
//! - Infeasible neighbours never bias the optimum. No large-penalty number ever enters an
//!   interpolation. Each stored table carries, per speed node, the feasibility boundary b[j]: the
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
//! n_speed boundaries (see [`table_len`]).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use super::model::StageModel;
use super::problem::Problem;
use super::table::{accel_of_slot, locate_speed, Condition, Entry, StageTable, SNAP};
use super::{SolveError, Trajectory, TrajectoryPoint};
use crate::vehicle::battery::{current_from, Battery};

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
    pub min: f64,
    pub inv_step: f64,
}

impl SocNodes {
    pub fn new(problem: &Problem) -> SocNodes {
        let b = &problem.vehicle.battery;
        let g = &problem.grid.soc;
        let soc: Vec<f64> = (0..g.n).map(|i| g.value(i)).collect();
        let voc: Vec<f64> = soc.iter().map(|&s| b.voc_v(s)).collect();
        let r0: Vec<f64> = soc.iter().map(|&s| b.r0_ohm(s)).collect();
        SocNodes {
            voc2: voc.iter().map(|v| v * v).collect(),
            r0x4: r0.iter().map(|r| 4.0 * r).collect(),
            inv_2r0: r0.iter().map(|r| 1.0 / (2.0 * r)).collect(),
            i_max: voc.iter().zip(&r0).map(|(v, r)| b.max_discharge_current_a.min((v - b.v_min) / r)).collect(),
            i_min: voc.iter().zip(&r0).map(|(v, r)| (-b.max_charge_current_a).max((v - b.v_max) / r)).collect(),
            voc,
            soc,
            min: g.min,
            inv_step: 1.0 / g.step,
        }
    }

    /// SoC_{k+1} from node i under battery power p over dt (Eqs. 2.2-2.3), or None when the
    /// circuit cannot deliver it or a current limit is exceeded.
    #[inline(always)]
    pub fn next_soc(&self, i: usize, p_batt_w: f64, dt_over_c: f64) -> Option<f64> {
        let disc = self.voc2[i] - self.r0x4[i] * p_batt_w;
        if disc < 0.0 {
            return None;
        }
        let current = (self.voc[i] - disc.sqrt()) * self.inv_2r0[i];
        if current > self.i_max[i] || current < self.i_min[i] {
            return None;
        }
        Some(self.soc[i] - current * dt_over_c)
    }
}

/// Layout of a stored cost-to-go table: `n_v·n_soc` values J (SoC contiguous per speed node)
/// followed by `n_v` feasibility boundaries b[j] — the least SoC from which the end can be reached
/// at speed node j (infinite when none can).
#[inline]
pub(crate) fn table_len(problem: &Problem) -> usize {
    problem.grid.n_states() + problem.grid.speed_mps.len()
}

/// J_N for the terminal rule of Eq. (3.6): 0 at rest with SoC ≥ SoC_T, infinite elsewhere, with
/// boundary SoC_T on the rest row so that SoC_N ≥ SoC_T is checked exactly, not interpolated.
pub(crate) fn terminal_table(problem: &Problem, soc_terminal: f64) -> Vec<f64> {
    let g = &problem.grid.soc;
    let n_v = problem.grid.speed_mps.len();
    let mut t = vec![f64::INFINITY; table_len(problem)];
    for i in 0..g.n {
        if g.value(i) >= soc_terminal - 1e-12 {
            t[i] = 0.0;
        }
    }
    t[n_v * g.n] = soc_terminal;
    t
}

/// The boundary of the 1-D slice between speed rows lo and lo + 1 at weight w.
#[inline(always)]
pub(crate) fn slice_boundary(bounds: &[f64], lo: usize, w: f64) -> f64 {
    if w == 0.0 {
        bounds[lo]
    } else {
        bounds[lo].max(bounds[lo + 1])
    }
}

/// The slice's value at SoC `soc` (fractional index x ∈ [0, n−1]) given its feasibility
/// boundary: infinite below the boundary; between finite nodes linear; in the cell that holds the
/// boundary, the line through the two nearest finite nodes extended down to it (never a penalty
/// value); infinite where a node with non-zero weight (beyond [`SNAP`]) is infinite otherwise.
#[inline(always)]
pub(crate) fn interp_slice(slice: &[f64], x: f64, soc: f64, boundary: f64) -> f64 {
    if soc < boundary - 1e-12 {
        return f64::INFINITY;
    }
    let n = slice.len();
    let i0 = x as usize;
    let w = x - i0 as f64;
    let a = slice[i0];
    if i0 + 1 >= n {
        return a;
    }
    let b = slice[i0 + 1];
    match (a != f64::INFINITY, b != f64::INFINITY) {
        (true, true) => a + w * (b - a),
        (true, false) if w < SNAP => a,
        (false, true) if w > 1.0 - SNAP => b,
        (false, true) => {
            // Boundary cell: extend the feasible side's line down to the boundary.
            let c = if i0 + 2 < n { slice[i0 + 2] } else { f64::INFINITY };
            if c == f64::INFINITY {
                b
            } else {
                b + (w - 1.0) * (c - b)
            }
        }
        _ => f64::INFINITY,
    }
}

/// Combines two speed rows of a cost-to-go into the 1-D SoC slice at weight w of the upper row.
#[inline]
pub(crate) fn combine_rows(out: &mut [f64], lo: &[f64], hi: &[f64], w: f64) {
    for ((o, &a), &b) in out.iter_mut().zip(lo).zip(hi) {
        *o = if a == f64::INFINITY || b == f64::INFINITY { f64::INFINITY } else { a + w * (b - a) };
    }
}

/// The least SoC at this stage from which one of `arcs` (battery power, dt/C_nom) lands at or
/// above `boundary` at the next stage: SoC = B + I(SoC)·dt/C_nom solved by one fixed-point step
/// from I at B (the correction of a second step is below 1e-9 SoC).
pub(crate) fn arcs_boundary(battery: &Battery, boundary: f64, arcs: impl Iterator<Item = (f64, f64)>) -> f64 {
    if boundary == f64::INFINITY {
        return f64::INFINITY;
    }
    let (voc, r0) = (battery.voc_v(boundary), battery.r0_ohm(boundary));
    let i_max = battery.max_discharge_current_a.min((voc - battery.v_min) / r0);
    let i_min = (-battery.max_charge_current_a).max((voc - battery.v_max) / r0);
    let mut best: Option<(f64, f64, f64)> = None;
    for (p_batt_w, dt_over_c) in arcs {
        let Some(i) = current_from(voc, r0, p_batt_w) else { continue };
        if i > i_max || i < i_min {
            continue;
        }
        let s = boundary + i * dt_over_c;
        if best.is_none_or(|b| s < b.0) {
            best = Some((s, p_batt_w, dt_over_c));
        }
    }
    let Some((s, p_batt_w, dt_over_c)) = best else { return f64::INFINITY };
    match current_from(battery.voc_v(s), battery.r0_ohm(s), p_batt_w) {
        Some(i) => boundary + i * dt_over_c,
        None => f64::INFINITY,
    }
}

/// Clamps a row boundary to the SoC grid: below the grid's floor it is the floor; above its top
/// the row is infeasible.
#[inline]
pub(crate) fn clamp_boundary(problem: &Problem, b: f64) -> f64 {
    let g = &problem.grid.soc;
    if b > g.max() + 1e-12 {
        f64::INFINITY
    } else {
        b.max(g.min)
    }
}

/// The inner loop: relaxes one speed node's SoC row with the feasible arcs of one (j, q).
///
/// Exact pruning: an arc whose stage cost plus the slice's least value cannot beat the row's
/// worst current value improves no node and is skipped. The common case (both interpolation
/// nodes finite) runs without data-dependent branches; the rest goes through [`interp_slice`].
#[inline(always)]
fn relax(row: &mut [f64], nodes: &SocNodes, entries: &[Entry], slice: &[f64], boundary: f64) {
    let n = row.len();
    let top = (n - 1) as f64;
    // Least value the slice can take at or above the boundary: its finite nodes, or the
    // boundary cell's extension evaluated at the boundary (a line's minimum is at an end).
    let mut slice_min = slice.iter().copied().fold(f64::INFINITY, f64::min);
    let xb = (boundary - nodes.min) * nodes.inv_step;
    if xb > 0.0 && xb < top {
        slice_min = slice_min.min(interp_slice(slice, xb, boundary, boundary));
    }
    if slice_min == f64::INFINITY {
        return;
    }
    let row_max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for e in entries {
        if e.cost + slice_min >= row_max {
            continue;
        }
        for i in 0..n {
            let disc = nodes.voc2[i] - nodes.r0x4[i] * e.p_batt_w;
            let current = (nodes.voc[i] - disc.sqrt()) * nodes.inv_2r0[i]; // NaN when disc < 0
            let soc_next = nodes.soc[i] - current * e.dt_over_c;
            let x = (soc_next - nodes.min) * nodes.inv_step;
            let ok = current <= nodes.i_max[i]
                && current >= nodes.i_min[i]
                && x >= -SNAP
                && x <= top + SNAP
                && soc_next >= boundary - 1e-12;
            if !ok {
                continue;
            }
            let xc = x.clamp(0.0, top);
            let i0 = xc as usize;
            let i1 = (i0 + 1).min(n - 1);
            let w = xc - i0 as f64;
            let (a, b) = (slice[i0], slice[i1]);
            let mut value = a + w * (b - a);
            if !value.is_finite() {
                value = interp_slice(slice, xc, soc_next, boundary);
            }
            let total = e.cost + value;
            if total < row[i] {
                row[i] = total;
            }
        }
    }
}

/// Counters of one backward pass.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BackwardStats {
    pub stages: usize,
    pub distinct_conditions: usize,
    /// State × control pairs of the full grid (what dpm.m evaluates every stage).
    pub grid_evaluations: u64,
    /// State × control pairs that survived the pruning and reached the inner loop.
    pub inner_evaluations: u64,
    pub wall_s: f64,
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
    pub(crate) fn from_tables(storage: Storage, terminal: Terminal, tables: HashMap<usize, Vec<f64>>, stats: BackwardStats) -> CostToGo {
        CostToGo { storage, terminal, tables, stats }
    }
    /// J_k on the grid when stored.
    pub fn table(&self, k: usize) -> Option<&[f64]> {
        self.tables.get(&k).map(Vec::as_slice)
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
    StageModel::new(&problem.vehicle, problem.course.ds_m, problem.cost.aux_power_w, problem.grid.soc.min)
}

/// Runs the recursion for stages `k_end−1` down to `k_start` from `j_end` (the table at
/// k_end); calls `keep(k, table_k)` for each stage computed.
fn backward_range(
    problem: &Problem,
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
    let battery = &problem.vehicle.battery;
    let nodes = SocNodes::new(problem);
    let mut next = j_end.to_vec();
    let mut current = vec![f64::INFINITY; table_len(problem)];
    let mut scratch = vec![0.0; n_states];
    let n_controls = problem.grid.n_controls() as u64;
    for k in (k_start..k_end).rev() {
        let table = cache.get(k);
        let t = &*table;
        let (next_rows, next_bounds) = next.split_at(n_states);
        let (rows, bounds) = current.split_at_mut(n_states);
        let inner: u64 = rows
            .par_chunks_mut(n_soc)
            .zip(bounds.par_iter_mut())
            .zip(scratch.par_chunks_mut(n_soc))
            .enumerate()
            .map(|(j, ((row, bound), slice_buf))| {
                row.fill(f64::INFINITY);
                *bound = f64::INFINITY;
                if j >= t.n_speed_ok {
                    return 0;
                }
                let mut count = 0u64;
                let mut b = f64::INFINITY;
                for q in 0..t.n_q {
                    let jq = j * t.n_q + q;
                    if !t.next_ok[jq] {
                        continue;
                    }
                    let lo = t.next_lo[jq] as usize;
                    let w = t.next_w[jq];
                    let boundary = slice_boundary(next_bounds, lo, w);
                    if boundary == f64::INFINITY {
                        continue;
                    }
                    let entries = t.entries(jq);
                    count += entries.len() as u64;
                    let slice: &[f64] = if w == 0.0 {
                        &next_rows[lo * n_soc..(lo + 1) * n_soc]
                    } else {
                        combine_rows(slice_buf, &next_rows[lo * n_soc..(lo + 1) * n_soc], &next_rows[(lo + 1) * n_soc..(lo + 2) * n_soc], w);
                        slice_buf
                    };
                    relax(row, &nodes, entries, slice, boundary);
                    b = b.min(arcs_boundary(battery, boundary, entries.iter().map(|e| (e.p_batt_w, e.dt_over_c))));
                }
                *bound = clamp_boundary(problem, b);
                count * n_soc as u64
            })
            .sum();
        stats.inner_evaluations += inner;
        stats.grid_evaluations += n_states as u64 * n_controls;
        stats.stages += 1;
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
pub fn backward(problem: &Problem, terminal: Terminal, storage: Storage) -> Result<CostToGo, SolveError> {
    let started = Instant::now();
    let n = problem.course.n_stages();
    let model = stage_model(problem);
    let mut cache = TableCache { problem, model: &model, tables: HashMap::new() };
    let mut stats = BackwardStats::default();
    let mut tables = HashMap::new();
    let start = terminal_start(problem, &terminal)?;
    tables.insert(n, start.clone());
    let n_states = problem.grid.n_states();
    // The backward pass runs from the end, so the first all-infinite table it meets is the
    // furthest stage from which nothing can reach the end: that is where the route is impossible.
    let mut dead_stage: Option<usize> = None;
    backward_range(problem, &mut cache, 0, n, &start, &mut stats, |k, jk| {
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
    });
    stats.wall_s = started.elapsed().as_secs_f64();
    if let Some(k) = dead_stage {
        return Err(SolveError::Infeasible(format!(
            "no state at {:.0} m (stage {k}) can reach the end of {} under the constraints \
             (speed limits and stops, acceleration bounds, motor and engine limits, SoC grid, terminal condition)",
            k as f64 * problem.course.ds_m,
            problem.course.name,
        )));
    }
    Ok(CostToGo { storage, terminal, tables, stats })
}

/// Bilinear interpolation of a cost-to-go table at (soc, v) under the boundary rule — the same
/// arithmetic as the backward pass (combine speed rows, then SoC); infinite outside the grid.
pub(crate) fn interp_table(problem: &Problem, table: &[f64], soc: f64, v: f64) -> f64 {
    let g = &problem.grid.soc;
    let n = g.n;
    let top = (n - 1) as f64;
    let x = (soc - g.min) * (1.0 / g.step);
    if !(x >= -SNAP && x <= top + SNAP) || v > problem.grid.speed_mps.last() + 1e-9 || v < 0.0 {
        return f64::INFINITY;
    }
    let x = x.clamp(0.0, top);
    let (lo, w) = locate_speed(problem, v);
    let n_states = problem.grid.n_states();
    let (rows, bounds) = table.split_at(n_states);
    let boundary = slice_boundary(bounds, lo, w);
    let row = |j: usize| &rows[j * n..(j + 1) * n];
    if w == 0.0 {
        return interp_slice(row(lo), x, soc, boundary);
    }
    // Only three slice values around x are needed.
    let i0 = x as usize;
    let mut slice = [f64::INFINITY; 3];
    for (slot, i) in (i0..(i0 + 3).min(n)).enumerate() {
        let (a, b) = (row(lo)[i], row(lo + 1)[i]);
        slice[slot] = if a == f64::INFINITY || b == f64::INFINITY { f64::INFINITY } else { a + w * (b - a) };
    }
    let len = (n - i0).min(3);
    interp_slice(&slice[..len], x - i0 as f64, soc, boundary)
}

/// Forward reconstruction from (SoC0, v = 0): at each stage, the grid control (plus the exact
/// stop) minimising stage cost + interpolated cost-to-go at the actual continuous state.
pub fn forward(problem: &Problem, ctg: &CostToGo, soc0: f64) -> Result<Trajectory, SolveError> {
    let started = Instant::now();
    let n = problem.course.n_stages();
    let model = stage_model(problem);
    let battery = &problem.vehicle.battery;
    let grid = &problem.grid;
    let j0 = ctg.initial();
    let backward_value = interp_table(problem, j0, soc0, 0.0);
    if backward_value == f64::INFINITY {
        let lowest = j0[problem.grid.n_states()];
        return Err(SolveError::Infeasible(if lowest.is_finite() {
            format!("no feasible trajectory of {} from SoC0 = {soc0}: the least initial SoC from which one exists is {lowest:.5}", problem.course.name)
        } else {
            format!("no feasible trajectory of {} from any initial SoC", problem.course.name)
        }));
    }
    // Segment buffer for checkpointed storage: the tables of the current segment.
    let mut segment: HashMap<usize, Vec<f64>> = HashMap::new();
    let mut cache = TableCache { problem, model: &model, tables: HashMap::new() };
    let mut recompute_stats = BackwardStats::default();

    let mut points = Vec::with_capacity(n + 1);
    let (mut soc, mut v) = (soc0, 0.0);
    let mut total_cost = 0.0;
    let n_p = grid.engine_power_w.len();
    for k in 0..n {
        let s_m = k as f64 * problem.course.ds_m;
        let j_next: &[f64] = match ctg.table(k + 1) {
            Some(t) => t,
            None => {
                if !segment.contains_key(&(k + 1)) {
                    let Storage::Checkpoints { every } = ctg.storage else { unreachable!("Storage::All keeps every table") };
                    let end = (((k + 1) / every + 1) * every).min(n);
                    segment.clear();
                    let j_end = ctg.table(end).expect("checkpoints and the terminal table are stored").to_vec();
                    backward_range(problem, &mut cache, k + 1, end, &j_end, &mut recompute_stats, |kk, jk| {
                        segment.insert(kk, jk.to_vec());
                    });
                }
                segment.get(&(k + 1)).expect("the segment holds every stage up to its end")
            }
        };
        let next_limit = problem.course.limit_mps[k + 1];
        let grade = problem.course.grade_rad[k];
        let (voc, r0) = (battery.voc_v(soc), battery.r0_ohm(soc));
        let i_max = battery.max_discharge_current_a.min((voc - battery.v_min) / r0);
        let i_min = (-battery.max_charge_current_a).max((voc - battery.v_max) / r0);
        let mut best: Option<(f64, f64, usize, f64, super::model::Transition, f64)> = None;
        for q in 0..=grid.accel_mps2.len() {
            let Some(a) = accel_of_slot(problem, &model, q, v, next_limit) else { continue };
            let Some(v_next) = model.next_speed_mps(v, a) else { continue };
            if v_next > next_limit + 1e-9 || v_next > grid.speed_mps.last() + 1e-9 {
                continue;
            }
            for (p, &power) in grid.engine_power_w.iter().enumerate() {
                let Ok(tr) = model.transition(v, a, power, grade) else { continue };
                let Some(current) = current_from(voc, r0, tr.p_batt_w) else { continue };
                if current > i_max || current < i_min {
                    continue;
                }
                let soc_next = soc - current * tr.dt_s / battery.capacity_c;
                let value = interp_table(problem, j_next, soc_next, tr.next_speed_mps);
                let g = problem.stage_cost(tr.fuel_gps, tr.p_batt_w, tr.dt_s);
                let total = g + value;
                if total < f64::INFINITY && best.as_ref().is_none_or(|b| total < b.0) {
                    best = Some((total, g, q * n_p + p, a, tr, soc_next));
                }
            }
        }
        let Some((_, g, control, a, tr, soc_next)) = best else {
            return Err(SolveError::Infeasible(format!(
                "forward pass: no feasible control at {s_m:.0} m (stage {k}) from SoC {soc:.5}, v {v:.3} m/s"
            )));
        };
        points.push(TrajectoryPoint::new(s_m, soc, v, a, grid.engine_power_w[control % n_p], &tr, g));
        total_cost += g;
        soc = soc_next;
        v = tr.next_speed_mps;
    }
    points.push(TrajectoryPoint::terminal(problem.course.length_m(), soc, v));
    Ok(Trajectory {
        points,
        cost: total_cost,
        backward_value,
        forward_wall_s: started.elapsed().as_secs_f64(),
        recomputed_stages: recompute_stats.stages,
    })
}
