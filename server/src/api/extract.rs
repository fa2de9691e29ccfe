//! Request extractors whose every rejection is an [`Error`], so axum's plain-text rejections
//! never reach a client, and a 422 names the JSON path of the field at fault.

use crate::error::{Error, FieldProblem};
use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, StatusCode};
use glperf_shared::MAX_BODY_BYTES;
use serde::de::DeserializeOwned;

/// A JSON body: 415 without a JSON content type, 413 over [`MAX_BODY_BYTES`], 400 when it is
/// not JSON, 422 when it is JSON of the wrong shape.
#[derive(Debug, Clone)]
pub struct ApiJson<T>(pub T);

fn is_json(headers: &HeaderMap) -> bool {
    let Some(value) = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
    else {
        return false;
    };
    let essence = value.split(';').next().unwrap_or("").trim();
    essence.eq_ignore_ascii_case("application/json")
        || (essence.len() > 5 && essence.to_ascii_lowercase().ends_with("+json"))
}

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned + Send + 'static,
{
    type Rejection = Error;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        if !is_json(req.headers()) {
            return Err(Error::UnsupportedMediaType);
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                Error::PayloadTooLarge {
                    limit: MAX_BODY_BYTES,
                }
            } else {
                Error::BadRequest {
                    code: "unreadable_body",
                    message: "the request body could not be read".to_owned(),
                }
            }
        })?;
        // Decoding is a submission's work: on the background lane, not a reader's thread.
        crate::lane::compute(move || parse_json(&bytes))
            .await
            .map(ApiJson)
    }
}

/// Parses a JSON document, telling syntax (400) from shape (422) errors.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, Error> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = match serde_path_to_error::deserialize::<_, T>(&mut de) {
        Ok(value) => value,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            return Err(match inner.classify() {
                serde_json::error::Category::Data => data_error(&path, &inner),
                _ => malformed(&inner),
            });
        }
    };
    // Trailing garbage after the document is a syntax error too.
    de.end().map_err(|e| malformed(&e))?;
    Ok(value)
}

fn malformed(e: &serde_json::Error) -> Error {
    Error::BadRequest {
        code: "malformed_json",
        message: format!("the body is not valid JSON: {e}"),
    }
}

/// Turns a serde data error into a 422 naming the field: for a missing field serde reports the
/// enclosing object, so the field's own name is appended.
fn data_error(path: &str, e: &serde_json::Error) -> Error {
    let message = e.to_string();
    let message = match message.rfind(" at line ") {
        Some(i) => message[..i].to_owned(),
        None => message,
    };
    let base = if path == "." { "" } else { path };
    let field = match message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next())
    {
        Some(name) if base.is_empty() => name.to_owned(),
        Some(name) => format!("{base}.{name}"),
        None if base.is_empty() => "body".to_owned(),
        None => base.to_owned(),
    };
    Error::Invalid(vec![FieldProblem { field, message }])
}

/// A query string into `T`, a 422 when it does not fit. Handlers take their parameters as
/// strings and check them themselves, so each bad one is named.
#[derive(Debug, Clone)]
pub struct ApiQuery<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiQuery<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = Error;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let query = parts.uri.query().unwrap_or("");
        serde_urlencoded::from_str(query)
            .map(ApiQuery)
            .map_err(|e| Error::invalid("query", e.to_string()))
    }
}

/// Parses `limit`: default `default`, 1..=`max`.
pub fn parse_limit(raw: Option<&str>, default: i64, max: i64) -> Result<i64, FieldProblem> {
    let Some(raw) = raw else {
        return Ok(default);
    };
    match raw.trim().parse::<i64>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(FieldProblem {
            field: "limit".to_owned(),
            message: format!("must be an integer from 1 to {max}"),
        }),
    }
}

/// The scene a `/scenes/{n}` path names, else the API's 404: the rule is
/// [`glperf_shared::scenes::parse_id`], shared with the pages.
pub fn scene_path(n: &str) -> Result<u8, crate::error::Error> {
    glperf_shared::scenes::parse_id(n).ok_or_else(|| {
        crate::error::Error::NotFound(format!(
            "no scene {n:?}; scenes are 1 to {}",
            glperf_shared::scenes::LAST_SCENE
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[allow(dead_code)]
    struct Inner {
        fps: f64,
    }
    #[derive(Debug, Deserialize)]
    #[allow(dead_code)]
    struct Outer {
        scenes: Vec<Inner>,
    }

    fn field_of(e: Error) -> String {
        match e {
            Error::Invalid(fields) => fields[0].field.clone(),
            other => panic!("expected 422, got {other:?}"),
        }
    }

    #[test]
    fn wrong_type_names_the_path() {
        let e = parse_json::<Outer>(br#"{"scenes":[{"fps":1},{"fps":"x"}]}"#).unwrap_err();
        assert_eq!(field_of(e), "scenes[1].fps");
    }

    #[test]
    fn missing_field_names_the_field() {
        let e = parse_json::<Outer>(br#"{"scenes":[{}]}"#).unwrap_err();
        assert_eq!(field_of(e), "scenes[0].fps");
        let e = parse_json::<Outer>(br#"{}"#).unwrap_err();
        assert_eq!(field_of(e), "scenes");
    }

    #[test]
    fn syntax_errors_are_400() {
        for body in [&b"{"[..], b"not json", br#"{"scenes":[]} trailing"#, b""] {
            match parse_json::<Outer>(body) {
                Err(Error::BadRequest { code, .. }) => assert_eq!(code, "malformed_json"),
                other => panic!("{:?}: {other:?}", String::from_utf8_lossy(body)),
            }
        }
    }

    #[test]
    fn content_type_check() {
        let mut h = HeaderMap::new();
        assert!(!is_json(&h));
        h.insert(
            header::CONTENT_TYPE,
            "application/json; charset=utf-8".parse().unwrap(),
        );
        assert!(is_json(&h));
        h.insert(header::CONTENT_TYPE, "text/plain".parse().unwrap());
        assert!(!is_json(&h));
    }

    #[test]
    fn limits() {
        assert_eq!(parse_limit(None, 50, 500), Ok(50));
        assert_eq!(parse_limit(Some("500"), 50, 500), Ok(500));
        assert!(parse_limit(Some("0"), 50, 500).is_err());
        assert!(parse_limit(Some("501"), 50, 500).is_err());
        assert!(parse_limit(Some("ten"), 50, 500).is_err());
    }
}
