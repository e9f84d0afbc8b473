//! One SIR particle filter (paper 9.1): advance every particle by the
//! transition model, weight it by the observation model, resample.
//!
//! # Resampling: systematic
//!
//! Systematic resampling draws one uniform offset `u ~ U[0, 1/N)` and takes
//! the particles under the points `u + k/N` of the cumulative weights. It is
//! O(N), unbiased (each particle is copied `N·w_i` times in expectation),
//! and its Monte Carlo variance is lower than multinomial resampling's, which
//! matters with a cloud this small for six dimensions. It uses one random
//! number per frame.
//!
//! # Reproducibility and parallelism
//!
//! Particles are processed in fixed chunks of [`CHUNK_PARTICLES`]; every
//! chunk gets its own ChaCha8 generator seeded from the filter's generator
//! in chunk order. The result is therefore the same whether rayon runs the
//! chunks on one thread or many. (xoshiro256++ was tried for the chunks: 3%
//! off the tracker's frame, and a different random stream that moved the
//! tracker's outputs; not worth it.)

use super::integral::IntegralImage;
use super::observation::score;
use super::particle::{Bounds, Motion, Particle};
use crate::geometry::MarkerBox;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::f32::consts::TAU;

/// Particles per independently seeded chunk (the unit of parallel work).
pub const CHUNK_PARTICLES: usize = 256;

/// A particle filter tracking one marker.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    id: u64,
    particles: Vec<Particle>,
    /// Resampling target, swapped with `particles` (no per-frame allocation).
    spare: Vec<Particle>,
    /// Observation scores of `particles`, in `[0, 1]`.
    weights: Vec<f32>,
    chunk_seeds: Vec<u64>,
    rng: ChaCha8Rng,
    best: Particle,
    best_score: f32,
}

impl ParticleFilter {
    /// A filter born at `bbox` (paper 9.2.4): every particle at the box, with
    /// heading uniform in `[0, 2π)` and speed uniform in `[0, max_speed]`.
    /// `rng` should be a stream of its own (the tracker derives it from the
    /// seed and the id). `count` is at least 1.
    pub fn born(
        id: u64,
        bbox: &MarkerBox,
        count: usize,
        max_speed_px_per_s: f32,
        bounds: &Bounds,
        mut rng: ChaCha8Rng,
    ) -> Self {
        let count = count.max(1);
        let max_speed = if max_speed_px_per_s.is_finite() { max_speed_px_per_s.max(0.0) } else { 0.0 };
        let mut at_box = Particle { x: bbox.x, y: bbox.y, w: bbox.w, h: bbox.h, theta_rad: 0.0, speed_px_per_s: 0.0 };
        bounds.enforce(&mut at_box);
        let particles: Vec<Particle> = (0..count)
            .map(|_| Particle {
                theta_rad: rng.random_range(0.0..TAU),
                speed_px_per_s: rng.random::<f32>() * max_speed,
                ..at_box
            })
            .collect();
        Self {
            id,
            spare: Vec::with_capacity(count),
            weights: vec![0.0; count],
            chunk_seeds: Vec::with_capacity(count.div_ceil(CHUNK_PARTICLES)),
            particles,
            rng,
            best: at_box,
            best_score: 0.0,
        }
    }

    pub fn id(&self) -> u64 {
        self.id
    }

    /// The particles (after the last resampling).
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// The highest-scoring particle of the last step (the birth state before one).
    pub fn best(&self) -> &Particle {
        &self.best
    }

    /// Box of [`ParticleFilter::best`], the filter's most likely state.
    pub fn best_box(&self) -> MarkerBox {
        self.best.bbox()
    }

    /// Highest observation score of the last step; the death test of 9.2.4
    /// compares it with γ₂.
    pub fn best_score(&self) -> f32 {
        self.best_score
    }

    /// Sets the score of the birth state (the tracker scores the detection box).
    pub(crate) fn set_birth_score(&mut self, s: f32) {
        self.best_score = s;
    }

    /// One SIR step on the frame behind `table`: advance, weight, pick the
    /// most likely particle, resample. A particle's weight is its score
    /// (eq. 18) raised to `weight_exponent` (1 = the paper; see
    /// [`TrackerParams::weight_exponent`]). Returns the best score.
    ///
    /// [`TrackerParams::weight_exponent`]: crate::params::TrackerParams::weight_exponent
    pub fn step(&mut self, table: &IntegralImage, motion: &Motion, weight_exponent: f32) -> f32 {
        self.chunk_seeds.clear();
        let chunks = self.particles.len().div_ceil(CHUNK_PARTICLES);
        for _ in 0..chunks {
            self.chunk_seeds.push(self.rng.random());
        }
        self.weights.resize(self.particles.len(), 0.0);
        self.particles
            .par_chunks_mut(CHUNK_PARTICLES)
            .zip(self.weights.par_chunks_mut(CHUNK_PARTICLES))
            .zip(self.chunk_seeds.par_iter())
            .for_each(|((parts, weights), &seed)| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                for (p, w) in parts.iter_mut().zip(weights.iter_mut()) {
                    motion.advance(p, &mut rng);
                    let s = score(table, &p.bbox());
                    let s = if s.is_finite() { s.max(0.0) } else { 0.0 };
                    *w = sharpen(s, weight_exponent);
                }
            });
        // The weight is monotone in the score, so its argmax is the best score's.
        let (best_index, _) = self
            .weights
            .iter()
            .copied()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |acc, (i, w)| if w > acc.1 { (i, w) } else { acc });
        self.best = self.particles[best_index];
        self.best_score = score(table, &self.best.bbox());
        let u: f64 = self.rng.random();
        systematic_resample(&self.particles, &self.weights, u, &mut self.spare);
        std::mem::swap(&mut self.particles, &mut self.spare);
        self.best_score
    }
}

/// `score^exponent`, with a fast path for whole exponents (the default is
/// 16): exponentiation by squaring, inlined (`powi` calls into the
/// compiler's runtime, a loop per particle).
#[inline]
fn sharpen(score: f32, exponent: f32) -> f32 {
    if exponent.fract() == 0.0 && (1.0..=32.0).contains(&exponent) {
        let (mut base, mut n, mut out) = (score, exponent as u32, 1.0f32);
        while n > 0 {
            if n & 1 == 1 {
                out *= base;
            }
            base *= base;
            n >>= 1;
        }
        out
    } else {
        score.powf(exponent)
    }
}

/// Systematic resampling of `particles` by `weights` into `out` (cleared
/// first), with offset `u` in `[0, 1)` scaled to the first of the `N`
/// strata. If every weight is 0 the particles are copied unchanged (the
/// tracker deletes such a filter anyway).
pub fn systematic_resample(particles: &[Particle], weights: &[f32], u: f64, out: &mut Vec<Particle>) {
    out.clear();
    let n = particles.len().min(weights.len());
    let total: f64 = weights[..n].iter().map(|&w| f64::from(w)).sum();
    if n == 0 || !(total > 0.0 && total.is_finite()) {
        out.extend_from_slice(&particles[..n]);
        return;
    }
    let step = total / n as f64;
    let mut target = u.clamp(0.0, 1.0 - f64::EPSILON) * step;
    let mut cumulative = 0.0;
    let mut i = 0;
    for (p, &w) in particles[..n].iter().zip(&weights[..n]) {
        cumulative += f64::from(w);
        while target < cumulative && i < n {
            out.push(*p);
            target += step;
            i += 1;
        }
    }
    // Rounding can leave the last stratum unfilled; the last particle with
    // weight takes it.
    if out.len() < n {
        let last = particles[..n].iter().zip(&weights[..n]).rev().find(|(_, w)| **w > 0.0).map(|(p, _)| *p);
        let fill = last.unwrap_or(particles[n - 1]);
        out.resize(n, fill);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::vision::EtaMap;

    fn tagged(n: usize) -> Vec<Particle> {
        (0..n).map(|i| Particle { x: i as f32, y: 0.0, w: 1.0, h: 1.0, theta_rad: 0.0, speed_px_per_s: 0.0 }).collect()
    }

    #[test]
    fn systematic_resampling_copies_in_proportion_to_weight() {
        let parts = tagged(4);
        let mut out = Vec::new();
        systematic_resample(&parts, &[0.0, 3.0, 1.0, 0.0], 0.5, &mut out);
        let xs: Vec<f32> = out.iter().map(|p| p.x).collect();
        assert_eq!(xs, vec![1.0, 1.0, 1.0, 2.0]);
        // Every offset gives each particle floor or ceil of N·w copies.
        for k in 0..20 {
            systematic_resample(&parts, &[0.1, 0.2, 0.3, 0.4], k as f64 / 20.0, &mut out);
            assert_eq!(out.len(), 4);
            for (i, w) in [0.1f32, 0.2, 0.3, 0.4].iter().enumerate() {
                let copies = out.iter().filter(|p| p.x == i as f32).count() as f32;
                assert!((copies - 4.0 * w).abs() < 1.0, "particle {i}: {copies} copies at u {k}");
            }
        }
    }

    #[test]
    fn resampling_all_zero_weights_keeps_the_particles() {
        let parts = tagged(5);
        let mut out = Vec::new();
        systematic_resample(&parts, &[0.0; 5], 0.3, &mut out);
        assert_eq!(out, parts);
        systematic_resample(&parts, &[f32::NAN, 1.0, 0.0, 0.0, 0.0], 0.3, &mut out);
        assert_eq!(out, parts, "a NaN total is treated like zero");
    }

    fn scene(x0: u32) -> IntegralImage {
        IntegralImage::from_eta(&EtaMap::from_fn(320, 240, |u, v| {
            if (x0..x0 + 40).contains(&u) && (100..118).contains(&v) { 240 } else { 10 }
        }))
    }

    fn new_filter(params: &Params, bounds: &Bounds, seed: u64) -> ParticleFilter {
        let bbox = MarkerBox::from_pixel_bounds(100, 100, 140, 118);
        ParticleFilter::born(1, &bbox, 2000, params.tracker.max_speed_px_per_s, bounds, ChaCha8Rng::seed_from_u64(seed))
    }

    /// Mean and worst center error, pixels, over 60 frames of a 40x18
    /// rectangle moving right at 20 px/s, 10 fps.
    fn track_errors(weight_exponent: f32, seed: u64) -> (f32, f32, f32) {
        let params = Params::default().scaled_to(320, 240);
        let bounds = Bounds::new(&params, 320, 240);
        let motion = Motion::new(&params, bounds, 0.1);
        let mut f = new_filter(&params, &bounds, seed);
        let (mut sum, mut worst, mut min_score) = (0.0f32, 0.0f32, 1.0f32);
        for k in 1..=60u32 {
            let s = f.step(&scene(100 + 2 * k), &motion, weight_exponent);
            let b = f.best_box();
            let truth = MarkerBox::from_pixel_bounds(100 + 2 * k, 100, 140 + 2 * k, 118);
            let e = (b.x - truth.x).hypot(b.y - truth.y);
            sum += e;
            worst = worst.max(e);
            min_score = min_score.min(s);
        }
        (sum / 60.0, worst, min_score)
    }

    #[test]
    fn filter_follows_a_moving_rectangle() {
        for seed in 0..3 {
            // The best reachable score is about 0.95 (η 240/255 inside, 10/255 around).
            let (mean, worst, min_score) = track_errors(16.0, seed);
            assert!(mean < 1.5 && worst < 4.0 && min_score > 0.8, "seed {seed}: {mean} {worst} {min_score}");
        }
    }

    #[test]
    fn sharpen_is_the_power_of_the_score() {
        for e in 1..=32 {
            for s in [0.0f32, 0.3, 0.77, 0.95, 1.0] {
                let (got, want) = (sharpen(s, e as f32), f64::from(s).powi(e));
                // Each squaring doubles the relative rounding error: about 2e-6 at 32.
                assert!((f64::from(got) - want).abs() <= 4e-6 * want.max(1e-30), "{s}^{e}: {got} vs {want}");
            }
        }
        // Fractional and out-of-range exponents take powf.
        assert!((sharpen(0.5, 2.5) - 0.5f32.powf(2.5)).abs() < 1e-7);
        assert!((sharpen(0.9, 40.0) - 0.9f32.powf(40.0)).abs() < 1e-7);
    }

    /// Why `weight_exponent` exists: with the paper's flat weights the
    /// cloud barely concentrates and the track wanders.
    #[test]
    fn sharpened_weights_track_tighter_than_the_papers_flat_ones() {
        let (mut flat, mut sharp) = (0.0, 0.0);
        for seed in 0..3 {
            flat += track_errors(1.0, seed).0;
            sharp += track_errors(16.0, seed).0;
        }
        assert!(flat > 2.0 * sharp, "flat {flat} vs sharp {sharp}");
    }

    #[test]
    fn steps_are_reproducible_and_thread_count_independent() {
        let params = Params::default().scaled_to(320, 240);
        let bounds = Bounds::new(&params, 320, 240);
        let motion = Motion::new(&params, bounds, 0.1);
        let run = |threads: usize, seed: u64| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut f = new_filter(&params, &bounds, seed);
                for k in 1..=3 {
                    f.step(&scene(100 + 4 * k), &motion, 8.0);
                }
                f.particles().to_vec()
            })
        };
        let one = run(1, 11);
        assert_eq!(one, run(2, 11));
        assert_eq!(one, run(3, 11));
        assert_ne!(one, run(1, 12));
    }
}
