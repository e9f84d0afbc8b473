//! Marker box → face ellipse (paper sections 4 and 5).
//!
//! The paper assumes a fixed offset between a marker and its wearer's face,
//! and a face size proportional to the marker's size (section 4). A
//! [`FaceMapping`] states that offset and size in units of the marker box:
//! horizontal quantities in marker widths, vertical ones in marker heights,
//! so the ellipse shrinks and grows with the marker.
//!
//! The presets are calibrated on the box the detector actually reports,
//! which is not the marker's physical outline: after the σ_l blur a hard
//! hat's thin brim falls below η = 0.5, so the box is the dome, about one
//! face wide (not the brim's 1.6); a hi-vis vest's reflective stripe splits
//! it, so the box is often its upper part. Measured on the simulator's
//! training clips (adult proportions; `respectful sim`), face relative to
//! the detected box, 2nd / 50th / 98th percentiles:
//!
//! | | offset_y (heights) | face semi-axis x (widths) | face semi-axis y (heights) |
//! |---|---|---|---|
//! | hat | 1.06 / 1.14-1.45 / 1.67 | 0.27 / 0.47-0.54 / 0.60 | 0.86 / 0.91-1.10 / 1.28 |
//! | vest | -1.26 / -1.15 / -0.81 | 0.22 / 0.23 / 0.24 | 0.24 / 0.47 / 0.51 |
//!
//! Each preset's ellipse contains the face ellipse over that whole range of
//! offsets and sizes, and more: a missed face is worse than an extra
//! ellipse, and a tracked box is noisier than a detected one. For another
//! marker or camera angle, measure the same ratios on your own footage and
//! give a custom mapping.

use crate::geometry::{Ellipse, MarkerBox};
use serde::{Deserialize, Serialize};
use std::f32::consts::SQRT_2;

/// Where the face is relative to the marker box, in marker box units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceMapping {
    /// Face center minus marker center, horizontally, in marker widths.
    pub offset_x: f32,
    /// Face center minus marker center, vertically (positive = below), in marker heights.
    pub offset_y: f32,
    /// Horizontal semi-axis of the face ellipse, in marker widths.
    pub radius_x: f32,
    /// Vertical semi-axis of the face ellipse, in marker heights.
    pub radius_y: f32,
    /// Height / width of a whole marker's box as the detector reports it.
    /// A box of another shape is first grown (never shrunk) to this
    /// aspect: a marker seen only in part (one side of a hat in shade, the
    /// brim lost to the blur, an occluder, the frame's edge) gives a box
    /// short along one side only, and the face it belongs to is as large
    /// as the whole marker's. A box too flat is grown about its center. A
    /// box too narrow gets the missing width on *each* side: the part seen
    /// may be either end of the marker (which side of a hat is lit, or
    /// which side an occluder leaves, is not known), so the cover spans
    /// both placements. `None`: the box as it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_aspect: Option<f32>,
    /// Also paint the marker box itself (the ellipse of its shape through
    /// its corners): a detected box can hold the top of its own face. See
    /// [`FaceMapping::face_ellipses`]. Off when left out of a custom
    /// mapping, as before it existed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cover_marker: bool,
}

/// The hat preset's [`FaceMapping::marker_aspect`]. Measured on real
/// photos of hard hats (the development footage `hardhat-workers-3x2-yellow`,
/// 155 detected hats): the detected box's height / width is 0.56 / 0.81 /
/// 1.14 at the 10th / 50th / 90th percentile, and the boxes that left part
/// of a face visible were the partial ones at either end. Completing boxes
/// to 0.7 about their center covered 31 of the 56 faces that were left
/// partly visible with the box as it was (1.6x the ellipse area); checked
/// on `hardhat-workers-4x3-red` (15 of 21). Widening a too-narrow box on
/// both sides instead (see [`FaceMapping::marker_aspect`]) left 14 faces
/// partly visible instead of 20 on the yellow set, 5 instead of 6 on the
/// red one, for 18% and 22% more ellipse area. The simulator's full domes
/// (about 0.6) grow slightly.
pub const HAT_MARKER_ASPECT: f32 = 0.7;

/// The built-in marker kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MarkerPreset {
    /// A hat: the face is below the marker (paper 10.1: "bottom-center").
    Hat,
    /// A vest: the face is above the marker (paper 10.2: "top-center").
    Vest,
}

impl MarkerPreset {
    pub const ALL: [MarkerPreset; 2] = [MarkerPreset::Hat, MarkerPreset::Vest];

    pub fn mapping(self) -> FaceMapping {
        match self {
            // See the table in the module docs.
            MarkerPreset::Hat => FaceMapping {
                offset_x: 0.0,
                offset_y: 1.3,
                radius_x: 0.75,
                radius_y: 1.6,
                marker_aspect: Some(HAT_MARKER_ASPECT),
                cover_marker: true,
            },
            // No real vest footage to measure a whole vest's box on yet; the
            // stripe splits it (module docs), so its boxes vary in shape. A
            // vest's box is the chest, away from the face: it is not painted.
            MarkerPreset::Vest => FaceMapping {
                offset_x: 0.0,
                offset_y: -1.1,
                radius_x: 0.4,
                radius_y: 0.8,
                marker_aspect: None,
                cover_marker: false,
            },
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            MarkerPreset::Hat => "hat",
            MarkerPreset::Vest => "vest",
        }
    }
}

/// A box more than this many times as tall as a whole marker of its width
/// ([`FaceMapping::marker_aspect`]) is taken to hold a marker at its top,
/// merged with something of its color below it: a red hat over a red
/// coverall, a yellow hat over a brown-yellow jacket. Its face is then
/// inside the box, under its top, and the whole box's ellipse (placed below
/// the box's center) misses it. Such boxes come from models that find
/// more of a marker's colors: on real footage trained with lighting
/// variants ([`crate::vision::calibrate::LIGHTING_GAINS`]) from frames
/// picked at random, 276 -> 262 faces missed with this (docs/evaluation.md,
/// "Training frames a camera has not seen").
pub const MERGED_BELOW_FACTOR: f32 = 2.0;

/// The smallest ellipse of a box's own shape that holds the whole box: the
/// one through its four corners, semi-axes `w/√2` and `h/√2` (about 1.57
/// times the box's area).
///
/// Why the hat preset paints its marker box: on real photos the detected
/// box often holds the top of its own face, which the face ellipse, placed
/// below the box's center and narrow at its top, leaves bare. After the
/// blur, and with a color model that finds a hat's darker shades, the hat
/// merges with the hair or forehead under its brim, a shaded cheek, or a
/// neighbour's hat, and the box reaches down over the face or sideways
/// past it; a steep camera also looks down onto the face from just below
/// the hat. Measured on the real footage's derived sets (docs/evaluation.md,
/// "The marker box painted too"): of the faces left partly visible with a
/// detection on their hat, most had their bare part above the face's
/// center or at its sides, inside the box.
pub fn marker_cover(marker: &MarkerBox) -> Ellipse {
    Ellipse { x: marker.x, y: marker.y, rx: marker.w / SQRT_2, ry: marker.h / SQRT_2 }
}

impl FaceMapping {
    /// The ellipses that cover the face of one marker box:
    ///
    /// * the face ellipse ([`FaceMapping::face_ellipse`]);
    /// * for a box more than [`MERGED_BELOW_FACTOR`] times as tall as a
    ///   whole marker of its width, also the face ellipse of its top cut to
    ///   the marker's aspect: which of the two the box is, a marker or a
    ///   marker merged with what is below it, is not known, so both are
    ///   covered;
    /// * with [`FaceMapping::cover_marker`], the box itself
    ///   ([`marker_cover`]).
    pub fn face_ellipses(&self, marker: &MarkerBox) -> impl Iterator<Item = Ellipse> + use<> {
        let top = self.marker_aspect.filter(|&k| marker.h > MERGED_BELOW_FACTOR * k * marker.w).map(|k| {
            let h = k * marker.w;
            self.face_ellipse(&MarkerBox::new(marker.x, marker.y - marker.h / 2.0 + h / 2.0, marker.w, h))
        });
        let own = self.cover_marker.then(|| marker_cover(marker));
        std::iter::once(self.face_ellipse(marker)).chain(top).chain(own)
    }

    /// The face ellipse for one marker box.
    pub fn face_ellipse(&self, marker: &MarkerBox) -> Ellipse {
        let (w, h) = match self.marker_aspect {
            // See `marker_aspect`: a too-narrow box is widened by the
            // missing width on both sides, a too-flat one about its center.
            Some(k) => {
                let missing_w = (marker.h / k - marker.w).max(0.0);
                (marker.w + 2.0 * missing_w, marker.h.max(marker.w * k))
            }
            None => (marker.w, marker.h),
        };
        Ellipse {
            x: marker.x + self.offset_x * w,
            y: marker.y + self.offset_y * h,
            rx: (self.radius_x * w).abs(),
            ry: (self.radius_y * h).abs(),
        }
    }

    /// Checks that the mapping makes a usable ellipse; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let finite = [self.offset_x, self.offset_y, self.radius_x, self.radius_y, self.marker_aspect.unwrap_or(1.0)]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return Err("face mapping values must be finite numbers".into());
        }
        if !(0.05..=10.0).contains(&self.radius_x) {
            return Err(format!("radius_x must be in 0.05..=10 marker widths, got {}", self.radius_x));
        }
        if !(0.05..=10.0).contains(&self.radius_y) {
            return Err(format!("radius_y must be in 0.05..=10 marker heights, got {}", self.radius_y));
        }
        if let Some(k) = self.marker_aspect.filter(|k| !(0.1..=10.0).contains(k)) {
            return Err(format!("marker_aspect must be in 0.1..=10 (height / width), got {k}"));
        }
        if self.offset_x.abs() > 20.0 || self.offset_y.abs() > 20.0 {
            return Err("offset_x and offset_y must be within ±20 marker sizes".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `inner` lies inside `outer` (checked on 360 points of its outline).
    fn assert_inside(outer: &Ellipse, inner: &Ellipse, what: &str) {
        for i in 0..360 {
            let a = (i as f32).to_radians();
            let (px, py) = (inner.x + inner.rx * a.cos(), inner.y + inner.ry * a.sin());
            assert!(outer.contains(px, py), "{what}: face point ({px}, {py}) outside {outer:?}");
        }
    }

    /// A face at `offset` from a unit-sized detected box with semi-axes
    /// `radii`, in box units (the quantities of the module docs' table).
    fn face_at(box_w: f32, box_h: f32, offset: (f32, f32), radii: (f32, f32)) -> Ellipse {
        Ellipse::new(100.0 + offset.0 * box_w, 100.0 + offset.1 * box_h, radii.0 * box_w, radii.1 * box_h)
    }

    /// The presets cover the measured range of the module docs: the extreme
    /// offsets with the median face, and the largest face at the median offset.
    fn assert_covers_measured(preset: MarkerPreset, offsets_y: [f32; 3], rx: [f32; 2], ry: [f32; 2]) {
        let (w, h) = (40.0, 24.0);
        let e = preset.mapping().face_ellipse(&MarkerBox::new(100.0, 100.0, w, h));
        for oy in [offsets_y[0], offsets_y[2]] {
            for ox in [-0.05, 0.05] {
                assert_inside(&e, &face_at(w, h, (ox, oy), (rx[0], ry[0])), "extreme offset");
            }
        }
        assert_inside(&e, &face_at(w, h, (0.0, offsets_y[1]), (rx[1], ry[1])), "largest face");
    }

    #[test]
    fn hat_preset_covers_the_measured_faces() {
        assert_covers_measured(MarkerPreset::Hat, [1.06, 1.3, 1.67], [0.54, 0.60], [1.10, 1.28]);
    }

    #[test]
    fn vest_preset_covers_the_measured_faces() {
        assert_covers_measured(MarkerPreset::Vest, [-1.26, -1.15, -0.81], [0.23, 0.24], [0.47, 0.51]);
    }

    #[test]
    fn hat_is_above_its_face_and_vest_below() {
        let b = MarkerBox::new(100.0, 100.0, 40.0, 20.0);
        assert!(MarkerPreset::Hat.mapping().face_ellipse(&b).y > b.y);
        assert!(MarkerPreset::Vest.mapping().face_ellipse(&b).y < b.y);
    }

    #[test]
    fn custom_mapping_scales_with_the_marker() {
        let m = FaceMapping {
            offset_x: 0.5,
            offset_y: -1.0,
            radius_x: 0.25,
            radius_y: 0.5,
            marker_aspect: None,
            cover_marker: false,
        };
        let e = m.face_ellipse(&MarkerBox::new(10.0, 20.0, 8.0, 4.0));
        assert_eq!(e, Ellipse::new(14.0, 16.0, 2.0, 2.0));
        let e2 = m.face_ellipse(&MarkerBox::new(10.0, 20.0, 16.0, 8.0));
        assert_eq!((e2.rx, e2.ry), (4.0, 4.0));
        assert!(m.validate().is_ok());
        let bad = FaceMapping { radius_x: 0.0, ..m };
        assert!(bad.validate().unwrap_err().contains("radius_x"));
        for k in [0.0, f32::INFINITY, f32::NAN, 11.0] {
            assert!(FaceMapping { marker_aspect: Some(k), ..m }.validate().is_err(), "marker_aspect {k}");
        }
    }

    #[test]
    fn a_partly_seen_hat_gets_the_whole_hats_face() {
        let hat = MarkerPreset::Hat.mapping();
        let k = HAT_MARKER_ASPECT;
        // A whole hat's box at the preset's aspect is taken as it is.
        let whole = MarkerBox::new(100.0, 100.0, 40.0, 40.0 * k);
        let e = hat.face_ellipse(&whole);
        assert_eq!(e, FaceMapping { marker_aspect: None, ..hat }.face_ellipse(&whole));
        // The brim lost (the box's lower part): the same face, same size.
        let top = MarkerBox::new(100.0, 100.0 - 0.25 * 40.0 * k, 40.0, 0.5 * 40.0 * k);
        let from_top = hat.face_ellipse(&top);
        assert_eq!((from_top.rx, from_top.ry), (e.rx, e.ry));
        // One side in shade: a box on either half of the hat (which half
        // is not known) still covers the face under the whole hat, here
        // the largest measured one (module docs).
        let face = face_at(40.0, 40.0 * k, (0.0, 1.3), (0.60, 1.28));
        for x in [90.0, 110.0] {
            let side = MarkerBox::new(x, 100.0, 20.0, 40.0 * k);
            assert_inside(&hat.face_ellipse(&side), &face, &format!("half hat at {x}"));
        }
        let side = MarkerBox::new(90.0, 100.0, 20.0, 40.0 * k);
        // Never shrunk.
        for b in [top, side, whole] {
            let plain = FaceMapping { marker_aspect: None, ..hat }.face_ellipse(&b);
            let grown = hat.face_ellipse(&b);
            assert!(grown.rx >= plain.rx && grown.ry >= plain.ry);
        }
    }

    #[test]
    fn a_hat_merged_with_a_jacket_of_its_color_gets_its_face_covered_too() {
        let hat = MarkerPreset::Hat.mapping();
        let k = HAT_MARKER_ASPECT;
        // A whole hat, and that hat merged with a jacket below it into one
        // box four hats tall.
        let whole = MarkerBox::new(100.0, 100.0, 40.0, 40.0 * k);
        let hat = FaceMapping { cover_marker: false, ..hat };
        assert_eq!(hat.face_ellipses(&whole).collect::<Vec<_>>(), vec![hat.face_ellipse(&whole)]);
        let top = 100.0 - 20.0 * k;
        let merged = MarkerBox::new(100.0, top + 80.0 * k, 40.0, 160.0 * k);
        let face = face_at(40.0, 40.0 * k, (0.0, 1.3), (0.60, 1.28));
        // The whole box's ellipse is placed below its center: it misses the face.
        let below = hat.face_ellipse(&merged);
        assert!(!below.contains(face.x, face.y - face.ry), "{below:?}");
        let both: Vec<Ellipse> = hat.face_ellipses(&merged).collect();
        assert_eq!(both.len(), 2);
        assert_eq!(both[0], below);
        assert_inside(&both[1], &face, "the top of a merged box");
        // Just under the limit: one ellipse.
        let tall = MarkerBox { h: MERGED_BELOW_FACTOR * k * 40.0 * 0.99, ..whole };
        assert_eq!(hat.face_ellipses(&tall).count(), 1);
        // Without a marker aspect (the vest) the box is taken as it is.
        let vest = MarkerPreset::Vest.mapping();
        assert_eq!(vest.face_ellipses(&merged).count(), 1);
    }

    #[test]
    fn the_hat_preset_paints_its_marker_box_too() {
        let hat = MarkerPreset::Hat.mapping();
        let k = HAT_MARKER_ASPECT;
        let b = MarkerBox::new(100.0, 100.0, 40.0, 40.0 * k);
        let all: Vec<Ellipse> = hat.face_ellipses(&b).collect();
        assert_eq!(all, vec![hat.face_ellipse(&b), marker_cover(&b)]);
        // The cover holds the whole box: its corners are on its outline.
        let c = marker_cover(&b);
        for (x, y) in [(80.0, 86.0), (120.0, 86.0), (80.0, 114.0), (120.0, 114.0)] {
            let r = ((x - c.x) / c.rx).powi(2) + ((y - c.y) / c.ry).powi(2);
            assert!((r - 1.0).abs() < 1e-5, "({x}, {y}): {r}");
        }
        // A face inside the box's lower left part, its top above the box's
        // center (the box reached down over it): the face ellipse, narrow
        // at its top, leaves the face's top bare; with the box painted the
        // whole face is covered.
        let face = Ellipse::new(88.0, 104.0, 7.0, 9.0);
        let outline = |i: i32| {
            let a = (i as f32).to_radians();
            (face.x + face.rx * a.cos(), face.y + face.ry * a.sin())
        };
        assert!((0..360).map(outline).any(|(x, y)| !hat.face_ellipse(&b).contains(x, y)));
        assert!((0..360).map(outline).all(|(x, y)| all.iter().any(|e| e.contains(x, y))));
        // Off for the vest and for a custom mapping that leaves it out.
        assert_eq!(MarkerPreset::Vest.mapping().face_ellipses(&b).count(), 1);
        let custom: FaceMapping =
            toml::from_str("offset_x = 0.0\noffset_y = 1.3\nradius_x = 0.75\nradius_y = 1.6").unwrap();
        assert!(!custom.cover_marker);
        assert_eq!(custom.face_ellipses(&b).count(), 1);
    }
}
