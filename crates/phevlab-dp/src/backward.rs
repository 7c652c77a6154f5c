//! The backward pass: the recursion over stages from the terminal cost-to-go (Eq. 3.6), speed
//! rows in parallel (rayon) through the stage kernel, stage tables shared between stages of
//! equal condition, the tables kept for the forward pass (all, or checkpoints), and the
//! feasibility check (the furthest stage from which nothing reaches the end).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use super::costfn::interp_table;
use super::costfn::{split_table, table_len, terminal_table};
use super::model::StageModel;
use super::problem::Problem;
use super::table::{Condition, StageTable};
use super::SolveError;

use super::circuit::SocNodes;
use super::kernel::{Kernel, RowContext, RowOut, Scratch};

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
    pub(crate) tables: HashMap<usize, Vec<f64>>,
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
pub(crate) struct TableCache<'p, 'v> {
    pub(crate) problem: &'p Problem,
    pub(crate) model: &'p StageModel<'v>,
    pub(crate) tables: HashMap<Condition, Arc<StageTable>>,
}

/// Distinct conditions kept at once (each table is a few hundred KB on the thesis grid).
pub(crate) const TABLE_CACHE_LIMIT: usize = 512;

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

/// Runs the recursion for stages `k_end−1` down to `k_start` from `j_end` (the table at
/// k_end); calls `keep(k, table_k)` for each stage computed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn backward_range(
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
pub(crate) fn terminal_start(
    problem: &Problem,
    terminal: &Terminal,
) -> Result<Vec<f64>, SolveError> {
    match terminal {
        Terminal::SocAtLeast(s) => Ok(terminal_table(problem, *s)),
        Terminal::CostToGo(j) => {
            if j.len() != table_len(problem) {
                return Err(SolveError::settings("settings", format!(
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

pub(crate) fn backward_pass(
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
