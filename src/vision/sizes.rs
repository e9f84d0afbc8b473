//! Marker sizes learnt from the labels (an extension beyond the paper).
//!
//! The paper fixes ζ₁ = 300 pixels and ζ₂, ζ₃ = 1/5, 5 for its 640x480
//! camera (section 10) and says they depend on the camera and the marker
//! (8.1). Scaled by frame area alone, ζ₁ fits no other camera: a wide
//! 1280x704 CCTV view had helmets of 58-247 pixels against a scaled ζ₁ of
//! 880. The labelled training images of a model *are* views of the
//! camera and marker it is for, so [`crate::vision::calibrate`] measures the
//! markers the detector's pipeline recovers there (blur, table, components)
//! and records their sizes here, as fractions of the frame area so that
//! they carry to other resolutions of the same view. [`MarkerSizes::zeta`]
//! turns them into ζ₁, ζ₂, ζ₃ at the 640x480 reference, which
//! [`crate::params::DetectorParams::with_marker_sizes`] applies where the
//! configuration leaves them unset.

use crate::params::{PAPER_MAX_ASPECT, PAPER_MIN_ASPECT, PAPER_MIN_MARKER_PIXELS, REFERENCE_HEIGHT, REFERENCE_WIDTH};
use serde::{Deserialize, Serialize};

/// ζ₁ is this fraction of the small end of the recovered labelled markers
/// ([`MarkerSizes::low_area_fraction`]): markers in use are seen smaller
/// than the labelled ones (farther away, partly hidden), and a missed face
/// is worse than an extra ellipse.
pub const ZETA1_MARGIN: f32 = 0.5;
/// The small end of the labelled markers that ζ₁ follows: this quantile of
/// their areas, so that below 50 markers it is the smallest, and one in 50
/// may be smaller without moving ζ₁.
///
/// Why not the smallest: among a few hundred labelled markers there are
/// almost always fragments: a hat cut by the frame edge, or mostly hidden,
/// whose component is a few dozen pixels. With the smallest, one such
/// fragment put ζ₁ at its floor for the whole camera, and the detector
/// then took every speck of marker color for a marker. The smallest still
/// sets ζ₁ at the frame's edge ([`Zeta::edge_min_marker_pixels`]), where
/// those fragments come from. Measured on the evaluation suite
/// (`respectful eval --suite`, seeds 0-2, default build; docs/benchmarks.md):
/// frames with a false positive went from 51-52% to 35-36%, missed faces
/// from 345 to 303, and face pixels left visible from 0.34-0.36% to
/// 0.27-0.33%. Measured before the edge rule, a quantile of 0.05 missed
/// more faces than the smallest did, and 0.01 fell between.
pub const ZETA1_QUANTILE: f64 = 0.02;
/// ζ₁ derived from labels stays within this factor of the paper's value
/// (scaled to the frame) either way: a handful of labels must not make the
/// detector accept single pixels or reject ordinary markers.
pub const ZETA1_MAX_FACTOR: f32 = 8.0;
/// ζ₂ and ζ₃ are the labelled markers' extreme aspect ratios widened by
/// this factor (an occluder or the frame edge cuts a marker's box), and
/// never beyond the paper's 1/5 and 5.
pub const ASPECT_MARGIN: f32 = 2.0;
/// Fewer recovered labelled markers than this say too little about sizes:
/// the paper's values apply.
pub const MIN_MARKERS_FOR_SIZES: usize = 3;

/// What the labelled markers of a model's training images looked like to
/// the detector. Stored in the model file (version 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSizes {
    /// Labelled markers the pipeline recovered, whose sizes these are.
    pub markers: usize,
    /// Pixels of the smallest recovered marker's component, as a fraction
    /// of its frame's area.
    pub min_area_fraction: f64,
    /// The [`ZETA1_QUANTILE`] quantile of the same, which ζ₁ follows (the
    /// smallest when fewer than 50 markers were found). Absent from model
    /// files before version 3, whose ζ₁ follows the smallest as it did
    /// when they were trained; train again to use it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low_area_fraction: Option<f64>,
    /// Median of the same.
    pub median_area_fraction: f64,
    /// Largest of the same.
    pub max_area_fraction: f64,
    /// Least width/height ratio of a recovered marker's component box.
    pub min_aspect: f32,
    /// Greatest width/height ratio of the same.
    pub max_aspect: f32,
}

/// ζ₁ (pixels at 640x480), ζ₂ and ζ₃.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zeta {
    pub min_marker_pixels: f32,
    /// ζ₁ for a component touching the frame's edge (before
    /// `edge_min_pixels_fraction`): from the smallest labelled marker,
    /// which is usually one the frame's edge cut, so a wearer leaving the
    /// frame is still found as the labels showed. At most ζ₁.
    pub edge_min_marker_pixels: f32,
    pub min_aspect: f32,
    pub max_aspect: f32,
}

impl MarkerSizes {
    /// Summarizes recovered markers given as `(component pixels / frame
    /// pixels, box width / box height)`; `None` for fewer than one.
    pub fn from_measurements(found: &[(f64, f32)]) -> Option<Self> {
        if found.is_empty() {
            return None;
        }
        let mut areas: Vec<f64> = found.iter().map(|m| m.0).collect();
        areas.sort_by(f64::total_cmp);
        let aspects = found.iter().map(|m| m.1);
        Some(Self {
            markers: found.len(),
            min_area_fraction: areas[0],
            low_area_fraction: Some(quantile_low(&areas, ZETA1_QUANTILE)),
            median_area_fraction: areas[areas.len() / 2],
            max_area_fraction: areas[areas.len() - 1],
            min_aspect: aspects.clone().fold(f32::INFINITY, f32::min),
            max_aspect: aspects.fold(0.0, f32::max),
        })
    }

    /// The area fraction ζ₁ follows: [`MarkerSizes::low_area_fraction`],
    /// or the smallest for a model file that predates it.
    pub fn zeta1_area_fraction(&self) -> f64 {
        self.low_area_fraction.unwrap_or(self.min_area_fraction)
    }

    /// ζ₁, ζ₂, ζ₃ at the 640x480 reference, or `None` when fewer than
    /// [`MIN_MARKERS_FOR_SIZES`] markers were measured.
    pub fn zeta(&self) -> Option<Zeta> {
        let low = self.zeta1_area_fraction();
        let sane = low.is_finite()
            && low > 0.0
            && self.min_aspect.is_finite()
            && self.max_aspect.is_finite()
            && self.min_aspect > 0.0;
        if self.markers < MIN_MARKERS_FOR_SIZES || !sane {
            return None;
        }
        let ref_area = REFERENCE_WIDTH as f64 * REFERENCE_HEIGHT as f64;
        let zeta1 = |area_fraction: f64| {
            let z = (ZETA1_MARGIN as f64 * area_fraction * ref_area) as f32;
            z.clamp(PAPER_MIN_MARKER_PIXELS / ZETA1_MAX_FACTOR, PAPER_MIN_MARKER_PIXELS * ZETA1_MAX_FACTOR)
        };
        let z1 = zeta1(low);
        let z1_edge = zeta1(self.min_area_fraction).min(z1);
        let z2 = (self.min_aspect / ASPECT_MARGIN).clamp(PAPER_MIN_ASPECT, 1.0);
        let z3 = (self.max_aspect * ASPECT_MARGIN).clamp(1.0, PAPER_MAX_ASPECT);
        Some(Zeta { min_marker_pixels: z1, edge_min_marker_pixels: z1_edge, min_aspect: z2, max_aspect: z3 })
    }
}

/// The `q` quantile of ascending `sorted` (not empty) by the lower rank:
/// the value at index `floor(n·q)`, so at least `floor(n·q)` values lie
/// below it and it is the smallest while `n·q < 1`.
fn quantile_low(sorted: &[f64], q: f64) -> f64 {
    let rank = (sorted.len() as f64 * q).floor() as usize;
    sorted[rank.min(sorted.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeta_follows_the_smallest_marker_within_limits() {
        // 0.2% of the frame at the smallest: 614 px at 640x480, half of it.
        let s = MarkerSizes::from_measurements(&[(0.002, 1.5), (0.01, 2.0), (0.004, 1.2)]).unwrap();
        assert_eq!((s.markers, s.median_area_fraction, s.min_aspect, s.max_aspect), (3, 0.004, 1.2, 2.0));
        let z = s.zeta().unwrap();
        assert!((z.min_marker_pixels - 307.2).abs() < 0.01, "{z:?}");
        assert!((z.min_aspect - 0.6).abs() < 1e-6 && (z.max_aspect - 4.0).abs() < 1e-6, "{z:?}");
        // Tiny markers: ζ₁ floors at the paper's / 8; extreme shapes stop at the paper's ζ₂, ζ₃.
        let tiny = MarkerSizes::from_measurements(&[(1e-6, 0.1), (1e-6, 9.0), (1e-6, 1.0)]).unwrap();
        let z = tiny.zeta().unwrap();
        assert_eq!((z.min_marker_pixels, z.min_aspect, z.max_aspect), (37.5, 0.2, 5.0));
        // Too few markers say nothing.
        assert!(MarkerSizes::from_measurements(&[(0.01, 1.0), (0.01, 1.0)]).unwrap().zeta().is_none());
        assert!(MarkerSizes::from_measurements(&[]).is_none());
    }

    #[test]
    fn a_few_labelled_fragments_do_not_set_zeta1() {
        // 100 hats of 0.2% of the frame, two of them cut to fragments.
        let mut found = vec![(0.002, 1.5); 98];
        found.extend([(2e-5, 1.0), (5e-5, 1.0)]);
        let s = MarkerSizes::from_measurements(&found).unwrap();
        assert_eq!((s.min_area_fraction, s.low_area_fraction), (2e-5, Some(0.002)));
        let z = s.zeta().unwrap();
        assert!((z.min_marker_pixels - 307.2).abs() < 0.01 && z.edge_min_marker_pixels == 37.5, "{z:?}");
        // A third fragment is more than one in 50: ζ₁ follows it.
        found[0] = (1e-4, 1.0);
        let s = MarkerSizes::from_measurements(&found).unwrap();
        assert_eq!(s.low_area_fraction, Some(1e-4));
        // Below 50 markers the smallest decides.
        let s = MarkerSizes::from_measurements(&found[..49]).unwrap();
        assert_eq!(s.low_area_fraction, Some(s.min_area_fraction));
        // A model file from before the quantile keeps the smallest.
        let old = MarkerSizes { low_area_fraction: None, ..MarkerSizes::from_measurements(&found).unwrap() };
        assert_eq!(old.zeta().unwrap().min_marker_pixels, 37.5);
    }

    #[test]
    fn the_quantile_is_the_lower_rank() {
        let v: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!([0.0, 0.02, 0.1, 0.5, 1.0].map(|q| quantile_low(&v, q)), [0.0, 0.0, 1.0, 5.0, 9.0]);
        assert_eq!(quantile_low(&[3.0], 0.5), 3.0);
    }
}
