//! Covering faces, and the only way to make a frame that may be served.
//!
//! The privacy invariant is enforced by types: the served side accepts only
//! [`MaskedFrame`], and a `MaskedFrame` can only be made here, either by
//! encoding a [`MaskedImage`] (which itself can only be made by painting the
//! face ellipses into decoded pixels) or as a [`privacy hold`] frame, which
//! contains no camera pixel at all. Both constructors encode from bare
//! pixels (RGB, or the YCbCr planes of [`crate::codec::Yuv420`]), so no
//! camera JPEG byte, header or metadata segment can ride along.
//!
//! [`privacy hold`]: MaskedFrame::privacy_hold

mod face;
mod paint;

pub use face::{FaceMapping, MarkerPreset};
pub use paint::{ellipse_coverage, for_each_ellipse_span, paint_ellipses_mut, paint_ellipses_yuv420};

use crate::codec::{CodecError, JpegCodec, Pixels};
use crate::geometry::Ellipse;
use bytes::Bytes;
use image::{Rgb, RgbImage};
use std::time::Instant;

/// Default overlay color: black.
pub const DEFAULT_MASK_COLOR: Rgb<u8> = Rgb([0, 0, 0]);

/// The face ellipses a locator found in one frame, bound to that frame's
/// size: the only thing the masker paints from. Made by the face locators
/// (`crate::pipeline`), never from free ellipses, so a painted frame is
/// always one in which faces were looked for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faces {
    width: u32,
    height: u32,
    ellipses: Vec<Ellipse>,
}

impl Faces {
    /// The faces found in a frame of `(width, height)` pixels.
    pub(crate) fn found_in((width, height): (u32, u32), ellipses: Vec<Ellipse>) -> Self {
        Self { width, height, ellipses }
    }

    pub fn ellipses(&self) -> &[Ellipse] {
        &self.ellipses
    }

    /// Size of the frame the faces were found in.
    pub fn frame_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// [`MaskedImage::paint`] was handed faces found in a frame of another size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("faces found in a {found:?} frame cannot mask a {frame:?} frame")]
pub struct FrameMismatch {
    pub found: (u32, u32),
    pub frame: (u32, u32),
}

/// Decoded pixels with every face ellipse painted in.
#[derive(Debug, Clone)]
pub struct MaskedImage {
    pixels: Pixels,
    ellipses: Vec<Ellipse>,
}

impl MaskedImage {
    /// Paints the `faces` found in `image` over it in `color`. This is the
    /// masker: the only constructor of `MaskedImage`.
    pub fn paint(image: RgbImage, faces: &Faces, color: Rgb<u8>) -> Result<Self, FrameMismatch> {
        Self::paint_pixels(Pixels::Rgb(image), faces, color)
    }

    /// [`paint`](Self::paint) for pixels in either form: RGB, or YCbCr
    /// planes (painted by [`paint_ellipses_yuv420`]).
    pub fn paint_pixels(mut pixels: Pixels, faces: &Faces, color: Rgb<u8>) -> Result<Self, FrameMismatch> {
        if faces.frame_size() != pixels.dimensions() {
            return Err(FrameMismatch { found: faces.frame_size(), frame: pixels.dimensions() });
        }
        match &mut pixels {
            Pixels::Rgb(image) => paint_ellipses_mut(image, &faces.ellipses, color),
            Pixels::Yuv420(planes) => paint_ellipses_yuv420(planes, &faces.ellipses, color),
        }
        Ok(Self { pixels, ellipses: faces.ellipses.clone() })
    }

    /// The painted pixels, as the step had them.
    pub fn pixels(&self) -> &Pixels {
        &self.pixels
    }

    /// The painted pixels in RGB (converted from planes).
    pub fn to_rgb(&self) -> std::borrow::Cow<'_, RgbImage> {
        self.pixels.to_rgb()
    }

    pub fn dimensions(&self) -> (u32, u32) {
        self.pixels.dimensions()
    }

    /// The ellipses that were painted.
    pub fn ellipses(&self) -> &[Ellipse] {
        &self.ellipses
    }
}

/// Why a frame was replaced by a privacy hold (a blank frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HoldReason {
    /// The camera's JPEG could not be decoded.
    Decode,
    /// CPU work on the frame panicked (caught).
    Panic,
    /// Masking did not finish within the per-frame deadline.
    Deadline,
    /// No marker model is loaded for the camera.
    NoModel,
    /// The frame has no chroma (grayscale or infrared), so the marker color
    /// cannot be seen and a face could be missed.
    NoChroma,
    /// The masked frame could not be encoded.
    Encode,
    /// The camera is down or late: a keep-alive frame the server sends
    /// stream viewers while no frame (or only a stale one) is there, so
    /// their clients keep the connection (counted once per viewer sent).
    Offline,
}

impl HoldReason {
    pub const ALL: [HoldReason; 7] = [
        HoldReason::Decode,
        HoldReason::Panic,
        HoldReason::Deadline,
        HoldReason::NoModel,
        HoldReason::NoChroma,
        HoldReason::Encode,
        HoldReason::Offline,
    ];

    /// Metric label value.
    pub fn as_str(self) -> &'static str {
        match self {
            HoldReason::Decode => "decode",
            HoldReason::Panic => "panic",
            HoldReason::Deadline => "deadline",
            HoldReason::NoModel => "no_model",
            HoldReason::NoChroma => "no_chroma",
            HoldReason::Encode => "encode",
            HoldReason::Offline => "offline",
        }
    }
}

/// What a served frame shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameContent {
    /// The camera frame with `ellipses` face overlays painted in.
    Masked { ellipses: usize },
    /// A blank frame sent instead of the camera frame.
    PrivacyHold(HoldReason),
}

/// An encoded JPEG that is safe to serve. Cheap to clone (shared bytes).
#[derive(Debug, Clone)]
pub struct MaskedFrame {
    jpeg: Bytes,
    width: u32,
    height: u32,
    seq: u64,
    captured_at: Instant,
    content: FrameContent,
}

impl MaskedFrame {
    /// Encodes a masked image. `seq` and `captured_at` are the camera
    /// frame's sequence number and arrival time.
    pub fn encode(
        masked: &MaskedImage,
        codec: &dyn JpegCodec,
        quality: u8,
        seq: u64,
        captured_at: Instant,
    ) -> Result<Self, CodecError> {
        let jpeg = match &masked.pixels {
            Pixels::Rgb(image) => codec.encode(image, quality)?,
            Pixels::Yuv420(planes) => codec.encode_yuv420(planes, quality)?,
        };
        let (width, height) = masked.dimensions();
        Ok(Self {
            jpeg: Bytes::from(jpeg),
            width,
            height,
            seq,
            captured_at,
            content: FrameContent::Masked { ellipses: masked.ellipses.len() },
        })
    }

    /// A blank `width` x `height` frame of `color` that stands in for a
    /// camera frame that could not be masked. It holds no camera pixel.
    pub fn privacy_hold(
        width: u32,
        height: u32,
        color: Rgb<u8>,
        reason: HoldReason,
        codec: &dyn JpegCodec,
        seq: u64,
        captured_at: Instant,
    ) -> Result<Self, CodecError> {
        let blank = RgbImage::from_pixel(width, height, color);
        let jpeg = codec.encode(&blank, 50)?;
        Ok(Self {
            jpeg: Bytes::from(jpeg),
            width,
            height,
            seq,
            captured_at,
            content: FrameContent::PrivacyHold(reason),
        })
    }

    /// This privacy hold again, for another camera frame: same bytes, new
    /// sequence number, time and reason. `None` when `self` is not a hold,
    /// since masked pixels belong to one camera frame only.
    pub fn restamped_hold(&self, seq: u64, captured_at: Instant, reason: HoldReason) -> Option<Self> {
        match self.content {
            FrameContent::PrivacyHold(_) => {
                Some(Self { seq, captured_at, content: FrameContent::PrivacyHold(reason), ..self.clone() })
            }
            FrameContent::Masked { .. } => None,
        }
    }

    pub fn jpeg(&self) -> &Bytes {
        &self.jpeg
    }
    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn seq(&self) -> u64 {
        self.seq
    }
    pub fn captured_at(&self) -> Instant {
        self.captured_at
    }
    pub fn content(&self) -> FrameContent {
        self.content
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{DecodeLimits, default_codec, find_metadata_segment};

    #[test]
    fn masked_frame_is_a_clean_jpeg_of_the_painted_pixels() {
        let img = RgbImage::from_pixel(64, 48, Rgb([240, 240, 240]));
        let faces = Faces::found_in(img.dimensions(), vec![Ellipse::new(32.0, 24.0, 10.0, 10.0)]);
        let masked = MaskedImage::paint(img, &faces, DEFAULT_MASK_COLOR).unwrap();
        let frame = MaskedFrame::encode(&masked, default_codec(), 85, 7, Instant::now()).unwrap();
        assert_eq!((frame.width(), frame.height(), frame.seq()), (64, 48, 7));
        assert_eq!(frame.content(), FrameContent::Masked { ellipses: 1 });
        assert_eq!(find_metadata_segment(frame.jpeg()), None);
        assert!(frame.restamped_hold(8, Instant::now(), HoldReason::Decode).is_none());
        let back = default_codec().decode(frame.jpeg(), &DecodeLimits::default()).unwrap().image;
        assert!(back.get_pixel(32, 24).0.iter().all(|&c| c < 30), "center must be black");
        assert!(back.get_pixel(2, 2).0.iter().all(|&c| c > 200), "corner must be untouched");
    }

    #[test]
    fn faces_paint_only_the_frame_size_they_were_found_in() {
        let small = RgbImage::new(32, 24);
        let faces = Faces::found_in(small.dimensions(), vec![Ellipse::new(8.0, 8.0, 4.0, 4.0)]);
        let err = MaskedImage::paint(RgbImage::new(64, 48), &faces, DEFAULT_MASK_COLOR).unwrap_err();
        assert_eq!(err, FrameMismatch { found: (32, 24), frame: (64, 48) });
        assert!(MaskedImage::paint(small, &faces, DEFAULT_MASK_COLOR).is_ok());
    }

    #[test]
    fn privacy_hold_is_uniform_and_sized_like_the_camera() {
        let f =
            MaskedFrame::privacy_hold(80, 60, Rgb([0, 0, 0]), HoldReason::Deadline, default_codec(), 3, Instant::now())
                .unwrap();
        assert_eq!(f.content(), FrameContent::PrivacyHold(HoldReason::Deadline));
        let back = default_codec().decode(f.jpeg(), &DecodeLimits::default()).unwrap().image;
        assert_eq!(back.dimensions(), (80, 60));
        assert!(back.pixels().all(|p| p.0.iter().all(|&c| c < 8)));
        let again = f.restamped_hold(4, Instant::now(), HoldReason::Decode).unwrap();
        assert_eq!(again.content(), FrameContent::PrivacyHold(HoldReason::Decode));
        assert_eq!(again.seq(), 4);
    }
}
