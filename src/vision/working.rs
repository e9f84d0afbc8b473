//! The working resolution: detection and tracking on a smaller copy of the
//! frame, an extension beyond the paper (whose camera sent 640x480).
//!
//! The classifier sees *blurred* colors (σ_l, paper 7.2), and σ_l scales
//! with the frame: 3.7 px at 640x480, 9.6 px at 1920x1080. A frame blurred
//! that much carries no detail finer than a few pixels, so detecting on a
//! copy shrunk by a whole factor `s` (the mean of every `s` x `s` block)
//! and blurred with σ_l / s gives nearly the same η map, one sample per
//! block, at 1/s² of the cost of the blur, the classification, the
//! components and the tracker's integral image. Every length and count of
//! [`crate::params`] is stated at 640x480 and scaled to the frame it runs
//! on, so the detector and tracker need no change: they run on the small
//! frame as on a camera of that size. (The block mean adds a variance of
//! `(s² − 1) / 12` full-size px² to the blur's σ_l², under 3% of it
//! within the limits below, so σ_l is not corrected for it.)
//!
//! **How small.** `s` is the largest whole factor, up to
//! [`crate::params::DetectorParams::max_downscale`], that keeps
//! * σ_l at the working size at least [`MIN_WORKING_SIGMA_PX`], so the
//!   blur, not the block mean, still sets what the classifier sees; and
//! * ζ₁ (the smallest marker, in pixels) at the working size at least
//!   [`MIN_WORKING_MARKER_PX`], so that a pixel count can still be
//!   compared with ζ₁ and a box still has sides of a few pixels.
//!
//! The first rule is what keeps the η map: detail finer than σ_l is gone
//! at either size. The second is only a floor, and a low one on purpose.
//! A marker near ζ₁ is smaller than the blur's footprint (ζ₁ is 37.5 px,
//! a 6x6 hat, for a model labelled with a small or cut-off hat, where
//! the blur is 3.7 px), so at full size too its component is the blur's
//! blob, not the hat's outline: ζ₂, ζ₃ and the fill test judge the same
//! round blob at either size. An earlier floor of 64 px kept every such
//! camera at full resolution, at every frame size (every model of the
//! evaluation suite, and the yellow real footage set's once upscaled to
//! a camera's size): their markers
//! were found *less* well there (fewer face pixels covered on the suite
//! and on the real footage sets upscaled to camera sizes;
//! docs/benchmarks.md), at up to nine times the detection cost.
//!
//! **Rounded outwards.** A marker box found at the working size is mapped
//! back to the frame as `s` times its edges, then grown by `s − 1` pixels on
//! every side: a block whose mean fell just below the threshold can still
//! hold up to `s − 1` columns (or rows) of marker pixels that a full-size
//! detection would have included. At `s = 1` the map is the identity.

use crate::codec::{Yuv420, ycbcr_row_to_rgb};
use crate::geometry::MarkerBox;
use crate::scratch;
use image::RgbImage;
use rayon::prelude::*;
use std::cell::RefCell;

/// A working row's luma, Cb and Cr sums, and its three planes' means
/// (from YCbCr planes).
type PlaneRows = (Vec<u16>, Vec<u16>, Vec<u16>, Vec<u8>);

thread_local! {
    static PLANE_ROWS: RefCell<PlaneRows> = RefCell::default();
    /// A working row's column sums (from RGB).
    static COLUMN_SUMS: RefCell<Vec<u16>> = RefCell::default();
}

/// The blur's σ at the working size must stay at least this, pixels.
pub const MIN_WORKING_SIGMA_PX: f32 = 1.5;
/// ζ₁ at the working size must stay at least this, pixels (a 3x3 blob;
/// see the module docs for why this is low).
pub const MIN_WORKING_MARKER_PX: f32 = 8.0;
/// Largest shrink factor `max_downscale` may allow.
pub const MAX_DOWNSCALE: u32 = 16;

/// The shrink factor for a frame whose blur σ is `sigma_px` and whose
/// smallest marker is `min_marker_px` pixels (both in the frame's own
/// pixels), at most `max_downscale` (at least 1).
pub fn working_factor(sigma_px: f32, min_marker_px: f32, max_downscale: u32) -> u32 {
    let mut s = max_downscale.clamp(1, MAX_DOWNSCALE);
    while s > 1 {
        let f = s as f32;
        if sigma_px / f >= MIN_WORKING_SIGMA_PX && min_marker_px / (f * f) >= MIN_WORKING_MARKER_PX {
            break;
        }
        s -= 1;
    }
    s
}

/// Size of a `width` x `height` frame shrunk by `factor`: every partial
/// block at the right and bottom edges is kept (as the mean of the pixels it
/// has), so no column or row of the frame goes unexamined.
pub fn working_size(width: u32, height: u32, factor: u32) -> (u32, u32) {
    let s = factor.max(1);
    (width.div_ceil(s), height.div_ceil(s))
}

/// A marker box at the working size mapped to the frame, rounded outwards
/// (see the module docs).
pub fn to_frame_box(b: &MarkerBox, factor: u32) -> MarkerBox {
    if factor <= 1 {
        return *b;
    }
    let s = factor as f32;
    let grow = 2.0 * (s - 1.0);
    MarkerBox::new(b.x * s, b.y * s, b.w * s + grow, b.h * s + grow)
}

/// Shrinks frames by a whole factor (each working pixel the mean of its
/// block, within one level); keeps its buffer across frames, so
/// the per-frame path allocates nothing while the frame size stays.
#[derive(Debug, Clone, Default)]
pub struct Shrinker {
    out: RgbImage,
}

impl Shrinker {
    pub fn new() -> Self {
        Self::default()
    }

    /// `src` shrunk by `factor` (the rounded mean of each block), or `src`
    /// itself when `factor` is 1. Rows run in parallel on the current rayon
    /// pool.
    pub fn shrink<'a>(&'a mut self, src: &'a RgbImage, factor: u32) -> &'a RgbImage {
        // The u16 block sums hold at most MAX_DOWNSCALE² bytes.
        let factor = factor.min(MAX_DOWNSCALE);
        if factor <= 1 {
            return src;
        }
        let (w, h) = working_size(src.width(), src.height(), factor);
        if self.out.dimensions() != (w, h) {
            self.out = RgbImage::new(w, h);
        }
        shrink_into(src, factor as usize, &mut self.out);
        &self.out
    }
}

impl Shrinker {
    /// The working frame of YCbCr planes (see [`crate::codec::Yuv420`]),
    /// without converting the full frame: each working pixel the color of
    /// its block's mean luma and mean chroma. The conversion to RGB is
    /// linear, so this is the block mean of the RGB decode that
    /// [`shrink`](Self::shrink) would take (up to rounding, and clamping of
    /// colors outside RGB's cube):
    ///
    /// * at factor 2 exactly so: the mean of libjpeg's upsampled chroma
    ///   over a 2x2 block is the chroma plane smoothed by `[1 6 1] / 8`
    ///   each way, which is what is computed;
    /// * at larger factors the chroma of each pixel is taken as its 2x2
    ///   block's sample (the upsampling's smoothing is a fraction of a
    ///   pixel at each block edge, under an eighth of the block's weight);
    /// * at factor 1 the frame is converted whole, upsampled as libjpeg does.
    pub fn shrink_yuv420(&mut self, planes: &Yuv420, factor: u32) -> &RgbImage {
        let factor = factor.min(MAX_DOWNSCALE);
        if factor <= 1 {
            planes.to_rgb_into(&mut self.out);
            return &self.out;
        }
        let (w, h) = working_size(planes.width(), planes.height(), factor);
        if self.out.dimensions() != (w, h) {
            self.out = RgbImage::new(w, h);
        }
        shrink_yuv420_into(planes, factor as usize, &mut self.out);
        &self.out
    }
}

/// The block means of `planes` into `dst` (already of the working size).
fn shrink_yuv420_into(planes: &Yuv420, s: usize, dst: &mut RgbImage) {
    let (width, height) = (planes.width() as usize, planes.height() as usize);
    let out_width = dst.width() as usize;
    if out_width == 0 || dst.height() == 0 {
        return;
    }
    let (ys, cs) = (planes.luma_stride(), planes.chroma_stride());
    let (y_plane, cb_plane, cr_plane) = planes.planes();
    let dst_raw: &mut [u8] = dst.as_mut();
    let ch = cb_plane.len() / cs;
    dst_raw.par_chunks_mut(out_width * 3).enumerate().for_each(|(oy, out)| {
        scratch::with(&PLANE_ROWS, |(col_y, col_cb, col_cr, means)| {
            let (col_y, col_cb) = (scratch::fit(col_y, width), scratch::fit(col_cb, cs));
            let (col_cr, means) = (scratch::fit(col_cr, cs), scratch::fit(means, 3 * cs));
            let rows = oy * s..((oy + 1) * s).min(height);
            let row_count = rows.len();
            if s == 2 {
                // The common case (640x480): a working pixel is the mean of
                // its (up to) four luma pixels and its chroma sample smoothed
                // by [1 6 1] / 8 both ways (see above). In passes the
                // compiler vectorizes: chroma down the rows, across them,
                // luma means, then the conversion.
                // A last block row of one pixel row (odd height) only has the
                // upper half's weights, 2:6 (from 3:1 over one row).
                let up = oy.saturating_sub(1);
                let down = if row_count == 2 { (oy + 1).min(ch - 1) } else { up };
                let (y_means, rest) = means.split_at_mut(cs);
                let (cb_means, cr_means) = rest.split_at_mut(cs);
                for (plane, sum, smooth) in
                    [(cb_plane, &mut *col_cb, &mut *cb_means), (cr_plane, &mut *col_cr, &mut *cr_means)]
                {
                    let row = |r: usize| &plane[r * cs..][..cs];
                    // Vertical sums are at most 8 * 255, horizontal ones 64 * 255: u16 holds both.
                    for (((v, &a), &b), &c) in sum.iter_mut().zip(row(up)).zip(row(oy)).zip(row(down)) {
                        *v = u16::from(a) + 6 * u16::from(b) + u16::from(c);
                    }
                    smooth_161(sum, width % 2 == 1, smooth);
                }
                let a = &y_plane[rows.start * ys..][..width];
                let b = &y_plane[(rows.end - 1) * ys..][..width];
                let whole = width / 2;
                // Two rows, or one row counted twice at an odd bottom edge.
                pair_means(a, b, &mut y_means[..whole]);
                if whole < out_width {
                    y_means[whole] = ((u16::from(a[width - 1]) + u16::from(b[width - 1]) + 1) >> 1) as u8;
                }
                ycbcr_row_to_rgb(y_means, cb_means, cr_means, out);
                return;
            }
            // Column sums over the block's rows (u16: at most 16 rows of 255),
            // the chroma counted once per luma row it belongs to.
            col_y.fill(0);
            col_cb.fill(0);
            col_cr.fill(0);
            for r in rows {
                col_y.iter_mut().zip(&y_plane[r * ys..][..width]).for_each(|(c, &v)| *c += u16::from(v));
                col_cb.iter_mut().zip(&cb_plane[r / 2 * cs..][..cs]).for_each(|(c, &v)| *c += u16::from(v));
                col_cr.iter_mut().zip(&cr_plane[r / 2 * cs..][..cs]).for_each(|(c, &v)| *c += u16::from(v));
            }
            // Then each block's columns, per plane, and the row's conversion.
            let (y_means, rest) = means.split_at_mut(cs);
            let (cb_means, cr_means) = rest.split_at_mut(cs);
            block_means(col_y, s, row_count, &mut y_means[..out_width]);
            // Chroma sums repeated per pixel (into the luma sums' buffer,
            // now used), so the blocks sum as the luma does.
            for (chroma, means) in [(&*col_cb, &mut *cb_means), (&*col_cr, &mut *cr_means)] {
                let pairs = col_y.len() / 2;
                for (pair, &v) in col_y.chunks_exact_mut(2).zip(chroma) {
                    pair[0] = v;
                    pair[1] = v;
                }
                if col_y.len() % 2 == 1 {
                    col_y[2 * pairs] = chroma[pairs];
                }
                block_means(col_y, s, row_count, &mut means[..out_width]);
            }
            ycbcr_row_to_rgb(y_means, cb_means, cr_means, out);
        })
    });
}

/// `out[j]`: the rounded mean of `a[2j]`, `a[2j + 1]`, `b[2j]` and
/// `b[2j + 1]`, for each `j` below `out.len()` (which both rows must
/// cover). In blocks of fixed-size arrays, which the compiler vectorizes;
/// a loop over pairs of a slice it does not (0.20 against 0.15 ms for a
/// 640x480 frame's working frame).
fn pair_means(a: &[u8], b: &[u8], out: &mut [u8]) {
    const PAIRS: usize = 8;
    let mean = |a0: u8, a1: u8, b0: u8, b1: u8| {
        ((u16::from(a0) + u16::from(a1) + u16::from(b0) + u16::from(b1) + 2) >> 2) as u8
    };
    let (a, b) = (&a[..2 * out.len()], &b[..2 * out.len()]);
    let done = out.len() / PAIRS * PAIRS;
    let mut blocks = out.chunks_exact_mut(PAIRS);
    for ((o, a), b) in (&mut blocks).zip(a.chunks_exact(2 * PAIRS)).zip(b.chunks_exact(2 * PAIRS)) {
        let o: &mut [u8; PAIRS] = o.try_into().expect("a whole block");
        let a: &[u8; 2 * PAIRS] = a.try_into().expect("a whole block");
        let b: &[u8; 2 * PAIRS] = b.try_into().expect("a whole block");
        for j in 0..PAIRS {
            o[j] = mean(a[2 * j], a[2 * j + 1], b[2 * j], b[2 * j + 1]);
        }
    }
    for (j, o) in blocks.into_remainder().iter_mut().enumerate() {
        let k = 2 * (done + j);
        *o = mean(a[k], a[k + 1], b[k], b[k + 1]);
    }
}

/// The means of the `s`-column blocks of a row of column sums over `rows`
/// rows (the last block partial when `s` does not divide the row).
fn block_means(columns: &[u16], s: usize, rows: usize, out: &mut [u8]) {
    let recip = reciprocal_q16(rows * s);
    let whole = columns.len() / s;
    let (blocks, rest) = columns.split_at(whole * s);
    // Fixed-size blocks for the common factors, which the compiler unrolls.
    fn means<const S: usize>(blocks: &[u16], recip: u32, out: &mut [u8]) {
        for (o, block) in out.iter_mut().zip(blocks.chunks_exact(S)) {
            let mut sum = 0u32;
            for &v in block {
                sum += u32::from(v);
            }
            *o = mean_byte(sum, recip);
        }
    }
    match s {
        3 => means::<3>(blocks, recip, out),
        4 => means::<4>(blocks, recip, out),
        5 => means::<5>(blocks, recip, out),
        _ => {
            for (o, block) in out.iter_mut().zip(blocks.chunks_exact(s)) {
                *o = mean_byte(block.iter().map(|&v| u32::from(v)).sum(), recip);
            }
        }
    }
    if let Some(o) = out.get_mut(whole).filter(|_| !rest.is_empty()) {
        *o = mean_byte(rest.iter().map(|&v| u32::from(v)).sum(), reciprocal_q16(rows * rest.len()));
    }
}

/// `sum` (vertical `[1 6 1]` sums of a chroma row) smoothed by `[1 6 1]`
/// across, divided by 64 and rounded, into `out`; the edges repeat their
/// sample, and a last column that covers one pixel (`odd_width`) weighs
/// its neighbour 2:6.
fn smooth_161(sum: &[u16], odd_width: bool, out: &mut [u8]) {
    let n = sum.len();
    let div = |h: u16| ((h + 32) >> 6) as u8;
    if n == 1 {
        out[0] = div(8 * sum[0]);
        return;
    }
    out[0] = div(7 * sum[0] + sum[1]);
    for (o, w) in out[1..n - 1].iter_mut().zip(sum.windows(3)) {
        *o = div(w[0] + 6 * w[1] + w[2]);
    }
    out[n - 1] = if odd_width { div(2 * sum[n - 2] + 6 * sum[n - 1]) } else { div(sum[n - 2] + 7 * sum[n - 1]) };
}

/// The block means of `src` into `dst` (already of the working size).
fn shrink_into(src: &RgbImage, s: usize, dst: &mut RgbImage) {
    let (width, height) = (src.width() as usize, src.height() as usize);
    let out_width = dst.width() as usize;
    if out_width == 0 || dst.height() == 0 {
        return;
    }
    let src_stride = width * 3;
    let src_raw: &[u8] = src.as_raw();
    let out_stride = out_width * 3;
    // Whole blocks per row; a last partial block (width not a multiple of s) is summed apart.
    let whole = width / s;
    let span = whole * s * 3;
    let dst_raw: &mut [u8] = dst.as_mut();
    dst_raw.par_chunks_mut(out_stride).enumerate().for_each(|(oy, out)| {
        scratch::with(&COLUMN_SUMS, |columns| {
            let columns = scratch::fit(columns, src_stride);
            let rows = oy * s..((oy + 1) * s).min(height);
            let row_count = rows.len();
            let row = |y: usize| &src_raw[y * src_stride..(y + 1) * src_stride];
            if s == 2 && row_count == 2 {
                // The common case (640x480), in one pass over both rows.
                halve_rows(row(rows.start), row(rows.start + 1), &mut out[..3 * whole]);
                if whole < out_width {
                    let (a, b) = (row(rows.start), row(rows.start + 1));
                    for c in 0..3 {
                        let last = 3 * (width - 1) + c;
                        out[3 * whole + c] = ((u32::from(a[last]) + u32::from(b[last]) + 1) >> 1) as u8;
                    }
                }
                return;
            }
            // The block's rows, summed per column and channel (vectorized).
            // A block sum is at most 255 * 16 * 16 < 2^16 (s <= MAX_DOWNSCALE),
            // so u16 lanes hold it: twice the lanes of u32.
            let (first, more) = (rows.start, rows.start + 1..rows.end);
            columns.iter_mut().zip(row(first)).for_each(|(c, &v)| *c = u16::from(v));
            for y in more {
                columns.iter_mut().zip(row(y)).for_each(|(c, &v)| *c += u16::from(v));
            }
            // Then each block's `s` columns, per channel, in fixed-size
            // chunks the compiler unrolls (s = 2, 3 and 4, the common
            // factors, get their own copies).
            let recip = reciprocal_q16(row_count * s);
            let whole_out = &mut out[..3 * whole];
            match s {
                2 => sum_blocks::<2>(&columns[..span], whole_out, recip),
                3 => sum_blocks::<3>(&columns[..span], whole_out, recip),
                4 => sum_blocks::<4>(&columns[..span], whole_out, recip),
                _ => sum_blocks_dyn(&columns[..span], s, whole_out, recip),
            }
            if whole < out_width {
                let rest = &columns[span..];
                let recip = reciprocal_q16(row_count * (width - whole * s));
                for (c, o) in out[3 * whole..].iter_mut().enumerate() {
                    *o = mean_byte(rest.iter().skip(c).step_by(3).map(|&v| u32::from(v)).sum(), recip);
                }
            }
        })
    });
}

/// The 2x2 block means of rows `a` and `b` (exact rounded means: the
/// block has 4 pixels).
fn halve_rows(a: &[u8], b: &[u8], out: &mut [u8]) {
    for ((px, a), b) in out.chunks_exact_mut(3).zip(a.chunks_exact(6)).zip(b.chunks_exact(6)) {
        for c in 0..3 {
            let sum = u16::from(a[c]) + u16::from(a[c + 3]) + u16::from(b[c]) + u16::from(b[c + 3]);
            px[c] = ((sum + 2) >> 2) as u8;
        }
    }
}

/// Means of the `S`-pixel blocks of a row of column sums (`3 S` values per block).
fn sum_blocks<const S: usize>(columns: &[u16], out: &mut [u8], recip: u32) {
    for (px, block) in out.chunks_exact_mut(3).zip(columns.chunks_exact(3 * S)) {
        let mut acc = [0u32; 3];
        for k in 0..S {
            for c in 0..3 {
                acc[c] += u32::from(block[3 * k + c]);
            }
        }
        for c in 0..3 {
            px[c] = mean_byte(acc[c], recip);
        }
    }
}

/// [`sum_blocks`] for any factor.
fn sum_blocks_dyn(columns: &[u16], s: usize, out: &mut [u8], recip: u32) {
    for (px, block) in out.chunks_exact_mut(3).zip(columns.chunks_exact(3 * s)) {
        let mut acc = [0u32; 3];
        for p in block.chunks_exact(3) {
            for c in 0..3 {
                acc[c] += u32::from(p[c]);
            }
        }
        for c in 0..3 {
            px[c] = mean_byte(acc[c], recip);
        }
    }
}

/// `round(2¹⁶ / n)` for a block of `n` pixels.
fn reciprocal_q16(n: usize) -> u32 {
    let n = n.max(1) as u32;
    ((1 << 16) + n / 2) / n
}

/// The mean `sum / n` rounded to a byte, with `recip` from
/// [`reciprocal_q16`]: one multiply instead of a division (which cost more
/// than the rest of the shrink). Within one level of the exact rounded
/// mean (the reciprocal is off by at most 2⁻¹⁷ of 2¹⁶), exact when `n` is a
/// power of two.
#[inline(always)]
fn mean_byte(sum: u32, recip: u32) -> u8 {
    ((sum * recip + (1 << 15)) >> 16).min(255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn the_factor_keeps_the_blur_and_the_smallest_marker_resolved() {
        // 640x480 defaults: σ 3.7 px, ζ₁ 300 px.
        assert_eq!(working_factor(3.7, 300.0, 8), 2);
        // 1920x1080: σ 9.6 px, ζ₁ 2025 px; σ limits to 6 (9.6 / 7 < 1.5).
        assert_eq!(working_factor(9.6, 2025.0, 8), 6);
        // A calibrated model's smallest ζ₁ (37.5 px at 640x480, 253 px at
        // 1920x1080): ζ₁ limits to 2 and 5 (253 / 36 < 8).
        assert_eq!(working_factor(3.7, 37.5, 8), 2);
        assert_eq!(working_factor(9.6, 253.0, 8), 5);
        // Markers of a few pixels keep full resolution (20 / 4 < 8).
        assert_eq!(working_factor(9.6, 20.0, 8), 1);
        // A weak blur keeps full resolution.
        assert_eq!(working_factor(2.0, 5000.0, 8), 1);
        // The configured cap wins, and 0 means 1.
        assert_eq!(working_factor(9.6, 2025.0, 3), 3);
        assert_eq!(working_factor(9.6, 2025.0, 1), 1);
        assert_eq!(working_factor(9.6, 2025.0, 0), 1);
        assert_eq!(working_factor(1e4, 1e9, 1000), MAX_DOWNSCALE);
    }

    #[test]
    fn pair_means_are_the_rounded_means_of_each_pair_of_both_rows() {
        let a: Vec<u8> = (0..80u32).map(|i| (i * 97 % 256) as u8).collect();
        let b: Vec<u8> = (0..80u32).map(|i| (255 - i * 31 % 256) as u8).collect();
        for n in 0..=40 {
            let mut out = vec![0u8; n];
            pair_means(&a, &b, &mut out);
            for (j, &o) in out.iter().enumerate() {
                let sum: u32 = [a[2 * j], a[2 * j + 1], b[2 * j], b[2 * j + 1]].iter().map(|&v| u32::from(v)).sum();
                assert_eq!(u32::from(o), (sum + 2) / 4, "pair {j} of {n}");
            }
        }
    }

    #[test]
    fn block_means_are_within_a_level_and_partial_blocks_are_kept() {
        // 5x3 frame, factor 2: a 3x2 working frame whose last column and row
        // are the means of partial blocks.
        let src = RgbImage::from_fn(5, 3, |x, y| Rgb([(x * 10 + y) as u8, (x * 50) as u8, 255]));
        let mut shrinker = Shrinker::new();
        let out = shrinker.shrink(&src, 2).clone();
        assert_eq!(out.dimensions(), (3, 2));
        let src_ref = &src;
        let mean = |xs: &[u32], ys: &[u32], c: usize| {
            let v: Vec<u32> =
                ys.iter().flat_map(|&y| xs.iter().map(move |&x| src_ref.get_pixel(x, y).0[c] as u32)).collect();
            ((v.iter().sum::<u32>() as f64) / v.len() as f64).round() as u8
        };
        for (ox, xs) in [vec![0, 1], vec![2, 3], vec![4]].iter().enumerate() {
            for (oy, ys) in [vec![0, 1], vec![2]].iter().enumerate() {
                for c in 0..3 {
                    let (got, want) = (out.get_pixel(ox as u32, oy as u32).0[c], mean(xs, ys, c));
                    assert!(got.abs_diff(want) <= 1, "({ox}, {oy}) channel {c}: {got} vs {want}");
                }
            }
        }
        // Every factor's own path (2 in one pass, 3 and 4 unrolled, the
        // rest general), on a frame with partial blocks at both edges.
        let noisy = RgbImage::from_fn(37, 23, |x, y| {
            let h = (x * 7919 + y * 104_729) ^ (x * y * 31);
            Rgb([(h % 256) as u8, ((h / 7) % 256) as u8, ((h / 131) % 256) as u8])
        });
        let noisy = &noisy;
        for s in [2u32, 3, 4, 5, 7, 16] {
            let out = Shrinker::new().shrink(noisy, s).clone();
            assert_eq!(out.dimensions(), working_size(37, 23, s));
            for (ox, oy, p) in out.enumerate_pixels() {
                let xs: Vec<u32> = (ox * s..((ox + 1) * s).min(37)).collect();
                let ys: Vec<u32> = (oy * s..((oy + 1) * s).min(23)).collect();
                for c in 0..3 {
                    let v: Vec<u32> =
                        ys.iter().flat_map(|&y| xs.iter().map(move |&x| noisy.get_pixel(x, y).0[c] as u32)).collect();
                    let want = (v.iter().sum::<u32>() as f64 / v.len() as f64).round() as u8;
                    assert!(p.0[c].abs_diff(want) <= 1, "s {s} ({ox}, {oy}) channel {c}: {} vs {want}", p.0[c]);
                }
            }
        }
        // Factor 1 is the frame itself, without a copy.
        assert!(std::ptr::eq(shrinker.shrink(&src, 1), &src));
        // A factor past the cap is the cap (its sums would not fit u16 lanes).
        let white = RgbImage::from_pixel(40, 40, Rgb([255; 3]));
        let out = shrinker.shrink(&white, 40).clone();
        assert_eq!(out.dimensions(), working_size(40, 40, MAX_DOWNSCALE));
        assert!(out.pixels().all(|p| p.0 == [255; 3]));
    }

    /// From planes, the working frame is the block mean of the RGB the
    /// planes decode to (at factors 1 and 2 with libjpeg's upsampling, above
    /// with each chroma sample repeated over its block), within the
    /// rounding of the conversions.
    #[test]
    fn planes_shrink_to_the_block_means_of_their_rgb() {
        let noisy = RgbImage::from_fn(37, 23, |x, y| {
            let h = (x * 7919 + y * 104_729) ^ (x * y * 31);
            // Inside RGB's cube after the round trip: no clamping to blur the check.
            Rgb([40 + (h % 170) as u8, 40 + ((h / 7) % 170) as u8, 40 + ((h / 131) % 170) as u8])
        });
        let planes = Yuv420::from_rgb(&noisy).unwrap();
        let upsampled = planes.to_rgb();
        let (y_plane, cb, cr) = planes.planes();
        let repeated = RgbImage::from_fn(37, 23, |x, y| {
            let (x, y) = (x as usize, y as usize);
            let c = y / 2 * planes.chroma_stride() + x / 2;
            Rgb(crate::codec::ycbcr_to_rgb(y_plane[y * planes.luma_stride() + x], cb[c], cr[c]))
        });
        for s in [1u32, 2, 3, 4, 5, 16] {
            let rgb = if s <= 2 { &upsampled } else { &repeated };
            let want = Shrinker::new().shrink(rgb, s).clone();
            let got = Shrinker::new().shrink_yuv420(&planes, s).clone();
            assert_eq!(got.dimensions(), want.dimensions());
            for ((x, y, g), w) in got.enumerate_pixels().zip(want.pixels()) {
                for c in 0..3 {
                    assert!(g.0[c].abs_diff(w.0[c]) <= 2, "s {s} ({x}, {y}): {g:?} vs {w:?}");
                }
            }
        }
    }

    #[test]
    fn boxes_map_back_outwards_and_identity_at_full_size() {
        let b = MarkerBox::from_pixel_bounds(10, 20, 14, 23);
        assert_eq!(to_frame_box(&b, 1), b);
        let f = to_frame_box(&b, 3);
        // Blocks 10..14 are full columns 30..42; grown by 2 on each side.
        assert_eq!((f.left(), f.right(), f.top(), f.bottom()), (28.0, 44.0, 58.0, 71.0));
    }

    #[test]
    fn a_marker_shrunk_and_mapped_back_covers_the_full_size_marker() {
        // A block of marker color at odd offsets: its shrunk bounds, mapped
        // back, contain the full-size bounds for every factor.
        for s in 2..=5u32 {
            for (x0, y0, w, h) in [(13u32, 7u32, 21u32, 9u32), (40, 33, 8, 14)] {
                let src = RgbImage::from_fn(97, 61, |x, y| {
                    if (x0..x0 + w).contains(&x) && (y0..y0 + h).contains(&y) { Rgb([255; 3]) } else { Rgb([0; 3]) }
                });
                let out = Shrinker::new().shrink(&src, s).clone();
                // Working pixels whose block is at least a quarter marker.
                let marked: Vec<(u32, u32)> =
                    out.enumerate_pixels().filter(|p| p.2.0[0] >= 64).map(|(x, y, _)| (x, y)).collect();
                let bx0 = marked.iter().map(|p| p.0).min().unwrap();
                let bx1 = marked.iter().map(|p| p.0).max().unwrap() + 1;
                let by0 = marked.iter().map(|p| p.1).min().unwrap();
                let by1 = marked.iter().map(|p| p.1).max().unwrap() + 1;
                let f = to_frame_box(&MarkerBox::from_pixel_bounds(bx0, by0, bx1, by1), s);
                assert!(f.left() <= x0 as f32 && f.right() >= (x0 + w) as f32, "s {s}: {f:?}");
                assert!(f.top() <= y0 as f32 && f.bottom() >= (y0 + h) as f32, "s {s}: {f:?}");
            }
        }
    }
}
