//! Speed and power-split co-optimisation by deterministic dynamic programming (thesis ch. 3).
//!
//! The problem ([`problem`]) is §3.1 exactly: stages every ds along the route, state (SoC, v),
//! control (P_ICE, a), the stage model of Eqs. (3.13)-(3.30) ([`model`]), the cost of
//! Eqs. (3.4)-(3.5) and the constraints of Eq. (3.6). [`solver`] is the fast exact solver,
//! [`naive`] the plain reference it is tested against, [`export`] writes the discretised
//! problem for other DP tools, and [`studies`] holds the studies of ch. 3 (γ sweeps, CD/CS
//! tables, γ bisection to a target travel time).
//!
//! Boundary: pure computation on in-memory inputs; no IO except `export`, which writes the files
//! it is handed.
//!
//! # Design
//!
//! (Moved here from ARCHITECTURE.md, which keeps the map; this is the detail beside the code.)
//!
//!
//! The problem is §3.1 as written: stages every ds = 10 m (N = round(L/ds), so ds = L/N exactly),
//! state (SoC, v), control (a, P_ICE), the stage model of Eqs. (3.13)-(3.30) with the engine on its
//! optimal operating line when P_ICE > 0 and the EV split of Fig. 3.2 when P_ICE = 0, the cost of
//! Eqs. (3.4)-(3.5) with ṁ_norm = 1 g/s, the constraints of Eq. (3.6) (speed limit, v = 0 at stops and
//! at both ends, SoC within the battery's window, SoC_N ≥ SoC_T = 26 %, a and P_ICE on their grids),
//! regeneration beyond T_MGB^min or the charge-current limit going to the friction brake (Eq. 3.30).
//! Default grids are §3.2's (`campaigns/grids/thesis.yaml`). P_aux is the vehicle file's unless
//! `--aux-w` overrides it (`CostOptions::aux_power_w`, resolved by `Scenario::new`), in every
//! command and in campaigns alike.
//!
//! Decisions a user should know:
//! - **Plans the vehicle can drive (Eqs. 2.25-2.33).** The SoC window of Eq. (3.6) is the battery's,
//!   not the grid's edge: SoC_min (25.83 %, the limit the simulator enforces) is the floor — the
//!   exact Eq. (2.25) over a stage, SoC_{k+1} ≥ SoC_min — held by the boundary knot (a knot never lies
//!   below the floor; where the propagated boundary would, the knot is the floor with every arc
//!   evaluated there), and the top is the highest SoC node at or below min(grid max, SoC_max). The
//!   current window (discharge limit, V_BATT ≥ V_min of Eq. 2.26, charge limit, V_BATT ≤ V_max) is
//!   shared with the simulator (`Battery::current_window_a`, `terminal_power_at_current_w`,
//!   `soc_headroom_current_a`). `solve --soc0` outside the window is refused with it; a start inside
//!   it from which the end is unreachable is refused with the least feasible SoC0.
//! - **Regeneration the battery may not take goes to the friction brake**, at the top of the window
//!   and wherever the charge/voltage limit binds: an arc that would charge harder than allowed has
//!   MGB's regeneration cut (down to `Transition::p_floor_w`, T_MGB = 0) so that the battery takes
//!   exactly the most it may, and pays the lost regeneration in its stage cost
//!   (`solver::arc_battery`, `StageModel::with_battery_power`). A start at the top is then never
//!   slower than one just below it (tested on Route 19 and the short urban route).
//! - **Infeasible neighbours never enter an interpolation** (dpm.m interpolates towards a large
//!   `MyInf`, which biases the optimum near the feasibility boundary). Each stored cost-to-go table
//!   holds, per speed node, a boundary knot: the least SoC from which the end is reachable,
//!   propagated exactly backwards through the battery dynamics, and the cost-to-go there. Along SoC
//!   the cost-to-go is infinite below the knot, linear from the knot to the first finite node, and
//!   linear between finite nodes (dpm.m's boundary-line method, per speed row). Across speed, a slice
//!   between two rows is feasible where both are. Without knots, a charge-sustaining start at 26 %
//!   (between the 25 % and 26.25 % nodes) is infeasible and SoC can never dip below the first node
//!   above SoC_T; tests show a 26.05 % start solved to the exhaustive optimum.
//! - **Stops on a coarse acceleration grid:** before a stop one extra control is offered, the exact
//!   deceleration −v²/(2·ds) to rest, so an off-grid speed can still stop on the node.
//! - **Forward reconstruction at the continuous state:** at each stage the grid control minimising
//!   stage cost + interpolated cost-to-go at the actual (SoC, v) is applied, then its engine power is
//!   refined between the neighbouring grid powers (golden section on the same objective; the stage
//!   model takes any power on the OOL), so the trajectory obeys the exact continuous dynamics. Where a continuous state between speed nodes turns out to have no
//!   feasible continuation, the pass backs up and takes the next-best control (reported as
//!   `forward_backtracks`). What a stage is without the engine (kinematics, MGB's speed, the mesh
//!   losses: `StageModel::motion`) is computed once per (v, a) and
//!   shared by every engine power tried there (`transition_from`, the same arithmetic bit for bit),
//!   in the stage tables, the candidates and the golden section alike. A pass called from inside
//!   the pool (a campaign job's passes, several at once) keeps a stage's candidates on its own
//!   thread; a lone pass (`solve`, `bench dp`) spreads them over the pool.
//! - **Exact speed-ups only:** transitions depend on (v, a, P_ICE) and the stage's condition (speed
//!   limit here and next, grade), not on SoC, so they are tabulated once per distinct condition
//!   (infeasible arcs pruned there); for each (v, a) the next cost-to-go is combined into one SoC
//!   slice; the SoC loop is straight-line code over contiguous arrays (every node's next state of an
//!   arc falls in the same cell, so no gather), vectorised in whole chunks of eight nodes (the last
//!   chunk moved back to end at the row's end: a node relaxed twice is harmless under a minimum, and
//!   no scalar remainder loop is left); a chunk is skipped before its square roots when no node can
//!   improve (every node's current lies within the arc's row-wide bounds, kept in its table entry,
//!   so its landing's interpolation weight lies in a known interval and its total is at least the
//!   cell's line at either end; on the thesis grid about 93 % of arc-chunk pairs stop there, and a
//!   test holds the tables equal bit for bit to those of every arc at every node); the slice's
//!   infinite nodes are listed once per (v, a), not checked per arc; each control's slice knot is
//!   computed once per row. `solver::Kernel` runs the
//!   stage rows compiled for the widest instruction set the CPU reports (baseline SSE2, AVX2,
//!   AVX-512F; `PHEVLAB_DP_KERNEL` picks another for benchmarks): the same Rust, the same IEEE
//!   operations in the same order and no fused multiply-add, so every kernel gives the same tables
//!   bit for bit (tested) — that dispatch is the workspace's only `unsafe` code. rayon runs the speed
//!   rows of a stage; nothing is allocated inside a stage. `naive::backward` is the obvious dpm.m-like loop, and the
//!   tests require both to produce the same tables.
//! - **What the thesis's problem leaves out, and so does the solver:** the wait at a stop (dwell) is
//!   not travel time and its auxiliary energy is not counted (the simulator counts both); cruising
//!   happens at the fastest speed node at or below the limit (55 mph = 24.6 m/s is driven at 24 m/s
//!   on the 1 m/s grid), since a node above the limit is infeasible.
//! - **Optimality gap.** `solve` reports the gap it certifies by itself, |forward cost − backward
//!   value| / forward cost, and with `--check-gap N` the plan's excess over the optimum on an N× finer
//!   SoC grid. Checks: exhaustive search on a tiny instance (no interpolation or boundary code) at the
//!   0.025 % and at the thesis's 1.25 % SoC step, perturbation rollouts on Route 19 that may not beat
//!   the plan by more than its certified gap. On the thesis grid the coarse SoC step (1.25 %, about
//!   two nodes between SoC_min and 27.5 %) is what remains: blended cases that ride SoC_min before the
//!   end are up to ~2 % above the fine-grid optimum (see the issue-6 report). `--refine N` (default
//!   10, `dp::refine::solve_refined`) re-solves on an N× finer SoC step over the band the plan uses
//!   and keeps that plan when it is cheaper and clear of the band's top; `study table31 --refine`
//!   does the same per cell.
//! - **Export (`--export-problem`)** carries every input of the recursion — grids, SoC-node circuits,
//!   the SoC window, per-condition arcs with `p_floor_w`, and the solution's boundary knots
//!   (`knots.csv`) — and `problem.json`'s `rules` state the exact rule; `tests/it/dp_export.rs`
//!   re-solves an exported problem from the files alone to 1e-9 of the backward value. The export
//!   is the problem the reported plan was solved on: the band-refined grid when `--refine` kept its
//!   plan (said on standard error), the grid as given with `--refine 1`.
//! - **Replay (`simulate --plan`, `replay`).** A plan is driven in the time-domain plant: the
//!   plan's acceleration (feed-forward, plus speed feedback on its profile in space) and engine power
//!   through the DP's stage model at each step's speed, the plant's own limits; where the plan's
//!   (a, P_ICE) is at a machine limit and infeasible at the replay's speed, the engine power is kept
//!   and the acceleration cut to the highest feasible one (switching the engine off instead, as the
//!   replay did, drew the engine's 84 kW from the battery in full-power launches and left the SoC
//!   0.17-0.22 %pt below the plan's: the γ 0.1 CS plan then stalled at SoC_min at 7,845 m); where the
//!   battery reaches SoC_min earlier than in the plan the engine covers the difference (the least
//!   feasible engine power that does; the engine's maximum may itself be infeasible); at stops the
//!   van rests on the stop's node. Measured on the nine Table 3.1 plans at Δt = 0.1 s (the test
//!   `every_table_3_1_plan_replays_to_the_end_and_agrees_with_its_totals`): every plan reaches the
//!   end; CD (70 %): battery energy within 0.35 %, final SoC within 0.06 %pt; CS (26 %): fuel
//!   +0.6 to +0.8 %, battery within 0.009 kWh of a near-zero net, final SoC within 0.03 %pt; CD-CS
//!   (35 %): battery within 0.4 %, final SoC within 0.01 %pt, but fuel +2.1 to +3.2 % (γ 0.1, 0.4)
//!   and +12.9 % (γ 0.7: 12.8 g against 11.4 g). These plans end their depletion within 0.01 %pt of
//!   SoC_min while the replay's SoC runs about 0.03 %pt below the plan's by then (a stage from rest
//!   charges MGB's losses at the stage's mean speed, the replay at each 0.1 s step's; the plan's
//!   battery draws a stage's power at constant current), so the engine covers 0.6-2.0 g at SoC_min;
//!   the fuel on the plan's own engine stages is within 1 % + 0.5 g.
//! - **Memory:** all N + 1 tables (14 KB each on the thesis grid) are kept when they fit in
//!   `--memory-mib` (default 1 GiB); beyond, every √N-th table is kept and the forward pass recomputes
//!   each segment (`Storage::Checkpoints`).
//!
//! ## Seams for campaigns (ch. 4-5)
//! `Terminal::CostToGo(J_0 of the next route)` starts a backward pass from another pass's
//! cost-to-go: solving a concatenation in pieces is exact (tested). `Course::slice` and
//! `Route::concat` build grouped routes. `forward_from` runs rollouts. Problems are plain values
//! (vehicle, course, grid, cost), so a stateless worker can rebuild one from a job's inputs.

mod backward;
mod circuit;
mod costfn;
pub mod export;
mod forward;
mod kernel;
pub mod model;
pub mod naive;
pub mod problem;
pub mod refine;
pub mod scenario;
pub mod solver;
pub mod studies;
mod table;

pub use crate::protocol::trajectory::{Totals, Trajectory, TrajectoryPoint};
pub use problem::{CostSettings, Course, DpGrid, Problem};
pub use scenario::{CostOptions, Scenario};
pub use solver::{
    backward, backward_with, forward, forward_from, Control, CostToGo, Kernel, Storage, Terminal,
};

/// A value the solver refuses: the field it belongs to (as the grid file, route or settings
/// name it: `soc`, `speed`, `ds_m`, `gamma`), what is wrong with it, and its allowed range where
/// one applies; a caller reads them off instead of parsing the message.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub field: String,
    pub message: String,
    pub allowed: Option<crate::limits::Range>,
}

impl Refusal {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Refusal {
        Refusal {
            field: field.into(),
            message: message.into(),
            allowed: None,
        }
    }

    /// The same refusal with its allowed range.
    pub fn within(mut self, allowed: crate::limits::Range) -> Refusal {
        self.allowed = Some(allowed);
        self
    }

    /// The same refusal with the message prefixed by the file it came from.
    pub fn in_file(mut self, file: &str) -> Refusal {
        self.message = format!("{file}: {}", self.message);
        self
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// What can go wrong setting up or solving a problem.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error("grid: {0}")]
    Grid(Refusal),
    #[error("route: {0}")]
    Route(Refusal),
    #[error("settings: {0}")]
    Settings(Refusal),
    /// The initial SoC lies outside the SoC window of Eq. (3.6) within the SoC grid.
    #[error("settings: initial SoC {value} lies outside the SoC window [{floor:.4}, {top:.4}] (the battery's SoC_min and SoC_max, Eq. 3.6, within the SoC grid)")]
    InitialSoc { value: f64, floor: f64, top: f64 },
    #[error("infeasible: {0}")]
    Infeasible(String),
}

impl SolveError {
    /// A refused grid value.
    pub fn grid(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Grid(Refusal::new(field, message))
    }

    /// A refused route.
    pub fn route(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Route(Refusal::new(field, message))
    }

    /// A refused setting.
    pub fn settings(field: impl Into<String>, message: impl Into<String>) -> SolveError {
        SolveError::Settings(Refusal::new(field, message))
    }

    /// The refusal behind a grid, route or settings error.
    pub fn refusal(&self) -> Option<&Refusal> {
        match self {
            SolveError::Grid(r) | SolveError::Route(r) | SolveError::Settings(r) => Some(r),
            _ => None,
        }
    }
}

/// Backward pass, then forward reconstruction from (SoC0, v = 0), with the terminal SoC of the
/// problem's cost settings.
pub fn solve(
    problem: &Problem,
    soc0: f64,
    storage: Storage,
) -> Result<(CostToGo, Trajectory), SolveError> {
    let (floor, top) = problem.soc_window();
    if !(soc0 >= floor - 1e-12 && soc0 <= top + 1e-12) {
        return Err(SolveError::InitialSoc {
            value: soc0,
            floor,
            top,
        });
    }
    let ctg = backward(
        problem,
        Terminal::SocAtLeast(problem.cost.soc_terminal),
        storage,
    )?;
    let trajectory = forward(problem, &ctg, soc0)?;
    Ok((ctg, trajectory))
}

#[cfg(test)]
mod tests;

pub mod replay;

// The crates below, under the names their modules had in `shared` (`crate::vehicle::...`).
#[cfg(test)]
use phevlab_model::test_support;
use phevlab_model::{files, grid, limits, route, search, sim, vehicle};
use phevlab_protocol as protocol;
use phevlab_protocol::units;
