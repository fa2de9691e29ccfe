//! Tries the attacks of docs/server.md's "Limits" against a running server and prints what it
//! answered: `cargo run --release -p glperf-server --example attack -- --server ADDR ATTACK`.
//! Attackers bind loopback addresses other than 127.0.0.1 (Linux routes all of 127.0.0.0/8 to
//! the loopback interface), the victim is 127.0.0.1; the server must listen on 127.0.0.1 (or
//! 0.0.0.0). docs/measurements.md records the commands and answers.
//!
//! - `trickle`: N uploads from 127.0.0.2, each a head announcing 200 kB and then a byte a
//!   second; meanwhile `/healthz` and a POST of a valid run from 127.0.0.1, timed.
//! - `flood`: N idle connections spread over K attacker addresses; how many the server keeps,
//!   and `/healthz` from 127.0.0.1, timed.
//! - `unread`: pipelined GETs of the OpenAPI document from 127.0.0.2, never read; whether the
//!   server drops the connection, and after how long.
//! - `token`: writes with the first `--token` from two addresses and with the second, and
//!   anonymous 401s first (start the server with two `--submit-token` and a small
//!   `--post-burst`).
//! - `spoof`: writes from 127.0.0.2 with a new `X-Forwarded-For` each time, then the same
//!   through a trusted proxy address (start the server with `--trusted-proxy 127.0.0.5` and a
//!   small `--post-burst`).

use clap::{Parser, ValueEnum};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

#[derive(Parser)]
struct Args {
    /// The server, `HOST:PORT`.
    #[arg(long, default_value = "127.0.0.1:8080")]
    server: SocketAddr,
    /// Uploads (`trickle`), connections (`flood`) or writes (`token`, `spoof`).
    #[arg(long, default_value_t = 600)]
    count: usize,
    /// Attacker addresses for `flood` (127.0.0.2 and on).
    #[arg(long, default_value_t = 1)]
    addresses: u8,
    /// Seconds `unread` leaves its answers unread (past the server's write timeout).
    #[arg(long, default_value_t = 15)]
    wait: u64,
    /// Submit tokens for `token` (two).
    #[arg(long)]
    token: Vec<String>,
    attack: Attack,
}

#[derive(Clone, Copy, ValueEnum)]
enum Attack {
    Trickle,
    Flood,
    Unread,
    Token,
    Spoof,
}

fn attacker(n: u8) -> IpAddr {
    IpAddr::V4(Ipv4Addr::new(127, 0, 0, n))
}

async fn connect_from(from: IpAddr, server: SocketAddr) -> std::io::Result<TcpStream> {
    let socket = TcpSocket::new_v4()?;
    socket.bind(SocketAddr::new(from, 0))?;
    socket.connect(server).await
}

/// Sends `request` from `from` and reads the answer's status line and body (5 s at most).
async fn exchange(from: IpAddr, server: SocketAddr, request: &str) -> String {
    let Ok(mut s) = connect_from(from, server).await else {
        return "connect failed".to_owned();
    };
    if s.write_all(request.as_bytes()).await.is_err() {
        return "write failed".to_owned();
    }
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut got)).await;
    let text = String::from_utf8_lossy(&got);
    let status = text.lines().next().unwrap_or("(no answer)").to_owned();
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("");
    format!("{status} {}", body.chars().take(120).collect::<String>())
}

fn write_request(path: &str, token: Option<&str>, forwarded: Option<&str>, body: &str) -> String {
    let mut head = format!(
        "POST {path} HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n",
        body.len()
    );
    if let Some(t) = token {
        head.push_str(&format!("Authorization: Bearer {t}\r\n"));
    }
    if let Some(f) = forwarded {
        head.push_str(&format!("X-Forwarded-For: {f}\r\n"));
    }
    format!("{head}\r\n{body}")
}

/// `/healthz` and a POST of a valid run from 127.0.0.1, each timed.
async fn victim(server: SocketAddr) {
    let started = Instant::now();
    let health = exchange(
        attacker(1),
        server,
        "GET /healthz HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\r\n",
    )
    .await;
    println!("victim 127.0.0.1 GET /healthz: {health} in {:.1} ms", ms(started));
    let mut run = glperf_shared::fixture::realistic_runs(1, 7).remove(0);
    run.id = uuid::Uuid::new_v4();
    let body = serde_json::to_string(&run).expect("run");
    let started = Instant::now();
    let posted = exchange(
        attacker(1),
        server,
        &write_request("/api/v1/runs", None, None, &body),
    )
    .await;
    println!("victim 127.0.0.1 POST /api/v1/runs: {posted} in {:.1} ms", ms(started));
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1000.0
}

async fn trickle(server: SocketAddr, count: usize) {
    let open = Arc::new(AtomicUsize::new(0));
    let answered = Arc::new(AtomicUsize::new(0));
    let tasks: Vec<_> = (0..count)
        .map(|_| {
            let (open, answered) = (open.clone(), answered.clone());
            tokio::spawn(async move {
                let Ok(mut s) = connect_from(attacker(2), server).await else {
                    return;
                };
                let head = "POST /api/v1/runs HTTP/1.1\r\nHost: glperf\r\n\
                            Content-Type: application/json\r\nContent-Length: 200000\r\n\r\n";
                if s.write_all(head.as_bytes()).await.is_err() {
                    return;
                }
                open.fetch_add(1, Ordering::SeqCst);
                let mut buf = [0u8; 512];
                loop {
                    tokio::select! {
                        read = s.read(&mut buf) => {
                            if matches!(read, Ok(n) if n > 0) {
                                answered.fetch_add(1, Ordering::SeqCst);
                            }
                            break;
                        }
                        () = tokio::time::sleep(Duration::from_secs(1)) => {
                            if s.write_all(b" ").await.is_err() { break; }
                        }
                    }
                }
                open.fetch_sub(1, Ordering::SeqCst);
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_secs(2)).await;
    println!(
        "{count} trickling uploads from 127.0.0.2: {} still sending after 2 s, {} answered \
         (429), the rest closed unanswered",
        open.load(Ordering::SeqCst),
        answered.load(Ordering::SeqCst)
    );
    victim(server).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    println!(
        "after 4 s: {} still sending",
        open.load(Ordering::SeqCst)
    );
    for t in tasks {
        t.abort();
    }
}

async fn flood(server: SocketAddr, count: usize, addresses: u8) {
    let mut held = Vec::new();
    let mut refused = 0;
    for i in 0..count {
        let from = attacker(2 + (i % usize::from(addresses.max(1))) as u8);
        match tokio::time::timeout(Duration::from_secs(1), connect_from(from, server)).await {
            Ok(Ok(s)) => held.push(s),
            _ => refused += 1,
        }
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    // A connection the server closed reads end-of-file at once.
    let mut kept = 0;
    for s in &mut held {
        let mut b = [0u8; 1];
        if tokio::time::timeout(Duration::from_millis(2), s.read(&mut b)).await.is_err() {
            kept += 1;
        }
    }
    println!(
        "{count} idle connections from {addresses} address(es): {} connected, {refused} failed \
         to connect, {kept} kept open by the server after 1 s",
        held.len()
    );
    victim(server).await;
}

async fn unread(server: SocketAddr, wait_s: u64) {
    let mut s = connect_from(attacker(2), server).await.expect("connect");
    let one = "GET /api/openapi.json HTTP/1.1\r\nHost: glperf\r\n\r\n";
    let requests = 500;
    s.write_all(one.repeat(requests).as_bytes())
        .await
        .expect("write");
    println!("{requests} pipelined GET /api/openapi.json from 127.0.0.2, nothing read for {wait_s} s");
    tokio::time::sleep(Duration::from_secs(wait_s)).await;
    let mut got = 0usize;
    let mut buf = vec![0u8; 1 << 16];
    let closed = loop {
        match tokio::time::timeout(Duration::from_secs(3), s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => break true,
            Ok(Ok(n)) => got += n,
            Err(_) => break false,
        }
    };
    println!(
        "then reading: {got} bytes of {requests} answers arrived, connection {}; \
         the document is {} bytes",
        if closed { "closed by the server" } else { "still open" },
        doc_len(server).await
    );
}

/// The size of the OpenAPI document's answer body.
async fn doc_len(server: SocketAddr) -> usize {
    let Ok(mut s) = connect_from(attacker(1), server).await else {
        return 0;
    };
    let _ = s
        .write_all(b"GET /api/openapi.json HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\r\n")
        .await;
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut got)).await;
    got.windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map_or(0, |head| got.len() - head - 4)
}

async fn token(server: SocketAddr, count: usize, tokens: &[String]) {
    let [a, b] = tokens else {
        panic!("give two --token values");
    };
    for (label, from, tok) in [
        ("anonymous", 3, None),
        ("unknown token", 3, Some("not-a-token-of-this-server")),
    ] {
        let mut last = String::new();
        for _ in 0..count {
            last = exchange(attacker(from), server, &write_request("/api/v1/runs", tok, None, "{}")).await;
        }
        println!("{count} writes, {label}, from 127.0.0.{from}: last answer {last}");
    }
    for (label, from, tok) in [
        ("token A", 3, a),
        ("token A", 4, a),
        ("token B", 3, b),
    ] {
        let mut statuses = Vec::new();
        for _ in 0..count {
            let answer = exchange(attacker(from), server, &write_request("/api/v1/runs", Some(tok), None, "{}")).await;
            statuses.push(answer.split_whitespace().nth(1).unwrap_or("-").to_owned());
        }
        println!("{count} writes, {label}, from 127.0.0.{from}: {}", statuses.join(" "));
    }
}

async fn spoof(server: SocketAddr, count: usize) {
    for (label, from) in [("untrusted peer", 2), ("trusted proxy", 5)] {
        let mut statuses = Vec::new();
        for i in 0..count {
            let xff = format!("198.51.100.{}", 1 + i % 250);
            let answer = exchange(attacker(from), server, &write_request("/api/v1/runs", None, Some(&xff), "{}")).await;
            statuses.push(answer.split_whitespace().nth(1).unwrap_or("-").to_owned());
        }
        println!(
            "{count} writes from 127.0.0.{from} ({label}), each with a new X-Forwarded-For: {}",
            statuses.join(" ")
        );
    }
}

#[tokio::main]
async fn main() {
    let args = Args::parse();
    match args.attack {
        Attack::Trickle => trickle(args.server, args.count).await,
        Attack::Flood => flood(args.server, args.count, args.addresses).await,
        Attack::Unread => unread(args.server, args.wait).await,
        Attack::Token => token(args.server, args.count, &args.token).await,
        Attack::Spoof => spoof(args.server, args.count).await,
    }
}
