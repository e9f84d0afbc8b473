//! Summed-area table of the η map, so the observation model (paper 9.2.3,
//! eqs. 16-17) costs O(1) per particle whatever the box size.
//!
//! # Entry type: the narrowest exact one
//!
//! Entries are whole numbers. The largest is the sum of the whole map, at
//! most `width · height · 255`. Up to [`MAX_U32_PX`] pixels (16.8 million,
//! e.g. 4096x4096, so every frame the tracker sees at the working
//! resolution) that fits in `u32`, and the table is stored in `u32`: half
//! the bytes of `f64`, so the table of a 640x480 frame (1.2 MB) and of the
//! usual 320x240 working size (0.3 MB) stay in the core's cache while 2000
//! particles read it at random (the per-particle observation is dominated
//! by those loads). Larger frames, up to the codec's maximum of
//! 8192x8192 (≈ 1.7e10), use `u64`. Each row is accumulated in `u64`
//! either way. The lookups convert entries to `f64`, which holds every
//! integer below `2^53` exactly, so every sum and difference is exact.
//!
//! # Real-valued boxes
//!
//! η is constant over each pixel square `[u, u+1) x [v, v+1)`. Then the
//! integral of η over `[0, x] x [0, y]` is bilinear inside each pixel cell,
//! so bilinear interpolation of the table at real coordinates gives the
//! *exact* integral over a box with fractional edges. A box's score is thus
//! continuous in its state, and a tight box scores 1 at sub-pixel positions.
//! Outside the frame η counts as 0 (coordinates are clamped to the frame).

use crate::vision::EtaMap;

/// The most pixels whose table fits in `u32`: `255 · px < 2^32`.
pub const MAX_U32_PX: u64 = (u32::MAX / 255) as u64;

/// Table entries, in the narrowest type that holds the frame's total.
#[derive(Debug, Clone)]
enum Sums {
    Narrow(Vec<u32>),
    Wide(Vec<u64>),
}

impl Default for Sums {
    fn default() -> Self {
        Sums::Narrow(Vec::new())
    }
}

/// An entry type of the table: a whole number, exact as `f64`.
trait Entry: Copy + Default {
    fn from_u64(v: u64) -> Self;
    fn to_f64(self) -> f64;
    fn to_u64(self) -> u64;
}

impl Entry for u32 {
    fn from_u64(v: u64) -> Self {
        // Only tables of at most MAX_U32_PX pixels are Narrow: v < 2^32.
        v as u32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn to_u64(self) -> u64 {
        u64::from(self)
    }
}

impl Entry for u64 {
    fn from_u64(v: u64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        // Below 2^53 (see the module docs): exact.
        self as f64
    }
    fn to_u64(self) -> u64 {
        self
    }
}

/// Summed-area table of an [`EtaMap`], in quantized units (η · 255).
#[derive(Debug, Clone, Default)]
pub struct IntegralImage {
    width: u32,
    height: u32,
    /// `(width + 1) * (height + 1)` entries; entry `(u, v)` is the sum of the
    /// pixels in columns `0..u` and rows `0..v` (a whole number, exact).
    sums: Sums,
}

impl IntegralImage {
    /// An empty table (0 x 0); fill it with [`IntegralImage::rebuild`].
    pub fn new() -> Self {
        Self::default()
    }

    /// The table of `eta`.
    pub fn from_eta(eta: &EtaMap) -> Self {
        let mut table = Self::new();
        table.rebuild(eta);
        table
    }

    /// Recomputes the table for `eta`, reusing the buffer (no allocation
    /// while the frame size stays the same).
    pub fn rebuild(&mut self, eta: &EtaMap) {
        self.width = eta.width();
        self.height = eta.height();
        let px = u64::from(eta.width()) * u64::from(eta.height());
        if px <= MAX_U32_PX {
            if !matches!(self.sums, Sums::Narrow(_)) {
                self.sums = Sums::Narrow(Vec::new());
            }
        } else if !matches!(self.sums, Sums::Wide(_)) {
            self.sums = Sums::Wide(Vec::new());
        }
        match &mut self.sums {
            Sums::Narrow(sums) => fill(sums, eta),
            Sums::Wide(sums) => fill(sums, eta),
        }
    }

    /// True when the entries are stored in `u32`.
    #[cfg(test)]
    fn is_narrow(&self) -> bool {
        matches!(self.sums, Sums::Narrow(_))
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Sum of the quantized values of the pixels in columns `x0..x1` and rows
    /// `y0..y1` (exclusive ends), clipped to the frame; 0 when empty.
    pub fn rect_sum(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> u64 {
        let (x0, x1) = (x0.min(self.width) as usize, x1.min(self.width) as usize);
        let (y0, y1) = (y0.min(self.height) as usize, y1.min(self.height) as usize);
        if x0 >= x1 || y0 >= y1 {
            return 0;
        }
        let stride = self.width as usize + 1;
        match &self.sums {
            Sums::Narrow(s) => rect(s, stride, x0, y0, x1, y1),
            Sums::Wide(s) => rect(s, stride, x0, y0, x1, y1),
        }
    }

    /// Integral of the quantized values over the real box
    /// `[left, right] x [top, bottom]`, counting area outside the frame as 0.
    /// Exact up to `f64` rounding (see the module docs). 0 for an empty or
    /// non-finite box.
    #[inline]
    pub fn box_sum(&self, left: f32, top: f32, right: f32, bottom: f32) -> f64 {
        if self.width == 0 || self.height == 0 || !(left < right && top < bottom) {
            return 0.0;
        }
        let corners = Corners {
            x0: Cell::new(left, self.width),
            x1: Cell::new(right, self.width),
            y0: Cell::new(top, self.height),
            y1: Cell::new(bottom, self.height),
            stride: self.width as usize + 1,
        };
        match &self.sums {
            Sums::Narrow(s) => corners.integral(s),
            Sums::Wide(s) => corners.integral(s),
        }
    }
}

/// Fills `sums` with the table of `eta`, reusing its allocation.
fn fill<T: Entry>(sums: &mut Vec<T>, eta: &EtaMap) {
    let (w, h) = (eta.width() as usize, eta.height() as usize);
    let stride = w + 1;
    // Every entry but the zero border (row 0 and column 0) is written
    // below, so a table of the same size is not cleared first: only its
    // border is, which saves a 0.3 MB memset per 320x240 frame.
    sums.resize(stride * (h + 1), T::default());
    sums[..stride].fill(T::default());
    for v in 1..=h {
        sums[v * stride] = T::default();
    }
    if w == 0 {
        return;
    }
    for (v, row) in eta.as_raw().chunks_exact(w).enumerate() {
        let (done, rest) = sums.split_at_mut((v + 1) * stride);
        let above = &done[v * stride..];
        let current = &mut rest[..stride];
        let mut running = 0u64;
        for ((out, &up), &q) in current[1..].iter_mut().zip(&above[1..]).zip(row) {
            running += u64::from(q);
            *out = T::from_u64(up.to_u64() + running);
        }
    }
}

/// Whole-pixel rectangle sum; the corners are inside the table.
fn rect<T: Entry>(s: &[T], stride: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> u64 {
    let at = |u: usize, v: usize| s[v * stride + u].to_u64();
    at(x1, y1) + at(x0, y0) - at(x0, y1) - at(x1, y0)
}

/// The four edges of a real box, as grid cells.
struct Corners {
    x0: Cell,
    x1: Cell,
    y0: Cell,
    y1: Cell,
    stride: usize,
}

impl Corners {
    #[inline(always)]
    fn integral<T: Entry>(&self, s: &[T]) -> f64 {
        self.at(s, self.x1, self.y1) + self.at(s, self.x0, self.y0)
            - self.at(s, self.x0, self.y1)
            - self.at(s, self.x1, self.y0)
    }

    /// The table at a real point, bilinear between the four grid corners.
    #[inline(always)]
    fn at<T: Entry>(&self, s: &[T], cx: Cell, cy: Cell) -> f64 {
        let stride = self.stride;
        let above = &s[cy.index * stride..][..2 * stride];
        let (s00, s10) = (above[cx.index].to_f64(), above[cx.index + 1].to_f64());
        let (s01, s11) = (above[stride + cx.index].to_f64(), above[stride + cx.index + 1].to_f64());
        let top = s00 + cx.frac * (s10 - s00);
        let bottom = s01 + cx.frac * (s11 - s01);
        top + cy.frac * (bottom - top)
    }
}

/// A real coordinate split into a grid cell index and the fraction into it.
#[derive(Debug, Clone, Copy)]
struct Cell {
    /// `0..n`, so `index + 1 <= n` is a valid corner.
    index: usize,
    /// `0..=1`.
    frac: f64,
}

impl Cell {
    /// Clamps `coord` to `[0, n]` (zero padding outside the frame); `n > 0`
    /// and below 2^24, so `n` and every clamped coordinate are exact in `f32`
    /// (frames are at most 8192 px a side). The split stays in `f32` and
    /// `u32`: a cast of `f64` to `usize` costs a dozen instructions without
    /// AVX-512, and eight of them per particle were a third of the
    /// observation's time.
    #[inline(always)]
    fn new(coord: f32, n: u32) -> Self {
        // NaN fails the comparison and becomes 0, as does anything left of the frame.
        let c = if coord >= 0.0 { coord.min(n as f32) } else { 0.0 };
        // c >= 0, so truncation is floor (and cheaper than a floor call).
        let index = (c as u32).min(n - 1);
        Self { index: index as usize, frac: f64::from(c) - f64::from(index) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_rect(eta: &EtaMap, x0: u32, y0: u32, x1: u32, y1: u32) -> u64 {
        let mut s = 0;
        for v in y0..y1.min(eta.height()) {
            for u in x0..x1.min(eta.width()) {
                s += u64::from(eta.get(u, v));
            }
        }
        s
    }

    fn pseudo_random_map(w: u32, h: u32) -> EtaMap {
        EtaMap::from_fn(w, h, |u, v| ((u * 37 + v * 91 + u * v * 13) % 256) as u8)
    }

    #[test]
    fn rect_sums_match_brute_force_including_clipping() {
        let eta = pseudo_random_map(23, 17);
        let table = IntegralImage::from_eta(&eta);
        for &(x0, y0, x1, y1) in &[(0, 0, 23, 17), (3, 4, 9, 12), (20, 10, 40, 30), (5, 5, 5, 9), (30, 0, 40, 5)] {
            assert_eq!(table.rect_sum(x0, y0, x1, y1), brute_rect(&eta, x0, y0, x1, y1), "{x0},{y0},{x1},{y1}");
        }
    }

    #[test]
    fn box_sum_is_exact_on_whole_pixels_and_area_weighted_on_fractions() {
        let eta = pseudo_random_map(31, 19);
        let table = IntegralImage::from_eta(&eta);
        assert_eq!(table.box_sum(2.0, 3.0, 11.0, 15.0), table.rect_sum(2, 3, 11, 15) as f64);
        // Half of pixel (4, 6), horizontally.
        let half = table.box_sum(4.0, 6.0, 4.5, 7.0);
        assert!((half - f64::from(eta.get(4, 6)) / 2.0).abs() < 1e-6);
        // A quarter of each of four pixels around the corner (10, 10).
        let quad = table.box_sum(9.5, 9.5, 10.5, 10.5);
        let expect = [(9, 9), (10, 9), (9, 10), (10, 10)].iter().map(|&(u, v)| f64::from(eta.get(u, v))).sum::<f64>();
        assert!((quad - expect / 4.0).abs() < 1e-6);
    }

    #[test]
    fn outside_the_frame_counts_as_zero() {
        let eta = EtaMap::filled(10, 10, 255);
        let table = IntegralImage::from_eta(&eta);
        assert!((table.box_sum(-5.0, -5.0, 5.0, 5.0) - 25.0 * 255.0).abs() < 1e-6);
        assert!((table.box_sum(8.5, 0.0, 20.0, 10.0) - 15.0 * 255.0).abs() < 1e-6);
        assert_eq!(table.box_sum(11.0, 0.0, 20.0, 10.0), 0.0);
        assert_eq!(table.box_sum(f32::NAN, 0.0, 5.0, 5.0), 0.0);
        assert_eq!(table.box_sum(3.0, 3.0, 3.0, 5.0), 0.0);
        assert!((table.box_sum(-1e30, -1e30, 1e30, 1e30) - 100.0 * 255.0).abs() < 1e-6);
    }

    #[test]
    fn rebuild_reuses_and_handles_size_changes() {
        let mut table = IntegralImage::from_eta(&EtaMap::filled(8, 6, 1));
        assert_eq!(table.rect_sum(0, 0, 8, 6), 48);
        table.rebuild(&EtaMap::filled(3, 2, 200));
        assert_eq!((table.width(), table.height()), (3, 2));
        assert_eq!(table.rect_sum(0, 0, 100, 100), 1200);
        table.rebuild(&EtaMap::filled(0, 0, 0));
        assert_eq!(table.box_sum(0.0, 0.0, 1.0, 1.0), 0.0);
    }

    /// The buffer is not cleared between frames: a table rebuilt over a
    /// larger one, and over one of the same length but another shape, must
    /// still hold zeros on its border and nothing stale inside.
    #[test]
    fn a_reused_table_answers_like_a_fresh_one() {
        let mut table = IntegralImage::from_eta(&EtaMap::filled(30, 20, 255));
        for (w, h) in [(20, 30), (12, 7), (7, 12), (30, 20)] {
            let eta = pseudo_random_map(w, h);
            table.rebuild(&eta);
            let fresh = IntegralImage::from_eta(&eta);
            for (x0, y0, x1, y1) in [(0, 0, w, h), (0, 0, 1, 1), (0, 2, 3, 5), (2, 0, 5, 3), (1, 1, w, h)] {
                assert_eq!(
                    table.rect_sum(x0, y0, x1, y1),
                    brute_rect(&eta, x0, y0, x1, y1),
                    "{w}x{h}: {x0},{y0},{x1},{y1}"
                );
            }
            assert_eq!(table.box_sum(0.0, 0.0, 2.5, 1.5).to_bits(), fresh.box_sum(0.0, 0.0, 2.5, 1.5).to_bits());
        }
    }

    /// The worst case of the overflow argument, without allocating 8192².
    #[test]
    fn max_frame_total_fits_in_f64_exactly() {
        let total = 8192u64 * 8192 * 255;
        assert!(total < (1u64 << 53));
        assert_eq!(total as f64 as u64, total);
        assert!(MAX_U32_PX * 255 <= u64::from(u32::MAX));
        assert!((MAX_U32_PX + 1) * 255 > u64::from(u32::MAX));
    }

    /// A map just past the u32 limit is stored wide and answers like a
    /// narrow one on the same pixels; a full 255 map at the limit does not
    /// wrap.
    #[test]
    fn the_entry_type_follows_the_frame_size_and_both_are_exact() {
        // 4104 x 4092 = 16 793 568 px <= MAX_U32_PX (16 843 009).
        let at_limit = IntegralImage::from_eta(&EtaMap::filled(4104, 4092, 255));
        assert!(at_limit.is_narrow());
        assert_eq!(at_limit.rect_sum(0, 0, 4104, 4092), 4104 * 4092 * 255);
        assert!((at_limit.box_sum(-1.0, -1.0, 5000.0, 5000.0) - (4104.0 * 4092.0 * 255.0)).abs() < 1e-3);
        // 4200 x 4020 = 16 884 000 px > MAX_U32_PX.
        let past = IntegralImage::from_eta(&EtaMap::filled(4200, 4020, 255));
        assert!(!past.is_narrow());
        assert_eq!(past.rect_sum(0, 0, 4200, 4020), 4200 * 4020 * 255);
        let half = past.box_sum(0.5, 0.0, 4200.0, 4020.0);
        assert!((half - (4199.5 * 4020.0 * 255.0)).abs() < 1e-3);
        // The same small map read narrow and wide gives the same sums.
        let eta = pseudo_random_map(40, 30);
        let narrow = IntegralImage::from_eta(&eta);
        let mut wide = IntegralImage { sums: Sums::Wide(Vec::new()), ..IntegralImage::new() };
        wide.width = eta.width();
        wide.height = eta.height();
        if let Sums::Wide(s) = &mut wide.sums {
            fill(s, &eta);
        }
        for b in [(0.0, 0.0, 40.0, 30.0), (3.25, 4.5, 17.75, 29.0), (-3.0, 10.0, 12.5, 11.5)] {
            assert_eq!(narrow.box_sum(b.0, b.1, b.2, b.3), wide.box_sum(b.0, b.1, b.2, b.3), "{b:?}");
        }
        // Back to narrow when the frame shrinks again.
        let mut table = past;
        table.rebuild(&eta);
        assert!(table.is_narrow());
        assert_eq!(table.rect_sum(0, 0, 40, 30), narrow.rect_sum(0, 0, 40, 30));
    }
}
