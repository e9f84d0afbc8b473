//! The boosted marker color classifier (paper 7.1, 7.1.1, eqs. 5, 9, 10)
//! and its versioned JSON file format.
//!
//! The strong classifier is `f(x) = Σ α_t h_t(x)` over decision stumps on
//! the nine color features (eq. 5); the marker probability is
//! `η = e^{2f} / (1 + e^{2f})` (eq. 9), so `η ≥ 0.5 ⇔ f ≥ 0`, the sign rule
//! of eq. 6. η depends only on the RGB value, which is what lets
//! [`super::table`] compile it into a lookup table.

use super::features::{ColorSpaces, Dim, FeatureSet, features_in};
use super::sizes::MarkerSizes;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` field of a model file.
pub const MODEL_FORMAT: &str = "respectful-marker-model";
/// The newest model file version this build reads and the one it writes.
/// Version 2 added the labelled markers' sizes (`marker_sizes`) and the
/// trainer's figures on the labels (`training.figures`); version 3 the
/// low quantile of the markers' sizes that ζ₁ follows
/// (`marker_sizes.low_area_fraction`). Older files are still read.
pub const MODEL_VERSION: u32 = 3;
/// The oldest model file version this build reads.
pub const MIN_MODEL_VERSION: u32 = 1;
/// Cap on the size of a model file, bytes. A 20-stump model is about 3 KiB.
pub const MAX_MODEL_BYTES: u64 = 4 << 20;
/// Cap on the number of stumps in a model.
pub const MAX_STUMPS: usize = 10_000;

/// Which side of the threshold votes "marker" (paper eq. 10 and its complement).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "i8", into = "i8")]
pub enum Polarity {
    /// `h_{d,j}`: +1 when `X[d] ≥ j`, else −1. Written as `1`.
    AtLeast,
    /// The complement `−h_{d,j}`: +1 when `X[d] < j`. Written as `-1`.
    Below,
}

impl TryFrom<i8> for Polarity {
    type Error = String;
    fn try_from(v: i8) -> Result<Self, String> {
        match v {
            1 => Ok(Polarity::AtLeast),
            -1 => Ok(Polarity::Below),
            other => Err(format!("polarity must be 1 or -1, got {other}")),
        }
    }
}

impl From<Polarity> for i8 {
    fn from(p: Polarity) -> i8 {
        match p {
            Polarity::AtLeast => 1,
            Polarity::Below => -1,
        }
    }
}

/// A weighted decision stump `α · h_{d,j}` or `α · (−h_{d,j})` (eq. 10).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stump {
    pub dim: Dim,
    /// `j`, in the units of `dim`.
    pub threshold: f32,
    pub polarity: Polarity,
    /// The vote's weight `α_t`, at least 0.
    pub alpha: f32,
}

impl Stump {
    /// `h(x) ∈ {−1, +1}` for a feature vector from [`super::features::features9`].
    pub fn vote(&self, x: &[f32; 9]) -> f32 {
        let at_least = x[self.dim.index()] >= self.threshold;
        if at_least == (self.polarity == Polarity::AtLeast) { 1.0 } else { -1.0 }
    }
}

/// What the trainer recorded about a model (informative; not used to classify).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSummary {
    /// Boosting rounds run (can be fewer than requested when training stopped early).
    pub rounds: usize,
    /// Distinct (color, label) samples used for training.
    pub training_colors: usize,
    /// Marker pixels (sum of counts) in the training split.
    pub marker_pixels: u64,
    /// Background pixels (sum of counts) in the training split.
    pub background_pixels: u64,
    /// Pixel-weighted error of the final classifier on the training split.
    pub training_error: f64,
    /// Pixel-weighted error on the validation split, when there was one.
    pub validation_error: Option<f64>,
    /// Why training ended.
    pub stopped: String,
    /// How well the model finds the labelled markers, when it was trained
    /// from labelled images (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub figures: Option<super::calibrate::Figures>,
}

/// A trained marker classifier: the stumps plus what detection must
/// reproduce (the feature set and the training blur, paper 7.2).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    features: FeatureSet,
    blur_sigma_px: f32,
    stumps: Vec<Stump>,
    spaces: ColorSpaces,
    training: TrainingSummary,
    marker_sizes: Option<MarkerSizes>,
    bias: f32,
}

/// Why a model is unusable or could not be read or written; names the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: model file is {len} bytes, over the {max} byte limit")]
    TooLarge { path: String, len: u64, max: u64 },
    #[error("{path}: line {line}, column {column}: {message}")]
    Json { path: String, line: usize, column: usize, message: String },
    #[error("{path}: not a respectful model file (format is {found:?}, expected {MODEL_FORMAT:?})")]
    WrongFormat { path: String, found: Option<String> },
    #[error(
        "{path}: model file version {found} is not supported (this build reads versions {MIN_MODEL_VERSION} to {MODEL_VERSION})"
    )]
    UnsupportedVersion { path: String, found: u64 },
    #[error("{path}: invalid model: {reason}")]
    Invalid { path: String, reason: String },
}

/// The model as stored on disk.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    version: u32,
    features: FeatureSet,
    /// σ_l of the training blur, pixels at 640x480.
    blur_sigma_px: f32,
    stumps: Vec<Stump>,
    training: TrainingSummary,
    /// Sizes of the labelled markers (version 2; absent when the model was
    /// trained from samples, not labelled images).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    marker_sizes: Option<MarkerSizes>,
    /// Subtracted from the stumps' sum (version 2; 0 in version 1).
    #[serde(default)]
    bias: f32,
}

impl Model {
    /// Checks the parts and assembles a model; the message says what is wrong.
    pub fn new(
        features: FeatureSet,
        blur_sigma_px: f32,
        stumps: Vec<Stump>,
        training: TrainingSummary,
    ) -> Result<Self, String> {
        if !(0.0..=50.0).contains(&blur_sigma_px) {
            return Err(format!("blur_sigma_px must be in 0..=50, got {blur_sigma_px}"));
        }
        if stumps.is_empty() {
            // f ≡ 0 would make η = 0.5 everywhere: every pixel a marker.
            return Err("a model needs at least one stump".into());
        }
        if stumps.len() > MAX_STUMPS {
            return Err(format!("{} stumps, over the limit of {MAX_STUMPS}", stumps.len()));
        }
        for (i, s) in stumps.iter().enumerate() {
            if !features.contains(s.dim) {
                return Err(format!("stump {i} uses dimension {} outside feature set {}", s.dim, features.name()));
            }
            if !s.threshold.is_finite() {
                return Err(format!("stump {i} has a non-finite threshold"));
            }
            if !(s.alpha.is_finite() && s.alpha >= 0.0) {
                return Err(format!("stump {i} has alpha {}, expected a finite value >= 0", s.alpha));
            }
        }
        let spaces = ColorSpaces::for_dims(stumps.iter().map(|s| s.dim));
        Ok(Self { features, blur_sigma_px, stumps, spaces, training, marker_sizes: None, bias: 0.0 })
    }

    /// The same model with `f` lowered by `bias` (see [`Self::bias`]).
    pub fn with_bias(mut self, bias: f32) -> Result<Self, String> {
        if !bias.is_finite() {
            return Err(format!("bias must be finite, got {bias}"));
        }
        self.bias = bias;
        Ok(self)
    }

    /// The operating point: `f(x) = Σ α_t h_t(x) − bias`, chosen by the
    /// trainer after boosting (see [`super::train::TrainOptions::target_recall`]).
    /// An extension beyond the paper, whose `f` is the sum alone (bias 0).
    /// A constant shift keeps η a function of the color, so the table still
    /// compiles it exactly.
    pub fn bias(&self) -> f32 {
        self.bias
    }

    /// The same model with the sizes of its labelled markers recorded.
    pub fn with_marker_sizes(mut self, sizes: Option<MarkerSizes>) -> Self {
        self.marker_sizes = sizes;
        self
    }

    /// The same model with its figures on the labels recorded.
    pub fn with_figures(mut self, figures: Option<super::calibrate::Figures>) -> Self {
        self.training.figures = figures;
        self
    }

    /// Sizes of the markers labelled in the training images, when known;
    /// the detector derives ζ₁, ζ₂, ζ₃ from them (see [`super::sizes`]).
    pub fn marker_sizes(&self) -> Option<&MarkerSizes> {
        self.marker_sizes.as_ref()
    }

    pub fn features(&self) -> FeatureSet {
        self.features
    }
    /// σ_l the model was trained with, pixels at 640x480 (paper 7.2).
    pub fn blur_sigma_px(&self) -> f32 {
        self.blur_sigma_px
    }
    pub fn stumps(&self) -> &[Stump] {
        &self.stumps
    }
    pub fn training(&self) -> &TrainingSummary {
        &self.training
    }

    /// The color spaces the stumps read; the rest are never computed.
    pub fn color_spaces(&self) -> ColorSpaces {
        self.spaces
    }

    /// `f(x)` of eq. 5 for a feature vector.
    pub fn f_features(&self, x: &[f32; 9]) -> f32 {
        self.stumps.iter().map(|s| s.alpha * s.vote(x)).sum::<f32>() - self.bias
    }

    /// `f` of an RGB color. This is the exact model every approximation is
    /// measured against.
    pub fn f(&self, rgb: [u8; 3]) -> f32 {
        self.f_features(&features_in(rgb[0], rgb[1], rgb[2], self.spaces))
    }

    /// η of eq. 9 for an RGB color, in `[0, 1]`.
    pub fn eta(&self, rgb: [u8; 3]) -> f32 {
        eta_of_f(self.f(rgb))
    }

    /// Serializes to the versioned JSON format.
    pub fn to_json(&self) -> String {
        let file = ModelFile {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            features: self.features,
            blur_sigma_px: self.blur_sigma_px,
            stumps: self.stumps.clone(),
            training: self.training.clone(),
            marker_sizes: self.marker_sizes,
            bias: self.bias,
        };
        serde_json::to_string_pretty(&file).expect("a model of plain numbers and strings always serializes")
    }

    /// Parses the JSON format; `path` only names the source in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, ModelError> {
        let json_err = |e: serde_json::Error| {
            let message = e.to_string();
            // serde_json appends the position; it is in the fields already.
            let message = message.rsplit_once(" at line ").map_or(message.as_str(), |(m, _)| m).to_string();
            ModelError::Json { path: path.to_string(), line: e.line(), column: e.column(), message }
        };
        // Format and version first, so a wrong or future file gets a precise
        // message rather than a complaint about some field.
        let value: serde_json::Value = serde_json::from_str(text).map_err(json_err)?;
        let format = value.get("format").and_then(serde_json::Value::as_str);
        if format != Some(MODEL_FORMAT) {
            return Err(ModelError::WrongFormat { path: path.into(), found: format.map(str::to_string) });
        }
        match value.get("version").map(serde_json::Value::as_u64) {
            Some(Some(v)) if (MIN_MODEL_VERSION as u64..=MODEL_VERSION as u64).contains(&v) => {}
            Some(Some(v)) => return Err(ModelError::UnsupportedVersion { path: path.into(), found: v }),
            Some(None) => {
                return Err(ModelError::Invalid { path: path.into(), reason: "`version` must be an integer".into() });
            }
            None => return Err(ModelError::Invalid { path: path.into(), reason: "missing field `version`".into() }),
        }
        let file: ModelFile = serde_json::from_str(text).map_err(json_err)?;
        if file.version < 2 && (file.marker_sizes.is_some() || file.training.figures.is_some() || file.bias != 0.0) {
            let reason = "`marker_sizes`, `bias` and `training.figures` need model file version 2".into();
            return Err(ModelError::Invalid { path: path.into(), reason });
        }
        if file.version < 3 && file.marker_sizes.is_some_and(|m| m.low_area_fraction.is_some()) {
            let reason = "`marker_sizes.low_area_fraction` needs model file version 3".into();
            return Err(ModelError::Invalid { path: path.into(), reason });
        }
        Model::new(file.features, file.blur_sigma_px, file.stumps, file.training)
            .and_then(|m| m.with_bias(file.bias))
            .map(|m| m.with_marker_sizes(file.marker_sizes))
            .map_err(|reason| ModelError::Invalid { path: path.into(), reason })
    }

    /// Reads a model file (at most [`MAX_MODEL_BYTES`]).
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let name = path.display().to_string();
        let io = |source| ModelError::Io { path: name.clone(), source };
        let len = std::fs::metadata(path).map_err(io)?.len();
        if len > MAX_MODEL_BYTES {
            return Err(ModelError::TooLarge { path: name, len, max: MAX_MODEL_BYTES });
        }
        let bytes = std::fs::read(path).map_err(io)?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| ModelError::Invalid { path: name.clone(), reason: format!("not UTF-8 text: {e}") })?;
        Self::from_json(text, &name)
    }

    /// Writes the model file, atomically: the text goes to a temporary file
    /// beside it, which then replaces `path`, so a proxy reloading the model
    /// never reads half a file.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Io { path: path.display().to_string(), source };
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        std::fs::write(&tmp, self.to_json() + "\n").map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }
}

/// `η = e^{2f} / (1 + e^{2f})` (eq. 9), without overflow for large `|f|`.
pub fn eta_of_f(f: f32) -> f32 {
    if f >= 0.0 {
        1.0 / (1.0 + (-2.0 * f).exp())
    } else {
        let e = (2.0 * f).exp();
        e / (1.0 + e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::test_support::yellow_model;

    #[test]
    fn eta_is_the_logistic_of_2f_and_stable() {
        assert_eq!(eta_of_f(0.0), 0.5);
        assert!((eta_of_f(1.0) - (2.0f32.exp() / (1.0 + 2.0f32.exp()))).abs() < 1e-6);
        assert!((eta_of_f(-1.0) + eta_of_f(1.0) - 1.0).abs() < 1e-6);
        assert_eq!(eta_of_f(1e6), 1.0);
        assert_eq!(eta_of_f(-1e6), 0.0);
        assert!(!eta_of_f(f32::MAX).is_nan() && !eta_of_f(-f32::MAX).is_nan());
    }

    #[test]
    fn stumps_vote_by_polarity() {
        let x = [0.0, 0.0, 0.0, 50.0, 0.9, 0.0, 0.0, 0.0, 0.0];
        let s = Stump { dim: Dim::Hue, threshold: 50.0, polarity: Polarity::AtLeast, alpha: 1.0 };
        assert_eq!(s.vote(&x), 1.0); // X[d] >= j
        assert_eq!(Stump { polarity: Polarity::Below, ..s }.vote(&x), -1.0);
        assert_eq!(Stump { threshold: 50.5, ..s }.vote(&x), -1.0);
    }

    #[test]
    fn model_classifies_yellow_and_not_blue() {
        let m = yellow_model();
        assert!((m.f([240, 200, 20]) - 1.5).abs() < 1e-6);
        assert!(m.eta([240, 200, 20]) > 0.95);
        assert!((m.f([20, 40, 240]) + 0.5).abs() < 1e-6);
        assert!(m.eta([20, 40, 240]) < 0.3);
        assert!(m.eta([128, 128, 128]) < 0.1);
        assert_eq!(m.color_spaces(), ColorSpaces { hsv: true, lab: false });
    }

    #[test]
    fn json_round_trips() {
        let m = yellow_model();
        let back = Model::from_json(&m.to_json(), "m.json").unwrap();
        assert_eq!(back, m);
        assert!(m.to_json().contains("\"polarity\": -1"));
    }

    #[test]
    fn bad_files_give_precise_errors() {
        let good = yellow_model().to_json();
        let err = Model::from_json("{\"format\": 1", "x.json").unwrap_err().to_string();
        assert!(err.starts_with("x.json: line 1"), "{err}");
        let err = Model::from_json("{\"hello\": 1}", "x.json").unwrap_err();
        assert!(matches!(err, ModelError::WrongFormat { found: None, .. }), "{err}");
        let err = Model::from_json("[1, 2]", "x.json").unwrap_err();
        assert!(matches!(err, ModelError::WrongFormat { found: None, .. }), "{err}");
        let err = Model::from_json("{\n\"format\": 3", "x.json").unwrap_err().to_string();
        assert_eq!(err, "x.json: line 2, column 11: EOF while parsing an object");
        let future = good.replace(&format!("\"version\": {MODEL_VERSION}"), "\"version\": 7");
        let err = Model::from_json(&future, "x.json").unwrap_err().to_string();
        assert!(err.contains("version 7 is not supported"), "{err}");
        let bad_pol = good.replacen("\"polarity\": 1", "\"polarity\": 3", 1);
        let err = Model::from_json(&bad_pol, "x.json").unwrap_err().to_string();
        assert!(err.contains("polarity must be 1 or -1") && err.contains("line"), "{err}");
        let no_stumps = serde_json::to_string(&ModelFile {
            format: MODEL_FORMAT.into(),
            version: 1,
            features: FeatureSet::Rgb,
            blur_sigma_px: 3.7,
            stumps: vec![],
            training: TrainingSummary::default(),
            marker_sizes: None,
            bias: 0.0,
        })
        .unwrap();
        let err = Model::from_json(&no_stumps, "x.json").unwrap_err().to_string();
        assert!(err.contains("at least one stump"), "{err}");
        let outside = good.replace("\"features\": \"all\"", "\"features\": \"rgb\"");
        let err = Model::from_json(&outside, "x.json").unwrap_err().to_string();
        assert!(err.contains("outside feature set rgb"), "{err}");
    }

    #[test]
    fn marker_sizes_round_trip_and_older_versions_keep_their_zeta1() {
        let sizes =
            MarkerSizes::from_measurements(&crate::vision::sizes::MeasuredMarker::alike(&[(0.002, 1.5); 60])).unwrap();
        let m = yellow_model().with_marker_sizes(Some(sizes));
        let text = m.to_json();
        assert!(text.contains("\"low_area_fraction\""), "{text}");
        assert_eq!(Model::from_json(&text, "m.json").unwrap(), m);
        // Version 2 had no quantile: such a file is refused with it, read without it.
        let v2 = text.replace(&format!("\"version\": {MODEL_VERSION}"), "\"version\": 2");
        let err = Model::from_json(&v2, "m.json").unwrap_err().to_string();
        assert!(err.contains("`marker_sizes.low_area_fraction` needs model file version 3"), "{err}");
        let v2 = v2.replace("\"low_area_fraction\": 0.002,", "");
        let old = Model::from_json(&v2, "m.json").unwrap();
        assert_eq!(old.marker_sizes().unwrap().low_area_fraction, None);
        assert_eq!(old.marker_sizes().unwrap().zeta1_area_fraction(), 0.002);
    }

    #[test]
    fn load_names_the_file() {
        let dir = std::env::temp_dir().join(format!("respectful-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.json");
        yellow_model().save(&p).unwrap();
        assert_eq!(Model::load(&p).unwrap(), yellow_model());
        std::fs::write(&p, b"\xff\xfe").unwrap();
        assert!(Model::load(&p).unwrap_err().to_string().contains("m.json"));
        let missing = dir.join("missing.json");
        assert!(Model::load(&missing).unwrap_err().to_string().contains("missing.json"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
