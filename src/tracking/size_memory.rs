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
//! held box, the survivor [absorbs](SizeMemory::absorb) its sizes. Without
//! that, a marker walking behind a pillar is followed by a filter born on
//! the part that comes out first, which never saw the whole marker: once
//! the first filter's hold runs out, its cover is the visible part only.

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

/// The recent sizes of one filter's box.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SizeMemory {
    /// `(clock seconds, width px, height px)`, oldest first.
    samples: VecDeque<(f64, f32, f32)>,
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
    }

    /// The remembered width and height: the [`SIZE_QUANTILE`] quantile of
    /// each over the window.
    pub fn remembered(&self) -> Option<(f32, f32)> {
        if self.samples.is_empty() {
            return None;
        }
        let quantile = |mut v: Vec<f32>| {
            v.sort_by(f32::total_cmp);
            v[((v.len() - 1) as f32 * SIZE_QUANTILE).round() as usize]
        };
        Some((
            quantile(self.samples.iter().map(|s| s.1).collect()),
            quantile(self.samples.iter().map(|s| s.2).collect()),
        ))
    }

    /// Takes in `other`'s sizes (a deleted filter's, on the same marker),
    /// keeping time order; samples both hold are kept once, so absorbing
    /// the same memory twice changes nothing. They expire as they would
    /// have in `other`.
    pub fn absorb(&mut self, other: &SizeMemory) {
        if other.samples.is_empty() {
            return;
        }
        let mine = std::mem::take(&mut self.samples);
        let (mut a, mut b) = (mine.into_iter().peekable(), other.samples.iter().copied().peekable());
        loop {
            let next = match (a.peek(), b.peek()) {
                (Some(x), Some(y)) if x == y => {
                    b.next();
                    a.next()
                }
                (Some(x), Some(y)) if x.0 <= y.0 => a.next(),
                (Some(_), Some(_)) | (None, Some(_)) => b.next(),
                (Some(_), None) => a.next(),
                (None, None) => break,
            };
            self.samples.extend(next);
        }
        while self.samples.len() > MAX_SIZE_SAMPLES {
            self.samples.pop_front();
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

    #[test]
    fn an_absorbed_memory_counts_and_expires_with_its_own_times() {
        let (window, hat) = (1.5, |w: f32| MarkerBox::new(100.0, 100.0, w, 28.0));
        // The deleted filter saw the whole hat until 0.7 s, then less of it.
        let mut dead = SizeMemory::default();
        for k in 0..8 {
            dead.record(k as f64 * 0.1, &hat(64.0), window);
        }
        dead.record(0.8, &hat(20.0), window);
        // The survivor was born on a part that came out from behind a pillar.
        let mut live = SizeMemory::default();
        for (t, w) in [(0.7, 10.0), (0.8, 16.0), (0.9, 24.0)] {
            live.record(t, &hat(w), window);
        }
        assert_eq!(live.remembered(), Some((24.0, 28.0)));
        live.absorb(&dead);
        assert_eq!(live.remembered(), Some((64.0, 28.0)));
        let c = live.cover(&hat(30.0));
        assert_eq!(c.w, 98.0, "the survivor's cover grows back to the hat");
        // In time order, and absorbing twice changes nothing.
        let times: Vec<f64> = live.samples.iter().map(|s| s.0).collect();
        assert!(times.windows(2).all(|p| p[0] <= p[1]), "{times:?}");
        let once = live.clone();
        live.absorb(&dead);
        assert_eq!(live, once);
        // The absorbed sizes leave when they are older than the window.
        live.record(2.3, &hat(40.0), window);
        assert_eq!(live.remembered(), Some((40.0, 28.0)));
        // An empty memory absorbs and is absorbed as nothing.
        let mut empty = SizeMemory::default();
        live.absorb(&empty);
        assert_eq!(live.remembered(), Some((40.0, 28.0)));
        empty.absorb(&SizeMemory::default());
        assert_eq!(empty.remembered(), None);
    }

    #[test]
    fn memory_is_capped() {
        let mut m = SizeMemory::default();
        for k in 0..(MAX_SIZE_SAMPLES + 50) {
            m.record(k as f64 * 1e-3, &MarkerBox::new(0.0, 0.0, 1.0 + k as f32, 1.0), 1e9);
        }
        assert_eq!(m.samples.len(), MAX_SIZE_SAMPLES);
    }
}
