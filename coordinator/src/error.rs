//! `AppError`: every way a request fails, mapped once to its HTTP status and a JSON body that
//! says what was wrong and where. Server faults are logged with their cause chain, once.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

use shared::protocol::queue::ApiErrorBody;

use crate::store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// The body is not YAML/JSON at all (400), with the position of the fault.
    #[error("{message}")]
    Malformed {
        message: String,
        line: Option<u64>,
        column: Option<u64>,
    },
    /// Well-formed but not a valid campaign or request: an unknown field, a value out of range (422).
    #[error("{0}")]
    Invalid(String),
    #[error("missing bearer token (send `Authorization: Bearer <token>`)")]
    Unauthorized,
    #[error("this token may not {0}")]
    Forbidden(&'static str),
    #[error("{0}")]
    NotFound(String),
    /// A stale lease or a state that forbids the request (409).
    #[error("{0}")]
    Conflict(String),
    #[error("unsupported content type `{0}`: send application/yaml or application/json")]
    UnsupportedMediaType(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NoCampaign(_) | StoreError::NoJob(_) => Self::NotFound(e.to_string()),
            StoreError::StaleLease { .. } => Self::Conflict(e.to_string()),
            StoreError::Database(_) | StoreError::Migrate(_) | StoreError::WriterGone => {
                Self::Internal(e.to_string())
            }
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = match &self {
            Self::Malformed { .. } => StatusCode::BAD_REQUEST,
            Self::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::Forbidden(_) => StatusCode::FORBIDDEN,
            Self::NotFound(_) => StatusCode::NOT_FOUND,
            Self::Conflict(_) => StatusCode::CONFLICT,
            Self::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        };
        if status == StatusCode::INTERNAL_SERVER_ERROR {
            tracing::error!(error = %self, "request failed");
        }
        let (line, column) = match &self {
            Self::Malformed { line, column, .. } => (*line, *column),
            _ => (None, None),
        };
        let mut response = (
            status,
            Json(ApiErrorBody {
                error: self.to_string(),
                line,
                column,
            }),
        )
            .into_response();
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                axum::http::header::WWW_AUTHENTICATE,
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}
