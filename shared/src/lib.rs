//! phevlab's domain library: the PHEV vehicle model (thesis ch. 2), its forward simulator and
//! baseline controller, drive cycles and routes, and the optimal-control solver (ch. 3).
//!
//! It does no IO beyond reading and writing the files it is handed, never touches the network or
//! a database, and returns errors rather than panicking on bad input.

pub mod advisor;
pub mod campaign;
pub mod cycle;
pub mod diagnose;
pub mod dp;
pub mod fault;
pub mod files;
pub mod grid;
pub mod limits;
pub mod protocol;
pub mod replay;
pub mod route;
pub mod search;
pub mod sim;
pub mod svg;
#[cfg(test)]
mod test_support;
pub mod units;
pub mod vehicle;
