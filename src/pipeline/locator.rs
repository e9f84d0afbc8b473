//! The production [`FaceLocator`]: the static detector (phase B), the
//! tracker (phase C) when enabled, and the face mapping (sections 4-5).
//!
//! Detector and tracker run at the working resolution
//! ([`crate::vision::working`]): the frame shrunk by a whole factor chosen
//! from the blur and the smallest marker. Their boxes are mapped back to the
//! frame, rounded outwards, before the face ellipses are placed, so
//! [`Located`] is always in the frame's own pixels.
//!
//! **Buffers per thread, state per camera.** What a camera must keep from
//! frame to frame is small: its filters, held boxes and size memory. What
//! each frame rewrites from scratch is large: the working-size frame, the
//! blur's two passes, the η map and the integral image (1.3 MB at the
//! usual 320x240). Those live in one [`FrameBuffers`] per thread, lent to
//! whichever camera's frame the thread runs, so a mask thread serving 80
//! cameras reuses one set that stays in its cache instead of pulling 80
//! sets through it.

use super::{FaceLocator, Located};
use crate::codec::Pixels;
use crate::masking::{FaceMapping, Faces};
use crate::params::{Params, linear_scale};
use crate::tracking::{DEFAULT_DT_S, IntegralImage, Track, TrackKind, Tracker, TrackerError};
use crate::vision::working::{Shrinker, to_frame_box, working_factor, working_size};
use crate::vision::{DetectBuffers, Detection, Detector, DetectorError, EtaMap, EtaTable};
use image::RgbImage;
use std::cell::RefCell;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum LocatorError {
    #[error(transparent)]
    Detector(#[from] DetectorError),
    #[error(transparent)]
    Tracker(#[from] TrackerError),
}

/// Detector, optional tracker and face mapping of one camera.
#[derive(Debug)]
pub struct MarkerLocator {
    detector: Detector,
    tracker: Option<Tracker>,
    face: FaceMapping,
    /// The frame size seen last and its working factor.
    working: Option<((u32, u32), u32)>,
}

/// Everything one frame's location rewrites from scratch (see the module
/// docs): nothing in it is read before it is written in the same frame.
#[derive(Debug, Default)]
struct FrameBuffers {
    shrinker: Shrinker,
    detect: DetectBuffers,
    eta: EtaMap,
    table: IntegralImage,
}

thread_local! {
    /// This thread's [`FrameBuffers`], lent to each frame it locates.
    static FRAME_BUFFERS: RefCell<FrameBuffers> = RefCell::new(FrameBuffers::default());
}

impl MarkerLocator {
    /// `table` is the model's η table (shared between cameras using the
    /// same model); `tracking` selects phase C over phase B alone; `seed`
    /// makes the tracker reproducible.
    pub fn new(
        table: Arc<EtaTable>,
        params: Params,
        face: FaceMapping,
        tracking: bool,
        seed: u64,
    ) -> Result<Self, LocatorError> {
        let detector = Detector::with_table(table, params.detector)?;
        // The tracker's box constraints (ζ₁..ζ₃, paper 9.2.2) are the
        // detector's, as filled in from the model's labelled marker sizes.
        let params = Params { detector: *detector.params(), ..params };
        let tracker = if tracking { Some(Tracker::new(params, seed)?) } else { None };
        Ok(Self { detector, tracker, face, working: None })
    }

    pub fn is_tracking(&self) -> bool {
        self.tracker.is_some()
    }

    /// The whole factor by which a `width` x `height` frame is shrunk for
    /// detection and tracking (1: the frame's own size).
    pub fn working_factor(&self, width: u32, height: u32) -> u32 {
        let d = self.detector.params();
        let min_marker_px = d.zeta1_px() * linear_scale(width, height).powi(2);
        working_factor(self.detector.blur_sigma_for(width, height), min_marker_px, d.max_downscale)
    }

    fn factor_for(&mut self, width: u32, height: u32) -> u32 {
        match self.working {
            Some((size, factor)) if size == (width, height) => factor,
            _ => {
                let factor = self.working_factor(width, height);
                let (ww, wh) = working_size(width, height, factor);
                tracing::info!(width, height, factor, working_width = ww, working_height = wh, "detection resolution");
                self.working = Some(((width, height), factor));
                factor
            }
        }
    }
}

impl FaceLocator for MarkerLocator {
    fn locate(&mut self, image: &RgbImage, dt_s: Option<f32>) -> Located {
        self.locate_pixels_at(Frame::Rgb(image), dt_s)
    }

    fn locate_pixels(&mut self, pixels: &Pixels, dt_s: Option<f32>) -> Located {
        match pixels {
            Pixels::Rgb(image) => self.locate_pixels_at(Frame::Rgb(image), dt_s),
            Pixels::Yuv420(planes) => self.locate_pixels_at(Frame::Yuv420(planes), dt_s),
        }
    }

    fn reset(&mut self) {
        if let Some(t) = self.tracker.as_mut() {
            t.reset();
        }
    }
}

/// A borrowed frame in either form.
#[derive(Clone, Copy)]
enum Frame<'a> {
    Rgb(&'a RgbImage),
    Yuv420(&'a crate::codec::Yuv420),
}

impl MarkerLocator {
    fn locate_pixels_at(&mut self, frame: Frame<'_>, dt_s: Option<f32>) -> Located {
        FRAME_BUFFERS.with_borrow_mut(|buffers| self.locate_with(frame, dt_s, buffers))
    }

    fn locate_with(&mut self, frame: Frame<'_>, dt_s: Option<f32>, buffers: &mut FrameBuffers) -> Located {
        let started = Instant::now();
        let size = match frame {
            Frame::Rgb(image) => image.dimensions(),
            Frame::Yuv420(planes) => planes.dimensions(),
        };
        let factor = self.factor_for(size.0, size.1);
        // The working frame: shrunk from RGB, or made from the planes directly.
        let FrameBuffers { shrinker, detect, eta, table } = buffers;
        let working = match frame {
            Frame::Rgb(image) => shrinker.shrink(image, factor),
            Frame::Yuv420(planes) => shrinker.shrink_yuv420(planes, factor),
        };
        let mut markers = self.detector.detect_with(working, eta, detect);
        let detected_at = Instant::now();
        let mut tracks = match self.tracker.as_mut() {
            // After a reset the tracker has no filter the interval could move.
            Some(tracker) => {
                tracker.update_with_table(eta, &markers.detections, dt_s.unwrap_or(DEFAULT_DT_S), table).to_vec()
            }
            None => Vec::new(),
        };
        let tracked_at = Instant::now();
        // Back to the frame's pixels, rounded outwards.
        for d in &mut markers.detections {
            d.bbox = to_frame_box(&d.bbox, factor);
            d.pixels = d.pixels.saturating_mul(factor * factor);
        }
        tracks.iter_mut().for_each(|t| t.bbox = to_frame_box(&t.bbox, factor));
        // Tops of components too tall for a marker and parts of those too
        // wide: painted for this frame, never tracked (the detector's
        // `merged_tops` and `merged_sides`).
        let merged = |parts: &[Detection], kind: TrackKind| {
            parts.iter().map(move |d| (to_frame_box(&d.bbox, factor), d.confidence, kind)).collect::<Vec<_>>()
        };
        let mut merged_parts = merged(&markers.merged_tops, TrackKind::MergedTop);
        merged_parts.extend(merged(&markers.merged_sides, TrackKind::MergedSide));
        let ellipses = match self.tracker {
            Some(_) => {
                let parts =
                    merged_parts.iter().map(|&(bbox, confidence, kind)| Track { id: 0, bbox, confidence, kind });
                tracks.extend(parts);
                tracks.iter().flat_map(|t| self.face.face_ellipses(&t.bbox)).collect()
            }
            None => {
                let boxes = markers.detections.iter().map(|d| d.bbox).chain(merged_parts.iter().map(|p| p.0));
                boxes.flat_map(|b| self.face.face_ellipses(&b)).collect()
            }
        };
        Located {
            detections: markers.detections,
            tracks,
            faces: Faces::found_in(size, ellipses),
            detect: detected_at - started,
            track: tracked_at - detected_at,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::MarkerBox;
    use crate::masking::MarkerPreset;
    use crate::params::DetectorParams;
    use crate::vision::test_support::yellow_table;
    use image::Rgb;

    const YELLOW: Rgb<u8> = Rgb([240, 200, 30]);
    const GRAY: Rgb<u8> = Rgb([90, 90, 100]);

    /// A 1280x720 frame with hats of several sizes at odd offsets, one
    /// against the right edge (1280 is not a multiple of the factor 3).
    fn frame() -> RgbImage {
        let hats = [(101, 57, 61, 37), (403, 300, 35, 22), (800, 455, 90, 50), (1250, 200, 30, 26)];
        RgbImage::from_fn(1280, 720, |x, y| {
            let hat = hats.iter().any(|&(x0, y0, w, h)| (x0..x0 + w).contains(&x) && (y0..y0 + h).contains(&y));
            if hat { YELLOW } else { GRAY }
        })
    }

    fn locator(max_downscale: u32, tracking: bool) -> MarkerLocator {
        let params =
            Params { detector: DetectorParams { max_downscale, ..DetectorParams::default() }, ..Params::default() };
        MarkerLocator::new(yellow_table(), params, MarkerPreset::Hat.mapping(), tracking, 1).unwrap()
    }

    fn contains(outer: &MarkerBox, inner: &MarkerBox) -> bool {
        outer.left() <= inner.left()
            && outer.right() >= inner.right()
            && outer.top() <= inner.top()
            && outer.bottom() >= inner.bottom()
    }

    #[test]
    fn markers_found_at_the_working_size_cover_those_found_at_full_size() {
        let image = frame();
        let mut full = locator(1, false);
        let mut small = locator(8, false);
        assert_eq!(full.working_factor(1280, 720), 1);
        // σ 6.4 px at 1280x720 allows 4 (6.4 / 5 < 1.5); ζ₁ 900 px does too.
        let factor = small.working_factor(1280, 720);
        assert_eq!(factor, 4);
        let f = factor as f32;
        let want = full.locate(&image, None);
        let got = small.locate(&image, None);
        assert_eq!(want.detections.len(), 4, "{:?}", want.detections);
        assert_eq!(got.detections.len(), 4, "{:?}", got.detections);
        for (g, w) in got.detections.iter().zip(&want.detections) {
            assert!(contains(&g.bbox, &w.bbox), "{:?} does not cover {:?}", g.bbox, w.bbox);
            // Rounded outwards by at most a block and the margin on each side.
            assert!(g.bbox.w - w.bbox.w <= 2.0 * (f + 2.0) && g.bbox.h - w.bbox.h <= 2.0 * (f + 2.0), "{g:?} vs {w:?}");
            // Pixel counts are in the frame's pixels.
            assert!((g.pixels as f32 / w.pixels as f32 - 1.0).abs() < 0.25, "{g:?} vs {w:?}");
        }
        // The faces are placed in the frame's pixels, and each covers the full-size one's box.
        assert_eq!(got.faces.frame_size(), (1280, 720));
        for (g, w) in got.faces.ellipses().iter().zip(want.faces.ellipses()) {
            assert!(contains(&g.bounding_box(), &w.bounding_box()), "{g:?} vs {w:?}");
        }
    }

    #[test]
    fn the_tracker_runs_at_the_working_size_and_answers_in_frame_pixels() {
        let image = frame();
        let mut small = locator(8, true);
        let mut last = Located::default();
        for _ in 0..5 {
            last = small.locate(&image, Some(0.1));
        }
        let filters: Vec<_> = last.tracks.iter().filter(|t| t.kind == crate::tracking::TrackKind::Filter).collect();
        assert_eq!(filters.len(), 4, "{:?}", last.tracks);
        for d in &last.detections {
            let t = filters.iter().find(|t| t.bbox.iom(&d.bbox) > 0.5).expect("a filter on every hat");
            assert!((t.bbox.x - d.bbox.x).abs() < 6.0 && (t.bbox.y - d.bbox.y).abs() < 6.0, "{t:?} vs {d:?}");
        }
    }

    #[test]
    fn a_marker_merged_with_its_wearers_clothes_gets_a_face_but_no_filter() {
        // A hat on a jacket of its color: too tall for a marker; its top is
        // painted like one, in both modes, and no filter is born on it.
        let image = RgbImage::from_fn(640, 480, |x, y| {
            let hat = (200..234).contains(&x) && (100..120).contains(&y);
            let jacket = (204..230).contains(&x) && (120..370).contains(&y);
            if hat || jacket { YELLOW } else { GRAY }
        });
        for tracking in [false, true] {
            let mut l = locator(8, tracking);
            let mut last = Located::default();
            for _ in 0..3 {
                last = l.locate(&image, Some(0.1));
            }
            assert!(last.detections.is_empty(), "{:?}", last.detections);
            let faces = last.faces.ellipses();
            // The face under the top box, and the top box itself.
            assert_eq!(faces.len(), 2, "tracking {tracking}: {faces:?}");
            let hat = faces[1].bounding_box();
            assert!(
                hat.top() <= 100.0 && hat.bottom() >= 120.0 && hat.left() <= 200.0 && hat.right() >= 234.0,
                "{hat:?}"
            );
            // The hat mapping puts the face under the top box: over the
            // rows just below the hat, centred on it.
            let face = faces[0].bounding_box();
            assert!(face.top() <= 125.0 && face.bottom() >= 150.0 && (face.x - 217.0).abs() < 4.0, "{face:?}");
            if tracking {
                assert!(
                    last.tracks.iter().all(|t| t.kind == crate::tracking::TrackKind::MergedTop),
                    "{:?}",
                    last.tracks
                );
            }
        }
    }

    #[test]
    fn cameras_sharing_a_threads_buffers_get_what_each_gets_alone() {
        // Three tracking cameras take turns on one thread: two of one size
        // (the buffers keep their shape, and hold the other camera's frame),
        // one of another size and working factor (they are reshaped). Each
        // must see exactly what it sees on a thread of its own.
        let big = frame();
        let hat_at = |x0: u32, y0: u32| {
            RgbImage::from_fn(640, 480, move |x, y| {
                let hat = (x0..x0 + 36).contains(&x) && (y0..y0 + 22).contains(&y);
                if hat { YELLOW } else { GRAY }
            })
        };
        let (small, other) = (hat_at(300, 200), hat_at(100, 350));
        let run = |image: &RgbImage, shift: u32, locator: &mut MarkerLocator| {
            // The hat moves by `shift` px a frame: the filters have work to do.
            let moved =
                RgbImage::from_fn(image.width(), image.height(), |x, y| *image.get_pixel(x.saturating_sub(shift), y));
            let located = locator.locate(&moved, Some(0.1));
            (located.tracks, located.faces)
        };
        let alone = |image: RgbImage| {
            std::thread::spawn(move || {
                let mut l = locator(8, true);
                (0..6).map(|i| run(&image, 3 * i, &mut l)).collect::<Vec<_>>()
            })
            .join()
            .expect("no panic")
        };
        let cameras = [big, small, other];
        let want: Vec<_> = cameras.iter().map(|image| alone(image.clone())).collect();
        let mut locators: Vec<_> = cameras.iter().map(|_| locator(8, true)).collect();
        for i in 0..6 {
            for (c, (image, l)) in cameras.iter().zip(&mut locators).enumerate() {
                assert_eq!(run(image, 3 * i, l), want[c][i as usize], "camera {c}, frame {i}");
            }
        }
        assert!(want.iter().flatten().all(|(tracks, _)| !tracks.is_empty()), "{want:?}");
    }

    #[test]
    fn small_markers_keep_the_full_resolution() {
        // ζ₁ = 4 px at 640x480 is 27 px at 1920x1080: a factor of 2 would leave 6.75 < 8.
        let params = Params {
            detector: DetectorParams { min_marker_pixels: Some(4.0), ..DetectorParams::default() },
            ..Params::default()
        };
        let l = MarkerLocator::new(yellow_table(), params, MarkerPreset::Hat.mapping(), false, 1).unwrap();
        assert_eq!(l.working_factor(1920, 1080), 1);
        assert_eq!(locator(8, false).working_factor(1920, 1080), 6);
        assert_eq!(locator(8, false).working_factor(640, 480), 2);
    }
}
