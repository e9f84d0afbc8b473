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
/// their areas. From 50 markers on it is read off the markers themselves
/// (one in 50 may be smaller without moving ζ₁); with fewer it is
/// estimated ([`estimated_low_quantile`]).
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

/// One labelled marker the detector's pipeline recovered on a training image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredMarker {
    /// Pixels of its component, as a fraction of its frame's area.
    pub area_fraction: f64,
    /// Width / height of its component's box.
    pub aspect: f32,
    /// Pixels the user labelled marker on it.
    pub labelled_px: u32,
}

#[cfg(test)]
impl MeasuredMarker {
    /// Markers of `(area_fraction, aspect)` labelled alike (the same
    /// labelled pixels each, so no spread to estimate from).
    pub fn alike(found: &[(f64, f32)]) -> Vec<Self> {
        found.iter().map(|&(area_fraction, aspect)| Self { area_fraction, aspect, labelled_px: 100 }).collect()
    }
}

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
    /// The [`ZETA1_QUANTILE`] quantile of the same, which ζ₁ follows:
    /// read off the markers from 50 on, estimated below the smallest with
    /// fewer ([`estimated_low_quantile`]). Absent from model files before
    /// version 3, whose ζ₁ follows the smallest as it did when they were
    /// trained; train again to use it.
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
    /// Summarizes recovered markers; `None` for none.
    pub fn from_measurements(found: &[MeasuredMarker]) -> Option<Self> {
        if found.is_empty() {
            return None;
        }
        let mut areas: Vec<f64> = found.iter().map(|m| m.area_fraction).collect();
        areas.sort_by(f64::total_cmp);
        let mut labelled: Vec<u32> = found.iter().map(|m| m.labelled_px).collect();
        labelled.sort_unstable();
        let aspects = found.iter().map(|m| m.aspect);
        Some(Self {
            markers: found.len(),
            min_area_fraction: areas[0],
            low_area_fraction: Some(estimated_low_quantile(&areas, &labelled)),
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

/// The [`ZETA1_QUANTILE`] quantile of the recovered markers' areas
/// (`areas`, ascending, not empty), with `labelled` the same markers'
/// labelled pixel counts (ascending).
///
/// From 50 markers on it is the quantile of the areas themselves. Below,
/// the smallest of `n` markers says where the `1/(n+1)` quantile is (the
/// expected share of markers below the smallest of `n`), not the 2% one:
/// with the six frames a user labels, 7-20 markers, the smallest stood at
/// 5-12%, and markers smaller still in the camera's own frames were
/// rejected by ζ₁. The areas are taken as log-normal, as sizes that vary
/// with distance are, and the smallest is moved down by the distance
/// between the two quantiles in standard deviations of the log area:
///
/// ```text
/// low = smallest · exp(σ · (z(0.02) − z(1/(n+1))))     (z: normal quantiles)
/// σ   = ln(median / smallest) / −z(1/(n+1))           (of the labelled px)
/// ```
///
/// σ is read from the labelled pixel counts, not the recovered areas:
/// a labelled hat merged with the sky or a jacket of its color has a
/// component of a tenth of the frame, and recovered areas' median then
/// said nothing of the markers' spread. At 49 markers the two quantiles
/// meet and the estimate is the smallest, so the rule joins the quantile
/// read off the markers without a step. Measured on the real footage's
/// derived sets (docs/evaluation.md, "ζ₁ from a few labelled markers").
pub fn estimated_low_quantile(areas: &[f64], labelled: &[u32]) -> f64 {
    let n = areas.len();
    let expected_smallest = 1.0 / (n as f64 + 1.0);
    if expected_smallest <= ZETA1_QUANTILE || labelled.is_empty() {
        return quantile_low(areas, ZETA1_QUANTILE);
    }
    let z_smallest = normal_quantile(expected_smallest);
    let (least, median) = (labelled[0].max(1) as f64, labelled[labelled.len() / 2].max(1) as f64);
    let sigma = (median / least).ln() / -z_smallest;
    areas[0] * (sigma * (normal_quantile(ZETA1_QUANTILE) - z_smallest)).exp().min(1.0)
}

/// The standard normal distribution's quantile function, for `p` in
/// (0, 1): P. J. Acklam's rational approximation (relative error below
/// 1.2e-9), enough for sizes.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - P_LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alike(found: &[(f64, f32)]) -> Vec<MeasuredMarker> {
        MeasuredMarker::alike(found)
    }

    #[test]
    fn zeta_follows_the_smallest_marker_within_limits() {
        // 0.2% of the frame at the smallest: 614 px at 640x480, half of it.
        let s = MarkerSizes::from_measurements(&alike(&[(0.002, 1.5), (0.01, 2.0), (0.004, 1.2)])).unwrap();
        assert_eq!((s.markers, s.median_area_fraction, s.min_aspect, s.max_aspect), (3, 0.004, 1.2, 2.0));
        let z = s.zeta().unwrap();
        assert!((z.min_marker_pixels - 307.2).abs() < 0.01, "{z:?}");
        assert!((z.min_aspect - 0.6).abs() < 1e-6 && (z.max_aspect - 4.0).abs() < 1e-6, "{z:?}");
        // Tiny markers: ζ₁ floors at the paper's / 8; extreme shapes stop at the paper's ζ₂, ζ₃.
        let tiny = MarkerSizes::from_measurements(&alike(&[(1e-6, 0.1), (1e-6, 9.0), (1e-6, 1.0)])).unwrap();
        let z = tiny.zeta().unwrap();
        assert_eq!((z.min_marker_pixels, z.min_aspect, z.max_aspect), (37.5, 0.2, 5.0));
        // Too few markers say nothing.
        assert!(MarkerSizes::from_measurements(&alike(&[(0.01, 1.0), (0.01, 1.0)])).unwrap().zeta().is_none());
        assert!(MarkerSizes::from_measurements(&[]).is_none());
    }

    #[test]
    fn a_few_labelled_fragments_do_not_set_zeta1() {
        // 100 hats of 0.2% of the frame, two of them cut to fragments.
        let mut found = vec![(0.002, 1.5); 98];
        found.extend([(2e-5, 1.0), (5e-5, 1.0)]);
        let s = MarkerSizes::from_measurements(&alike(&found)).unwrap();
        assert_eq!((s.min_area_fraction, s.low_area_fraction), (2e-5, Some(0.002)));
        let z = s.zeta().unwrap();
        assert!((z.min_marker_pixels - 307.2).abs() < 0.01 && z.edge_min_marker_pixels == 37.5, "{z:?}");
        // A third fragment is more than one in 50: ζ₁ follows it.
        found[0] = (1e-4, 1.0);
        let s = MarkerSizes::from_measurements(&alike(&found)).unwrap();
        assert_eq!(s.low_area_fraction, Some(1e-4));
        // Below 50 markers the smallest decides.
        let s = MarkerSizes::from_measurements(&alike(&found[..49])).unwrap();
        assert_eq!(s.low_area_fraction, Some(s.min_area_fraction));
        // A model file from before the quantile keeps the smallest.
        let old = MarkerSizes { low_area_fraction: None, ..MarkerSizes::from_measurements(&alike(&found)).unwrap() };
        assert_eq!(old.zeta().unwrap().min_marker_pixels, 37.5);
    }

    #[test]
    fn the_quantile_is_the_lower_rank() {
        let v: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!([0.0, 0.02, 0.1, 0.5, 1.0].map(|q| quantile_low(&v, q)), [0.0, 0.0, 1.0, 5.0, 9.0]);
        assert_eq!(quantile_low(&[3.0], 0.5), 3.0);
    }

    #[test]
    fn normal_quantiles_are_the_tables() {
        for (p, z) in
            [(0.5, 0.0), (0.02, -2.053749), (0.1, -1.281552), (0.25, -0.674490), (0.975, 1.959964), (1e-4, -3.719016)]
        {
            assert!((normal_quantile(p) - z).abs() < 1e-5, "z({p}) = {}", normal_quantile(p));
        }
    }

    #[test]
    fn a_few_markers_put_the_low_quantile_below_the_smallest() {
        // Ten markers whose labels span 4x in area: the smallest of ten is
        // the 1/11 quantile, 0.72 standard deviations above the 2% one.
        let labelled = [25, 40, 60, 80, 100, 100, 120, 150, 200, 250];
        let found: Vec<MeasuredMarker> = labelled
            .iter()
            .map(|&px| MeasuredMarker { area_fraction: px as f64 * 1e-5, aspect: 1.4, labelled_px: px })
            .collect();
        let s = MarkerSizes::from_measurements(&found).unwrap();
        let sigma = 4.0f64.ln() / -normal_quantile(1.0 / 11.0);
        let want = 25e-5 * (sigma * (normal_quantile(0.02) - normal_quantile(1.0 / 11.0))).exp();
        let low = s.low_area_fraction.unwrap();
        assert!((low - want).abs() < 1e-12 && low < 0.6 * 25e-5, "{low} {want}");
        assert_eq!(s.min_area_fraction, 25e-5);
        // The spread is the labels', not the components': a hat merged with
        // the sky (a tenth of the frame) does not move it.
        let mut merged = found.clone();
        merged[9].area_fraction = 0.1;
        assert_eq!(MarkerSizes::from_measurements(&merged).unwrap().low_area_fraction, Some(low));
        // Markers labelled alike have no spread to go by: the smallest.
        let same: Vec<MeasuredMarker> = found.iter().map(|m| MeasuredMarker { labelled_px: 100, ..*m }).collect();
        assert_eq!(MarkerSizes::from_measurements(&same).unwrap().low_area_fraction, Some(25e-5));
        // The estimate shrinks towards the smallest as markers add up, and
        // from 49 on the quantile is read off the markers.
        let many = |n: usize| {
            let f: Vec<MeasuredMarker> = (0..n).map(|i| found[i % 10]).collect();
            MarkerSizes::from_measurements(&f).unwrap().low_area_fraction.unwrap()
        };
        assert!(many(10) < many(20) && many(20) < many(40) && many(40) < 25e-5);
        assert!((many(49) - 25e-5).abs() < 1e-9, "{}", many(49));
        assert_eq!(many(60), 25e-5);
    }
}
