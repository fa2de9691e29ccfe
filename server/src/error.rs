//! The one error type of the server. Every handler returns [`Result`], and every way a request can
//! fail maps to exactly one variant, so clients always get the same JSON shape:
//! `{"error": {"code": "...", "message": "...", "field": "..."}}`.
//!
//! Internal failures (database, I/O) are logged with their detail and answered with a generic
//! message: their text can leak paths or SQL and is of no use to an agent.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// One field at fault in a request, named by its JSON path (e.g. `scenes[2].frame_ms.p99`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct FieldProblem {
    pub field: String,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The request cannot be read at all (e.g. malformed JSON): 400.
    #[error("{message}")]
    BadRequest { code: &'static str, message: String },

    /// The body is larger than [`glperf_shared::MAX_BODY_BYTES`]: 413.
    #[error("request body is larger than {limit} bytes")]
    PayloadTooLarge { limit: usize },

    /// The body is not declared as JSON: 415.
    #[error("expected a body with content-type application/json")]
    UnsupportedMediaType,

    /// Well-formed input with values that are not acceptable: 422, every field listed.
    #[error("invalid values in {} field(s)", .0.len())]
    Invalid(Vec<FieldProblem>),

    /// No such run, GPU, scene or suite: 404.
    #[error("{0}")]
    NotFound(String),

    /// A run with this id is stored with a different body: 409.
    #[error("{0}")]
    Conflict(String),

    #[error("database error: {0}")]
    Sqlx(#[from] sqlx::Error),

    #[error("internal error: {0:#}")]
    Anyhow(#[from] anyhow::Error),
}

impl Error {
    /// A 422 for one field.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid(vec![FieldProblem {
            field: field.into(),
            message: message.into(),
        }])
    }

    /// The database is overloaded, locked by another process past the busy timeout, or shut
    /// down: worth a retry (503), not a server bug.
    pub fn is_busy(&self) -> bool {
        match self {
            Error::Sqlx(sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed) => true,
            // SQLITE_BUSY (5) and SQLITE_LOCKED (6), extended codes included.
            Error::Sqlx(sqlx::Error::Database(e)) => e
                .code()
                .and_then(|c| c.parse::<i32>().ok())
                .is_some_and(|c| matches!(c & 0xff, 5 | 6)),
            _ => false,
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            Error::BadRequest { .. } => StatusCode::BAD_REQUEST,
            Error::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Error::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Error::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Error::NotFound(_) => StatusCode::NOT_FOUND,
            Error::Conflict(_) => StatusCode::CONFLICT,
            e if e.is_busy() => StatusCode::SERVICE_UNAVAILABLE,
            Error::Sqlx(_) | Error::Anyhow(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// Stable machine-readable code; clients branch on this, not on `message`.
    pub fn code(&self) -> &'static str {
        match self {
            Error::BadRequest { code, .. } => code,
            Error::PayloadTooLarge { .. } => "payload_too_large",
            Error::UnsupportedMediaType => "unsupported_media_type",
            Error::Invalid(_) => "invalid",
            Error::NotFound(_) => "not_found",
            Error::Conflict(_) => "conflict",
            e if e.is_busy() => "unavailable",
            Error::Sqlx(_) | Error::Anyhow(_) => "internal",
        }
    }
}

/// The JSON error document (`{"error": ...}`), also used for the OpenAPI description.
#[derive(Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    pub code: String,
    pub message: String,
    /// The (first) field at fault, when the error is about one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// Every field at fault (422 only).
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub fields: Vec<FieldProblem>,
}

impl ErrorBody {
    pub fn new(code: impl Into<String>, message: impl Into<String>) -> Self {
        ErrorBody {
            error: ErrorDetail {
                code: code.into(),
                message: message.into(),
                field: None,
                fields: Vec::new(),
            },
        }
    }
}

impl IntoResponse for Error {
    fn into_response(self) -> Response {
        let status = self.status();
        let message = match &self {
            e if e.is_busy() => {
                tracing::warn!(error = %self, "database busy");
                "the server is busy, retry later".to_owned()
            }
            Error::Sqlx(_) | Error::Anyhow(_) => {
                tracing::error!(error = %self, "internal error");
                "internal server error".to_owned()
            }
            Error::Invalid(fields) if fields.len() == 1 => {
                format!("{}: {}", fields[0].field, fields[0].message)
            }
            other => other.to_string(),
        };
        let mut body = ErrorBody::new(self.code(), message);
        if let Error::Invalid(fields) = self {
            body.error.field = fields.first().map(|f| f.field.clone());
            body.error.fields = fields;
        }
        (status, Json(body)).into_response()
    }
}
