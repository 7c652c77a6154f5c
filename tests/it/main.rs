//! phevlab's one integration-test binary: drives the real `phevlab` binary and the `shared`
//! library end to end. Tests that compare against `../shared/data` skip where it is absent, with a
//! `SKIP:` line in the default output (and fail instead under `CI=true`, which has the data).

mod advisor;
mod advisor_maps;
mod bounds;
mod campaign;
mod cli;
mod dashboard;
mod diagnose;
mod dp_export;
// The Python binding's error classification (`python/src/fault.rs`): its crate links no test
// harness (that would need libpython), so its unit tests run here; the binding uses what the tests
// do not, hence no dead-code lint for this copy.
#[allow(dead_code)]
#[path = "../../python/src/fault.rs"]
mod fault;
mod hostile;
mod service;
mod simulate;
mod solve;
mod studies;
mod support;
mod vehicle_export;
