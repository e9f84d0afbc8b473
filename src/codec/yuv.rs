//! Frames as YCbCr planes with 4:2:0 chroma: the form a JPEG holds them in.
//!
//! A camera JPEG is YCbCr with chroma subsampled 2x2 (4:2:0) and the served
//! JPEG is too. Decoding to RGB upsamples the chroma and converts every
//! pixel, and encoding converts back and averages the chroma again: at
//! 640x480 that is about a quarter of the codec's time, spent on pixels the
//! masker mostly leaves as they are. A backend that can (libjpeg-turbo)
//! decodes to [`Yuv420`] planes instead; the face ellipses are painted into
//! the planes ([`crate::masking`]), the detector reads its working-size
//! image straight from them ([`crate::vision::working`]), and the encoder
//! takes them as they are.
//!
//! Layout (TurboJPEG's, row alignment 1): the luma plane padded to even
//! width and height, `2·cw x 2·ch` with `cw = ⌈w/2⌉`, `ch = ⌈h/2⌉`, then the
//! Cb and Cr planes, `cw x ch` each. Chroma sample `(cx, cy)` belongs to the
//! 2x2 luma block at `(2cx, 2cy)`. The padding column or row (odd sizes)
//! is never shown.
//!
//! Colors are JFIF's full-range BT.601, in fixed point with 16 fractional
//! bits, rounded to nearest; YCbCr to RGB rounds as libjpeg's tables do
//! (`jdcolor.c`), so planes converted here match libjpeg's RGB decode.

use crate::scratch;
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use std::cell::RefCell;

/// A pixel row's Cb and Cr sums of two chroma rows, and the two upsampled
/// to the pixel row's width.
type ChromaRows = (Vec<u16>, Vec<u16>, Vec<u8>, Vec<u8>);

thread_local! {
    static CHROMA_ROWS: RefCell<ChromaRows> = RefCell::default();
}

/// Fractional bits of the fixed-point conversions.
const FRAC_BITS: u32 = 16;
const HALF: i32 = 1 << (FRAC_BITS - 1);

const fn fixed(x: f64) -> i32 {
    (x * (1 << FRAC_BITS) as f64 + 0.5) as i32
}

// RGB -> YCbCr (JFIF).
const R_TO_Y: i32 = fixed(0.299);
const G_TO_Y: i32 = fixed(0.587);
const B_TO_Y: i32 = fixed(0.114);
const R_TO_CB: i32 = fixed(0.168_736);
const G_TO_CB: i32 = fixed(0.331_264);
const B_TO_CB: i32 = fixed(0.5);
const R_TO_CR: i32 = fixed(0.5);
const G_TO_CR: i32 = fixed(0.418_688);
const B_TO_CR: i32 = fixed(0.081_312);

/// The RGB of one YCbCr sample (JFIF), clamped to `0..=255`, exactly as
/// libjpeg converts it (its `jdcolor.c` tables hold these products).
#[inline(always)]
pub fn ycbcr_to_rgb(y: u8, cb: u8, cr: u8) -> [u8; 3] {
    let mut px = [0u8; 3];
    ycbcr_row_to_rgb(&[y], &[cb], &[cr], &mut px);
    px
}

/// [`ycbcr_to_rgb`] over a row: `y`, `cb` and `cr` are one sample per
/// pixel of `rgb` (3 bytes each); the shortest decides the length.
pub fn ycbcr_row_to_rgb(y: &[u8], cb: &[u8], cr: &[u8], rgb: &mut [u8]) {
    // libjpeg's table entries, computed: the same values, and a loop the
    // compiler vectorizes (table lookups are gathers it cannot).
    //
    // Each product `fixed(k) · c` is split as `n · c · 2^16 + k' · c` with a
    // whole `n` and `|k'| < 2^15`, so that the multiplies are of 16-bit
    // numbers (one SSE2 instruction for eight; a 32-bit multiply is a
    // sequence of them). The whole part passes the shift unchanged, so the
    // result is exactly `(fixed(k) · c + HALF) >> 16` (checked against it for
    // every chroma pair in the tests).
    for (((px, &l), &b), &r) in rgb.chunks_exact_mut(3).zip(y).zip(cb).zip(cr) {
        px.copy_from_slice(&convert(l, b, r));
    }
}

/// Interleaved YCbCr (3 bytes a pixel, as zune-jpeg decodes without its
/// color conversion) turned into RGB where it lies, as [`ycbcr_to_rgb`]
/// converts each pixel.
pub fn ycbcr_to_rgb_in_place(pixels: &mut [u8]) {
    // In blocks of LANES pixels, taken apart into one array per component
    // and put back together, so that the arithmetic between is on whole
    // arrays of 16-bit numbers, which the compiler vectorizes (eight to an
    // SSE2 register; on 3-byte pixels it does not vectorize at all). The
    // products are kept exact: `(k·c + HALF) >> 16` is the high half of
    // `k·c` plus the top bit of its low half, and in green's sum of two
    // products the low halves' carries are added up.
    const LANES: usize = 16;
    const R: i16 = CR_TO_R_FRACTION as i16;
    const B: i16 = CB_TO_B_FRACTION as i16;
    const G_B: i16 = -CB_TO_G as i16;
    const G_R: i16 = CR_TO_G_FRACTION as i16;
    /// `k·c` as its high half and its low half.
    #[inline(always)]
    fn product(k: i16, c: i16) -> (i16, u16) {
        (((i32::from(k) * i32::from(c)) >> 16) as i16, k.wrapping_mul(c) as u16)
    }
    let mut blocks = pixels.chunks_exact_mut(3 * LANES);
    for block in &mut blocks {
        let (mut l, mut b, mut r) = ([0i16; LANES], [0i16; LANES], [0i16; LANES]);
        for (i, px) in block.chunks_exact(3).enumerate() {
            l[i] = i16::from(px[0]);
            b[i] = i16::from(px[1]) - 128;
            r[i] = i16::from(px[2]) - 128;
        }
        let mut rgb = [[0u8; LANES]; 3];
        for i in 0..LANES {
            let (l, b, r) = (l[i], b[i], r[i]);
            let (red_high, red_low) = product(R, r);
            let (blue_high, blue_low) = product(B, b);
            let (gb_high, gb_low) = product(G_B, b);
            let (gr_high, gr_low) = product(G_R, r);
            let low = gb_low.wrapping_add(gr_low);
            let rounded = low.wrapping_add(1 << 15);
            let carries = i16::from(low < gb_low) + i16::from(rounded < low);
            let red = l + r + red_high + (red_low >> 15) as i16;
            let green = l - r + gb_high + gr_high + carries;
            let blue = l + 2 * b + blue_high + (blue_low >> 15) as i16;
            rgb[0][i] = red.clamp(0, 255) as u8;
            rgb[1][i] = green.clamp(0, 255) as u8;
            rgb[2][i] = blue.clamp(0, 255) as u8;
        }
        for (i, px) in block.chunks_exact_mut(3).enumerate() {
            px[0] = rgb[0][i];
            px[1] = rgb[1][i];
            px[2] = rgb[2][i];
        }
    }
    for px in blocks.into_remainder().chunks_exact_mut(3) {
        let rgb = convert(px[0], px[1], px[2]);
        px.copy_from_slice(&rgb);
    }
}

/// One pixel of [`ycbcr_row_to_rgb`].
#[inline(always)]
fn convert(l: u8, b: u8, r: u8) -> [u8; 3] {
    let (l, b, r) = (i32::from(l), i32::from(b) - 128, i32::from(r) - 128);
    let red = l + r + ((CR_TO_R_FRACTION * r + HALF) >> FRAC_BITS);
    let green = l - r + ((-CB_TO_G * b + CR_TO_G_FRACTION * r + HALF) >> FRAC_BITS);
    let blue = l + 2 * b + ((CB_TO_B_FRACTION * b + HALF) >> FRAC_BITS);
    [red.clamp(0, 255) as u8, green.clamp(0, 255) as u8, blue.clamp(0, 255) as u8]
}

// YCbCr -> RGB (JFIF), as the 16-bit parts of `ycbcr_row_to_rgb`:
// fixed(1.402) = 2^16 + 26345, -fixed(0.71414) = -2^16 + 18734,
// fixed(1.772) = 2·2^16 - 14942.
const CR_TO_R_FRACTION: i32 = fixed(1.402) - (1 << FRAC_BITS);
const CB_TO_G: i32 = fixed(0.344_14);
const CR_TO_G_FRACTION: i32 = (1 << FRAC_BITS) - fixed(0.714_14);
const CB_TO_B_FRACTION: i32 = fixed(1.772) - (2 << FRAC_BITS);

/// One chroma row upsampled as libjpeg does across (9:3:3:1 with the
/// vertical pass already in `sum`, as `3·this + near` per sample): pixel
/// `2c` weighs sample `c` 3:1 with `c − 1`, pixel `2c + 1` with `c + 1`,
/// edges repeated; `out` has one byte per pixel.
fn upsample_row(sum: &[u16], out: &mut [u8]) {
    let n = sum.len();
    let at = |c: usize| sum[c.min(n - 1)];
    let (pairs, last) = out.split_at_mut(out.len() / 2 * 2);
    if let Some(first) = pairs.chunks_exact_mut(2).next() {
        first[0] = ((4 * sum[0] + 8) >> 4) as u8;
        first[1] = ((3 * sum[0] + at(1) + 7) >> 4) as u8;
    }
    for (o, w) in pairs.chunks_exact_mut(2).skip(1).zip(sum.windows(3)) {
        o[0] = ((3 * w[1] + w[0] + 8) >> 4) as u8;
        o[1] = ((3 * w[1] + w[2] + 7) >> 4) as u8;
    }
    // The pairs' last (`windows` stops one short of the row's end).
    let pair_count = pairs.len() / 2;
    if pair_count >= 2 {
        let c = pair_count - 1;
        pairs[2 * c] = ((3 * sum[c] + sum[c - 1] + 8) >> 4) as u8;
        pairs[2 * c + 1] = ((3 * sum[c] + at(c + 1) + 7) >> 4) as u8;
    }
    if let Some(o) = last.first_mut() {
        // An odd last pixel: the left half of sample `c`.
        let c = pair_count;
        *o = ((3 * sum[c] + sum[c.saturating_sub(1)] + 8) >> 4) as u8;
    }
}

/// The YCbCr of one RGB pixel (JFIF).
#[inline(always)]
pub fn rgb_to_ycbcr(rgb: Rgb<u8>) -> [u8; 3] {
    let [r, g, b] = rgb.0.map(i32::from);
    let clamp = |v: i32| (v >> FRAC_BITS).clamp(0, 255) as u8;
    let offset = (128 << FRAC_BITS) + HALF;
    [
        clamp(R_TO_Y * r + G_TO_Y * g + B_TO_Y * b + HALF),
        clamp(offset - R_TO_CB * r - G_TO_CB * g + B_TO_CB * b),
        clamp(offset + R_TO_CR * r - G_TO_CR * g - B_TO_CR * b),
    ]
}

/// A `width` x `height` frame as YCbCr planes with 4:2:0 chroma (see the
/// module docs for the layout).
#[derive(Clone, PartialEq, Eq)]
pub struct Yuv420 {
    width: u32,
    height: u32,
    /// Luma plane, then Cb, then Cr.
    buf: Vec<u8>,
}

impl std::fmt::Debug for Yuv420 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Yuv420").field("width", &self.width).field("height", &self.height).finish_non_exhaustive()
    }
}

impl Yuv420 {
    /// Size of the chroma planes of a `width` x `height` frame.
    pub fn chroma_size(width: u32, height: u32) -> (u32, u32) {
        (width.div_ceil(2), height.div_ceil(2))
    }

    /// Bytes of the planes of a `width` x `height` frame.
    pub fn buffer_len(width: u32, height: u32) -> usize {
        let (cw, ch) = Self::chroma_size(width, height);
        6 * cw as usize * ch as usize
    }

    /// Planes from a buffer in the module's layout; `None` for a wrong length
    /// or an empty frame.
    pub fn from_raw(width: u32, height: u32, buf: Vec<u8>) -> Option<Self> {
        (width > 0 && height > 0 && buf.len() == Self::buffer_len(width, height)).then_some(Self { width, height, buf })
    }

    /// A frame of one color.
    pub fn filled(width: u32, height: u32, color: Rgb<u8>) -> Self {
        let [y, cb, cr] = rgb_to_ycbcr(color);
        let (cw, ch) = Self::chroma_size(width, height);
        let chroma = cw as usize * ch as usize;
        let mut buf = vec![y; 4 * chroma];
        buf.extend(std::iter::repeat_n(cb, chroma));
        buf.extend(std::iter::repeat_n(cr, chroma));
        Self { width, height, buf }
    }

    /// The planes of an RGB frame, each chroma sample the rounded mean of
    /// its 2x2 block's (the padding repeats the last column and row), as
    /// libjpeg-turbo's encoder computes them. `None` for an empty image.
    pub fn from_rgb(image: &RgbImage) -> Option<Self> {
        let (width, height) = image.dimensions();
        if width == 0 || height == 0 {
            return None;
        }
        let (cw, ch) = Self::chroma_size(width, height);
        let luma_w = 2 * cw as usize;
        let mut out = Self::filled(width, height, Rgb([0, 0, 0]));
        let (y_plane, cb_plane, cr_plane) = out.planes_mut();
        let at = |x: usize, y: usize| {
            let x = x.min(width as usize - 1) as u32;
            let y = y.min(height as usize - 1) as u32;
            rgb_to_ycbcr(*image.get_pixel(x, y))
        };
        for cy in 0..ch as usize {
            for cx in 0..cw as usize {
                let (mut cb, mut cr) = (0u32, 0u32);
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (x, y) = (2 * cx + dx, 2 * cy + dy);
                    let [l, b, r] = at(x, y);
                    y_plane[y * luma_w + x] = l;
                    cb += u32::from(b);
                    cr += u32::from(r);
                }
                cb_plane[cy * cw as usize + cx] = ((cb + 2) / 4) as u8;
                cr_plane[cy * cw as usize + cx] = ((cr + 2) / 4) as u8;
            }
        }
        Some(out)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Width of a luma row in the buffer (the frame's width, made even).
    pub fn luma_stride(&self) -> usize {
        2 * self.width.div_ceil(2) as usize
    }

    /// Width of a chroma row (and of the chroma planes).
    pub fn chroma_stride(&self) -> usize {
        self.width.div_ceil(2) as usize
    }

    /// The whole buffer, in the module's layout.
    pub fn as_raw(&self) -> &[u8] {
        &self.buf
    }

    /// The Y, Cb and Cr planes.
    pub fn planes(&self) -> (&[u8], &[u8], &[u8]) {
        let luma = self.luma_len();
        let (y, chroma) = self.buf.split_at(luma);
        let (cb, cr) = chroma.split_at(luma / 4);
        (y, cb, cr)
    }

    /// The Y, Cb and Cr planes, to paint in.
    pub fn planes_mut(&mut self) -> (&mut [u8], &mut [u8], &mut [u8]) {
        let luma = self.luma_len();
        let (y, chroma) = self.buf.split_at_mut(luma);
        let (cb, cr) = chroma.split_at_mut(luma / 4);
        (y, cb, cr)
    }

    /// Overwrites the luma plane's padding column and row (odd sizes) with
    /// copies of the last visible column and row. A decoder crops the
    /// padding, but it is still encoded: left as the camera's decoder wrote
    /// it, it would carry a column of unpainted camera pixels at the edge
    /// into the served JPEG's coefficients. The masker calls this after
    /// painting.
    pub fn repeat_edges_into_padding(&mut self) {
        let (w, h) = (self.width as usize, self.height as usize);
        let stride = self.luma_stride();
        let rows = self.luma_len() / stride;
        let (y_plane, _, _) = self.planes_mut();
        if w < stride {
            for row in y_plane.chunks_exact_mut(stride) {
                row[w] = row[w - 1];
            }
        }
        if h < rows {
            let (visible, padding) = y_plane.split_at_mut(h * stride);
            padding[..stride].copy_from_slice(&visible[(h - 1) * stride..]);
        }
    }

    fn luma_len(&self) -> usize {
        self.buf.len() / 6 * 4
    }

    /// The frame in RGB (for drivers that write pixels out, and for
    /// detection at full size).
    pub fn to_rgb(&self) -> RgbImage {
        let mut out = RgbImage::new(self.width, self.height);
        self.to_rgb_into(&mut out);
        out
    }

    /// [`to_rgb`](Self::to_rgb) into `out`, resized if needed. The chroma is
    /// upsampled as libjpeg's decoder does by default ("fancy"
    /// upsampling: each pixel 9:3:3:1 of its own and the three nearest
    /// chroma samples, edges repeated), so a frame detected from planes
    /// looks to the classifier as the RGB decode it was trained on.
    pub fn to_rgb_into(&self, out: &mut RgbImage) {
        if out.dimensions() != self.dimensions() {
            *out = RgbImage::new(self.width, self.height);
        }
        let w = self.width as usize;
        let (y_plane, cb_plane, cr_plane) = self.planes();
        let (ys, cs) = (self.luma_stride(), self.chroma_stride());
        let ch = self.buf.len() / 6 / cs;
        let raw: &mut [u8] = out;
        raw.par_chunks_mut(3 * w).enumerate().for_each(|(y, row)| {
            scratch::with(&CHROMA_ROWS, |(sum_cb, sum_cr, up_cb, up_cr)| {
                let (sum_cb, sum_cr) = (scratch::fit(sum_cb, cs), scratch::fit(sum_cr, cs));
                let (up_cb, up_cr) = (scratch::fit(up_cb, w), scratch::fit(up_cr, w));
                // The chroma row of this pixel row and its nearer neighbour.
                let cy = y / 2;
                let near = if y % 2 == 0 { cy.saturating_sub(1) } else { (cy + 1).min(ch - 1) };
                for (plane, sum, up) in [(cb_plane, &mut *sum_cb, &mut *up_cb), (cr_plane, &mut *sum_cr, &mut *up_cr)] {
                    let (this, other) = (&plane[cy * cs..][..cs], &plane[near * cs..][..cs]);
                    for ((s, &a), &b) in sum.iter_mut().zip(this).zip(other) {
                        *s = 3 * u16::from(a) + u16::from(b);
                    }
                    upsample_row(sum, up);
                }
                ycbcr_row_to_rgb(&y_plane[y * ys..][..w], up_cb, up_cr, row);
            })
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The split products of `ycbcr_row_to_rgb` against the plain ones,
    /// for every chroma pair (the luma is added after, so this is all).
    #[test]
    fn the_split_conversion_is_exactly_libjpegs() {
        let mut y = vec![0u8; 256];
        let mut rgb = vec![0u8; 3 * 256];
        for yv in [0u8, 77, 128, 200, 255] {
            y.fill(yv);
            for cb in 0..=255u8 {
                let cbs = vec![cb; 256];
                let crs: Vec<u8> = (0..=255u8).collect();
                ycbcr_row_to_rgb(&y, &cbs, &crs, &mut rgb);
                for (cr, px) in crs.iter().zip(rgb.chunks_exact(3)) {
                    let (l, b, r) = (i32::from(yv), i32::from(cb) - 128, i32::from(*cr) - 128);
                    let want = [
                        l + ((fixed(1.402) * r + HALF) >> FRAC_BITS),
                        l + ((-fixed(0.344_14) * b - fixed(0.714_14) * r + HALF) >> FRAC_BITS),
                        l + ((fixed(1.772) * b + HALF) >> FRAC_BITS),
                    ]
                    .map(|v| v.clamp(0, 255) as u8);
                    assert_eq!(px, want, "Y {yv} Cb {cb} Cr {cr}");
                }
            }
        }
        for k in [CR_TO_R_FRACTION, CB_TO_G, CR_TO_G_FRACTION, CB_TO_B_FRACTION] {
            assert!(k.abs() < 1 << 15, "{k} is not a 16-bit factor");
        }
    }

    /// Every chroma pair at a few lumas, and a remainder of pixels short
    /// of a block.
    #[test]
    fn interleaved_pixels_convert_as_single_ones() {
        for y in [0u8, 1, 77, 128, 200, 254, 255] {
            let mut pixels: Vec<u8> = (0..=255u8).flat_map(|cb| (0..=255u8).flat_map(move |cr| [y, cb, cr])).collect();
            pixels.extend([y, 3, 250, y, 250, 3, y, 128, 0]);
            let want: Vec<u8> = pixels.chunks_exact(3).flat_map(|p| ycbcr_to_rgb(p[0], p[1], p[2])).collect();
            ycbcr_to_rgb_in_place(&mut pixels);
            assert_eq!(pixels, want, "luma {y}");
        }
    }

    #[test]
    fn conversions_round_trip_within_a_step() {
        for r in (0..=255).step_by(15) {
            for g in (0..=255).step_by(17) {
                for b in (0..=255).step_by(51) {
                    let [y, cb, cr] = rgb_to_ycbcr(Rgb([r, g, b]));
                    let back = ycbcr_to_rgb(y, cb, cr);
                    for (a, c) in back.iter().zip([r, g, b]) {
                        assert!(a.abs_diff(c) <= 2, "{:?} -> {y},{cb},{cr} -> {back:?}", [r, g, b]);
                    }
                }
            }
        }
        assert_eq!(rgb_to_ycbcr(Rgb([128, 128, 128])), [128, 128, 128]);
        assert_eq!(ycbcr_to_rgb(0, 128, 128), [0, 0, 0]);
        assert_eq!(ycbcr_to_rgb(255, 128, 128), [255, 255, 255]);
    }

    /// The upsampled chroma follows a ramp smoothly (9:3:3:1 weights), not
    /// in 2x2 steps, and repeats the edge samples.
    #[test]
    fn chroma_is_upsampled_as_libjpeg_does() {
        let mut yuv = Yuv420::filled(8, 4, Rgb([128, 128, 128]));
        let (_, cb, _) = yuv.planes_mut();
        // Chroma columns 100, 120, 140, 160 on both chroma rows.
        for (i, v) in cb.iter_mut().enumerate() {
            *v = 100 + 20 * (i % 4) as u8;
        }
        let rgb = yuv.to_rgb();
        // Blue carries Cb: B = Y + 1.772 (Cb - 128), so compare the Cb back out.
        let cb_at = |x: u32| rgb_to_ycbcr(*rgb.get_pixel(x, 1))[1];
        let got: Vec<u8> = (0..8).map(cb_at).collect();
        let want = [100u8, 105, 115, 125, 135, 145, 155, 160];
        for (g, w) in got.iter().zip(want) {
            assert!(g.abs_diff(w) <= 2, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn planes_of_odd_sizes_keep_every_pixel() {
        let img = RgbImage::from_fn(7, 5, |x, y| Rgb([(x * 30) as u8, (y * 50) as u8, 100]));
        let yuv = Yuv420::from_rgb(&img).unwrap();
        assert_eq!(yuv.as_raw().len(), Yuv420::buffer_len(7, 5));
        assert_eq!((yuv.luma_stride(), yuv.chroma_stride()), (8, 4));
        let back = yuv.to_rgb();
        assert_eq!(back.dimensions(), (7, 5));
        // Flat chroma within blocks here, so only rounding is lost.
        let flat = RgbImage::from_fn(7, 5, |_, _| Rgb([200, 40, 90]));
        let back_flat = Yuv420::from_rgb(&flat).unwrap().to_rgb();
        for p in back_flat.pixels() {
            assert!(p.0.iter().zip([200u8, 40, 90]).all(|(a, b)| a.abs_diff(b) <= 2), "{p:?}");
        }
        assert!(Yuv420::from_raw(7, 5, vec![0; 10]).is_none());
        // Padding from elsewhere (a camera's decoder) is replaced by the edges.
        let mut padded = Yuv420::from_raw(7, 5, vec![9; Yuv420::buffer_len(7, 5)]).unwrap();
        let (y, _, _) = padded.planes_mut();
        for (i, v) in y.iter_mut().enumerate() {
            let (x, row) = (i % 8, i / 8);
            *v = if x < 7 && row < 5 { (10 * row + x) as u8 } else { 255 };
        }
        padded.repeat_edges_into_padding();
        let (y, _, _) = padded.planes();
        for row in 0..6 {
            for x in 0..8 {
                assert_eq!(y[row * 8 + x], (10 * row.min(4) + x.min(6)) as u8, "({x}, {row})");
            }
        }
        assert!(Yuv420::from_raw(0, 5, Vec::new()).is_none());
        assert!(Yuv420::from_rgb(&RgbImage::new(0, 5)).is_none());
        assert!(Yuv420::from_raw(7, 5, yuv.as_raw().to_vec()).is_some());
    }
}
