//! Privacy-first hold: an extension beyond the paper.
//!
//! The paper deletes a filter as soon as no particle scores above γ₂
//! (9.2.4), so a marker washed out for one frame by a specularity (the
//! false negative of its Fig. 3) or blurred by fast motion uncovers its
//! wearer's face for that frame. A missed face is worse than an extra
//! ellipse, so here a deleted filter's last confident box stays in the
//! output, flagged `held`, for [`TrackerParams::hold_ms`] of real time. It
//! moves on at the filter's last velocity (a moving average of its box's
//! displacement), since a person does not stop when their marker flashes.
//!
//! A held box is dropped early when a filter born after it (from a
//! detection, 9.2.4) overlaps it by an IOM above γ₁: that is the marker
//! found again, and its live box replaces the held one instead of doubling
//! it. That filter absorbs the deleted one's size memory (see
//! [`super::size_memory`]), so a new filter on part of a marker still
//! covers the whole face. Older filters do not release a hold: when
//! entanglement removes a filter during a crossing, the survivor is older,
//! and the held box keeps covering the second face while the survivor's
//! box grows to cover both.
//!
//! [`TrackerParams::hold_ms`]: crate::params::TrackerParams::hold_ms

use super::size_memory::SizeMemory;
use crate::geometry::MarkerBox;

/// Most held boxes at once; past it the oldest goes. Only a pathological
/// stream (dozens of markers flickering every frame) comes near it.
pub const MAX_HELD_BOXES: usize = 256;

/// The last box of a deleted filter, still covering its face.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HeldBox {
    /// The deleted filter's track id.
    pub id: u64,
    pub bbox: MarkerBox,
    /// The filter's last confident score.
    pub confidence: f32,
    /// Tracker clock when the filter was deleted, seconds.
    pub since_s: f64,
    /// Tracker clock when `bbox` was the filter's box, seconds (a frame
    /// before `since_s` when the filter died of low scores).
    pub seen_s: f64,
    /// The filter's last velocity, pixels per second.
    pub velocity_px_per_s: (f32, f32),
    /// Filters with an id at least this were born after the hold began.
    pub newer_ids_from: u64,
    /// The deleted filter's size memory, for the filter that replaces it.
    pub sizes: SizeMemory,
}

impl HeldBox {
    /// Where the box is at clock `now_s`: moved on at its velocity.
    pub fn box_at(&self, now_s: f64) -> MarkerBox {
        let age_s = (now_s - self.seen_s).max(0.0) as f32;
        let (vx, vy) = self.velocity_px_per_s;
        MarkerBox { x: self.bbox.x + vx * age_s, y: self.bbox.y + vy * age_s, ..self.bbox }
    }
}

/// The held boxes of one tracker.
#[derive(Debug, Clone, Default)]
pub(crate) struct Holds {
    boxes: Vec<HeldBox>,
}

impl Holds {
    pub fn clear(&mut self) {
        self.boxes.clear();
    }

    pub fn push(&mut self, held: HeldBox) {
        if self.boxes.len() >= MAX_HELD_BOXES {
            self.boxes.remove(0);
        }
        self.boxes.push(held);
    }

    pub fn iter(&self) -> impl Iterator<Item = &HeldBox> {
        self.boxes.iter()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Drops the boxes held for `hold_s` or longer at clock `now_s`
    /// (so `hold_s = 0` keeps none), and those that a newer live filter
    /// overlaps by an IOM above `release_iom`. `live` yields `(id, box)`.
    /// Returns, for each box replaced, the id of the filter that replaced
    /// it and the deleted filter's size memory, which that filter absorbs.
    pub fn retain_active<'a>(
        &mut self,
        now_s: f64,
        hold_s: f64,
        release_iom: f32,
        live: impl Iterator<Item = (u64, &'a MarkerBox)> + Clone,
    ) -> Vec<(u64, SizeMemory)> {
        let mut handovers = Vec::new();
        self.boxes.retain_mut(|h| {
            let here = h.box_at(now_s);
            let by = live.clone().find(|&(id, b)| id >= h.newer_ids_from && here.iom(b) > release_iom);
            if let Some((id, _)) = by {
                handovers.push((id, std::mem::take(&mut h.sizes)));
            }
            now_s - h.since_s < hold_s && by.is_none()
        });
        handovers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn held(id: u64, x: f32, since_s: f64, newer_ids_from: u64) -> HeldBox {
        let bbox = MarkerBox::new(x, 50.0, 40.0, 20.0);
        HeldBox {
            id,
            bbox,
            confidence: 0.9,
            since_s,
            seen_s: since_s,
            velocity_px_per_s: (0.0, 0.0),
            newer_ids_from,
            sizes: SizeMemory::default(),
        }
    }

    #[test]
    fn boxes_expire_after_the_hold_time() {
        let mut holds = Holds::default();
        holds.push(held(1, 50.0, 0.0, 5));
        holds.push(held(2, 150.0, 0.3, 5));
        holds.retain_active(0.45, 0.5, 0.2, std::iter::empty());
        assert_eq!(holds.iter().count(), 2);
        holds.retain_active(0.55, 0.5, 0.2, std::iter::empty());
        assert_eq!(holds.iter().map(|h| h.id).collect::<Vec<_>>(), vec![2]);
        holds.retain_active(0.3, 0.0, 0.2, std::iter::empty());
        assert_eq!(holds.iter().count(), 0, "hold 0 keeps nothing, even in the frame of deletion");
    }

    #[test]
    fn the_number_of_held_boxes_is_capped() {
        let mut holds = Holds::default();
        for id in 0..MAX_HELD_BOXES as u64 + 10 {
            holds.push(held(id, 50.0, 0.0, 0));
        }
        assert_eq!(holds.iter().count(), MAX_HELD_BOXES);
        assert_eq!(holds.iter().next().map(|h| h.id), Some(10), "the oldest went first");
    }

    #[test]
    fn a_held_box_moves_on_at_its_velocity() {
        let h = HeldBox { velocity_px_per_s: (70.0, -10.0), ..held(1, 50.0, 2.0, 5) };
        assert_eq!(h.box_at(2.0), h.bbox);
        let later = h.box_at(2.5);
        assert!((later.x - 85.0).abs() < 1e-4 && (later.y - 45.0).abs() < 1e-4);
        assert_eq!((later.w, later.h), (h.bbox.w, h.bbox.h));
    }

    #[test]
    fn only_a_newer_overlapping_filter_releases_a_box() {
        let mut holds = Holds::default();
        holds.push(held(1, 50.0, 0.0, 5));
        let old = [(3u64, MarkerBox::new(55.0, 50.0, 40.0, 20.0))];
        holds.retain_active(0.1, 0.5, 0.2, old.iter().map(|(i, b)| (*i, b)));
        assert_eq!(holds.iter().count(), 1, "an older filter does not release it");
        let far = [(6u64, MarkerBox::new(300.0, 50.0, 40.0, 20.0))];
        holds.retain_active(0.1, 0.5, 0.2, far.iter().map(|(i, b)| (*i, b)));
        assert_eq!(holds.iter().count(), 1, "a newer filter elsewhere does not release it");
        let mut sizes = SizeMemory::default();
        sizes.record(0.0, &MarkerBox::new(50.0, 50.0, 64.0, 28.0), 3.0);
        holds.boxes[0].sizes = sizes.clone();
        let found = [(4u64, MarkerBox::new(300.0, 50.0, 40.0, 20.0)), (5u64, MarkerBox::new(58.0, 52.0, 40.0, 20.0))];
        let handovers = holds.retain_active(0.1, 0.5, 0.2, found.iter().map(|(i, b)| (*i, b)));
        assert_eq!(holds.iter().count(), 0);
        assert_eq!(handovers, vec![(5, sizes)], "the filter that found the marker takes its sizes");
    }
}
