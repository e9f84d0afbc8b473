//! Image decode and encode with explicit size limits.
//!
//! Everything a camera or a user hands us is untrusted: a JPEG header can
//! claim 65535x65535 pixels, a file can be gigabytes. Every decode therefore
//! takes [`DecodeLimits`] and checks width, height and byte count before any
//! pixel buffer is allocated.
//!
//! Outputs never carry input metadata: decoding yields bare RGB pixels and
//! the encoders write only what a baseline JFIF needs (no EXIF, no APPn, no
//! COM). An EXIF thumbnail is an unmasked copy of the frame, so this matters
//! for privacy, not just size.
//!
//! The JPEG codec sits behind the small [`JpegCodec`] trait; the pure-Rust
//! [`ZuneCodec`] (zune-jpeg decode, jpeg-encoder encode) works anywhere
//! with no system library. Built with the cargo feature `turbojpeg`,
//! `TurboCodec` (libjpeg-turbo) is the default instead, and camera frames
//! take the YCbCr path: [`JpegCodec::decode_frame`] returns [`Yuv420`]
//! planes, which the masker paints and [`JpegCodec::encode_yuv420`] encodes
//! without an RGB conversion either way.

mod drift;
mod image_file;
mod mjpeg;
#[cfg(feature = "turbojpeg")]
mod turbo;
mod validate;
mod yuv;
mod zune;

pub use drift::{DcDrift, Plane};
pub use image_file::{ImageFileError, decode_image, decode_image_bytes, encode_png, read_image_file, write_image_file};
pub use mjpeg::{STANDARD_DHT_SEGMENTS, split_huffman_tables, with_standard_huffman_tables};
#[cfg(feature = "turbojpeg")]
pub use turbo::TurboCodec;
pub use validate::{
    DamageKind, JpegDamage, JpegSummary, MAX_HUFFMAN_TABLES, MAX_SCANS, MAX_SEGMENTS, ScanPos, validate_jpeg,
};
pub use yuv::{Yuv420, rgb_to_ycbcr, ycbcr_row_to_rgb, ycbcr_to_rgb};
pub use zune::ZuneCodec;

use image::RgbImage;
use std::borrow::Cow;

/// Default cap on the width of a decoded image, pixels.
pub const MAX_WIDTH_PX: u32 = 8192;
/// Default cap on the height of a decoded image, pixels.
pub const MAX_HEIGHT_PX: u32 = 8192;
/// Default cap on the size of an encoded image, bytes (32 MiB).
pub const MAX_ENCODED_BYTES: usize = 32 << 20;

/// Caps applied before decoding anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeLimits {
    pub max_width_px: u32,
    pub max_height_px: u32,
    pub max_encoded_bytes: usize,
}

impl Default for DecodeLimits {
    fn default() -> Self {
        Self { max_width_px: MAX_WIDTH_PX, max_height_px: MAX_HEIGHT_PX, max_encoded_bytes: MAX_ENCODED_BYTES }
    }
}

impl DecodeLimits {
    /// Checks a size announced by a header against the caps.
    pub fn check_dimensions(&self, width: u32, height: u32) -> Result<(), CodecError> {
        if width == 0 || height == 0 {
            return Err(CodecError::EmptyImage);
        }
        if width > self.max_width_px || height > self.max_height_px {
            return Err(CodecError::TooLarge {
                width,
                height,
                max_width: self.max_width_px,
                max_height: self.max_height_px,
            });
        }
        Ok(())
    }

    /// What every backend checks before decoding: the byte count, and that
    /// the bytes start like a JPEG (SOI).
    pub fn check_jpeg_input(&self, jpeg: &[u8]) -> Result<(), CodecError> {
        self.check_encoded_len(jpeg.len())?;
        if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
            return Err(CodecError::CorruptJpeg("missing SOI marker".into()));
        }
        Ok(())
    }

    /// Checks the encoded byte count against the cap.
    pub fn check_encoded_len(&self, len: usize) -> Result<(), CodecError> {
        if len > self.max_encoded_bytes {
            return Err(CodecError::TooManyBytes { len, max: self.max_encoded_bytes });
        }
        Ok(())
    }
}

/// Why an image could not be decoded or encoded.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("image has zero width or height")]
    EmptyImage,
    #[error("image is {width}x{height} pixels, over the {max_width}x{max_height} limit")]
    TooLarge { width: u32, height: u32, max_width: u32, max_height: u32 },
    #[error("encoded image is {len} bytes, over the {max} byte limit")]
    TooManyBytes { len: usize, max: usize },
    #[error("not a JPEG or PNG image")]
    UnknownFormat,
    #[error("corrupt JPEG: {0}")]
    CorruptJpeg(String),
    /// Found by [`validate_jpeg`], which every backend runs first.
    #[error(transparent)]
    Damaged(#[from] JpegDamage),
    /// Found in the decoded picture (see `drift`): valid data that is not
    /// what the camera sent.
    #[error(transparent)]
    Drift(#[from] DcDrift),
    #[error("corrupt PNG: {0}")]
    CorruptPng(String),
    #[error("unsupported image: {0}")]
    Unsupported(String),
    #[error("the decoder panicked on this input")]
    DecoderPanicked,
    #[error("encode failed: {0}")]
    Encode(String),
}

/// A decoded image and what the source said about its color.
#[derive(Debug, Clone)]
pub struct Decoded {
    pub image: RgbImage,
    /// Color components in the source (1 for a grayscale JPEG, 3 for color).
    /// A one-component source has no chroma, so no marker color can be seen.
    pub source_components: u8,
}

/// Decoded pixels, in the form the backend made them.
#[derive(Debug, Clone)]
pub enum Pixels {
    Rgb(RgbImage),
    /// YCbCr planes, 4:2:0 (see [`Yuv420`]).
    Yuv420(Yuv420),
}

impl Pixels {
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            Pixels::Rgb(image) => image.dimensions(),
            Pixels::Yuv420(planes) => planes.dimensions(),
        }
    }

    /// The pixels in RGB (converted from planes, or borrowed).
    pub fn to_rgb(&self) -> Cow<'_, RgbImage> {
        match self {
            Pixels::Rgb(image) => Cow::Borrowed(image),
            Pixels::Yuv420(planes) => Cow::Owned(planes.to_rgb()),
        }
    }
}

/// A camera frame decoded for the mask step ([`JpegCodec::decode_frame`]).
#[derive(Debug, Clone)]
pub struct DecodedFrame {
    pub pixels: Pixels,
    /// As in [`Decoded`].
    pub source_components: u8,
}

impl From<Decoded> for DecodedFrame {
    fn from(d: Decoded) -> Self {
        Self { pixels: Pixels::Rgb(d.image), source_components: d.source_components }
    }
}

/// A JPEG decoder/encoder backend.
pub trait JpegCodec: Send + Sync + std::fmt::Debug {
    /// Short backend name for logs and benchmarks.
    fn name(&self) -> &'static str;
    /// Decodes a baseline or progressive JPEG to RGB, checking `limits` first.
    fn decode(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<Decoded, CodecError>;
    /// Encodes RGB pixels as a baseline 4:2:0 JFIF with no metadata.
    /// `quality` is 1..=100.
    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, CodecError>;
    /// Decodes a camera frame for the mask step: as [`decode`](Self::decode)
    /// (same checks, same errors), but a backend that can may return YCbCr
    /// planes, which skip the color conversions (see [`Yuv420`]).
    fn decode_frame(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<DecodedFrame, CodecError> {
        self.decode(jpeg, limits).map(DecodedFrame::from)
    }
    /// Encodes YCbCr planes as [`encode`](Self::encode) does RGB pixels;
    /// by default through RGB.
    fn encode_yuv420(&self, planes: &Yuv420, quality: u8) -> Result<Vec<u8>, CodecError> {
        self.encode(&planes.to_rgb(), quality)
    }
}

/// What every encoder checks first: a non-empty image within JPEG's 65535
/// pixel limit; returns its size.
pub(crate) fn encodable_size(image: &RgbImage) -> Result<(u16, u16), CodecError> {
    let (width, height) = image.dimensions();
    if width == 0 || height == 0 {
        return Err(CodecError::EmptyImage);
    }
    match (u16::try_from(width), u16::try_from(height)) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(CodecError::Encode(format!("{width}x{height} is over JPEG's 65535 pixel limit"))),
    }
}

/// The default backend: libjpeg-turbo when built with the `turbojpeg`
/// feature, else the pure-Rust one, which works everywhere.
pub fn default_codec() -> &'static dyn JpegCodec {
    #[cfg(feature = "turbojpeg")]
    {
        static TURBO: TurboCodec = TurboCodec;
        &TURBO
    }
    #[cfg(not(feature = "turbojpeg"))]
    {
        static ZUNE: ZuneCodec = ZuneCodec;
        &ZUNE
    }
}

/// Decodes a JPEG with the default backend.
pub fn decode_jpeg(jpeg: &[u8], limits: &DecodeLimits) -> Result<Decoded, CodecError> {
    default_codec().decode(jpeg, limits)
}

/// Encodes a JPEG with the default backend.
pub fn encode_jpeg(image: &RgbImage, quality: u8) -> Result<Vec<u8>, CodecError> {
    default_codec().encode(image, quality)
}

/// JPEG segments that carry metadata rather than pixels: APP1..APP15 (EXIF,
/// XMP, ICC, vendor data) and COM. Returns the first one found as
/// `(marker byte, offset)`. Tests use this to prove outputs are clean.
pub fn find_metadata_segment(jpeg: &[u8]) -> Option<(u8, usize)> {
    let mut i = 2; // after SOI
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return None;
    }
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return None;
        }
        let marker = jpeg[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        if marker == 0xDA || marker == 0xD9 {
            return None; // start of scan: headers are over
        }
        if (0xE1..=0xEF).contains(&marker) || marker == 0xFE {
            return Some((marker, i));
        }
        let len = u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]) as usize;
        i += 2 + len;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn gradient(width: u32, height: u32) -> RgbImage {
        RgbImage::from_fn(width, height, |x, y| {
            image::Rgb([(x * 255 / width.max(1)) as u8, (y * 255 / height.max(1)) as u8, 128])
        })
    }

    #[test]
    fn encode_then_decode_round_trips_approximately() {
        let img = gradient(64, 48);
        let jpeg = encode_jpeg(&img, 90).unwrap();
        assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
        let back = decode_jpeg(&jpeg, &DecodeLimits::default()).unwrap();
        assert_eq!(back.image.dimensions(), (64, 48));
        assert_eq!(back.source_components, 3);
        let max_err =
            img.as_raw().iter().zip(back.image.as_raw()).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
        assert!(max_err < 24, "max error {max_err}");
    }

    #[test]
    fn limits_reject_before_decoding() {
        let jpeg = encode_jpeg(&gradient(64, 48), 80).unwrap();
        let small = DecodeLimits { max_width_px: 32, ..DecodeLimits::default() };
        match decode_jpeg(&jpeg, &small) {
            Err(CodecError::TooLarge { width: 64, height: 48, .. }) => {}
            other => panic!("expected TooLarge, got {other:?}"),
        }
        let tiny = DecodeLimits { max_encoded_bytes: 10, ..DecodeLimits::default() };
        assert!(matches!(decode_jpeg(&jpeg, &tiny), Err(CodecError::TooManyBytes { .. })));
    }

    #[test]
    fn corrupt_and_truncated_jpegs_are_errors_not_panics() {
        let jpeg = encode_jpeg(&gradient(64, 48), 80).unwrap();
        assert!(decode_jpeg(&[], &DecodeLimits::default()).is_err());
        assert!(decode_jpeg(b"hello world", &DecodeLimits::default()).is_err());
        assert!(decode_jpeg(&jpeg[..jpeg.len() / 3], &DecodeLimits::default()).is_err());
        let mut garbled = jpeg.clone();
        for b in garbled.iter_mut().skip(20).step_by(7) {
            *b ^= 0x5A;
        }
        // Either an error or some pixels; never a panic.
        let _ = decode_jpeg(&garbled, &DecodeLimits::default());
    }

    #[test]
    fn encoder_output_has_no_metadata_segments() {
        let jpeg = encode_jpeg(&gradient(32, 32), 80).unwrap();
        assert_eq!(find_metadata_segment(&jpeg), None);
    }

    #[test]
    fn metadata_finder_sees_exif_and_comments() {
        let mut jpeg = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 0, 0];
        jpeg.extend_from_slice(&[0xFF, 0xE1, 0x00, 0x04, b'E', b'x']);
        assert_eq!(find_metadata_segment(&jpeg), Some((0xE1, 8)));
        let com = [0xFF, 0xD8, 0xFF, 0xFE, 0x00, 0x03, b'x', 0xFF, 0xDA];
        assert_eq!(find_metadata_segment(&com), Some((0xFE, 2)));
    }

    /// Every encoder's 4:2:0 chroma sample is the mean of its 2x2 block,
    /// not one of its pixels: columns alternating red and blue come back
    /// magenta, not red. (jpeg-encoder's default keeps the top-left pixel,
    /// which aliases colored edges.)
    #[test]
    fn encoders_average_chroma_over_each_block() {
        let (red, blue) = (image::Rgb([230, 20, 20]), image::Rgb([20, 20, 230]));
        let img = RgbImage::from_fn(32, 32, |x, _| if x % 2 == 0 { red } else { blue });
        let encoders: Vec<&dyn JpegCodec> = vec![
            &ZuneCodec,
            #[cfg(feature = "turbojpeg")]
            &TurboCodec,
        ];
        for codec in encoders {
            let jpeg = codec.encode(&img, 95).unwrap();
            let back = ZuneCodec.decode(&jpeg, &DecodeLimits::default()).unwrap().image;
            // Away from the frame's edges, every pixel's chroma is the mix.
            for (x, y, p) in back.enumerate_pixels().filter(|(x, y, _)| (4..28).contains(x) && (4..28).contains(y)) {
                let red_minus_blue = i32::from(p[0]) - i32::from(p[2]);
                assert!(red_minus_blue.abs() < 100, "{}: ({x}, {y}) is {p:?}, not the block mean", codec.name());
            }
        }
    }

    /// What cameras send: chroma subsampling other than 4:2:0, restart
    /// markers, progressive scans, and (from the MJPEG convention) no
    /// Huffman tables. Every backend decodes each to the source picture.
    #[test]
    fn camera_jpeg_variants_decode_on_every_backend() {
        use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
        let img = gradient(72, 40);
        let encode = |sampling: SamplingFactor, restart: u16, progressive: bool| {
            let mut out = Vec::new();
            let mut e = Encoder::new(&mut out, 90);
            e.set_sampling_factor(sampling);
            e.set_restart_interval(restart);
            e.set_progressive(progressive);
            e.encode(img.as_raw(), 72, 40, ColorType::Rgb).unwrap();
            out
        };
        let mut variants = vec![
            ("4:4:4", encode(SamplingFactor::R_4_4_4, 0, false)),
            ("4:2:2", encode(SamplingFactor::R_4_2_2, 0, false)),
            ("4:1:1", encode(SamplingFactor::R_4_1_1, 0, false)),
            ("restart every 2 MCUs", encode(SamplingFactor::R_4_2_0, 2, false)),
            ("progressive", encode(SamplingFactor::R_4_2_0, 0, true)),
        ];
        let restart = encode(SamplingFactor::R_4_2_2, 4, false);
        let (bare, _) = split_huffman_tables(&restart).unwrap();
        variants.push(("4:2:2, restarts, no Huffman tables", bare));
        let backends: Vec<&dyn JpegCodec> = vec![
            &ZuneCodec,
            #[cfg(feature = "turbojpeg")]
            &TurboCodec,
        ];
        for codec in backends {
            for (what, jpeg) in &variants {
                let d = codec
                    .decode(jpeg, &DecodeLimits::default())
                    .unwrap_or_else(|e| panic!("{}: {what}: {e}", codec.name()));
                assert_eq!((d.image.dimensions(), d.source_components), ((72, 40), 3), "{}: {what}", codec.name());
                let err = d.image.as_raw().iter().zip(img.as_raw()).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
                assert!(err <= 24, "{}: {what}: off by {err}", codec.name());
            }
        }
    }
}
