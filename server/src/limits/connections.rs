//! Connections, for [`crate::serve_with`]'s accept loop: a global cap (the loop waits for a
//! free slot before it accepts, instead of spawning tasks without limit), a cap per peer
//! network (a connection beyond it is closed as soon as it is accepted), and a write timeout
//! (a client that stops reading an answer loses its connection, and the answer's memory with
//! it, instead of holding both for as long as it likes).
//!
//! A trusted proxy carries many clients over its connections, so the per-peer cap does not
//! apply to it; its clients are counted by the per-client request caps instead.

use super::client::{Network, TrustedProxies};
use super::in_flight::{Entered, PerKey};
use std::future::Future;
use std::io;
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::Sleep;

/// The connection caps of [`super::Limits`].
#[derive(Clone)]
pub struct Connections {
    all: Arc<Semaphore>,
    per_peer: PerKey<Network>,
    proxies: Arc<TrustedProxies>,
}

/// A connection's place under the caps, given back when it is dropped.
pub struct Admitted {
    _slot: OwnedSemaphorePermit,
    _peer: Option<Entered<Network>>,
}

impl Connections {
    pub fn new(max: usize, per_peer: usize, proxies: Arc<TrustedProxies>) -> Connections {
        Connections {
            all: Arc::new(Semaphore::new(max.max(1))),
            per_peer: PerKey::new(per_peer),
            proxies,
        }
    }

    /// Waits for a free connection slot (the global cap).
    pub async fn slot(&self) -> OwnedSemaphorePermit {
        match self.all.clone().acquire_owned().await {
            Ok(permit) => permit,
            // The semaphore is never closed.
            Err(_) => unreachable!("the connection semaphore is never closed"),
        }
    }

    /// Admits a connection from `peer` into `slot`, or `None` when its network already has
    /// as many connections as it may.
    pub fn admit(&self, slot: OwnedSemaphorePermit, peer: IpAddr) -> Option<Admitted> {
        let peer_entry = if self.proxies.trusts(peer) {
            None
        } else {
            Some(self.per_peer.enter(Network::of(peer))?)
        };
        Some(Admitted {
            _slot: slot,
            _peer: peer_entry,
        })
    }

    /// Connections open now from `peer`'s network (for tests).
    pub fn from_peer(&self, peer: IpAddr) -> usize {
        self.per_peer.count(Network::of(peer))
    }
}

/// A stream whose writes fail with [`io::ErrorKind::TimedOut`] once one has waited `timeout`
/// without the peer taking a byte. Any progress restarts the clock, so a slow reader is
/// served; one that stopped reading is not.
pub struct WriteTimeout<S> {
    inner: S,
    timeout: Duration,
    waiting: Option<Pin<Box<Sleep>>>,
}

impl<S> WriteTimeout<S> {
    pub fn new(inner: S, timeout: Duration) -> WriteTimeout<S> {
        WriteTimeout {
            inner,
            timeout,
            waiting: None,
        }
    }

    pub fn get_ref(&self) -> &S {
        &self.inner
    }

    /// Passes a ready result through (and stops the clock); a pending one starts the clock,
    /// and turns into an error when it runs out.
    fn watch<T>(
        &mut self,
        cx: &mut Context<'_>,
        polled: Poll<io::Result<T>>,
    ) -> Poll<io::Result<T>> {
        if polled.is_ready() {
            self.waiting = None;
            return polled;
        }
        let timeout = self.timeout;
        let waiting = self
            .waiting
            .get_or_insert_with(|| Box::pin(tokio::time::sleep(timeout)));
        match waiting.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                format!(
                    "the client took nothing of the answer for {} s",
                    timeout.as_secs_f64()
                ),
            ))),
            Poll::Pending => Poll::Pending,
        }
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for WriteTimeout<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for WriteTimeout<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_write(cx, buf);
        this.watch(cx, polled)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_write_vectored(cx, bufs);
        this.watch(cx, polled)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_flush(cx);
        this.watch(cx, polled)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_shutdown(cx);
        this.watch(cx, polled)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncWriteExt;

    #[tokio::test]
    async fn a_reader_that_stops_reading_loses_the_connection() {
        // A pipe with a 1 KiB buffer that nobody reads: the second KiB never goes.
        let (writer, _reader) = tokio::io::duplex(1024);
        let mut stream = WriteTimeout::new(writer, Duration::from_millis(200));
        stream.write_all(&[0; 1024]).await.expect("fits the buffer");
        let started = tokio::time::Instant::now();
        let err = stream.write_all(&[0; 1024]).await.expect_err("times out");
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
        let waited = started.elapsed();
        assert!(waited >= Duration::from_millis(200), "{waited:?}");
        assert!(waited < Duration::from_secs(2), "{waited:?}");
    }

    #[tokio::test]
    async fn a_slow_reader_is_served() {
        let (writer, mut reader) = tokio::io::duplex(1024);
        let mut stream = WriteTimeout::new(writer, Duration::from_millis(400));
        // The reader takes 1 KiB every 100 ms: never 400 ms without progress.
        let read = tokio::spawn(async move {
            let mut got = 0;
            let mut buf = [0; 1024];
            while got < 8192 {
                tokio::time::sleep(Duration::from_millis(100)).await;
                got += tokio::io::AsyncReadExt::read(&mut reader, &mut buf)
                    .await
                    .expect("read");
            }
            got
        });
        stream.write_all(&[0; 8192]).await.expect("served");
        assert_eq!(read.await.expect("join"), 8192);
    }

    #[test]
    fn a_network_gets_its_connections_and_trusted_proxies_any_number() {
        let proxies = Arc::new(TrustedProxies {
            nets: vec!["10.0.0.0/8".parse().expect("cidr")],
            ..TrustedProxies::default()
        });
        let c = Connections::new(100, 2, proxies);
        let slot = || c.all.clone().try_acquire_owned().expect("slot");
        let a: IpAddr = "2001:db8::1".parse().expect("ip");
        let b: IpAddr = "2001:db8::2".parse().expect("ip");
        let first = c.admit(slot(), a).expect("first");
        let _second = c.admit(slot(), b).expect("second, same /64");
        assert!(c.admit(slot(), a).is_none(), "third from the /64");
        assert_eq!(
            c.all.available_permits(),
            98,
            "the refused one's slot came back"
        );
        drop(first);
        assert_eq!(c.from_peer(a), 1);
        let proxy: IpAddr = "10.1.1.1".parse().expect("ip");
        let held: Vec<_> = (0..5)
            .map(|_| c.admit(slot(), proxy).expect("proxy"))
            .collect();
        assert_eq!(held.len(), 5);
        assert_eq!(c.from_peer(proxy), 0, "a trusted proxy is not counted");
    }
}
