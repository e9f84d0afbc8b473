//! respectful: a privacy proxy for network cameras.
//!
//! People who want to stay anonymous wear a colored marker (a hard hat, a
//! vest). respectful pulls a camera's MJPEG stream, finds the markers, tracks
//! them, covers each wearer's face with a solid ellipse and re-serves the
//! masked stream. The method is "Respectful Cameras" (Schiff et al.); the
//! paper's section numbers appear next to the code that implements them.
//!
//! # Data flow
//!
//! ```text
//! camera ─HTTP─► ingest ──Frame──► pipeline ──MaskedFrame──► serve
//!                (client, sans-IO   decode → detect → track →  MJPEG, snapshot,
//!                 multipart parser)  mask → encode (rayon)      health, metrics
//! ```
//!
//! * [`ingest`]: the camera side: streaming HTTP client (auth, HTTPS trust,
//!   reconnect with backoff) and the sans-IO multipart parser.
//! * [`pipeline`]: per-camera queues, the pool of mask threads, deadlines
//!   and privacy holds, publishing to viewers.
//! * [`serve`]: the viewer side: axum routes, viewer logins, HTTPS, health
//!   and metrics.
//! * [`vision`]: phase A (AdaBoost color classifier, training) and phase B
//!   (blur, per-pixel classification, connected components, static detector).
//! * [`tracking`]: phase C (one SIR particle filter per marker).
//! * [`masking`]: marker box → face ellipse → painted frame. The only place a
//!   [`masking::MaskedFrame`] can be made.
//! * [`codec`]: JPEG/PNG decode and encode with size limits; metadata never
//!   copied to outputs; pure Rust, or libjpeg-turbo with `--features turbojpeg`.
//! * [`sim`]: synthetic scenes with exact ground truth (evaluation, training
//!   labels) and the demo camera, an MJPEG server playing a scene.
//! * [`eval`]: the paper's per-frame false negatives and false positives
//!   (section 10), measured through the proxy's own locator on [`sim`]
//!   scenes or annotated footage; reports, plot, ablations.
//!
//! # The invariant
//!
//! No camera pixel leaves the proxy unless it went through the masker. When
//! masking fails or is late the proxy sends a blanked "privacy hold" frame or
//! nothing, never the raw frame. A missed face is worse than an extra ellipse.
#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod app;
pub mod cli;
pub mod codec;
pub mod config;
pub mod eval;
pub mod frame;
pub mod geometry;
pub mod ingest;
pub mod logging;
pub mod masking;
pub mod metrics;
pub mod natural_order;
pub mod params;
pub mod pipeline;
mod scratch;
pub mod serve;
pub mod sim;
pub mod tracking;
pub mod vision;
