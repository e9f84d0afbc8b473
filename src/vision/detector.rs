//! The static marker detector (paper phase B, section 8).
//!
//! Per frame: (1) blur with the model's σ_l, as in training (7.2);
//! (2) classify every pixel through the model's [`EtaTable`]; (3) group
//! marker pixels (`η ≥ τ`) into 8-connected components (8.1); (4) keep the
//! components with at least ζ₁ pixels and `ζ₂ ≤ Δx/Δy ≤ ζ₃` (eq. 11).
//! The η map of step 2 is returned too: the tracker's observation model
//! (9.2.3) reads it. Step 4 also rejects components that fill less than
//! [`DetectorParams::min_fill`] of their box, an extension beyond the paper
//! against diagonal strips of marker color (0 turns it off), and asks only
//! [`DetectorParams::edge_min_pixels_fraction`] of ζ₁ of a component that
//! touches the frame's edge, another extension: the frame cuts such a
//! marker, and its wearer's face may still be in view (1 turns it off).
//! When ζ₁ comes from the model's labels, the edge's ζ₁ comes from the
//! smallest labelled marker, not from the low quantile ζ₁ follows
//! ([`crate::vision::sizes`]): the labels' smallest markers are mostly
//! ones the frame cut.
//!
//! **Blur sigma.** The blur must be the one the model was trained with, so
//! it comes from [`Model::blur_sigma_px`]; [`DetectorParams::blur_sigma_px`]
//! is only the default the trainer records in new models and is ignored
//! here (a mismatch is logged). Both are stated at 640x480 and scaled to
//! the frame like every length (see [`crate::params`]); ζ₁ scales with the
//! frame's area, ζ₂ and ζ₃ do not scale.

use super::adaboost::Model;
use super::blur::GaussianBlur;
use super::components::{Component, ComponentFinder};
use super::eta::{Detection, EtaMap};
use super::table::{EtaTable, TableError};
use crate::geometry::{MarkerBox, PixelRect};
use crate::params::{DetectorParams, Params, linear_scale};
use image::RgbImage;
use std::sync::Arc;

/// Why a detector could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectorError {
    #[error("invalid detector parameters: {0}")]
    Params(#[from] crate::params::ParamsError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("the eta table was built for threshold {table} but the detector parameters say {params}")]
    ThresholdMismatch { table: f32, params: f32 },
}

/// Components that were not reported as markers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rejections {
    /// Components with fewer than ζ₁ pixels (noise, small specks of color).
    pub too_small: usize,
    /// Large enough, but with a width/height ratio outside `[ζ₂, ζ₃]`
    /// (long strips of marker color, paper 8.1).
    pub bad_aspect: Vec<Detection>,
    /// Right size and shape, but filling less than
    /// [`DetectorParams::min_fill`] of their box (diagonal strips).
    pub sparse: Vec<Detection>,
}

/// One frame's result.
#[derive(Debug, Clone)]
pub struct DetectorOutput {
    /// Accepted markers, in the order of their top-left-most pixel.
    pub detections: Vec<Detection>,
    /// Quantized η of every pixel (after the blur).
    pub eta: EtaMap,
    /// See [`Markers::merged_tops`].
    pub merged_tops: Vec<Detection>,
    /// See [`Markers::merged_sides`].
    pub merged_sides: Vec<Detection>,
    pub rejected: Rejections,
}

/// One frame's markers, without the η map ([`Detector::detect_into`]).
#[derive(Debug, Clone, Default)]
pub struct Markers {
    /// Accepted markers, in the order of their top-left-most pixel.
    pub detections: Vec<Detection>,
    /// The tops of components too tall for a marker, cut to a marker's
    /// shape ([`DetectorParams::cover_merged_tops`]): a marker merged with
    /// clothes of its color below it. To be painted for this frame only;
    /// they are not markers, so no filter is born on them. The components
    /// are also in `rejected.bad_aspect`.
    pub merged_tops: Vec<Detection>,
    /// The parts of components too wide for a marker that pass the marker
    /// tests on their own ([`DetectorParams::cover_merged_sides`]): markers
    /// merged sideways with something of their color. Painted for this
    /// frame only, like `merged_tops`; the components are also in
    /// `rejected.bad_aspect`.
    pub merged_sides: Vec<Detection>,
    pub rejected: Rejections,
}

/// The buffers a frame's detection rewrites from scratch: the blur's two
/// passes, as large as the frame in RGB (0.7 MB at 320x240). Nothing in
/// them outlives the frame, so one set can serve many cameras' frames in
/// turn ([`Detector::detect_with`]) and stay in the cache.
#[derive(Debug, Clone, Default)]
pub struct DetectBuffers {
    /// The blur's horizontal pass, Q7.
    rows_q7: Vec<u16>,
    /// The blurred frame the classifier reads.
    blurred: RgbImage,
}

/// Finds markers in frames. Holds scratch buffers, so one detector serves
/// one sequential stream of frames; clones share the table.
#[derive(Debug, Clone)]
pub struct Detector {
    table: Arc<EtaTable>,
    params: DetectorParams,
    /// The blur for the last frame size seen.
    blur: Option<((u32, u32), GaussianBlur)>,
    /// For [`Detector::detect`] and [`Detector::detect_into`].
    buffers: DetectBuffers,
    finder: ComponentFinder,
    components: Vec<Component>,
    /// The runs of one component ([`merged_sides`]).
    runs: Vec<(u32, u32, u32)>,
}

impl Detector {
    /// Builds the model's table (about a second, 16 MiB) and a detector on it.
    pub fn new(model: Arc<Model>, params: DetectorParams) -> Result<Self, DetectorError> {
        check_params(&params)?;
        let table = Arc::new(EtaTable::build(model, params.eta_threshold)?);
        Self::with_table(table, params)
    }

    /// A detector on an existing table (shared between cameras).
    pub fn with_table(table: Arc<EtaTable>, params: DetectorParams) -> Result<Self, DetectorError> {
        check_params(&params)?;
        let params = params.with_marker_sizes(table.model().marker_sizes());
        if table.eta_threshold() != params.eta_threshold {
            return Err(DetectorError::ThresholdMismatch {
                table: table.eta_threshold(),
                params: params.eta_threshold,
            });
        }
        let model_sigma = table.model().blur_sigma_px();
        if model_sigma != params.blur_sigma_px {
            tracing::debug!(model_sigma, params_sigma = params.blur_sigma_px, "using the model's training blur");
        }
        Ok(Self {
            table,
            params,
            blur: None,
            buffers: DetectBuffers::default(),
            finder: ComponentFinder::new(),
            components: Vec::new(),
            runs: Vec::new(),
        })
    }

    pub fn table(&self) -> &Arc<EtaTable> {
        &self.table
    }
    /// The parameters in use: those given, with ζ₁, ζ₂, ζ₃ filled from the
    /// model's labelled marker sizes where they were unset
    /// ([`DetectorParams::with_marker_sizes`]). Give these to the tracker so
    /// that its box limits are the detector's.
    pub fn params(&self) -> &DetectorParams {
        &self.params
    }

    /// σ_l in pixels of a `width` x `height` frame.
    pub fn blur_sigma_for(&self, width: u32, height: u32) -> f32 {
        self.table.model().blur_sigma_px() * linear_scale(width, height)
    }

    /// Runs the four steps of section 8 on one RGB frame. The blur and the
    /// classification run on the current rayon pool: call this from a
    /// blocking thread, never from a tokio worker.
    pub fn detect(&mut self, image: &RgbImage) -> DetectorOutput {
        let mut eta = EtaMap::filled(0, 0, 0);
        let Markers { detections, merged_tops, merged_sides, rejected } = self.detect_into(image, &mut eta);
        DetectorOutput { detections, eta, merged_tops, merged_sides, rejected }
    }

    /// [`Detector::detect`] writing the η map into `eta` (reshaped to the
    /// frame), so that a stream of frames of one size allocates no map per
    /// frame: the per-frame path.
    pub fn detect_into(&mut self, image: &RgbImage, eta: &mut EtaMap) -> Markers {
        let mut buffers = std::mem::take(&mut self.buffers);
        let markers = self.detect_with(image, eta, &mut buffers);
        self.buffers = buffers;
        markers
    }

    /// [`Detector::detect_into`] with the blur's buffers lent by the
    /// caller: the proxy's mask threads lend theirs, so a camera's
    /// detector holds none between frames.
    pub fn detect_with(&mut self, image: &RgbImage, eta: &mut EtaMap, buffers: &mut DetectBuffers) -> Markers {
        let (width, height) = image.dimensions();
        if self.blur.as_ref().is_none_or(|(size, _)| *size != (width, height)) {
            self.blur = Some(((width, height), GaussianBlur::new(self.blur_sigma_for(width, height))));
        }
        let DetectBuffers { rows_q7, blurred } = buffers;
        if let Some((_, blur)) = self.blur.as_ref() {
            blur.apply_with(image, blurred, rows_q7);
        }
        eta.reshape(width, height);
        self.table.classify_into(blurred, eta.as_raw_mut());
        self.finder.find(eta.as_raw(), width, self.table.threshold_q(), &mut self.components);

        let mut markers = select_markers(&self.components, &self.params, width, height);
        if self.params.cover_merged_sides && !markers.rejected.bad_aspect.is_empty() {
            let scaled = Params { detector: self.params, ..Params::default() }.scaled_to(width, height).detector;
            for (i, c) in self.components.iter().enumerate() {
                if is_too_wide(c, &scaled) {
                    self.finder.runs_of(i, &mut self.runs);
                    merged_sides(c, &self.runs, &scaled, width, height, &mut markers.merged_sides);
                }
            }
        }
        markers
    }
}

/// Step 4 of section 8: the components that pass ζ₁ (with the edge
/// allowance), ζ₂ ≤ Δx/Δy ≤ ζ₃ and the fill constraint on a `width` x
/// `height` frame, and the tops of those too tall; `params` are stated at
/// 640x480.
pub fn select_markers(components: &[Component], params: &DetectorParams, width: u32, height: u32) -> Markers {
    let scaled = Params { detector: *params, ..Params::default() }.scaled_to(width, height).detector;
    let mut out = Markers::default();
    for c in components {
        let d = Detection { bbox: c.bbox(), pixels: c.pixels, confidence: c.mean_eta() };
        match judge(c, &scaled, width, height) {
            Verdict::Marker => out.detections.push(d),
            Verdict::TooSmall => out.rejected.too_small += 1,
            Verdict::BadAspect => {
                let top = if scaled.cover_merged_tops { merged_top(&c.bounds, &scaled) } else { None };
                if let Some(bbox) = top {
                    out.merged_tops.push(Detection { bbox, ..d });
                }
                out.rejected.bad_aspect.push(d);
            }
            Verdict::Sparse => out.rejected.sparse.push(d),
        }
    }
    out
}

/// The top of a component too tall for a marker (`Δx/Δy < ζ₂`), cut to
/// the aspect `√(ζ₂·ζ₃)`, the middle of the accepted ones: where a marker
/// merged with same-colored clothes below it is (a hat over a jacket, a
/// vest over trousers), so its face (below a hat, above a vest) is where
/// the face mapping puts it. `None` for a component that is not too tall.
fn merged_top(bounds: &PixelRect, scaled: &DetectorParams) -> Option<MarkerBox> {
    let (w, h) = (bounds.width() as f32, bounds.height() as f32);
    if !(w > 0.0 && w / h < scaled.zeta2()) {
        return None;
    }
    let aspect = (scaled.zeta2() * scaled.zeta3()).sqrt();
    let top_h = (w / aspect).ceil().clamp(1.0, h);
    Some(MarkerBox::new(bounds.x0 as f32 + w / 2.0, bounds.y0 as f32 + top_h / 2.0, w, top_h))
}

/// A component too wide for a marker (`Δx/Δy > ζ₃`) with the pixels of
/// one (`scaled` in the frame's pixel units).
fn is_too_wide(c: &Component, scaled: &DetectorParams) -> bool {
    let b = c.bounds;
    c.pixels as f32 >= scaled.edge_min_px().min(scaled.zeta1_px())
        && b.width() as f32 > scaled.zeta3() * b.height() as f32
}

/// The parts of the too-wide component `c` (its `runs`, as
/// [`ComponentFinder::runs_of`] gives them) that may be markers merged
/// sideways with something of their color, appended to `out`
/// ([`DetectorParams::cover_merged_sides`]).
///
/// A marker against a strip of its color (a ceiling, a beam, another
/// marker's brim) stands out of the strip: its columns hold more of the
/// component's pixels than the strip's. The columns holding at least half
/// as many as the fullest one are cut into runs; each run's part of the
/// component (its columns, from their highest pixel to their lowest) is
/// judged like a component, and kept if it is a marker. A strip of even
/// thickness is a single run as wide as the component, and gives nothing;
/// so is a strip at least half as thick as the marker's columns (after
/// the blur, which thickens a thin strip most), which is then dropped as
/// before. Measured on real footage: the mean of the median column and
/// the fullest as the cut instead split such thick strips too, but
/// recovered fewer of the real merged hats (docs/evaluation.md).
fn merged_sides(
    c: &Component,
    runs: &[(u32, u32, u32)],
    scaled: &DetectorParams,
    width: u32,
    height: u32,
    out: &mut Vec<Detection>,
) {
    let b = c.bounds;
    let columns = b.width() as usize;
    // (pixels, highest row, lowest row + 1) per column of the component.
    let mut profile = vec![(0u32, u32::MAX, 0u32); columns];
    for &(y, x0, x1) in runs {
        for x in x0.max(b.x0)..x1.min(b.x1) {
            let p = &mut profile[(x - b.x0) as usize];
            *p = (p.0 + 1, p.1.min(y), p.2.max(y + 1));
        }
    }
    let fullest = profile.iter().map(|p| p.0).max().unwrap_or(0);
    let tall = |x: usize| profile[x].0 > 0 && 2 * profile[x].0 >= fullest;
    let mut x = 0;
    while x < columns {
        if !tall(x) {
            x += 1;
            continue;
        }
        let start = x;
        while x < columns && tall(x) {
            x += 1;
        }
        if start == 0 && x == columns {
            return; // one run across the whole component: an even strip
        }
        let part = &profile[start..x];
        let bounds = PixelRect {
            x0: b.x0 + start as u32,
            x1: b.x0 + x as u32,
            y0: part.iter().map(|p| p.1).min().unwrap_or(b.y0),
            y1: part.iter().map(|p| p.2).max().unwrap_or(b.y1),
        };
        let pixels: u32 = part.iter().map(|p| p.0).sum();
        let piece = Component { pixels, bounds, sum_x: 0, sum_y: 0, eta_sum_q: 0 };
        if judge(&piece, scaled, width, height) == Verdict::Marker {
            out.push(Detection { bbox: bounds.to_box(), pixels, confidence: c.mean_eta() });
        }
    }
}

/// What step 4 makes of one component.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    Marker,
    TooSmall,
    BadAspect,
    Sparse,
}

/// Step 4 for one component; `scaled` are in the frame's pixel units
/// ([`Params::scaled_to`]).
pub(crate) fn judge(c: &Component, scaled: &DetectorParams, width: u32, height: u32) -> Verdict {
    let b = c.bounds;
    let at_edge = b.x0 == 0 || b.y0 == 0 || b.x1 >= width || b.y1 >= height;
    let min_px = if at_edge { scaled.edge_min_px() } else { scaled.zeta1_px() };
    if (c.pixels as f32) < min_px {
        return Verdict::TooSmall;
    }
    let aspect = b.width() as f32 / b.height() as f32;
    let fill = c.pixels as f32 / b.pixel_count().max(1) as f32;
    if !(aspect >= scaled.zeta2() && aspect <= scaled.zeta3()) {
        Verdict::BadAspect
    } else if fill < scaled.min_fill {
        Verdict::Sparse
    } else {
        Verdict::Marker
    }
}

fn check_params(params: &DetectorParams) -> Result<(), DetectorError> {
    Params { detector: *params, ..Params::default() }.validate().map_err(DetectorError::Params)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::test_support::yellow_table;
    use image::Rgb;

    const YELLOW: Rgb<u8> = Rgb([240, 200, 30]);
    const GRAY: Rgb<u8> = Rgb([90, 90, 100]);

    fn fill(img: &mut RgbImage, x0: u32, y0: u32, w: u32, h: u32, c: Rgb<u8>) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                img.put_pixel(x, y, c);
            }
        }
    }

    fn detector() -> Detector {
        Detector::with_table(yellow_table(), DetectorParams::default()).unwrap()
    }

    #[test]
    fn finds_a_block_and_rejects_specks_and_strips() {
        let mut img = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut img, 100, 100, 80, 40, YELLOW); // marker: 3200 px, aspect 2
        fill(&mut img, 400, 50, 8, 8, YELLOW); // speck
        fill(&mut img, 300, 300, 320, 14, YELLOW); // strip, aspect ~20
        let out = detector().detect(&img);
        assert_eq!(out.detections.len(), 1, "{:?}", out.detections);
        let d = out.detections[0];
        assert!((d.bbox.x - 140.0).abs() <= 1.0 && (d.bbox.y - 120.0).abs() <= 1.0, "{:?}", d.bbox);
        // The blur spreads the color; this test model accepts half-yellow mixtures.
        assert!((80.0..=92.0).contains(&d.bbox.w) && (40.0..=52.0).contains(&d.bbox.h), "{:?}", d.bbox);
        assert!(d.confidence > 0.9 && d.confidence <= 1.0);
        assert_eq!(out.rejected.bad_aspect.len(), 1);
        assert!(out.rejected.bad_aspect[0].bbox.aspect() > 5.0);
        assert_eq!(out.rejected.too_small, 1);
        assert_eq!((out.eta.width(), out.eta.height()), (640, 480));
        assert!(out.eta.get(140, 120) > 200 && out.eta.get(10, 10) < 50);
    }

    #[test]
    fn min_pixels_scale_with_frame_area() {
        // An 8x8 block, after the blur: below ζ₁ = 300 at 640x480, above 300/4 = 75 at 320x240.
        let mut big = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut big, 100, 100, 8, 8, YELLOW);
        let mut small = RgbImage::from_pixel(320, 240, GRAY);
        fill(&mut small, 100, 100, 8, 8, YELLOW);
        let mut det = detector();
        let out = det.detect(&big);
        assert!(out.detections.is_empty() && out.rejected.too_small == 1);
        let out = det.detect(&small);
        assert_eq!(out.detections.len(), 1);
        assert!(out.detections[0].pixels < 300, "{:?}", out.detections[0]);
        assert!((det.blur_sigma_for(320, 240) - 1.85).abs() < 1e-5);
    }

    #[test]
    fn a_marker_cut_by_the_frame_edge_needs_less_of_zeta_1() {
        // The same block in the middle and against the left edge: too small
        // inside, enough at the edge (half of ζ₁), not with the paper's rule.
        let mut inside = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut inside, 300, 200, 9, 9, YELLOW);
        let mut at_edge = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut at_edge, 0, 200, 9, 9, YELLOW);
        let out = detector().detect(&inside);
        assert!(out.detections.is_empty() && out.rejected.too_small == 1, "{:?}", out.detections);
        let out = detector().detect(&at_edge);
        assert_eq!(out.detections.len(), 1, "{:?}", out.rejected);
        let px = out.detections[0].pixels;
        assert!((150..300).contains(&px), "{px} pixels: between half of ζ₁ and ζ₁");
        let mut paper = Detector::with_table(yellow_table(), DetectorParams::paper()).unwrap();
        assert!(paper.detect(&at_edge).detections.is_empty());
    }

    #[test]
    fn the_edge_follows_the_smallest_labelled_marker() {
        // Labels of 98 hats and two fragments: ζ₁ follows the hats, the
        // edge the smallest fragment (floored at 37.5 px).
        let mut found = vec![(0.002, 1.5); 98];
        found.extend([(2e-5, 1.0), (5e-5, 1.0)]);
        let sizes = crate::vision::MarkerSizes::from_measurements(&crate::vision::sizes::MeasuredMarker::alike(&found))
            .unwrap();
        let params = DetectorParams::default().with_marker_sizes(Some(&sizes));
        assert!((params.zeta1_px() - 307.2).abs() < 0.01 && params.edge_min_px() == 37.5 * 0.5, "{params:?}");
        let mut det = Detector::with_table(yellow_table(), params).unwrap();
        // A 5x5 block: well under ζ₁ in the middle, a marker at the edge;
        // with ζ₁ alone at the edge (half of 307 px), not one.
        let mut inside = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut inside, 300, 200, 5, 5, YELLOW);
        let mut at_edge = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut at_edge, 0, 200, 5, 5, YELLOW);
        assert!(det.detect(&inside).detections.is_empty());
        let out = det.detect(&at_edge);
        assert_eq!(out.detections.len(), 1, "{:?}", out.rejected);
        assert!(out.detections[0].pixels < 150, "{:?}", out.detections[0]);
        let mut no_edge =
            Detector::with_table(yellow_table(), DetectorParams { edge_min_marker_pixels: None, ..params }).unwrap();
        assert!(no_edge.detect(&at_edge).detections.is_empty());
    }

    #[test]
    fn a_marker_merged_with_clothes_below_keeps_its_top() {
        // A 34 px wide hat on a body of its color: one component about
        // 0.15 as wide as tall (the blur widens it), under ζ₂ = 0.2.
        let mut img = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut img, 200, 100, 34, 20, YELLOW);
        fill(&mut img, 204, 120, 26, 250, YELLOW);
        // A strip far too wide: no top of it.
        fill(&mut img, 300, 400, 320, 14, YELLOW);
        let out = detector().detect(&img);
        assert!(out.detections.is_empty(), "{:?}", out.detections);
        assert_eq!(out.rejected.bad_aspect.len(), 2);
        assert_eq!(out.merged_tops.len(), 1, "{:?}", out.merged_tops);
        let top = out.merged_tops[0].bbox;
        // The component's width, the aspect √(ζ₂·ζ₃) = 1, from its top row.
        assert!((34.0..=46.0).contains(&top.w) && (top.w - top.h).abs() <= 1.0, "{top:?}");
        assert!(top.top() <= 100.0 && top.top() >= 94.0 && (top.x - 217.0).abs() <= 1.0, "{top:?}");
        // Off, or the paper's detector: nothing.
        let off = DetectorParams { cover_merged_tops: false, ..DetectorParams::default() };
        assert!(Detector::with_table(yellow_table(), off).unwrap().detect(&img).merged_tops.is_empty());
        assert!(
            Detector::with_table(yellow_table(), DetectorParams::paper()).unwrap().detect(&img).merged_tops.is_empty()
        );
    }

    #[test]
    fn markers_merged_sideways_with_a_strip_of_their_color_keep_their_parts() {
        // Two hats hanging under a ceiling beam of their color: one
        // component eight times as wide as tall, over ζ₃ = 5.
        let mut img = RgbImage::from_pixel(640, 480, GRAY);
        fill(&mut img, 100, 100, 400, 10, YELLOW);
        fill(&mut img, 180, 110, 34, 30, YELLOW);
        fill(&mut img, 380, 110, 34, 30, YELLOW);
        // And a beam of even thickness on its own.
        fill(&mut img, 100, 300, 400, 10, YELLOW);
        let out = detector().detect(&img);
        assert!(out.detections.is_empty(), "{:?}", out.detections);
        assert_eq!(out.rejected.bad_aspect.len(), 2, "{:?}", out.rejected);
        assert_eq!(out.merged_sides.len(), 2, "{:?} {:?}", out.merged_sides, out.rejected);
        for (part, hat_x) in out.merged_sides.iter().zip([197.0, 397.0]) {
            let b = part.bbox;
            // Each hat's columns, from the beam's top to the hat's bottom.
            assert!((b.x - hat_x).abs() <= 3.0 && (30.0..=50.0).contains(&b.w), "{b:?}");
            assert!(b.top() <= 100.0 && b.bottom() >= 140.0 && b.bottom() <= 146.0, "{b:?}");
        }
        // Off, or the paper's detector: nothing.
        let off = DetectorParams { cover_merged_sides: false, ..DetectorParams::default() };
        assert!(Detector::with_table(yellow_table(), off).unwrap().detect(&img).merged_sides.is_empty());
        let paper = Detector::with_table(yellow_table(), DetectorParams::paper()).unwrap().detect(&img);
        assert!(paper.merged_sides.is_empty());
    }

    #[test]
    fn a_frame_without_marker_color_has_no_detection() {
        let img = RgbImage::from_fn(200, 150, |x, y| Rgb([(x % 256) as u8, 40, (y % 200) as u8 + 50]));
        let out = detector().detect(&img);
        assert!(out.detections.is_empty() && out.rejected.bad_aspect.is_empty());
    }

    #[test]
    fn parameters_are_checked() {
        let bad = DetectorParams { eta_threshold: 0.7, ..DetectorParams::default() };
        assert!(matches!(Detector::with_table(yellow_table(), bad), Err(DetectorError::ThresholdMismatch { .. })));
        let bad = DetectorParams { min_aspect: Some(-1.0), ..DetectorParams::default() };
        let err = Detector::with_table(yellow_table(), bad).unwrap_err().to_string();
        assert!(err.contains("detector.min_aspect"), "{err}");
    }
}
