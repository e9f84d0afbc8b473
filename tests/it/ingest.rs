//! Camera ingest against fake cameras on loopback: every vendor quirk,
//! authentication, reconnects, timeouts and shutdown.

use crate::support::fake_camera::{DigestAlgo, FakeCamera, Style};
use crate::support::jpeg_frames;
use respectful::frame::Frame;
use respectful::ingest::{
    BackoffPolicy, CameraSource, Credentials, DisconnectReason, DropReason, FrameSink, IngestObserver, Resolution,
    SourceMode, Vendor, auth::AuthError, run_camera,
};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

/// Generous: these bound a hang, they do not measure speed.
const DEADLINE: Duration = Duration::from_secs(20);

struct ChannelSink(mpsc::UnboundedSender<Frame>);

impl FrameSink for ChannelSink {
    fn push(&self, frame: Frame) {
        let _ = self.0.send(frame);
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Obs {
    Connecting,
    Connected,
    Disconnected(DisconnectReason),
    BackingOff,
    Dropped(DropReason),
    Frame,
}

#[derive(Default)]
struct Recorder(Mutex<Vec<Obs>>);

impl Recorder {
    fn push(&self, o: Obs) {
        self.0.lock().unwrap().push(o);
    }

    fn events(&self) -> Vec<Obs> {
        self.0.lock().unwrap().clone()
    }

    fn reasons(&self) -> Vec<DisconnectReason> {
        self.events().into_iter().filter_map(|o| if let Obs::Disconnected(r) = o { Some(r) } else { None }).collect()
    }

    fn drops(&self) -> Vec<DropReason> {
        self.events().into_iter().filter_map(|o| if let Obs::Dropped(r) = o { Some(r) } else { None }).collect()
    }
}

impl IngestObserver for Recorder {
    fn connecting(&self) {
        self.push(Obs::Connecting);
    }
    fn connected(&self) {
        self.push(Obs::Connected);
    }
    fn disconnected(&self, reason: &DisconnectReason) {
        self.push(Obs::Disconnected(reason.clone()));
    }
    fn backing_off(&self, _delay: Duration) {
        self.push(Obs::BackingOff);
    }
    fn part_dropped(&self, reason: DropReason) {
        self.push(Obs::Dropped(reason));
    }
    fn frame_received(&self, _bytes: usize) {
        self.push(Obs::Frame);
    }
}

struct Running {
    frames: mpsc::UnboundedReceiver<Frame>,
    observer: Arc<Recorder>,
    shutdown: CancellationToken,
    task: tokio::task::JoinHandle<()>,
}

fn start(source: CameraSource) -> Running {
    let (tx, frames) = mpsc::unbounded_channel();
    let observer = Arc::new(Recorder::default());
    let shutdown = CancellationToken::new();
    let task = tokio::spawn({
        let (observer, shutdown) = (observer.clone(), shutdown.clone());
        async move { run_camera("cam-test", source, Arc::new(ChannelSink(tx)), observer, shutdown).await }
    });
    Running { frames, observer, shutdown, task }
}

impl Running {
    async fn frames(&mut self, n: usize) -> Vec<Frame> {
        let mut out = Vec::new();
        while out.len() < n {
            match tokio::time::timeout(DEADLINE, self.frames.recv()).await {
                Ok(Some(f)) => out.push(f),
                other => {
                    panic!("got {} of {n} frames ({other:?}); observer saw {:?}", out.len(), self.observer.events())
                }
            }
        }
        out
    }

    async fn wait_until(&self, what: &str, done: impl Fn(&Recorder) -> bool) {
        let waited = tokio::time::timeout(DEADLINE, async {
            while !done(&self.observer) {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        });
        if waited.await.is_err() {
            panic!("never saw {what}; observer saw {:?}", self.observer.events());
        }
    }

    /// Cancels and waits for `run_camera` to return.
    async fn stop(self) -> Arc<Recorder> {
        self.shutdown.cancel();
        tokio::time::timeout(DEADLINE, self.task).await.expect("run_camera ends after shutdown").unwrap();
        self.observer
    }
}

/// Short timeouts and backoff so reconnect tests run quickly.
fn source(url: reqwest::Url, mode: SourceMode) -> CameraSource {
    let mut s = CameraSource::new(url, mode);
    s.connect_timeout = Duration::from_secs(2);
    s.read_idle_timeout = Duration::from_secs(5);
    s.backoff = BackoffPolicy { initial_delay: Duration::from_millis(20), max_delay: Duration::from_millis(100) };
    s
}

/// One connection, `n` frames, each byte-identical to what the camera sent.
async fn delivers_identical_frames(style: Style) {
    let jpegs = jpeg_frames(4, 64, 48);
    let cam = FakeCamera::builder().style(style).frames(jpegs.clone()).start().await;
    let mut run = start(source(cam.url("/video.mjpg"), SourceMode::Stream));
    let frames = run.frames(8).await;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.jpeg, jpegs[i % 4], "{style:?}: frame {i} differs");
        assert_eq!((f.seq, f.connection), (i as u64, 1), "{style:?}");
    }
    let observer = run.stop().await;
    assert_eq!(observer.drops(), vec![], "{style:?}");
    assert_eq!(cam.connections(), 1, "{style:?}");
}

#[tokio::test]
async fn panasonic_style_dashed_boundary() {
    delivers_identical_frames(Style::Panasonic).await;
}

#[tokio::test]
async fn axis_style_with_content_length() {
    delivers_identical_frames(Style::Axis).await;
}

#[tokio::test]
async fn parts_without_content_length() {
    delivers_identical_frames(Style::NoContentLength).await;
}

#[tokio::test]
async fn a_lying_content_length() {
    delivers_identical_frames(Style::LyingContentLength).await;
}

#[tokio::test]
async fn chunked_transfer_encoding() {
    delivers_identical_frames(Style::Chunked).await;
}

#[tokio::test]
async fn missing_content_type_falls_back_to_detection() {
    delivers_identical_frames(Style::NoContentType).await;
}

#[tokio::test]
async fn http10_close_delimited_stream_then_reconnect() {
    let jpegs = jpeg_frames(3, 64, 48);
    let cam = FakeCamera::builder().style(Style::Http10).frames(jpegs.clone()).frames_per_connection(3).start().await;
    let mut run = start(source(cam.url("/"), SourceMode::Stream));
    let frames = run.frames(6).await;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.jpeg, jpegs[i % 3], "frame {i}: the last part before close must not be lost");
        assert_eq!((f.seq, f.connection), (i as u64, 1 + i as u64 / 3));
    }
    let observer = run.stop().await;
    assert!(observer.reasons().contains(&DisconnectReason::Ended));
    assert_eq!(observer.drops(), vec![]);
}

#[tokio::test]
async fn disconnect_then_reconnect_new_connection_seq_keeps_counting() {
    let jpegs = jpeg_frames(4, 32, 32);
    let cam = FakeCamera::builder().style(Style::Chunked).frames(jpegs.clone()).frames_per_connection(2).start().await;
    let mut run = start(source(cam.url("/"), SourceMode::Stream));
    let frames = run.frames(6).await;
    let connections: Vec<u64> = frames.iter().map(|f| f.connection).collect();
    assert_eq!(connections, vec![1, 1, 2, 2, 3, 3]);
    assert_eq!(frames.iter().map(|f| f.seq).collect::<Vec<_>>(), (0..6).collect::<Vec<_>>());
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.jpeg, jpegs[i % 4]);
    }
    let observer = run.stop().await;
    let events = observer.events();
    let connected = events.iter().filter(|o| **o == Obs::Connected).count();
    assert!(connected >= 3, "{events:?}");
    assert!(cam.connections() >= 3);
}

#[tokio::test]
async fn read_idle_timeout_reconnects() {
    let jpegs = jpeg_frames(2, 32, 32);
    let cam = FakeCamera::builder().style(Style::Axis).frames(jpegs).stall_after(2).start().await;
    let mut s = source(cam.url("/"), SourceMode::Stream);
    s.read_idle_timeout = Duration::from_millis(300);
    let mut run = start(s);
    let frames = run.frames(3).await;
    assert_eq!(frames.iter().map(|f| f.connection).collect::<Vec<_>>(), vec![1, 1, 2]);
    let observer = run.stop().await;
    assert!(observer.reasons().contains(&DisconnectReason::IdleTimeout { idle_ms: 300 }), "{:?}", observer.reasons());
}

#[tokio::test]
async fn digest_md5_challenge_then_success_and_stale_nonce_on_reconnect() {
    let jpegs = jpeg_frames(3, 32, 32);
    let cam = FakeCamera::builder()
        .style(Style::Axis)
        .frames(jpegs.clone())
        .digest("admin", "s3cret", DigestAlgo::Md5)
        .retire_nonces()
        .frames_per_connection(2)
        .start()
        .await;
    let mut s = source(Vendor::Panasonic.stream_url(&cam.url("/"), Resolution::VGA).unwrap(), SourceMode::Stream);
    s.auth = Some(Credentials::new("admin", "s3cret"));
    let mut run = start(s);
    let frames = run.frames(6).await;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.jpeg, jpegs[i % 3]);
    }
    let observer = run.stop().await;
    assert!(!observer.reasons().iter().any(|r| matches!(r, DisconnectReason::Auth(_))), "{:?}", observer.reasons());
    let requests = cam.requests();
    assert_eq!((requests[0].authorization.as_deref(), requests[0].status), (None, 401));
    assert_eq!(requests[1].status, 200);
    assert!(requests[1].authorization.as_deref().unwrap().starts_with("Digest username=\"admin\""));
    assert_eq!(requests[1].target, "/nphMotionJpeg?Resolution=640x480&Quality=Standard");
    // Reconnect: the preemptive answer meets stale=true, then succeeds.
    assert_eq!((requests[2].status, requests[3].status), (401, 200), "{requests:?}");
    assert!(requests[2].authorization.as_deref().unwrap().contains("nc=00000002"));
}

#[tokio::test]
async fn digest_sha256_snapshot_polling_reuses_the_nonce() {
    let jpegs = jpeg_frames(4, 32, 32);
    let cam = FakeCamera::builder()
        .style(Style::Snapshot)
        .frames(jpegs.clone())
        .digest("u", "p", DigestAlgo::Sha256)
        .start()
        .await;
    let url = Vendor::Axis.snapshot_url(&cam.url("/"), Resolution::VGA).unwrap();
    let mut s = source(url, SourceMode::Snapshot { interval: Duration::from_millis(20) });
    s.auth = Some(Credentials::new("u", "p"));
    let mut run = start(s);
    let frames = run.frames(5).await;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.jpeg, jpegs[i % 4]);
        assert_eq!((f.seq, f.connection), (i as u64, 1));
    }
    run.stop().await;
    let requests = cam.requests();
    assert!(requests.iter().all(|r| r.target == "/axis-cgi/jpg/image.cgi?resolution=640x480"));
    let unauthorized = requests.iter().filter(|r| r.status == 401).count();
    assert_eq!(unauthorized, 1, "only the first request is challenged: {requests:?}");
    assert!(requests[1].authorization.as_deref().unwrap().contains("algorithm=SHA-256"));
}

#[tokio::test]
async fn panasonic_snapshot_polling_without_auth() {
    let jpegs = jpeg_frames(2, 32, 32);
    let cam = FakeCamera::builder().style(Style::Snapshot).frames(jpegs.clone()).start().await;
    let url = Vendor::Panasonic.snapshot_url(&cam.url("/"), Resolution::VGA).unwrap();
    let mut run = start(source(url, SourceMode::Snapshot { interval: Duration::from_millis(10) }));
    let frames = run.frames(4).await;
    assert_eq!(frames.iter().map(|f| f.jpeg.to_vec()).collect::<Vec<_>>(), [jpegs.clone(), jpegs].concat());
    run.stop().await;
    assert!(cam.requests().iter().all(|r| r.target == "/SnapshotJPEG?Resolution=640x480"));
}

#[tokio::test]
async fn a_wrong_password_is_reported_and_retried_with_backoff() {
    let cam = FakeCamera::builder().style(Style::Axis).digest("admin", "right", DigestAlgo::Md5).start().await;
    let mut s = source(cam.url("/video?token=topsecret"), SourceMode::Stream);
    s.auth = Some(Credentials::new("admin", "wrongpass"));
    let run = start(s);
    let rejected = DisconnectReason::Auth(AuthError::Rejected { scheme: "digest" });
    run.wait_until("two rejections", |o| o.reasons().iter().filter(|r| **r == rejected).count() >= 2).await;
    let observer = run.stop().await;
    let events = observer.events();
    let first = events.iter().position(|o| *o == Obs::Disconnected(rejected.clone())).unwrap();
    assert_eq!(events[first + 1], Obs::BackingOff, "{events:?}");
    assert!(!events.contains(&Obs::Frame));
    assert!(cam.requests().len() >= 4, "challenge + answer per attempt");
    for reason in observer.reasons() {
        let shown = reason.to_string();
        assert!(!shown.contains("wrongpass") && !shown.contains("topsecret"), "{shown}");
    }
}

#[tokio::test]
async fn http_errors_are_reported_and_retried() {
    for code in [404u16, 503] {
        let cam = FakeCamera::builder().status(code).start().await;
        let run = start(source(cam.url("/"), SourceMode::Stream));
        let want = DisconnectReason::Status { code };
        run.wait_until("two failures", |o| o.reasons().iter().filter(|r| **r == want).count() >= 2).await;
        run.stop().await;
        assert!(cam.connections() >= 2);
    }
}

#[tokio::test]
async fn a_body_that_is_not_jpeg_is_dropped_not_delivered() {
    let cam =
        FakeCamera::builder().style(Style::Axis).frames(vec![b"<html>not a picture</html>".to_vec()]).start().await;
    let run = start(source(cam.url("/"), SourceMode::Stream));
    run.wait_until("not-JPEG drops", |o| o.drops().iter().filter(|d| **d == DropReason::NotJpeg).count() >= 3).await;
    let observer = run.stop().await;
    assert!(!observer.events().contains(&Obs::Frame));
}

/// Captures every log line in this (current-thread) test.
#[derive(Clone, Default)]
struct LogBuffer(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for LogBuffer {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[tokio::test(flavor = "current_thread")]
async fn credentials_in_the_url_are_used_and_never_logged() {
    let logs = LogBuffer::default();
    let subscriber = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::TRACE)
        .with_ansi(false)
        .with_writer({
            let logs = logs.clone();
            move || logs.clone()
        })
        .finish();
    let _guard = tracing::subscriber::set_default(subscriber);

    let jpegs = jpeg_frames(1, 32, 32);
    let cam = FakeCamera::builder().style(Style::Axis).frames(jpegs.clone()).basic("admin", "topsecret").start().await;
    let mut url = cam.url("/video?pwd=topsecret");
    url.set_username("admin").unwrap();
    url.set_password(Some("topsecret")).unwrap();
    let mut run = start(source(url, SourceMode::Stream));
    assert_eq!(run.frames(2).await[1].jpeg, jpegs[0]);
    run.stop().await;
    let requests = cam.requests();
    assert_eq!(requests[0].authorization, None, "no Basic before a challenge");
    assert_eq!(requests[1].authorization.as_deref(), Some("Basic YWRtaW46dG9wc2VjcmV0"));

    // A camera that refuses: the reasons and the logs stay clean too.
    let down = FakeCamera::builder().status(503).start().await;
    let mut url = down.url("/video?pwd=topsecret");
    url.set_username("admin").unwrap();
    url.set_password(Some("topsecret")).unwrap();
    let run = start(source(url, SourceMode::Stream));
    run.wait_until("a 503", |o| !o.reasons().is_empty()).await;
    run.stop().await;

    let logs = String::from_utf8(logs.0.lock().unwrap().clone()).unwrap();
    assert!(logs.contains("camera=cam-test"), "span per camera: {logs}");
    assert!(logs.contains("503"), "{logs}");
    assert!(!logs.contains("topsecret") && !logs.contains("admin@"), "{logs}");
}

#[tokio::test]
async fn shutdown_ends_a_silent_stream_promptly() {
    let cam = FakeCamera::builder().style(Style::Axis).frames(jpeg_frames(1, 32, 32)).stall_after(1).start().await;
    let mut s = source(cam.url("/"), SourceMode::Stream);
    s.read_idle_timeout = Duration::from_secs(3600);
    let mut run = start(s);
    run.frames(1).await;
    let observer = run.stop().await; // would hang for an hour without the shutdown select
    assert!(observer.reasons().is_empty(), "shutdown is not a disconnect: {:?}", observer.reasons());
}

#[tokio::test]
async fn shutdown_ends_a_backoff_wait_promptly() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let url = reqwest::Url::parse(&format!("http://127.0.0.1:{port}/")).unwrap();
    let mut s = source(url, SourceMode::Snapshot { interval: Duration::from_millis(10) });
    s.backoff = BackoffPolicy { initial_delay: Duration::from_secs(3600), max_delay: Duration::from_secs(3600) };
    let run = start(s);
    run.wait_until("a refused connection", |o| !o.reasons().is_empty()).await;
    let observer = run.stop().await;
    assert!(matches!(observer.reasons()[0], DisconnectReason::Request(_)), "{:?}", observer.reasons());
}

/// A camera serving HTTPS with a self-signed certificate for 127.0.0.1: its PEM.
async fn https_camera(jpegs: Vec<Vec<u8>>) -> (FakeCamera, String) {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("it-ingest-tls");
    std::fs::create_dir_all(&dir).unwrap();
    let key = rcgen::KeyPair::generate().unwrap();
    let cert = rcgen::CertificateParams::new(vec!["127.0.0.1".into()]).unwrap().self_signed(&key).unwrap();
    let (c, k) =
        (dir.join(format!("cert-{}.pem", std::process::id())), dir.join(format!("key-{}.pem", std::process::id())));
    std::fs::write(&c, cert.pem()).unwrap();
    std::fs::write(&k, key.serialize_pem()).unwrap();
    let tls = respectful::serve::tls::TlsSettings::load(&c, &k).unwrap();
    (FakeCamera::builder().style(Style::Axis).frames(jpegs).tls(tls).start().await, cert.pem())
}

#[tokio::test]
async fn an_https_camera_needs_its_certificate_trusted() {
    let jpegs = jpeg_frames(3, 64, 48);
    let (cam, cert_pem) = https_camera(jpegs.clone()).await;
    let url = cam.url("/axis-cgi/mjpg/video.cgi");
    assert_eq!(url.scheme(), "https");

    // The system's roots do not know a camera's own certificate: refused, retried, nothing delivered.
    let run = start(source(url.clone(), SourceMode::Stream));
    run.wait_until("two refusals", |o| o.reasons().len() >= 2).await;
    let observer = run.stop().await;
    assert!(!observer.events().contains(&Obs::Frame));
    assert!(observer.reasons().iter().all(|r| matches!(r, DisconnectReason::Request(_))), "{:?}", observer.reasons());

    // Trusted as an extra root (`tls_ca`): the frames arrive intact.
    let mut s = source(url.clone(), SourceMode::Stream);
    s.tls.extra_roots = vec![reqwest::Certificate::from_pem(cert_pem.as_bytes()).unwrap()];
    let mut run = start(s);
    let frames = run.frames(4).await;
    assert_eq!(frames[0].jpeg, jpegs[0]);
    run.stop().await;

    // Verification off (`tls_verify = false`): also delivered.
    let mut s = source(url, SourceMode::Stream);
    s.tls.verify = false;
    let mut run = start(s);
    assert_eq!(run.frames(2).await.len(), 2);
    run.stop().await;
}
