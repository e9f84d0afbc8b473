//! A scene's marker model (phase A, paper 6.1 and 7): trained on the scene's
//! own training clip, as the paper trained on video of each environment
//! (section 10), with the simulator's exact labels standing in for the
//! supervisor's hand-picked pixels.
//!
//! Training frames go through the same camera JPEG round trip as the
//! evaluated frames (when it is on), and the model is made exactly as
//! `respectful train --image --mask` makes it with its defaults
//! ([`calibrate`]: the detector's blur (7.2), a quarter of the labelled area
//! held out to set the operating point, the labelled markers' sizes
//! recorded for the detector). So the suite measures the model a user
//! deploys. (It used to train on every labelled pixel with no sizes, a
//! model no user gets; on `hd-crossing` that one lost a marker that the
//! deployed model finds, docs/benchmarks.md.)

use super::error::EvalError;
use crate::codec::default_codec;
use crate::natural_order::natural_cmp;
use crate::sim::Scene;
use crate::sim::training::{SimTrainError, labeled_images};
use crate::vision::calibrate::{CalibrateOptions, LABEL_BACKGROUND, LABEL_MARKER, LabeledImage, calibrate};
use crate::vision::{EtaTable, FeatureSet, Model, TrainOptions};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// A training clip's labelled frames.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    pub images: Vec<LabeledImage>,
    /// Wall time to render and compress them, milliseconds.
    pub collect_ms: f64,
}

/// `count` indices spread evenly over `indices` (all of them when `count` is
/// `None` or larger).
pub fn spread(indices: &[u32], count: Option<u32>) -> Vec<u32> {
    match count {
        Some(n) if (n as usize) < indices.len() => {
            let n = (n as usize).max(1);
            (0..n).map(|i| indices[i * indices.len() / n]).collect()
        }
        _ => indices.to_vec(),
    }
}

/// Renders frames `indices` of `scene` with their labels and passes them
/// through the camera's JPEG at `jpeg_quality` (none: raw pixels), in
/// parallel over frames.
pub fn training_set(scene: &Scene, indices: &[u32], jpeg_quality: Option<u8>) -> Result<TrainingSet, EvalError> {
    let started = Instant::now();
    let images = labeled_images(scene, indices, default_codec(), jpeg_quality).map_err(|e| match e {
        SimTrainError::Codec { index, source } => EvalError::Codec { index, source },
        SimTrainError::Train(source) => EvalError::Train { features: FeatureSet::All, source },
    })?;
    Ok(TrainingSet { images, collect_ms: started.elapsed().as_secs_f64() * 1e3 })
}

/// Where a run's model came from, for the reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelInfo {
    /// `trained` (from the scene's training clip) or `file`.
    pub source: &'static str,
    /// The model file, for `file`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    pub features: FeatureSet,
    pub stumps: usize,
    /// Pixel-weighted training error the trainer reported.
    pub training_error: f64,
    /// For `trained`: frames, labeled pixels and distinct colors trained on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training_frames: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marker_px: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub background_px: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub colors: Option<usize>,
    /// Wall time of boosting and of the η table build, milliseconds.
    pub train_ms: f64,
    pub table_ms: f64,
}

/// A model ready for the detector, with where it came from.
#[derive(Debug, Clone)]
pub struct PreparedModel {
    pub table: Arc<EtaTable>,
    pub info: ModelInfo,
}

/// Trains a model on `set` with the stumps restricted to `features`, as
/// `respectful train` does, and builds its η table for `eta_threshold`.
pub fn train_model(set: &TrainingSet, features: FeatureSet, eta_threshold: f32) -> Result<PreparedModel, EvalError> {
    calibrated(&set.images, features, eta_threshold, "trained", None, "the training clip")
}

/// [`calibrate`] with `respectful train`'s defaults, then the η table.
/// `what` names the images in an error.
fn calibrated(
    images: &[LabeledImage],
    features: FeatureSet,
    eta_threshold: f32,
    source: &'static str,
    path: Option<String>,
    what: &str,
) -> Result<PreparedModel, EvalError> {
    let options =
        CalibrateOptions { train: TrainOptions { features, ..TrainOptions::default() }, ..CalibrateOptions::default() };
    let started = Instant::now();
    let calibration = calibrate(images, &options, |_, _| {}, |_| {})
        .map_err(|source| EvalError::Calibrate { dir: what.to_string(), source })?;
    let train_ms = started.elapsed().as_secs_f64() * 1e3;
    let count = |want: u8| -> u64 {
        images.iter().map(|i| i.labels.as_raw().iter().filter(|&&l| l == want).count() as u64).sum()
    };
    let colors = calibration.model.training().training_colors;
    let mut prepared = prepare(calibration.model, eta_threshold, source, path)?;
    prepared.info.train_ms = train_ms;
    prepared.info.training_frames = Some(images.len() as u32);
    prepared.info.marker_px = Some(count(LABEL_MARKER));
    prepared.info.background_px = Some(count(LABEL_BACKGROUND));
    prepared.info.colors = Some(colors);
    Ok(prepared)
}

/// Loads a model written by `respectful train` and builds its η table.
pub fn load_model(path: &Path, eta_threshold: f32) -> Result<PreparedModel, EvalError> {
    let model = Model::load(path)?;
    prepare(model, eta_threshold, "file", Some(path.display().to_string()))
}

fn prepare(
    model: Model,
    eta_threshold: f32,
    source: &'static str,
    path: Option<String>,
) -> Result<PreparedModel, EvalError> {
    let info = ModelInfo {
        source,
        path,
        features: model.features(),
        stumps: model.stumps().len(),
        training_error: model.training().training_error,
        training_frames: None,
        marker_px: None,
        background_px: None,
        colors: None,
        train_ms: 0.0,
        table_ms: 0.0,
    };
    let table = EtaTable::build(Arc::new(model), eta_threshold)?;
    let table_ms = table.build_time().as_secs_f64() * 1e3;
    Ok(PreparedModel { table: Arc::new(table), info: ModelInfo { table_ms, ..info } })
}

/// Trains a model from a footage set's `train/` directory: every image
/// `NAME.png` (or `.jpg`) with its label mask `NAME.mask.png`, exactly as
/// `respectful train --image NAME.png --mask NAME.mask.png ...` does with
/// its defaults ([`calibrate`] on the labelled images), then builds its η
/// table.
pub fn train_from_set(dir: &Path, features: FeatureSet, eta_threshold: f32) -> Result<PreparedModel, EvalError> {
    let pairs = training_pairs(dir)?;
    let limits = crate::codec::DecodeLimits::default();
    let images = pairs
        .iter()
        .map(|(image, mask)| LabeledImage::load(image, mask, &limits))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| EvalError::Calibrate { dir: dir.display().to_string(), source })?;
    let dir_name = dir.display().to_string();
    calibrated(&images, features, eta_threshold, "footage train/", Some(dir_name.clone()), &dir_name)
}

/// `(image, mask)` pairs of a training directory, in natural name order.
fn training_pairs(dir: &Path) -> Result<Vec<(PathBuf, PathBuf)>, EvalError> {
    let io = |source| EvalError::TrainingDir { dir: dir.display().to_string(), source };
    let mut pairs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let lower = name.to_ascii_lowercase();
        if lower.ends_with(".mask.png")
            || !(lower.ends_with(".png") || lower.ends_with(".jpg") || lower.ends_with(".jpeg"))
        {
            continue;
        }
        let stem = name.rsplit_once('.').map_or(name.as_str(), |(s, _)| s);
        let mask = dir.join(format!("{stem}.mask.png"));
        if mask.is_file() {
            pairs.push((path, mask));
        }
    }
    if pairs.is_empty() {
        return Err(EvalError::NoTrainingPairs { dir: dir.display().to_string() });
    }
    pairs.sort_by(|a, b| natural_cmp(&a.0.to_string_lossy(), &b.0.to_string_lossy()));
    Ok(pairs)
}
