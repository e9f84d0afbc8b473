//! The demo camera: a real MJPEG HTTP server that plays a [`Scene`] in real
//! time, so the proxy can pull from it exactly as from a network camera.
//!
//! # Endpoints (what the real cameras offer)
//!
//! * `GET /nphMotionJpeg?Resolution=640x480&Quality=Standard` (Panasonic):
//!   `Content-Type: multipart/x-mixed-replace; boundary=--myboundary`, and
//!   parts delimited by `--myboundary` lines with `Content-length` and
//!   `Content-type` part headers. This is how Panasonic cameras really
//!   behave, and it is *not* RFC 2046: the parameter already holds the two
//!   dashes, so a strict parser would look for `----myboundary` and never
//!   find it. Clients must accept a boundary parameter with or without the
//!   leading `--`.
//! * `GET /axis-cgi/mjpg/video.cgi` (Axis): `boundary=myboundary`, parts
//!   delimited by `--myboundary` (RFC 2046 conformant).
//! * `GET /SnapshotJPEG`, `/SnapShotJPEG`, `/axis-cgi/jpg/image.cgi`: the
//!   latest frame as `image/jpeg`.
//!
//! Query parameters (`Resolution`, `Quality`, `Framerate`) are accepted and
//! ignored: the scene is served at its own size and frame rate. An HTTP/1.0
//! request gets what a Panasonic sends, an HTTP/1.0 response whose body ends
//! when the connection closes; an HTTP/1.1 request gets a chunked body.
//! Response header names go out in lower case (hyper's way; HTTP header
//! names are case-insensitive); part headers are spelled as the vendor does.
//!
//! # Timing and fan-out
//!
//! One render loop, driven by the clock, renders and encodes frame
//! `floor(elapsed * fps) mod frame_count` once per tick (off the tokio
//! workers, on the blocking pool) and publishes it in a `watch` channel.
//! Every viewer sees the same sequence; a slow viewer gets the latest frame
//! when it is ready for one and skips the rest (counted). On shutdown the
//! stream bodies end, so the server's graceful shutdown completes.

use super::frame::{CAMERA_JPEG_QUALITY, camera_jpeg};
use super::scene::Scene;
use axum::Router;
use axum::body::Body;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use bytes::{Bytes, BytesMut};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

/// The delimiter line of both camera styles (without the CRLF).
pub const DELIMITER: &str = "--myboundary";
/// The Panasonic response's Content-Type: the boundary parameter includes the dashes.
pub const PANASONIC_CONTENT_TYPE: &str = "multipart/x-mixed-replace; boundary=--myboundary";
/// The Axis response's Content-Type.
pub const AXIS_CONTENT_TYPE: &str = "multipart/x-mixed-replace;boundary=myboundary";

/// One encoded frame as published to viewers.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// Clock tick number since start (gaps are ticks the renderer missed).
    pub seq: u64,
    /// Frame index in the scene.
    pub index: u32,
    pub jpeg: Bytes,
}

/// Counters of the demo camera.
#[derive(Debug, Default)]
pub struct CameraStats {
    frames_rendered: AtomicU64,
    parts_sent: AtomicU64,
    frames_skipped: AtomicU64,
}

/// A snapshot of [`CameraStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraCounts {
    /// Frames rendered and encoded by the render loop.
    pub frames_rendered: u64,
    /// Multipart parts written to viewers (all viewers together).
    pub parts_sent: u64,
    /// Frames a viewer missed because it was slower than the camera.
    pub frames_skipped: u64,
}

impl CameraStats {
    pub fn counts(&self) -> CameraCounts {
        CameraCounts {
            frames_rendered: self.frames_rendered.load(Ordering::Relaxed),
            parts_sent: self.parts_sent.load(Ordering::Relaxed),
            frames_skipped: self.frames_skipped.load(Ordering::Relaxed),
        }
    }
}

/// What the handlers share.
#[derive(Debug, Clone)]
pub struct CameraState {
    frames: watch::Receiver<Option<CameraFrame>>,
    shutdown: CancellationToken,
    stats: Arc<CameraStats>,
}

/// A running demo camera.
#[derive(Debug)]
pub struct DemoCamera {
    addr: SocketAddr,
    stats: Arc<CameraStats>,
    task: JoinHandle<std::io::Result<()>>,
}

impl DemoCamera {
    /// Binds `addr` (port 0 picks one) and serves `scene` until `shutdown`
    /// is cancelled. Frames are JPEG at [`CAMERA_JPEG_QUALITY`].
    pub async fn start(addr: SocketAddr, scene: Arc<Scene>, shutdown: CancellationToken) -> std::io::Result<Self> {
        Self::start_with_quality(addr, scene, CAMERA_JPEG_QUALITY, shutdown).await
    }

    /// [`DemoCamera::start`] with another JPEG quality (1..=100).
    pub async fn start_with_quality(
        addr: SocketAddr,
        scene: Arc<Scene>,
        quality: u8,
        shutdown: CancellationToken,
    ) -> std::io::Result<Self> {
        let listener = tokio::net::TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let stats = Arc::new(CameraStats::default());
        let (tx, rx) = watch::channel(None);
        let state = CameraState { frames: rx, shutdown: shutdown.clone(), stats: stats.clone() };
        let render = tokio::spawn(render_loop(scene, quality, tx, shutdown.clone(), stats.clone()));
        let app = router(state);
        let task = tokio::spawn(async move {
            let served = axum::serve(listener, app).with_graceful_shutdown(shutdown.cancelled_owned()).await;
            let _ = render.await;
            served
        });
        Ok(Self { addr, stats, task })
    }

    /// The address the camera listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn counts(&self) -> CameraCounts {
        self.stats.counts()
    }

    /// Waits until the server has shut down (after the token is cancelled).
    pub async fn join(self) -> std::io::Result<()> {
        match self.task.await {
            Ok(result) => result,
            Err(e) => Err(std::io::Error::other(format!("demo camera task failed: {e}"))),
        }
    }
}

/// Renders the clock's current frame once per tick and publishes it.
async fn render_loop(
    scene: Arc<Scene>,
    quality: u8,
    tx: watch::Sender<Option<CameraFrame>>,
    shutdown: CancellationToken,
    stats: Arc<CameraStats>,
) {
    let fps = scene.fps().max(1) as f64;
    let count = scene.frame_count().max(1) as u64;
    let mut interval = tokio::time::interval(Duration::from_secs_f64(1.0 / fps));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = tokio::time::Instant::now();
    loop {
        tokio::select! {
            biased;
            _ = shutdown.cancelled() => return,
            _ = interval.tick() => {}
        }
        let seq = (start.elapsed().as_secs_f64() * fps).floor() as u64;
        let index = (seq % count) as u32;
        let scene = scene.clone();
        let job = tokio::task::spawn_blocking(move || camera_jpeg(&scene.render_image(index), quality));
        let encoded = tokio::select! {
            biased;
            _ = shutdown.cancelled() => return,
            r = job => r,
        };
        match encoded {
            Ok(Ok(jpeg)) => {
                stats.frames_rendered.fetch_add(1, Ordering::Relaxed);
                tx.send_replace(Some(CameraFrame { seq, index, jpeg: Bytes::from(jpeg) }));
            }
            Ok(Err(e)) => tracing::warn!(frame = index, error = %e, "demo camera: encoding failed"),
            Err(e) => tracing::warn!(frame = index, error = %e, "demo camera: rendering failed"),
        }
    }
}

/// The camera's routes; the test seam.
pub fn router(state: CameraState) -> Router {
    Router::new()
        .route("/nphMotionJpeg", get(panasonic_stream))
        .route("/axis-cgi/mjpg/video.cgi", get(axis_stream))
        .route("/SnapshotJPEG", get(snapshot))
        .route("/SnapShotJPEG", get(snapshot))
        .route("/axis-cgi/jpg/image.cgi", get(snapshot))
        .with_state(state)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Style {
    Panasonic,
    Axis,
}

async fn panasonic_stream(State(state): State<CameraState>) -> Response {
    stream_response(state, Style::Panasonic)
}

async fn axis_stream(State(state): State<CameraState>) -> Response {
    stream_response(state, Style::Axis)
}

fn stream_response(state: CameraState, style: Style) -> Response {
    let content_type = match style {
        Style::Panasonic => PANASONIC_CONTENT_TYPE,
        Style::Axis => AXIS_CONTENT_TYPE,
    };
    let body = Body::from_stream(parts(state, style));
    ([(header::CONTENT_TYPE, content_type)], body).into_response()
}

/// One multipart part: delimiter line, part headers, JPEG, CRLF.
fn part(style: Style, jpeg: &Bytes) -> Bytes {
    let headers = match style {
        Style::Panasonic => {
            format!("{DELIMITER}\r\nContent-length: {}\r\nContent-type: image/jpeg\r\n\r\n", jpeg.len())
        }
        Style::Axis => format!("{DELIMITER}\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n", jpeg.len()),
    };
    let mut out = BytesMut::with_capacity(headers.len() + jpeg.len() + 2);
    out.extend_from_slice(headers.as_bytes());
    out.extend_from_slice(jpeg);
    out.extend_from_slice(b"\r\n");
    out.freeze()
}

/// The parts for one viewer: the latest frame, then each newer one it is
/// ready for, until shutdown.
fn parts(
    state: CameraState,
    style: Style,
) -> impl futures_util::Stream<Item = Result<Bytes, std::convert::Infallible>> {
    let CameraState { frames, shutdown, stats } = state;
    futures_util::stream::unfold(
        (frames, shutdown, stats, None::<u64>),
        move |(mut rx, shutdown, stats, last)| async move {
            let frame = if last.is_none() {
                let first = tokio::select! {
                    biased;
                    _ = shutdown.cancelled() => return None,
                    r = rx.wait_for(|f| f.is_some()) => r.ok().and_then(|f| f.clone()),
                };
                first?
            } else {
                tokio::select! {
                    biased;
                    _ = shutdown.cancelled() => return None,
                    r = rx.changed() => r.ok()?,
                }
                rx.borrow_and_update().clone()?
            };
            if let Some(prev) = last {
                let missed = frame.seq.saturating_sub(prev + 1);
                stats.frames_skipped.fetch_add(missed, Ordering::Relaxed);
            }
            stats.parts_sent.fetch_add(1, Ordering::Relaxed);
            Some((Ok(part(style, &frame.jpeg)), (rx, shutdown, stats, Some(frame.seq))))
        },
    )
}

async fn snapshot(State(state): State<CameraState>) -> Response {
    let mut rx = state.frames.clone();
    let frame = tokio::select! {
        biased;
        _ = state.shutdown.cancelled() => None,
        r = rx.wait_for(|f| f.is_some()) => r.ok().and_then(|f| f.clone()),
    };
    match frame {
        Some(f) => ([(header::CONTENT_TYPE, "image/jpeg")], f.jpeg).into_response(),
        None => (StatusCode::SERVICE_UNAVAILABLE, "camera is shutting down").into_response(),
    }
}
