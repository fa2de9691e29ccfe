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

    /// A frame upload for a sha256 that no stored run names: 404 with its own code, so that an
    /// agent can tell "send it after its run" from a server without the images endpoint.
    #[error("{0}")]
    FrameNotNamed(String),

    /// A frame the admin removed (and did not restore): 410, never stored again by upload.
    #[error("{0}")]
    Removed(String),

    /// A run with this id is stored with a different body: 409.
    #[error("{0}")]
    Conflict(String),

    /// No valid token where one is required: 401.
    #[error("{0}")]
    Unauthorized(String),

    /// A valid token that does not allow this (a submit token on an admin endpoint): 403.
    #[error("{0}")]
    Forbidden(String),

    /// The database cannot take the request now (down, overloaded, writer stopped): 503.
    #[error("{0}")]
    Unavailable(String),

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

    /// The database is overloaded, locked by another process past the busy timeout, shut
    /// down or unreachable: worth a retry (503), not a server bug.
    pub fn is_busy(&self) -> bool {
        match self {
            Error::Unavailable(_) => true,
            Error::Sqlx(e) => sqlx_is_busy(e),
            _ => false,
        }
    }

    /// PostgreSQL refused a text holding a NUL character (SQLSTATE 22021). No stored text holds
    /// one (run strings are checked for control characters before they are stored), so what
    /// such a lookup names is not there: 404, as SQLite answers the same request.
    pub fn is_unstorable_text(&self) -> bool {
        matches!(self, Error::Sqlx(sqlx::Error::Database(d)) if d.code().as_deref() == Some("22021"))
    }

    /// The error to answer each run of a group commit that could not be committed.
    pub fn batch_failed(e: &sqlx::Error) -> Error {
        if sqlx_is_busy(e) {
            Error::Unavailable(format!("group commit: {e}"))
        } else {
            Error::Anyhow(anyhow::anyhow!("group commit failed: {e}"))
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            Error::BadRequest { .. } => StatusCode::BAD_REQUEST,
            Error::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Error::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Error::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Error::NotFound(_) | Error::FrameNotNamed(_) => StatusCode::NOT_FOUND,
            Error::Removed(_) => StatusCode::GONE,
            Error::Conflict(_) => StatusCode::CONFLICT,
            Error::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            Error::Forbidden(_) => StatusCode::FORBIDDEN,
            Error::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            e if e.is_busy() => StatusCode::SERVICE_UNAVAILABLE,
            e if e.is_unstorable_text() => StatusCode::NOT_FOUND,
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
            Error::FrameNotNamed(_) => FRAME_NOT_NAMED,
            Error::Removed(_) => "removed",
            Error::Conflict(_) => "conflict",
            Error::Unauthorized(_) => "unauthorized",
            Error::Forbidden(_) => "forbidden",
            Error::Unavailable(_) => "unavailable",
            e if e.is_busy() => "unavailable",
            e if e.is_unstorable_text() => "not_found",
            Error::Sqlx(_) | Error::Anyhow(_) => "internal",
        }
    }
}

/// The code of [`Error::FrameNotNamed`], which the agent matches.
pub const FRAME_NOT_NAMED: &str = "frame_not_named";

/// Whether a database error is the database being unavailable rather than a bug: the pool has
/// no connection to give (database down or overloaded), the connection broke, SQLite's
/// `SQLITE_BUSY`/`SQLITE_LOCKED`, or PostgreSQL shutting down, refusing connections, out of
/// connections or aborting a transaction that lost a race (SQLSTATE classes 08, 57P, 53, 40),
/// or stalled past the session timeouts (`57014` statement timeout, `55P03` lock timeout,
/// `25P03` idle in transaction; see [`crate::db::postgres::SessionTimeouts`]).
pub fn sqlx_is_busy(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => {
            let Some(code) = d.code() else { return false };
            if d.try_downcast_ref::<sqlx::sqlite::SqliteError>().is_some() {
                // SQLITE_BUSY (5) and SQLITE_LOCKED (6), extended codes included.
                code.parse::<i32>().is_ok_and(|c| matches!(c & 0xff, 5 | 6))
            } else {
                code.starts_with("08")
                    || code.starts_with("57P")
                    || code.starts_with("53")
                    || code.starts_with("40")
                    || matches!(&*code, "57014" | "55P03" | "25P03")
            }
        }
        _ => false,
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
            e if e.is_unstorable_text() => {
                "nothing stored holds a NUL character, as this request's name does".to_owned()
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
        let mut response = (status, Json(body)).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            // The agent retries after this many seconds.
            response.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from_static("1"),
            );
        }
        response
    }
}
