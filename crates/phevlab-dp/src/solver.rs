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
//!
//! The pieces: [`super::circuit`] (the battery over an arc), [`super::kernel`] (one speed row of
//! a stage, SIMD-dispatched), [`super::backward`] (the recursion and what it stores),
//! [`super::forward`] (reconstruction and rollouts). This module is their one public face.

pub use super::backward::{backward, backward_with, BackwardStats, CostToGo, Storage, Terminal};
pub use super::forward::{forward, forward_from, Control};
pub use super::kernel::Kernel;
