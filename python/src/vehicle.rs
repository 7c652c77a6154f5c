//! `phevlab.Vehicle` and `phevlab.Route`: a validated `shared::vehicle::Vehicle` or
//! `shared::route::Route`, shared (not copied) with every call that uses it. A vehicle changes
//! only by building a new one (`from_dict` on an edited `to_dict`, `with_mass_kg`), which
//! validates it again as a file would be.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use pyo3::prelude::*;
use shared::protocol::vehicle_file::VehicleFile;
use shared::route::Route;
use shared::vehicle::{Vehicle, VehicleError};

use crate::errors::{Failure, OrRaise};

/// A vehicle model: every component of thesis ch. 2, read from a vehicle file into SI units and
/// validated (ranges, units, monotone maps).
#[pyclass(name = "Vehicle", module = "phevlab._native", frozen)]
#[derive(Debug, Clone)]
pub struct PyVehicle {
    pub inner: Arc<Vehicle>,
}

/// The built-in vehicle, read once per process.
pub fn builtin() -> Arc<Vehicle> {
    static BUILTIN: OnceLock<Arc<Vehicle>> = OnceLock::new();
    Arc::clone(BUILTIN.get_or_init(|| Arc::new(Vehicle::pacifica_hybrid())))
}

/// The vehicle a call names, or the built-in one.
pub fn or_builtin(vehicle: Option<&PyVehicle>) -> Arc<Vehicle> {
    vehicle.map_or_else(builtin, |v| Arc::clone(&v.inner))
}

#[pymethods]
impl PyVehicle {
    /// The built-in 2017 Chrysler Pacifica Hybrid reconstruction
    /// (campaigns/vehicles/pacifica-hybrid.yaml).
    #[staticmethod]
    fn builtin() -> PyVehicle {
        PyVehicle { inner: builtin() }
    }

    /// Reads and validates a vehicle file (YAML); CSV maps it names are read relative to its
    /// folder.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<PyVehicle> {
        py.detach(|| Vehicle::from_file(&path).map_err(Failure::from))
            .or_raise(py)
            .map(|v| PyVehicle { inner: Arc::new(v) })
    }

    /// Builds a vehicle from the dict form of its file (what `to_dict()` gives, perhaps edited),
    /// validated as a file is: units, ranges, maps. CSV maps it names are read relative to
    /// `base_dir` (default: the current folder).
    #[staticmethod]
    #[pyo3(signature = (d, base_dir=None))]
    fn from_dict(
        py: Python<'_>,
        d: &Bound<'_, PyAny>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<PyVehicle> {
        let text: String = py.import("json")?.call_method1("dumps", (d,))?.extract()?;
        let base_dir = base_dir.unwrap_or_else(|| PathBuf::from("."));
        py.detach(|| -> Result<Vehicle, Failure> {
            let label = "Vehicle.from_dict";
            let file: VehicleFile =
                serde_json::from_str(&text).map_err(|e| VehicleError::Parse {
                    file: label.to_owned(),
                    message: e.to_string(),
                })?;
            Ok(Vehicle::from_parsed(file, label, &base_dir)?)
        })
        .or_raise(py)
        .map(|v| PyVehicle { inner: Arc::new(v) })
    }

    /// The vehicle file as a dict: every parameter with its value, unit, source and whether it
    /// is an assumption (`{"body": {"mass": {"value": 2599, "unit": "kg", ...}}, ...}`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.inner.file).expect("a vehicle file serialises");
        py.import("json")?.call_method1("loads", (text,))
    }

    /// The same vehicle at another test mass, kg.
    fn with_mass_kg(&self, py: Python<'_>, mass_kg: f64) -> PyResult<PyVehicle> {
        self.inner
            .with_mass_kg(mass_kg)
            .map_err(Failure::from)
            .or_raise(py)
            .map(|v| PyVehicle { inner: Arc::new(v) })
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Test mass, kg.
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.inner.body.mass_kg
    }

    /// The battery's SoC window, fractions: (SoC_min of Eq. 2.25, SoC_max).
    #[getter]
    fn soc_window(&self) -> (f64, f64) {
        (self.inner.battery.soc_min, self.inner.battery.soc_max)
    }

    /// Auxiliary electrical load P_aux of Eq. (2.5), W.
    #[getter]
    fn aux_power_w(&self) -> f64 {
        self.inner.aux_power_w
    }

    fn __repr__(&self) -> String {
        format!(
            "Vehicle({:?}, mass_kg={}, soc_window=({}, {}))",
            self.inner.name,
            self.inner.body.mass_kg,
            self.inner.battery.soc_min,
            self.inner.battery.soc_max
        )
    }
}

/// A distance-indexed route: speed limits, stops, optional grade (YAML or CSV), validated.
#[pyclass(name = "Route", module = "phevlab._native", frozen)]
#[derive(Debug, Clone)]
pub struct PyRoute {
    pub inner: Arc<Route>,
}

#[pymethods]
impl PyRoute {
    /// Reads and validates a route file (.yaml or .csv).
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<PyRoute> {
        py.detach(|| Route::from_file(&path).map_err(Failure::from))
            .or_raise(py)
            .map(|r| PyRoute { inner: Arc::new(r) })
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Length, m.
    #[getter]
    fn length_m(&self) -> f64 {
        self.inner.length_m
    }

    fn __repr__(&self) -> String {
        format!(
            "Route({:?}, length_m={}, stops={})",
            self.inner.name,
            self.inner.length_m,
            self.inner.stops.len()
        )
    }
}
