//! Is there any color in this frame?
//!
//! Markers are found by color (paper 7.2). A grayscale or infrared frame
//! (night mode) carries no chroma, so a marker in it is invisible and a face
//! would go unmasked. Such frames become privacy holds. Some cameras send
//! night-mode frames as 3-component JPEGs with flat chroma, so the decoded
//! pixels are checked too, not only the JPEG's component count.

use crate::codec::{Yuv420, ycbcr_to_rgb};
use image::RgbImage;

/// A sampled pixel counts as colored when its channels differ by more than this.
const COLORED_SPREAD: u8 = 12;
/// The frame has chroma when at least this fraction of sampled pixels is
/// colored: about half of a smallest marker (ζ₁ = 300 of 307200 pixels) is enough.
const MIN_COLORED_FRACTION: f32 = 0.0005;
/// Sample every Nth pixel (a prime, so regular patterns do not alias).
const SAMPLE_STEP: usize = 7;

/// True when the frame has enough color for the marker classifier to work.
pub fn has_chroma(image: &RgbImage) -> bool {
    let raw = image.as_raw();
    let samples = raw.chunks_exact(3).step_by(SAMPLE_STEP).map(|px| [px[0], px[1], px[2]]);
    enough_colored((raw.len() / 3).div_ceil(SAMPLE_STEP), samples)
}

/// [`has_chroma`] for YCbCr planes: the same test on the color of every
/// `SAMPLE_STEP`th chroma sample (at mid-gray luma, where no channel clips),
/// each standing for its 2x2 block.
pub fn has_chroma_yuv420(planes: &Yuv420) -> bool {
    let (_, cb, cr) = planes.planes();
    let samples = cb.iter().step_by(SAMPLE_STEP).zip(cr.iter().step_by(SAMPLE_STEP));
    enough_colored(cb.len().div_ceil(SAMPLE_STEP), samples.map(|(&b, &r)| ycbcr_to_rgb(128, b, r)))
}

/// Whether at least [`MIN_COLORED_FRACTION`] of `count` sampled colors
/// are colored. The verdict is known as soon as enough colored samples are
/// seen: a color frame stops after its first few rows.
fn enough_colored(count: usize, samples: impl Iterator<Item = [u8; 3]>) -> bool {
    if count == 0 {
        return false;
    }
    let needed = ((MIN_COLORED_FRACTION * count as f32).ceil() as usize).max(1);
    let mut colored = 0usize;
    for px in samples {
        let (lo, hi) = (px[0].min(px[1]).min(px[2]), px[0].max(px[1]).max(px[2]));
        colored += usize::from(hi - lo > COLORED_SPREAD);
        if colored >= needed {
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn gray_frames_have_no_chroma_and_color_frames_do() {
        let gray = RgbImage::from_fn(64, 48, |x, y| {
            let v = ((x * 3 + y * 5) % 256) as u8;
            Rgb([v, v.saturating_add(2), v])
        });
        assert!(!has_chroma(&gray));
        let mut colored = gray.clone();
        for y in 10..20 {
            for x in 10..20 {
                colored.put_pixel(x, y, Rgb([230, 200, 20]));
            }
        }
        assert!(has_chroma(&colored));
        assert!(!has_chroma(&RgbImage::new(0, 0)));
        // The planes of each frame give the same verdict.
        assert!(!has_chroma_yuv420(&Yuv420::from_rgb(&gray).unwrap()));
        assert!(has_chroma_yuv420(&Yuv420::from_rgb(&colored).unwrap()));
    }
}
