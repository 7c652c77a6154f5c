//! `AppError`: every way a request fails, mapped once to its HTTP status and an RFC 9457
//! `application/problem+json` body that says what was wrong and where (`field` and range for a
//! 422, `line`/`column` for a body that does not parse). Server faults are logged with their
//! cause chain, once. `problem_json_everywhere` turns the framework's own refusals (an unknown
//! path, a wrong method, a body over the limit) into the same shape.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

use phevlab_protocol::queue::ApiErrorBody;

use crate::store::StoreError;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

#[derive(Debug, Clone, thiserror::Error)]
pub enum AppError {
    /// The body is not YAML/JSON at all (400), with the position of the fault.
    #[error("{message}")]
    Malformed {
        message: String,
        line: Option<u64>,
        column: Option<u64>,
    },
    /// Well-formed but not a valid campaign or request: an unknown field, a value out of range
    /// (422); `field` is the path of the value at fault where one is known.
    #[error("{message}")]
    Invalid {
        field: Option<String>,
        message: String,
    },
    /// A request that is well-formed but wrong for its target (400): a result that does not
    /// fit its job's schema.
    #[error("{0}")]
    BadRequest(String),
    #[error("missing bearer token (send `Authorization: Bearer <token>`)")]
    Unauthorized,
    #[error("this token may not {0}")]
    Forbidden(&'static str),
    /// A header this coordinator does not accept here (open mode's Host, Origin, media type).
    #[error("{field}: {message}")]
    ForbiddenHeader { field: String, message: String },
    /// A request body that stopped arriving (408).
    #[error("{0}")]
    RequestTimeout(String),
    /// The coordinator is at a limit that frees itself (requests in flight, plannings, the
    /// database unreachable): 503, try again.
    #[error("{0}")]
    Unavailable(String),
    #[error("{0}")]
    NotFound(String),
    /// A stale lease or a state that forbids the request (409).
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    TooLarge(String),
    #[error("unsupported content type `{0}`: send application/yaml, application/json or {bundle}", bundle = phevlab_protocol::queue::BUNDLE_MEDIA_TYPE)]
    UnsupportedMediaType(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl AppError {
    /// A 422 naming the field at fault.
    pub fn invalid(field: &str, message: impl Into<String>) -> Self {
        Self::Invalid {
            field: Some(field.to_owned()),
            message: message.into(),
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            Self::Malformed { .. } | Self::BadRequest(_) => StatusCode::BAD_REQUEST,
            Self::Invalid { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::Forbidden(_) | Self::ForbiddenHeader { .. } => StatusCode::FORBIDDEN,
            Self::RequestTimeout(_) => StatusCode::REQUEST_TIMEOUT,
            Self::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            Self::NotFound(_) => StatusCode::NOT_FOUND,
            Self::Conflict(_) => StatusCode::CONFLICT,
            Self::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NoCampaign(_) | StoreError::NoJob(_) => Self::NotFound(e.to_string()),
            StoreError::StaleLease { .. } | StoreError::Conflict { .. } => {
                Self::Conflict(e.to_string())
            }
            StoreError::Database(_) | StoreError::Migrate(_) | StoreError::WriterGone => {
                Self::Internal(e.to_string())
            }
        }
    }
}

/// An RFC 9457 body for `status`.
pub fn problem(status: StatusCode, detail: String, field: Option<String>) -> ApiErrorBody {
    ApiErrorBody {
        kind: "about:blank".to_owned(),
        title: status.canonical_reason().unwrap_or("Error").to_owned(),
        status: status.as_u16(),
        error: detail.clone(),
        detail,
        field,
        line: None,
        column: None,
    }
}

fn problem_response(status: StatusCode, body: &ApiErrorBody) -> Response {
    let json = serde_json::to_vec(body).unwrap_or_default();
    let mut response = (status, json).into_response();
    response
        .headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    if status == StatusCode::UNAUTHORIZED {
        response
            .headers_mut()
            .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    }
    if status == StatusCode::SERVICE_UNAVAILABLE {
        response
            .headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    }
    response
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        if status == StatusCode::INTERNAL_SERVER_ERROR {
            tracing::error!(error = %self, "request failed");
        }
        let (line, column) = match &self {
            Self::Malformed { line, column, .. } => (*line, *column),
            _ => (None, None),
        };
        let field = match &self {
            Self::Invalid { field, .. } => field.clone(),
            Self::ForbiddenHeader { field, .. } => Some(field.clone()),
            _ => None,
        };
        let mut body = problem(status, self.to_string(), field);
        body.line = line;
        body.column = column;
        problem_response(status, &body)
    }
}

/// Middleware: an error answer that is not problem+json yet (axum's own refusals: 404 for an
/// unknown path, 405, 413 for a body over the limit, 400 for a bad query string) becomes one,
/// its text kept as the detail.
pub async fn problem_json_everywhere(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with(PROBLEM_JSON));
    if !(status.is_client_error() || status.is_server_error()) || is_problem {
        return response;
    }
    let bytes = axum::body::to_bytes(response.into_body(), 64 << 10)
        .await
        .unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes).trim().to_owned();
    let detail = if text.is_empty() {
        status.canonical_reason().unwrap_or("error").to_owned()
    } else {
        text
    };
    problem_response(status, &problem(status, detail, None))
}
