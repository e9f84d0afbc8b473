//! The router and listener over real HTTP on 127.0.0.1, fed by a publisher
//! the test controls.

use super::*;
use crate::codec::{DecodeLimits, default_codec};
use crate::geometry::Ellipse;
use crate::masking::{DEFAULT_MASK_COLOR, Faces, MaskedFrame, MaskedImage};
use crate::pipeline::{Publisher, publish};
use futures_util::StreamExt;
use image::{Rgb, RgbImage};
use std::time::Instant;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

struct Server {
    base: String,
    publishers: Vec<Publisher>,
    state: Arc<AppState>,
    shutdown: CancellationToken,
    task: tokio::task::JoinHandle<()>,
}

struct Opts {
    cameras: &'static [&'static str],
    per_camera: usize,
    global: usize,
    stall: Duration,
    logins: ViewerLogins,
    tls: Option<super::tls::TlsSettings>,
    max_frame_age: Duration,
    keepalive: Duration,
    max_connections: usize,
    send_buffer_bytes: usize,
}

impl Default for Opts {
    fn default() -> Self {
        Self {
            cameras: &["lobby", "dock"],
            per_camera: 4,
            global: 8,
            stall: Duration::from_secs(10),
            logins: ViewerLogins::default(),
            tls: None,
            max_frame_age: Duration::from_millis(500),
            // Long enough that no test sees a keep-alive part unless it asks for one.
            keepalive: Duration::from_secs(3600),
            max_connections: 1024,
            send_buffer_bytes: super::listener::DEFAULT_SEND_BUFFER_BYTES,
        }
    }
}

async fn start(opts: Opts) -> Server {
    let metrics = Arc::new(Metrics::new());
    let mut publishers = Vec::new();
    let mut cameras = Vec::new();
    for id in opts.cameras {
        let (publisher, frames) = publish::channel();
        publishers.push(publisher);
        let status = Arc::new(CameraStatus::default());
        cameras.push(Arc::new(CameraEntry::new(id, frames, status, metrics.camera(id), opts.per_camera)));
    }
    let shutdown = CancellationToken::new();
    let stalls = Arc::new(AtomicU64::new(0));
    let state = Arc::new(AppState {
        default_camera: opts.cameras[0].to_string(),
        cameras,
        global_slots: Arc::new(Semaphore::new(opts.global)),
        metrics,
        ready_max_frame_age: opts.max_frame_age,
        stream_keepalive: opts.keepalive,
        codec: default_codec(),
        shutdown: shutdown.clone(),
        stalls: Arc::clone(&stalls),
        logins: opts.logins,
        login_limiter: Default::default(),
        admin: None,
    });
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let scheme = if opts.tls.is_some() { "https" } else { "http" };
    let base = format!("{scheme}://{}", listener.local_addr().unwrap());
    let options = ListenOptions {
        tls: opts.tls,
        max_connections: opts.max_connections,
        send_buffer_bytes: opts.send_buffer_bytes,
        ..ListenOptions::new(opts.stall, stalls, state.metrics.listener("viewer"))
    };
    let task = tokio::spawn(serve(listener, router(Arc::clone(&state)), options, shutdown.clone()));
    Server { base, publishers, state, shutdown, task }
}

/// A masked frame whose pixels encode `n` (so tests can tell frames apart).
fn masked(n: u8, width: u32, height: u32) -> MaskedFrame {
    let img = RgbImage::from_fn(width, height, |x, y| Rgb([n, (x % 256) as u8, (y % 256) as u8]));
    let faces = Faces::found_in(img.dimensions(), vec![Ellipse::new(10.0, 10.0, 5.0, 5.0)]);
    let m = MaskedImage::paint(img, &faces, DEFAULT_MASK_COLOR).unwrap();
    MaskedFrame::encode(&m, default_codec(), 90, n as u64, Instant::now()).unwrap()
}

fn client() -> reqwest::Client {
    reqwest::Client::builder().no_proxy().build().unwrap()
}

/// Reads multipart parts from a stream response, by Content-Length.
struct PartReader {
    stream: futures_util::stream::BoxStream<'static, reqwest::Result<bytes::Bytes>>,
    buf: Vec<u8>,
}

impl PartReader {
    fn new(resp: reqwest::Response) -> Self {
        Self { stream: resp.bytes_stream().boxed(), buf: Vec::new() }
    }

    async fn fill(&mut self) -> bool {
        match self.stream.next().await {
            Some(Ok(b)) => {
                self.buf.extend_from_slice(&b);
                true
            }
            _ => false,
        }
    }

    /// The next part's body, or `None` at the end of the stream.
    async fn next_part(&mut self) -> Option<Vec<u8>> {
        self.next_part_with_head().await.map(|(_, body)| body)
    }

    /// The next part's header block and body.
    async fn next_part_with_head(&mut self) -> Option<(String, Vec<u8>)> {
        loop {
            if let Some(end) = find(&self.buf, b"\r\n\r\n") {
                let head = String::from_utf8_lossy(&self.buf[..end]).to_string();
                assert!(head.trim_start().starts_with("--myboundary"), "part starts with the boundary: {head:?}");
                assert!(head.contains("Content-Type: image/jpeg"), "{head}");
                let len: usize = head
                    .lines()
                    .find_map(|l| l.strip_prefix("Content-Length: "))
                    .expect("Content-Length")
                    .trim()
                    .parse()
                    .unwrap();
                while self.buf.len() < end + 4 + len {
                    if !self.fill().await {
                        return None;
                    }
                }
                let body = self.buf[end + 4..end + 4 + len].to_vec();
                self.buf.drain(..end + 4 + len);
                return Some((head, body));
            }
            if !self.fill().await {
                return None;
            }
        }
    }
}

async fn json(r: reqwest::Response) -> serde_json::Value {
    serde_json::from_slice(&r.bytes().await.unwrap()).unwrap()
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn first_red(jpeg: &[u8]) -> u8 {
    let img = default_codec().decode(jpeg, &DecodeLimits::default()).unwrap().image;
    img.get_pixel(img.width() - 1, img.height() - 1).0[0]
}

#[tokio::test]
async fn snapshot_waits_for_a_frame_then_serves_the_newest() {
    let mut s = start(Opts::default()).await;
    let c = client();
    let r = c.get(format!("{}/cameras/lobby/snapshot.jpg", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 503);
    assert_eq!(r.headers()["retry-after"], "5");

    let f = masked(200, 64, 48);
    s.publishers[0].publish(f.clone());
    for path in
        ["/cameras/lobby/snapshot.jpg", "/SnapshotJPEG?Resolution=640x480", "/SnapShotJPEG", "/axis-cgi/jpg/image.cgi"]
    {
        let r = c.get(format!("{}{path}", s.base)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(r.headers()["content-type"], "image/jpeg");
        assert_eq!(r.headers()["cache-control"], "no-store, no-cache, must-revalidate");
        assert_eq!(r.bytes().await.unwrap().as_ref(), f.jpeg().as_ref(), "{path}");
    }
    let head = c.head(format!("{}/cameras/lobby/snapshot.jpg", s.base)).send().await.unwrap();
    assert_eq!(head.status(), 200);
    assert_eq!(head.headers()["content-length"], f.jpeg().len().to_string().as_str());
    assert!(head.bytes().await.unwrap().is_empty());

    let r = c.get(format!("{}/cameras/nope/snapshot.jpg", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 404);
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn stream_sends_every_new_frame_as_a_part() {
    let mut s = start(Opts::default()).await;
    s.publishers[1].publish(masked(10, 64, 48));
    let r = client().get(format!("{}/cameras/dock/stream.mjpg", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "multipart/x-mixed-replace; boundary=myboundary");
    assert_eq!(r.headers()["cache-control"], "no-store, no-cache, must-revalidate");
    let mut parts = PartReader::new(r);
    assert_eq!(first_red(&parts.next_part().await.unwrap()), 10, "starts with the current frame");
    for n in [20u8, 30, 40] {
        s.publishers[1].publish(masked(n, 64, 48));
        let part = parts.next_part().await.unwrap();
        assert!(first_red(&part).abs_diff(n) < 4, "frame {n}");
    }
    let text = client().get(format!("{}/metrics", s.base)).send().await.unwrap().text().await.unwrap();
    assert!(text.contains("respectful_viewers{camera=\"dock\"} 1"), "{text}");
    drop(parts);
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn vendor_stream_aliases_serve_the_default_camera() {
    let mut s = start(Opts::default()).await;
    s.publishers[0].publish(masked(77, 32, 32));
    for path in ["/nphMotionJpeg?Resolution=640x480&Quality=Standard&Framerate=5", "/axis-cgi/mjpg/video.cgi?fps=2"] {
        let r = client().get(format!("{}{path}", s.base)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        let mut parts = PartReader::new(r);
        assert!(first_red(&parts.next_part().await.unwrap()).abs_diff(77) < 4, "{path}");
    }
    let head = client().head(format!("{}/nphMotionJpeg", s.base)).send().await.unwrap();
    assert_eq!(head.status(), 200);
    assert!(head.headers()["content-type"].to_str().unwrap().starts_with("multipart/x-mixed-replace"));
    assert_eq!(head.headers().get("content-length"), None, "a stream has no length");
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn viewer_caps_answer_503_and_free_their_slot() {
    let s = start(Opts { per_camera: 1, global: 2, ..Opts::default() }).await;
    let c = client();
    let url = format!("{}/cameras/lobby/stream.mjpg", s.base);
    let first = c.get(&url).send().await.unwrap();
    assert_eq!(first.status(), 200);
    let second = c.get(&url).send().await.unwrap();
    assert_eq!(second.status(), 503);
    assert_eq!(second.headers()["retry-after"], "5");
    let other = c.get(format!("{}/cameras/dock/stream.mjpg", s.base)).send().await.unwrap();
    assert_eq!(other.status(), 200);
    drop(first);
    // The server notices the closed connection when it next writes: publish.
    let mut publishers = s.publishers;
    let mut freed = false;
    for n in 0..100u8 {
        publishers[0].publish(masked(n, 16, 16));
        tokio::time::sleep(Duration::from_millis(20)).await;
        if s.state.cameras[0].slots.available_permits() == 1 {
            freed = true;
            break;
        }
    }
    assert!(freed, "the slot of a viewer that left is given back");
    let again = c.get(&url).send().await.unwrap();
    assert_eq!(again.status(), 200);
    s.shutdown.cancel();
    drop(again);
    drop(other);
    s.task.await.unwrap();
}

#[tokio::test]
async fn shutdown_ends_open_streams() {
    let mut s = start(Opts::default()).await;
    s.publishers[0].publish(masked(1, 16, 16));
    let r = client().get(format!("{}/cameras/lobby/stream.mjpg", s.base)).send().await.unwrap();
    let mut parts = PartReader::new(r);
    assert!(parts.next_part().await.is_some());
    s.shutdown.cancel();
    let ended =
        tokio::time::timeout(Duration::from_secs(10), async { while parts.next_part().await.is_some() {} }).await;
    assert!(ended.is_ok(), "the stream body ends on shutdown");
    tokio::time::timeout(Duration::from_secs(10), s.task).await.expect("server stops").unwrap();
}

#[tokio::test]
async fn slow_viewer_is_skipped_then_dropped_and_never_slows_a_fast_one() {
    let mut s = start(Opts { stall: Duration::from_millis(400), ..Opts::default() }).await;
    // Noisy frames are large, so a viewer that does not read fills its socket quickly.
    let noisy = |n: u8| {
        let img = RgbImage::from_fn(320, 240, |x, y| {
            let h = (x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503) ^ n as u32) as u8;
            Rgb([n, h, h.wrapping_mul(7)])
        });
        let faces = Faces::found_in(img.dimensions(), Vec::new());
        let m = MaskedImage::paint(img, &faces, DEFAULT_MASK_COLOR).unwrap();
        MaskedFrame::encode(&m, default_codec(), 95, n as u64, Instant::now()).unwrap()
    };
    s.publishers[0].publish(noisy(0));
    // The slow viewer: a raw socket with a tiny receive buffer that never reads.
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    let addr: std::net::SocketAddr = s.base.trim_start_matches("http://").parse().unwrap();
    let mut slow = sock.connect(addr).await.unwrap();
    slow.write_all(b"GET /cameras/lobby/stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
    let fast = client().get(format!("{}/cameras/lobby/stream.mjpg", s.base)).send().await.unwrap();
    let mut parts = PartReader::new(fast);
    parts.next_part().await.unwrap();
    for n in 1..=60u8 {
        s.publishers[0].publish(noisy(n));
        let part = tokio::time::timeout(Duration::from_secs(10), parts.next_part())
            .await
            .expect("the fast viewer is not held up by the slow one")
            .unwrap();
        assert!(default_codec().decode(&part, &DecodeLimits::default()).is_ok());
        tokio::time::sleep(Duration::from_millis(15)).await;
    }
    let mut dropped = false;
    for _ in 0..100 {
        if s.state.stalls.load(std::sync::atomic::Ordering::Relaxed) > 0 {
            dropped = true;
            break;
        }
        s.publishers[0].publish(noisy(99));
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(dropped, "the viewer that stopped reading is disconnected");
    // Its socket is closed by the server: reading drains, then hits EOF or reset.
    let mut sink = vec![0u8; 1 << 16];
    let closed = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match slow.read(&mut sink).await {
                Ok(0) | Err(_) => break,
                Ok(_) => {}
            }
        }
    })
    .await;
    assert!(closed.is_ok());
    let text = client().get(format!("{}/metrics", s.base)).send().await.unwrap().text().await.unwrap();
    assert!(text.contains("respectful_viewer_stalls_total 1"), "{text}");
    s.shutdown.cancel();
    drop(parts);
    s.task.await.unwrap();
}

#[tokio::test]
async fn readyz_reports_each_camera_and_metrics_parse() {
    let mut s = start(Opts::default()).await;
    let c = client();
    let r = c.get(format!("{}/readyz", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 503);
    let body = json(r).await;
    assert_eq!(body["ready"], false);
    assert_eq!(body["cameras"][0]["reason"], "camera not connected");

    for (cam, p) in s.state.cameras.iter().zip(s.publishers.iter_mut()) {
        cam.status.set_connected(true);
        p.publish(masked(5, 16, 16));
        cam.status.masked_frame_published();
    }
    let r = c.get(format!("{}/readyz", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let body = json(r).await;
    assert_eq!(body["ready"], true);
    assert_eq!(body["cameras"][0]["state"], "live");
    let _ = c.get(format!("{}/cameras/lobby/snapshot.jpg", s.base)).send().await.unwrap().bytes().await;

    s.state.cameras[1].status.set_error("connection refused".into());
    let r = c.get(format!("{}/readyz", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 503);
    let body = json(r).await;
    assert_eq!(body["cameras"][0]["ready"], true);
    assert_eq!(body["cameras"][1]["reason"], "camera not connected: connection refused");
    assert_eq!(body["cameras"][1]["state"], "offline");

    tokio::time::sleep(Duration::from_millis(600)).await;
    let body = json(c.get(format!("{}/readyz", s.base)).send().await.unwrap()).await;
    assert!(body["cameras"][0]["reason"].as_str().unwrap().contains("old"), "{body}");
    assert_eq!(body["cameras"][0]["state"], "holding", "connected, but no recent masked frame");

    assert_eq!(c.get(format!("{}/healthz", s.base)).send().await.unwrap().status(), 200);
    let r = c.get(format!("{}/metrics", s.base)).send().await.unwrap();
    assert!(r.headers()["content-type"].to_str().unwrap().contains("openmetrics"));
    let text = r.text().await.unwrap();
    let lines: Vec<_> = text.lines().map(|l| Ok(l.to_string())).collect();
    let scrape = prometheus_parse::Scrape::parse(lines.into_iter()).expect("metrics parse");
    let sent = scrape
        .samples
        .iter()
        .find(|s| s.metric == "respectful_frames_sent_total" && s.labels.get("camera") == Some("lobby"))
        .expect("frames_sent sample");
    // OpenMetrics names the family without `_total`, so this parser sees the
    // sample as untyped; the value is what matters.
    let value = match sent.value {
        prometheus_parse::Value::Counter(v) | prometheus_parse::Value::Untyped(v) => v,
        ref other => panic!("{other:?}"),
    };
    assert!(value >= 1.0, "{value}");
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn page_shows_every_camera() {
    let s = start(Opts::default()).await;
    let r = client().get(format!("{}/", s.base)).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-security-policy"].to_str().unwrap().contains("default-src 'self'"));
    let html = r.text().await.unwrap();
    assert!(html.contains(r#"src="/cameras/lobby/stream.mjpg""#));
    assert!(html.contains(r#"src="/cameras/dock/stream.mjpg""#));
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn with_viewer_logins_everything_but_the_probes_asks_for_one() {
    let logins = ViewerLogins::new(vec![auth::ViewerLogin::new("guard", "night:shift")]);
    let mut s = start(Opts { logins, ..Opts::default() }).await;
    s.publishers[0].publish(masked(90, 32, 32));
    let c = client();
    let get = |path: &str| c.get(format!("{}{path}", s.base));
    for path in
        ["/", "/cameras/lobby/stream.mjpg", "/cameras/lobby/snapshot.jpg", "/nphMotionJpeg", "/metrics", "/nope"]
    {
        let r = get(path).send().await.unwrap();
        assert_eq!(r.status(), 401, "{path}");
        assert_eq!(r.headers()["www-authenticate"], "Basic realm=\"respectful\", charset=\"UTF-8\"", "{path}");
        let r = get(path).basic_auth("guard", Some("night")).send().await.unwrap();
        assert_eq!(r.status(), 401, "{path}: wrong password");
    }
    let head = c.head(format!("{}/SnapshotJPEG", s.base)).send().await.unwrap();
    assert_eq!(head.status(), 401, "HEAD too");
    assert_eq!(get("/healthz").send().await.unwrap().status(), 200, "liveness needs no login");
    assert_ne!(get("/readyz").send().await.unwrap().status(), 401, "readiness needs no login");

    let r = get("/cameras/lobby/snapshot.jpg").basic_auth("guard", Some("night:shift")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let r = get("/nphMotionJpeg").basic_auth("guard", Some("night:shift")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let mut parts = PartReader::new(r);
    assert!(first_red(&parts.next_part().await.unwrap()).abs_diff(90) < 4);
    let text = get("/metrics").basic_auth("guard", Some("night:shift")).send().await.unwrap().text().await.unwrap();
    assert!(text.contains("respectful_viewer_login_failures_total 6"), "{text}");
    drop(parts);
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn with_a_certificate_it_serves_https_only() {
    let dir = std::env::temp_dir().join(format!("respectful-serve-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (cert, key) = super::tls::tests::self_signed();
    std::fs::write(dir.join("cert.pem"), &cert).unwrap();
    std::fs::write(dir.join("key.pem"), &key).unwrap();
    let tls = super::tls::TlsSettings::load(&dir.join("cert.pem"), &dir.join("key.pem")).unwrap();
    let logins = ViewerLogins::new(vec![auth::ViewerLogin::new("guard", "pw")]);
    let mut s = start(Opts { tls: Some(tls), logins, ..Opts::default() }).await;
    assert!(s.base.starts_with("https://"));
    s.publishers[0].publish(masked(50, 32, 32));
    let trusting = reqwest::Client::builder()
        .no_proxy()
        .add_root_certificate(reqwest::Certificate::from_pem(cert.as_bytes()).unwrap())
        .build()
        .unwrap();
    let r = trusting.get(format!("{}/cameras/lobby/stream.mjpg", s.base)).basic_auth("guard", Some("pw")).send();
    let r = r.await.unwrap();
    assert_eq!(r.status(), 200);
    let mut parts = PartReader::new(r);
    assert!(first_red(&parts.next_part().await.unwrap()).abs_diff(50) < 4, "a masked frame over TLS");
    s.publishers[0].publish(masked(60, 32, 32));
    assert!(first_red(&parts.next_part().await.unwrap()).abs_diff(60) < 4);
    let health = trusting.get(format!("{}/healthz", s.base)).send().await.unwrap();
    assert_eq!(health.status(), 200);

    // Plain HTTP on the same port gets no answer; an untrusted certificate is refused.
    let plain = s.base.replacen("https://", "http://", 1);
    assert!(client().get(format!("{plain}/healthz")).send().await.is_err(), "no plain HTTP");
    assert!(client().get(format!("{}/healthz", s.base)).send().await.is_err(), "the self-signed cert is not trusted");
    // A client that never finishes its handshake does not hold up others.
    let stuck = tokio::net::TcpStream::connect(s.base.trim_start_matches("https://")).await.unwrap();
    assert_eq!(trusting.get(format!("{}/healthz", s.base)).send().await.unwrap().status(), 200);
    // Shutdown ends the open stream.
    s.shutdown.cancel();
    tokio::time::timeout(Duration::from_secs(10), async { while parts.next_part().await.is_some() {} })
        .await
        .expect("the TLS stream ends on shutdown");
    s.task.await.unwrap();
    drop(stuck);
}

#[tokio::test]
async fn an_address_that_keeps_failing_to_log_in_is_refused_for_a_while() {
    let logins = ViewerLogins::new(vec![auth::ViewerLogin::new("guard", "right")]);
    let s = start(Opts { logins, ..Opts::default() }).await;
    let c = client();
    let snapshot = format!("{}/SnapshotJPEG", s.base);
    for _ in 0..auth::MAX_LOGIN_FAILURES {
        let r = c.get(&snapshot).basic_auth("guard", Some("guess")).send().await.unwrap();
        assert_eq!(r.status(), 401);
    }
    let r = c.get(&snapshot).basic_auth("guard", Some("right")).send().await.unwrap();
    assert_eq!(r.status(), 429, "even the right password waits out the window");
    let wait: u64 = r.headers()["retry-after"].to_str().unwrap().parse().unwrap();
    assert!((1..=auth::LOGIN_FAILURE_WINDOW.as_secs()).contains(&wait), "{wait}");
    assert_eq!(c.get(format!("{}/healthz", s.base)).send().await.unwrap().status(), 200, "probes stay open");
    s.shutdown.cancel();
    s.task.await.unwrap();
}

/// The value of `name` in a part's header block.
fn part_header(head: &str, name: &str) -> Option<String> {
    head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.trim().eq_ignore_ascii_case(name).then(|| v.trim().to_string())
    })
}

/// A frame of noise: large as a JPEG, so sockets fill quickly.
fn noisy(n: u8) -> MaskedFrame {
    let img = RgbImage::from_fn(320, 240, |x, y| {
        let h = (x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503) ^ n as u32) as u8;
        Rgb([n, h, h.wrapping_mul(7)])
    });
    let faces = Faces::found_in(img.dimensions(), Vec::new());
    let m = MaskedImage::paint(img, &faces, DEFAULT_MASK_COLOR).unwrap();
    MaskedFrame::encode(&m, default_codec(), 95, n as u64, Instant::now()).unwrap()
}

#[tokio::test]
async fn a_slow_viewer_skips_to_the_newest_frame_and_stays_connected() {
    let stall = Duration::from_secs(3);
    let mut s = start(Opts { stall, send_buffer_bytes: 16 * 1024, ..Opts::default() }).await;
    s.publishers[0].publish(noisy(0));
    // A viewer that reads 2 KiB at a time with pauses: slow, but never stopped.
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    let addr: std::net::SocketAddr = s.base.trim_start_matches("http://").parse().unwrap();
    let mut slow = sock.connect(addr).await.unwrap();
    slow.write_all(b"GET /cameras/lobby/stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
    let mut published_bytes = 0;
    let mut got = Vec::new();
    let mut buf = vec![0u8; 2048];
    for n in 1..=40u8 {
        let f = noisy(n);
        published_bytes += f.jpeg().len();
        s.publishers[0].publish(f);
        for _ in 0..2 {
            let k = tokio::time::timeout(Duration::from_secs(30), slow.read(&mut buf)).await.unwrap().unwrap();
            got.extend_from_slice(&buf[..k]);
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    // Publishing stops; the viewer reads on until it has the newest frame.
    let want = b"X-Frame-Seq: 40\r\n";
    let reached = tokio::time::timeout(Duration::from_secs(60), async {
        while find(&got, want).is_none() {
            let k = slow.read(&mut buf).await.unwrap();
            assert!(k > 0, "the slow viewer was disconnected");
            got.extend_from_slice(&buf[..k]);
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await;
    assert!(reached.is_ok(), "the slow viewer never got the newest frame");
    let parts = got.windows(b"--myboundary\r\n".len()).filter(|w| w == b"--myboundary\r\n").count();
    assert!(parts < 41, "{parts} parts: frames were skipped");
    assert!(got.len() < published_bytes / 2, "{} of {published_bytes} bytes sent", got.len());
    assert_eq!(s.state.stalls.load(std::sync::atomic::Ordering::Relaxed), 0, "never dropped as a stall");
    let text = s.state.metrics.encode();
    let lag = text
        .lines()
        .find(|l| l.starts_with("respectful_frames_dropped_total{camera=\"lobby\",reason=\"viewer_lag\"}"))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap();
    assert!(lag > 0, "skipped frames are counted: {text}");
    assert_eq!(s.state.cameras[0].metrics.viewers(), 1);
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn during_an_outage_viewers_get_the_last_frame_again_then_blank_holds() {
    let mut s = start(Opts {
        keepalive: Duration::from_millis(100),
        max_frame_age: Duration::from_millis(400),
        ..Opts::default()
    })
    .await;
    s.publishers[0].publish(masked(200, 64, 48));
    let r = client().get(format!("{}/cameras/lobby/stream.mjpg", s.base)).send().await.unwrap();
    let mut parts = PartReader::new(r);
    let bound = Duration::from_secs(30);
    let (head, first) = tokio::time::timeout(bound, parts.next_part_with_head()).await.unwrap().unwrap();
    assert_eq!(part_header(&head, "X-Frame-Seq").as_deref(), Some("200"));
    // The camera sends nothing more: keep-alive parts follow, first the
    // last frame again, then (once it is older than the limit) holds.
    let (mut repeats, mut holds) = (0, 0);
    while holds < 3 {
        let (head, body) = tokio::time::timeout(bound, parts.next_part_with_head()).await.unwrap().unwrap();
        let age: u64 = part_header(&head, "X-Frame-Age-Ms").unwrap().parse().unwrap();
        if body == first {
            assert_eq!(holds, 0, "no repeat after a hold");
            assert!(age <= 400, "{age}");
            repeats += 1;
        } else {
            let img = default_codec().decode(&body, &DecodeLimits::default()).unwrap().image;
            assert_eq!(img.dimensions(), (64, 48), "a hold of the camera's size");
            assert!(img.pixels().all(|p| p.0.iter().all(|&c| c < 8)), "blank: no camera pixel");
            assert!(age > 400, "{age}");
            holds += 1;
        }
    }
    assert!(repeats >= 1);
    let text = s.state.metrics.encode();
    let counted = text
        .lines()
        .find(|l| l.starts_with("respectful_privacy_holds_total{camera=\"lobby\",reason=\"offline\"}"))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse::<u64>().ok());
    assert!(counted >= Some(3), "keep-alive holds are counted: {text}");
    // A new frame ends the outage for the viewer.
    s.publishers[0].publish(masked(201, 64, 48));
    loop {
        let (head, _) = tokio::time::timeout(bound, parts.next_part_with_head()).await.unwrap().unwrap();
        if part_header(&head, "X-Frame-Seq").as_deref() == Some("201") {
            break;
        }
    }
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn a_viewer_of_a_camera_that_never_sent_a_frame_gets_blank_holds() {
    let s = start(Opts { keepalive: Duration::from_millis(100), ..Opts::default() }).await;
    let r = client().get(format!("{}/cameras/dock/stream.mjpg", s.base)).send().await.unwrap();
    let mut parts = PartReader::new(r);
    let body = tokio::time::timeout(Duration::from_secs(30), parts.next_part()).await.unwrap().unwrap();
    let img = default_codec().decode(&body, &DecodeLimits::default()).unwrap().image;
    assert_eq!(img.dimensions(), super::stream::DEFAULT_HOLD_SIZE_PX);
    assert!(img.pixels().all(|p| p.0.iter().all(|&c| c < 8)));
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn snapshots_carry_their_age_and_answer_503_once_stale() {
    let mut s = start(Opts { max_frame_age: Duration::from_millis(300), ..Opts::default() }).await;
    let c = client();
    let url = format!("{}/cameras/lobby/snapshot.jpg", s.base);
    s.publishers[0].publish(masked(9, 16, 16));
    let r = c.get(&url).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let age: u64 = r.headers()[FRAME_AGE_HEADER].to_str().unwrap().parse().unwrap();
    assert!(age <= 300, "{age}");
    let modified = httpdate::parse_http_date(r.headers()["last-modified"].to_str().unwrap()).unwrap();
    assert!(modified <= std::time::SystemTime::now());
    tokio::time::sleep(Duration::from_millis(400)).await;
    let r = c.get(&url).send().await.unwrap();
    assert_eq!(r.status(), 503);
    assert_eq!(r.headers()["retry-after"], "5");
    let age: u64 = r.headers()[FRAME_AGE_HEADER].to_str().unwrap().parse().unwrap();
    assert!(age > 300, "{age}");
    s.shutdown.cancel();
    s.task.await.unwrap();
}

#[tokio::test]
async fn connections_over_the_cap_are_closed_at_once_and_counted() {
    let s = start(Opts { max_connections: 3, ..Opts::default() }).await;
    let addr: std::net::SocketAddr = s.base.trim_start_matches("http://").parse().unwrap();
    let metrics = s.state.metrics.listener("viewer");
    let mut idle = Vec::new();
    for _ in 0..3 {
        idle.push(tokio::net::TcpStream::connect(addr).await.unwrap());
    }
    // Wait until the server holds all three.
    let bound = Duration::from_secs(30);
    tokio::time::timeout(bound, async {
        while metrics.open_connections() < 3 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    let mut flood = Vec::new();
    for _ in 0..20 {
        flood.push(tokio::net::TcpStream::connect(addr).await.unwrap());
    }
    for mut extra in flood {
        let mut b = [0u8; 16];
        let read = tokio::time::timeout(bound, extra.read(&mut b)).await.expect("closed, not left hanging");
        assert!(matches!(read, Ok(0) | Err(_)), "{read:?}");
    }
    assert_eq!(metrics.refused(crate::metrics::ConnectionRefusal::MaxConnections), 20);
    assert_eq!(metrics.open_connections(), 3);
    // A slot that frees up is used again.
    drop(idle.pop());
    tokio::time::timeout(bound, async {
        while metrics.open_connections() > 2 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    assert_eq!(client().get(format!("{}/healthz", s.base)).send().await.unwrap().status(), 200);
    s.shutdown.cancel();
    drop(idle);
    s.task.await.unwrap();
}

#[tokio::test]
async fn the_health_router_answers_the_probes_only() {
    let s = start(Opts::default()).await;
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let options = ListenOptions::new(Duration::from_secs(5), Arc::default(), s.state.metrics.listener("health"));
    let task = tokio::spawn(serve(listener, health_router(Arc::clone(&s.state)), options, s.shutdown.clone()));
    let c = client();
    assert_eq!(c.get(format!("{base}/healthz")).send().await.unwrap().status(), 200);
    assert_eq!(c.get(format!("{base}/readyz")).send().await.unwrap().status(), 503);
    for path in ["/", "/metrics", "/cameras/lobby/snapshot.jpg", "/nphMotionJpeg"] {
        assert_eq!(c.get(format!("{base}{path}")).send().await.unwrap().status(), 404, "{path}");
    }
    s.shutdown.cancel();
    task.await.unwrap();
    s.task.await.unwrap();
}

mod query_props {
    use super::*;
    use axum::body::Body;
    use axum::http::Request;
    use http_body_util::BodyExt as _;
    use proptest::prelude::*;
    use tower::ServiceExt as _;

    const ROUTES: [&str; 9] = [
        "/",
        "/cameras/lobby/stream.mjpg",
        "/cameras/lobby/snapshot.jpg",
        "/nphMotionJpeg",
        "/axis-cgi/mjpg/video.cgi",
        "/SnapshotJPEG",
        "/axis-cgi/jpg/image.cgi",
        "/healthz",
        "/readyz",
    ];

    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("1e-20".to_string()),
            Just("NaN".to_string()),
            Just("-inf".to_string()),
            Just("0".to_string()),
            Just("640x480".to_string()),
            Just("Standard".to_string()),
            any::<f64>().prop_map(|f| f.to_string()),
            any::<u64>().prop_map(|n| n.to_string()),
            "[0-9x.eE+-]{0,12}",
            "[%&=;a-zA-Z0-9 ]{0,24}",
        ]
    }

    fn key() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("Framerate".to_string()),
            Just("fps".to_string()),
            Just("des_fps".to_string()),
            Just("Resolution".to_string()),
            Just("resolution".to_string()),
            Just("Quality".to_string()),
            Just("compression".to_string()),
            "[a-zA-Z_%]{0,8}",
        ]
    }

    fn query() -> impl Strategy<Value = String> {
        prop::collection::vec((key(), value()), 0..5)
            .prop_map(|pairs| pairs.into_iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join("&"))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]
        #[test]
        fn any_query_on_any_route_gets_a_sane_answer_and_leaves_no_viewer(
            route in 0..ROUTES.len(),
            query in query(),
            head in any::<bool>(),
        ) {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(async {
                let mut s = start(Opts::default()).await;
                s.publishers[0].publish(masked(1, 16, 16));
                let before = s.state.cameras[0].metrics.viewers();
                let uri = format!("{}?{}", ROUTES[route], query);
                let Ok(request) = Request::builder()
                    .method(if head { "HEAD" } else { "GET" })
                    .uri(&uri)
                    .body(Body::empty())
                else {
                    // Not a URI at all: nothing a client could send.
                    return Ok(());
                };
                let response = router(Arc::clone(&s.state)).oneshot(request).await.unwrap();
                let status = response.status().as_u16();
                prop_assert!([200, 400, 404, 503].contains(&status), "{uri}: {status}");
                if status == 200 && !head && route != 0 {
                    // A stream or snapshot starts with a frame at once.
                    let first = response.into_body().frame().await;
                    prop_assert!(matches!(first, Some(Ok(_))), "{uri}");
                } else {
                    drop(response);
                }
                prop_assert_eq!(s.state.cameras[0].metrics.viewers(), before, "{}", uri);
                s.shutdown.cancel();
                s.task.await.unwrap();
                Ok(())
            })?;
        }
    }
}
