//! Phases A and B of the paper: the marker color classifier and the static
//! marker detector.
//!
//! ```text
//! training:  image + label mask ─blur─► (r,g,b,m) samples ─AdaBoost─► Model (JSON)
//! detection: frame ─shrink─► ─blur─► η via EtaTable ─threshold─► components ─ζ₁,ζ₂,ζ₃─► Detections + EtaMap
//! ```

pub mod adaboost;
pub mod blur;
pub mod calibrate;
pub mod color;
pub mod components;
pub mod detector;
mod eta;
pub mod features;
pub mod samples;
pub mod sizes;
pub mod table;
#[cfg(test)]
pub(crate) mod test_support;
pub mod train;
pub mod working;

pub use adaboost::{Model, ModelError, Polarity, Stump, TrainingSummary};
pub use blur::{GaussianBlur, gaussian_blur};
pub use detector::{DetectBuffers, Detector, DetectorError, DetectorOutput, Markers, Rejections};
pub use eta::{Detection, EtaMap};
pub use features::{Dim, FeatureSet, features9};
pub use samples::{Label, Sample};
pub use sizes::MarkerSizes;
pub use table::EtaTable;
pub use train::{TrainOptions, TrainReport, train};
