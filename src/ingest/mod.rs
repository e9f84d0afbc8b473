//! Camera ingest: pulling JPEG frames from network cameras.
//!
//! [`multipart`] is a sans-IO parser for MJPEG streams; [`client`] feeds it
//! from HTTP, handles authentication ([`auth`]), timeouts and reconnects
//! ([`backoff`]), and hands [`Frame`](crate::frame::Frame)s to the pipeline.
//! URLs are printed only through [`redact::redact_url`].

pub mod auth;
pub mod backoff;
pub mod client;
pub mod content_type;
pub mod multipart;
pub mod redact;

pub use auth::Credentials;
pub use backoff::BackoffPolicy;
pub use client::{
    CameraSource, CameraTls, DisconnectReason, FrameSink, IngestObserver, NoopObserver, Resolution, SourceMode, Vendor,
    run_camera,
};
pub use multipart::{DropReason, MultipartCaps};
