//! The classifier compiled into a lookup table over all 2²⁴ RGB colors.
//!
//! η depends only on a pixel's (blurred) RGB value (paper 6.1.1:
//! `η : {0..255}³ → [0, 1]`), so evaluating the 20 stumps and the HSV/LAB
//! conversions once per color instead of once per pixel turns ~20 ms of
//! per-frame work at 640x480 into one byte load per pixel. The table holds
//! η quantized to a byte (`q ≈ 255 η`): 16 MiB, built in parallel once per
//! (model, threshold) and shared between cameras through an `Arc`.
//!
//! **No decision flips, by construction.** With `q_τ` the table threshold,
//! every entry satisfies `q ≥ q_τ ⇔ η_exact ≥ τ`: an entry whose rounding
//! would put it on the wrong side of `q_τ` is nudged to `q_τ` or `q_τ − 1`.
//! So thresholding the table gives exactly the marker pixels the exact
//! model gives; only the η values the tracker reads are rounded (by at most
//! one level beyond the rounding to a byte, at the threshold).
//!
//! **Laid out in Z-order.** The entry of a color sits at the Morton code of
//! its (r, g, b): the bits of the three channels interleaved, so every
//! aligned 4x4x4 cube of colors shares one 64-byte cache line and every
//! 16x16x16 cube one 4 KiB page. Neighbouring pixels of a blurred frame
//! differ by a level or two in each channel, so their lookups mostly hit
//! the line of the pixel before. In the row-major layout (`r << 16 | g << 8
//! | b`) a line held 64 values of blue alone and a step of one in red or
//! green was a new line 256 B or 64 KiB away: a frame's lookups spread over
//! much more of the 16 MiB than its colors need, and two mask threads
//! classifying at once evicted each other from the shared L3 cache. The
//! entries are the same; only where they are stored changed.
//!
//! **A summary in front of it.** In Z-order every aligned 8x8x8 cube of
//! colors is 512 consecutive entries, and most cubes hold one value (on a
//! real model 25,587 of the 32,768). A 32 KiB summary holds that value per
//! cube, or [`MIXED`] where the entries differ, and stays in the core's
//! cache. A pixel whose cube is uniform reads the summary only; the others
//! read the table as before. On real frames 56% of pixels fall in uniform
//! cubes, and a frame classifies in 3.2 instead of 4.6 ns a pixel when the
//! decode and encode have just evicted the table from the cache
//! (docs/benchmarks.md). The answers are the table's by construction: a
//! uniform cube's value is every one of its entries.

use super::adaboost::Model;
use image::RgbImage;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Entries in the table: one per 24-bit RGB color.
pub const TABLE_LEN: usize = 1 << 24;
/// Entries in an aligned 8x8x8 cube of colors: consecutive in Z-order.
const CUBE_LEN: usize = 512;
/// Cubes in the table.
const CUBES: usize = TABLE_LEN / CUBE_LEN;
/// A cube summary entry for a cube whose entries differ. A cube of
/// uniform 255 is marked so too and reads the table, which is still right.
const MIXED: u8 = 255;

/// η quantized to a byte, `round(255 η)`.
pub fn quantize_eta(eta: f32) -> u8 {
    (eta.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The byte threshold `q_τ` that stands for the probability threshold τ,
/// in `1..=255` so that both decisions can be represented.
pub fn threshold_q(eta_threshold: f32) -> u8 {
    quantize_eta(eta_threshold).max(1)
}

/// The table entry for η: its quantization, moved to the correct side of
/// `q_τ` when rounding crossed it.
pub fn table_entry(eta: f32, eta_threshold: f32, threshold_q: u8) -> u8 {
    let q = quantize_eta(eta);
    let marker = eta >= eta_threshold;
    if marker && q < threshold_q {
        threshold_q
    } else if !marker && q >= threshold_q {
        threshold_q - 1
    } else {
        q
    }
}

/// Why a table could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("eta threshold must be strictly between 0 and 1, got {0}")]
    BadThreshold(f32),
}

/// η for every RGB color, thresholded without error at τ.
pub struct EtaTable {
    model: Arc<Model>,
    eta_threshold: f32,
    threshold_q: u8,
    q: Box<[u8; TABLE_LEN]>,
    /// Per aligned 8x8x8 cube, its entries' one value, or [`MIXED`].
    cubes: Box<[u8; CUBES]>,
    build_time: Duration,
}

impl std::fmt::Debug for EtaTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EtaTable")
            .field("eta_threshold", &self.eta_threshold)
            .field("threshold_q", &self.threshold_q)
            .field("size_bytes", &self.size_bytes())
            .field("build_time", &self.build_time)
            .finish_non_exhaustive()
    }
}

/// `SPREAD[x]`: the 8 bits of `x` moved to bits 0, 3, 6, ..., 21.
static SPREAD: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut x = 0;
    while x < 256 {
        let mut bit = 0;
        while bit < 8 {
            t[x] |= ((x as u32 >> bit) & 1) << (3 * bit);
            bit += 1;
        }
        x += 1;
    }
    t
};

/// The table index of a color: its Morton code (see the module docs), red
/// in the highest bit of every triple.
#[inline(always)]
fn index(r: u8, g: u8, b: u8) -> usize {
    (SPREAD[r as usize] << 2 | SPREAD[g as usize] << 1 | SPREAD[b as usize]) as usize
}

/// The color at table index `i`, the inverse of [`index`].
fn color_at(i: usize) -> [u8; 3] {
    let compact = |v: usize| (0..8).fold(0u8, |acc, bit| acc | (((v >> (3 * bit)) & 1) as u8) << bit);
    [compact(i >> 2), compact(i >> 1), compact(i)]
}

impl EtaTable {
    /// Evaluates the exact model on all 2²⁴ colors (in parallel).
    pub fn build(model: Arc<Model>, eta_threshold: f32) -> Result<Self, TableError> {
        if !(eta_threshold > 0.0 && eta_threshold < 1.0) {
            return Err(TableError::BadThreshold(eta_threshold));
        }
        let started = Instant::now();
        let tq = threshold_q(eta_threshold);
        let mut q: Box<[u8; TABLE_LEN]> =
            vec![0u8; TABLE_LEN].into_boxed_slice().try_into().expect("the vector has TABLE_LEN bytes");
        const CHUNK: usize = 1 << 16;
        q.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
            for (k, entry) in chunk.iter_mut().enumerate() {
                *entry = table_entry(model.eta(color_at(c * CHUNK + k)), eta_threshold, tq);
            }
        });
        let cubes = summarize(&q);
        Ok(Self { model, eta_threshold, threshold_q: tq, q, cubes, build_time: started.elapsed() })
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// τ the table was built for.
    pub fn eta_threshold(&self) -> f32 {
        self.eta_threshold
    }
    /// `q_τ`: a pixel is a marker pixel when its entry is at least this.
    pub fn threshold_q(&self) -> u8 {
        self.threshold_q
    }
    /// Memory held by the table, bytes.
    pub fn size_bytes(&self) -> usize {
        TABLE_LEN + CUBES
    }
    /// Wall-clock time [`EtaTable::build`] took.
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// Quantized η of one color.
    pub fn lookup(&self, rgb: [u8; 3]) -> u8 {
        self.q[index(rgb[0], rgb[1], rgb[2])]
    }

    /// Writes the quantized η of every pixel of `image` into `out`
    /// (row-major, `width * height` bytes), in parallel over rows.
    pub fn classify_into(&self, image: &RgbImage, out: &mut [u8]) {
        let width = image.width() as usize;
        if width == 0 {
            return;
        }
        let (table, cubes): (&[u8; TABLE_LEN], &[u8; CUBES]) = (&self.q, &self.cubes);
        out.par_chunks_mut(width).zip(image.as_raw().par_chunks(width * 3)).for_each(|(o, px)| {
            for (q, p) in o.iter_mut().zip(px.chunks_exact(3)) {
                let i = index(p[0], p[1], p[2]);
                let cube = cubes[i / CUBE_LEN];
                *q = if cube != MIXED { cube } else { table[i] };
            }
        });
    }
}

/// The cube summary of `q`: each aligned 8x8x8 cube's one value, or
/// [`MIXED`] where its entries differ.
fn summarize(q: &[u8; TABLE_LEN]) -> Box<[u8; CUBES]> {
    let mut cubes: Box<[u8; CUBES]> =
        vec![MIXED; CUBES].into_boxed_slice().try_into().expect("the vector has CUBES bytes");
    cubes.par_iter_mut().zip(q.par_chunks(CUBE_LEN)).for_each(|(cube, entries)| {
        if entries.iter().all(|&e| e == entries[0]) {
            *cube = entries[0];
        }
    });
    cubes
}

/// The same map as [`EtaTable::classify_into`], from the exact model
/// evaluated per pixel (for comparison and benchmarks).
pub fn classify_exact_into(model: &Model, eta_threshold: f32, image: &RgbImage, out: &mut [u8]) {
    let width = image.width() as usize;
    if width == 0 {
        return;
    }
    let tq = threshold_q(eta_threshold);
    out.par_chunks_mut(width).zip(image.as_raw().par_chunks(width * 3)).for_each(|(o, px)| {
        for (q, p) in o.iter_mut().zip(px.chunks_exact(3)) {
            *q = table_entry(model.eta([p[0], p[1], p[2]]), eta_threshold, tq);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::test_support::{NUDGED_COLOR, shared_table, smooth_model};
    use rand::{Rng, SeedableRng};

    #[test]
    fn entries_are_on_the_right_side_of_the_threshold() {
        for tau in [0.5f32, 0.31, 0.3, 0.9, 0.01] {
            let tq = threshold_q(tau);
            for i in 0..=10_000 {
                let eta = i as f32 / 10_000.0;
                let q = table_entry(eta, tau, tq);
                assert_eq!(q >= tq, eta >= tau, "tau {tau} eta {eta} q {q} q_tau {tq}");
                assert!((q as f32 - eta * 255.0).abs() <= 1.5, "entry {q} too far from eta {eta}");
            }
        }
        // Rounding alone would flip here: round(0.3099 * 255) = 79 = q_0.31.
        assert_eq!(threshold_q(0.31), 79);
        assert_eq!(quantize_eta(0.3099), 79);
        assert_eq!(table_entry(0.3099, 0.31, 79), 78);
    }

    #[test]
    fn no_decision_flips_on_random_colors_and_at_an_awkward_threshold() {
        let table = shared_table();
        let model = table.model();
        let tq = table.threshold_q();
        // The color plain rounding would misclassify is below q_tau in the table.
        let eta = model.eta(NUDGED_COLOR);
        assert!(eta < table.eta_threshold() && quantize_eta(eta) >= tq);
        assert_eq!(table.lookup(NUDGED_COLOR), tq - 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut markers = 0;
        for _ in 0..200_000 {
            let rgb: [u8; 3] = rng.random();
            let q = table.lookup(rgb);
            let eta = model.eta(rgb);
            assert_eq!(q >= tq, eta >= table.eta_threshold(), "{rgb:?}: q {q} eta {eta}");
            markers += (q >= tq) as u32;
        }
        assert!(markers > 1000 && markers < 199_000, "the test model must split colors: {markers}");
    }

    #[test]
    fn table_map_equals_exact_map_on_an_image() {
        let table = shared_table();
        let img = RgbImage::from_fn(97, 53, |x, y| image::Rgb([(x * 5) as u8, (y * 4 + x) as u8, (x * y) as u8]));
        let mut via_table = vec![0; 97 * 53];
        let mut exact = vec![0; 97 * 53];
        table.classify_into(&img, &mut via_table);
        classify_exact_into(table.model(), table.eta_threshold(), &img, &mut exact);
        assert_eq!(via_table, exact);
        assert!(table.build_time() > Duration::ZERO);
        assert_eq!(table.size_bytes(), (16 << 20) + (32 << 10));
    }

    #[test]
    fn the_z_order_index_is_a_bijection_with_neighbours_on_one_line() {
        let mut seen = vec![false; TABLE_LEN];
        for r in 0..=255u8 {
            for g in 0..=255u8 {
                for b in 0..=255u8 {
                    let i = index(r, g, b);
                    assert!(!seen[i], "{r} {g} {b}");
                    seen[i] = true;
                    if (r & 7, g & 7, b) == (3, 5, 7) {
                        assert_eq!(color_at(i), [r, g, b]);
                    }
                }
            }
        }
        assert_eq!(index(255, 255, 255), TABLE_LEN - 1);
        // An aligned 4x4x4 cube of colors is one 64-byte line.
        let lines: std::collections::HashSet<usize> =
            (0..64).map(|k| index(100 + (k >> 4) as u8, 40 + ((k >> 2) & 3) as u8, 8 + (k & 3) as u8) / 64).collect();
        assert_eq!(lines.len(), 1);
    }

    #[test]
    fn a_cube_is_summarized_by_its_one_value_or_marked_mixed() {
        let table = shared_table();
        let (mut uniform, mut mixed) = (0, 0);
        for (c, &summary) in table.cubes.iter().enumerate() {
            let entries = &table.q[c * CUBE_LEN..(c + 1) * CUBE_LEN];
            if summary == MIXED {
                mixed += 1;
                assert!(entries[0] == MIXED || entries.iter().any(|&e| e != entries[0]), "cube {c}");
            } else {
                uniform += 1;
                assert!(entries.iter().all(|&e| e == summary), "cube {c}");
            }
        }
        assert!(uniform > 1000 && mixed > 100, "the test model must have both: {uniform} uniform, {mixed} mixed");
        // Every color of the cube holds the cube's index bits above the low nine.
        for rgb in [[0u8, 0, 0], [7, 7, 7], [8, 0, 0], [200, 17, 99], [255, 255, 255]] {
            let c = index(rgb[0], rgb[1], rgb[2]) / CUBE_LEN;
            let corner = index(rgb[0] & !7, rgb[1] & !7, rgb[2] & !7);
            assert_eq!(corner, c * CUBE_LEN, "{rgb:?}");
        }
    }

    #[test]
    fn classifying_through_the_summary_gives_every_pixel_its_entry() {
        let table = shared_table();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Random colors, and smooth runs that stay inside cubes and cross them.
        let img = RgbImage::from_fn(256, 64, |x, y| {
            if y < 32 {
                image::Rgb(rng.random())
            } else {
                image::Rgb([(x / 2 + y) as u8, (x * 3 / 4) as u8, (255 - x) as u8])
            }
        });
        let mut out = vec![0; 256 * 64];
        table.classify_into(&img, &mut out);
        for (q, p) in out.iter().zip(img.pixels()) {
            assert_eq!(*q, table.lookup(p.0), "{p:?}");
        }
    }

    #[test]
    fn threshold_must_be_a_probability() {
        let m = Arc::new(smooth_model());
        assert_eq!(EtaTable::build(m.clone(), 0.0).unwrap_err(), TableError::BadThreshold(0.0));
        assert!(EtaTable::build(m, f32::NAN).is_err());
    }
}
