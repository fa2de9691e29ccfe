//! Bearer tokens: optional submit tokens (when any is configured, `POST /api/v1/runs` needs
//! one) and an optional admin token (moderation: `DELETE /api/v1/runs/{id}`).
//!
//! Tokens are compared in constant time (SHA-256 of both sides, then a constant-time equality
//! over every configured token without stopping at a match), so neither a token's bytes nor its
//! length leak through timing. They never reach a log: [`Secret`] prints as `***`, and the
//! request trace does not record headers.

use crate::error::Error;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{header, HeaderMap};
use sha2::{Digest, Sha256};
use std::sync::Arc;
use subtle::ConstantTimeEq;

/// A token as configured. Its `Debug` and `Display` never show it.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(String);

impl Secret {
    pub fn new(token: impl Into<String>) -> Secret {
        Secret(token.into())
    }

    fn digest(&self) -> [u8; 32] {
        Sha256::digest(self.0.as_bytes()).into()
    }
}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("***")
    }
}

impl std::str::FromStr for Secret {
    type Err = String;

    /// A token for the command line: printable ASCII without spaces, so it can travel in an
    /// `Authorization` header, and at least 16 characters, so it cannot be guessed.
    fn from_str(s: &str) -> Result<Secret, String> {
        if s.len() < 16 {
            return Err("a token must be at least 16 characters".to_owned());
        }
        if !s.bytes().all(|b| b.is_ascii_graphic()) {
            return Err("a token must be printable ASCII without spaces".to_owned());
        }
        Ok(Secret(s.to_owned()))
    }
}

/// What a request's credentials allow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// No `Authorization` header (or not a bearer token).
    Anonymous,
    /// A bearer token that is none of the configured ones.
    Invalid,
    Submitter,
    Admin,
}

/// The configured tokens.
#[derive(Debug, Clone, Default)]
pub struct Tokens {
    pub submit: Vec<Secret>,
    pub admin: Option<Secret>,
}

impl Tokens {
    /// The role of the bearer token in `headers`.
    pub fn role(&self, headers: &HeaderMap) -> Role {
        let Some(presented) = bearer(headers) else {
            return Role::Anonymous;
        };
        let presented: [u8; 32] = Sha256::digest(presented.as_bytes()).into();
        let matches = |s: &Secret| bool::from(s.digest().ct_eq(&presented));
        // Every token is compared whatever matched before (no short-circuit).
        let admin = self.admin.as_ref().is_some_and(matches);
        let submitter = self
            .submit
            .iter()
            .fold(false, |found, s| matches(s) | found);
        if admin {
            Role::Admin
        } else if submitter {
            Role::Submitter
        } else {
            Role::Invalid
        }
    }

    /// May this request submit a run? Anyone may when no submit token is configured; else a
    /// submit or the admin token is needed (401 otherwise).
    pub fn check_submit(&self, headers: &HeaderMap) -> Result<(), Error> {
        if self.submit.is_empty() {
            return Ok(());
        }
        match self.role(headers) {
            Role::Submitter | Role::Admin => Ok(()),
            Role::Anonymous => Err(Error::Unauthorized(
                "this server needs a submit token: Authorization: Bearer TOKEN".to_owned(),
            )),
            Role::Invalid => Err(Error::Unauthorized("unknown token".to_owned())),
        }
    }

    /// May this request moderate? Only with the admin token: 401 without credentials (whether
    /// or not an admin token is configured) or with an unknown token, 403 with a submit token,
    /// or with any token when no admin token is configured.
    pub fn check_admin(&self, headers: &HeaderMap) -> Result<(), Error> {
        match self.role(headers) {
            Role::Admin => Ok(()),
            Role::Submitter => Err(Error::Forbidden(
                "a submit token cannot do this; it needs the admin token".to_owned(),
            )),
            Role::Anonymous => Err(Error::Unauthorized(
                "this needs the admin token: Authorization: Bearer TOKEN".to_owned(),
            )),
            Role::Invalid if self.admin.is_none() => Err(Error::Forbidden(
                "no admin token is configured on this server".to_owned(),
            )),
            Role::Invalid => Err(Error::Unauthorized("unknown token".to_owned())),
        }
    }
}

/// The tokens a request is checked against: those [`crate::app_with`] installed, or none.
fn tokens_of(parts: &Parts) -> Arc<Tokens> {
    parts
        .extensions
        .get::<Arc<Tokens>>()
        .cloned()
        .unwrap_or_default()
}

/// Extractor: the request may submit runs (see [`Tokens::check_submit`]). It runs before the
/// body is read, so a client without a token cannot make the server parse a megabyte.
#[derive(Debug, Clone, Copy)]
pub struct MaySubmit;

impl<S: Send + Sync> FromRequestParts<S> for MaySubmit {
    type Rejection = Error;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Error> {
        tokens_of(parts).check_submit(&parts.headers)?;
        Ok(MaySubmit)
    }
}

/// Extractor: the request carries the admin token (see [`Tokens::check_admin`]).
#[derive(Debug, Clone, Copy)]
pub struct Admin;

impl<S: Send + Sync> FromRequestParts<S> for Admin {
    type Rejection = Error;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Error> {
        tokens_of(parts).check_admin(&parts.headers)?;
        Ok(Admin)
    }
}

/// The token of an `Authorization: Bearer TOKEN` header (the rate limit keys on its hash).
pub(crate) fn bearer(headers: &HeaderMap) -> Option<&str> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim())
        .filter(|t| !t.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn with(auth: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(
            header::AUTHORIZATION,
            HeaderValue::from_str(auth).expect("header"),
        );
        h
    }

    fn tokens() -> Tokens {
        Tokens {
            submit: vec![
                "submit-token-aaaaaaaa".parse().expect("token"),
                "submit-token-bbbbbbbb".parse().expect("token"),
            ],
            admin: Some("admin-token-cccccccc".parse().expect("token")),
        }
    }

    #[test]
    fn roles_follow_the_presented_token() {
        let t = tokens();
        assert_eq!(t.role(&HeaderMap::new()), Role::Anonymous);
        assert_eq!(t.role(&with("Basic abc")), Role::Anonymous);
        assert_eq!(
            t.role(&with("Bearer submit-token-bbbbbbbb")),
            Role::Submitter
        );
        assert_eq!(
            t.role(&with("bearer submit-token-aaaaaaaa")),
            Role::Submitter
        );
        assert_eq!(t.role(&with("Bearer admin-token-cccccccc")), Role::Admin);
        assert_eq!(t.role(&with("Bearer submit-token-aaaaaaa")), Role::Invalid);
        assert_eq!(
            t.role(&with("Bearer submit-token-aaaaaaaaa")),
            Role::Invalid
        );
    }

    #[test]
    fn admin_needs_the_admin_token() {
        let t = tokens();
        let status = |h: &HeaderMap| t.check_admin(h).err().map(|e| e.status().as_u16());
        assert_eq!(status(&HeaderMap::new()), Some(401));
        assert_eq!(status(&with("Bearer nope-nope-nope-nope")), Some(401));
        assert_eq!(status(&with("Bearer submit-token-aaaaaaaa")), Some(403));
        assert_eq!(status(&with("Bearer admin-token-cccccccc")), None);
        let open = Tokens::default();
        assert_eq!(
            open.check_admin(&with("Bearer admin-token-cccccccc"))
                .err()
                .map(|e| e.status().as_u16()),
            Some(403)
        );
        assert!(open.check_submit(&HeaderMap::new()).is_ok());
    }

    #[test]
    fn secrets_never_print_and_weak_tokens_are_refused() {
        let t = tokens();
        let shown = format!("{t:?}");
        assert!(!shown.contains("submit-token"), "{shown}");
        assert!(!shown.contains("admin-token"), "{shown}");
        assert!("short".parse::<Secret>().is_err());
        assert!("has a space in it, long enough".parse::<Secret>().is_err());
    }
}
