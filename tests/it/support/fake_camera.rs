//! A fake network camera on raw tokio TCP, so every byte of each vendor
//! quirk is exact. Reusable by end-to-end tests:
//!
//! ```ignore
//! let cam = FakeCamera::builder().style(Style::Panasonic).frames(jpegs).digest("admin", "pw").start().await;
//! let url = cam.url("/nphMotionJpeg?Resolution=640x480");
//! ```

use base64::Engine as _;
use bytes::Bytes;
use md5::Md5;
use sha2::{Digest as _, Sha256};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

/// How the camera frames its answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// `boundary=--myboundary`, no Content-Length, CRLF before each boundary.
    Panasonic,
    /// `boundary=myboundary`, Content-Length, CRLF after each body.
    Axis,
    /// Axis framing without Content-Length.
    NoContentLength,
    /// Axis framing with Content-Length alternately 100 too long and too short.
    LyingContentLength,
    /// Axis framing in `Transfer-Encoding: chunked`, each part split over
    /// two chunks inside its boundary line.
    Chunked,
    /// `HTTP/1.0`, no length, the stream ends when the socket closes.
    Http10,
    /// Panasonic framing and no Content-Type header at all.
    NoContentType,
    /// One `image/jpeg` per request (snapshot URL).
    Snapshot,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DigestAlgo {
    Md5,
    Sha256,
}

#[derive(Debug, Clone)]
enum AuthMode {
    None,
    Basic { user: String, pass: String },
    Digest { user: String, pass: String, algo: DigestAlgo },
}

/// Produces frame `i` (counting across connections).
pub type FrameFn = Arc<dyn Fn(u64) -> Bytes + Send + Sync>;

/// One request as the camera saw it.
#[derive(Debug, Clone)]
pub struct Seen {
    pub target: String,
    pub authorization: Option<String>,
    pub status: u16,
}

#[derive(Default)]
struct Stats {
    connections: AtomicUsize,
    frames_sent: AtomicU64,
    requests: Mutex<Vec<Seen>>,
    /// Digest nonces issued and the last nc seen for each.
    nonces: Mutex<HashMap<String, u32>>,
    nonce_counter: AtomicU64,
}

pub struct FakeCameraBuilder {
    style: Style,
    frames: FrameFn,
    auth: AuthMode,
    interval: Duration,
    frames_per_connection: Option<u64>,
    stall_after: Option<u64>,
    status: Option<u16>,
    retire_nonces: bool,
    /// Serve HTTPS with this certificate.
    tls: Option<respectful::serve::tls::TlsSettings>,
}

impl FakeCameraBuilder {
    /// Serve HTTPS (the camera's own certificate).
    pub fn tls(mut self, tls: respectful::serve::tls::TlsSettings) -> Self {
        self.tls = Some(tls);
        self
    }

    pub fn style(mut self, style: Style) -> Self {
        self.style = style;
        self
    }

    /// Cycles through `frames`.
    pub fn frames(mut self, frames: Vec<Vec<u8>>) -> Self {
        let frames: Vec<Bytes> = frames.into_iter().map(Bytes::from).collect();
        self.frames = Arc::new(move |i| frames[(i % frames.len() as u64) as usize].clone());
        self
    }

    /// Frames from a function of the frame index (a synthetic scene).
    pub fn frame_fn(mut self, f: FrameFn) -> Self {
        self.frames = f;
        self
    }

    pub fn basic(mut self, user: &str, pass: &str) -> Self {
        self.auth = AuthMode::Basic { user: user.into(), pass: pass.into() };
        self
    }

    pub fn digest(mut self, user: &str, pass: &str, algo: DigestAlgo) -> Self {
        self.auth = AuthMode::Digest { user: user.into(), pass: pass.into(), algo };
        self
    }

    /// A nonce stops working once a stream was served with it, so the
    /// client's next preemptive answer meets `stale=true`.
    pub fn retire_nonces(mut self) -> Self {
        self.retire_nonces = true;
        self
    }

    /// Time between parts (default 10 ms).
    pub fn interval(mut self, interval: Duration) -> Self {
        self.interval = interval;
        self
    }

    /// Close the connection after this many frames.
    pub fn frames_per_connection(mut self, n: u64) -> Self {
        self.frames_per_connection = Some(n);
        self
    }

    /// Stop sending (but keep the socket open) after this many frames.
    pub fn stall_after(mut self, n: u64) -> Self {
        self.stall_after = Some(n);
        self
    }

    /// Answer every request with this status and an empty body.
    pub fn status(mut self, code: u16) -> Self {
        self.status = Some(code);
        self
    }

    pub async fn start(self) -> FakeCamera {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind loopback");
        let addr = listener.local_addr().expect("local addr");
        let stats = Arc::new(Stats::default());
        let scheme = if self.tls.is_some() { "https" } else { "http" };
        let acceptor = self.tls.as_ref().map(|t| t.acceptor());
        let config = Arc::new(self);
        let task = tokio::spawn({
            let stats = stats.clone();
            async move {
                while let Ok((socket, _)) = listener.accept().await {
                    stats.connections.fetch_add(1, Ordering::SeqCst);
                    let _ = socket.set_nodelay(true);
                    let (config, stats) = (config.clone(), stats.clone());
                    match acceptor.clone() {
                        None => drop(tokio::spawn(serve(socket, config, stats))),
                        Some(acceptor) => drop(tokio::spawn(async move {
                            if let Ok(tls) = acceptor.accept(socket).await {
                                serve(tls, config, stats).await;
                            }
                        })),
                    }
                }
            }
        });
        FakeCamera { addr, stats, task, scheme }
    }
}

/// A running fake camera; stops when dropped.
pub struct FakeCamera {
    addr: SocketAddr,
    stats: Arc<Stats>,
    task: tokio::task::JoinHandle<()>,
    scheme: &'static str,
}

impl Drop for FakeCamera {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl FakeCamera {
    pub fn builder() -> FakeCameraBuilder {
        FakeCameraBuilder {
            style: Style::Axis,
            frames: Arc::new(|_| Bytes::from_static(b"\xFF\xD8\xFF\xD9")),
            auth: AuthMode::None,
            interval: Duration::from_millis(10),
            frames_per_connection: None,
            stall_after: None,
            status: None,
            retire_nonces: false,
            tls: None,
        }
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://127.0.0.1:PORT` (`https` with TLS) + `path_and_query`.
    pub fn url(&self, path_and_query: &str) -> reqwest::Url {
        reqwest::Url::parse(&format!("{}://{}{path_and_query}", self.scheme, self.addr)).expect("valid url")
    }

    /// TCP connections accepted so far.
    pub fn connections(&self) -> usize {
        self.stats.connections.load(Ordering::SeqCst)
    }

    /// Frames written so far, over all connections.
    pub fn frames_sent(&self) -> u64 {
        self.stats.frames_sent.load(Ordering::SeqCst)
    }

    pub fn requests(&self) -> Vec<Seen> {
        self.stats.requests.lock().expect("requests lock").clone()
    }
}

const MAX_REQUEST_HEAD_BYTES: usize = 16 * 1024;
const REALM: &str = "fake-camera";

async fn serve<S: AsyncRead + AsyncWrite + Unpin>(mut socket: S, config: Arc<FakeCameraBuilder>, stats: Arc<Stats>) {
    let Some(head) = read_head(&mut socket).await else { return };
    let (target, authorization) = parse_head(&head);
    let status = match config.status {
        Some(code) => code,
        None => check_auth(&config, &stats, &target, authorization.as_deref()),
    };
    // RFC 7616 section 3.3: stale when the nonce is unknown (retired).
    let stale = authorization
        .as_deref()
        .and_then(|a| digest_param(a, "nonce"))
        .is_some_and(|nonce| !stats.nonces.lock().expect("nonces lock").contains_key(&nonce));
    let seen = Seen { target, authorization, status };
    stats.requests.lock().expect("requests lock").push(seen);
    if status == 401 {
        let challenge = challenge(&config, &stats, stale);
        let reply = format!("HTTP/1.1 401 Unauthorized\r\n{challenge}Content-Length: 0\r\nConnection: close\r\n\r\n");
        let _ = socket.write_all(reply.as_bytes()).await;
        return;
    }
    if status != 200 {
        let reply = format!("HTTP/1.1 {status} Nope\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
        let _ = socket.write_all(reply.as_bytes()).await;
        return;
    }
    let _ = stream_frames(&mut socket, &config, &stats).await;
}

async fn read_head<S: AsyncRead + Unpin>(socket: &mut S) -> Option<String> {
    let mut head = Vec::new();
    let mut byte = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = socket.read(&mut byte).await.ok()?;
        if n == 0 || head.len() > MAX_REQUEST_HEAD_BYTES {
            return None;
        }
        head.extend_from_slice(&byte[..n]);
    }
    Some(String::from_utf8_lossy(&head).into_owned())
}

/// (request-target, Authorization header).
fn parse_head(head: &str) -> (String, Option<String>) {
    let mut lines = head.split("\r\n");
    let target = lines.next().and_then(|l| l.split(' ').nth(1)).unwrap_or("/").to_owned();
    let authorization = lines
        .filter_map(|l| l.split_once(':'))
        .find(|(name, _)| name.trim().eq_ignore_ascii_case("authorization"))
        .map(|(_, v)| v.trim().to_owned());
    (target, authorization)
}

fn digest_param(authorization: &str, name: &str) -> Option<String> {
    let params = authorization.strip_prefix("Digest ")?;
    params
        .split(", ")
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.trim_matches('"').to_owned())
}

fn challenge(config: &FakeCameraBuilder, stats: &Stats, stale: bool) -> String {
    match &config.auth {
        AuthMode::None => String::new(),
        AuthMode::Basic { .. } => format!("WWW-Authenticate: Basic realm=\"{REALM}\"\r\n"),
        AuthMode::Digest { algo, .. } => {
            let nonce = format!("nonce{}", stats.nonce_counter.fetch_add(1, Ordering::SeqCst));
            stats.nonces.lock().expect("nonces lock").insert(nonce.clone(), 0);
            let algorithm = match algo {
                DigestAlgo::Md5 => "MD5",
                DigestAlgo::Sha256 => "SHA-256",
            };
            let stale = if stale { ", stale=true" } else { "" };
            // Offer Basic too: the client must prefer Digest.
            format!(
                "WWW-Authenticate: Digest realm=\"{REALM}\", qop=\"auth\", algorithm={algorithm}, nonce=\"{nonce}\", opaque=\"opq\"{stale}\r\nWWW-Authenticate: Basic realm=\"{REALM}\"\r\n"
            )
        }
    }
}

/// 200 or 401 for one request.
fn check_auth(config: &FakeCameraBuilder, stats: &Stats, target: &str, authorization: Option<&str>) -> u16 {
    match (&config.auth, authorization) {
        (AuthMode::None, _) => 200,
        (AuthMode::Basic { user, pass }, Some(value)) => {
            let want = format!("Basic {}", base64::engine::general_purpose::STANDARD.encode(format!("{user}:{pass}")));
            if value == want { 200 } else { 401 }
        }
        (AuthMode::Digest { user, pass, algo }, Some(value)) => {
            if check_digest(stats, *algo, user, pass, target, value, config.retire_nonces) { 200 } else { 401 }
        }
        (_, None) => 401,
    }
}

fn check_digest(
    stats: &Stats,
    algo: DigestAlgo,
    user: &str,
    pass: &str,
    target: &str,
    value: &str,
    retire: bool,
) -> bool {
    let Some(params) = value.strip_prefix("Digest ") else { return false };
    let params: HashMap<String, String> = params
        .split(", ")
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_owned(), v.trim_matches('"').to_owned()))
        .collect();
    let get = |k: &str| params.get(k).map(String::as_str).unwrap_or("");
    let h = |s: String| match algo {
        DigestAlgo::Md5 => hex(&Md5::digest(s.as_bytes())),
        DigestAlgo::Sha256 => hex(&Sha256::digest(s.as_bytes())),
    };
    let Ok(nc) = u32::from_str_radix(get("nc"), 16) else { return false };
    let mut nonces = stats.nonces.lock().expect("nonces lock");
    let Some(last_nc) = nonces.get(get("nonce")).copied() else { return false };
    let ha1 = h(format!("{user}:{REALM}:{pass}"));
    let ha2 = h(format!("GET:{target}"));
    let want = h(format!("{ha1}:{}:{}:{}:auth:{ha2}", get("nonce"), get("nc"), get("cnonce")));
    let ok = get("username") == user
        && get("uri") == target
        && get("qop") == "auth"
        && get("opaque") == "opq"
        && nc > last_nc
        && get("response") == want;
    if ok {
        if retire {
            nonces.remove(get("nonce"));
        } else {
            nonces.insert(get("nonce").to_owned(), nc);
        }
    }
    ok
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

async fn stream_frames<S: AsyncRead + AsyncWrite + Unpin>(
    socket: &mut S,
    config: &FakeCameraBuilder,
    stats: &Stats,
) -> std::io::Result<()> {
    let head: &[u8] = match config.style {
        Style::Panasonic => b"HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=--myboundary\r\n\r\n",
        Style::NoContentType => b"HTTP/1.1 200 OK\r\nCache-Control: no-cache\r\n\r\n",
        Style::Axis | Style::NoContentLength | Style::LyingContentLength => {
            b"HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace;boundary=myboundary\r\n\r\n"
        }
        Style::Chunked => {
            b"HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=myboundary\r\nTransfer-Encoding: chunked\r\n\r\n"
        }
        Style::Http10 => b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=\"myboundary\"\r\n\r\n",
        Style::Snapshot => {
            let jpeg = (config.frames)(stats.frames_sent.fetch_add(1, Ordering::SeqCst));
            let head = format!("HTTP/1.1 200 OK\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\nConnection: close\r\n\r\n", jpeg.len());
            socket.write_all(head.as_bytes()).await?;
            return socket.write_all(&jpeg).await;
        }
    };
    socket.write_all(head).await?;
    let mut sent_here = 0u64;
    loop {
        if config.frames_per_connection.is_some_and(|n| sent_here >= n) {
            if config.style == Style::Chunked {
                socket.write_all(b"0\r\n\r\n").await?;
            }
            return socket.shutdown().await;
        }
        if config.stall_after.is_some_and(|n| sent_here >= n) {
            // Keep the socket open and silent until the client gives up.
            let mut sink = [0u8; 64];
            while socket.read(&mut sink).await? > 0 {}
            return Ok(());
        }
        let index = stats.frames_sent.load(Ordering::SeqCst);
        let part = part_bytes(config.style, &(config.frames)(index), index);
        if config.style == Style::Chunked {
            // Split inside the boundary line to test chunk reassembly.
            let (a, b) = part.split_at(5.min(part.len()));
            for piece in [a, b] {
                socket.write_all(format!("{:x}\r\n", piece.len()).as_bytes()).await?;
                socket.write_all(piece).await?;
                socket.write_all(b"\r\n").await?;
            }
        } else {
            socket.write_all(&part).await?;
        }
        stats.frames_sent.fetch_add(1, Ordering::SeqCst);
        sent_here += 1;
        tokio::time::sleep(config.interval).await;
    }
}

fn part_bytes(style: Style, jpeg: &[u8], index: u64) -> Vec<u8> {
    let mut part = match style {
        Style::Panasonic | Style::NoContentType => b"\r\n--myboundary\r\nContent-type: image/jpeg\r\n\r\n".to_vec(),
        Style::NoContentLength => b"--myboundary\r\nContent-Type: image/jpeg\r\n\r\n".to_vec(),
        Style::LyingContentLength => {
            let claimed = if index.is_multiple_of(2) { jpeg.len() + 100 } else { jpeg.len().saturating_sub(100) };
            format!("--myboundary\r\nContent-Type: image/jpeg\r\nContent-Length: {claimed}\r\n\r\n").into_bytes()
        }
        _ => format!("--myboundary\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n", jpeg.len()).into_bytes(),
    };
    part.extend_from_slice(jpeg);
    if !matches!(style, Style::Panasonic | Style::NoContentType) {
        part.extend_from_slice(b"\r\n");
    }
    part
}
