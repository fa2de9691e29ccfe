//! Submission against a real `glperf-server` on 127.0.0.1:0 (bound before it is spawned, so no
//! sleeps), the spool with the server down, and retries against a scripted HTTP peer.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::thread::JoinHandle;
use std::time::Duration;

use common::server::Server;
use glperf_agent::submit::{
    submit_run, upload_spool, Spool, SubmitConfig, SubmitError, SubmitOutcome, Submitter,
};
use glperf_shared::fixture::RunBuilder;
use glperf_shared::Run;

fn fast(server: &str) -> SubmitConfig {
    SubmitConfig {
        attempts: 3,
        first_delay: Duration::from_millis(20),
        timeout: Duration::from_secs(10),
        ..SubmitConfig::new(server)
    }
}

/// A realistic, valid run of all five scenes with a fresh id each call.
fn sample_run() -> Run {
    RunBuilder::new()
        .gpu(
            "Mesa",
            "llvmpipe (LLVM 19.1.1, 256 bits)",
            "4.5 (Core Profile) Mesa 24.2.8",
        )
        .seed(rand::random())
        .build()
}

fn body(run: &Run) -> Vec<u8> {
    serde_json::to_vec(run).expect("serialises")
}

#[test]
fn round_trip_and_idempotent_retry() {
    let server = Server::start();
    let submitter = Submitter::new(fast(&server.url())).expect("client");
    let run = sample_run();
    let first = submitter.post_run(run.id, &body(&run)).expect("accepted");
    assert_eq!(first.status, 201);
    assert_eq!(first.url, format!("{}/runs/{}", server.url(), run.id));

    // The same run again (a retry after a lost answer): 200, nothing duplicated.
    let again = submitter
        .post_run(run.id, &body(&run))
        .expect("accepted again");
    assert_eq!(again.status, 200);

    // The stored run reads back equal.
    let stored = server.stored_run(run.id);
    assert_eq!(stored.id, run.id);
    assert_eq!(stored.scenes.len(), 5);
    assert_eq!(stored.body_sha256(), run.body_sha256());
}

#[test]
fn a_4xx_is_not_retried_and_shows_the_servers_error() {
    let server = Server::start();
    let submitter = Submitter::new(fast(&server.url())).expect("client");
    let run = sample_run();
    submitter.post_run(run.id, &body(&run)).expect("accepted");

    // Same id, different body: 409 with the server's JSON error.
    let mut changed = run.clone();
    changed.scenes[0].compile_ms += 1.0;
    let e = submitter
        .post_run(changed.id, &body(&changed))
        .expect_err("conflict");
    match &e {
        SubmitError::Rejected {
            status,
            code,
            message,
            ..
        } => {
            assert_eq!(*status, 409);
            assert!(!code.is_empty() && code != "unparsed", "{code}");
            assert!(!message.is_empty());
        }
        other => panic!("expected a rejection, got {other:?}"),
    }
    assert!(e
        .to_string()
        .starts_with("the server rejected the run: HTTP 409"));

    // Not JSON at all: 400.
    let e = submitter
        .post_run(run.id, b"{ not json")
        .expect_err("malformed");
    assert!(
        matches!(e, SubmitError::Rejected { status: 400, .. }),
        "{e}"
    );
}

#[test]
fn server_down_spools_then_upload_sends_and_empties_the_spool() {
    // A port nothing listens on: bind, note the port, close.
    let port = TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let spool_dir = tempfile::tempdir().expect("tempdir");
    let spool = Spool::new(spool_dir.path().join("spool"));
    let down = Submitter::new(fast(&format!("http://127.0.0.1:{port}"))).expect("client");
    let run = sample_run();
    let outcome = submit_run(&down, &spool, run.id, &body(&run)).expect("spooled, not lost");
    let path = match outcome {
        SubmitOutcome::Spooled { path, error } => {
            assert!(
                matches!(error, SubmitError::Unreachable { attempts: 3, .. }),
                "{error}"
            );
            path
        }
        other => panic!("expected the run in the spool, got {other:?}"),
    };
    assert_eq!(path, spool.dir().join(format!("{}.json", run.id)));
    assert_eq!(std::fs::read(&path).expect("spooled body"), body(&run));

    // Upload while still down keeps it.
    let s = upload_spool(&down, &spool).expect("upload");
    assert_eq!((s.sent, s.rejected, s.kept), (0, 0, 1));
    assert_eq!(spool.list().expect("list").len(), 1);

    let server = Server::start();
    let up = Submitter::new(fast(&server.url())).expect("client");
    let s = upload_spool(&up, &spool).expect("upload");
    assert_eq!((s.sent, s.rejected, s.kept), (1, 0, 0));
    assert_eq!(s.urls, vec![format!("{}/runs/{}", server.url(), run.id)]);
    assert!(spool.list().expect("list").is_empty());
    let got =
        reqwest::blocking::get(format!("{}/api/v1/runs/{}", server.url(), run.id)).expect("get");
    assert_eq!(got.status(), 200);
}

#[test]
fn submit_run_clears_the_spool_on_success_and_sets_rejected_runs_aside() {
    let server = Server::start();
    let submitter = Submitter::new(fast(&server.url())).expect("client");
    let spool_dir = tempfile::tempdir().expect("tempdir");
    let spool = Spool::new(spool_dir.path());
    let run = sample_run();
    let outcome = submit_run(&submitter, &spool, run.id, &body(&run)).expect("submitted");
    assert!(
        matches!(outcome, SubmitOutcome::Sent(ref a) if a.status == 201),
        "{outcome:?}"
    );
    assert!(spool.list().expect("list").is_empty());

    let mut changed = run;
    changed.machine.cpu_cores = 3;
    let outcome = submit_run(&submitter, &spool, changed.id, &body(&changed)).expect("handled");
    assert!(
        matches!(outcome, SubmitOutcome::Rejected { .. }),
        "{outcome:?}"
    );
    assert!(spool.list().expect("list").is_empty());
    assert_eq!(spool.rejected().expect("list").len(), 1);
}

/// A scripted HTTP/1.1 peer: answers each request with the next (status, protocol header).
fn scripted(answers: Vec<(u16, Option<&'static str>)>) -> (String, JoinHandle<usize>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let handle = std::thread::spawn(move || {
        let mut served = 0;
        for (status, header) in answers {
            let (stream, _) = listener.accept().expect("accept");
            answer(stream, status, header);
            served += 1;
        }
        served
    });
    (url, handle)
}

fn answer(stream: TcpStream, status: u16, header: Option<&str>) {
    let mut reader = BufReader::new(stream);
    let mut length = 0usize;
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).expect("request line");
        let l = line.trim_end();
        if l.is_empty() {
            break;
        }
        if let Some((k, v)) = l.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                length = v.trim().parse().expect("length");
            }
        }
    }
    let mut body = vec![0; length];
    reader.read_exact(&mut body).expect("body");
    let payload = if status >= 400 {
        r#"{"error":{"code":"unavailable","message":"try later"}}"#.to_owned()
    } else {
        r#"{"id":"x","url":"/runs/x"}"#.to_owned()
    };
    let proto = header
        .map(|v| format!("x-glperf-protocol: {v}\r\n"))
        .unwrap_or_default();
    let mut stream = reader.into_inner();
    write!(
        stream,
        "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\n{proto}content-length: {}\r\nconnection: close\r\n\r\n{payload}",
        payload.len()
    )
    .expect("answer");
}

#[test]
fn five_hundreds_are_retried_with_backoff() {
    let (url, peer) = scripted(vec![(503, Some("1")), (502, None), (201, Some("1"))]);
    let submitter = Submitter::new(fast(&url)).expect("client");
    let id = uuid::Uuid::new_v4();
    let t = std::time::Instant::now();
    let accepted = submitter
        .post_run(id, b"{}")
        .expect("third attempt succeeds");
    assert_eq!(accepted.status, 201);
    assert_eq!(accepted.url, format!("{url}/runs/x"));
    assert_eq!(peer.join().expect("peer"), 3);
    // Waits of ~20 ms and ~40 ms (±25%).
    assert!(
        t.elapsed() >= Duration::from_millis(45),
        "{:?}",
        t.elapsed()
    );
}

#[test]
fn a_server_of_another_protocol_gets_a_clear_message() {
    let (url, peer) = scripted(vec![(201, Some("99"))]);
    let submitter = Submitter::new(fast(&url)).expect("client");
    let e = submitter
        .post_run(uuid::Uuid::new_v4(), b"{}")
        .expect_err("mismatch");
    assert!(matches!(e, SubmitError::Protocol(_)));
    assert!(
        e.to_string().contains("protocol 99, this agent speaks 1"),
        "{e}"
    );
    peer.join().expect("peer");

    let (url, peer) = scripted(vec![(404, None)]);
    let e = Submitter::new(fast(&url))
        .expect("client")
        .post_run(uuid::Uuid::new_v4(), b"{}")
        .expect_err("not glperf");
    assert!(e.to_string().contains("is it a glperf server"), "{e}");
    peer.join().expect("peer");
}

/// The server takes a frame only once a stored run names it: a frame whose run waits in the
/// spool is not sent (no request that could only fail), goes once its run is stored, and a
/// frame that no run names at all is dropped with a warning instead of retried for ever.
#[test]
fn frames_wait_in_the_spool_for_their_run() {
    use glperf_agent::frame::Frame;
    use glperf_agent::submit::send_spooled_images;
    let server = Server::start();
    let up = Submitter::new(fast(&server.url())).expect("client");
    let dir = tempfile::tempdir().expect("tempdir");
    let spool = Spool::new(dir.path());

    let mut run = sample_run();
    let (w, h) = (run.settings.width, run.settings.height);
    let pixels: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % 251) as u8, 9, 99, 255])
        .collect();
    let frame = Frame::new(1, w, h, pixels);
    run.scenes[0].image = Some(glperf_shared::ImageInfo {
        sha256: frame.sha256.clone(),
        nonfinite_pixels: 0,
    });
    let stray = Frame::new(2, w, h, vec![7; (w * h * 4) as usize]);
    assert_eq!(spool.save_frames(&[&frame, &stray]).len(), 2);
    spool.save(run.id, &body(&run)).expect("spooled run");

    // The run is still in the spool: its frame waits; the stray one is refused by the server
    // (no stored run names it) and dropped.
    let s = send_spooled_images(&up, &spool);
    assert_eq!(
        (s.sent, s.waiting, s.refused, s.kept),
        (0, 1, 1, 0),
        "{s:?}"
    );
    assert!(
        s.problems
            .iter()
            .any(|p| p.contains(&stray.sha256) && p.contains("names it")),
        "{:?}",
        s.problems
    );
    assert_eq!(
        spool.images().expect("list").len(),
        1,
        "the run's frame stays"
    );
    let image_url = format!("{}/api/v1/images/{}", server.url(), frame.sha256);
    assert_eq!(
        reqwest::blocking::get(&image_url).expect("get").status(),
        404
    );

    // Once the run is stored, its frame goes.
    let runs = upload_spool(&up, &spool).expect("upload");
    assert_eq!(runs.sent, 1);
    let s = send_spooled_images(&up, &spool);
    assert_eq!((s.sent, s.waiting, s.refused), (1, 0, 0), "{s:?}");
    assert!(spool.images().expect("list").is_empty());
    assert_eq!(
        reqwest::blocking::get(&image_url).expect("get").status(),
        200
    );
}
