//! Training in the proxy process, and what the page shows of the result.
//!
//! Paper 6.1 and 7.1: the supervisor labels marker and background pixels,
//! trains, looks at what the classifier gets wrong, adds those pixels and
//! trains again. Training is [`calibrate`] (the same code as `respectful
//! train --image/--mask`), with the camera's own detector parameters and
//! blur, on a blocking thread. The result is a [`Candidate`]: a model not in
//! use yet, its figures, and its η table, so that the page can show on any
//! frame what the proxy would do with it:
//!
//! * the classifier's η as a heat map (6.2.1, eq. 9);
//! * the components that pass ζ₁, ζ₂, ζ₃ (8.1) and those that do not;
//! * the face ellipses that would be painted: the proxy's own
//!   [`MarkerLocator`] with tracking off (phase B on that frame alone).
//!
//! "Add mistakes" ([`add_mistakes`]) turns every pixel the candidate
//! classifies as marker that is unlabeled and not within
//! [`MISTAKE_MARGIN_PX`] of a marker label into a background label. That is
//! only right when every visible marker is labelled, which the page says.

use super::store::LABEL_UNLABELED;
use crate::codec::{CodecError, DecodeLimits};
use crate::geometry::PixelRect;
use crate::masking::FaceMapping;
use crate::params::{Params, linear_scale};
use crate::pipeline::{FaceLocator, MarkerLocator};
use crate::vision::calibrate::{
    CalibrateError, CalibrateOptions, Figures, LABEL_BACKGROUND, LABEL_MARKER, LabeledImage, SplitFigures, calibrate,
};
use crate::vision::{Detection, Detector, EtaMap, EtaTable, Model, TrainOptions};
use image::{GrayImage, ImageEncoder as _, RgbImage};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Instant, SystemTime};

/// Most labelled pixels (summed over frames) one training takes: about 50
/// frames of 640x480 or 8 of 1920x1080. Training holds a few buffers per
/// pixel, so this bounds its memory (a few hundred MiB).
pub const MAX_TRAINING_PIXELS: u64 = 16 << 20;
/// Unlabeled pixels within this distance of a marker label (Chebyshev,
/// pixels at 640x480) are not turned into background by "add mistakes":
/// the blur spreads a marker's color over its edge, and labels drawn by
/// hand stop short of it.
pub const MISTAKE_MARGIN_PX: f32 = 10.0;
/// Most boxes of each kind shown on one frame.
pub const MAX_BOXES_SHOWN: usize = 64;
/// η below this (quantized, of 255) is left transparent in the heat map.
pub const HEAT_MIN_Q: u8 = 13;

/// What training needs to know about a camera.
#[derive(Debug, Clone)]
pub struct CameraSetup {
    pub id: String,
    pub params: Params,
    pub face: FaceMapping,
    pub seed: u64,
    pub limits: DecodeLimits,
    /// The camera's configured model file, where "apply" writes.
    pub model_path: PathBuf,
}

impl CameraSetup {
    pub fn from_config(cam: &crate::config::CameraConfig) -> Self {
        Self {
            id: cam.id.clone(),
            params: cam.params,
            face: cam.face,
            seed: cam.pipeline.seed,
            limits: cam.pipeline.limits,
            model_path: cam.model_path.clone(),
        }
    }
}

/// Why no candidate came out.
#[derive(Debug, thiserror::Error)]
pub enum TrainFailure {
    #[error("no frame has labels yet: paint marker and background pixels first")]
    NothingLabelled,
    #[error("the labelled frames hold {0} pixels, over the {MAX_TRAINING_PIXELS} a training takes: delete some frames")]
    TooManyPixels(u64),
    #[error("{0}")]
    Calibrate(#[from] CalibrateError),
    #[error("building the model's eta table: {0}")]
    Table(#[from] crate::vision::table::TableError),
    #[error("the camera's parameters do not fit the model: {0}")]
    Locator(#[from] crate::pipeline::LocatorError),
    #[error("encoding the heat map: {0}")]
    Encode(#[from] CodecError),
}

/// A pixel rectangle as `[x0, y0, x1, y1]` (exclusive ends).
fn rect(r: &PixelRect) -> [u32; 4] {
    [r.x0, r.y0, r.x1, r.y1]
}

#[derive(Debug, Clone, Serialize)]
pub struct MarkerJson {
    pub bounds: [u32; 4],
    pub pixels: u32,
    pub found: bool,
    pub validation: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct FalseDetectionJson {
    pub bounds: [u32; 4],
    pub pixels: u32,
    pub labelled_background_px: u32,
}

/// The figures of one labelled frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameFigures {
    pub id: u32,
    pub training: SplitFigures,
    pub validation: SplitFigures,
    pub markers: Vec<MarkerJson>,
    /// Largest first.
    pub false_detections: Vec<FalseDetectionJson>,
}

/// What the page shows of a candidate.
#[derive(Debug, Clone, Serialize)]
pub struct CandidateReport {
    pub usable: bool,
    pub problems: Vec<String>,
    pub figures: Figures,
    pub frames: Vec<FrameFigures>,
    /// Boosting rounds of the last pass.
    pub rounds: usize,
    pub passes: usize,
    pub train_ms: u64,
    /// Background labels "add mistakes" made before this training.
    pub mistakes_added_px: Option<u64>,
    /// Seconds since 1970 (UTC).
    pub trained_unix_s: u64,
}

/// A trained model, not in use yet.
#[derive(Debug)]
pub struct Candidate {
    pub model: Model,
    pub table: Arc<EtaTable>,
    pub report: CandidateReport,
    /// The labels it was trained from, by frame id.
    pub trained_from: Vec<(u32, GrayImage)>,
}

/// Trains on the labelled ones of `frames` (`(id, pixels, labels)`) with
/// `passes` calibration passes. Blocking: seconds of CPU.
pub fn train(
    setup: &CameraSetup,
    frames: Vec<(u32, RgbImage, GrayImage)>,
    passes: usize,
    mistakes_added_px: Option<u64>,
) -> Result<Candidate, TrainFailure> {
    let started = Instant::now();
    let labelled: Vec<_> =
        frames.into_iter().filter(|(_, _, l)| l.as_raw().iter().any(|&v| v != LABEL_UNLABELED)).collect();
    if labelled.is_empty() {
        return Err(TrainFailure::NothingLabelled);
    }
    let pixels: u64 = labelled.iter().map(|(_, i, _)| u64::from(i.width()) * u64::from(i.height())).sum();
    if pixels > MAX_TRAINING_PIXELS {
        return Err(TrainFailure::TooManyPixels(pixels));
    }
    let ids: Vec<u32> = labelled.iter().map(|(id, _, _)| *id).collect();
    let images: Vec<LabeledImage> = labelled
        .into_iter()
        .map(|(id, image, labels)| LabeledImage { name: format!("frame {id:04}"), image, labels })
        .collect();
    let detector = setup.params.detector;
    let options = CalibrateOptions {
        train: TrainOptions { blur_sigma_px: detector.blur_sigma_px, ..TrainOptions::default() },
        passes,
        detector,
        ..CalibrateOptions::default()
    };
    let cal = calibrate(&images, &options, |_, _| {}, |_| {})?;
    let table = Arc::new(EtaTable::build(Arc::new(cal.model.clone()), detector.eta_threshold)?);
    let frames = ids
        .iter()
        .zip(&cal.images)
        .map(|(&id, r)| FrameFigures {
            id,
            training: r.training,
            validation: r.validation,
            markers: r
                .markers
                .iter()
                .map(|m| MarkerJson {
                    bounds: rect(&m.bounds),
                    pixels: m.pixels,
                    found: m.found,
                    validation: m.validation,
                })
                .collect(),
            false_detections: r
                .false_detections
                .iter()
                .map(|f| FalseDetectionJson {
                    bounds: rect(&f.bounds),
                    pixels: f.pixels,
                    labelled_background_px: f.labelled_background_px,
                })
                .collect(),
        })
        .collect();
    let report = CandidateReport {
        usable: cal.figures.usable(),
        problems: cal.figures.problems.clone(),
        figures: cal.figures.clone(),
        frames,
        rounds: cal.passes.last().map_or(0, |p| p.train.rounds.len()),
        passes: cal.figures.passes,
        train_ms: started.elapsed().as_millis() as u64,
        mistakes_added_px,
        trained_unix_s: unix_s(SystemTime::now()),
    };
    let trained_from = ids.into_iter().zip(images).map(|(id, li)| (id, li.labels)).collect();
    Ok(Candidate { model: cal.model, table, report, trained_from })
}

pub fn unix_s(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// A box on the frame.
#[derive(Debug, Clone, Serialize)]
pub struct BoxJson {
    /// Center and size, pixels.
    pub x: f32,
    pub y: f32,
    pub w: f32,
    pub h: f32,
    pub pixels: u32,
    pub confidence: f32,
    /// Why it is not a marker (`aspect`: outside ζ₂..ζ₃, `sparse`: fills
    /// too little of its box); empty for accepted components.
    pub rejected: &'static str,
}

fn box_json(d: &Detection, rejected: &'static str) -> BoxJson {
    BoxJson { x: d.bbox.x, y: d.bbox.y, w: d.bbox.w, h: d.bbox.h, pixels: d.pixels, confidence: d.confidence, rejected }
}

#[derive(Debug, Clone, Serialize)]
pub struct EllipseJson {
    pub x: f32,
    pub y: f32,
    pub rx: f32,
    pub ry: f32,
}

/// What the candidate does on one frame.
#[derive(Debug, Clone, Serialize)]
pub struct OverlayJson {
    pub width: u32,
    pub height: u32,
    /// Components that pass ζ₁, ζ₂, ζ₃ and the fill test: the markers.
    pub markers: Vec<BoxJson>,
    /// Large enough but rejected by shape.
    pub rejected: Vec<BoxJson>,
    /// Components below ζ₁.
    pub too_small: usize,
    /// The face ellipses the proxy would paint (tracking off).
    pub ellipses: Vec<EllipseJson>,
    /// Share of the frame's pixels classified marker.
    pub marker_pixel_share: f64,
}

/// Runs the candidate on `image` as the proxy would; returns the overlay
/// and the η map. Blocking (rayon).
pub fn run_on(
    setup: &CameraSetup,
    candidate: &Candidate,
    image: &RgbImage,
) -> Result<(OverlayJson, EtaMap), TrainFailure> {
    let mut detector = Detector::with_table(Arc::clone(&candidate.table), setup.params.detector)
        .map_err(crate::pipeline::LocatorError::from)?;
    let out = detector.detect(image);
    let mut locator = MarkerLocator::new(Arc::clone(&candidate.table), setup.params, setup.face, false, setup.seed)?;
    let located = locator.locate(image, None);
    let tq = candidate.table.threshold_q();
    let marker_px = out.eta.as_raw().iter().filter(|&&q| q >= tq).count();
    let mut rejected: Vec<BoxJson> = out.rejected.bad_aspect.iter().map(|d| box_json(d, "aspect")).collect();
    rejected.extend(out.rejected.sparse.iter().map(|d| box_json(d, "sparse")));
    rejected.truncate(MAX_BOXES_SHOWN);
    let overlay = OverlayJson {
        width: image.width(),
        height: image.height(),
        markers: located.detections.iter().take(MAX_BOXES_SHOWN).map(|d| box_json(d, "")).collect(),
        rejected,
        too_small: out.rejected.too_small,
        ellipses: located
            .faces
            .ellipses()
            .iter()
            .take(MAX_BOXES_SHOWN)
            .map(|e| EllipseJson { x: e.x, y: e.y, rx: e.rx, ry: e.ry })
            .collect(),
        marker_pixel_share: marker_px as f64 / (image.width() as f64 * image.height() as f64).max(1.0),
    };
    Ok((overlay, out.eta))
}

/// η as an RGBA PNG: transparent where η is near 0, then blue through
/// yellow to red, more opaque as η rises; pixels at or over the threshold
/// are drawn solid.
pub fn heat_map_png(eta: &EtaMap, threshold_q: u8) -> Result<Vec<u8>, CodecError> {
    let mut rgba = Vec::with_capacity(eta.as_raw().len() * 4);
    for &q in eta.as_raw() {
        if q < HEAT_MIN_Q {
            rgba.extend_from_slice(&[0, 0, 0, 0]);
            continue;
        }
        let t = q as f32 / 255.0;
        // blue (0) → cyan (1/3) → yellow (2/3) → red (1)
        let (r, g, b) = if t < 1.0 / 3.0 {
            (0.0, 3.0 * t, 1.0)
        } else if t < 2.0 / 3.0 {
            let s = 3.0 * t - 1.0;
            (s, 1.0, 1.0 - s)
        } else {
            (1.0, 1.0 - (3.0 * t - 2.0), 0.0)
        };
        let a = if q >= threshold_q { 220.0 } else { 60.0 + 120.0 * t };
        rgba.extend_from_slice(&[(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8, a as u8]);
    }
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgba, eta.width(), eta.height(), image::ExtendedColorType::Rgba8)
        .map_err(|e| CodecError::Encode(e.to_string()))?;
    Ok(out)
}

/// Pixels within `r` (Chebyshev distance) of a `true` one.
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let pass = |src: &[bool], len: usize, count: usize, at: &dyn Fn(usize, usize) -> usize| -> Vec<bool> {
        let mut out = vec![false; src.len()];
        let mut prefix = vec![0u32; len + 1];
        for line in 0..count {
            for i in 0..len {
                prefix[i + 1] = prefix[i] + src[at(line, i)] as u32;
            }
            for i in 0..len {
                let (lo, hi) = (i.saturating_sub(r), (i + r + 1).min(len));
                out[at(line, i)] = prefix[hi] > prefix[lo];
            }
        }
        out
    };
    let rows = pass(mask, w, h, &|y, x| y * w + x);
    pass(&rows, h, w, &|x, y| y * w + x)
}

/// "Add mistakes" on one frame: the labels with every pixel the candidate
/// classifies as marker (η at or over the threshold) that is unlabeled and
/// not near a marker label made background; returns them and how many
/// labels were added. Blocking (rayon).
pub fn add_mistakes(
    setup: &CameraSetup,
    candidate: &Candidate,
    image: &RgbImage,
    labels: &GrayImage,
) -> Result<(GrayImage, u64), TrainFailure> {
    let (w, h) = image.dimensions();
    let mut detector = Detector::with_table(Arc::clone(&candidate.table), setup.params.detector)
        .map_err(crate::pipeline::LocatorError::from)?;
    let eta = detector.detect(image).eta;
    let tq = candidate.table.threshold_q();
    let marker: Vec<bool> = labels.as_raw().iter().map(|&l| l == LABEL_MARKER).collect();
    let r = (MISTAKE_MARGIN_PX * linear_scale(w, h)).round().max(1.0) as usize;
    let near = dilate(&marker, w as usize, h as usize, r);
    let mut out = labels.clone();
    let mut added = 0u64;
    for (i, (l, &q)) in out.iter_mut().zip(eta.as_raw()).enumerate() {
        if q >= tq && *l == LABEL_UNLABELED && !near[i] {
            *l = LABEL_BACKGROUND;
            added += 1;
        }
    }
    Ok((out, added))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Luma, Rgb};

    #[test]
    fn dilation_reaches_exactly_r() {
        let (w, h) = (9, 7);
        let mut m = vec![false; w * h];
        m[3 * w + 4] = true;
        let d = dilate(&m, w, h, 2);
        for y in 0..h {
            for x in 0..w {
                let inside = x.abs_diff(4) <= 2 && y.abs_diff(3) <= 2;
                assert_eq!(d[y * w + x], inside, "({x}, {y})");
            }
        }
    }

    /// A gray frame with two yellow blobs, one labelled marker (and some
    /// background), one left unlabeled: the blob nobody labelled is the
    /// mistake "add mistakes" labels, the labelled one and its rim are not.
    #[test]
    fn train_then_add_mistakes_labels_the_unlabelled_marker_colored_pixels() {
        let (w, h) = (640u32, 480u32);
        let mut image = RgbImage::from_fn(w, h, |x, y| {
            let v = 70 + ((x * 3 + y * 5) % 60) as u8;
            Rgb([v, v, v.saturating_add(20)])
        });
        let mut labels = GrayImage::from_pixel(w, h, Luma([LABEL_UNLABELED]));
        for (cx, cy, label) in [(160u32, 200u32, true), (480, 200, false)] {
            for y in cy - 20..cy + 20 {
                for x in cx - 30..cx + 30 {
                    image.put_pixel(x, y, Rgb([235, 195, 25]));
                    if label {
                        labels.put_pixel(x, y, Luma([LABEL_MARKER]));
                    }
                }
            }
        }
        for y in (300..460).step_by(3) {
            for x in (20..620).step_by(3) {
                labels.put_pixel(x, y, Luma([LABEL_BACKGROUND]));
            }
        }
        let mut setup = CameraSetup::from_config(
            &crate::config::Config::for_demo("127.0.0.1:0".parse().unwrap(), "http://127.0.0.1:9/".parse().unwrap())
                .cameras[0],
        );
        setup.params.tracker.particles = 100;
        let candidate = train(&setup, vec![(1, image.clone(), labels.clone())], 0, None).unwrap();
        assert_eq!(candidate.report.frames.len(), 1);
        assert!(candidate.report.figures.training.marker_recall > 0.9, "{:?}", candidate.report.figures);
        let (overlay, eta) = run_on(&setup, &candidate, &image).unwrap();
        assert_eq!(overlay.markers.len(), 2, "both blobs are markers to the model: {overlay:?}");
        // A face ellipse per marker, and each marker's own box (the hat preset).
        assert_eq!(overlay.ellipses.len(), 4);
        assert!(heat_map_png(&eta, candidate.table.threshold_q()).unwrap().starts_with(b"\x89PNG"));

        let (fixed, added) = add_mistakes(&setup, &candidate, &image, &labels).unwrap();
        // Most of the 60x40 blob (its blurred rim may fall under the threshold).
        assert!(added >= 60 * 40 * 9 / 10, "{added}");
        assert_eq!(fixed.get_pixel(480, 200).0[0], LABEL_BACKGROUND, "the unlabelled blob");
        assert_eq!(fixed.get_pixel(160, 200).0[0], LABEL_MARKER, "labels are kept");
        assert_eq!(fixed.get_pixel(160 + 31, 200).0[0], LABEL_UNLABELED, "the rim of a labelled marker");
        assert_eq!(fixed.get_pixel(20, 20).0[0], LABEL_UNLABELED, "gray stays unlabeled");

        let nothing = GrayImage::from_pixel(w, h, Luma([LABEL_UNLABELED]));
        assert!(matches!(train(&setup, vec![(1, image, nothing)], 0, None), Err(TrainFailure::NothingLabelled)));
    }
}
