//! `diagnose`: the calls `phevlab diagnose` makes (`diagnose::read_recordings`,
//! `diagnose::run`), and the report in the forms the command line gives it (the JSON of
//! `--json`, the text of the default output) with the residuals table
//! (`report::residuals_csv`).

use std::path::PathBuf;

use pyo3::prelude::*;
use shared::diagnose::{self as library, report};

use crate::errors::{Failure, OrRaise};
use crate::vehicle::{or_builtin, PyVehicle};

/// Diagnoses the calibration recordings against the held-out ones. Returns (report JSON, report
/// text, residuals CSV, warnings).
#[pyfunction]
#[pyo3(signature = (calibrate, *, validate=Vec::new(), vehicle=None, resample=false))]
pub fn diagnose(
    py: Python<'_>,
    calibrate: Vec<PathBuf>,
    validate: Vec<PathBuf>,
    vehicle: Option<PyRef<'_, PyVehicle>>,
    resample: bool,
) -> PyResult<(String, String, String, Vec<String>)> {
    let vehicle = or_builtin(vehicle.as_deref());
    py.detach(|| -> Result<_, Failure> {
        let mut warnings = Vec::new();
        let (cal, val) = library::read_recordings(&calibrate, &validate, resample, |path, r| {
            if !r.ignored_columns.is_empty() {
                warnings.push(format!(
                    "{}: ignoring columns the recording format does not know: {}",
                    path.display(),
                    r.ignored_columns.join(", ")
                ));
            }
        })?;
        let d = library::run(&vehicle, cal, val)?;
        let json = serde_json::to_string(&d.report).expect("a report serialises");
        Ok((json, report::text(&d), report::residuals_csv(&d), warnings))
    })
    .or_raise(py)
}
