//! Who a request comes from: the connection's peer, or behind a trusted reverse proxy the
//! client that proxy names in `X-Forwarded-For` or `Forwarded`, and the network that
//! per-address limits count it under (an IPv4 address, an IPv6 /64).
//!
//! A forwarded header is taken only from a peer inside a `--trusted-proxy` network, and then
//! read from the right: each proxy appends the address it got the request from, so the
//! right-most hop that is not itself a trusted proxy is the client. Whatever stands left of it
//! was written by that client and proves nothing, so a client cannot choose its address by
//! sending the header itself.

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderMap, HeaderName};
use axum::middleware::Next;
use axum::response::Response;
use ipnet::IpNet;
use std::net::{IpAddr, Ipv6Addr, SocketAddr};
use std::sync::Arc;

/// Which header the trusted proxies write.
///
/// Only one is read: a proxy that sets one leaves the other as the client sent it, and reading
/// that one would let the client choose its address.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ProxyHeader {
    /// `X-Forwarded-For: client, proxy1, proxy2` (nginx, HAProxy, Caddy, Traefik).
    #[default]
    XForwardedFor,
    /// RFC 7239 `Forwarded: for=client, for="[2001:db8::1]:4711"`.
    Forwarded,
}

/// The reverse proxies whose forwarded header is believed.
#[derive(Debug, Clone, Default)]
pub struct TrustedProxies {
    pub nets: Vec<IpNet>,
    pub header: ProxyHeader,
}

impl TrustedProxies {
    /// Is `ip` one of the trusted proxies?
    pub fn trusts(&self, ip: IpAddr) -> bool {
        let ip = ip.to_canonical();
        self.nets.iter().any(|n| n.contains(&ip))
    }

    /// The client of a request that came from `peer` with `headers`: the peer itself unless it
    /// is trusted; else the right-most forwarded hop that is not trusted. A hop that is not an
    /// address (`unknown`, an obfuscated name, garbage) ends the walk at the trusted hop
    /// nearest to it: it cannot be told apart from another, so it is not believed either.
    pub fn client(&self, peer: IpAddr, headers: &HeaderMap) -> IpAddr {
        let mut client = peer.to_canonical();
        if !self.trusts(client) {
            return client;
        }
        let hops = match self.header {
            ProxyHeader::XForwardedFor => x_forwarded_for(headers),
            ProxyHeader::Forwarded => forwarded(headers),
        };
        for hop in hops.into_iter().rev() {
            let Some(ip) = hop else { return client };
            client = ip.to_canonical();
            if !self.trusts(client) {
                return client;
            }
        }
        client
    }
}

/// The network per-address limits count an address under: an IPv4 address alone, an IPv6
/// address's /64 (one subscriber's usual assignment, so an attacker with a /64 cannot become
/// 2^64 clients). IPv4-mapped IPv6 addresses (a server listening on `[::]`) count as IPv4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Network(IpAddr);

impl Network {
    pub fn of(ip: IpAddr) -> Network {
        match ip.to_canonical() {
            IpAddr::V4(v4) => Network(IpAddr::V4(v4)),
            IpAddr::V6(v6) => {
                let prefix = u128::from(v6) & !u128::from(u64::MAX);
                Network(IpAddr::V6(Ipv6Addr::from(prefix)))
            }
        }
    }
}

impl std::fmt::Display for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            IpAddr::V4(v4) => write!(f, "{v4}"),
            IpAddr::V6(v6) => write!(f, "{v6}/64"),
        }
    }
}

/// Where a request comes from, as the limits see it (a request extension, set by
/// [`resolve_client`] on requests that came over a connection).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Client {
    /// The connection's peer.
    pub peer: IpAddr,
    /// The client: the peer, or the address a trusted proxy forwarded.
    pub addr: IpAddr,
    /// What per-address limits count `addr` under.
    pub net: Network,
}

/// Middleware: records the request's [`Client`]. Requests without a peer address (in-process
/// calls, never over the network) get none, and no per-address limit applies to them.
pub async fn resolve_client(
    State(proxies): State<Arc<TrustedProxies>>,
    mut request: Request,
    next: Next,
) -> Response {
    if let Some(ConnectInfo(peer)) = request.extensions().get::<ConnectInfo<SocketAddr>>() {
        let peer = peer.ip().to_canonical();
        let addr = proxies.client(peer, request.headers());
        request.extensions_mut().insert(Client {
            peer,
            addr,
            net: Network::of(addr),
        });
    }
    next.run(request).await
}

/// The hops of every `X-Forwarded-For` header, in order (`None`: not an address).
fn x_forwarded_for(headers: &HeaderMap) -> Vec<Option<IpAddr>> {
    list_values(headers, &HeaderName::from_static("x-forwarded-for"))
        .map(|hop| hop.and_then(parse_node))
        .collect()
}

/// The `for=` node of every element of every `Forwarded` header, in order (`None`: an element
/// without one, or one that is not an address).
fn forwarded(headers: &HeaderMap) -> Vec<Option<IpAddr>> {
    list_values(headers, &axum::http::header::FORWARDED)
        .map(|element| {
            element?
                .split(';')
                .filter_map(|pair| pair.split_once('='))
                .find(|(name, _)| name.trim().eq_ignore_ascii_case("for"))
                .and_then(|(_, node)| parse_node(node))
        })
        .collect()
}

/// The comma-separated items of every `name` header in order; `None` for a header that is not
/// visible ASCII.
fn list_values<'h>(
    headers: &'h HeaderMap,
    name: &HeaderName,
) -> impl Iterator<Item = Option<&'h str>> {
    headers
        .get_all(name)
        .iter()
        .flat_map(|value| match value.to_str() {
            Ok(text) => text.split(',').map(Some).collect::<Vec<_>>(),
            Err(_) => vec![None],
        })
}

/// An address as proxies write it: `192.0.2.1`, `192.0.2.1:4711`, `2001:db8::1`,
/// `[2001:db8::1]:4711`, optionally in double quotes.
fn parse_node(node: &str) -> Option<IpAddr> {
    let node = node.trim();
    let node = node
        .strip_prefix('"')
        .and_then(|n| n.strip_suffix('"'))
        .unwrap_or(node);
    if let Ok(ip) = node.parse::<IpAddr>() {
        return Some(ip);
    }
    if let Ok(socket) = node.parse::<SocketAddr>() {
        return Some(socket.ip());
    }
    node.strip_prefix('[')
        .and_then(|n| n.strip_suffix(']'))
        .and_then(|n| n.parse::<Ipv6Addr>().ok())
        .map(IpAddr::V6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn ip(s: &str) -> IpAddr {
        s.parse().expect("ip")
    }

    fn proxies(nets: &[&str], header: ProxyHeader) -> TrustedProxies {
        TrustedProxies {
            nets: nets.iter().map(|n| n.parse().expect("cidr")).collect(),
            header,
        }
    }

    fn headers(name: &str, values: &[&str]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for v in values {
            h.append(
                HeaderName::from_bytes(name.as_bytes()).expect("name"),
                HeaderValue::from_str(v).expect("value"),
            );
        }
        h
    }

    #[test]
    fn an_untrusted_peer_is_the_client_whatever_it_claims() {
        let p = proxies(&["10.0.0.0/8"], ProxyHeader::XForwardedFor);
        let h = headers("x-forwarded-for", &["198.51.100.7"]);
        assert_eq!(p.client(ip("192.0.2.1"), &h), ip("192.0.2.1"));
        // No proxy configured: nobody is believed.
        let none = TrustedProxies::default();
        assert_eq!(none.client(ip("10.0.0.1"), &h), ip("10.0.0.1"));
    }

    #[test]
    fn the_right_most_untrusted_hop_is_the_client() {
        let p = proxies(
            &["10.0.0.0/8", "2001:db8:ffff::/48"],
            ProxyHeader::XForwardedFor,
        );
        // The client wrote "203.0.113.9" itself; the proxy appended the address it saw.
        let h = headers("x-forwarded-for", &["203.0.113.9, 198.51.100.7"]);
        assert_eq!(p.client(ip("10.1.2.3"), &h), ip("198.51.100.7"));
        // Two trusted proxies in a row, the list split over two header lines.
        let h = headers(
            "x-forwarded-for",
            &["203.0.113.9, 198.51.100.7", "10.9.9.9"],
        );
        assert_eq!(p.client(ip("10.1.2.3"), &h), ip("198.51.100.7"));
        // Every hop trusted: the left-most one.
        let h = headers("x-forwarded-for", &["10.3.3.3, 10.2.2.2"]);
        assert_eq!(p.client(ip("10.1.2.3"), &h), ip("10.3.3.3"));
        // No header: the proxy itself.
        assert_eq!(p.client(ip("10.1.2.3"), &HeaderMap::new()), ip("10.1.2.3"));
        // Garbage right of the client: the walk stops at the trusted hop nearest to it.
        let h = headers("x-forwarded-for", &["198.51.100.7, not-an-ip, 10.2.2.2"]);
        assert_eq!(p.client(ip("10.1.2.3"), &h), ip("10.2.2.2"));
        // IPv6 with brackets and a port, and an IPv4 with a port.
        let h = headers("x-forwarded-for", &["[2001:db8::17]:4711"]);
        assert_eq!(p.client(ip("2001:db8:ffff::1"), &h), ip("2001:db8::17"));
        let h = headers("x-forwarded-for", &["198.51.100.7:5000"]);
        assert_eq!(p.client(ip("10.1.2.3"), &h), ip("198.51.100.7"));
        // An IPv4-mapped peer is the IPv4 address it maps.
        let h = headers("x-forwarded-for", &["198.51.100.7"]);
        assert_eq!(p.client(ip("::ffff:10.1.2.3"), &h), ip("198.51.100.7"));
    }

    #[test]
    fn only_the_configured_header_is_read() {
        let xff = proxies(&["10.0.0.0/8"], ProxyHeader::XForwardedFor);
        let fwd = proxies(&["10.0.0.0/8"], ProxyHeader::Forwarded);
        let mut h = headers("forwarded", &["for=203.0.113.9"]);
        h.append("x-forwarded-for", HeaderValue::from_static("198.51.100.7"));
        assert_eq!(xff.client(ip("10.0.0.1"), &h), ip("198.51.100.7"));
        assert_eq!(fwd.client(ip("10.0.0.1"), &h), ip("203.0.113.9"));
    }

    #[test]
    fn forwarded_elements_are_read_like_rfc_7239_writes_them() {
        let p = proxies(&["10.0.0.0/8"], ProxyHeader::Forwarded);
        let h = headers(
            "forwarded",
            &[r#"for=203.0.113.9;proto=https, For="[2001:db8:cafe::17]:4711";by=10.0.0.1"#],
        );
        assert_eq!(p.client(ip("10.0.0.1"), &h), ip("2001:db8:cafe::17"));
        let h = headers("forwarded", &["for=198.51.100.7, proto=https;by=x"]);
        assert_eq!(p.client(ip("10.0.0.1"), &h), ip("10.0.0.1"), "no for=");
        let h = headers("forwarded", &["for=198.51.100.7, for=unknown"]);
        assert_eq!(p.client(ip("10.0.0.1"), &h), ip("10.0.0.1"), "unknown");
        let h = headers("forwarded", &[r#"for="198.51.100.7:80""#]);
        assert_eq!(p.client(ip("10.0.0.1"), &h), ip("198.51.100.7"));
    }

    /// What [`resolve_client`] records for a request from `peer` (none: in-process) that
    /// claims to come from 2001:db8::1, behind a proxy trusted on 10.0.0.0/8.
    async fn recorded(peer: Option<&str>) -> String {
        use tower::ServiceExt;
        let trusted = Arc::new(proxies(&["10.0.0.0/8"], ProxyHeader::XForwardedFor));
        let app = axum::Router::new()
            .route(
                "/",
                axum::routing::get(|request: Request| async move {
                    request.extensions().get::<Client>().map_or_else(
                        || "none".to_owned(),
                        |c| format!("{} {} {}", c.peer, c.addr, c.net),
                    )
                }),
            )
            .layer(axum::middleware::from_fn_with_state(
                trusted,
                resolve_client,
            ));
        let mut request = Request::builder()
            .uri("/")
            .header("x-forwarded-for", "2001:db8::1")
            .body(axum::body::Body::empty())
            .expect("request");
        if let Some(peer) = peer {
            let peer = SocketAddr::new(ip(peer), 40_000);
            request.extensions_mut().insert(ConnectInfo(peer));
        }
        let response = app.oneshot(request).await.expect("infallible");
        let body = axum::body::to_bytes(response.into_body(), 1024)
            .await
            .expect("body");
        String::from_utf8_lossy(&body).into_owned()
    }

    #[tokio::test]
    async fn every_request_over_a_connection_carries_its_client() {
        assert_eq!(
            recorded(Some("10.0.0.1")).await,
            "10.0.0.1 2001:db8::1 2001:db8::/64"
        );
        assert_eq!(
            recorded(Some("192.0.2.1")).await,
            "192.0.2.1 192.0.2.1 192.0.2.1"
        );
        assert_eq!(
            recorded(Some("::ffff:192.0.2.1")).await,
            "192.0.2.1 192.0.2.1 192.0.2.1"
        );
        assert_eq!(recorded(None).await, "none");
    }

    #[test]
    fn ipv6_counts_by_64_and_mapped_ipv4_as_ipv4() {
        let a = Network::of(ip("2001:db8:1:2:aaaa::1"));
        let b = Network::of(ip("2001:db8:1:2:ffff:ffff:ffff:ffff"));
        let c = Network::of(ip("2001:db8:1:3::1"));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.to_string(), "2001:db8:1:2::/64");
        assert_eq!(
            Network::of(ip("::ffff:192.0.2.1")),
            Network::of(ip("192.0.2.1"))
        );
        assert_ne!(Network::of(ip("192.0.2.1")), Network::of(ip("192.0.2.2")));
        assert_eq!(Network::of(ip("192.0.2.1")).to_string(), "192.0.2.1");
    }
}
