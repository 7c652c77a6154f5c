//! Campaigns: `run_campaign` runs one in this process exactly as `phevlab run --in-process` does
//! (`Campaign::plan`, then `Campaign::run_in_process`), and `_Client` talks to a coordinator
//! with the worker crate's HTTP client, submitting the bundle `phevlab submit` sends
//! (`Campaign::bundle_file`: the spec and every file it names). Both hand back the output files
//! byte for byte (`Outputs::files`, or the coordinator's copies of them); the Python side reads
//! its tables from those bytes.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use pyo3::prelude::*;
use pyo3::types::PyBytes;
use shared::campaign::{Campaign, JobSpec, DEFAULT_JOBS_AT_ONCE};
use worker::client::{Client, ClientError};

use crate::errors::{Failure, OrRaise};

/// Runs the campaign in `spec_path` in this process (`workers` jobs at once, 2 unless given),
/// calling `progress(work_done, work_total)` as each job finishes (work in backward-stage
/// equivalents), and writes its outputs to `out` when given. Returns every output file as
/// (relative path, bytes).
#[pyfunction]
#[pyo3(signature = (spec_path, *, workers=None, out=None, progress=None))]
pub fn run_campaign<'py>(
    py: Python<'py>,
    spec_path: PathBuf,
    workers: Option<usize>,
    out: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Vec<(String, Bound<'py, PyBytes>)>> {
    let files = py
        .detach(|| -> Result<Vec<(String, Vec<u8>)>, Failure> {
            let jobs_at_once = shared::limits::WORKERS
                .check("workers", workers.unwrap_or(DEFAULT_JOBS_AT_ONCE))?;
            let campaign = Campaign::from_file(&spec_path)?;
            let jobs = campaign.plan_excluding(&HashSet::new());
            let total: u64 = jobs.iter().map(JobSpec::work).sum();
            let done = AtomicU64::new(0);
            let outputs = campaign.run_in_process(
                &jobs,
                &[],
                jobs_at_once,
                |job, _| -> Result<(), Failure> {
                    let now = done.fetch_add(job.work(), Ordering::Relaxed) + job.work();
                    if let Some(callback) = &progress {
                        // A failing progress callback must not fail the campaign.
                        Python::attach(|py| {
                            if let Err(e) = callback.call1(py, (now, total)) {
                                e.print(py);
                            }
                        });
                    }
                    Ok(())
                },
            )?;
            if let Some(dir) = &out {
                outputs.write(dir)?;
            }
            Ok(outputs.files()?)
        })
        .or_raise(py)?;
    Ok(files
        .into_iter()
        .map(|(name, bytes)| (name, PyBytes::new(py, &bytes)))
        .collect())
}

/// The coordinator's HTTP API for one user: the worker crate's client on a runtime of its own.
#[pyclass(name = "_Client", module = "phevlab._native", frozen)]
#[derive(Debug)]
pub struct PyClient {
    client: Client,
    runtime: tokio::runtime::Runtime,
}

impl PyClient {
    fn call<T: Send>(
        &self,
        py: Python<'_>,
        f: impl std::future::Future<Output = Result<T, ClientError>> + Send,
    ) -> PyResult<T> {
        py.detach(|| self.runtime.block_on(f).map_err(|e| Failure::service(&e)))
            .or_raise(py)
    }
}

#[pymethods]
impl PyClient {
    /// `url` is the coordinator's, e.g. `http://127.0.0.1:8080`; `token` its submit token.
    #[new]
    #[pyo3(signature = (url, token=None))]
    fn new(py: Python<'_>, url: &str, token: Option<String>) -> PyResult<PyClient> {
        let client = Client::new(url, token)
            .map_err(|e| Failure::service(&e))
            .or_raise(py)?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(Failure::from)
            .or_raise(py)?;
        Ok(PyClient { client, runtime })
    }

    /// Submits the campaign in `spec_path` with every file it names, validated here first.
    /// Returns the coordinator's answer as JSON (id, name, resumed, jobs) and the files sent.
    fn submit(&self, py: Python<'_>, spec_path: PathBuf) -> PyResult<(String, usize)> {
        let (_, bundle) = py
            .detach(|| Campaign::bundle_file(&spec_path).map_err(Failure::from))
            .or_raise(py)?;
        let created = self.call(py, self.client.submit_bundle(&bundle))?;
        let json = serde_json::to_string(&created).expect("an answer serialises");
        Ok((json, bundle.files.len()))
    }

    /// `GET /v1/campaigns/{id}` as JSON: state, job counts, work done and planned, ETA.
    fn status(&self, py: Python<'_>, id: i64) -> PyResult<String> {
        let status = self.call(py, self.client.status(id))?;
        Ok(serde_json::to_string(&status).expect("a status serialises"))
    }

    /// The names of a finished campaign's output files.
    fn file_names(&self, py: Python<'_>, id: i64) -> PyResult<Vec<String>> {
        self.call(py, self.client.file_names(id))
    }

    /// One output file of a finished campaign, the bytes `phevlab run` writes.
    fn file<'py>(&self, py: Python<'py>, id: i64, name: &str) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = self.call(py, self.client.file(id, name))?;
        Ok(PyBytes::new(py, &bytes))
    }

    fn __repr__(&self) -> String {
        format!("_Client({:?})", self.client.base())
    }
}
