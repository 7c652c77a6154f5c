//! phevlab's domain library in one place: the vehicle model and simulator (thesis ch. 2), the
//! optimal control (ch. 3), the charging campaigns (ch. 4-5), the diagnosis, and the formats
//! between them, each a crate of its own under `crates/` (their floors are Cargo's: no crate
//! depends on one above it), re-exported here under the module names the command line, the
//! Python binding and the integration tests use. The service crates (`coordinator`, `worker`)
//! depend on the layer crates they need directly, not on this one.
//!
//! Floors, lowest first: `phevlab-protocol` (protocol, units) → `phevlab-model` (files, grid,
//! limits, search, vehicle, cycle, route, sim) → `phevlab-dp` (dp, replay) and
//! `phevlab-diagnose` (diagnose; not on dp) → `phevlab-campaign` (campaign; on dp and
//! `phevlab-plot`, the SVG helpers and PNG rendering).

pub use phevlab_campaign as campaign;
pub use phevlab_diagnose as diagnose;
pub use phevlab_dp as dp;
pub use phevlab_dp::replay;
pub use phevlab_model::{cycle, files, grid, limits, route, search, sim, vehicle};
pub use phevlab_plot as svg;
pub use phevlab_protocol as protocol;
pub use phevlab_protocol::units;
