//! Phase C of the paper: tracking markers with SIR particle filters
//! (section 9), one filter per marker (9.2.4).
//!
//! Data flow per frame:
//!
//! ```text
//! EtaMap ──► IntegralImage ──► ParticleFilter::step per filter ──► Tracker: death,
//!  (η, u8)    (summed-area)     (eq. 13 transition, eqs. 14-18       entanglement, birth
//! Detections ───────────────►    observation, SIR resampling)       from detections, hold,
//!                                                                     uncovered detections,
//!                                                                     bridges ──► &[Track]
//! ```
//!
//! The hold, uncovered detections, bridges, the size memory and the weight exponent
//! ([`crate::params::TrackerParams::weight_exponent`]) are extensions beyond
//! the paper; each is documented where it is implemented.
//!
//! * [`integral`]: O(1) box integrals of η, exact for real-valued boxes.
//! * [`observation`]: the score of a box (eqs. 14-18).
//! * [`particle`]: the state (eq. 12), the transition (eq. 13), constraints.
//! * [`filter`]: one SIR filter with systematic resampling.
//! * [`tracker`]: the multi-target logic of 9.2.4 and the hold.
//! * [`hold`]: the privacy-first hold, an extension beyond the paper.
//! * [`cover`]: uncovered detections and bridges, extensions beyond the paper.
//! * [`size_memory`]: a marker's size kept through partial occlusion, an
//!   extension beyond the paper.
//!
//! All randomness comes from one seed: each filter owns a ChaCha8 stream
//! derived from the seed and its track id, and particles are processed in
//! fixed, independently seeded chunks, so a run is reproducible and does
//! not depend on the number of rayon threads. Call [`Tracker::update`] from
//! a blocking thread (it uses rayon), never from a tokio worker.

pub mod cover;
pub mod filter;
pub mod hold;
pub mod integral;
pub mod observation;
pub mod particle;
pub mod size_memory;
pub mod tracker;

pub use cover::{MIN_DETECTION_COVERAGE, bridge};
pub use filter::ParticleFilter;
pub use integral::IntegralImage;
pub use observation::{Observation, observe};
pub use particle::{Bounds, Motion, Particle};
pub use tracker::{DEFAULT_DT_S, MAX_DT_S, MAX_FILTERS, MIN_DT_S, Track, TrackKind, Tracker, TrackerError, clamp_dt_s};
