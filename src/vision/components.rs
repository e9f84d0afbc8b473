//! Connected components of marker pixels (paper 8.1).
//!
//! The paper groups adjacent marker pixels recursively; recursion over a
//! frame-sized blob would overflow the stack, so this is the two-pass
//! run-based union-find instead: each row is cut into runs of marker
//! pixels, a run is united with every run of the row above it touches, and
//! a second pass over the runs sums the statistics per root. Memory is per
//! run, not per pixel, and no label image is written.
//!
//! Connectivity is **8-connected**: diagonal neighbors belong to the same
//! component. A marker seen through blur and a threshold can be joined
//! only at a corner, and merging more pixels leans towards covering faces.

use crate::geometry::{MarkerBox, PixelRect};

/// One connected component of pixels with `q >= threshold`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component {
    /// Number of pixels.
    pub pixels: u32,
    /// Bounding box in whole pixels (exclusive ends).
    pub bounds: PixelRect,
    /// Sums of the pixels' column and row indices (for the centroid).
    pub sum_x: u64,
    pub sum_y: u64,
    /// Sum of the pixels' quantized η (`q`, 0..=255).
    pub eta_sum_q: u64,
}

impl Component {
    /// Mean of the pixel centers, in pixels.
    pub fn centroid(&self) -> (f32, f32) {
        let n = self.pixels.max(1) as f64;
        ((self.sum_x as f64 / n + 0.5) as f32, (self.sum_y as f64 / n + 0.5) as f32)
    }

    /// Mean η over the pixels, in `[0, 1]`.
    pub fn mean_eta(&self) -> f32 {
        (self.eta_sum_q as f64 / (self.pixels.max(1) as f64 * 255.0)) as f32
    }

    pub fn bbox(&self) -> MarkerBox {
        self.bounds.to_box()
    }
}

/// A horizontal run of marker pixels `x0..x1` in row `y`.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: u32,
    x0: u32,
    x1: u32,
    eta_sum_q: u64,
}

/// Finds components; keeps its buffers across frames.
#[derive(Debug, Default, Clone)]
pub struct ComponentFinder {
    runs: Vec<Run>,
    parent: Vec<u32>,
    slot: Vec<u32>,
}

const NO_SLOT: u32 = u32::MAX;

impl ComponentFinder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Replaces `out` with the components of the pixels of the row-major
    /// `width`-wide map `q` whose value is at least `threshold_q`, in order
    /// of their first pixel (top to bottom, left to right).
    pub fn find(&mut self, q: &[u8], width: u32, threshold_q: u8, out: &mut Vec<Component>) {
        out.clear();
        self.runs.clear();
        self.parent.clear();
        let w = width as usize;
        if w == 0 {
            return;
        }
        let mut prev = 0..0;
        for (y, row) in q.chunks_exact(w).enumerate() {
            let start = self.runs.len();
            // Most rows of a frame hold no marker pixel: a vectorized max skips them.
            if row.iter().copied().max().unwrap_or(0) >= threshold_q {
                self.push_runs(row, y as u32, threshold_q);
            }
            let cur = start..self.runs.len();
            self.unite_with_previous_row(prev.clone(), cur.clone());
            prev = cur;
        }
        self.collect(out);
    }

    /// Replaces `out` with the runs `(row, x0, x1)` (exclusive end) of
    /// component `index` of the last [`ComponentFinder::find`], top to
    /// bottom. O(runs of the whole frame); for the few components whose
    /// shape is looked at more closely.
    pub fn runs_of(&mut self, index: usize, out: &mut Vec<(u32, u32, u32)>) {
        out.clear();
        for i in 0..self.runs.len() {
            let root = self.find_root(i as u32) as usize;
            if self.slot.get(root).is_some_and(|&s| s as usize == index) {
                let r = self.runs[i];
                out.push((r.y, r.x0, r.x1));
            }
        }
    }

    fn push_runs(&mut self, row: &[u8], y: u32, threshold_q: u8) {
        let mut x = 0;
        while x < row.len() {
            if row[x] < threshold_q {
                x += 1;
                continue;
            }
            let x0 = x;
            let mut sum = 0u64;
            while x < row.len() && row[x] >= threshold_q {
                sum += row[x] as u64;
                x += 1;
            }
            self.parent.push(self.runs.len() as u32);
            self.runs.push(Run { y, x0: x0 as u32, x1: x as u32, eta_sum_q: sum });
        }
    }

    /// Unites each run of the current row with the runs of the previous row
    /// that touch it, diagonals included: `[a0, a1)` touches `[b0, b1)` when
    /// `a0 <= b1 && b0 <= a1`. Both rows are sorted by `x0`.
    fn unite_with_previous_row(&mut self, prev: std::ops::Range<usize>, cur: std::ops::Range<usize>) {
        let mut i = prev.start;
        for j in cur {
            let b = self.runs[j];
            while i < prev.end && self.runs[i].x1 < b.x0 {
                i += 1;
            }
            let mut k = i;
            while k < prev.end && self.runs[k].x0 <= b.x1 {
                self.union(k as u32, j as u32);
                k += 1;
            }
        }
    }

    fn find_root(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let grandparent = self.parent[self.parent[i as usize] as usize];
            self.parent[i as usize] = grandparent; // path halving
            i = grandparent;
        }
        i
    }

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find_root(a), self.find_root(b));
        if ra != rb {
            // The earlier run is the root, so roots follow scan order.
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }

    fn collect(&mut self, out: &mut Vec<Component>) {
        self.slot.clear();
        self.slot.resize(self.runs.len(), NO_SLOT);
        for i in 0..self.runs.len() {
            let root = self.find_root(i as u32) as usize;
            let r = self.runs[i];
            let len = (r.x1 - r.x0) as u64;
            let sum_x = (r.x0 as u64 + r.x1 as u64 - 1) * len / 2;
            if self.slot[root] == NO_SLOT {
                self.slot[root] = out.len() as u32;
                out.push(Component {
                    pixels: 0,
                    bounds: PixelRect { x0: r.x0, y0: r.y, x1: r.x1, y1: r.y + 1 },
                    sum_x: 0,
                    sum_y: 0,
                    eta_sum_q: 0,
                });
            }
            let c = &mut out[self.slot[root] as usize];
            c.pixels += len as u32;
            c.sum_x += sum_x;
            c.sum_y += r.y as u64 * len;
            c.eta_sum_q += r.eta_sum_q;
            c.bounds.x0 = c.bounds.x0.min(r.x0);
            c.bounds.x1 = c.bounds.x1.max(r.x1);
            c.bounds.y1 = c.bounds.y1.max(r.y + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::collections::VecDeque;

    fn components(mask: &[u8], width: u32) -> Vec<Component> {
        let mut out = Vec::new();
        ComponentFinder::new().find(mask, width, 1, &mut out);
        out
    }

    /// Breadth-first flood fill with an explicit queue: (pixels, bounds, sum_x, sum_y).
    fn reference(mask: &[u8], w: usize, h: usize) -> Vec<(u32, PixelRect, u64, u64)> {
        let mut seen = vec![false; w * h];
        let mut out = Vec::new();
        for start in 0..w * h {
            if mask[start] == 0 || seen[start] {
                continue;
            }
            seen[start] = true;
            let mut queue = VecDeque::from([start]);
            let (mut n, mut sx, mut sy) = (0u32, 0u64, 0u64);
            let mut b = PixelRect { x0: u32::MAX, y0: u32::MAX, x1: 0, y1: 0 };
            while let Some(p) = queue.pop_front() {
                let (x, y) = (p % w, p / w);
                n += 1;
                sx += x as u64;
                sy += y as u64;
                b = PixelRect {
                    x0: b.x0.min(x as u32),
                    y0: b.y0.min(y as u32),
                    x1: b.x1.max(x as u32 + 1),
                    y1: b.y1.max(y as u32 + 1),
                };
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            continue;
                        }
                        let q = ny as usize * w + nx as usize;
                        if mask[q] != 0 && !seen[q] {
                            seen[q] = true;
                            queue.push_back(q);
                        }
                    }
                }
            }
            out.push((n, b, sx, sy));
        }
        out
    }

    #[test]
    fn matches_a_flood_fill_on_random_masks() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut finder = ComponentFinder::new();
        let mut got = Vec::new();
        for trial in 0..40 {
            let (w, h) = (rng.random_range(1..50usize), rng.random_range(1..40usize));
            let density = rng.random_range(0.05..0.7);
            let mask: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(density) { 200 } else { 0 }).collect();
            finder.find(&mask, w as u32, 1, &mut got);
            let mut want = reference(&mask, w, h);
            let mut mine: Vec<_> = got.iter().map(|c| (c.pixels, c.bounds, c.sum_x, c.sum_y)).collect();
            want.sort_by_key(|c| (c.1.y0, c.1.x0, c.0));
            mine.sort_by_key(|c| (c.1.y0, c.1.x0, c.0));
            assert_eq!(mine, want, "trial {trial} ({w}x{h})");
            let total: u64 = got.iter().map(|c| c.eta_sum_q).sum();
            assert_eq!(total, mask.iter().map(|&v| v as u64).sum::<u64>());
        }
    }

    #[test]
    fn frame_sized_blob_is_one_component_without_recursion() {
        let (w, h) = (640u32, 480u32);
        let mask = vec![255u8; (w * h) as usize];
        let c = components(&mask, w);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].pixels, w * h);
        assert_eq!(c[0].bounds, PixelRect { x0: 0, y0: 0, x1: w, y1: h });
        assert_eq!(c[0].centroid(), (320.0, 240.0));
        assert_eq!(c[0].mean_eta(), 1.0);
    }

    #[test]
    fn diagonal_neighbors_join_and_a_checkerboard_is_one_component() {
        // 8-connected: (0,0) and (1,1) touch.
        assert_eq!(components(&[1, 0, 0, 1], 2).len(), 1);
        let (w, h) = (31usize, 17usize);
        let board: Vec<u8> = (0..w * h).map(|i| ((i % w + i / w) % 2 == 0) as u8).collect();
        let c = components(&board, w as u32);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].pixels as usize, board.iter().filter(|&&v| v == 1).count());
        // Two pixels two columns apart do not touch.
        assert_eq!(components(&[1, 0, 1], 3).len(), 2);
    }

    #[test]
    fn ring_with_a_hole_and_a_blob_inside() {
        let (w, h) = (40usize, 30usize);
        let mut m = vec![0u8; w * h];
        for y in 5..25 {
            for x in 5..35 {
                let border = !(7..23).contains(&y) || !(7..33).contains(&x);
                let inner = (12..18).contains(&y) && (15..25).contains(&x);
                m[y * w + x] = (border || inner) as u8;
            }
        }
        let c = components(&m, w as u32);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].bounds, PixelRect { x0: 5, y0: 5, x1: 35, y1: 25 });
        assert_eq!(c[0].pixels, 30 * 20 - 26 * 16);
        assert_eq!(c[1].pixels, 60);
    }

    #[test]
    fn one_pixel_wide_spiral_is_one_component() {
        let n = 201usize;
        let mut m = vec![0u8; n * n];
        // A square spiral inwards with a one-pixel gap between arms: arm
        // lengths n-1, n-1, n-1, n-3, n-3, n-5, n-5, ...
        let dirs = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)];
        let mut lens = vec![n as i64 - 1; 3];
        let mut l = n as i64 - 3;
        while l > 0 {
            lens.extend([l, l]);
            l -= 2;
        }
        let (mut x, mut y) = (0i64, 0i64);
        m[0] = 1;
        let mut painted = 1;
        for (i, len) in lens.into_iter().enumerate() {
            let (dx, dy) = dirs[i % 4];
            for _ in 0..len {
                x += dx;
                y += dy;
                let p = y as usize * n + x as usize;
                assert_eq!(m[p], 0, "spiral overlaps itself at ({x},{y})");
                m[p] = 1;
                painted += 1;
            }
        }
        let c = components(&m, n as u32);
        assert_eq!(c.len(), 1, "spiral split into {} parts", c.len());
        assert_eq!(c[0].pixels, painted);
        let want = reference(&m, n, n);
        assert_eq!(want.len(), 1);
    }

    #[test]
    fn threshold_selects_pixels() {
        let q = [10u8, 200, 127, 128, 255, 0];
        let mut out = Vec::new();
        ComponentFinder::new().find(&q, 6, 128, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].pixels, out[0].eta_sum_q), (1, 200));
        assert_eq!((out[1].pixels, out[1].eta_sum_q), (2, 383));
        ComponentFinder::new().find(&[], 0, 1, &mut out);
        assert!(out.is_empty());
    }
}
