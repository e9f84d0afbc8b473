//! Training from labelled images, with figures a user can act on, and the
//! calibration loop of paper 7.1 (an extension of its procedure).
//!
//! The paper's supervisor trains, looks at what the classifier gets wrong,
//! adds those pixels to the training set and trains again (7.1). This
//! module does that in-process on label masks (255 marker, 0 background,
//! anything else unlabeled), so `respectful train` and a calibration page
//! can share it: [`calibrate`] takes [`LabeledImage`]s and returns the
//! model, [`Figures`] (stored in the model file), a report per image with
//! the labelled markers found and missed and the largest false detections,
//! and a per-pixel [`MistakeMap`].
//!
//! * **Validation split.** Pixels next to each other have nearly the same
//!   color after the blur, so a random split of pixels would validate on
//!   copies of the training pixels. The split is by *area*: each image is
//!   cut into tiles of [`TILE_PX`] (at 640x480); a seeded share of the tiles
//!   is held out, and each labelled marker goes, whole, to the split of the
//!   tile holding its center. The figures are those of a model trained on
//!   the training split alone. The model returned is then trained once
//!   more, with the same options, on every labelled pixel: a camera has a
//!   few labelled frames, and a quarter of them is too much to leave out
//!   of the model (measured on real footage trained from frames picked at
//!   random, docs/evaluation.md, "Training frames a camera has not seen":
//!   faces missed 15.2% -> 12.7%). Its
//!   sizes and image reports are its own, and its validation figures, if
//!   anything, understate it.
//! * **Found** means what the detector would do: the image is blurred with
//!   the model's σ_l, classified, grouped into components and put through
//!   ζ₁, ζ₂, ζ₃ (as derived below) and the fill test, and a labelled
//!   marker is found when at least [`FOUND_FRACTION`] of its pixels lie in
//!   accepted components.
//! * **Sizes.** The components that recover labelled markers give the
//!   marker sizes recorded in the model ([`super::sizes`]).
//! * **Calibration passes** (7.1): the labelled training pixels the model
//!   gets wrong are added to the samples once more (their weight doubles),
//!   and the model is trained again.
//! * **Lighting variants** ([`LIGHTING_GAINS`]): every labelled pixel also
//!   trains as the same surface under less and more light.

use super::adaboost::Model;
use super::blur::gaussian_blur;
use super::components::Component;
use super::detector::{Verdict, judge};
use super::samples::{ColorCounts, Label, Sample};
use super::sizes::{MarkerSizes, MeasuredMarker};
use super::table::{classify_exact_into, threshold_q};
use super::train::{RoundReport, TrainError, TrainOptions, TrainReport, train};
use crate::codec::{DecodeLimits, read_image_file};
use crate::geometry::PixelRect;
use crate::params::{DetectorParams, Params, linear_scale};
use image::{GrayImage, RgbImage};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Label value of a marker pixel.
pub const LABEL_MARKER: u8 = 255;
/// Label value of a background pixel.
pub const LABEL_BACKGROUND: u8 = 0;
/// Side of the validation split's tiles, pixels at 640x480.
pub const TILE_PX: f32 = 40.0;
/// A labelled marker is found when this share of its pixels is detected.
pub const FOUND_FRACTION: f64 = 0.5;
/// Labelled marker pixels closer than this (Chebyshev distance, pixels) are
/// one marker: a label drawn from saturated pixels breaks a hat into pieces.
pub const MARKER_JOIN_PX: u32 = 2;
/// Labelled markers of fewer pixels are specks of labelling, not markers:
/// their pixels count in the pixel figures but not as markers.
pub const MIN_LABELLED_MARKER_PX: u32 = 8;
/// A model is usable when, on its validation split, at least this share of
/// the labelled marker pixels is classified marker...
pub const MIN_USABLE_RECALL: f64 = 0.90;
/// ... and at most this share of the labelled background pixels is.
pub const MAX_USABLE_FPR: f64 = 0.01;
/// A validation split holding fewer labelled markers than this is judged
/// together with the training split: the tiles held out of six frames
/// can hold one marker, and whether its few hundred pixels reached 90%
/// recall then decided alone whether `train` called the model usable
/// (one held-out hat at 88.8% failed a model that found every marker).
pub const MIN_JUDGED_MARKERS: usize = 3;
/// Cap on calibration passes.
pub const MAX_PASSES: usize = 20;
/// Cap on labelled images.
pub const MAX_IMAGES: usize = 10_000;
/// The default [`CalibrateOptions::lighting_gains`], an extension beyond
/// the paper: a labelled pixel also trains as the same surface under a
/// little less and a little more light, its 8-bit RGB scaled by 2^(±1/3)
/// (and clamped), as a camera's exposure and a hat's shaded and lit sides
/// shift it. A few training frames show a marker under a few lights, and
/// the uniform color prior ([`super::train::TrainOptions::color_prior`])
/// makes every color they do not show background: without this a hat lit
/// a little more brightly than in the labels, or in shade, is not marker
/// color at all. Background pixels get the same variants, so the classes
/// keep their balance and a background color stays background in any of
/// these lights. Measured (docs/evaluation.md, "Training frames a camera
/// has not seen") on real footage trained from frames picked at random,
/// after the refit on every label: faces missed 12.7% -> 11.2% and face
/// pixels visible 4.5% -> 3.5%, for 16.8% -> 18.2% of other people's face
/// pixels painted; scaling by 2^(±2/3) as well missed as many faces and
/// painted more. On the synthetic suite, faces missed rose (98 -> 113 on
/// average over three seeds, with the refit) at the same share of face
/// pixels visible.
pub const LIGHTING_GAINS: [f32; 2] = [0.79, 1.26];
/// Cap on reported regions (false detections, missed markers) per image.
pub const MAX_REGIONS_PER_IMAGE: usize = 5;

/// A training image and its label mask (same size; 255 marker, 0
/// background, anything else unlabeled).
#[derive(Debug, Clone)]
pub struct LabeledImage {
    /// Names the image in reports.
    pub name: String,
    pub image: RgbImage,
    pub labels: GrayImage,
}

impl LabeledImage {
    /// Reads an image and its mask; the mask's pure white pixels are marker,
    /// pure black background, the rest unlabeled (as `respectful train` reads them).
    pub fn load(image_path: &Path, mask_path: &Path, limits: &DecodeLimits) -> Result<Self, CalibrateError> {
        let image = read_image_file(image_path, limits)?;
        let mask = read_image_file(mask_path, limits)?;
        if image.dimensions() != mask.dimensions() {
            return Err(CalibrateError::SizeMismatch {
                image: image_path.display().to_string(),
                mask: mask_path.display().to_string(),
                image_size: image.dimensions(),
                mask_size: mask.dimensions(),
            });
        }
        let labels = GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
            image::Luma([match mask.get_pixel(x, y).0 {
                [255, 255, 255] => LABEL_MARKER,
                [0, 0, 0] => LABEL_BACKGROUND,
                _ => 128,
            }])
        });
        Ok(Self { name: image_path.display().to_string(), image, labels })
    }
}

/// Why no model could be trained from the labels.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error(transparent)]
    Image(#[from] crate::codec::ImageFileError),
    #[error("mask {mask} is {}x{} but image {image} is {}x{}; they must be the same size",
        .mask_size.0, .mask_size.1, .image_size.0, .image_size.1)]
    SizeMismatch { image: String, mask: String, image_size: (u32, u32), mask_size: (u32, u32) },
    #[error("{0}: the label mask and the image differ in size")]
    LabelSize(String),
    #[error("no labelled images")]
    NoImages,
    #[error("{0} labelled images, over the limit of {MAX_IMAGES}")]
    TooManyImages(usize),
    #[error("calibration passes must be at most {MAX_PASSES}, got {0}")]
    TooManyPasses(usize),
    #[error("validation fraction must be in [0, 1), got {0}")]
    BadValidationFraction(f64),
    #[error("the labels hold no {} pixel", .0.name())]
    MissingClass(Label),
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// How to train from labels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrateOptions {
    /// The trainer's options; its `validation_fraction` must be 0 (the
    /// split here is by area, see the module docs).
    pub train: TrainOptions,
    /// Share of each image's tiles held out for validation, in `[0, 1)`.
    /// Default 0.25.
    pub validation_fraction: f64,
    /// Seed of the split.
    pub seed: u64,
    /// Calibration passes after the first training (7.1). Default 0.
    pub passes: usize,
    /// The detector's parameters (stated at 640x480), for "found"; ζ₁, ζ₂,
    /// ζ₃ left unset are derived from the labelled markers.
    pub detector: DetectorParams,
    /// Each labelled training pixel is also added with its color scaled by
    /// each of these gains (see [`LIGHTING_GAINS`]). Empty: the labelled
    /// colors only, as the paper trains.
    pub lighting_gains: &'static [f32],
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        Self {
            train: TrainOptions::default(),
            validation_fraction: 0.25,
            seed: 0,
            passes: 0,
            detector: DetectorParams::default(),
            lighting_gains: &LIGHTING_GAINS,
        }
    }
}

/// Pixel and marker figures on one split of the labels.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitFigures {
    /// Labelled marker pixels.
    pub marker_pixels: u64,
    /// Share of them classified marker (η ≥ threshold).
    pub marker_recall: f64,
    /// Labelled background pixels.
    pub background_pixels: u64,
    /// Share of them classified marker.
    pub background_fpr: f64,
    /// Labelled markers (joined pieces of at least [`MIN_LABELLED_MARKER_PX`]).
    pub markers: usize,
    /// Of them, found by the detector's pipeline.
    pub markers_found: usize,
}

impl SplitFigures {
    /// Both splits' pixels and markers as one.
    pub fn pooled(&self, o: &SplitFigures) -> SplitFigures {
        let share = |a: f64, n: u64, b: f64, m: u64| {
            if n + m > 0 { (a * n as f64 + b * m as f64) / (n + m) as f64 } else { 0.0 }
        };
        SplitFigures {
            marker_pixels: self.marker_pixels + o.marker_pixels,
            marker_recall: share(self.marker_recall, self.marker_pixels, o.marker_recall, o.marker_pixels),
            background_pixels: self.background_pixels + o.background_pixels,
            background_fpr: share(self.background_fpr, self.background_pixels, o.background_fpr, o.background_pixels),
            markers: self.markers + o.markers,
            markers_found: self.markers_found + o.markers_found,
        }
    }

    fn add(&mut self, o: &Counts) {
        let (m, b) = (self.marker_pixels, self.background_pixels);
        let hits = self.marker_recall * m as f64 + o.marker_hits as f64;
        let fps = self.background_fpr * b as f64 + o.background_hits as f64;
        self.marker_pixels += o.marker_px;
        self.background_pixels += o.background_px;
        self.marker_recall = if self.marker_pixels > 0 { hits / self.marker_pixels as f64 } else { 0.0 };
        self.background_fpr = if self.background_pixels > 0 { fps / self.background_pixels as f64 } else { 0.0 };
        self.markers += o.markers;
        self.markers_found += o.found;
    }

    /// `recall 97.1% of 5231 marker px, FPR 0.42% of 10 400 background px, 11/12 markers found`.
    pub fn describe(&self) -> String {
        format!(
            "marker recall {:.1}% of {} px, background FPR {:.2}% of {} px, {}/{} labelled markers found",
            100.0 * self.marker_recall,
            self.marker_pixels,
            100.0 * self.background_fpr,
            self.background_pixels,
            self.markers_found,
            self.markers
        )
    }
}

/// What a model trained from labels is known to do; stored in the model
/// file (`training.figures`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Figures {
    pub training: SplitFigures,
    /// `None` when nothing was held out.
    pub validation: Option<SplitFigures>,
    /// Calibration passes run after the first training.
    pub passes: usize,
    /// Why the model is not usable; empty when it is.
    pub problems: Vec<String>,
}

impl Figures {
    /// The figures the verdict is on, and what they are: the validation
    /// split when there is one holding at least [`MIN_JUDGED_MARKERS`]
    /// labelled markers; with fewer, both splits together; without one,
    /// the training split.
    pub fn judged(&self) -> (SplitFigures, String) {
        match &self.validation {
            Some(v) if v.markers >= MIN_JUDGED_MARKERS => (*v, "the validation split".into()),
            Some(v) => {
                let s = if v.markers == 1 { "" } else { "s" };
                let what = format!(
                    "the training and validation splits together (the validation split holds {} labelled marker{s}, \
                     too few to judge alone)",
                    v.markers
                );
                (self.training.pooled(v), what)
            }
            None => (self.training, "the training split".into()),
        }
    }
    pub fn usable(&self) -> bool {
        self.problems.is_empty()
    }

    /// Fills [`Figures::problems`] from the judged figures.
    fn judge(&mut self) {
        let (judged, split) = self.judged();
        let mut problems = Vec::new();
        if judged.marker_recall < MIN_USABLE_RECALL {
            problems.push(format!(
                "marker recall on {split} is {:.1}%, below {:.0}%: the model misses marker colors",
                100.0 * judged.marker_recall,
                100.0 * MIN_USABLE_RECALL
            ));
        }
        if judged.background_fpr > MAX_USABLE_FPR {
            problems.push(format!(
                "background false-positive rate on {split} is {:.2}%, above {:.0}%: background colors pass as marker",
                100.0 * judged.background_fpr,
                100.0 * MAX_USABLE_FPR
            ));
        }
        if judged.markers == 0 {
            problems.push(format!("no labelled marker of at least {MIN_LABELLED_MARKER_PX} pixels in {split}"));
        }
        self.problems = problems;
    }
}

/// A labelled marker and whether the pipeline found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelledMarker {
    pub bounds: PixelRect,
    /// Labelled pixels.
    pub pixels: u32,
    pub validation: bool,
    pub found: bool,
}

/// A detection none of whose pixels is labelled marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FalseDetection {
    pub bounds: PixelRect,
    /// Pixels of the component.
    pub pixels: u32,
    /// Of them, labelled background (0 means: on unlabeled pixels only,
    /// so label that area to tell).
    pub labelled_background_px: u32,
}

/// Per-pixel mistakes of one image: [`MistakeMap::MISSED_MARKER`],
/// [`MistakeMap::FALSE_MARKER`] or 0.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MistakeMap {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl MistakeMap {
    /// A labelled marker pixel classified background.
    pub const MISSED_MARKER: u8 = 1;
    /// A labelled background pixel classified marker.
    pub const FALSE_MARKER: u8 = 2;
}

/// What the model does on one labelled image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageReport {
    pub name: String,
    pub training: SplitFigures,
    pub validation: SplitFigures,
    pub markers: Vec<LabelledMarker>,
    /// Largest first, at most [`MAX_REGIONS_PER_IMAGE`].
    pub false_detections: Vec<FalseDetection>,
    pub mistakes: MistakeMap,
}

/// One training pass (the first, then each calibration pass).
#[derive(Debug, Clone, PartialEq)]
pub struct PassReport {
    /// 0 for the first training.
    pub pass: usize,
    pub figures: Figures,
    /// Labelled training pixels added to the samples again for the next pass.
    pub mistakes_added_px: u64,
    pub train: TrainReport,
}

/// The result: the model (with its sizes and figures recorded) and the reports.
#[derive(Debug, Clone)]
pub struct Calibration {
    pub model: Model,
    pub figures: Figures,
    pub images: Vec<ImageReport>,
    pub passes: Vec<PassReport>,
    pub marker_sizes: Option<MarkerSizes>,
}

/// One image prepared: blurred, split, markers joined.
struct Prepared {
    blurred: RgbImage,
    /// Per pixel: `Some(true)` validation, `Some(false)` training, `None` unlabeled.
    split: Vec<Option<bool>>,
    /// Per pixel: index into `markers` + 1 for labelled marker pixels, 0 otherwise.
    marker_of: Vec<u32>,
    markers: Vec<(PixelRect, u32, bool)>,
}

#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    marker_px: u64,
    marker_hits: u64,
    background_px: u64,
    background_hits: u64,
    markers: usize,
    found: usize,
}

/// Trains a model from labelled images and measures it; `on_round` sees
/// every boosting round of every pass, `on_pass` every pass's figures.
pub fn calibrate(
    images: &[LabeledImage],
    options: &CalibrateOptions,
    mut on_round: impl FnMut(usize, &RoundReport),
    mut on_pass: impl FnMut(&PassReport),
) -> Result<Calibration, CalibrateError> {
    if images.is_empty() {
        return Err(CalibrateError::NoImages);
    }
    if images.len() > MAX_IMAGES {
        return Err(CalibrateError::TooManyImages(images.len()));
    }
    if options.passes > MAX_PASSES {
        return Err(CalibrateError::TooManyPasses(options.passes));
    }
    if !(0.0..1.0).contains(&options.validation_fraction) {
        return Err(CalibrateError::BadValidationFraction(options.validation_fraction));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
    let mut prepared = Vec::with_capacity(images.len());
    for li in images {
        if li.image.dimensions() != li.labels.dimensions() {
            return Err(CalibrateError::LabelSize(li.name.clone()));
        }
        prepared.push(prepare(li, options, &mut rng));
    }
    // Both classes must be in training; else nothing is held out.
    let has = |label: u8, validation: Option<bool>| {
        images.iter().zip(&prepared).any(|(li, p)| {
            li.labels
                .as_raw()
                .iter()
                .zip(&p.split)
                .any(|(&l, s)| l == label && (validation.is_none() || *s == validation))
        })
    };
    for (label, class) in [(LABEL_MARKER, Label::Marker), (LABEL_BACKGROUND, Label::Background)] {
        if !has(label, None) {
            return Err(CalibrateError::MissingClass(class));
        }
    }
    if !has(LABEL_MARKER, Some(false)) || !has(LABEL_BACKGROUND, Some(false)) {
        for p in &mut prepared {
            p.split.iter_mut().for_each(|s| *s = s.map(|_| false));
            p.markers.iter_mut().for_each(|m| m.2 = false);
        }
    }
    let any_validation = prepared.iter().any(|p| p.split.contains(&Some(true)));

    let mut counts = ColorCounts::default();
    for (li, p) in images.iter().zip(&prepared) {
        add_labelled_pixels(&mut counts, li, p, Split::Training, None, options.lighting_gains);
    }
    let train_options = TrainOptions { validation_fraction: 0.0, ..options.train };
    let mut passes = Vec::new();
    let mut pass = 0;
    loop {
        let samples: Vec<Sample> = counts.clone().into_samples();
        let (model, train_report) = train(&samples, &train_options, |r| on_round(pass, r))?;
        let evaluated = evaluate(&model, images, &prepared, options, any_validation);
        let mut figures = evaluated.figures.clone();
        figures.passes = pass;
        let mistakes_px: u64 = evaluated
            .images
            .iter()
            .zip(&prepared)
            .map(|(r, p)| {
                r.mistakes.data.iter().zip(&p.split).filter(|(m, s)| **m != 0 && **s == Some(false)).count() as u64
            })
            .sum();
        let report = PassReport { pass, figures: figures.clone(), mistakes_added_px: 0, train: train_report };
        if pass == options.passes || mistakes_px == 0 {
            on_pass(&report);
            passes.push(report);
            // The figures stay those of the model trained without the
            // held-out tiles; the model kept is trained again with them (see
            // the module docs), and its sizes and image reports are its own.
            let (model, evaluated) = if any_validation {
                for (li, p) in images.iter().zip(&prepared) {
                    add_labelled_pixels(&mut counts, li, p, Split::Validation, None, options.lighting_gains);
                }
                let (refit, _) = train(&counts.into_samples(), &train_options, |_| {})?;
                let evaluated = evaluate(&refit, images, &prepared, options, any_validation);
                (refit, evaluated)
            } else {
                (model, evaluated)
            };
            let model = model.with_marker_sizes(evaluated.sizes).with_figures(Some(figures.clone()));
            return Ok(Calibration { model, figures, images: evaluated.images, passes, marker_sizes: evaluated.sizes });
        }
        // 7.1: add the mistakes and train again.
        for ((li, p), r) in images.iter().zip(&prepared).zip(&evaluated.images) {
            add_labelled_pixels(&mut counts, li, p, Split::Training, Some(&r.mistakes), options.lighting_gains);
        }
        let report = PassReport { mistakes_added_px: mistakes_px, ..report };
        on_pass(&report);
        passes.push(report);
        pass += 1;
    }
}

/// Which of an image's labelled pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Split {
    Training,
    Validation,
}

/// Adds the labelled pixels of one split of one image (only those
/// `mistakes` marks, when given) to the color counts, each also scaled by
/// every gain of `lighting_gains`.
fn add_labelled_pixels(
    counts: &mut ColorCounts,
    li: &LabeledImage,
    p: &Prepared,
    split: Split,
    mistakes: Option<&MistakeMap>,
    lighting_gains: &[f32],
) {
    let want = Some(split == Split::Validation);
    for (i, (px, &l)) in p.blurred.as_raw().chunks_exact(3).zip(li.labels.as_raw()).enumerate() {
        if p.split[i] != want || mistakes.is_some_and(|m| m.data[i] == 0) {
            continue;
        }
        let label = match l {
            LABEL_MARKER => Label::Marker,
            LABEL_BACKGROUND => Label::Background,
            _ => continue,
        };
        let rgb = [px[0], px[1], px[2]];
        counts.add(label, rgb);
        for &gain in lighting_gains {
            counts.add(label, relit(rgb, gain));
        }
    }
}

/// `rgb` with every channel scaled by `gain`, rounded and clamped to 8 bits.
fn relit(rgb: [u8; 3], gain: f32) -> [u8; 3] {
    rgb.map(|c| (f32::from(c) * gain).round().clamp(0.0, 255.0) as u8)
}

fn prepare(li: &LabeledImage, options: &CalibrateOptions, rng: &mut impl Rng) -> Prepared {
    let (w, h) = li.image.dimensions();
    let k = linear_scale(w, h);
    let blurred = gaussian_blur(&li.image, options.train.blur_sigma_px * k);
    let tile = ((TILE_PX * k).round() as u32).max(1);
    let (tiles_x, tiles_y) = (w.div_ceil(tile), h.div_ceil(tile));
    let held: Vec<bool> = (0..tiles_x * tiles_y)
        .map(|_| options.validation_fraction > 0.0 && rng.random_bool(options.validation_fraction))
        .collect();
    let tile_of = |x: u32, y: u32| held[((y / tile) * tiles_x + x / tile) as usize];

    let labels = li.labels.as_raw();
    let (marker_of, pieces) = join_markers(labels, w, h);
    let markers: Vec<(PixelRect, u32, bool)> = pieces
        .iter()
        .map(|(b, n)| {
            let (cx, cy) = ((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2);
            (*b, *n, tile_of(cx.min(w - 1), cy.min(h - 1)))
        })
        .collect();
    let split = (0..(w * h) as usize)
        .map(|i| {
            let (x, y) = ((i as u32) % w, (i as u32) / w);
            match labels[i] {
                LABEL_MARKER => Some(markers[marker_of[i] as usize - 1].2),
                LABEL_BACKGROUND => Some(tile_of(x, y)),
                _ => None,
            }
        })
        .collect();
    Prepared { blurred, split, marker_of, markers }
}

/// Groups labelled marker pixels within [`MARKER_JOIN_PX`] of each other:
/// per pixel the 1-based group (0 for other pixels) and per group its
/// bounds and pixel count.
fn join_markers(labels: &[u8], w: u32, h: u32) -> (Vec<u32>, Vec<(PixelRect, u32)>) {
    let mut group = vec![0u32; labels.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let r = MARKER_JOIN_PX as i64;
    for start in 0..labels.len() {
        if labels[start] != LABEL_MARKER || group[start] != 0 {
            continue;
        }
        let id = out.len() as u32 + 1;
        group[start] = id;
        stack.push(start);
        let (mut b, mut n) = (PixelRect { x0: u32::MAX, y0: u32::MAX, x1: 0, y1: 0 }, 0u32);
        while let Some(i) = stack.pop() {
            let (x, y) = ((i as u32 % w) as i64, (i as u32 / w) as i64);
            n += 1;
            b = PixelRect {
                x0: b.x0.min(x as u32),
                y0: b.y0.min(y as u32),
                x1: b.x1.max(x as u32 + 1),
                y1: b.y1.max(y as u32 + 1),
            };
            for ny in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
                for nx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                    let j = (ny * w as i64 + nx) as usize;
                    if labels[j] == LABEL_MARKER && group[j] == 0 {
                        group[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        out.push((b, n));
    }
    (group, out)
}

struct Evaluated {
    figures: Figures,
    images: Vec<ImageReport>,
    sizes: Option<MarkerSizes>,
}

/// 8-connected components of `q >= threshold`, with a per-pixel component
/// index (+1; 0 for non-marker pixels).
fn components_with_ids(q: &[u8], w: u32, h: u32, threshold: u8) -> (Vec<u32>, Vec<Component>) {
    let mut id = vec![0u32; q.len()];
    let mut comps = Vec::new();
    let mut stack = Vec::new();
    for start in 0..q.len() {
        if q[start] < threshold || id[start] != 0 {
            continue;
        }
        let cid = comps.len() as u32 + 1;
        id[start] = cid;
        stack.push(start);
        let mut c = Component {
            pixels: 0,
            bounds: PixelRect { x0: u32::MAX, y0: u32::MAX, x1: 0, y1: 0 },
            sum_x: 0,
            sum_y: 0,
            eta_sum_q: 0,
        };
        while let Some(i) = stack.pop() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            c.pixels += 1;
            c.sum_x += x as u64;
            c.sum_y += y as u64;
            c.eta_sum_q += q[i] as u64;
            c.bounds = PixelRect {
                x0: c.bounds.x0.min(x),
                y0: c.bounds.y0.min(y),
                x1: c.bounds.x1.max(x + 1),
                y1: c.bounds.y1.max(y + 1),
            };
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let j = (ny * w + nx) as usize;
                    if q[j] >= threshold && id[j] == 0 {
                        id[j] = cid;
                        stack.push(j);
                    }
                }
            }
        }
        comps.push(c);
    }
    (id, comps)
}

fn evaluate(
    model: &Model,
    images: &[LabeledImage],
    prepared: &[Prepared],
    options: &CalibrateOptions,
    any_validation: bool,
) -> Evaluated {
    let eta_threshold = options.detector.eta_threshold;
    let tq = threshold_q(eta_threshold);
    struct Classified {
        q: Vec<u8>,
        id: Vec<u32>,
        comps: Vec<Component>,
        /// Per labelled marker: the component holding most of its pixels and how many.
        best: Vec<Option<(u32, u32)>>,
    }
    let mut classified = Vec::with_capacity(images.len());
    let mut measured = Vec::new();
    for (li, p) in images.iter().zip(prepared) {
        let (w, h) = li.image.dimensions();
        let mut q = vec![0u8; (w * h) as usize];
        classify_exact_into(model, eta_threshold, &p.blurred, &mut q);
        let (id, comps) = components_with_ids(&q, w, h, tq);
        let mut tally: Vec<rustc_hash::FxHashMap<u32, u32>> = vec![Default::default(); p.markers.len()];
        for (i, &m) in p.marker_of.iter().enumerate() {
            if m != 0 && id[i] != 0 {
                *tally[m as usize - 1].entry(id[i]).or_default() += 1;
            }
        }
        let best: Vec<Option<(u32, u32)>> =
            tally.iter().map(|t| t.iter().max_by_key(|(c, n)| (**n, u32::MAX - **c)).map(|(c, n)| (*c, *n))).collect();
        for ((_, n, _), b) in p.markers.iter().zip(&best) {
            let found =
                b.filter(|(_, hits)| *n >= MIN_LABELLED_MARKER_PX && *hits as f64 >= FOUND_FRACTION * *n as f64);
            if let Some((c, _)) = found {
                let comp = &comps[c as usize - 1];
                let aspect = comp.bounds.width() as f32 / comp.bounds.height() as f32;
                measured.push(MeasuredMarker {
                    area_fraction: comp.pixels as f64 / (w as f64 * h as f64),
                    aspect,
                    labelled_px: *n,
                });
            }
        }
        classified.push(Classified { q, id, comps, best });
    }
    let sizes = MarkerSizes::from_measurements(&measured);
    let detector = options.detector.with_marker_sizes(sizes.as_ref());

    let mut training = SplitFigures::default();
    let mut validation = SplitFigures::default();
    let mut reports = Vec::with_capacity(images.len());
    for ((li, p), c) in images.iter().zip(prepared).zip(&classified) {
        let (w, h) = li.image.dimensions();
        let scaled = Params { detector, ..Params::default() }.scaled_to(w, h).detector;
        let accepted: Vec<bool> = c.comps.iter().map(|comp| judge(comp, &scaled, w, h) == Verdict::Marker).collect();
        let (mut tr, mut va) = (Counts::default(), Counts::default());
        let mut mistakes = vec![0u8; (w * h) as usize];
        let mut marker_hits_accepted = vec![0u32; p.markers.len()];
        let mut comp_labels = vec![(0u32, 0u32); c.comps.len()]; // (marker px, background px)
        for (i, &l) in li.labels.as_raw().iter().enumerate() {
            let Some(is_val) = p.split[i] else { continue };
            let counts = if is_val { &mut va } else { &mut tr };
            let hit = c.q[i] >= tq;
            let comp = c.id[i];
            match l {
                LABEL_MARKER => {
                    counts.marker_px += 1;
                    if hit {
                        counts.marker_hits += 1;
                    } else {
                        mistakes[i] = MistakeMap::MISSED_MARKER;
                    }
                    if comp != 0 {
                        comp_labels[comp as usize - 1].0 += 1;
                        if accepted[comp as usize - 1] {
                            marker_hits_accepted[p.marker_of[i] as usize - 1] += 1;
                        }
                    }
                }
                _ => {
                    counts.background_px += 1;
                    if hit {
                        counts.background_hits += 1;
                        mistakes[i] = MistakeMap::FALSE_MARKER;
                    }
                    if comp != 0 {
                        comp_labels[comp as usize - 1].1 += 1;
                    }
                }
            }
        }
        let mut markers = Vec::new();
        for (k, (bounds, n, is_val)) in p.markers.iter().enumerate() {
            if *n < MIN_LABELLED_MARKER_PX {
                continue;
            }
            let found = marker_hits_accepted[k] as f64 >= FOUND_FRACTION * *n as f64;
            let counts = if *is_val { &mut va } else { &mut tr };
            counts.markers += 1;
            counts.found += found as usize;
            markers.push(LabelledMarker { bounds: *bounds, pixels: *n, validation: *is_val, found });
        }
        let _ = &c.best;
        let mut false_detections: Vec<FalseDetection> = c
            .comps
            .iter()
            .zip(&accepted)
            .zip(&comp_labels)
            .filter(|((_, a), (m, _))| **a && *m == 0)
            .map(|((comp, _), (_, b))| FalseDetection {
                bounds: comp.bounds,
                pixels: comp.pixels,
                labelled_background_px: *b,
            })
            .collect();
        false_detections.sort_by_key(|f| std::cmp::Reverse((f.labelled_background_px > 0, f.pixels)));
        false_detections.truncate(MAX_REGIONS_PER_IMAGE);
        let (mut t, mut v) = (SplitFigures::default(), SplitFigures::default());
        t.add(&tr);
        v.add(&va);
        training.add(&tr);
        validation.add(&va);
        reports.push(ImageReport {
            name: li.name.clone(),
            training: t,
            validation: v,
            markers,
            false_detections,
            mistakes: MistakeMap { width: w, height: h, data: mistakes },
        });
    }
    // A split without both classes cannot say how well the model does.
    let validation =
        (any_validation && validation.marker_pixels > 0 && validation.background_pixels > 0).then_some(validation);
    let mut figures = Figures { training, validation, passes: 0, problems: Vec::new() };
    figures.judge();
    Evaluated { figures, images: reports, sizes }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Luma, Rgb};

    /// A gray scene with yellow blobs (markers) and a few yellowish-brown
    /// patches, labelled with `bg_per_marker` background pixels per marker pixel.
    fn scene(seed: u64, bg_per_marker: usize) -> LabeledImage {
        let (w, h) = (640u32, 480u32);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut image = RgbImage::from_fn(w, h, |x, y| {
            let v = 60 + ((x * 7 + y * 13) % 90) as u8;
            Rgb([v, v.saturating_add(10), v.saturating_add(30)])
        });
        let mut labels = GrayImage::from_pixel(w, h, Luma([128]));
        let mut marker_px = 0usize;
        for k in 0..6u32 {
            let (cx, cy) = (60 + k * 95, 100 + (k % 2) * 200);
            for y in cy - 10..cy + 10 {
                for x in cx - 16..cx + 16 {
                    let shade = rng.random_range(0..40u8);
                    image.put_pixel(x, y, Rgb([230 - shade, 190 - shade, 20 + shade / 2]));
                    // Label a small core only, as a hurried labeller would.
                    if (y as i32 - cy as i32).abs() < 3 && (x as i32 - cx as i32).abs() < 3 {
                        labels.put_pixel(x, y, Luma([LABEL_MARKER]));
                        marker_px += 1;
                    }
                }
            }
        }
        // Yellowish-brown patches (the hard case), labelled background.
        for k in 0..4u32 {
            let (x0, y0) = (40 + k * 150, 420);
            for y in y0..y0 + 40 {
                for x in x0..x0 + 60 {
                    image.put_pixel(x, y, Rgb([150, 120, 70]));
                    labels.put_pixel(x, y, Luma([LABEL_BACKGROUND]));
                }
            }
        }
        // Background labels: random pixels far from the markers.
        let mut placed = 0;
        while placed < marker_px * bg_per_marker {
            let (x, y) = (rng.random_range(0..w), rng.random_range(0..h));
            let near = (0..6u32).any(|k| {
                let (cx, cy) = (60 + k * 95, 100 + (k % 2) * 200);
                x.abs_diff(cx) < 30 && y.abs_diff(cy) < 25
            });
            if !near && labels.get_pixel(x, y).0[0] == 128 {
                labels.put_pixel(x, y, Luma([LABEL_BACKGROUND]));
                placed += 1;
            }
            if placed >= (w * h) as usize / 2 {
                break;
            }
        }
        LabeledImage { name: format!("scene{seed}"), image, labels }
    }

    #[test]
    fn heavily_imbalanced_labels_still_find_the_marker() {
        // 500 background pixels per marker pixel (and more: the brown patches).
        let images: Vec<LabeledImage> = (0..4).map(|s| scene(s, 500)).collect();
        let (m, b) = images.iter().fold((0u64, 0u64), |(m, b), li| {
            let raw = li.labels.as_raw();
            (
                m + raw.iter().filter(|&&l| l == LABEL_MARKER).count() as u64,
                b + raw.iter().filter(|&&l| l == LABEL_BACKGROUND).count() as u64,
            )
        });
        assert!(b > 500 * m, "{b} background vs {m} marker pixels");
        let options = CalibrateOptions::default();
        let cal = calibrate(&images, &options, |_, _| {}, |_| {}).unwrap();
        let v = cal.figures.validation.unwrap();
        assert!(v.marker_recall >= 0.95, "{}", v.describe());
        assert!(v.markers > 0 && v.markers_found == v.markers, "{}", v.describe());
        assert!(cal.figures.usable(), "{:?}", cal.figures.problems);
        // Sizes recorded: 24 markers, wider than tall, each a few hundred pixels.
        let sizes = cal.marker_sizes.unwrap();
        assert!(sizes.markers >= 20, "{sizes:?}");
        assert!(sizes.min_aspect > 1.0 && sizes.max_aspect < 3.5, "{sizes:?}");
        assert!(sizes.min_area_fraction > 1e-4 && sizes.max_area_fraction < 3e-3, "{sizes:?}");
        assert_eq!(cal.model.marker_sizes(), Some(&sizes));
        assert_eq!(cal.model.training().figures.as_ref(), Some(&cal.figures));

        // The same labels without class balance: the background's weight wins.
        let unbalanced = CalibrateOptions {
            train: TrainOptions { balance_classes: false, ..TrainOptions::default() },
            ..CalibrateOptions::default()
        };
        let cal_u = calibrate(&images, &unbalanced, |_, _| {}, |_| {}).unwrap();
        let vu = cal_u.figures.validation.unwrap();
        assert!(vu.marker_recall <= v.marker_recall, "{} vs {}", vu.describe(), v.describe());
    }

    #[test]
    fn a_poor_model_says_why_and_where() {
        // A patch painted like the markers but labelled background: no
        // color rule can tell them apart, and with balanced classes the
        // markers (more weight) win, so the patch is a false detection.
        let mut li = scene(7, 3);
        for p in li.labels.pixels_mut().filter(|p| p.0[0] == LABEL_BACKGROUND) {
            p.0[0] = 128; // only the patch is background
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        for y in 400..420 {
            for x in 300..330 {
                let shade = rng.random_range(0..40u8);
                li.image.put_pixel(x, y, Rgb([230 - shade, 190 - shade, 20 + shade / 2]));
                li.labels.put_pixel(x, y, Luma([LABEL_BACKGROUND]));
            }
        }
        // And a marker-like blob nobody labelled: a detection to label next.
        for y in 200..220 {
            for x in 540..572 {
                let shade = rng.random_range(0..40u8);
                li.image.put_pixel(x, y, Rgb([230 - shade, 190 - shade, 20 + shade / 2]));
            }
        }
        let options = CalibrateOptions { validation_fraction: 0.0, ..CalibrateOptions::default() };
        let cal = calibrate(&[li], &options, |_, _| {}, |_| {}).unwrap();
        assert!(!cal.figures.usable(), "{:?}", cal.figures);
        assert!(cal.figures.problems.iter().any(|p| p.contains("background false-positive rate")), "{:?}", cal.figures);
        let fd = &cal.images[0].false_detections;
        assert!(fd.iter().any(|f| f.bounds.x0 >= 530 && f.bounds.x1 <= 580 && f.labelled_background_px == 0), "{fd:?}");
        let m = &cal.images[0].mistakes;
        let false_px = (400..420).flat_map(|y| (300..330).map(move |x| (y, x)));
        assert!(false_px.clone().any(|(y, x)| m.data[(y * m.width + x) as usize] == MistakeMap::FALSE_MARKER));
        assert!(false_px.clone().all(|(y, x)| m.data[(y * m.width + x) as usize] != MistakeMap::MISSED_MARKER));
        assert!(cal.figures.validation.is_none());
    }

    #[test]
    fn calibration_passes_add_the_mistakes() {
        let li = scene(3, 3);
        let options = CalibrateOptions {
            train: TrainOptions { rounds: 3, features: crate::vision::FeatureSet::Rgb, ..TrainOptions::default() },
            passes: 2,
            ..CalibrateOptions::default()
        };
        let mut seen = Vec::new();
        let cal = calibrate(&[li], &options, |_, _| {}, |p| seen.push(p.pass)).unwrap();
        assert_eq!(seen, (0..cal.passes.len()).collect::<Vec<_>>());
        assert_eq!(cal.figures.passes, cal.passes.len() - 1);
        for p in &cal.passes[..cal.passes.len() - 1] {
            assert!(p.mistakes_added_px > 0);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let li = scene(1, 2);
        assert!(matches!(
            calibrate(&[], &CalibrateOptions::default(), |_, _| {}, |_| {}),
            Err(CalibrateError::NoImages)
        ));
        let too_many = CalibrateOptions { passes: MAX_PASSES + 1, ..CalibrateOptions::default() };
        assert!(matches!(
            calibrate(std::slice::from_ref(&li), &too_many, |_, _| {}, |_| {}),
            Err(CalibrateError::TooManyPasses(_))
        ));
        let unlabeled = LabeledImage { labels: GrayImage::from_pixel(640, 480, Luma([128])), ..li.clone() };
        let err = calibrate(&[unlabeled], &CalibrateOptions::default(), |_, _| {}, |_| {}).unwrap_err();
        assert_eq!(err.to_string(), "the labels hold no marker pixel");
        let small = LabeledImage { labels: GrayImage::new(10, 10), ..li };
        let err = calibrate(&[small], &CalibrateOptions::default(), |_, _| {}, |_| {}).unwrap_err();
        assert!(matches!(err, CalibrateError::LabelSize(_)));
    }

    #[test]
    fn the_model_kept_learns_from_the_held_out_labels_too() {
        let images: Vec<LabeledImage> = (0..2).map(|s| scene(s, 20)).collect();
        let held_out = calibrate(&images, &CalibrateOptions::default(), |_, _| {}, |_| {}).unwrap();
        let all = CalibrateOptions { validation_fraction: 0.0, ..CalibrateOptions::default() };
        let all = calibrate(&images, &all, |_, _| {}, |_| {}).unwrap();
        // The figures are those of a model that did not see the held-out
        // tiles; the model is the one trained on every label.
        let v = held_out.figures.validation.expect("a validation split");
        assert!(v.marker_pixels > 0 && v.background_pixels > 0, "{}", v.describe());
        assert!(held_out.figures.training.marker_pixels < all.figures.training.marker_pixels);
        assert_eq!(held_out.model.stumps(), all.model.stumps());
        assert_eq!(held_out.model.bias(), all.model.bias());
        assert_eq!(held_out.marker_sizes, all.marker_sizes);
    }

    #[test]
    fn a_marker_labelled_in_one_light_is_marker_in_a_little_more_or_less() {
        // A hat color labelled marker in one light, against a few
        // background colors; the rest of the color cube is the prior's.
        let (w, h) = (200u32, 100u32);
        let hat = [200u8, 160, 40];
        let others = [[90u8, 90, 90], [40, 120, 50], [50, 70, 160], [120, 80, 60], [230, 230, 230]];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let image = RgbImage::from_fn(w, h, |x, y| {
            let shade = rng.random_range(0..24u8);
            Rgb(if x < 100 {
                [hat[0] - shade, hat[1] - shade, hat[2] + shade / 2]
            } else {
                others[(y as usize * others.len()) / h as usize]
            })
        });
        let labels = GrayImage::from_fn(w, h, |x, _| Luma([if x < 100 { LABEL_MARKER } else { LABEL_BACKGROUND }]));
        let li = LabeledImage { name: "hat".into(), image, labels };
        let options = CalibrateOptions { validation_fraction: 0.0, ..CalibrateOptions::default() };
        let with = calibrate(std::slice::from_ref(&li), &options, |_, _| {}, |_| {}).unwrap().model;
        let paper = CalibrateOptions { lighting_gains: &[], ..options };
        let without = calibrate(std::slice::from_ref(&li), &paper, |_, _| {}, |_| {}).unwrap().model;
        for gain in [0.8, 0.9, 1.15, 1.25] {
            let c = relit([hat[0] - 12, hat[1] - 12, hat[2] + 6], gain);
            assert!(with.eta(c) >= 0.5, "{gain}: {c:?} eta {}", with.eta(c));
        }
        // Without the variants the prior takes the darker hat: why they exist.
        let dark = relit([hat[0] - 12, hat[1] - 12, hat[2] + 6], 0.8);
        assert!(without.eta(dark) < 0.5, "{dark:?} eta {}", without.eta(dark));
        for c in others {
            assert!(with.eta(c) < 0.5, "{c:?} eta {}", with.eta(c));
        }
        assert_eq!(relit([10, 200, 255], 1.5), [15, 255, 255]);
        assert_eq!(relit([10, 200, 255], 0.5), [5, 100, 128]);
    }

    #[test]
    fn a_validation_split_of_one_or_two_markers_is_judged_with_the_training_split() {
        let split = |markers: usize, found: usize, marker_pixels: u64, marker_recall: f64| SplitFigures {
            marker_pixels,
            marker_recall,
            background_pixels: 10_000,
            background_fpr: 0.001,
            markers,
            markers_found: found,
        };
        // Twelve markers trained on, one held out at 88.8%: usable, judged
        // on both splits (97.6% of 3600 px).
        let mut f = Figures {
            training: split(12, 12, 3000, 0.99),
            validation: Some(split(1, 1, 600, 0.888)),
            passes: 0,
            problems: Vec::new(),
        };
        f.judge();
        assert!(f.usable(), "{:?}", f.problems);
        let (judged, what) = f.judged();
        assert!((judged.marker_recall - (0.99 * 3000.0 + 0.888 * 600.0) / 3600.0).abs() < 1e-12);
        assert_eq!((judged.markers, judged.markers_found, judged.marker_pixels), (13, 13, 3600));
        assert!(what.contains("together") && what.contains("1 labelled marker,"), "{what}");
        // Three held-out markers decide alone.
        f.validation = Some(split(3, 3, 1800, 0.888));
        f.judge();
        assert!(!f.usable() && f.problems[0].contains("on the validation split is 88.8%"), "{:?}", f.problems);
        // A poor model stays unusable when pooled.
        f.validation = Some(split(2, 1, 600, 0.5));
        f.training = split(12, 9, 3000, 0.85);
        f.judge();
        assert!(!f.usable() && f.problems[0].contains("together"), "{:?}", f.problems);
        // Without a validation split, the training split.
        f.validation = None;
        f.judge();
        assert!(f.problems[0].contains("on the training split is 85.0%"), "{:?}", f.problems);
    }
}
