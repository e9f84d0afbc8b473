//! Configuration in two stages: [`raw`] is the TOML file as serde reads it
//! (unknown keys rejected); [`Config::from_toml`] turns it into a validated
//! [`Config`] whose every error names the key and the reason.
//!
//! `config/respectful.toml` documents every key with its default and unit.
//! A config error stops the start: the proxy never serves a camera it could
//! not mask.

pub mod raw;

use crate::codec::DecodeLimits;
use crate::ingest::CameraTls;
use crate::ingest::redact::redact_url;
pub use crate::ingest::{Credentials, SourceMode};
use crate::masking::{FaceMapping, MarkerPreset};
use crate::params::Params;
use crate::serve::auth::{ViewerLogin, ViewerLogins};
use crate::serve::tls::{TlsError, TlsSettings};
use image::Rgb;
use raw::{RawCamera, RawConfig, RawPipeline, RawViewer};
use std::collections::HashSet;
use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Largest config file read, bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Most cameras one proxy accepts.
pub const MAX_CAMERAS: usize = 256;
/// Most `[[viewer]]` logins in one config.
pub const MAX_VIEWER_LOGINS: usize = 256;
/// Default `connect_timeout_ms`.
pub const DEFAULT_CONNECT_TIMEOUT_MS: u64 = 5_000;
/// Default `read_idle_timeout_ms`.
pub const DEFAULT_READ_IDLE_TIMEOUT_MS: u64 = 10_000;
/// Default `backoff_initial_ms`.
pub const DEFAULT_BACKOFF_INITIAL_MS: u64 = 500;
/// Default `backoff_max_ms`.
pub const DEFAULT_BACKOFF_MAX_MS: u64 = 30_000;
/// Most mask threads `server.mask_workers` may ask for.
pub const MAX_MASK_WORKERS: usize = 64;

/// The default `server.mask_workers`: one mask thread per core this process
/// may use, so a frame is masked in about its CPU time (docs/benchmarks.md).
pub fn default_mask_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()).min(MAX_MASK_WORKERS)
}

/// A config problem: which key, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigError {
    /// Dotted path of the key, e.g. `camera[2] (dock).pipeline.deadline_ms`.
    pub key: String,
    pub reason: String,
}

impl ConfigError {
    fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

/// Why loading failed.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: file is over the {MAX_CONFIG_BYTES} byte limit")]
    TooLarge { path: String },
    #[error("{path}: {message}")]
    Syntax { path: String, message: String },
    #[error("{path}: {source}")]
    Invalid { path: String, source: ConfigError },
}

/// A camera URL. Some cameras take credentials in the query string, so it
/// prints (Debug and Display) without query, fragment or userinfo; use
/// [`CameraUrl::expose`] only to make the request.
#[derive(Clone, PartialEq, Eq)]
pub struct CameraUrl(reqwest::Url);

impl CameraUrl {
    pub fn new(url: reqwest::Url) -> Self {
        Self(url)
    }
    /// The full URL, for the request only.
    pub fn expose(&self) -> &reqwest::Url {
        &self.0
    }
    /// `scheme://host:port/path` (and `?…` if there is a query), safe for
    /// logs and errors.
    pub fn redacted(&self) -> String {
        redact_url(&self.0)
    }
}

impl fmt::Debug for CameraUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "CameraUrl({})", self.redacted())
    }
}

impl fmt::Display for CameraUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.redacted())
    }
}

/// What to send when a frame cannot be masked in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailurePolicy {
    /// A blank frame of the same size (viewers see that the camera is held).
    Hold,
    /// Nothing (viewers keep the last masked frame).
    Skip,
}

/// The validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    pub server: ServerConfig,
    pub cameras: Vec<CameraConfig>,
}

#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub listen: SocketAddr,
    /// The camera the vendor-compatible aliases (`/nphMotionJpeg`, ...) serve.
    pub default_camera: String,
    pub max_viewers: usize,
    pub max_viewers_per_camera: usize,
    /// A viewer whose connection accepts no bytes for this long is dropped.
    pub viewer_stall_timeout: Duration,
    /// `/readyz` fails for a camera whose last masked frame is older than this.
    pub ready_max_frame_age: Duration,
    /// How long shutdown waits for connections to finish.
    pub shutdown_grace: Duration,
    /// Threads masking frames, shared by all cameras (`0` in the file is
    /// resolved to [`default_mask_workers`]).
    pub mask_workers: usize,
    /// Who may watch (`[[viewer]]`); empty = no login asked.
    pub viewers: ViewerLogins,
    /// Serve HTTPS with this certificate (`tls_cert`, `tls_key`); `None` = HTTP.
    pub tls: Option<TlsSettings>,
}

#[derive(Debug, Clone)]
pub struct CameraConfig {
    /// Short name used in URLs, logs and metric labels (never the camera URL).
    pub id: String,
    /// The camera URL with any `user:password@` removed.
    pub url: CameraUrl,
    pub mode: SourceMode,
    pub credentials: Option<Credentials>,
    /// Trust for an `https://` camera (`tls_ca`, `tls_verify`).
    pub tls: CameraTls,
    pub connect_timeout: Duration,
    pub read_idle_timeout: Duration,
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
    /// The marker model file (absolute, or relative to the config file).
    pub model_path: PathBuf,
    pub face: FaceMapping,
    /// Algorithm parameters at 640x480 (scaled per frame size at run time).
    pub params: Params,
    pub pipeline: PipelineConfig,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// Frames waiting for CPU work; the oldest is dropped when full.
    pub queue_frames: usize,
    /// A frame not masked within this time of its arrival is not served as is.
    pub deadline: Duration,
    pub on_failure: FailurePolicy,
    pub jpeg_quality: u8,
    pub mask_color: Rgb<u8>,
    /// Phase C (particle filters) when true, phase B alone when false.
    pub tracking: bool,
    /// Seed of the tracker's random number generator.
    pub seed: u64,
    pub limits: DecodeLimits,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            queue_frames: 2,
            deadline: Duration::from_millis(500),
            on_failure: FailurePolicy::Hold,
            jpeg_quality: 80,
            mask_color: Rgb([0, 0, 0]),
            tracking: true,
            seed: 0,
            limits: DecodeLimits { max_width_px: 4096, max_height_px: 4096, max_encoded_bytes: 8 << 20 },
        }
    }
}

impl Config {
    /// Reads and validates a config file. Relative model paths are resolved
    /// against the file's directory.
    pub fn load(path: &Path) -> Result<Config, LoadError> {
        let name = path.display().to_string();
        let meta = std::fs::metadata(path).map_err(|source| LoadError::Read { path: name.clone(), source })?;
        if meta.len() > MAX_CONFIG_BYTES {
            return Err(LoadError::TooLarge { path: name });
        }
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read { path: name.clone(), source })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, base, &|k| std::env::var(k).ok()).map_err(|e| match e {
            FromTomlError::Syntax(message) => LoadError::Syntax { path: name.clone(), message },
            FromTomlError::Invalid(source) => LoadError::Invalid { path: name.clone(), source },
        })
    }

    /// Parses and validates TOML text. `env` looks up environment variables
    /// (injected so tests do not touch the process environment).
    pub fn from_toml(
        text: &str,
        base_dir: &Path,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Config, FromTomlError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| FromTomlError::Syntax(e.to_string()))?;
        validate(raw, base_dir, env).map_err(FromTomlError::Invalid)
    }

    /// The configuration `respectful demo` runs: one camera `demo` at
    /// `camera_url` with every default, whose model is trained at start-up
    /// (so `model_path` is empty).
    pub fn for_demo(listen: SocketAddr, camera_url: reqwest::Url) -> Config {
        let defaults = raw::RawServer::default();
        let server = ServerConfig {
            listen,
            default_camera: "demo".into(),
            max_viewers: defaults.max_viewers,
            max_viewers_per_camera: defaults.max_viewers_per_camera,
            viewer_stall_timeout: Duration::from_millis(defaults.viewer_stall_timeout_ms),
            ready_max_frame_age: Duration::from_millis(defaults.ready_max_frame_age_ms),
            shutdown_grace: Duration::from_millis(defaults.shutdown_grace_ms),
            mask_workers: default_mask_workers(),
            viewers: ViewerLogins::default(),
            tls: None,
        };
        let camera = CameraConfig {
            id: "demo".into(),
            url: CameraUrl::new(camera_url),
            mode: SourceMode::Stream,
            credentials: None,
            tls: CameraTls::default(),
            connect_timeout: Duration::from_millis(DEFAULT_CONNECT_TIMEOUT_MS),
            read_idle_timeout: Duration::from_millis(DEFAULT_READ_IDLE_TIMEOUT_MS),
            backoff_initial: Duration::from_millis(DEFAULT_BACKOFF_INITIAL_MS),
            backoff_max: Duration::from_millis(DEFAULT_BACKOFF_MAX_MS),
            model_path: PathBuf::new(),
            face: MarkerPreset::Hat.mapping(),
            params: Params::default(),
            pipeline: PipelineConfig::default(),
        };
        Config { server, cameras: vec![camera] }
    }

    pub fn camera(&self, id: &str) -> Option<&CameraConfig> {
        self.cameras.iter().find(|c| c.id == id)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FromTomlError {
    #[error("{0}")]
    Syntax(String),
    #[error(transparent)]
    Invalid(ConfigError),
}

fn validate(raw: RawConfig, base_dir: &Path, env: &dyn Fn(&str) -> Option<String>) -> Result<Config, ConfigError> {
    let s = &raw.server;
    let listen: SocketAddr = s.listen.parse().map_err(|_| {
        ConfigError::new("server.listen", format!("`{}` is not an address like 127.0.0.1:8080", s.listen))
    })?;
    if raw.cameras.is_empty() {
        return Err(ConfigError::new("camera", "no [[camera]] is configured"));
    }
    if raw.cameras.len() > MAX_CAMERAS {
        return Err(ConfigError::new(
            "camera",
            format!("{} cameras configured, the limit is {MAX_CAMERAS}", raw.cameras.len()),
        ));
    }
    let mut cameras = Vec::with_capacity(raw.cameras.len());
    let mut seen = HashSet::new();
    for (i, rc) in raw.cameras.iter().enumerate() {
        let cam = validate_camera(i, rc, &raw.pipeline, base_dir, env)?;
        if !seen.insert(cam.id.clone()) {
            return Err(ConfigError::new(format!("camera[{i}].id"), format!("`{}` is used by two cameras", cam.id)));
        }
        cameras.push(cam);
    }
    let default_camera = match &s.default_camera {
        Some(id) if !seen.contains(id) => {
            return Err(ConfigError::new("server.default_camera", format!("no camera has id `{id}`")));
        }
        Some(id) => id.clone(),
        None => cameras[0].id.clone(),
    };
    let positive = |key: &str, v: u64| {
        if v == 0 { Err(ConfigError::new(format!("server.{key}"), "must be greater than 0")) } else { Ok(v) }
    };
    let mask_workers = match s.mask_workers {
        0 => default_mask_workers(),
        n if n <= MAX_MASK_WORKERS => n,
        n => {
            return Err(ConfigError::new(
                "server.mask_workers",
                format!("must be in 0..={MAX_MASK_WORKERS} (0 = one per core), got {n}"),
            ));
        }
    };
    if s.max_viewers == 0 || s.max_viewers_per_camera == 0 {
        return Err(ConfigError::new(
            "server.max_viewers",
            "max_viewers and max_viewers_per_camera must be at least 1",
        ));
    }
    Ok(Config {
        server: ServerConfig {
            listen,
            default_camera,
            max_viewers: s.max_viewers,
            max_viewers_per_camera: s.max_viewers_per_camera,
            viewer_stall_timeout: Duration::from_millis(positive(
                "viewer_stall_timeout_ms",
                s.viewer_stall_timeout_ms,
            )?),
            ready_max_frame_age: Duration::from_millis(positive("ready_max_frame_age_ms", s.ready_max_frame_age_ms)?),
            shutdown_grace: Duration::from_millis(s.shutdown_grace_ms),
            mask_workers,
            viewers: validate_viewers(&raw.viewers, env)?,
            tls: validate_tls(s, base_dir)?,
        },
        cameras,
    })
}

/// A password given in the file (`password`) or named by an environment
/// variable (`password_env`), not both. Errors name the key, never a value.
fn secret(
    password: &Option<String>,
    password_env: &Option<String>,
    env: &dyn Fn(&str) -> Option<String>,
    err: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Option<String>, ConfigError> {
    match (password, password_env) {
        (Some(_), Some(_)) => Err(err("password_env", "give password or password_env, not both".into())),
        (Some(p), None) => Ok(Some(p.clone())),
        (None, Some(var)) => {
            env(var).map(Some).ok_or_else(|| err("password_env", format!("environment variable `{var}` is not set")))
        }
        (None, None) => Ok(None),
    }
}

/// A camera's `tls_ca` (PEM certificates to trust, relative to the config
/// file) and `tls_verify`; both only for an `https://` URL.
fn validate_camera_tls(
    rc: &RawCamera,
    url: &reqwest::Url,
    base_dir: &Path,
    err: &dyn Fn(&str, String) -> ConfigError,
) -> Result<CameraTls, ConfigError> {
    if url.scheme() != "https" {
        for (key, set) in [("tls_ca", rc.tls_ca.is_some()), ("tls_verify", rc.tls_verify.is_some())] {
            if set {
                return Err(err(key, "only applies to an https:// camera URL".into()));
            }
        }
        return Ok(CameraTls::default());
    }
    let verify = rc.tls_verify.unwrap_or(true);
    let Some(ca) = &rc.tls_ca else {
        return Ok(CameraTls { extra_roots: Vec::new(), verify });
    };
    if !verify {
        return Err(err("tls_ca", "has no effect with tls_verify = false; drop one of them".into()));
    }
    let path = base_dir.join(ca);
    let name = path.display().to_string();
    let pem = crate::serve::tls::read_pem(&path).map_err(|e| err("tls_ca", e.to_string()))?;
    let roots = reqwest::Certificate::from_pem_bundle(&pem)
        .map_err(|_| err("tls_ca", format!("{name}: not a PEM certificate bundle")))?;
    if roots.is_empty() {
        return Err(err("tls_ca", format!("{name}: no PEM certificate in it")));
    }
    Ok(CameraTls { extra_roots: roots, verify })
}

/// `server.tls_cert` and `server.tls_key`: both or neither, relative to the
/// config file, loaded now so that a bad pair stops the start.
fn validate_tls(s: &raw::RawServer, base_dir: &Path) -> Result<Option<TlsSettings>, ConfigError> {
    match (&s.tls_cert, &s.tls_key) {
        (None, None) => Ok(None),
        (Some(_), None) => Err(ConfigError::new("server.tls_key", "tls_cert is set, so tls_key is needed too")),
        (None, Some(_)) => Err(ConfigError::new("server.tls_cert", "tls_key is set, so tls_cert is needed too")),
        (Some(cert), Some(key)) => {
            let (cert, key) = (base_dir.join(cert), base_dir.join(key));
            TlsSettings::load(&cert, &key).map(Some).map_err(|e| {
                // A key that does not fit the certificate is the key's fault.
                let about_cert = match &e {
                    TlsError::NoCertificate { .. } | TlsError::BadCertificate { .. } => true,
                    TlsError::Read { path, .. } | TlsError::TooLarge { path } => *path == cert.display().to_string(),
                    TlsError::NoKey { .. } | TlsError::Config(_) => false,
                };
                ConfigError::new(if about_cert { "server.tls_cert" } else { "server.tls_key" }, e.to_string())
            })
        }
    }
}

/// `[[viewer]]` logins: a username without a colon (HTTP Basic ends the
/// username at the first one), used once, and a non-empty password from the
/// file or from an environment variable.
fn validate_viewers(raw: &[RawViewer], env: &dyn Fn(&str) -> Option<String>) -> Result<ViewerLogins, ConfigError> {
    if raw.len() > MAX_VIEWER_LOGINS {
        return Err(ConfigError::new("viewer", format!("{} logins, the limit is {MAX_VIEWER_LOGINS}", raw.len())));
    }
    let mut seen = HashSet::new();
    let mut logins = Vec::with_capacity(raw.len());
    for (i, v) in raw.iter().enumerate() {
        let err = |k: &str, reason: String| ConfigError::new(format!("viewer[{i}].{k}"), reason);
        let name = &v.username;
        if name.is_empty() || name.len() > 64 || name.contains(':') || name.chars().any(char::is_control) {
            return Err(err("username", "must be 1-64 characters without `:` or control characters".into()));
        }
        if !seen.insert(name.clone()) {
            return Err(err("username", format!("`{name}` is used by two logins")));
        }
        let Some(password) = secret(&v.password, &v.password_env, env, &err)? else {
            return Err(err("password", "a viewer needs password or password_env".into()));
        };
        if password.is_empty() {
            return Err(err("password", "must not be empty".into()));
        }
        logins.push(ViewerLogin::new(name, &password));
    }
    Ok(ViewerLogins::new(logins))
}

fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 64
        && id.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
}

fn validate_camera(
    i: usize,
    rc: &RawCamera,
    defaults: &RawPipeline,
    base_dir: &Path,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<CameraConfig, ConfigError> {
    if !valid_id(&rc.id) {
        return Err(ConfigError::new(
            format!("camera[{i}].id"),
            format!("`{}` must be 1-64 characters of a-z, 0-9, - and _", rc.id.escape_default()),
        ));
    }
    let key = |k: &str| format!("camera[{i}] ({}).{k}", rc.id);
    let err = |k: &str, reason: String| ConfigError::new(key(k), reason);

    // The URL: never echo it back, it may hold a password.
    let mut url = reqwest::Url::parse(&rc.url).map_err(|e| err("url", format!("not a valid URL ({e})")))?;
    if url.scheme() != "http" && url.scheme() != "https" {
        return Err(err("url", format!("scheme must be http or https, not `{}`", url.scheme())));
    }
    if url.host_str().is_none_or(str::is_empty) {
        return Err(err("url", "has no host".into()));
    }
    let from_url = Credentials::take_from_url(&mut url);
    let password = secret(&rc.password, &rc.password_env, env, &err)?;
    let credentials = match (rc.username.as_deref(), password) {
        (Some(user), password) => Some(Credentials::new(user, password.unwrap_or_default())),
        (None, Some(_)) => return Err(err("username", "a password is set but no username".into())),
        (None, None) => from_url,
    };

    let tls = validate_camera_tls(rc, &url, base_dir, &err)?;

    let mode = match rc.mode.as_deref().unwrap_or("stream") {
        "stream" => {
            if rc.snapshot_interval_ms.is_some() {
                return Err(err("snapshot_interval_ms", "only applies with mode = \"snapshot\"".into()));
            }
            SourceMode::Stream
        }
        "snapshot" => {
            let ms = rc.snapshot_interval_ms.unwrap_or(100);
            if !(10..=3_600_000).contains(&ms) {
                return Err(err("snapshot_interval_ms", format!("must be in 10..=3600000, got {ms}")));
            }
            SourceMode::Snapshot { interval: Duration::from_millis(ms) }
        }
        other => {
            return Err(err("mode", format!("must be \"stream\" or \"snapshot\", not \"{}\"", other.escape_default())));
        }
    };
    let ms_in = |k: &str, v: Option<u64>, default: u64, range: std::ops::RangeInclusive<u64>| {
        let v = v.unwrap_or(default);
        if range.contains(&v) {
            Ok(Duration::from_millis(v))
        } else {
            Err(err(k, format!("must be in {}..={} milliseconds, got {v}", range.start(), range.end())))
        }
    };
    let connect_timeout =
        ms_in("connect_timeout_ms", rc.connect_timeout_ms, DEFAULT_CONNECT_TIMEOUT_MS, 100..=120_000)?;
    let read_idle_timeout =
        ms_in("read_idle_timeout_ms", rc.read_idle_timeout_ms, DEFAULT_READ_IDLE_TIMEOUT_MS, 100..=600_000)?;
    let backoff_initial = ms_in("backoff_initial_ms", rc.backoff_initial_ms, DEFAULT_BACKOFF_INITIAL_MS, 10..=60_000)?;
    let backoff_max = ms_in("backoff_max_ms", rc.backoff_max_ms, DEFAULT_BACKOFF_MAX_MS, 10..=3_600_000)?;
    if backoff_max < backoff_initial {
        return Err(err("backoff_max_ms", "must be at least backoff_initial_ms".into()));
    }

    if rc.model.trim().is_empty() {
        return Err(err("model", "is empty; every camera needs a marker model file".into()));
    }
    let model_path = base_dir.join(&rc.model);
    if !model_path.is_file() {
        return Err(err("model", format!("file `{}` does not exist", model_path.display())));
    }

    let face = match (rc.marker.as_deref(), rc.face) {
        (Some("custom") | None, Some(face)) => face,
        (Some("custom"), None) => return Err(err("face", "marker = \"custom\" needs a [camera.face] table".into())),
        (Some(_), Some(_)) => {
            return Err(err("face", "a [camera.face] table needs marker = \"custom\" (or no marker key)".into()));
        }
        (Some("hat") | None, None) => MarkerPreset::Hat.mapping(),
        (Some("vest"), None) => MarkerPreset::Vest.mapping(),
        (Some(other), None) => {
            return Err(err(
                "marker",
                format!("must be \"hat\", \"vest\" or \"custom\", not \"{}\"", other.escape_default()),
            ));
        }
    };
    face.validate().map_err(|reason| err("face", reason))?;

    let params = Params { detector: rc.detector.unwrap_or_default(), tracker: rc.tracker.unwrap_or_default() };
    params.validate().map_err(|message| {
        // Params::validate says "<field> <reason>".
        let (field, reason) = message.split_once(' ').unwrap_or(("params", message.as_str()));
        err(field, reason.to_string())
    })?;

    let merged = rc.pipeline.clone().unwrap_or_default().or(defaults);
    let pipeline = validate_pipeline(&merged).map_err(|(k, reason)| err(&format!("pipeline.{k}"), reason))?;

    Ok(CameraConfig {
        id: rc.id.clone(),
        url: CameraUrl::new(url),
        mode,
        credentials,
        tls,
        connect_timeout,
        read_idle_timeout,
        backoff_initial,
        backoff_max,
        model_path,
        face,
        params,
        pipeline,
    })
}

fn validate_pipeline(p: &RawPipeline) -> Result<PipelineConfig, (&'static str, String)> {
    let d = PipelineConfig::default();
    let queue_frames = p.queue_frames.unwrap_or(d.queue_frames);
    if !(1..=64).contains(&queue_frames) {
        return Err(("queue_frames", format!("must be in 1..=64, got {queue_frames}")));
    }
    let deadline_ms = p.deadline_ms.unwrap_or(d.deadline.as_millis() as u64);
    if !(10..=60_000).contains(&deadline_ms) {
        return Err(("deadline_ms", format!("must be in 10..=60000, got {deadline_ms}")));
    }
    let on_failure = match p.on_failure.as_deref().unwrap_or("hold") {
        "hold" => FailurePolicy::Hold,
        "skip" => FailurePolicy::Skip,
        other => {
            return Err(("on_failure", format!("must be \"hold\" or \"skip\", not \"{}\"", other.escape_default())));
        }
    };
    let jpeg_quality = p.jpeg_quality.unwrap_or(d.jpeg_quality);
    if !(1..=100).contains(&jpeg_quality) {
        return Err(("jpeg_quality", format!("must be in 1..=100, got {jpeg_quality}")));
    }
    let mask_color = match &p.mask_color {
        None => d.mask_color,
        Some(s) => parse_color(s)
            .ok_or_else(|| ("mask_color", format!("`{}` is not a color like \"#000000\"", s.escape_default())))?,
    };
    let mut limits = d.limits;
    if let Some(w) = p.max_width {
        if !(16..=16384).contains(&w) {
            return Err(("max_width", format!("must be in 16..=16384, got {w}")));
        }
        limits.max_width_px = w;
    }
    if let Some(h) = p.max_height {
        if !(16..=16384).contains(&h) {
            return Err(("max_height", format!("must be in 16..=16384, got {h}")));
        }
        limits.max_height_px = h;
    }
    if let Some(b) = p.max_frame_bytes {
        if !(1024..=(256 << 20)).contains(&b) {
            return Err(("max_frame_bytes", format!("must be in 1024..=268435456, got {b}")));
        }
        limits.max_encoded_bytes = b;
    }
    Ok(PipelineConfig {
        queue_frames,
        deadline: Duration::from_millis(deadline_ms),
        on_failure,
        jpeg_quality,
        mask_color,
        tracking: p.tracking.unwrap_or(d.tracking),
        seed: p.seed.unwrap_or(d.seed),
        limits,
    })
}

/// `#rrggbb` → color.
pub fn parse_color(s: &str) -> Option<Rgb<u8>> {
    let hex = s.strip_prefix('#')?;
    if hex.len() != 6 || !hex.is_ascii() {
        return None;
    }
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).ok();
    Some(Rgb([byte(0)?, byte(2)?, byte(4)?]))
}

#[cfg(test)]
mod tests;
