//! Rasterizing solid ellipses (paper section 5: "solid ellipsoidal overlays").
//!
//! A pixel is painted when the ellipse touches any part of its square, not
//! only its center: rounding always goes towards covering more. The same
//! rasterizer produces the coverage mask the evaluation uses, so "covered"
//! means exactly "painted".

use crate::codec::{Yuv420, rgb_to_ycbcr};
use crate::geometry::Ellipse;
use image::{Rgb, RgbImage};

/// Calls `span(row, x0, x1)` for every row the ellipse touches, with the
/// columns `x0..x1` (exclusive end) it touches in that row, clipped to a
/// `width` x `height` frame. Rows come in increasing order; empty and
/// degenerate ellipses (zero, negative or non-finite sizes) produce nothing.
pub fn for_each_ellipse_span(e: &Ellipse, width: u32, height: u32, mut span: impl FnMut(u32, u32, u32)) {
    let finite = e.x.is_finite() && e.y.is_finite() && e.rx.is_finite() && e.ry.is_finite();
    if !finite || e.rx <= 0.0 || e.ry <= 0.0 || width == 0 || height == 0 {
        return;
    }
    let (cx, cy, rx, ry) = (e.x as f64, e.y as f64, e.rx as f64, e.ry as f64);
    let row0 = (cy - ry).floor().max(0.0);
    let row1 = (cy + ry).ceil().min(height as f64);
    if row0 >= row1 {
        return;
    }
    for v in row0 as u32..row1 as u32 {
        // The row covers y in [v, v+1]; its widest chord is at the y closest to the center.
        let y_near = cy.clamp(v as f64, v as f64 + 1.0);
        let t = (y_near - cy) / ry;
        let q = 1.0 - t * t;
        if q < 0.0 {
            continue;
        }
        let half = rx * q.sqrt();
        let x0 = (cx - half).floor().max(0.0);
        let x1 = (cx + half).ceil().min(width as f64);
        // A zero-width chord still touches the pixel it lies in.
        let x1 = if x1 <= x0 && (cx - half) >= 0.0 && (cx - half) < width as f64 { x0 + 1.0 } else { x1 };
        if x0 < x1 {
            span(v, x0 as u32, x1 as u32);
        }
    }
}

/// Paints every ellipse as a solid `color` into `image`, clipped at the edges.
pub fn paint_ellipses_mut(image: &mut RgbImage, ellipses: &[Ellipse], color: Rgb<u8>) {
    let (width, height) = image.dimensions();
    let stride = width as usize * 3;
    let buf: &mut [u8] = image.as_mut();
    for e in ellipses {
        for_each_ellipse_span(e, width, height, |row, x0, x1| {
            let start = row as usize * stride + x0 as usize * 3;
            let end = row as usize * stride + x1 as usize * 3;
            for px in buf[start..end].chunks_exact_mut(3) {
                px.copy_from_slice(&color.0);
            }
        });
    }
}

/// Paints every ellipse as a solid `color` into YCbCr planes: the luma of
/// exactly the pixels [`paint_ellipses_mut`] paints, and the chroma of
/// every 2x2 block that holds one of them (rounded outwards: a block half
/// inside takes the mask's color whole, where an RGB paint would leave the
/// encoder to average it with the face). The luma padding of an odd-sized
/// frame then repeats the painted edge ([`Yuv420::repeat_edges_into_padding`]),
/// so no unpainted camera pixel rides along in it.
pub fn paint_ellipses_yuv420(planes: &mut Yuv420, ellipses: &[Ellipse], color: Rgb<u8>) {
    let (width, height) = planes.dimensions();
    let [y, cb, cr] = rgb_to_ycbcr(color);
    let (ys, cs) = (planes.luma_stride(), planes.chroma_stride());
    let (y_plane, cb_plane, cr_plane) = planes.planes_mut();
    for e in ellipses {
        for_each_ellipse_span(e, width, height, |row, x0, x1| {
            let (row, x0, x1) = (row as usize, x0 as usize, x1 as usize);
            y_plane[row * ys + x0..row * ys + x1].fill(y);
            let (c0, c1) = (row / 2 * cs + x0 / 2, row / 2 * cs + x1.div_ceil(2));
            cb_plane[c0..c1].fill(cb);
            cr_plane[c0..c1].fill(cr);
        });
    }
    planes.repeat_edges_into_padding();
}

/// The pixels the ellipses cover, row-major, `true` = painted.
pub fn ellipse_coverage(width: u32, height: u32, ellipses: &[Ellipse]) -> Vec<bool> {
    let mut mask = vec![false; width as usize * height as usize];
    for e in ellipses {
        for_each_ellipse_span(e, width, height, |row, x0, x1| {
            let base = row as usize * width as usize;
            mask[base + x0 as usize..base + x1 as usize].fill(true);
        });
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The planes paint the same luma as the RGB paint, and the chroma of
    /// every block that holds a painted pixel; nothing else.
    #[test]
    fn planes_are_painted_where_rgb_is_and_blocks_round_outwards() {
        let img = RgbImage::from_fn(37, 23, |x, y| Rgb([(x * 7) as u8, (y * 11) as u8, 180]));
        let es =
            [Ellipse::new(10.3, 8.6, 6.2, 4.1), Ellipse::new(36.5, 22.5, 5.0, 3.0), Ellipse::new(20.0, 2.0, 0.4, 0.4)];
        let color = Rgb([250, 10, 10]);
        // Planes as a camera decode leaves them: the padding column and row
        // hold pixels of their own.
        let mut raw = Yuv420::from_rgb(&img).unwrap().as_raw().to_vec();
        for (i, v) in raw[..38 * 24].iter_mut().enumerate() {
            if i % 38 == 37 || i / 38 == 23 {
                *v = 77;
            }
        }
        let mut planes = Yuv420::from_raw(37, 23, raw).unwrap();
        let before = planes.clone();
        paint_ellipses_yuv420(&mut planes, &es, color);
        let mask = ellipse_coverage(37, 23, &es);
        let [my, mcb, mcr] = rgb_to_ycbcr(color);
        let ((y0, cb0, cr0), (y1, cb1, cr1)) = (before.planes(), planes.planes());
        let (ys, cs) = (planes.luma_stride(), planes.chroma_stride());
        for v in 0..23 {
            for u in 0..37 {
                let painted = mask[v * 37 + u];
                let want = if painted { my } else { y0[v * ys + u] };
                assert_eq!(y1[v * ys + u], want, "luma ({u},{v})");
            }
        }
        // The padding repeats the painted edges: the ellipse at the corner
        // reaches it, and nothing of the camera's padding is left.
        for v in 0..24 {
            for u in 0..38 {
                if u == 37 || v == 23 {
                    assert_eq!(y1[v * ys + u], y1[v.min(22) * ys + u.min(36)], "padding ({u},{v})");
                }
            }
        }
        assert_eq!(y1[23 * ys + 37], my, "the corner's padding is painted");
        for cy in 0..12 {
            for cx in 0..19 {
                let block = [(0, 0), (1, 0), (0, 1), (1, 1)]
                    .iter()
                    .any(|&(dx, dy)| (2 * cx + dx < 37 && 2 * cy + dy < 23) && mask[(2 * cy + dy) * 37 + 2 * cx + dx]);
                let i = cy * cs + cx;
                let want = if block { (mcb, mcr) } else { (cb0[i], cr0[i]) };
                assert_eq!((cb1[i], cr1[i]), want, "chroma ({cx},{cy})");
            }
        }
    }

    #[test]
    fn every_pixel_whose_center_is_inside_is_painted() {
        let e = Ellipse::new(31.3, 20.7, 12.4, 7.9);
        let mask = ellipse_coverage(64, 48, &[e]);
        for v in 0..48 {
            for u in 0..64 {
                if e.contains(u as f32 + 0.5, v as f32 + 0.5) {
                    assert!(mask[v * 64 + u], "pixel ({u},{v}) center inside but not painted");
                }
            }
        }
    }

    #[test]
    fn pixels_far_outside_are_untouched() {
        let e = Ellipse::new(32.0, 24.0, 10.0, 5.0);
        let mask = ellipse_coverage(64, 48, &[e]);
        for v in 0..48 {
            for u in 0..64 {
                let grown = Ellipse::new(e.x, e.y, e.rx + 1.5, e.ry + 1.5);
                if !grown.contains(u as f32 + 0.5, v as f32 + 0.5) {
                    assert!(!mask[v * 64 + u], "pixel ({u},{v}) far outside but painted");
                }
            }
        }
        // Area close to pi * rx * ry (plus a boundary ring).
        let n = mask.iter().filter(|&&m| m).count() as f32;
        assert!(n > e.area() && n < Ellipse::new(0.0, 0.0, 11.5, 6.5).area(), "area {n}");
    }

    #[test]
    fn clipped_at_frame_edges_without_panicking() {
        let mut img = RgbImage::from_pixel(20, 10, Rgb([200, 200, 200]));
        let es = [
            Ellipse::new(0.0, 0.0, 5.0, 5.0),
            Ellipse::new(19.9, 9.9, 30.0, 30.0),
            Ellipse::new(-100.0, 5.0, 3.0, 3.0),
            Ellipse::new(f32::NAN, 5.0, 3.0, 3.0),
            Ellipse::new(5.0, 5.0, f32::INFINITY, 3.0),
            Ellipse::new(5.0, 5.0, -1.0, 3.0),
        ];
        paint_ellipses_mut(&mut img, &es, Rgb([0, 0, 0]));
        assert_eq!(img.get_pixel(0, 0), &Rgb([0, 0, 0]));
        assert_eq!(img.get_pixel(19, 9), &Rgb([0, 0, 0]));
        // The big ellipse covers the whole frame.
        assert!(img.pixels().all(|p| p.0 == [0, 0, 0]));
    }

    #[test]
    fn tiny_ellipse_still_paints_its_pixel() {
        let mask = ellipse_coverage(10, 10, &[Ellipse::new(4.5, 4.5, 0.1, 0.1)]);
        assert_eq!(mask.iter().filter(|&&m| m).count(), 1);
        assert!(mask[4 * 10 + 4]);
    }
}
