//! Keeping a marker's size through partial occlusion (paper Figs. 6-7),
//! an extension beyond the paper.
//!
//! The observation model (9.2.3) rewards a box that holds marker pixels
//! and nothing else, so when a pole, a person in front or the frame edge
//! hides part of a marker, the filter's best box shrinks to the visible
//! part, and the face ellipse mapped from it (sections 4-5) shrinks and
//! shifts with it, uncovering the face the paper's Figs. 6-7 show covered.
//! A marker does not change size that fast, so each filter remembers the
//! widths and heights its box had over the last
//! [`crate::params::TrackerParams::size_memory_ms`]; the remembered size is
//! their [`SIZE_QUANTILE`] quantile (a single frame where two markers merged
//! into one box does not count). When the box is smaller than that by more
//! than the filter's own size noise ([`SIZE_TOLERANCE`]), the output box is
//! the visible box grown back: which side is hidden is unknown, so it grows
//! by the missing amount *on both sides*, and the cover holds whichever
//! side the marker lost; the uncertainty only ever grows it. A box as large
//! as remembered, or nearly, is unchanged.
//!
//! The memory belongs to the marker, not to one filter. When a filter is
//! deleted (it died, or a filter on the same marker was older) while
//! another filter follows the same marker, or a newer filter takes over its
//! held box, the survivor [absorbs](SizeMemory::absorb) its remembered
//! size: a floor under its own, for as long as the deleted filter would
//! have kept it. Without that, a marker walking behind a pillar is
//! followed by a filter born on the part that comes out first, which never
//! saw the whole marker: once the first filter's hold runs out, its cover
//! is the visible part only. A floor, not a merge of the samples: many
//! small sizes of a filter that only saw part of the marker must not pull
//! down the quantile of one that saw it whole.

use crate::geometry::MarkerBox;
use std::collections::VecDeque;

/// Cap on the remembered sizes per filter (a window of 10 s at 25 fps).
pub const MAX_SIZE_SAMPLES: usize = 256;
/// The remembered size is this quantile of the recent sizes.
pub const SIZE_QUANTILE: f32 = 0.9;
/// A box within this fraction of the remembered size is not grown: the
/// best particle's size wanders by about this much from frame to frame on
/// an unoccluded marker (synthetic sequences, 2000 particles).
pub const SIZE_TOLERANCE: f32 = 0.15;

/// Cap on the sizes one memory keeps from deleted filters; past it the
/// one that expires first goes. Only a marker whose filters die every
/// frame comes near it.
pub const MAX_INHERITED_SIZES: usize = 16;

/// The recent sizes of one filter's box.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SizeMemory {
    /// `(clock seconds, width px, height px)`, oldest first.
    samples: VecDeque<(f64, f32, f32)>,
    /// Sizes absorbed from deleted filters on the same marker, at most
    /// [`MAX_INHERITED_SIZES`]: `(clock seconds until which it counts,
    /// width px, height px)`.
    inherited: Vec<(f64, f32, f32)>,
}

impl SizeMemory {
    /// Records `b`'s size at `now_s` and forgets sizes older than `window_s`.
    pub fn record(&mut self, now_s: f64, b: &MarkerBox, window_s: f64) {
        if b.w.is_finite() && b.h.is_finite() && b.w > 0.0 && b.h > 0.0 {
            self.samples.push_back((now_s, b.w, b.h));
        }
        while self.samples.len() > MAX_SIZE_SAMPLES || self.samples.front().is_some_and(|s| now_s - s.0 > window_s) {
            self.samples.pop_front();
        }
        self.inherited.retain(|&(until_s, _, _)| now_s <= until_s);
    }

    /// The remembered width and height: the [`SIZE_QUANTILE`] quantile of
    /// each over the window, and at least every size absorbed from a
    /// deleted filter while that counts.
    pub fn remembered(&self) -> Option<(f32, f32)> {
        let own = self.own();
        let floors = self.inherited.iter().map(|&(_, w, h)| (w, h));
        own.into_iter().chain(floors).reduce(|a, b| (a.0.max(b.0), a.1.max(b.1)))
    }

    /// The quantile of this filter's own sizes.
    fn own(&self) -> Option<(f32, f32)> {
        if self.samples.is_empty() {
            return None;
        }
        // On the stack: `record` keeps at most MAX_SIZE_SAMPLES samples.
        // The element a sort would put at the quantile's index is the one
        // `select_nth_unstable_by` puts there, without sorting the rest.
        let quantile = |side: fn(&(f64, f32, f32)) -> f32| {
            let mut values = [0.0f32; MAX_SIZE_SAMPLES];
            let n = self.samples.len().min(MAX_SIZE_SAMPLES);
            values.iter_mut().zip(&self.samples).for_each(|(v, s)| *v = side(s));
            let index = ((n - 1) as f32 * SIZE_QUANTILE).round() as usize;
            *values[..n].select_nth_unstable_by(index, f32::total_cmp).1
        };
        Some((quantile(|s| s.1), quantile(|s| s.2)))
    }

    /// Takes `other`'s sizes (a deleted filter's, on the same marker) as
    /// floors under this memory's: the quantile of its own sizes until
    /// `window_s` after the newest of them, when `other` would have begun to
    /// forget it, and each size `other` had absorbed until its own time.
    /// Below [`MAX_INHERITED_SIZES`] it only ever raises the remembered
    /// size, and absorbing the same memory twice changes nothing. An
    /// expired floor goes at the next [`SizeMemory::record`], so a held
    /// box's memory passed on late can over-cover for one frame, never
    /// under-cover.
    pub fn absorb(&mut self, other: &SizeMemory, window_s: f64) {
        let own = other.own().zip(other.samples.back()).map(|((w, h), newest)| (newest.0 + window_s, w, h));
        for floor in own.into_iter().chain(other.inherited.iter().copied()) {
            if !self.inherited.contains(&floor) {
                self.inherited.push(floor);
            }
        }
        while self.inherited.len() > MAX_INHERITED_SIZES {
            let first = self.inherited.iter().enumerate().min_by(|a, b| a.1.0.total_cmp(&b.1.0)).map(|(i, _)| i);
            if let Some(i) = first {
                self.inherited.swap_remove(i);
            }
        }
    }

    /// `b` grown on both sides of each axis by what it lacks of the
    /// remembered size (width `2·w_mem − w` when `w < (1 − tolerance)·w_mem`),
    /// same center.
    pub fn cover(&self, b: &MarkerBox) -> MarkerBox {
        let Some((w_mem, h_mem)) = self.remembered() else { return *b };
        let grow = |now: f32, mem: f32| if now < (1.0 - SIZE_TOLERANCE) * mem { 2.0 * mem - now } else { now };
        MarkerBox { w: grow(b.w, w_mem), h: grow(b.h, h_mem), ..*b }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shrunken_box_grows_back_on_both_sides_and_memory_expires() {
        let mut m = SizeMemory::default();
        assert_eq!(m.cover(&MarkerBox::new(10.0, 10.0, 4.0, 2.0)), MarkerBox::new(10.0, 10.0, 4.0, 2.0));
        for k in 0..8 {
            m.record(k as f64 * 0.1, &MarkerBox::new(100.0, 100.0, 64.0, 28.0), 1.5);
        }
        m.record(0.8, &MarkerBox::new(100.0, 100.0, 60.0, 30.0), 1.5);
        // One frame with a merged, doubled box does not count.
        m.record(0.9, &MarkerBox::new(100.0, 100.0, 128.0, 28.0), 1.5);
        assert_eq!(m.remembered(), Some((64.0, 28.0)));
        // Half the width hidden: 32 visible, the cover spans 96 around the visible center.
        let seen = MarkerBox::new(84.0, 100.0, 32.0, 28.0);
        m.record(1.0, &seen, 1.5);
        let c = m.cover(&seen);
        assert_eq!((c.x, c.y, c.w, c.h), (84.0, 100.0, 96.0, 28.0));
        assert!(c.left() <= 68.0 && c.right() >= 132.0, "covers the hat whichever side is hidden: {c:?}");
        // Never shrinks, and noise-sized changes are left alone.
        let big = MarkerBox::new(100.0, 100.0, 80.0, 40.0);
        assert_eq!(m.cover(&big), big);
        let near = MarkerBox::new(100.0, 100.0, 58.0, 26.0);
        assert_eq!(m.cover(&near), near);
        // After the window only recent sizes count.
        m.record(2.6, &seen, 1.5);
        assert_eq!(m.remembered(), Some((32.0, 28.0)));
        // Bad boxes are not remembered.
        m.record(2.7, &MarkerBox::new(0.0, 0.0, f32::NAN, 1.0), 1.5);
        assert_eq!(m.remembered(), Some((32.0, 28.0)));
    }

    /// A 28 px high hat `w` px wide.
    fn hat(w: f32) -> MarkerBox {
        MarkerBox::new(100.0, 100.0, w, 28.0)
    }

    /// A memory that recorded hats of these `(clock s, width px)`.
    fn memory_of(sizes: impl IntoIterator<Item = (f64, f32)>, window_s: f64) -> SizeMemory {
        let mut m = SizeMemory::default();
        for (t, w) in sizes {
            m.record(t, &hat(w), window_s);
        }
        m
    }

    #[test]
    fn an_absorbed_size_is_a_floor_until_the_deleted_filter_would_forget_it() {
        let window = 1.5;
        // The deleted filter saw the whole hat until 0.7 s, then less of it.
        let dead = memory_of((0..8).map(|k| (k as f64 * 0.1, 64.0)).chain([(0.8, 20.0)]), window);
        assert_eq!(dead.remembered(), Some((64.0, 28.0)));
        // The survivor was born on a part that came out from behind a pillar.
        let mut live = memory_of([(0.7, 10.0), (0.8, 16.0), (0.9, 24.0)], window);
        assert_eq!(live.remembered(), Some((24.0, 28.0)));
        live.absorb(&dead, window);
        assert_eq!(live.remembered(), Some((64.0, 28.0)));
        let c = live.cover(&hat(30.0));
        assert_eq!(c.w, 98.0, "the survivor's cover grows back to the hat");
        let once = live.clone();
        live.absorb(&dead, window);
        assert_eq!(live, once, "absorbing twice changes nothing");
        // Passed on again, it keeps its own expiry.
        let mut heir = SizeMemory::default();
        heir.absorb(&live, window);
        assert_eq!(heir.remembered(), Some((64.0, 28.0)));
        // Until 0.8 + 1.5 s it counts; then only the survivor's own sizes do.
        live.record(2.3, &hat(40.0), window);
        assert_eq!(live.remembered(), Some((64.0, 28.0)));
        live.record(2.4, &hat(40.0), window);
        assert_eq!(live.remembered(), Some((40.0, 28.0)));
        heir.record(2.4, &hat(30.0), window);
        assert_eq!(heir.remembered(), Some((30.0, 28.0)), "the hat's size ran out at 2.3 s for the heir too");
        // Nothing to pass on is nothing.
        let mut empty = SizeMemory::default();
        live.absorb(&empty, window);
        assert_eq!(live.remembered(), Some((40.0, 28.0)));
        empty.absorb(&SizeMemory::default(), window);
        assert_eq!(empty.remembered(), None);
    }

    /// A filter that saw the whole marker keeps its size when it absorbs
    /// one that saw many frames of a part: the floor never lowers it.
    #[test]
    fn absorbing_a_smaller_marker_part_never_shrinks_the_memory() {
        let window = 3.0;
        let part = memory_of((0..30).map(|k| (k as f64 * 0.1, 20.0)), window);
        let mut whole = memory_of((27..30).map(|k| (k as f64 * 0.1, 64.0)), window);
        whole.absorb(&part, window);
        assert_eq!(whole.remembered(), Some((64.0, 28.0)));
        assert_eq!(whole.cover(&hat(30.0)).w, 98.0);
    }

    #[test]
    fn memory_is_capped() {
        let mut m = SizeMemory::default();
        for k in 0..(MAX_SIZE_SAMPLES + 50) {
            m.record(k as f64 * 1e-3, &MarkerBox::new(0.0, 0.0, 1.0 + k as f32, 1.0), 1e9);
        }
        assert_eq!(m.samples.len(), MAX_SIZE_SAMPLES);
        let mut heir = SizeMemory::default();
        for k in 0..(MAX_INHERITED_SIZES + 5) {
            let mut dead = SizeMemory::default();
            dead.record(k as f64, &MarkerBox::new(0.0, 0.0, 10.0 + k as f32, 1.0), 1.0);
            heir.absorb(&dead, 1.0);
        }
        assert_eq!(heir.inherited.len(), MAX_INHERITED_SIZES);
        assert!(heir.inherited.iter().all(|f| f.0 >= 6.0), "the first to expire went: {:?}", heir.inherited);
    }
}
