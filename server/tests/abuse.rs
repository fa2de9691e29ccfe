//! What strangers cannot do to the server (docs/server.md, "Limits"): one address trickling
//! uploads, holding connections, never reading its answers or stalling its bodies takes
//! nothing from another address; writes are charged to the token that sent them, failed
//! authentication and DELETE are limited and logged, and a forwarded address is believed only
//! from a trusted proxy.
//!
//! The first half uses real sockets on loopback: attackers bind 127.0.0.2 and up (Linux routes
//! all of 127.0.0.0/8 to the loopback interface), the victim is 127.0.0.1. Every wait is
//! bounded. The second half sends requests through the router with the peer address set, as
//! the accept loop sets it.

mod api_support;
mod engines;

use api_support::*;
use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{header, Method, Request, StatusCode};
use glperf_server::auth::Tokens;
use glperf_server::limits::{Limits, ProxyHeader, TrustedProxies};
use glperf_server::Options;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

const SUBMIT_A: &str = "submit-token-aaaaaaaaaaaa";
const SUBMIT_B: &str = "submit-token-bbbbbbbbbbbb";
const ADMIN: &str = "admin-token-cccccccccccc";

fn ip(s: &str) -> IpAddr {
    s.parse().expect("ip")
}

/// A TCP connection to `server` from `from`.
async fn connect_from(from: IpAddr, server: &str) -> std::io::Result<TcpStream> {
    let socket = TcpSocket::new_v4()?;
    socket.bind(SocketAddr::new(from, 0))?;
    socket
        .connect(server.parse().expect("server address"))
        .await
}

/// The head of a run upload that announces `len` bytes of body.
fn upload_head(len: usize, extra: &str) -> String {
    format!(
        "POST /api/v1/runs HTTP/1.1\r\nHost: glperf\r\nContent-Type: application/json\r\n\
         Content-Length: {len}\r\n{extra}\r\n"
    )
}

/// Reads what the server answers on `stream` until it closes it or `within` passes.
async fn read_answer(stream: &mut TcpStream, within: Duration) -> (String, bool) {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (String::from_utf8_lossy(&got).into_owned(), true),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => return (String::from_utf8_lossy(&got).into_owned(), false),
        }
    }
}

/// An upload from `from` that sends its head, then a byte a second of a 200 kB body, until
/// the server closes it or the task is aborted. `open` counts those still sending.
fn trickle(
    from: IpAddr,
    server: String,
    open: Arc<AtomicUsize>,
    ready: tokio::sync::mpsc::Sender<()>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let Ok(mut stream) = connect_from(from, &server).await else {
            let _ = ready.send(()).await;
            return;
        };
        let sent = stream.write_all(upload_head(200_000, "").as_bytes()).await;
        let _ = ready.send(()).await;
        if sent.is_err() {
            return;
        }
        open.fetch_add(1, Ordering::SeqCst);
        let mut buf = [0u8; 256];
        loop {
            tokio::select! {
                // The server answered (429) or closed: this upload is over.
                _ = stream.read(&mut buf) => break,
                () = tokio::time::sleep(Duration::from_secs(1)) => {
                    if stream.write_all(b" ").await.is_err() { break; }
                }
            }
        }
        open.fetch_sub(1, Ordering::SeqCst);
    })
}

/// Starts `count` trickling uploads from `from` and waits until each has sent its head or
/// failed to connect.
async fn trickles(
    from: IpAddr,
    server: &TcpServer,
    count: usize,
) -> (Vec<tokio::task::JoinHandle<()>>, Arc<AtomicUsize>) {
    let open = Arc::new(AtomicUsize::new(0));
    let (ready, mut readied) = tokio::sync::mpsc::channel(count);
    let tasks: Vec<_> = (0..count)
        .map(|_| trickle(from, server.addr().to_owned(), open.clone(), ready.clone()))
        .collect();
    for _ in 0..count {
        tokio::time::timeout(Duration::from_secs(10), readied.recv())
            .await
            .expect("the uploads connect within 10 s");
    }
    (tasks, open)
}

fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .expect("client")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn six_hundred_trickling_uploads_from_one_address_take_nothing_from_another() {
    let db = engines::sqlite().await;
    // The defaults: what a server started without flags does.
    let server = TcpServer::start_with(&db.store, Options::default()).await;
    let (tasks, open) = trickles(ip("127.0.0.2"), &server, 600).await;
    // Let the server read every head it accepted.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let held = open.load(Ordering::SeqCst);
    let http = client();
    let started = Instant::now();
    let health = http
        .get(format!("{}/healthz", server.base))
        .send()
        .await
        .expect("healthz");
    let health_s = started.elapsed();
    assert_eq!(health.status(), StatusCode::OK);
    let started = Instant::now();
    let posted = server.post_run(&http, &sample_run()).await;
    let post_s = started.elapsed();
    assert_eq!(posted.status(), StatusCode::CREATED, "{held} uploads held");
    eprintln!("600 trickling uploads from 127.0.0.2 ({held} held open): /healthz {health_s:?}, POST {post_s:?}");
    assert!(
        health_s < Duration::from_secs(2),
        "/healthz took {health_s:?}"
    );
    assert!(post_s < Duration::from_secs(2), "POST took {post_s:?}");
    assert!(held >= 1, "the attack holds some uploads");
    assert!(
        held <= Limits::default().max_connections_per_address,
        "{held} uploads still open from one address"
    );
    // The uploads the server took are still being read: the attack was under way throughout.
    assert!(open.load(Ordering::SeqCst) >= 1);
    for t in &tasks {
        t.abort();
    }
    server.stop().await;
    db.finish().await;
}

#[tokio::test]
async fn a_stalled_body_is_answered_408_and_its_slot_freed() {
    let db = engines::sqlite().await;
    let options = Options {
        limits: Limits {
            body_chunk_timeout: Duration::from_millis(300),
            max_uploads_in_flight: 1,
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    let mut stalled = connect_from(ip("127.0.0.2"), server.addr())
        .await
        .expect("connect");
    stalled
        .write_all(format!("{}{{\"schema_version\"", upload_head(5000, "")).as_bytes())
        .await
        .expect("write");
    // While it stalls it holds the one upload slot.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let http = client();
    let busy = server.post_run(&http, &sample_run()).await;
    assert_eq!(busy.status(), StatusCode::SERVICE_UNAVAILABLE);
    let started = Instant::now();
    let (answer, closed) = read_answer(&mut stalled, Duration::from_secs(3)).await;
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("body_timeout"), "{answer}");
    assert!(closed, "the connection is closed after the 408");
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "{:?}",
        started.elapsed()
    );
    // The slot is free again.
    let posted = server.post_run(&http, &sample_run()).await;
    assert_eq!(posted.status(), StatusCode::CREATED);
    server.stop().await;
    db.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reads_never_wait_behind_uploads() {
    let db = engines::sqlite().await;
    let options = Options {
        limits: Limits {
            max_uploads_in_flight: 4,
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    // Four addresses, one stalled upload each: the upload budget is gone.
    let mut tasks = Vec::new();
    for n in 2..6 {
        let (t, _) = trickles(ip(&format!("127.0.0.{n}")), &server, 1).await;
        tasks.extend(t);
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let http = client();
    let refused = server.post_run(&http, &sample_run()).await;
    assert_eq!(refused.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert!(refused.headers().contains_key(header::RETRY_AFTER));
    let text = refused.text().await.expect("body");
    assert!(text.contains("uploads"), "{text}");
    for path in ["/healthz", "/api/v1/gpus", "/"] {
        let r = http
            .get(format!("{}{path}", server.base))
            .send()
            .await
            .expect("GET");
        assert_eq!(r.status(), StatusCode::OK, "{path}");
    }
    for t in &tasks {
        t.abort();
    }
    server.stop().await;
    db.finish().await;
}

#[tokio::test]
async fn one_address_gets_its_share_of_connections_and_no_more() {
    let db = engines::sqlite().await;
    let options = Options {
        limits: Limits {
            max_connections_per_address: 3,
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    let attacker = ip("127.0.0.2");
    let mut held = Vec::new();
    for _ in 0..3 {
        held.push(
            connect_from(attacker, server.addr())
                .await
                .expect("connect"),
        );
    }
    // The fourth is accepted by the kernel, then closed by the server before it says anything.
    let mut fourth = connect_from(attacker, server.addr())
        .await
        .expect("connect");
    let _ = fourth
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await;
    let (answer, closed) = read_answer(&mut fourth, Duration::from_secs(3)).await;
    assert!(closed && answer.is_empty(), "{closed} {answer:?}");
    // Another address is served.
    let r = client()
        .get(format!("{}/healthz", server.base))
        .send()
        .await
        .expect("healthz");
    assert_eq!(r.status(), StatusCode::OK);
    // One closes: the address may open one again.
    drop(held.pop());
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut again = connect_from(attacker, server.addr())
        .await
        .expect("connect");
    again
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .expect("write");
    let (answer, _) = read_answer(&mut again, Duration::from_secs(3)).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    drop(held);
    server.stop().await;
    db.finish().await;
}

#[tokio::test]
async fn the_accept_loop_waits_at_the_global_connection_cap() {
    let db = engines::sqlite().await;
    let options = Options {
        limits: Limits {
            max_connections: 2,
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    let first = connect_from(ip("127.0.0.2"), server.addr())
        .await
        .expect("connect");
    let second = connect_from(ip("127.0.0.3"), server.addr())
        .await
        .expect("connect");
    tokio::time::sleep(Duration::from_millis(100)).await;
    // The kernel queues a third; the server does not take it while two are open.
    let mut third = connect_from(ip("127.0.0.4"), server.addr())
        .await
        .expect("connect");
    third
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .expect("write");
    let (answer, closed) = read_answer(&mut third, Duration::from_millis(500)).await;
    assert!(
        !closed && answer.is_empty(),
        "answered at the cap: {answer:?}"
    );
    drop(first);
    let (answer, _) = read_answer(&mut third, Duration::from_secs(3)).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    drop(second);
    server.stop().await;
    db.finish().await;
}

#[tokio::test]
async fn a_client_that_never_reads_its_answers_loses_the_connection() {
    let db = engines::sqlite().await;
    let options = Options {
        limits: Limits {
            write_timeout: Duration::from_millis(500),
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    let doc = client()
        .get(format!("{}/api/openapi.json", server.base))
        .send()
        .await
        .expect("doc")
        .bytes()
        .await
        .expect("body")
        .len();
    // Enough pipelined answers to fill both sockets' buffers many times over (32 MiB).
    let requests = (32 << 20) / doc + 1;
    let mut stream = connect_from(ip("127.0.0.2"), server.addr())
        .await
        .expect("connect");
    let one = "GET /api/openapi.json HTTP/1.1\r\nHost: x\r\n\r\n";
    stream
        .write_all(one.repeat(requests).as_bytes())
        .await
        .expect("write the requests");
    // Read nothing for well past the write timeout, then everything there is.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let mut got = 0usize;
    let mut buf = vec![0u8; 1 << 16];
    let closed = loop {
        match tokio::time::timeout(Duration::from_secs(5), stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => break true,
            Ok(Ok(n)) => got += n,
            Err(_) => break false,
        }
    };
    assert!(
        closed,
        "the server still holds the connection after {got} bytes"
    );
    assert!(
        got < requests * doc,
        "all {requests} answers ({got} bytes) arrived: nothing gave up"
    );
    server.stop().await;
    db.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn behind_a_trusted_proxy_the_in_flight_cap_counts_the_forwarded_client() {
    let db = engines::sqlite().await;
    let proxy = ip("127.0.0.2");
    let options = Options {
        limits: Limits {
            max_in_flight_per_client: 2,
            proxies: TrustedProxies {
                nets: vec![proxy.into()],
                header: ProxyHeader::XForwardedFor,
            },
            ..Limits::default()
        },
        ..Options::default()
    };
    let server = TcpServer::start_with(&db.store, options).await;
    // Two stalled uploads of client 198.51.100.1 through the proxy.
    let mut held = Vec::new();
    for _ in 0..2 {
        let mut s = connect_from(proxy, server.addr()).await.expect("connect");
        s.write_all(upload_head(1000, "X-Forwarded-For: 198.51.100.1\r\n").as_bytes())
            .await
            .expect("write");
        held.push(s);
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let through_proxy = |client: &str| {
        let head = format!(
            "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\nX-Forwarded-For: {client}\r\n\r\n"
        );
        let server = server.addr().to_owned();
        async move {
            let mut s = connect_from(proxy, &server).await.expect("connect");
            s.write_all(head.as_bytes()).await.expect("write");
            read_answer(&mut s, Duration::from_secs(3)).await.0
        }
    };
    let same = through_proxy("198.51.100.1").await;
    assert!(same.starts_with("HTTP/1.1 429"), "{same}");
    assert!(same.contains("too_many_in_flight"), "{same}");
    let other = through_proxy("198.51.100.2").await;
    assert!(other.starts_with("HTTP/1.1 200"), "{other}");
    // The proxy's own connections are not capped per address (it has 2 + these).
    drop(held);
    server.stop().await;
    db.finish().await;
}

// ---- Rates, through the router with a peer address ----

/// `request` as it arrives from `peer`.
fn from(peer: &str, mut request: Request<Body>) -> Request<Body> {
    let peer: SocketAddr = SocketAddr::new(ip(peer), 40_000);
    request.extensions_mut().insert(ConnectInfo(peer));
    request
}

fn write(method: Method, uri: &str, token: Option<&str>, forwarded: Option<&str>) -> Request<Body> {
    let mut r = Request::builder()
        .method(method)
        .uri(uri)
        .header(header::CONTENT_TYPE, "application/json");
    if let Some(t) = token {
        r = r.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    if let Some(f) = forwarded {
        r = r.header("x-forwarded-for", f);
    }
    // Not a run: answered 422 after the limits have charged it.
    r.body(Body::from("{}")).expect("request")
}

fn tokens() -> Tokens {
    Tokens {
        submit: vec![
            SUBMIT_A.parse().expect("token"),
            SUBMIT_B.parse().expect("token"),
        ],
        admin: Some(ADMIN.parse().expect("token")),
    }
}

/// Limits with a write burst of `burst` and a rate too slow to refill during a test.
fn slow(burst: f64) -> Limits {
    Limits {
        post_rate: glperf_server::config::MIN_POST_RATE,
        post_burst: burst,
        ..Limits::default()
    }
}

#[tokio::test]
async fn writes_are_charged_to_their_token_wherever_they_come_from() {
    let db = engines::sqlite().await;
    let app = router_with(
        &db.store,
        &Options {
            tokens: tokens(),
            limits: slow(2.0),
        },
    );
    let post = |peer: &str, token: &str| {
        from(peer, write(Method::POST, "/api/v1/runs", Some(token), None))
    };
    for _ in 0..2 {
        assert_eq!(
            send(&app, post("192.0.2.1", SUBMIT_A)).await.status,
            StatusCode::UNPROCESSABLE_ENTITY
        );
    }
    let r = send(&app, post("192.0.2.1", SUBMIT_A)).await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text);
    assert!(r.text.contains("this token"), "{}", r.text);
    assert!(r.headers.contains_key(header::RETRY_AFTER));
    // The same token from elsewhere: the same allowance.
    assert_eq!(
        send(&app, post("198.51.100.9", SUBMIT_A)).await.status,
        StatusCode::TOO_MANY_REQUESTS
    );
    // Another token from the same address: its own.
    assert_eq!(
        send(&app, post("192.0.2.1", SUBMIT_B)).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    db.finish().await;
}

#[tokio::test]
async fn anonymous_401s_never_use_an_agents_allowance() {
    let db = engines::sqlite().await;
    let app = router_with(
        &db.store,
        &Options {
            tokens: tokens(),
            limits: slow(2.0),
        },
    );
    for token in [None, Some("not-a-token-of-this-server")] {
        for _ in 0..5 {
            let r = send(
                &app,
                from(
                    "192.0.2.1",
                    write(Method::POST, "/api/v1/runs", token, None),
                ),
            )
            .await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text);
        }
    }
    // The agent on that address still has its whole burst.
    for _ in 0..2 {
        let r = send(
            &app,
            from(
                "192.0.2.1",
                write(Method::POST, "/api/v1/runs", Some(SUBMIT_A), None),
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text);
    }
    db.finish().await;
}

#[tokio::test]
async fn anonymous_writes_are_charged_per_address_and_ipv6_per_64() {
    let db = engines::sqlite().await;
    let app = router_with(
        &db.store,
        &Options {
            limits: slow(1.0),
            ..Options::default()
        },
    );
    let post = |peer: &str| from(peer, write(Method::POST, "/api/v1/runs", None, None));
    assert_eq!(
        send(&app, post("2001:db8:1:2::1")).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    // Another address of the same /64 shares the bucket.
    let r = send(&app, post("2001:db8:1:2:ffff::9")).await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS);
    assert!(r.text.contains("this address"), "{}", r.text);
    // The next /64 has its own, as has an IPv4 address.
    assert_eq!(
        send(&app, post("2001:db8:1:3::1")).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(
        send(&app, post("192.0.2.1")).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    // A token this server does not know (it needs none): charged to the address.
    let r = send(
        &app,
        from(
            "192.0.2.1",
            write(Method::POST, "/api/v1/runs", Some(SUBMIT_A), None),
        ),
    )
    .await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS);
    // Reads are never charged.
    for _ in 0..5 {
        let r = send(
            &app,
            from(
                "192.0.2.1",
                Request::builder()
                    .uri("/api/v1/gpus")
                    .body(Body::empty())
                    .expect("request"),
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::OK);
    }
    db.finish().await;
}

#[tokio::test]
async fn failed_authentication_is_limited_per_address_and_logged_without_the_token() {
    let db = engines::sqlite().await;
    let limits = Limits {
        auth_failure_rate: glperf_server::config::MIN_POST_RATE,
        auth_failure_burst: 3.0,
        ..Limits::default()
    };
    let app = router_with(
        &db.store,
        &Options {
            tokens: tokens(),
            limits,
        },
    );
    let (_guard, logs) = capture_logs();
    let guess = "guessed-token-0123456789";
    let attempt = |peer: &str, token: &str| {
        from(peer, write(Method::POST, "/api/v1/runs", Some(token), None))
    };
    for _ in 0..3 {
        assert_eq!(
            send(&app, attempt("192.0.2.66", guess)).await.status,
            StatusCode::UNAUTHORIZED
        );
    }
    let r = send(&app, attempt("192.0.2.66", guess)).await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text);
    assert!(r.text.contains("failed authentications"), "{}", r.text);
    // A submit token on the admin's DELETE is a failure too (403), limited alike.
    let r = send(
        &app,
        from(
            "192.0.2.66",
            write(Method::DELETE, "/api/v1/runs/x", Some(SUBMIT_A), None),
        ),
    )
    .await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS);
    // A valid token from that address is never refused for its neighbours' failures.
    let r = send(&app, attempt("192.0.2.66", SUBMIT_A)).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text);
    // Another address is not affected.
    assert_eq!(
        send(&app, attempt("192.0.2.67", guess)).await.status,
        StatusCode::UNAUTHORIZED
    );
    let log = logged(&logs);
    let lines: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("authentication failed"))
        .collect();
    assert_eq!(
        lines.len(),
        4,
        "three failures and the other address's:\n{log}"
    );
    assert!(lines[0].contains("client=192.0.2.66"), "{log}");
    assert!(lines[0].contains("status=401"), "{log}");
    assert!(lines[3].contains("client=192.0.2.67"), "{log}");
    assert!(
        !log.contains(guess) && !log.contains(SUBMIT_A),
        "a token reached the log:\n{log}"
    );
    db.finish().await;
}

#[tokio::test]
async fn deletes_are_limited_and_logged() {
    let db = engines::sqlite().await;
    let app = router_with(
        &db.store,
        &Options {
            tokens: tokens(),
            limits: slow(2.0),
        },
    );
    let (_guard, logs) = capture_logs();
    let delete = |token: Option<&str>| {
        from(
            "192.0.2.5",
            write(
                Method::DELETE,
                "/api/v1/runs/0b7e3c6a-5f49-4d0c-9d0e-4a4c2e1f0a11",
                token,
                None,
            ),
        )
    };
    for _ in 0..2 {
        assert_eq!(
            send(&app, delete(Some(ADMIN))).await.status,
            StatusCode::NOT_FOUND
        );
    }
    let r = send(&app, delete(Some(ADMIN))).await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text);
    // Without credentials: a failed authentication, not the admin's allowance.
    assert_eq!(
        send(&app, delete(None)).await.status,
        StatusCode::UNAUTHORIZED
    );
    let log = logged(&logs);
    let deletes: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("delete request"))
        .collect();
    assert_eq!(deletes.len(), 3, "two 404s and the 429:\n{log}");
    assert!(
        deletes.iter().all(|l| l.contains("client=192.0.2.5")),
        "{log}"
    );
    assert!(deletes[2].contains("status=429"), "{log}");
    assert!(
        log.lines()
            .any(|l| l.contains("authentication failed") && l.contains("method=DELETE")),
        "{log}"
    );
    assert!(!log.contains(ADMIN), "{log}");
    db.finish().await;
}

#[tokio::test]
async fn a_forwarded_address_is_believed_only_from_a_trusted_proxy() {
    let db = engines::sqlite().await;
    let limits = Limits {
        proxies: TrustedProxies {
            nets: vec!["10.0.0.0/8".parse().expect("cidr")],
            header: ProxyHeader::XForwardedFor,
        },
        ..slow(1.0)
    };
    let app = router_with(
        &db.store,
        &Options {
            limits,
            ..Options::default()
        },
    );
    let post =
        |peer: &str, xff: &str| from(peer, write(Method::POST, "/api/v1/runs", None, Some(xff)));
    let ok = StatusCode::UNPROCESSABLE_ENTITY;
    // Through the proxy each client has its own bucket.
    assert_eq!(
        send(&app, post("10.0.0.1", "198.51.100.1")).await.status,
        ok
    );
    assert_eq!(
        send(&app, post("10.0.0.1", "198.51.100.2")).await.status,
        ok
    );
    assert_eq!(
        send(&app, post("10.0.0.1", "198.51.100.1")).await.status,
        StatusCode::TOO_MANY_REQUESTS
    );
    // A client that writes its own X-Forwarded-For before the proxy's gains nothing.
    assert_eq!(
        send(&app, post("10.0.0.1", "203.0.113.7, 198.51.100.1"))
            .await
            .status,
        StatusCode::TOO_MANY_REQUESTS
    );
    // Straight from an untrusted peer the header is ignored: new claims, one bucket.
    assert_eq!(
        send(&app, post("192.0.2.9", "198.51.100.3")).await.status,
        ok
    );
    let r = send(&app, post("192.0.2.9", "198.51.100.4")).await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text);
    db.finish().await;
}
