//! Errors on their way to Python: a library error becomes a [`Failure`] where it happens (inside
//! the GIL-free part of a call, so it holds only plain data), then an instance of the matching
//! class of `phevlab.errors` with the message the command line prints, the field path and the
//! allowed range (`crate::fault` sorts them; nothing here reads a message).

use crate::fault::{self, FaultKind};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// An error ready to be raised: the `phevlab.errors` class and its attributes.
#[derive(Debug)]
pub struct Failure {
    class: &'static str,
    message: String,
    field: Option<String>,
    range: Option<String>,
    /// The HTTP status of a refusal by the coordinator.
    status: Option<u16>,
}

impl<E: std::error::Error + 'static> From<E> for Failure {
    fn from(err: E) -> Failure {
        let fault = fault::classify(&err);
        Failure {
            class: match fault.kind {
                FaultKind::InvalidInput => "InvalidInput",
                FaultKind::Parse => "ParseError",
                FaultKind::File => "FileError",
                FaultKind::Infeasible => "InfeasibleError",
                FaultKind::Other => "PhevlabError",
            },
            message: fault::message(&err),
            field: fault.field,
            range: fault.range,
            status: None,
        }
    }
}

impl Failure {
    /// A refusal or fault of the coordinator's HTTP API (`worker::client`).
    pub fn service(err: &worker::client::ClientError) -> Failure {
        Failure {
            class: "ServiceError",
            message: err.to_string(),
            field: None,
            range: None,
            status: match err {
                worker::client::ClientError::Server { status, .. }
                | worker::client::ClientError::Refused { status, .. } => Some(*status),
                _ => None,
            },
        }
    }

    /// An argument of the binding's own that names nothing the library knows (a strategy).
    pub fn invalid(field: &str, message: String) -> Failure {
        Failure {
            class: "InvalidInput",
            message,
            field: Some(field.to_owned()),
            range: None,
            status: None,
        }
    }

    /// The exception: an instance of `phevlab.errors.<class>` (or, should that module be
    /// missing, the error importing it).
    pub fn into_pyerr(self, py: Python<'_>) -> PyErr {
        let build = || -> PyResult<PyErr> {
            let class = py.import("phevlab.errors")?.getattr(self.class)?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("field", &self.field)?;
            kwargs.set_item("range", &self.range)?;
            kwargs.set_item("status", self.status)?;
            Ok(PyErr::from_value(
                class.call((&self.message,), Some(&kwargs))?,
            ))
        };
        build().unwrap_or_else(|e| e)
    }
}

/// `Result<T, Failure>` → `PyResult<T>`.
pub trait OrRaise<T> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> OrRaise<T> for Result<T, Failure> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|f| f.into_pyerr(py))
    }
}
