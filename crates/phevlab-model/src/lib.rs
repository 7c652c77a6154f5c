//! phevlab's vehicle model (thesis ch. 2) and what it reads: the files a spec names, tables and
//! axes, the allowed range of every user scalar, the vehicle's components, drive cycles, routes,
//! and the forward simulator with its driver and CD-CS controller.
//!
//! It does no IO beyond reading the files it is handed and returns errors rather than panicking
//! on bad input. Boundary: it depends on `phevlab-protocol` alone; the optimiser, campaigns and
//! the diagnosis are built on it, never the other way round.

pub mod cycle;
pub mod files;
pub mod grid;
pub mod limits;
pub mod route;
pub mod search;
pub mod sim;
#[cfg(any(test, feature = "test-support"))]
pub mod test_support;
pub mod vehicle;

// `phevlab-protocol` under the names its modules had in `shared` (`crate::protocol::...`).
use phevlab_protocol as protocol;
use phevlab_protocol::units;
