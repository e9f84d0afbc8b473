//! The admin area: calibrating a camera's marker model in the browser
//! (paper sections 6.1 and 7.1, the supervisor's loop).
//!
//! The paper's supervisor clicks marker pixels and background pixels in
//! sample video, trains, adds the pixels the model still gets wrong and
//! trains again. Here that happens on a page per camera: grab frames from
//! the live camera or load them from a capture file, paint labels, train in
//! the proxy process ([`candidate`]), see the η heat map, the components
//! that pass ζ₁..ζ₃ and the ellipses the proxy would paint, add the
//! mistakes, retrain, and save and apply the model to the running camera
//! (written atomically to its model file, then swapped in between two
//! frames by the [`ModelReloader`]: no frame goes unmasked).
//!
//! **Access.** Raw frames are the only unmasked pixels the product shows a
//! person, so the area exists only with `[[admin]]` logins configured
//! (404 otherwise), for them alone ([`auth`]: viewers get 403, anonymous
//! clients 401); every raw-frame response is `Cache-Control: no-store`,
//! logged at INFO with the login and counted
//! (`respectful_admin_raw_frames_total{camera}`). The raw frames come from
//! a tap that keeps the latest camera JPEG per camera ([`tap`]), only while
//! the area is enabled. Every untrusted size has a cap: uploads
//! ([`upload::MAX_UPLOAD_BYTES`]), label masks ([`MAX_LABEL_PNG_BYTES`], and
//! the frame's size), frames per camera ([`store::MAX_FRAMES_PER_CAMERA`]),
//! pixels per training ([`candidate::MAX_TRAINING_PIXELS`]).
//!
//! | path (under `/admin`) | what |
//! |---|---|
//! | `GET /` | the cameras |
//! | `GET /cameras/{id}/` | the labelling page |
//! | `GET /api/cameras/{id}` | frames, labels, candidate figures, saved versions (JSON) |
//! | `POST /api/cameras/{id}/grab` | store the camera's latest frame |
//! | `POST /api/cameras/{id}/upload?max_frames=N` | store frames of a JPEG, PNG or MJPEG file (the body) |
//! | `GET /api/cameras/{id}/frames/{n}/image.png` | a stored frame (raw pixels) |
//! | `GET`, `PUT /api/cameras/{id}/frames/{n}/labels.png` | its label mask (255 marker, 0 background, else unlabeled) |
//! | `DELETE /api/cameras/{id}/frames/{n}` | forget a frame |
//! | `POST /api/cameras/{id}/train` | train a candidate (`{"passes": N}`) |
//! | `GET /api/cameras/{id}/frames/{n}/overlay.json` | what the candidate does on a frame (with the η heat map as a PNG data URL) |
//! | `POST /api/cameras/{id}/mistakes` | add the candidate's mistakes as background labels, retrain |
//! | `POST /api/cameras/{id}/apply` | save a model version and apply it to the running camera |
//! | `GET /api/cameras/{id}/masked.jpg` | the camera's latest masked frame |

pub mod auth;
pub mod candidate;
mod handlers;
pub mod store;
pub mod tap;
pub mod upload;

pub use auth::{AdminLogin, AdminLogins, AdminUser};
pub use tap::RawTap;

use super::AppState;
use crate::app::ModelReloader;
use crate::config::Config;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router, middleware};
use candidate::{CameraSetup, Candidate};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};
use store::CameraStore;

/// Largest label mask accepted, bytes (a PNG of a 8192x8192 mask of a few
/// colors is far smaller).
pub const MAX_LABEL_PNG_BYTES: usize = 16 << 20;
/// Largest JSON request body, bytes.
pub const MAX_JSON_BYTES: usize = 4096;

/// One camera of the admin area.
#[derive(Debug)]
pub struct AdminCamera {
    pub setup: CameraSetup,
    /// The latest raw frame (fed by the ingest sink).
    pub tap: Arc<RawTap>,
    pub store: CameraStore,
    /// Changes to the stored frames and labels, one at a time.
    files: tokio::sync::Mutex<()>,
    /// One training at a time.
    training: tokio::sync::Mutex<()>,
    /// The last model trained, not applied yet.
    candidate: Mutex<Option<Arc<Candidate>>>,
}

impl AdminCamera {
    fn candidate(&self) -> Option<Arc<Candidate>> {
        self.candidate.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    fn set_candidate(&self, c: Option<Arc<Candidate>>) {
        *self.candidate.lock().unwrap_or_else(PoisonError::into_inner) = c;
    }
}

/// The admin area's state; present only when `[[admin]]` logins exist.
#[derive(Debug)]
pub struct AdminState {
    pub logins: AdminLogins,
    pub data_dir: PathBuf,
    pub cameras: Vec<Arc<AdminCamera>>,
    /// Applies a saved model to the running camera.
    pub reloader: ModelReloader,
}

impl AdminState {
    /// The admin area of `config`, or `None` when it has no `[[admin]]`.
    pub fn new(config: &Config, reloader: ModelReloader) -> Option<Self> {
        if config.server.admins.is_empty() {
            return None;
        }
        let data_dir = config.server.admin_data_dir.clone();
        let cameras = config
            .cameras
            .iter()
            .map(|c| {
                Arc::new(AdminCamera {
                    setup: CameraSetup::from_config(c),
                    tap: Arc::new(RawTap::default()),
                    store: CameraStore::new(&data_dir, &c.id),
                    files: tokio::sync::Mutex::new(()),
                    training: tokio::sync::Mutex::new(()),
                    candidate: Mutex::new(None),
                })
            })
            .collect();
        Some(Self { logins: config.server.admins.clone(), data_dir, cameras, reloader })
    }

    pub fn camera(&self, id: &str) -> Option<&Arc<AdminCamera>> {
        self.cameras.iter().find(|c| c.setup.id == id)
    }

    /// The raw-frame tap of camera `id`.
    pub fn tap(&self, id: &str) -> Option<Arc<RawTap>> {
        self.camera(id).map(|c| Arc::clone(&c.tap))
    }
}

/// A failed admin request: a status and a message for the page.
#[derive(Debug)]
pub struct AdminError {
    status: StatusCode,
    message: String,
}

impl AdminError {
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self { status, message: message.into() }
    }
    fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, message)
    }
    fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, message)
    }
    fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, message)
    }
    fn internal(message: impl Into<String>) -> Self {
        let message = message.into();
        tracing::warn!(error = %message, "admin request failed");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, message)
    }
}

impl From<store::StoreError> for AdminError {
    fn from(e: store::StoreError) -> Self {
        use store::StoreError as E;
        match e {
            E::NoFrame(_) => Self::not_found(e.to_string()),
            E::TooManyFrames | E::TooManyVersions(_) => Self::conflict(e.to_string()),
            E::Io { .. } | E::Corrupt { .. } | E::Encode(_) => Self::internal(e.to_string()),
        }
    }
}

impl IntoResponse for AdminError {
    fn into_response(self) -> Response {
        let mut r = (self.status, Json(serde_json::json!({ "error": self.message }))).into_response();
        no_store(&mut r);
        r
    }
}

/// Every admin response: never cached, never sniffed.
fn no_store(r: &mut Response) {
    let h = r.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(header::PRAGMA, HeaderValue::from_static("no-cache"));
    h.insert("x-content-type-options", HeaderValue::from_static("nosniff"));
    h.insert("referrer-policy", HeaderValue::from_static("no-referrer"));
}

async fn no_store_layer(request: axum::extract::Request, next: middleware::Next) -> Response {
    let mut r = next.run(request).await;
    no_store(&mut r);
    r
}

/// A refusal of a request that carried a body closes the connection
/// (`Connection: close`). The body may be unread: a body over its cap is
/// refused at the cap, a request without a login before its body is read.
/// Left open, the client would send its next request on a connection
/// the server is about to drop, or still holding the rest of the body,
/// and see it fail with no answer.
async fn close_after_refused_body(request: axum::extract::Request, next: middleware::Next) -> Response {
    let has_body = request.headers().contains_key(header::TRANSFER_ENCODING)
        || request.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).is_some_and(|v| v.trim() != "0");
    let mut r = next.run(request).await;
    if has_body && (r.status().is_client_error() || r.status().is_server_error()) {
        r.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    }
    r
}

/// Every admin route, behind [`auth::require_admin`]. Merged into the
/// viewer router *after* its viewer-login layer, so only the admin check
/// applies here.
pub fn router(state: Arc<AppState>) -> Router<Arc<AppState>> {
    use handlers as h;
    let api = "/admin/api/cameras/{id}";
    Router::new()
        .route("/admin", get(h::to_index))
        .route("/admin/", get(h::index))
        .route("/admin/cameras/{id}/", get(h::camera_page))
        .route(api, get(h::camera_state))
        .route(&format!("{api}/grab"), post(h::grab))
        .route(&format!("{api}/upload"), post(h::upload).layer(DefaultBodyLimit::max(upload::MAX_UPLOAD_BYTES)))
        .route(&format!("{api}/frames/{{n}}"), axum::routing::delete(h::delete_frame))
        .route(&format!("{api}/frames/{{n}}/image.png"), get(h::frame_image))
        .route(
            &format!("{api}/frames/{{n}}/labels.png"),
            get(h::frame_labels).put(h::put_labels).layer(DefaultBodyLimit::max(MAX_LABEL_PNG_BYTES)),
        )
        .route(&format!("{api}/frames/{{n}}/overlay.json"), get(h::overlay))
        .route(&format!("{api}/train"), post(h::train).layer(DefaultBodyLimit::max(MAX_JSON_BYTES)))
        .route(&format!("{api}/mistakes"), post(h::mistakes).layer(DefaultBodyLimit::max(MAX_JSON_BYTES)))
        .route(&format!("{api}/apply"), post(h::apply).layer(DefaultBodyLimit::max(MAX_JSON_BYTES)))
        .route(&format!("{api}/masked.jpg"), get(h::masked))
        .route("/admin/{*rest}", axum::routing::any(h::unknown))
        .layer(middleware::from_fn(no_store_layer))
        .layer(middleware::from_fn_with_state(state, auth::require_admin))
        .layer(middleware::from_fn(close_after_refused_body))
}

/// What is mounted under `/admin` when there is no admin area: 404 for
/// everyone, whatever the viewer logins.
pub fn absent() -> Router<Arc<AppState>> {
    Router::new()
        .route("/admin", axum::routing::any(auth::no_admin_area))
        // `{*rest}` does not match an empty rest.
        .route("/admin/", axum::routing::any(auth::no_admin_area))
        .route("/admin/{*rest}", axum::routing::any(auth::no_admin_area))
}
