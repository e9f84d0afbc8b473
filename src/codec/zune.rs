//! The pure-Rust JPEG backend: zune-jpeg to decode, jpeg-encoder (with its
//! SIMD color conversion) to encode. `image`'s own JPEG encoder is about 3x
//! slower and only writes 4:4:4, so it is not used.
//!
//! zune-jpeg recovers from damage by default: it fills the rows after a
//! premature end with grey and resynchronises at restart markers. Its strict
//! mode turns the first into an error but not the second (it neither checks
//! RST numbering nor that an interval ends where its marker is), so every
//! frame passes [`validate_jpeg`] first, and the decoder runs strict as a
//! second line.
//!
//! A color frame that `drift` checks (baseline, one scan, no restart
//! markers) is decoded to YCbCr (zune-jpeg's upsampled planes,
//! interleaved), checked for damage that decodes as valid data in each of
//! Y, Cb and Cr, and converted to RGB here with libjpeg's arithmetic
//! (`yuv`, which also converts the libjpeg-turbo build's planes). From RGB
//! a strong color cast clips and escapes the chroma test. The conversion
//! is ours rather than zune-jpeg's SIMD one, which it does not expose:
//! about 0.75 ms more per 640x480 frame and 6.5 ms per 1920x1080 one
//! (docs/benchmarks.md).

use super::{
    CodecError, DecodeLimits, Decoded, JpegCodec, drift, encodable_size, validate_jpeg, with_standard_huffman_tables,
    yuv,
};
use image::RgbImage;
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;

/// zune-jpeg 0.5 decodes a valid 4:1:1 frame whose restart intervals end
/// mid-row to wrong pixels from the first restart on (a 160x96 frame with
/// a restart every 7 MCUs: mean error 32 instead of 6, which libjpeg-turbo
/// decodes right; tests/it/damaged.rs). A wrong picture could hide the
/// marker, so such frames (sampling factor 4 in either direction) are
/// refused, which the pipeline turns into a privacy hold.
const ZUNE_411_RESTARTS: &str =
    "4:1:1-style sampling with restart intervals that end mid-row (zune-jpeg misdecodes it; use --features turbojpeg)";

/// zune-jpeg + jpeg-encoder.
#[derive(Debug, Clone, Copy, Default)]
pub struct ZuneCodec;

impl JpegCodec for ZuneCodec {
    fn name(&self) -> &'static str {
        "zune-jpeg+jpeg-encoder"
    }

    fn decode(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<Decoded, CodecError> {
        let summary = validate_jpeg(jpeg, limits)?;
        if (summary.max_sampling.0 >= 4 || summary.max_sampling.1 >= 4) && summary.restarts_mid_row {
            return Err(CodecError::Unsupported(ZUNE_411_RESTARTS.into()));
        }
        // zune-jpeg's own caps are left wide open so that ours, checked right
        // after the header is parsed and before any pixel buffer exists, give
        // the one precise error.
        let options = DecoderOptions::new_fast()
            .set_max_width(usize::from(u16::MAX))
            .set_max_height(usize::from(u16::MAX))
            .set_strict_mode(true)
            .jpeg_set_out_colorspace(ColorSpace::RGB);
        // zune-jpeg is well fuzzed, but a panic on one hostile frame must not
        // take the camera's pipeline down; it becomes an error like any other.
        // MJPEG cameras often leave the Huffman tables out (see `mjpeg`).
        let jpeg = with_standard_huffman_tables(jpeg);
        let result = std::panic::catch_unwind(|| -> Result<Decoded, CodecError> {
            let mut decoder = JpegDecoder::new_with_options(ZCursor::new(&jpeg[..]), options);
            decoder.decode_headers().map_err(map_zune_error)?;
            let info = decoder.info().ok_or_else(|| CodecError::CorruptJpeg("no frame header".into()))?;
            let (width, height) = (info.width as u32, info.height as u32);
            if (width, height, info.components) != (summary.width_px, summary.height_px, summary.components) {
                return Err(CodecError::CorruptJpeg("the decoder read other dimensions than the validator".into()));
            }
            // A color frame the drift test applies to: YCbCr, checked, then
            // converted (module docs).
            let ycbcr = decoder.input_colorspace() == Some(ColorSpace::YCbCr)
                && info.components == 3
                && drift::mcu_size(&summary).is_some();
            if ycbcr {
                decoder.set_options(options.jpeg_set_out_colorspace(ColorSpace::YCbCr));
            }
            let pixels = decoder.decode().map_err(map_zune_error)?;
            // Exactly the frame's pixels (YCbCr or RGB, 3 bytes each), before
            // the test and the conversion read them: `from_raw` alone would
            // also take a longer buffer.
            let mut image = RgbImage::from_raw(width, height, pixels)
                .filter(|image| image.as_raw().len() == width as usize * height as usize * 3)
                .ok_or_else(|| CodecError::CorruptJpeg("decoded buffer has the wrong size".into()))?;
            if ycbcr {
                drift::check_ycbcr(image.as_raw(), width, height, &summary)?;
                yuv::ycbcr_to_rgb_in_place(&mut image);
            } else {
                drift::check_rgb(&image, &summary)?;
            }
            Ok(Decoded { image, source_components: info.components })
        });
        result.unwrap_or(Err(CodecError::DecoderPanicked))
    }

    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, CodecError> {
        let (w16, h16) = encodable_size(image)?;
        let mut out = Vec::with_capacity(usize::from(w16) * usize::from(h16) / 8);
        let mut encoder = jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100));
        encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
        // Each chroma sample is the mean of its 2x2 block, as libjpeg's
        // `h2v2_downsample` (and so the `turbojpeg` build) computes it.
        // jpeg-encoder's default keeps the top-left pixel instead, which
        // aliases colored edges in what viewers see and, as the simulated
        // camera's encoder, gave the suite markers with unnaturally crisp
        // chroma edges (docs/benchmarks.md, "The camera's encoder").
        encoder.set_chroma_subsampling_method(jpeg_encoder::ChromaSubsamplingMethod::Average);
        encoder
            .encode(image.as_raw(), w16, h16, jpeg_encoder::ColorType::Rgb)
            .map_err(|e| CodecError::Encode(e.to_string()))?;
        Ok(out)
    }
}

fn map_zune_error(e: zune_jpeg::errors::DecodeErrors) -> CodecError {
    use zune_jpeg::errors::DecodeErrors as E;
    match e {
        E::LargeDimensions(_) => CodecError::Unsupported(e.to_string()),
        E::Unsupported(_) => CodecError::Unsupported(e.to_string()),
        other => CodecError::CorruptJpeg(other.to_string()),
    }
}
