//! The observation model of paper 9.2.3 (eqs. 14-18): how well a box
//! tightly bounds a rectangle of high η.
//!
//! `R1` is the particle's box, `R2` the ring between it and the concentric
//! box scaled by √2 per side (so the ring's area equals `R1`'s, `Δx·Δy`).
//! `P1` is the mean η inside `R1` (eq. 16), `P2` the mean of η over `R1`
//! and of `1 - η` over `R2` (eq. 17), and the score is
//! `(1 - P1)·P1 + P1·P2` (eq. 18): 1 for a tight box on a solid marker, 0
//! for a box with no marker pixel, lower for a box too large (`P1` drops)
//! or too small (`P2` drops).
//!
//! The sums are exact integrals over the real-valued boxes (see
//! [`IntegralImage`]), normalized by the boxes' real areas; pixels outside
//! the frame count as η = 0. So a box reaching past the frame edge loses
//! `P1` for the part outside, while a ring that leaves the frame counts as
//! background: a marker touching the edge still scores 1 with a tight box.

use super::integral::IntegralImage;
use crate::geometry::MarkerBox;

/// Quantized η (`q / 255`) back to a probability.
const ETA_SCALE: f64 = 1.0 / 255.0;

/// `P1`, `P2` and the score of one box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Mean η inside the box (eq. 16).
    pub p1: f32,
    /// Mean "inside is marker, ring is not" (eq. 17).
    pub p2: f32,
    /// The observation score, eq. 18, in `[0, 1]`.
    pub score: f32,
}

/// Scores box `b` against the η map behind `table` (eqs. 14-18). O(1).
/// Degenerate boxes (zero, negative or non-finite sizes) score 0.
#[inline]
pub fn observe(table: &IntegralImage, b: &MarkerBox) -> Observation {
    const NONE: Observation = Observation { p1: 0.0, p2: 0.0, score: 0.0 };
    let area = f64::from(b.w) * f64::from(b.h);
    if !(area > 0.0 && area.is_finite() && b.x.is_finite() && b.y.is_finite()) {
        return NONE;
    }
    let (half_w, half_h) = (b.w / 2.0, b.h / 2.0);
    let (ring_w, ring_h) = (b.w * std::f32::consts::FRAC_1_SQRT_2, b.h * std::f32::consts::FRAC_1_SQRT_2);
    let inner = table.box_sum(b.x - half_w, b.y - half_h, b.x + half_w, b.y + half_h) * ETA_SCALE;
    let outer = table.box_sum(b.x - ring_w, b.y - ring_h, b.x + ring_w, b.y + ring_h) * ETA_SCALE;
    let ring = (outer - inner).max(0.0);
    // The ring's area is (√2)²·area - area = area.
    let p1 = (inner / area).clamp(0.0, 1.0);
    let p2 = ((inner + (area - ring)) / (2.0 * area)).clamp(0.0, 1.0);
    let score = (1.0 - p1) * p1 + p1 * p2;
    Observation { p1: p1 as f32, p2: p2 as f32, score: score as f32 }
}

/// Just the score of [`observe`].
#[inline]
pub fn score(table: &IntegralImage, b: &MarkerBox) -> f32 {
    observe(table, b).score
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::EtaMap;

    /// A `w` x `h` map with a solid `q` rectangle at columns `x0..x1`, rows `y0..y1`.
    fn rect_map(w: u32, h: u32, (x0, y0, x1, y1): (u32, u32, u32, u32), q: u8) -> IntegralImage {
        IntegralImage::from_eta(&EtaMap::from_fn(w, h, |u, v| {
            if (x0..x1).contains(&u) && (y0..y1).contains(&v) { q } else { 0 }
        }))
    }

    #[test]
    fn tight_box_on_a_uniform_rectangle_scores_one() {
        let table = rect_map(200, 150, (60, 40, 124, 68), 255);
        let tight = MarkerBox::from_pixel_bounds(60, 40, 124, 68);
        let o = observe(&table, &tight);
        assert!((o.score - 1.0).abs() < 1e-6, "{o:?}");
        assert!((o.p1 - 1.0).abs() < 1e-6 && (o.p2 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn empty_box_scores_zero() {
        let table = rect_map(200, 150, (60, 40, 124, 68), 255);
        assert_eq!(score(&table, &MarkerBox::new(160.0, 120.0, 30.0, 20.0)), 0.0);
        assert_eq!(score(&table, &MarkerBox::new(90.0, 50.0, 0.0, 20.0)), 0.0);
        assert_eq!(score(&table, &MarkerBox::new(f32::NAN, 50.0, 10.0, 20.0)), 0.0);
    }

    #[test]
    fn too_large_and_too_small_boxes_score_less_than_the_tight_one() {
        let table = rect_map(200, 150, (60, 40, 124, 68), 255);
        let tight = MarkerBox::from_pixel_bounds(60, 40, 124, 68);
        let best = score(&table, &tight);
        for factor in [0.5f32, 0.8, 0.95, 1.05, 1.3, 2.0] {
            let b = MarkerBox { w: tight.w * factor, h: tight.h * factor, ..tight };
            let s = score(&table, &b);
            assert!(s < best - 1e-3, "factor {factor}: {s} vs {best}");
        }
        // Only one side wrong, or shifted.
        assert!(score(&table, &MarkerBox { w: tight.w * 1.4, ..tight }) < best - 1e-3);
        assert!(score(&table, &MarkerBox { h: tight.h * 0.6, ..tight }) < best - 1e-3);
        assert!(score(&table, &MarkerBox { x: tight.x + 6.0, ..tight }) < best - 1e-3);
    }

    #[test]
    fn score_grows_with_the_confidence_inside() {
        let tight = MarkerBox::from_pixel_bounds(60, 40, 124, 68);
        let strong = score(&rect_map(200, 150, (60, 40, 124, 68), 230), &tight);
        let weak = score(&rect_map(200, 150, (60, 40, 124, 68), 100), &tight);
        assert!(weak < strong && weak > 0.0, "{weak} {strong}");
    }

    #[test]
    fn marker_at_the_frame_edge_scores_one_with_a_tight_box() {
        // The ring leaves the frame on the left; outside counts as background.
        let table = rect_map(200, 150, (0, 40, 30, 68), 255);
        let tight = MarkerBox::from_pixel_bounds(0, 40, 30, 68);
        assert!((score(&table, &tight) - 1.0).abs() < 1e-6);
        // A box reaching past the edge is penalized for the part outside.
        let past = MarkerBox::from_pixel_bounds(0, 40, 30, 68);
        let past = MarkerBox { x: past.x - 5.0, w: past.w + 10.0, ..past };
        assert!(score(&table, &past) < 0.95);
    }
}
