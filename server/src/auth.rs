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

/// A token as configured, with the label the moderation trail records for it. Its `Debug` and
/// `Display` never show the token.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret {
    token: String,
    label: String,
}

/// The longest label: a name for people reading the moderation trail, not a second token.
pub const MAX_LABEL_CHARS: usize = 64;

impl Secret {
    /// A bare token, labelled by its digest (see [`Secret::label`]).
    pub fn new(token: impl Into<String>) -> Secret {
        let token = token.into();
        let label = default_label(&token);
        Secret { token, label }
    }

    /// The token under a label of its own.
    pub fn labelled(label: impl Into<String>, token: impl Into<String>) -> Secret {
        Secret {
            token: token.into(),
            label: label.into(),
        }
    }

    /// What the moderation trail and the runs record instead of the token: the label given
    /// as `label:token`, else `token-` and the first 8 hex digits of the token's SHA-256
    /// (stable across restarts, and useless for guessing the token).
    pub fn label(&self) -> &str {
        &self.label
    }

    fn digest(&self) -> [u8; 32] {
        Sha256::digest(self.token.as_bytes()).into()
    }
}

/// `token-` and the first 8 hex digits of the token's SHA-256.
fn default_label(token: &str) -> String {
    let digest = Sha256::digest(token.as_bytes());
    let hex: String = digest[..4].iter().map(|b| format!("{b:02x}")).collect();
    format!("token-{hex}")
}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "*** ({})", self.label)
    }
}

/// Why a token was refused; never contains the token (it is shown on the terminal and in
/// logs).
fn check_token(token: &str) -> Result<(), String> {
    if token.len() < 16 {
        return Err("a token must be at least 16 characters".to_owned());
    }
    if !token.bytes().all(|b| b.is_ascii_graphic()) {
        return Err("a token must be printable ASCII without spaces".to_owned());
    }
    Ok(())
}

/// Whether `s` is a label: 1 to [`MAX_LABEL_CHARS`] letters, digits, `.`, `_` or `-`.
fn is_label(s: &str) -> bool {
    (1..=MAX_LABEL_CHARS).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

impl std::str::FromStr for Secret {
    type Err = String;

    /// A token for the command line, `TOKEN` or `LABEL:TOKEN`: printable ASCII without
    /// spaces, so it can travel in an `Authorization` header, and at least 16 characters, so
    /// it cannot be guessed. A `:` after a valid label starts the token; a token that itself
    /// contains `:` must therefore be written with a label. The error never shows the value.
    fn from_str(s: &str) -> Result<Secret, String> {
        if let Some((label, token)) = s.split_once(':') {
            if is_label(label) {
                check_token(token)?;
                return Ok(Secret::labelled(label, token));
            }
        }
        check_token(s)?;
        Ok(Secret::new(s))
    }
}

/// Parses `--submit-token` and `--admin-token` for clap without ever echoing the value: clap's
/// own error for a rejected value quotes it, and a mistyped token is still a secret.
#[derive(Debug, Clone, Copy, Default)]
pub struct SecretParser;

impl clap::builder::TypedValueParser for SecretParser {
    type Value = Secret;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<Secret, clap::Error> {
        let flag = arg
            .and_then(clap::Arg::get_long)
            .map_or_else(|| "a token".to_owned(), |long| format!("--{long}"));
        let refuse = |why: String| {
            clap::Error::raw(
                clap::error::ErrorKind::ValueValidation,
                format!("invalid value for {flag} (not shown): {why}\n"),
            )
            .with_cmd(cmd)
        };
        let text = value
            .to_str()
            .ok_or_else(|| refuse("a token must be printable ASCII".to_owned()))?;
        text.parse::<Secret>().map_err(refuse)
    }
}

/// Reads a tokens file (`--submit-tokens-file`): one `TOKEN` or `LABEL:TOKEN` per line; blank
/// lines and lines starting with `#` are skipped. A bad line is named by its number only.
pub fn read_tokens_file(path: &std::path::Path) -> anyhow::Result<Vec<Secret>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read the tokens file {}: {e}", path.display()))?;
    parse_tokens(&text).map_err(|(line, why)| {
        anyhow::anyhow!(
            "{}, line {line}: {why} (the line is not shown)",
            path.display()
        )
    })
}

/// The tokens of a tokens file's text, or the first bad line's number and what is wrong.
fn parse_tokens(text: &str) -> Result<Vec<Secret>, (usize, String)> {
    let mut tokens = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        tokens.push(line.parse::<Secret>().map_err(|why| (n + 1, why))?);
    }
    Ok(tokens)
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
        self.identify(headers).0
    }

    /// The role of the bearer token in `headers` and, for a configured token, its label.
    pub fn identify(&self, headers: &HeaderMap) -> (Role, Option<&str>) {
        let Some(presented) = bearer(headers) else {
            return (Role::Anonymous, None);
        };
        let presented: [u8; 32] = Sha256::digest(presented.as_bytes()).into();
        let matches = |s: &Secret| bool::from(s.digest().ct_eq(&presented));
        // Every token is compared whatever matched before (no short-circuit).
        let admin = self.admin.as_ref().filter(|s| matches(s));
        let submitter = self.submit.iter().fold(None, |found, s| {
            let hit = matches(s);
            found.or(hit.then_some(s))
        });
        match (admin, submitter) {
            (Some(a), _) => (Role::Admin, Some(a.label())),
            (None, Some(s)) => (Role::Submitter, Some(s.label())),
            (None, None) => (Role::Invalid, None),
        }
    }

    /// May this request submit a run? Anyone may when no submit token is configured; else a
    /// submit or the admin token is needed (401 otherwise).
    /// Returns the label of the token presented, if any matched (recorded with the run).
    pub fn check_submit(&self, headers: &HeaderMap) -> Result<Option<String>, Error> {
        let (role, label) = self.identify(headers);
        if self.submit.is_empty() {
            return Ok(label.map(str::to_owned));
        }
        match role {
            Role::Submitter | Role::Admin => Ok(label.map(str::to_owned)),
            Role::Anonymous => Err(Error::Unauthorized(
                "this server needs a submit token: Authorization: Bearer TOKEN".to_owned(),
            )),
            Role::Invalid => Err(Error::Unauthorized("unknown token".to_owned())),
        }
    }

    /// May this request moderate? Only with the admin token: 401 without credentials (whether
    /// or not an admin token is configured) or with an unknown token, 403 with a submit token,
    /// or with any token when no admin token is configured.
    /// Returns the admin token's label, for the moderation trail.
    pub fn check_admin(&self, headers: &HeaderMap) -> Result<String, Error> {
        let (role, label) = self.identify(headers);
        match role {
            Role::Admin => Ok(label.unwrap_or("admin").to_owned()),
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
#[derive(Debug, Clone)]
pub struct MaySubmit {
    /// The label of the token presented (`None` without one), which the run records.
    pub label: Option<String>,
}

impl<S: Send + Sync> FromRequestParts<S> for MaySubmit {
    type Rejection = Error;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Error> {
        let label = tokens_of(parts).check_submit(&parts.headers)?;
        Ok(MaySubmit { label })
    }
}

/// Extractor: the request carries the admin token (see [`Tokens::check_admin`]); who it is,
/// for the moderation trail.
#[derive(Debug, Clone)]
pub struct Admin {
    /// The admin token's label.
    pub label: String,
    /// Where the request came from, when it came through [`crate::serve_with`]: the
    /// connection's peer (`IP:PORT`), or `CLIENT via IP:PORT` when a trusted proxy
    /// (`--trusted-proxy`) forwarded it for another client.
    pub peer: Option<String>,
}

impl<S: Send + Sync> FromRequestParts<S> for Admin {
    type Rejection = Error;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Error> {
        let label = tokens_of(parts).check_admin(&parts.headers)?;
        let peer = parts
            .extensions
            .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
            .map(|c| c.0);
        let client = parts.extensions.get::<crate::limits::client::Client>();
        Ok(Admin {
            label,
            peer: peer.map(|p| origin(p, client.map(|c| c.addr))),
        })
    }
}

/// The trail's "from where": the peer, and the client a trusted proxy named when it is
/// another address.
fn origin(peer: std::net::SocketAddr, client: Option<std::net::IpAddr>) -> String {
    match client {
        Some(c) if c != peer.ip().to_canonical() => format!("{c} via {peer}"),
        _ => peer.to_string(),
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

    /// The trail names the forwarded client only when a trusted proxy named another address.
    #[test]
    fn the_trail_names_the_forwarded_client_and_its_proxy() {
        let peer: std::net::SocketAddr = "10.0.0.5:4431".parse().expect("addr");
        assert_eq!(origin(peer, None), "10.0.0.5:4431");
        assert_eq!(origin(peer, Some(peer.ip())), "10.0.0.5:4431");
        let client = "203.0.113.7".parse().expect("ip");
        assert_eq!(origin(peer, Some(client)), "203.0.113.7 via 10.0.0.5:4431");
        let mapped: std::net::SocketAddr = "[::ffff:10.0.0.5]:4431".parse().expect("addr");
        assert_eq!(origin(mapped, Some(peer.ip())), "[::ffff:10.0.0.5]:4431");
    }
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
    fn tokens_carry_labels_given_or_derived_from_their_digest() {
        let labelled: Secret = "lab-7.b_x:submit-token-aaaaaaaa".parse().expect("token");
        assert_eq!(labelled.label(), "lab-7.b_x");
        let bare: Secret = "submit-token-aaaaaaaa".parse().expect("token");
        // sha256("submit-token-aaaaaaaa") starts with these 8 hex digits.
        let digest = Sha256::digest(b"submit-token-aaaaaaaa");
        let want = format!(
            "token-{:02x}{:02x}{:02x}{:02x}",
            digest[0], digest[1], digest[2], digest[3]
        );
        assert_eq!(bare.label(), want);
        // The label is not part of the token: both present the same bearer token.
        let t = Tokens {
            submit: vec![labelled],
            admin: Some("ops:admin-token-cccccccc".parse().expect("token")),
        };
        assert_eq!(
            t.identify(&with("Bearer submit-token-aaaaaaaa")),
            (Role::Submitter, Some("lab-7.b_x"))
        );
        assert_eq!(
            t.check_admin(&with("Bearer admin-token-cccccccc")).ok(),
            Some("ops".to_owned())
        );
        assert_eq!(
            t.check_submit(&with("Bearer submit-token-aaaaaaaa")).ok(),
            Some(Some("lab-7.b_x".to_owned()))
        );
        // Not a label (a space, too long): the whole text is the token, and must be one.
        let not_label = format!("{}:submit-token-aaaaaaaa", "l".repeat(MAX_LABEL_CHARS + 1));
        assert!(not_label
            .parse::<Secret>()
            .expect("a long token")
            .label()
            .starts_with("token-"));
        assert!(
            "lab:short".parse::<Secret>().is_err(),
            "the token after a label is checked"
        );
    }

    #[test]
    fn a_tokens_file_has_one_token_per_line_and_comments() {
        let text = "# lab machines\n\nlab-one:submit-token-aaaaaaaa\n  submit-token-bbbbbbbb  \n";
        let tokens = parse_tokens(text).expect("parses");
        assert_eq!(tokens.len(), 2);
        assert_eq!(tokens[0].label(), "lab-one");
        assert!(tokens[1].label().starts_with("token-"));
        let (line, why) =
            parse_tokens("# ok\nsubmit-token-aaaaaaaa\na-short-secret\n").expect_err("short token");
        assert_eq!(line, 3);
        assert!(!why.contains("a-short-secret"), "{why}");
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("tokens");
        std::fs::write(&path, "oops-a-secret\n").expect("write");
        let err = read_tokens_file(&path).expect_err("bad line").to_string();
        assert!(
            err.contains("line 1") && !err.contains("oops-a-secret"),
            "{err}"
        );
        assert!(read_tokens_file(&dir.path().join("missing")).is_err());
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
