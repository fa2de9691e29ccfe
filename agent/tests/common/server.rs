//! A real `glperf-server` for the submission tests: bound on 127.0.0.1:0 before it is spawned
//! (so no sleeps), on its own runtime thread with a fresh database, stopped on drop.

use std::net::{SocketAddr, TcpListener};
use std::thread::JoinHandle;

use glperf_shared::Run;

/// A real server on its own runtime thread, stopped on drop.
pub struct Server {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
    _db: tempfile::TempDir,
}

impl Server {
    pub fn start() -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        Self::start_on(listener)
    }

    pub fn start_on(listener: TcpListener) -> Self {
        let addr = listener.local_addr().expect("addr");
        listener.set_nonblocking(true).expect("nonblocking");
        let db_dir = tempfile::tempdir().expect("tempdir");
        let url = format!("sqlite://{}", db_dir.path().join("runs.db").display());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                let db = glperf_server::open_database(&url).await.expect("database");
                let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
                let state = glperf_server::AppState { db };
                glperf_server::serve(listener, state, async {
                    let _ = stopped.await;
                })
                .await
                .expect("serve");
            });
        });
        Self {
            addr,
            stop: Some(stop),
            thread: Some(thread),
            _db: db_dir,
        }
    }

    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// The run the server stored under `id`, read back through its API.
    pub fn stored_run(&self, id: uuid::Uuid) -> Run {
        #[derive(serde::Deserialize)]
        struct Detail {
            run: Run,
        }
        let detail: Detail = reqwest::blocking::get(format!("{}/api/v1/runs/{id}", self.url()))
            .expect("get")
            .json()
            .expect("a stored run");
        detail.run
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
