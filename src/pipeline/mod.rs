//! Per-camera processing between ingest and the viewers.
//!
//! ```text
//! ingest ─Inbox::push─► FrameQueue (drop-oldest) ─► MaskPool: N threads take ─► Publisher ─► viewers
//!                       one per camera                the cameras in turns;
//!                                                     Worker: deadline, MaskStep,
//!                                                     metrics, hold frames
//! ```
//!
//! [`MaskStep`] is the per-frame path (decode → chroma check → tracker reset
//! → t_i → locate → paint → encode), written once: the pool's [`Worker`],
//! `respectful mask` and `respectful eval` all drive it.

pub mod chroma;
pub mod config;
mod locator;
pub mod pool;
pub mod publish;
pub mod queue;
pub mod status;
pub mod step;
mod worker;

#[cfg(test)]
mod tests;

pub use config::{FailurePolicy, PipelineConfig};
pub use locator::{LocatorError, MarkerLocator};
pub use pool::{Inbox, MaskPool};
pub use publish::{Published, Publisher, Subscriber};
pub use queue::FrameQueue;
pub use status::{CameraStatus, StatusSnapshot};
pub use step::{Held, MaskStep, PaintReport, Reset, StageTimes, StepReport};
pub use worker::{HOLD_LOG_INTERVAL, Outcome, Worker};

use crate::codec::Pixels;
use crate::masking::Faces;
use crate::tracking::Track;
use crate::vision::Detection;
use image::RgbImage;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Finds the faces to cover in one decoded frame. Stateful: the tracker
/// carries markers from frame to frame.
pub trait FaceLocator: Send + std::fmt::Debug {
    /// The face ellipses for `image`. `dt_s` is the real time since the
    /// previous frame of the same connection and size, `None` after a reset.
    fn locate(&mut self, image: &RgbImage, dt_s: Option<f32>) -> Located;
    /// [`locate`](Self::locate) for decoded pixels in either form; the
    /// step calls this. By default the planes are converted to RGB; a
    /// locator that works on a smaller copy can make it from the planes.
    fn locate_pixels(&mut self, pixels: &Pixels, dt_s: Option<f32>) -> Located {
        self.locate(&pixels.to_rgb(), dt_s)
    }
    /// Forgets every marker (camera reconnected, frame size changed, or a
    /// previous call panicked).
    fn reset(&mut self);
}

/// What a [`FaceLocator`] found in one frame.
#[derive(Debug, Clone, Default)]
pub struct Located {
    /// Markers found by the static detector (phase B).
    pub detections: Vec<Detection>,
    /// Marker boxes from the tracker (phase C); empty without tracking.
    pub tracks: Vec<Track>,
    /// The face ellipses to paint: one per track, or per detection without
    /// tracking. Only a locator can make them (see [`Faces`]).
    pub faces: Faces,
    /// Time spent in the detector (blur, classification, components).
    pub detect: Duration,
    /// Time spent in the tracker.
    pub track: Duration,
}

/// The locator of a camera, installed once its model is loaded. Empty
/// means "no model": every frame becomes a privacy hold.
pub type LocatorSlot = Arc<Mutex<Option<Box<dyn FaceLocator>>>>;
