//! Sine and cosine of a particle's heading θ (paper eq. 13: `x' = x +
//! s'·cos θ'·t`, `y' = y + s'·sin θ'·t`), once per particle per frame.
//!
//! θ is always in `[0, 2π)` ([`super::particle`] wraps it), so the range
//! reduction is two reflections, and a short polynomial then gives both
//! values within 3e-7 of the exact ones (tested). That moves a particle by
//! less than 1e-5 px at any speed the tracker allows, against libm's
//! `sincosf`, which cost a tenth of a particle's time (about 20 ns; this is
//! about 3, branch-free).

use std::f32::consts::{FRAC_PI_2, PI};

/// `(sin θ, cos θ)` for `theta_rad` in `[0, 2π)`. Outside that range the
/// result is not the sine and cosine (but finite for finite input).
#[inline(always)]
pub fn sin_cos(theta_rad: f32) -> (f32, f32) {
    // t in [-π, π): sin θ = -sin t, cos θ = -cos t.
    let t = theta_rad - PI;
    // Into [-π/2, π/2]: sin t = sin(±π - t), cos t = -cos(±π - t).
    let (x, cos_sign) = if t > FRAC_PI_2 {
        (PI - t, -1.0)
    } else if t < -FRAC_PI_2 {
        (-PI - t, -1.0)
    } else {
        (t, 1.0)
    };
    let x2 = x * x;
    // Taylor series to x^11 and x^12: truncation below 6e-8 on [-π/2, π/2].
    let sin = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0 + x2 * (-1.0 / 39_916_800.0))))));
    let cos = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0
                    + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0 + x2 * (1.0 / 479_001_600.0))))));
    (-sin, -cos * cos_sign)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::TAU;

    #[test]
    fn within_3e_7_of_the_exact_values_over_the_whole_turn() {
        let n = 200_000;
        let mut worst = 0.0f64;
        let angles = (0..n).map(|k| k as f32 / n as f32 * TAU).chain([
            0.0,
            FRAC_PI_2,
            PI,
            3.0 * FRAC_PI_2,
            TAU.next_down(),
            FRAC_PI_2.next_up(),
            (3.0 * FRAC_PI_2).next_down(),
        ]);
        for theta in angles {
            let (s, c) = sin_cos(theta);
            let (es, ec) = f64::from(theta).sin_cos();
            worst = worst.max((f64::from(s) - es).abs()).max((f64::from(c) - ec).abs());
        }
        assert!(worst < 3e-7, "worst error {worst:e}");
    }

    #[test]
    fn quadrants_have_the_right_signs() {
        for (theta, sin, cos) in [(0.3f32, 1.0, 1.0), (2.0, 1.0, -1.0), (3.5, -1.0, -1.0), (5.5, -1.0, 1.0)] {
            let (s, c) = sin_cos(theta);
            assert!(s * sin > 0.0 && c * cos > 0.0, "θ {theta}: {s} {c}");
        }
    }
}
