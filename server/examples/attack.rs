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
//! - `unread`: pipelined GETs of the OpenAPI document (`--frame`: of a stored frame of about
//!   7.8 MB) from 127.0.0.2, never read for `--wait` seconds; whether the server dropped the
//!   connection by then.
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
    /// `unread` asks for a stored frame of about 7.8 MB (stored first) instead of the OpenAPI
    /// document.
    #[arg(long)]
    frame: bool,
    /// The server's process id: `unread` reports its resident memory (Linux).
    #[arg(long)]
    pid: Option<u32>,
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

/// 127.0.0.N: the victim is 1, attackers 2 and up, the trusted proxy of `spoof` 5.
fn loopback(n: u8) -> IpAddr {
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
        loopback(1),
        server,
        "GET /healthz HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\r\n",
    )
    .await;
    println!(
        "victim 127.0.0.1 GET /healthz: {health} in {:.1} ms",
        ms(started)
    );
    let mut run = glperf_shared::fixture::realistic_runs(1, 7).remove(0);
    run.id = uuid::Uuid::new_v4();
    let body = serde_json::to_string(&run).expect("run");
    let started = Instant::now();
    let posted = exchange(
        loopback(1),
        server,
        &write_request("/api/v1/runs", None, None, &body),
    )
    .await;
    println!(
        "victim 127.0.0.1 POST /api/v1/runs: {posted} in {:.1} ms",
        ms(started)
    );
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
                let Ok(mut s) = connect_from(loopback(2), server).await else {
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
    println!("after 4 s: {} still sending", open.load(Ordering::SeqCst));
    for t in tasks {
        t.abort();
    }
}

async fn flood(server: SocketAddr, count: usize, addresses: u8) {
    let mut held = Vec::new();
    let mut refused = 0;
    let started = Instant::now();
    for i in 0..count {
        let from = loopback(2 + (i % usize::from(addresses.max(1))) as u8);
        match tokio::time::timeout(Duration::from_secs(1), connect_from(from, server)).await {
            Ok(Ok(s)) => held.push(s),
            _ => refused += 1,
        }
    }
    let took = started.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_secs(1)).await;
    // A connection the server closed reads end-of-file at once; one it has not accepted yet
    // (the kernel's queue) reads nothing, as one it keeps.
    let mut kept = 0;
    for s in &mut held {
        let mut b = [0u8; 1];
        if tokio::time::timeout(Duration::from_millis(2), s.read(&mut b))
            .await
            .is_err()
        {
            kept += 1;
        }
    }
    println!(
        "{count} idle connections from {addresses} address(es) in {took:.1} s: {} connected, \
         {refused} did not connect within 1 s, {kept} not closed by the server 1 s later",
        held.len()
    );
    victim(server).await;
}

/// Stores a run whose scene 1 names a 1400×1400 noise frame, and the frame (a PNG of about
/// 7.8 MB, near the 8 MiB limit); answers the frame's path.
async fn store_big_frame(server: SocketAddr) -> String {
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let pixels: Vec<u8> = (0..1400 * 1400 * 4)
        .map(|i| {
            if i % 4 == 3 {
                return 255;
            }
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect();
    let sha = glperf_shared::image::pixels_sha256(&pixels);
    let img = image::RgbaImage::from_raw(1400, 1400, pixels).expect("pixels");
    let png = glperf_server::images::png::encode(&img).expect("encode");
    let mut run = glperf_shared::fixture::realistic_runs(1, 11).remove(0);
    run.id = uuid::Uuid::new_v4();
    if let Some(scene) = run.scenes.iter_mut().find(|s| s.image.is_some()) {
        scene.image = Some(glperf_shared::ImageInfo {
            sha256: sha.clone(),
            nonfinite_pixels: 0,
        });
    }
    let body = serde_json::to_string(&run).expect("run");
    let posted = exchange(
        loopback(1),
        server,
        &write_request("/api/v1/runs", None, None, &body),
    )
    .await;
    let mut s = connect_from(loopback(1), server).await.expect("connect");
    let head = format!(
        "PUT /api/v1/images/{sha} HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\
         Content-Type: image/png\r\nContent-Length: {}\r\n\r\n",
        png.len()
    );
    s.write_all(head.as_bytes()).await.expect("write");
    s.write_all(&png).await.expect("write");
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(30), s.read_to_end(&mut got)).await;
    let put = String::from_utf8_lossy(&got)
        .lines()
        .next()
        .unwrap_or("")
        .to_owned();
    println!(
        "stored a run ({}) and a {} byte frame ({put})",
        posted
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        png.len()
    );
    format!("/api/v1/images/{sha}")
}

async fn unread(server: SocketAddr, wait_s: u64, frame: bool, pid: Option<u32>) {
    let path = if frame {
        store_big_frame(server).await
    } else {
        "/api/openapi.json".to_owned()
    };
    let size = answer_len(server, &path).await;
    rss(pid, "before");
    let mut s = connect_from(loopback(2), server).await.expect("connect");
    let one = format!("GET {path} HTTP/1.1\r\nHost: glperf\r\n\r\n");
    let requests = (32 << 20) / size.max(1) + 1;
    s.write_all(one.repeat(requests).as_bytes())
        .await
        .expect("write");
    println!(
        "{requests} pipelined GET {} ({size} bytes each) from 127.0.0.2, nothing read for {wait_s} s",
        if frame { "of the frame" } else { "/api/openapi.json" }
    );
    tokio::time::sleep(Duration::from_secs(1)).await;
    rss(pid, "1 s into the unread answers");
    tokio::time::sleep(Duration::from_secs(wait_s.saturating_sub(1))).await;
    rss(pid, &format!("{wait_s} s into the unread answers"));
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
        "then reading: {got} bytes of {} arrived, connection {}",
        requests * size,
        if closed {
            "closed by the server"
        } else {
            "still open"
        },
    );
}

/// Prints the server's resident memory, when its pid is known.
fn rss(pid: Option<u32>, when: &str) {
    let Some(pid) = pid else { return };
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    if let Some(line) = status.lines().find(|l| l.starts_with("VmRSS:")) {
        println!(
            "server {}, {when}",
            line.split_whitespace().collect::<Vec<_>>().join(" ")
        );
    }
}

/// The size of the body of `GET path`.
async fn answer_len(server: SocketAddr, path: &str) -> usize {
    let Ok(mut s) = connect_from(loopback(1), server).await else {
        return 0;
    };
    let request = format!("GET {path} HTTP/1.1\r\nHost: glperf\r\nConnection: close\r\n\r\n");
    let _ = s.write_all(request.as_bytes()).await;
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut got)).await;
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
            last = exchange(
                loopback(from),
                server,
                &write_request("/api/v1/runs", tok, None, "{}"),
            )
            .await;
        }
        println!("{count} writes, {label}, from 127.0.0.{from}: last answer {last}");
    }
    for (label, from, tok) in [("token A", 3, a), ("token A", 4, a), ("token B", 3, b)] {
        let mut statuses = Vec::new();
        for _ in 0..count {
            let answer = exchange(
                loopback(from),
                server,
                &write_request("/api/v1/runs", Some(tok), None, "{}"),
            )
            .await;
            statuses.push(answer.split_whitespace().nth(1).unwrap_or("-").to_owned());
        }
        println!(
            "{count} writes, {label}, from 127.0.0.{from}: {}",
            statuses.join(" ")
        );
    }
}

async fn spoof(server: SocketAddr, count: usize) {
    for (label, from) in [("untrusted peer", 2), ("trusted proxy", 5)] {
        let mut statuses = Vec::new();
        for i in 0..count {
            let xff = format!("198.51.100.{}", 1 + i % 250);
            let answer = exchange(
                loopback(from),
                server,
                &write_request("/api/v1/runs", None, Some(&xff), "{}"),
            )
            .await;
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
        Attack::Unread => unread(args.server, args.wait, args.frame, args.pid).await,
        Attack::Token => token(args.server, args.count, &args.token).await,
        Attack::Spoof => spoof(args.server, args.count).await,
    }
}
