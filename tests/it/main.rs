//! phevlab's one integration-test binary: drives the real `phevlab` binary and the `shared`
//! library end to end. Tests that compare against `../shared/data` skip where it is absent, with a
//! `SKIP:` line in the default output (and fail instead under `CI=true`, which has the data).

mod advisor_maps;
mod bounds;
mod campaign;
mod cli;
mod dashboard;
mod diagnose;
mod dp_export;
mod hostile;
mod service;
mod simulate;
mod solve;
mod studies;
mod support;
mod vehicle_export;
