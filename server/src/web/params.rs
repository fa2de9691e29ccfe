//! Query-string parameters of the pages.
//!
//! `/compare?gpu=A&gpu=B` repeats a key, which axum's `Query` (serde_urlencoded) cannot collect
//! into a list, so pages parse the raw query with this small decoder instead.

use std::fmt::Write as _;

/// Decoded `key=value` pairs in their order.
#[derive(Debug, Clone, Default)]
pub struct Params(Vec<(String, String)>);

impl Params {
    pub fn parse(query: Option<&str>) -> Self {
        let Some(q) = query else {
            return Params::default();
        };
        Params(
            q.split('&')
                .filter(|p| !p.is_empty())
                .map(|p| {
                    let (k, v) = p.split_once('=').unwrap_or((p, ""));
                    (decode(k), decode(v))
                })
                .collect(),
        )
    }

    /// The first non-empty value of `key`.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.0
            .iter()
            .find(|(k, v)| k == key && !v.is_empty())
            .map(|(_, v)| v.as_str())
    }

    /// Every non-empty value of `key`, in order.
    pub fn all(&self, key: &str) -> Vec<&str> {
        self.0
            .iter()
            .filter(|(k, v)| k == key && !v.is_empty())
            .map(|(_, v)| v.as_str())
            .collect()
    }

    /// The export format asked for with `format=csv|json`.
    pub fn format(&self) -> Format {
        match self.get("format") {
            Some("csv") => Format::Csv,
            Some("json") => Format::Json,
            _ => Format::Html,
        }
    }

    /// A query string of these parameters with `key` set to `value` (or removed if `None`),
    /// for links that change one setting and keep the others.
    pub fn with(&self, key: &str, value: Option<&str>) -> String {
        self.with_many(&[(key, value)])
    }

    /// Like [`Params::with`] for several keys at once.
    pub fn with_many(&self, changes: &[(&str, Option<&str>)]) -> String {
        let mut pairs: Vec<(&str, &str)> = self
            .0
            .iter()
            .filter(|(k, v)| !v.is_empty() && !changes.iter().any(|(c, _)| c == k))
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        for (k, v) in changes {
            if let Some(v) = v {
                pairs.push((k, v));
            }
        }
        encode_pairs(&pairs)
    }
}

/// What a page answers with: the page itself or an export of its table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Html,
    Csv,
    Json,
}

/// `?a=1&b=x%20y`, or an empty string for no pairs.
pub fn encode_pairs(pairs: &[(&str, &str)]) -> String {
    let mut out = String::new();
    for (i, (k, v)) in pairs.iter().enumerate() {
        out.push(if i == 0 { '?' } else { '&' });
        out.push_str(&encode(k));
        out.push('=');
        out.push_str(&encode(v));
    }
    out
}

/// Percent-encodes everything but unreserved characters (RFC 3986).
pub fn encode(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{:02X}", b);
        }
    }
    out
}

/// Decodes `+` and `%XX` (form encoding); malformed escapes are kept as they are, and invalid
/// UTF-8 is replaced rather than rejected.
pub fn decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < bytes.len() => match (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                (Some(h), Some(l)) => {
                    out.push(h * 16 + l);
                    i += 2;
                }
                _ => out.push(b'%'),
            },
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn hex(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_keys_are_kept_in_order() {
        let p = Params::parse(Some("gpu=a&gpu=b&suite=&gpu=c%20d&x"));
        assert_eq!(p.all("gpu"), vec!["a", "b", "c d"]);
        assert_eq!(p.get("suite"), None);
        assert_eq!(p.get("x"), None);
        assert_eq!(p.get("gpu"), Some("a"));
    }

    #[test]
    fn decoding_handles_plus_escapes_and_garbage() {
        assert_eq!(decode("a+b%2Bc"), "a b+c");
        assert_eq!(decode("%e2%98%85"), "★");
        assert_eq!(decode("100%"), "100%");
        assert_eq!(decode("%zz"), "%zz");
        assert_eq!(decode("%4"), "%4");
        assert_eq!(decode("%ff"), "\u{fffd}");
    }

    #[test]
    fn links_change_one_key_and_keep_the_rest() {
        let p = Params::parse(Some("suite=abc&vendor=AMD&sort=s1"));
        assert_eq!(
            p.with("sort", Some("name")),
            "?suite=abc&vendor=AMD&sort=name"
        );
        assert_eq!(p.with("vendor", None), "?suite=abc&sort=s1");
        assert_eq!(encode("a b&c/é"), "a%20b%26c%2F%C3%A9");
        assert_eq!(Params::parse(Some("format=csv")).format(), Format::Csv);
        assert_eq!(Params::parse(None).format(), Format::Html);
    }
}
