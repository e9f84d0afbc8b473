//! Frames through the proxy's own face locator ([`MarkerLocator`], the same
//! code the pipeline runs), scored per frame.
//!
//! Synthetic frames are rendered and then passed through JPEG at camera
//! quality before detection, by default: the proxy only ever sees camera
//! JPEGs, whose 4:2:0 chroma and block artifacts shift marker colors at
//! edges, and the paper's footage was MJPEG too (section 10). The truth is
//! geometric and does not change. Footage from disk is used as it is.
//!
//! Several variants (mode, color features) can run over the same frames at
//! once: each frame is rendered once and given to every variant's locator.
//! A run is deterministic for a fixed seed (the tracker's only randomness);
//! only the timings vary.

use super::metrics::{FrameScore, score_frame};
use super::model::{ModelInfo, PreparedModel, TrainingSet, spread, train_model, training_set};
pub use super::source::{EvalFrame, Footage, SceneFrames};
use super::summary::Summary;
use crate::codec::{CodecError, ImageFileError};
use crate::masking::{FaceMapping, MarkerPreset};
use crate::params::Params;
use crate::pipeline::{FaceLocator, LocatorError, MarkerLocator};
use crate::sim::{CAMERA_JPEG_QUALITY, Scenario, Scene, TruthError};
use crate::vision::table::TableError;
use crate::vision::train::TrainError;
use crate::vision::{FeatureSet, ModelError};
use serde::{Deserialize, Serialize};

/// Why an evaluation could not run; names the file, frame or scenario.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("truth file {path}: {source}")]
    Truth { path: String, source: TruthError },
    #[error("truth file {path}: {source}")]
    TruthIo { path: String, source: std::io::Error },
    #[error("truth file {path} is {len} bytes, over the {} byte limit", super::source::MAX_TRUTH_FILE_BYTES)]
    TruthTooLarge { path: String, len: u64 },
    #[error("truth file {path} lists no frames")]
    NoFrames { path: String },
    #[error("frame {frame}: {source}")]
    Frame { frame: String, source: ImageFileError },
    #[error("frame {frame} is {width}x{height} but {expected}")]
    FrameSize { frame: String, width: u32, height: u32, expected: String },
    #[error("scene frame {index}: {source}")]
    Codec { index: u32, source: CodecError },
    #[error("training a {} model: {source}", features.name())]
    Train { features: FeatureSet, source: TrainError },
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Locator(#[from] LocatorError),
}

/// Which part of the system is evaluated (paper 10.2.2 compares the first two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Phase B alone: every frame on its own, one ellipse per detection.
    Static,
    /// Phase C exactly as section 9.2 ([`TrackerParams::paper`](crate::params::TrackerParams::paper)).
    Paper,
    /// Phase C as the proxy runs it, with its extensions (the default).
    Tracker,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Static => "static",
            Mode::Paper => "paper",
            Mode::Tracker => "tracker",
        }
    }
    pub fn describe(self) -> &'static str {
        match self {
            Mode::Static => "static detector (phase B)",
            Mode::Paper => "paper tracker (9.2 exactly)",
            Mode::Tracker => "our tracker (extensions on)",
        }
    }
    /// The parameters this mode runs: `configured` (the defaults, or a
    /// camera's from `--config`), except the paper's tracker, which is
    /// always [`Params::paper`].
    pub fn params(self, configured: &Params) -> Params {
        match self {
            Mode::Paper => Params::paper(),
            Mode::Static | Mode::Tracker => *configured,
        }
    }
    pub fn tracking(self) -> bool {
        self != Mode::Static
    }
}

/// One configuration to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Variant {
    pub mode: Mode,
    /// Color dimensions of the model (paper 10.2.1).
    pub features: FeatureSet,
}

impl Variant {
    pub fn new(mode: Mode, features: FeatureSet) -> Self {
        Self { mode, features }
    }
    /// `mode/features`, e.g. `tracker/all`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.mode.name(), self.features.name())
    }
}

/// How to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// The tracker's seed.
    pub seed: u64,
    /// Evaluate only the first N frames.
    pub frames_limit: Option<u32>,
    /// JPEG quality of the camera round trip for synthetic frames (training
    /// and evaluation); `None` evaluates the rendered pixels.
    pub jpeg_quality: Option<u8>,
    /// Train on only N frames of the training clip, spread over it.
    pub training_frames: Option<u32>,
    /// Parameters of the static detector and our tracker (the paper's
    /// tracker runs [`Params::paper`]). Its η threshold also builds every
    /// model's table.
    pub params: Params,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            frames_limit: None,
            jpeg_quality: Some(CAMERA_JPEG_QUALITY),
            training_frames: None,
            params: Params::default(),
        }
    }
}

/// What a run reports while it works (for a progress bar).
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// Something slow with no frame count, e.g. training.
    Stage(&'a str),
    /// Frames of `source` are about to be evaluated.
    Frames { source: &'a str, total: u64 },
    /// One frame done (all variants).
    Frame,
}

/// One frame's result for one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRow {
    pub index: u32,
    pub frame: String,
    #[serde(flatten)]
    pub score: FrameScore,
    /// Markers the static detector found.
    pub detections: u32,
    /// Boxes the tracker output (0 for the static detector).
    pub tracks: u32,
    pub detect_ms: f64,
    pub track_ms: f64,
}

/// One variant over one scenario or footage.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// Scenario name or frames directory.
    pub source: String,
    pub width: u32,
    pub height: u32,
    pub fps: f32,
    /// The marker kind; `None` for footage masked with a custom face
    /// mapping (from `--config`).
    pub marker: Option<MarkerPreset>,
    /// Where the face is relative to the marker.
    pub face: FaceMapping,
    pub mode: Mode,
    /// The parameters the run used (paper section 10 units, at 640x480).
    pub params: Params,
    pub features: FeatureSet,
    pub seed: u64,
    /// Camera JPEG round trip of synthetic frames, if any.
    pub jpeg_quality: Option<u8>,
    pub model: ModelInfo,
    pub summary: Summary,
    pub rows: Vec<FrameRow>,
}

impl RunReport {
    pub fn variant(&self) -> Variant {
        Variant::new(self.mode, self.features)
    }
}

/// Runs every locator over `frames` in order, `dt = 1 / fps` between
/// frames; returns one row list per locator.
pub fn evaluate(
    frames: impl Iterator<Item = Result<EvalFrame, EvalError>>,
    locators: &mut [Box<dyn FaceLocator>],
    fps: f32,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<Vec<FrameRow>>, EvalError> {
    let mut rows: Vec<Vec<FrameRow>> = locators.iter().map(|_| Vec::new()).collect();
    let dt_s = 1.0 / fps;
    for (k, frame) in frames.enumerate() {
        let frame = frame?;
        let dt = (k > 0).then_some(dt_s);
        for (locator, rows) in locators.iter_mut().zip(rows.iter_mut()) {
            let located = locator.locate(&frame.image, dt);
            rows.push(FrameRow {
                index: frame.index,
                frame: frame.name.clone(),
                score: score_frame(&frame.map, &located.ellipses),
                detections: located.detections.len() as u32,
                tracks: located.tracks.len() as u32,
                detect_ms: located.detect.as_secs_f64() * 1e3,
                track_ms: located.track.as_secs_f64() * 1e3,
            });
        }
        progress(Progress::Frame);
    }
    Ok(rows)
}

/// Models for `variants`: `given` for all (the variant takes the model's
/// features), or one trained per distinct feature set on `set()`, its
/// table built at η `threshold`.
pub fn models_for(
    variants: &[Variant],
    given: Option<&PreparedModel>,
    set: impl FnOnce() -> Result<TrainingSet, EvalError>,
    threshold: f32,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<(Variant, PreparedModel)>, EvalError> {
    if let Some(m) = given {
        return Ok(variants.iter().map(|v| (Variant::new(v.mode, m.info.features), m.clone())).collect());
    }
    progress(Progress::Stage("rendering the training clip"));
    let set = set()?;
    let mut trained: Vec<PreparedModel> = Vec::new();
    let mut out = Vec::new();
    for v in variants {
        let model = match trained.iter().find(|m| m.info.features == v.features) {
            Some(m) => m.clone(),
            None => {
                progress(Progress::Stage(&format!("training a {} model", v.features.name())));
                let m = train_model(&set, v.features, threshold)?;
                trained.push(m.clone());
                m
            }
        };
        out.push((*v, model));
    }
    Ok(out)
}

fn locators(
    runs: &[(Variant, PreparedModel)],
    face: FaceMapping,
    options: &RunOptions,
) -> Result<Vec<Box<dyn FaceLocator>>, EvalError> {
    runs.iter()
        .map(|(v, m)| {
            let params = v.mode.params(&options.params);
            let l = MarkerLocator::new(m.table.clone(), params, face, v.mode.tracking(), options.seed)?;
            Ok(Box::new(l) as Box<dyn FaceLocator>)
        })
        .collect()
}

/// What the reports of one source share.
struct Source<'a> {
    name: &'a str,
    width: u32,
    height: u32,
    fps: f32,
    marker: Option<MarkerPreset>,
    face: FaceMapping,
    jpeg_quality: Option<u8>,
}

fn reports(
    src: &Source,
    runs: &[(Variant, PreparedModel)],
    rows: Vec<Vec<FrameRow>>,
    options: &RunOptions,
) -> Vec<RunReport> {
    runs.iter()
        .zip(rows)
        .map(|((v, m), rows)| RunReport {
            source: src.name.to_string(),
            width: src.width,
            height: src.height,
            fps: src.fps,
            marker: src.marker,
            face: src.face,
            mode: v.mode,
            params: v.mode.params(&options.params),
            features: v.features,
            seed: options.seed,
            jpeg_quality: src.jpeg_quality,
            model: m.info.clone(),
            summary: Summary::of_rows(&rows),
            rows,
        })
        .collect()
}

/// Runs each `(variant, model)` over the frames of a synthetic scene.
pub fn run_scene(
    name: &str,
    scene: &Scene,
    runs: &[(Variant, PreparedModel)],
    options: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<RunReport>, EvalError> {
    let marker = scene.script().marker.kind;
    let mut locators = locators(runs, marker.mapping(), options)?;
    let frames = SceneFrames::new(scene, options.frames_limit, options.jpeg_quality);
    progress(Progress::Frames { source: name, total: frames.len() as u64 });
    let fps = scene.fps() as f32;
    let rows = evaluate(frames, &mut locators, fps, progress)?;
    let src = Source {
        name,
        width: scene.width(),
        height: scene.height(),
        fps,
        marker: Some(marker),
        face: marker.mapping(),
        jpeg_quality: options.jpeg_quality,
    };
    Ok(reports(&src, runs, rows, options))
}

/// Runs `variants` over a suite scenario; without `model`, trains one model
/// per feature set from the scenario's training clip.
pub fn run_scenario(
    scenario: &Scenario,
    variants: &[Variant],
    model: Option<&PreparedModel>,
    options: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<RunReport>, EvalError> {
    let set = || {
        let indices = spread(&scenario.training_indices(), options.training_frames);
        training_set(&scenario.training_scene(), &indices, options.jpeg_quality)
    };
    let runs = models_for(variants, model, set, options.params.detector.eta_threshold, progress)?;
    run_scene(scenario.name(), scenario.scene(), &runs, options, progress)
}

/// Runs `variants` over annotated footage with the given model.
pub fn run_footage(
    footage: &Footage,
    variants: &[Variant],
    model: &PreparedModel,
    options: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<RunReport>, EvalError> {
    let runs: Vec<_> = variants.iter().map(|v| (Variant::new(v.mode, model.info.features), model.clone())).collect();
    let mut locators = locators(&runs, footage.face, options)?;
    let name = footage.dir.display().to_string();
    let total = options.frames_limit.map_or(footage.truth.len(), |n| (n as usize).min(footage.truth.len()));
    progress(Progress::Frames { source: &name, total: total as u64 });
    let mut size = (0, 0);
    let frames = footage.frames(options.frames_limit).inspect(|f| {
        if let Ok(f) = f {
            size = (f.map.width(), f.map.height());
        }
    });
    let rows = evaluate(frames, &mut locators, footage.fps, progress)?;
    let src = Source {
        name: &name,
        width: size.0,
        height: size.1,
        fps: footage.fps,
        marker: footage.marker,
        face: footage.face,
        jpeg_quality: None,
    };
    Ok(reports(&src, &runs, rows, options))
}
