//! The per-chunk body read timeout: a request body that sends nothing for
//! [`super::Limits::body_chunk_timeout`] is answered 408 and its request ends there, freeing
//! its in-flight slots long before the request timeout would. A client that trickles keeps
//! its slot (each chunk resets the clock); the per-client cap is what bounds those.

use super::client::Client;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use http_body::{Body as _, Frame, SizeHint};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tower_http::timeout::{TimeoutBody, TimeoutError};

use crate::error::ErrorBody;

/// Middleware: wraps the request body in a per-chunk timeout; when it fires, whatever the
/// handler made of the failed read (a 400, usually) is replaced by a 408 that closes the
/// connection.
pub async fn limit_body_stalls(
    State(timeout): State<Duration>,
    request: Request,
    next: Next,
) -> Response {
    if request.body().is_end_stream() {
        return next.run(request).await;
    }
    let client = request.extensions().get::<Client>().copied();
    let stalled = Arc::new(AtomicBool::new(false));
    let flag = stalled.clone();
    let request = request.map(|body| {
        Body::new(StallBody {
            inner: Box::pin(TimeoutBody::new(timeout, body)),
            stalled: flag,
        })
    });
    let response = next.run(request).await;
    if !stalled.load(Ordering::Relaxed) {
        return response;
    }
    tracing::warn!(
        client = %client.map_or_else(|| "-".to_owned(), |c| c.addr.to_string()),
        timeout_s = timeout.as_secs_f64(),
        "request body stalled"
    );
    let message = format!(
        "the request body sent nothing for {} s",
        timeout.as_secs_f64()
    );
    let mut response = (
        StatusCode::REQUEST_TIMEOUT,
        Json(ErrorBody::new("body_timeout", &message)),
    )
        .into_response();
    // The rest of the body is never read: the connection cannot carry another request.
    response
        .headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    response
}

/// A body that records, in `stalled`, that its timeout fired.
struct StallBody {
    inner: Pin<Box<TimeoutBody<Body>>>,
    stalled: Arc<AtomicBool>,
}

impl http_body::Body for StallBody {
    type Data = axum::body::Bytes;
    type Error = Box<dyn std::error::Error + Send + Sync>;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let polled = self.inner.as_mut().poll_frame(cx);
        if let Poll::Ready(Some(Err(e))) = &polled {
            if e.is::<TimeoutError>() {
                self.stalled.store(true, Ordering::Relaxed);
            }
        }
        polled
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}
