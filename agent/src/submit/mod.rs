//! Sending a run to the server, with retries, and the spool that keeps it when the server
//! cannot be reached.
//!
//! "Nothing measured is ever lost": [`submit_run`] writes the run into the spool *before* the
//! first attempt and deletes it only after the server acknowledged it with a 2xx. A retry is
//! safe because the run carries its own `id`: the server answers 200 (not a duplicate) when the
//! same id arrives again with the same body. `glperf-agent upload` ([`upload_spool`]) sends
//! whatever is still spooled. A run's frames follow it ([`images`]) and never make it fail.

pub mod images;
pub mod spool;

use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};
use std::path::PathBuf;
use std::time::Duration;

use glperf_shared::{PROTOCOL_HEADER, PROTOCOL_VERSION};
use reqwest::blocking::{Client, Response};
use reqwest::StatusCode;
use uuid::Uuid;

pub use images::{send_spooled_images, ImageSummary};
pub use spool::{write_atomic, Spool};

/// Default `--server`.
pub const DEFAULT_SERVER: &str = "http://127.0.0.1:8080";

/// Where and how persistently to submit.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmitConfig {
    /// Base URL of the server, e.g. `http://127.0.0.1:8080` (a trailing `/` is ignored).
    pub server: String,
    /// Attempts in all (the first try included) on network errors, timeouts and 5xx.
    pub attempts: u32,
    /// Wait before the second attempt; doubled for each further one, ±25% jitter.
    pub first_delay: Duration,
    /// Timeout of one request, connect included.
    pub timeout: Duration,
    /// Bearer token for servers that only take runs from token holders.
    pub token: Option<Token>,
}

/// A submit token. Its `Debug` never shows it, so it cannot end up in a log.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(pub String);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(***)")
    }
}

impl SubmitConfig {
    /// 5 attempts, waits of about 1 + 2 + 4 + 8 s: a server restarting within ~15 s still gets
    /// the run.
    pub fn new(server: &str) -> Self {
        Self {
            server: server.trim_end_matches('/').to_owned(),
            attempts: 5,
            first_delay: Duration::from_secs(1),
            timeout: Duration::from_secs(30),
            token: None,
        }
    }

    /// The same, sending `token` (when given) as `Authorization: Bearer`.
    pub fn with_token(mut self, token: Option<&str>) -> Self {
        self.token = token.map(|t| Token(t.to_owned()));
        self
    }
}

/// Why a run was not accepted.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    /// A 4xx: the server looked at the run and refused it; retrying cannot help.
    #[error("the server rejected the run: HTTP {status}, {code}: {message}{}",
        .field.as_deref().map(|f| format!(" (field `{f}`)")).unwrap_or_default())]
    Rejected {
        status: u16,
        code: String,
        message: String,
        field: Option<String>,
    },
    /// Network errors, timeouts or 5xx on every attempt.
    #[error(
        "could not reach the server at {server} after {attempts} attempts; last error: {last}"
    )]
    Unreachable {
        server: String,
        attempts: u32,
        last: String,
    },
    /// The server answered, but not in this agent's protocol.
    #[error("{0}")]
    Protocol(String),
    #[error("cannot create the HTTP client: {0}")]
    Client(String),
}

/// The server's acknowledgement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Accepted {
    /// 201 for a new run, 200 for a retry of one already stored.
    pub status: u16,
    /// Web page of the run.
    pub url: String,
}

/// A blocking HTTP client for one server.
pub struct Submitter {
    config: SubmitConfig,
    client: Client,
}

impl Submitter {
    pub fn new(config: SubmitConfig) -> Result<Self, SubmitError> {
        let client = Client::builder()
            .timeout(config.timeout)
            .connect_timeout(config.timeout.min(Duration::from_secs(10)))
            .user_agent(concat!("glperf-agent/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| SubmitError::Client(e.to_string()))?;
        Ok(Self { config, client })
    }

    pub fn server(&self) -> &str {
        &self.config.server
    }

    /// POSTs a run body (the exact bytes of the run JSON) to `/api/v1/runs`, retrying on
    /// network errors, timeouts, 429 and 5xx with exponential backoff and jitter.
    pub fn post_run(&self, id: Uuid, body: &[u8]) -> Result<Accepted, SubmitError> {
        let endpoint = format!("{}/api/v1/runs", self.config.server);
        let attempts = self.config.attempts.max(1);
        let mut last = String::new();
        for attempt in 1..=attempts {
            if attempt > 1 {
                std::thread::sleep(backoff(self.config.first_delay, attempt - 1));
            }
            let mut request = self
                .client
                .post(&endpoint)
                .header(reqwest::header::CONTENT_TYPE, "application/json");
            if let Some(Token(token)) = &self.config.token {
                request = request.bearer_auth(token);
            }
            let sent = request.body(body.to_vec()).send();
            match sent {
                Err(e) => {
                    last = describe_transport_error(&e);
                    tracing::warn!(attempt, attempts, "submission failed: {last}");
                }
                Ok(resp) => {
                    let status = resp.status();
                    if status.is_server_error() || status == StatusCode::TOO_MANY_REQUESTS {
                        last = format!("HTTP {status}: {}", error_text(resp));
                        tracing::warn!(attempt, attempts, "submission failed: {last}");
                        continue;
                    }
                    check_protocol(&resp, &self.config.server)?;
                    return self.interpret(id, resp);
                }
            }
        }
        Err(SubmitError::Unreachable {
            server: self.config.server.clone(),
            attempts,
            last,
        })
    }

    fn interpret(&self, id: Uuid, resp: Response) -> Result<Accepted, SubmitError> {
        let status = resp.status();
        if status.is_success() {
            let body: serde_json::Value = resp.json().unwrap_or(serde_json::Value::Null);
            let url = match body.get("url").and_then(|u| u.as_str()) {
                Some(u) if u.starts_with("http://") || u.starts_with("https://") => u.to_owned(),
                Some(u) if u.starts_with('/') => format!("{}{u}", self.config.server),
                _ => format!("{}/runs/{id}", self.config.server),
            };
            return Ok(Accepted {
                status: status.as_u16(),
                url,
            });
        }
        let text = resp.text().unwrap_or_default();
        let (code, message, field) = parse_error_body(&text);
        Err(SubmitError::Rejected {
            status: status.as_u16(),
            code,
            message,
            field,
        })
    }
}

/// Delay before retry `n` (1-based): `first · 2^(n−1)` with ±25% jitter, so that many agents
/// losing the same server do not come back in lockstep.
fn backoff(first: Duration, n: u32) -> Duration {
    let base = first.as_secs_f64() * 2f64.powi(n.saturating_sub(1).min(16) as i32);
    let unit = (RandomState::new().build_hasher().finish() >> 11) as f64 / (1u64 << 53) as f64;
    Duration::from_secs_f64(base * (0.75 + 0.5 * unit))
}

fn describe_transport_error(e: &reqwest::Error) -> String {
    let kind = if e.is_connect() {
        "connection failed"
    } else if e.is_timeout() {
        "timed out"
    } else {
        "request failed"
    };
    let mut msg = format!("{kind}: {e}");
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        msg.push_str(": ");
        msg.push_str(&s.to_string());
        source = s.source();
    }
    msg
}

/// The protocol header must be present and equal to ours on every non-5xx answer.
fn check_protocol(resp: &Response, server: &str) -> Result<(), SubmitError> {
    let theirs = resp
        .headers()
        .get(PROTOCOL_HEADER)
        .and_then(|v| v.to_str().ok())
        .map(str::trim);
    match theirs {
        None => Err(SubmitError::Protocol(format!(
            "{server} answered HTTP {} without a `{PROTOCOL_HEADER}` header: is it a glperf \
             server (check --server)?",
            resp.status()
        ))),
        Some(v) if v == PROTOCOL_VERSION.to_string() => Ok(()),
        Some(v) => Err(SubmitError::Protocol(format!(
            "{server} speaks glperf protocol {v}, this agent speaks {PROTOCOL_VERSION}: \
             update the agent or the server so that both match"
        ))),
    }
}

fn error_text(resp: Response) -> String {
    let (code, message, _) = parse_error_body(&resp.text().unwrap_or_default());
    format!("{code}: {message}")
}

/// `{"error": {"code", "message", "field"}}` as the server sends it; anything else is shown raw
/// (shortened).
pub fn parse_error_body(text: &str) -> (String, String, Option<String>) {
    let parsed: Option<serde_json::Value> = serde_json::from_str(text).ok();
    let err = parsed.as_ref().and_then(|v| v.get("error"));
    match err {
        Some(e) => {
            let s = |k: &str| e.get(k).and_then(|v| v.as_str()).map(str::to_owned);
            (
                s("code").unwrap_or_else(|| "error".to_owned()),
                s("message").unwrap_or_else(|| e.to_string()),
                s("field"),
            )
        }
        None => {
            let raw: String = text.trim().chars().take(300).collect();
            let message = if raw.is_empty() {
                "(empty body)".to_owned()
            } else {
                raw
            };
            ("unparsed".to_owned(), message, None)
        }
    }
}

/// What became of a run given to [`submit_run`].
#[derive(Debug)]
pub enum SubmitOutcome {
    /// Stored by the server; the spool copy is deleted.
    Sent(Accepted),
    /// Not sent (server unreachable or speaking another protocol); the run waits in the spool
    /// for `glperf-agent upload`.
    Spooled { path: PathBuf, error: SubmitError },
    /// Refused by the server; moved to the spool's `rejected/` folder with the error beside it.
    Rejected { path: PathBuf, error: SubmitError },
}

/// Spools the run, POSTs it, then removes it from the spool only if the server stored it.
///
/// Fails only when the spool cannot be written *and* the server did not take the run (then the
/// caller still has the body, e.g. from `--output`).
pub fn submit_run(
    submitter: &Submitter,
    spool: &Spool,
    id: Uuid,
    body: &[u8],
) -> anyhow::Result<SubmitOutcome> {
    let spooled = spool.save(id, body);
    if let Err(e) = &spooled {
        tracing::warn!(
            "cannot write the run to the spool {}: {e}",
            spool.dir().display()
        );
    }
    match submitter.post_run(id, body) {
        Ok(accepted) => {
            if let Ok(path) = &spooled {
                spool.remove(path)?;
            }
            Ok(SubmitOutcome::Sent(accepted))
        }
        Err(error) => {
            let path = spooled
                .map_err(|e| anyhow::anyhow!("{error}; and the run could not be spooled: {e}"))?;
            if matches!(error, SubmitError::Rejected { .. }) {
                let path = spool.reject(&path, &error.to_string())?;
                Ok(SubmitOutcome::Rejected { path, error })
            } else {
                Ok(SubmitOutcome::Spooled { path, error })
            }
        }
    }
}

/// Counts of `glperf-agent upload`.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct UploadSummary {
    /// Stored by the server (and deleted from the spool).
    pub sent: usize,
    /// Refused (4xx) and moved to `rejected/`.
    pub rejected: usize,
    /// Still in the spool because the server could not be reached.
    pub kept: usize,
    /// Page URLs of the runs sent.
    pub urls: Vec<String>,
    /// One line per rejected or kept run.
    pub problems: Vec<String>,
}

/// Sends every spooled run, oldest name first. Stops at the first unreachable-server error
/// (the rest would fail the same way) and counts the remaining runs as kept.
pub fn upload_spool(submitter: &Submitter, spool: &Spool) -> anyhow::Result<UploadSummary> {
    let mut summary = UploadSummary::default();
    let pending = spool.list()?;
    for (i, path) in pending.iter().enumerate() {
        let body = std::fs::read(path)?;
        let id = spool::id_of(path, &body).unwrap_or_else(Uuid::nil);
        match submitter.post_run(id, &body) {
            Ok(accepted) => {
                spool.remove(path)?;
                summary.sent += 1;
                summary.urls.push(accepted.url);
            }
            Err(error @ SubmitError::Rejected { .. }) => {
                let moved = spool.reject(path, &error.to_string())?;
                summary.rejected += 1;
                summary.problems.push(format!(
                    "{}: {error} (moved to {})",
                    path.display(),
                    moved.display()
                ));
            }
            Err(error) => {
                summary.kept += pending.len() - i;
                summary.problems.push(format!(
                    "{} runs kept in the spool: {error}",
                    pending.len() - i
                ));
                break;
            }
        }
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_with_bounded_jitter() {
        let first = Duration::from_millis(100);
        for n in 1..=5u32 {
            let base = 0.1 * 2f64.powi(n as i32 - 1);
            let d = backoff(first, n).as_secs_f64();
            assert!(
                d >= 0.75 * base - 1e-9 && d <= 1.25 * base + 1e-9,
                "{n}: {d}"
            );
        }
    }

    #[test]
    fn error_bodies_are_parsed_or_shown_raw() {
        let (code, message, field) = parse_error_body(
            r#"{"error":{"code":"invalid","message":"fps must be finite","field":"scenes[0].fps"}}"#,
        );
        assert_eq!(code, "invalid");
        assert_eq!(message, "fps must be finite");
        assert_eq!(field.as_deref(), Some("scenes[0].fps"));
        let (code, message, field) = parse_error_body("<html>Bad Gateway</html>");
        assert_eq!(code, "unparsed");
        assert_eq!(message, "<html>Bad Gateway</html>");
        assert_eq!(field, None);
        assert_eq!(parse_error_body("").1, "(empty body)");
    }

    #[test]
    fn rejected_message_names_status_code_and_field() {
        let e = SubmitError::Rejected {
            status: 422,
            code: "invalid".into(),
            message: "bad".into(),
            field: Some("settings.width".into()),
        };
        assert_eq!(
            e.to_string(),
            "the server rejected the run: HTTP 422, invalid: bad (field `settings.width`)"
        );
    }

    #[test]
    fn server_url_loses_its_trailing_slash() {
        assert_eq!(SubmitConfig::new("http://h:1/").server, "http://h:1");
    }
}
