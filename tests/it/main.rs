//! phevlab's one integration-test binary: drives the real `phevlab` binary and the `shared`
//! library end to end. Tests that compare against `../shared/data` skip, saying so, when it is absent.

mod advisor_maps;
mod campaign;
mod dp_export;
mod service;
mod simulate;
mod solve;
mod studies;
mod support;
mod vehicle_export;
