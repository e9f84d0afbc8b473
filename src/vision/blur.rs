//! Gaussian blur with standard deviation σ_l (paper 7.2), applied to
//! training images and to every frame before classification, so that a
//! pixel's color integrates its neighborhood and sensor noise matters less.
//!
//! Separable fixed point: a horizontal then a vertical pass of a kernel
//! truncated at `ceil(3σ)` (99.7% of the mass per axis, renormalized).
//! Weights are Q16 (`u16`, summing to 65536); samples are Q7 (`u16`,
//! `value * 128`) between the passes, so the two taps at distance `k` are
//! added and then scaled by one `u16 × u16 → high half` multiply (SSE2
//! `pmulhuw`, 8 lanes), and no sum can exceed `255 * 128`. Both passes run
//! over contiguous rows in parallel (rayon).
//!
//! Accuracy (tested): at most 1 level from an `f64` 2-D convolution with
//! the same truncated kernel, and at most 2 levels from a 2-D convolution
//! truncated at 5σ. Edges replicate the border pixel.

use crate::scratch;
use image::RgbImage;
use rayon::prelude::*;
use std::cell::RefCell;

thread_local! {
    /// A row of the horizontal pass, in Q7 with its replicated border.
    static PADDED_ROW: RefCell<Vec<u16>> = RefCell::default();
    /// A row of the vertical pass's sums, in Q7.
    static COLUMN_SUMS: RefCell<Vec<u16>> = RefCell::default();
}

/// Below this σ the Q16 center weight would be 1.0 and the blur is a copy.
pub const MIN_BLUR_SIGMA_PX: f32 = 0.25;
/// Cap on σ, pixels (as in `DetectorParams::validate`'s range, after scaling to 8K frames).
pub const MAX_BLUR_SIGMA_PX: f32 = 500.0;

/// A normalized, truncated 1-D Gaussian in Q16.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GaussianKernel {
    radius: usize,
    /// `2 * radius + 1` weights, summing to exactly 65536.
    weights_q16: Vec<u16>,
}

impl GaussianKernel {
    /// The kernel for `sigma_px` (clamped to `[0, MAX_BLUR_SIGMA_PX]`);
    /// `None` when σ is so small that the blur is the identity.
    pub fn new(sigma_px: f32) -> Option<Self> {
        let sigma = if sigma_px.is_finite() { sigma_px.clamp(0.0, MAX_BLUR_SIGMA_PX) } else { 0.0 };
        if sigma < MIN_BLUR_SIGMA_PX {
            return None;
        }
        let sigma = sigma as f64;
        let radius = (3.0 * sigma).ceil() as usize;
        let raw: Vec<f64> = (0..=2 * radius)
            .map(|i| {
                let d = i as f64 - radius as f64;
                (-d * d / (2.0 * sigma * sigma)).exp()
            })
            .collect();
        let total: f64 = raw.iter().sum();
        let mut weights_q16: Vec<u32> = raw.iter().map(|w| (w / total * 65536.0).round() as u32).collect();
        let others: u32 = weights_q16.iter().enumerate().filter(|&(i, _)| i != radius).map(|(_, w)| w).sum();
        let center = 65536u32.checked_sub(others)?;
        if center > u16::MAX as u32 {
            return None;
        }
        weights_q16[radius] = center;
        Some(Self { radius, weights_q16: weights_q16.into_iter().map(|w| w as u16).collect() })
    }

    pub fn radius(&self) -> usize {
        self.radius
    }

    /// Weights as fractions (for reference implementations and tests).
    pub fn weights(&self) -> Vec<f64> {
        self.weights_q16.iter().map(|&w| w as f64 / 65536.0).collect()
    }
}

/// A reusable blur: keeps its kernel and intermediate buffer across frames.
#[derive(Debug, Clone)]
pub struct GaussianBlur {
    kernel: Option<GaussianKernel>,
    /// Horizontal-pass output, Q7, `width * height * 3`.
    rows_q7: Vec<u16>,
}

impl GaussianBlur {
    pub fn new(sigma_px: f32) -> Self {
        Self { kernel: GaussianKernel::new(sigma_px), rows_q7: Vec::new() }
    }

    pub fn kernel(&self) -> Option<&GaussianKernel> {
        self.kernel.as_ref()
    }

    /// Blurs `src` into `dst`, resizing `dst` to `src`'s size if needed.
    pub fn apply(&mut self, src: &RgbImage, dst: &mut RgbImage) {
        let mut rows_q7 = std::mem::take(&mut self.rows_q7);
        self.apply_with(src, dst, &mut rows_q7);
        self.rows_q7 = rows_q7;
    }

    /// [`apply`](Self::apply) with the horizontal pass's buffer lent by the
    /// caller (resized as needed), so that one buffer can serve the
    /// frames of many cameras in turn and stay in the cache.
    pub fn apply_with(&self, src: &RgbImage, dst: &mut RgbImage, rows_q7: &mut Vec<u16>) {
        let (width, height) = src.dimensions();
        if dst.dimensions() != (width, height) {
            *dst = RgbImage::new(width, height);
        }
        let Some(kernel) = &self.kernel else {
            dst.copy_from_slice(src.as_raw());
            return;
        };
        if width == 0 || height == 0 {
            return;
        }
        let stride = width as usize * 3;
        let radius = kernel.radius;
        let weights = &kernel.weights_q16;
        rows_q7.resize(stride * height as usize, 0);

        let src_raw: &[u8] = src.as_raw();
        rows_q7.par_chunks_mut(stride).zip(src_raw.par_chunks(stride)).for_each(|(out, row)| {
            scratch::with(&PADDED_ROW, |padded| {
                let padded = scratch::fit(padded, stride + 6 * radius);
                pad_row_q7(row, radius, padded);
                let padded: &[u16] = padded;
                convolve_taps(out, weights, |k| &padded[3 * k..3 * k + stride]);
            })
        });

        let rows_q7: &[u16] = rows_q7;
        let last_row = height as usize - 1;
        let dst_raw: &mut [u8] = dst.as_mut();
        dst_raw.par_chunks_mut(stride).enumerate().for_each(|(y, out)| {
            scratch::with(&COLUMN_SUMS, |acc| {
                let acc = scratch::fit(acc, stride);
                convolve_taps(acc, weights, |k| {
                    let yy = (y + k).saturating_sub(radius).min(last_row);
                    &rows_q7[yy * stride..(yy + 1) * stride]
                });
                for (o, &a) in out.iter_mut().zip(acc.iter()) {
                    *o = ((a as u32 + 64) >> 7) as u8;
                }
            })
        });
    }
}

/// `row` as Q7 with `radius` replicated border pixels on each side.
fn pad_row_q7(row: &[u8], radius: usize, padded: &mut [u16]) {
    let first = [row[0], row[1], row[2]];
    let n = row.len();
    let last = [row[n - 3], row[n - 2], row[n - 1]];
    let (left, rest) = padded.split_at_mut(3 * radius);
    let (middle, right) = rest.split_at_mut(n);
    for px in left.chunks_exact_mut(3) {
        px.iter_mut().zip(first).for_each(|(p, c)| *p = (c as u16) << 7);
    }
    middle.iter_mut().zip(row).for_each(|(p, &c)| *p = (c as u16) << 7);
    for px in right.chunks_exact_mut(3) {
        px.iter_mut().zip(last).for_each(|(p, c)| *p = (c as u16) << 7);
    }
}

/// Columns summed in registers at a time: 64 `u16` are eight SSE2
/// registers. Measured fastest of 16, 32, 64 and 128 (`benches/vision.rs`).
const LANES: usize = 64;

/// `acc = Σ_k mulhi(taps[k], w_k)` elementwise, using the kernel's symmetry:
/// `w_k = w_{2R−k}`, so each pair of taps is added first (Q7 + Q7 fits a
/// `u16`) and multiplied once. Nothing overflows: the weights sum to 65536,
/// so every partial sum is at most the largest input, 255 * 128.
/// Blocks of [`LANES`] columns stay in registers across all taps.
/// `tap(k)` is the input row under weight `k` (at least `acc.len()` long);
/// a function rather than a list, so no row allocates one.
fn convolve_taps<'a>(acc: &mut [u16], weights: &[u16], tap: impl Fn(usize) -> &'a [u16]) {
    let n = acc.len();
    let r = weights.len() / 2;
    let pairs = || (0..r).map(|k| (tap(k), tap(2 * r - k), weights[k]));
    for (b, out) in acc.chunks_exact_mut(LANES).enumerate() {
        let block = b * LANES..(b + 1) * LANES;
        let center: &[u16; LANES] = tap(r)[block.clone()].try_into().expect("a full block");
        let mut sum = center.map(|x| mulhi(x, weights[r]));
        for (lo, hi, w) in pairs() {
            let lo: &[u16; LANES] = lo[block.clone()].try_into().expect("a full block");
            let hi: &[u16; LANES] = hi[block.clone()].try_into().expect("a full block");
            for ((s, &a), &c) in sum.iter_mut().zip(lo).zip(hi) {
                *s = s.wrapping_add(mulhi(a.wrapping_add(c), w)); // never wraps (see above)
            }
        }
        out.copy_from_slice(&sum);
    }
    let rest = n / LANES * LANES;
    for i in rest..n {
        acc[i] = pairs().fold(mulhi(tap(r)[i], weights[r]), |s, (lo, hi, w)| s.wrapping_add(mulhi(lo[i] + hi[i], w)));
    }
}

/// The high half of a 16x16-bit product (SSE2 `pmulhuw`).
#[inline(always)]
fn mulhi(x: u16, w: u16) -> u16 {
    ((x as u32 * w as u32) >> 16) as u16
}

/// Blurs a copy of `src` with σ = `sigma_px` (pixels of this image).
pub fn gaussian_blur(src: &RgbImage, sigma_px: f32) -> RgbImage {
    let mut dst = RgbImage::new(src.width(), src.height());
    GaussianBlur::new(sigma_px).apply(src, &mut dst);
    dst
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Direct 2-D convolution in f64 with a kernel truncated at `radius`,
    /// renormalized, replicating borders.
    fn reference_blur(src: &RgbImage, sigma: f64, radius: i64) -> Vec<f64> {
        let (w, h) = (src.width() as i64, src.height() as i64);
        let k: Vec<f64> = (-radius..=radius).map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp()).collect();
        let total: f64 = k.iter().sum::<f64>().powi(2);
        let mut out = vec![0.0; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let mut s = 0.0;
                    for dy in -radius..=radius {
                        for dx in -radius..=radius {
                            let px = src.get_pixel((x + dx).clamp(0, w - 1) as u32, (y + dy).clamp(0, h - 1) as u32);
                            s += k[(dy + radius) as usize] * k[(dx + radius) as usize] * px.0[c] as f64;
                        }
                    }
                    out[(y * w + x) as usize * 3 + c] = s / total;
                }
            }
        }
        out
    }

    fn test_image() -> RgbImage {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        RgbImage::from_fn(61, 37, |x, y| {
            if (x / 9 + y / 7) % 2 == 0 {
                image::Rgb([255, 0, rng.random()]) // hard edges plus noise
            } else {
                image::Rgb([0, 255, rng.random()])
            }
        })
    }

    fn max_error(got: &RgbImage, want: &[f64]) -> f64 {
        got.as_raw().iter().zip(want).map(|(&g, &w)| (g as f64 - w).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn within_one_level_of_the_same_kernel_in_f64() {
        let img = test_image();
        for sigma in [0.8f32, 1.85, 3.7] {
            let got = gaussian_blur(&img, sigma);
            let radius = GaussianKernel::new(sigma).unwrap().radius() as i64;
            let err = max_error(&got, &reference_blur(&img, sigma as f64, radius));
            assert!(err <= 1.0, "sigma {sigma}: max error {err}");
        }
    }

    #[test]
    fn within_two_levels_of_a_wide_gaussian() {
        let img = test_image();
        let got = gaussian_blur(&img, 3.7);
        let err = max_error(&got, &reference_blur(&img, 3.7, (5.0f64 * 3.7).ceil() as i64));
        assert!(err <= 2.0, "max error {err}");
    }

    #[test]
    fn kernel_sums_to_one_and_is_symmetric() {
        let k = GaussianKernel::new(3.7).unwrap();
        assert_eq!(k.radius(), 12);
        assert_eq!(k.weights_q16.iter().map(|&w| w as u32).sum::<u32>(), 65536);
        let w = &k.weights_q16;
        assert!(w.iter().zip(w.iter().rev()).all(|(a, b)| a == b));
        assert!(GaussianKernel::new(0.1).is_none());
        assert!(GaussianKernel::new(f32::NAN).is_none());
    }

    #[test]
    fn flat_images_stay_flat_and_tiny_sigma_copies() {
        for v in [0u8, 1, 128, 254, 255] {
            let img = RgbImage::from_pixel(30, 20, image::Rgb([v, v, 255 - v]));
            assert_eq!(gaussian_blur(&img, 3.7), img, "value {v}");
        }
        let img = test_image();
        assert_eq!(gaussian_blur(&img, 0.0), img);
    }

    #[test]
    fn images_narrower_than_the_kernel_and_reused_buffers() {
        let img = RgbImage::from_fn(3, 2, |x, _| image::Rgb([x as u8 * 100, 0, 0]));
        let got = gaussian_blur(&img, 3.7);
        let want = reference_blur(&img, 3.7, 12);
        assert!(max_error(&got, &want) <= 1.0);
        let mut blur = GaussianBlur::new(2.0);
        let mut dst = RgbImage::new(1, 1);
        blur.apply(&test_image(), &mut dst);
        assert_eq!(dst.dimensions(), (61, 37));
        let first = dst.clone();
        blur.apply(&test_image(), &mut dst);
        assert_eq!(dst, first);
    }
}
