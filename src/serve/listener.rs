//! The accept loop: HTTP/1.1 connections served by hyper, each wrapped so a
//! viewer that stops reading is disconnected.
//!
//! A stream body is only polled when hyper can write, so a viewer whose
//! socket stays full would never be noticed by the body itself. The stall
//! guard watches the socket instead: when a write or flush stays pending for
//! `stall_timeout`, the connection fails with `TimedOut` and hyper drops it.
//! Graceful shutdown stops accepting, lets stream bodies end themselves
//! (they watch the same shutdown token) and waits up to a grace period.

use super::tls::TlsSettings;
use axum::Router;
use hyper::Request;
use hyper::body::Incoming;
use hyper_util::rt::TokioIo;
use hyper_util::server::graceful::{GracefulShutdown, Watcher};
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpListener;
use tokio::time::{Instant, Sleep};
use tokio_util::sync::CancellationToken;
use tower::ServiceExt as _;

/// Largest request head accepted, bytes (hyper's own cap is larger).
pub const MAX_REQUEST_HEAD_BYTES: usize = 16 * 1024;

/// An I/O object whose writes fail after being pending for too long.
#[derive(Debug)]
pub struct StallGuard<T> {
    inner: T,
    timeout: Duration,
    timer: Pin<Box<Sleep>>,
    armed: bool,
    stalls: Arc<AtomicU64>,
}

impl<T> StallGuard<T> {
    pub fn new(inner: T, timeout: Duration, stalls: Arc<AtomicU64>) -> Self {
        Self { inner, timeout, timer: Box::pin(tokio::time::sleep(timeout)), armed: false, stalls }
    }

    /// Called when a write-side operation returned `Pending`: arms the timer
    /// on the first call and fails once it fires.
    fn stalled(&mut self, cx: &mut Context<'_>) -> Poll<io::Error> {
        if !self.armed {
            self.armed = true;
            let deadline = Instant::now() + self.timeout;
            self.timer.as_mut().reset(deadline);
        }
        ready!(self.timer.as_mut().poll(cx));
        self.stalls.fetch_add(1, Ordering::Relaxed);
        Poll::Ready(io::Error::new(io::ErrorKind::TimedOut, "viewer stopped accepting data"))
    }

    fn progressed<R>(&mut self, r: R) -> Poll<R> {
        self.armed = false;
        Poll::Ready(r)
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for StallGuard<T> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for StallGuard<T> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        let this = &mut *self;
        match Pin::new(&mut this.inner).poll_write(cx, buf) {
            Poll::Ready(r) => this.progressed(r),
            Poll::Pending => this.stalled(cx).map(Err),
        }
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = &mut *self;
        match Pin::new(&mut this.inner).poll_flush(cx) {
            Poll::Ready(r) => this.progressed(r),
            Poll::Pending => this.stalled(cx).map(Err),
        }
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = &mut *self;
        match Pin::new(&mut this.inner).poll_write_vectored(cx, bufs) {
            Poll::Ready(r) => this.progressed(r),
            Poll::Pending => this.stalled(cx).map(Err),
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Settings of the accept loop.
#[derive(Debug, Clone)]
pub struct ListenOptions {
    pub stall_timeout: Duration,
    pub shutdown_grace: Duration,
    /// Counts connections dropped by the stall guard.
    pub stalls: Arc<AtomicU64>,
    /// Serve HTTPS with this certificate instead of plain HTTP.
    pub tls: Option<TlsSettings>,
}

/// The connection's peer, as a request extension (the login limiter keys
/// on its IP address).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer(pub SocketAddr);

/// Longest a client may take to finish the TLS handshake.
pub const TLS_HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Serves `router` on `listener` until `shutdown` is cancelled, then waits
/// up to the grace period for open connections.
pub async fn serve(listener: TcpListener, router: Router, options: ListenOptions, shutdown: CancellationToken) {
    let graceful = GracefulShutdown::new();
    let acceptor = options.tls.as_ref().map(TlsSettings::acceptor);
    loop {
        let (stream, peer) = tokio::select! {
            biased;
            _ = shutdown.cancelled() => break,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // EMFILE and friends: back off instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
        };
        let _ = stream.set_nodelay(true);
        let (service, watcher, stalls) = (router.clone(), graceful.watcher(), Arc::clone(&options.stalls));
        let stall_timeout = options.stall_timeout;
        match &acceptor {
            None => {
                tokio::spawn(serve_connection(StallGuard::new(stream, stall_timeout, stalls), service, peer, watcher));
            }
            Some(acceptor) => {
                // The handshake runs in the connection's task, so a slow
                // client cannot hold up the accept loop.
                let (acceptor, shutdown) = (acceptor.clone(), shutdown.clone());
                tokio::spawn(async move {
                    let handshake = tokio::time::timeout(TLS_HANDSHAKE_TIMEOUT, acceptor.accept(stream));
                    let tls = tokio::select! {
                        _ = shutdown.cancelled() => return,
                        done = handshake => match done {
                            Ok(Ok(tls)) => tls,
                            Ok(Err(e)) => return tracing::debug!(error = %e, "TLS handshake failed"),
                            Err(_) => return tracing::debug!("TLS handshake timed out"),
                        },
                    };
                    serve_connection(StallGuard::new(tls, stall_timeout, stalls), service, peer, watcher).await;
                });
            }
        }
    }
    drop(listener);
    tokio::select! {
        _ = graceful.shutdown() => tracing::debug!("all connections closed"),
        _ = tokio::time::sleep(options.shutdown_grace) => tracing::warn!("connections still open after the grace period"),
    }
}

/// One HTTP/1.1 connection over `io` from `peer`, watched for graceful
/// shutdown. Every request carries the [`Peer`].
async fn serve_connection<IO>(io: StallGuard<IO>, router: Router, peer: SocketAddr, watcher: Watcher)
where
    IO: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let service = TowerToHyperService::new(router.map_request(move |mut request: Request<Incoming>| {
        request.extensions_mut().insert(Peer(peer));
        request
    }));
    let conn = hyper::server::conn::http1::Builder::new()
        .max_buf_size(MAX_REQUEST_HEAD_BYTES.max(8192))
        .header_read_timeout(Duration::from_secs(10))
        .timer(hyper_util::rt::TokioTimer::new())
        .serve_connection(TokioIo::new(io), service);
    if let Err(e) = watcher.watch(conn).await {
        tracing::debug!(error = %e, "connection ended with an error");
    }
}
