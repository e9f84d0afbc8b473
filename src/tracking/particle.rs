//! The marker state and its transition model (paper 9.2.1-9.2.2, eqs. 12-13).
//!
//! # Transition (eq. 13)
//!
//! With `W ~ N(0, 1)` drawn independently per term and `t` the real time
//! since the previous frame in seconds:
//!
//! ```text
//! s'  = clamp(s + √t·σ_s·W, 0, s_max)      θ' = θ + σ_θ·√t·W
//! x'  = x + s'·cos θ'·t                    y' = y + s'·sin θ'·t
//! Δx' = Δx + √t·(σ_Δx·W + μ_Δx)            Δy' = Δy + √t·(σ_Δy·W + μ_Δy)
//! ```
//!
//! The position uses the new speed and heading (Euler integration as the
//! paper writes it). θ is kept in `[0, 2π)`, which changes nothing but
//! float precision over long runs.
//!
//! # Constraints (9.2.2, "enforce the width and height constraints")
//!
//! Every particle must satisfy the constraints of 8.1: `ζ₂ ≤ Δx/Δy ≤ ζ₃`
//! (eq. 11) and an area of at least ζ₁ pixels (a box that small cannot hold
//! a marker the detector would accept; without it a filter can shrink onto
//! a thin strip of marker color and live there forever, since a tiny box
//! inside a strip scores well). It must also have sides of at least
//! [`MIN_SIDE_PX`] and lie inside the frame.
//!
//! * Size: the size noise is redrawn (up to [`MAX_SIZE_REDRAWS`] times) until
//!   the aspect constraint holds, which samples the exact transition
//!   conditioned on the constraint (a truncated Gaussian); markers are far
//!   from the limits, so redraws are rare and cheap. If every draw fails, the
//!   longer side is shrunk to the limit (a rare, bounded fallback that never
//!   leaves the frame). Sides are clamped to `[MIN_SIDE_PX, frame size]` first.
//!   A box below ζ₁ pixels is then scaled up, keeping its aspect.
//! * Position: the center is clamped so the box lies inside the frame. This
//!   keeps the particle count fixed and costs nothing; its bias is a pile-up
//!   at the edge, which is where the visible part of a marker that is
//!   leaving the frame actually is.

use crate::geometry::MarkerBox;
use crate::params::Params;
use rand::Rng;
use rand_distr::StandardNormal;
use std::f32::consts::TAU;

/// Smallest box side a particle may have, pixels; keeps areas positive.
pub const MIN_SIDE_PX: f32 = 1.0;
/// How often the size noise is redrawn before the aspect fallback.
pub const MAX_SIZE_REDRAWS: u32 = 3;

/// One particle: the state `z = (x, y, Δx, Δy, θ, s)` of eq. 12.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Box center, pixels from the left edge.
    pub x: f32,
    /// Box center, pixels from the top edge.
    pub y: f32,
    /// Box width `Δx`, pixels.
    pub w: f32,
    /// Box height `Δy`, pixels.
    pub h: f32,
    /// Heading, radians in `[0, 2π)`, image axes (y down).
    pub theta_rad: f32,
    /// Speed, pixels per second, in `[0, s_max]`.
    pub speed_px_per_s: f32,
}

impl Particle {
    pub fn bbox(&self) -> MarkerBox {
        MarkerBox::new(self.x, self.y, self.w, self.h)
    }
}

/// The frame and shape limits every particle is held to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub width_px: f32,
    pub height_px: f32,
    /// ζ₂, the minimum of `Δx / Δy`.
    pub min_aspect: f32,
    /// ζ₃, the maximum of `Δx / Δy`.
    pub max_aspect: f32,
    /// ζ₁ in the frame's pixels: the least area of a box.
    pub min_area_px: f32,
}

impl Bounds {
    pub fn new(params: &Params, width: u32, height: u32) -> Self {
        Self {
            width_px: (width as f32).max(MIN_SIDE_PX),
            height_px: (height as f32).max(MIN_SIDE_PX),
            min_aspect: params.detector.zeta2(),
            max_aspect: params.detector.zeta3(),
            min_area_px: params.detector.zeta1_px(),
        }
    }

    /// Scales a box below ζ₁ up to ζ₁, keeping its aspect, then clamps it to
    /// the frame (which only a frame smaller than ζ₁ can undo).
    fn grow_to_min_area(&self, w: f32, h: f32) -> (f32, f32) {
        let area = w * h;
        if area >= self.min_area_px || area <= 0.0 {
            return (w, h);
        }
        let k = (self.min_area_px / area).sqrt();
        self.clamp_sides(w * k, h * k)
    }

    /// Clamps the sides to `[MIN_SIDE_PX, frame size]`.
    fn clamp_sides(&self, w: f32, h: f32) -> (f32, f32) {
        // max/min rather than clamp: never panics, and NaN becomes the minimum.
        let w = w.max(MIN_SIDE_PX).min(self.width_px.max(MIN_SIDE_PX));
        let h = h.max(MIN_SIDE_PX).min(self.height_px.max(MIN_SIDE_PX));
        (w, h)
    }

    fn aspect_ok(&self, w: f32, h: f32) -> bool {
        let a = w / h;
        a >= self.min_aspect && a <= self.max_aspect
    }

    /// Shrinks the longer side until the aspect constraint holds.
    fn shrink_to_aspect(&self, w: f32, h: f32) -> (f32, f32) {
        if w > self.max_aspect * h {
            (self.max_aspect * h, h)
        } else if w < self.min_aspect * h {
            (w, w / self.min_aspect)
        } else {
            (w, h)
        }
    }

    /// Moves the center so the box lies inside the frame (sides already clamped).
    fn clamp_center(&self, p: &mut Particle) {
        let clamp = |c: f32, half: f32, n: f32| if c.is_nan() { n / 2.0 } else { c.min(n - half).max(half) };
        p.x = clamp(p.x, p.w / 2.0, self.width_px);
        p.y = clamp(p.y, p.h / 2.0, self.height_px);
    }

    /// Makes any particle satisfy every constraint (used at birth).
    pub fn enforce(&self, p: &mut Particle) {
        let (w, h) = self.clamp_sides(p.w, p.h);
        let (w, h) = self.shrink_to_aspect(w, h);
        (p.w, p.h) = self.grow_to_min_area(w, h);
        self.clamp_center(p);
        p.theta_rad = wrap_angle(p.theta_rad);
        p.speed_px_per_s = if p.speed_px_per_s.is_nan() { 0.0 } else { p.speed_px_per_s.max(0.0) };
    }

    /// True when `p` satisfies every constraint (for tests and debugging).
    pub fn admits(&self, p: &Particle) -> bool {
        let eps = 1e-3;
        p.w >= MIN_SIDE_PX
            && p.h >= MIN_SIDE_PX
            && p.w <= self.width_px + eps
            && p.h <= self.height_px + eps
            && p.w / p.h >= self.min_aspect - 1e-5
            && p.w / p.h <= self.max_aspect + 1e-5
            && (p.w * p.h >= self.min_area_px * (1.0 - 1e-4)
                || p.w >= self.width_px - eps
                || p.h >= self.height_px - eps)
            && p.x - p.w / 2.0 >= -eps
            && p.x + p.w / 2.0 <= self.width_px + eps
            && p.y - p.h / 2.0 >= -eps
            && p.y + p.h / 2.0 <= self.height_px + eps
    }
}

fn wrap_angle(theta: f32) -> f32 {
    // One turn either way covers most steps without the slower remainder.
    if (0.0..TAU).contains(&theta) {
        return theta;
    } else if (-TAU..0.0).contains(&theta) && theta + TAU < TAU {
        return theta + TAU;
    } else if (TAU..2.0 * TAU).contains(&theta) {
        return theta - TAU;
    }
    let t = theta.rem_euclid(TAU);
    // rem_euclid can round up to exactly TAU; NaN (from a NaN input) becomes 0.
    if t.is_finite() && t < TAU { t } else { 0.0 }
}

/// Eq. 13 for one frame interval, with the noise scales precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    dt_s: f32,
    sqrt_dt: f32,
    sigma_w: f32,
    sigma_h: f32,
    mu_w: f32,
    mu_h: f32,
    sigma_speed: f32,
    sigma_theta: f32,
    max_speed: f32,
    pub bounds: Bounds,
}

impl Motion {
    /// The transition over `dt_s` seconds, with `params` already in the
    /// frame's pixel units ([`Params::scaled_to`]). `dt_s` must be finite
    /// and non-negative (the tracker guards it).
    pub fn new(params: &Params, bounds: Bounds, dt_s: f32) -> Self {
        let t = &params.tracker;
        let dt_s = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
        Self {
            dt_s,
            sqrt_dt: dt_s.sqrt(),
            sigma_w: t.sigma_dx_px,
            sigma_h: t.sigma_dy_px,
            mu_w: t.mu_dx_px,
            mu_h: t.mu_dy_px,
            sigma_speed: t.sigma_speed_px_per_s,
            sigma_theta: t.sigma_theta_rad,
            max_speed: t.max_speed_px_per_s.max(0.0),
            bounds,
        }
    }

    /// Advances `p` by one draw of the transition model, then enforces the
    /// constraints (see the module docs).
    pub fn advance<R: Rng + ?Sized>(&self, p: &mut Particle, rng: &mut R) {
        let r = self.sqrt_dt;
        let ws: f32 = rng.sample(StandardNormal);
        let wt: f32 = rng.sample(StandardNormal);
        p.speed_px_per_s = (p.speed_px_per_s + r * self.sigma_speed * ws).min(self.max_speed).max(0.0);
        p.theta_rad = wrap_angle(p.theta_rad + self.sigma_theta * r * wt);
        let (sin, cos) = p.theta_rad.sin_cos();
        p.x += p.speed_px_per_s * cos * self.dt_s;
        p.y += p.speed_px_per_s * sin * self.dt_s;

        let b = &self.bounds;
        let mut size = (MIN_SIDE_PX, MIN_SIDE_PX);
        let mut ok = false;
        for _ in 0..=MAX_SIZE_REDRAWS {
            let ww: f32 = rng.sample(StandardNormal);
            let wh: f32 = rng.sample(StandardNormal);
            let w = p.w + r * (self.sigma_w * ww + self.mu_w);
            let h = p.h + r * (self.sigma_h * wh + self.mu_h);
            size = b.clamp_sides(w, h);
            if b.aspect_ok(size.0, size.1) {
                ok = true;
                break;
            }
        }
        let (w, h) = if ok { size } else { b.shrink_to_aspect(size.0, size.1) };
        (p.w, p.h) = b.grow_to_min_area(w, h);
        b.clamp_center(p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    type Feature = fn(&Particle) -> f32;

    fn start() -> Particle {
        Particle { x: 1000.0, y: 1000.0, w: 100.0, h: 100.0, theta_rad: 3.0, speed_px_per_s: 150.0 }
    }

    fn big_bounds() -> Bounds {
        Bounds { width_px: 2000.0, height_px: 2000.0, min_aspect: 0.2, max_aspect: 5.0, min_area_px: 300.0 }
    }

    /// Mean and standard deviation of `f` over `n` one-step draws from `start()`.
    fn step_stats(motion: &Motion, n: usize, seed: u64, f: impl Fn(&Particle) -> f32) -> (f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let vals: Vec<f64> = (0..n)
            .map(|_| {
                let mut p = start();
                motion.advance(&mut p, &mut rng);
                f64::from(f(&p))
            })
            .collect();
        let mean = vals.iter().sum::<f64>() / n as f64;
        let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn doubling_dt_spreads_the_noise_terms_by_sqrt_two() {
        let mut params = Params::default();
        // A small heading noise keeps θ away from the wrap for the statistics.
        params.tracker.sigma_theta_rad = 0.5;
        let m1 = Motion::new(&params, big_bounds(), 0.1);
        let m2 = Motion::new(&params, big_bounds(), 0.2);
        let n = 20_000;
        let checks: [(&str, Feature); 4] = [
            ("width", |p| p.w - 100.0),
            ("height", |p| p.h - 100.0),
            ("speed", |p| p.speed_px_per_s - 150.0),
            ("heading", |p| p.theta_rad - 3.0),
        ];
        for (name, f) in checks {
            let (mean1, sd1) = step_stats(&m1, n, 7, f);
            let (mean2, sd2) = step_stats(&m2, n, 8, f);
            let ratio = sd2 / sd1;
            assert!((ratio - std::f64::consts::SQRT_2).abs() < 0.04, "{name}: sd ratio {ratio}");
            if name == "width" || name == "height" {
                // The bias μ·√t scales by √2 too: 12.5·√0.1 ≈ 3.95 px.
                assert!((mean1 - 12.5 * 0.1f64.sqrt()).abs() < 0.2, "{name}: mean {mean1}");
                assert!((mean2 / mean1 - std::f64::consts::SQRT_2).abs() < 0.1, "{name}: mean ratio");
            }
        }
        // Expected per-frame size noise at 10 fps: 25·√0.1 ≈ 7.9 px.
        let (_, sd) = step_stats(&m1, n, 9, |p| p.w);
        assert!((sd - 25.0 * 0.1f64.sqrt()).abs() < 0.2, "{sd}");
    }

    #[test]
    fn position_follows_speed_and_heading_with_linear_dt() {
        let mut params = Params::default();
        params.tracker.sigma_speed_px_per_s = 0.0;
        params.tracker.sigma_theta_rad = 0.0;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut p = Particle { theta_rad: 0.0, speed_px_per_s: 100.0, ..start() };
        Motion::new(&params, big_bounds(), 0.5).advance(&mut p, &mut rng);
        assert!((p.x - 1050.0).abs() < 1e-3 && (p.y - 1000.0).abs() < 1e-3, "{p:?}");
        let mut q = Particle { theta_rad: std::f32::consts::FRAC_PI_2, speed_px_per_s: 100.0, ..start() };
        Motion::new(&params, big_bounds(), 0.25).advance(&mut q, &mut rng);
        assert!((q.y - 1025.0).abs() < 1e-3 && (q.x - 1000.0).abs() < 1e-3, "{q:?}");
    }

    #[test]
    fn every_particle_satisfies_the_constraints() {
        let params = Params::default();
        let bounds = Bounds::new(&params, 160, 120);
        // Long intervals and extreme starts push against every limit.
        let motion = Motion::new(&params, bounds, 2.0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let starts = [
            Particle { x: 1.0, y: 1.0, w: 2.0, h: 9.0, theta_rad: 0.0, speed_px_per_s: 300.0 },
            Particle { x: 159.0, y: 60.0, w: 150.0, h: 31.0, theta_rad: 1.0, speed_px_per_s: 0.0 },
            Particle { x: 80.0, y: 119.0, w: 20.0, h: 110.0, theta_rad: 6.0, speed_px_per_s: 50.0 },
        ];
        for s in starts {
            let mut p = s;
            for _ in 0..500 {
                motion.advance(&mut p, &mut rng);
                assert!(bounds.admits(&p), "{p:?}");
                assert!((0.0..TAU).contains(&p.theta_rad));
                assert!((0.0..=300.0).contains(&p.speed_px_per_s));
            }
        }
    }

    #[test]
    fn boxes_below_zeta_1_grow_to_it_with_their_aspect() {
        let bounds = Bounds { width_px: 640.0, height_px: 480.0, min_aspect: 0.2, max_aspect: 5.0, min_area_px: 300.0 };
        let mut p = Particle { x: 100.0, y: 100.0, w: 4.0, h: 10.0, theta_rad: 0.0, speed_px_per_s: 0.0 };
        bounds.enforce(&mut p);
        assert!((p.w * p.h - 300.0).abs() < 0.5, "{p:?}");
        assert!((p.w / p.h - 0.4).abs() < 1e-4, "{p:?}");
        let params = Params::default();
        let motion = Motion::new(&params, Bounds::new(&params, 640, 480), 0.1);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let mut q = Particle { w: 3.0, h: 3.0, ..p };
            motion.advance(&mut q, &mut rng);
            assert!(q.w * q.h >= 299.9, "{q:?}");
        }
    }

    #[test]
    fn enforce_repairs_any_state() {
        let bounds = Bounds { width_px: 100.0, height_px: 80.0, min_aspect: 0.2, max_aspect: 5.0, min_area_px: 300.0 };
        for mut p in [
            Particle { x: -50.0, y: 500.0, w: 1000.0, h: 0.0, theta_rad: -1.0, speed_px_per_s: -3.0 },
            Particle { x: f32::NAN, y: 5.0, w: f32::NAN, h: 70.0, theta_rad: f32::NAN, speed_px_per_s: f32::NAN },
            Particle { x: 50.0, y: 40.0, w: 4.0, h: 60.0, theta_rad: 100.0, speed_px_per_s: 10.0 },
        ] {
            bounds.enforce(&mut p);
            assert!(bounds.admits(&p), "{p:?}");
        }
    }
}
