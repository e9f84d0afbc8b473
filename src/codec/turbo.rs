//! The libjpeg-turbo backend (cargo feature `turbojpeg`): SIMD decode and
//! encode through the TurboJPEG 3 API, with libjpeg-turbo 3 built from the
//! source the `turbojpeg-sys` crate bundles (CMake and NASM). About twice
//! as fast as the pure-Rust backend on the codec floor every frame pays,
//! and it decodes to and encodes from YCbCr planes ([`Yuv420`]), which
//! skips the color conversions both ways (docs/benchmarks.md).
//!
//! Behaves like [`super::ZuneCodec`]: every frame passes
//! [`validate_jpeg`] (limits included) before any pixel buffer exists, RGB
//! or planes out, baseline 4:2:0 JFIF in with no metadata.
//!
//! libjpeg-turbo papers over damage with warnings: a truncated scan is
//! filled grey, a bad restart interval is resynchronised. TurboJPEG returns
//! -1 after a decode that warned (`TJERR_WARNING`), which the crate reports
//! as an error: warnings are errors here. libjpeg does not warn about
//! everything, though (a coefficient index past 63 is clamped, an interval
//! that decodes to the right count from garbage is not noticed), so the
//! validator runs first all the same.

use super::{
    CodecError, DecodeLimits, Decoded, DecodedFrame, JpegCodec, JpegSummary, Pixels, Yuv420, drift, encodable_size,
    validate_jpeg,
};
use image::RgbImage;
use std::cell::Cell;
use turbojpeg::{Colorspace, Compressor, DecompressHeader, Decompressor, Image, PixelFormat, Subsamp, YuvImage};

/// libjpeg-turbo through the `turbojpeg` crate.
#[derive(Debug, Clone, Copy, Default)]
pub struct TurboCodec;

thread_local! {
    // TurboJPEG handles are per thread (not Sync); each mask thread keeps one
    // of each instead of allocating them per frame.
    static DECOMPRESSOR: Cell<Option<Decompressor>> = const { Cell::new(None) };
    static COMPRESSOR: Cell<Option<Compressor>> = const { Cell::new(None) };
}

impl JpegCodec for TurboCodec {
    fn name(&self) -> &'static str {
        "libjpeg-turbo"
    }

    fn decode(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<Decoded, CodecError> {
        with_decompressor(jpeg, limits, |d, jpeg, summary| {
            let decoded = decode_rgb(d, jpeg, summary)?;
            drift::check_rgb(&decoded.image, summary)?;
            Ok(decoded)
        })
    }

    fn decode_frame(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<DecodedFrame, CodecError> {
        with_decompressor(jpeg, limits, |d, jpeg, summary| {
            let decoded = decode_planes_or_rgb(d, jpeg, summary)?;
            drift::check_pixels(&decoded.pixels, summary)?;
            Ok(decoded)
        })
    }

    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, CodecError> {
        let (width, height) = encodable_size(image)?;
        let (w, h) = (usize::from(width), usize::from(height));
        let input =
            Image { pixels: image.as_raw().as_slice(), width: w, pitch: w * 3, height: h, format: PixelFormat::RGB };
        with_compressor(quality, |c| c.compress_to_vec(input))
    }

    fn encode_yuv420(&self, planes: &Yuv420, quality: u8) -> Result<Vec<u8>, CodecError> {
        let (width, height) = planes.dimensions();
        if u16::try_from(width).is_err() || u16::try_from(height).is_err() {
            return Err(CodecError::Encode(format!("{width}x{height} is over JPEG's 65535 pixel limit")));
        }
        let input = YuvImage {
            pixels: planes.as_raw(),
            width: width as usize,
            align: 1,
            height: height as usize,
            subsamp: Subsamp::Sub2x2,
        };
        check_yuv_len(&input)?;
        with_compressor(quality, |c| c.compress_yuv_to_vec(input))
    }
}

/// Validates `jpeg`, then runs `decode` with this thread's decompressor.
fn with_decompressor<T>(
    jpeg: &[u8],
    limits: &DecodeLimits,
    decode: impl FnOnce(&mut Decompressor, &[u8], &JpegSummary) -> Result<T, CodecError>,
) -> Result<T, CodecError> {
    let summary = validate_jpeg(jpeg, limits)?;
    // A handle is put back only after a success, so a failed decode can
    // leave nothing behind for the next frame.
    let mut decompressor = match DECOMPRESSOR.take() {
        Some(d) => d,
        None => Decompressor::new().map_err(corrupt)?,
    };
    let decoded = decode(&mut decompressor, jpeg, &summary)?;
    DECOMPRESSOR.set(Some(decompressor));
    Ok(decoded)
}

/// Runs `compress` with this thread's compressor at `quality`, 4:2:0.
fn with_compressor(
    quality: u8,
    compress: impl FnOnce(&mut Compressor) -> turbojpeg::Result<Vec<u8>>,
) -> Result<Vec<u8>, CodecError> {
    let encode_error = |e: turbojpeg::Error| CodecError::Encode(e.to_string());
    let mut compressor = match COMPRESSOR.take() {
        Some(c) => c,
        None => Compressor::new().map_err(encode_error)?,
    };
    compressor.set_quality(i32::from(quality.clamp(1, 100))).map_err(encode_error)?;
    compressor.set_subsamp(Subsamp::Sub2x2).map_err(encode_error)?;
    let jpeg = compress(&mut compressor).map_err(encode_error)?;
    COMPRESSOR.set(Some(compressor));
    Ok(jpeg)
}

/// The header, checked against what the validator read; and the number of
/// color components.
fn checked_header(
    decompressor: &mut Decompressor,
    jpeg: &[u8],
    summary: &JpegSummary,
) -> Result<(DecompressHeader, u8), CodecError> {
    let header = decompressor.read_header(jpeg).map_err(corrupt)?;
    if (u32::try_from(header.width), u32::try_from(header.height)) != (Ok(summary.width_px), Ok(summary.height_px)) {
        return Err(CodecError::CorruptJpeg("the decoder read other dimensions than the validator".into()));
    }
    let components = match header.colorspace {
        Colorspace::Gray => 1,
        Colorspace::RGB | Colorspace::YCbCr => 3,
        Colorspace::CMYK | Colorspace::YCCK => return Err(CodecError::Unsupported("CMYK/YCCK JPEG".into())),
    };
    Ok((header, components))
}

fn decode_rgb(decompressor: &mut Decompressor, jpeg: &[u8], summary: &JpegSummary) -> Result<Decoded, CodecError> {
    let (header, source_components) = checked_header(decompressor, jpeg, summary)?;
    let (w, h) = (header.width, header.height);
    let mut pixels = vec![0u8; w * h * 3];
    let out = Image { pixels: pixels.as_mut_slice(), width: w, pitch: w * 3, height: h, format: PixelFormat::RGB };
    decompressor.decompress(jpeg, out).map_err(corrupt)?;
    let image = RgbImage::from_raw(summary.width_px, summary.height_px, pixels)
        .ok_or_else(|| CodecError::CorruptJpeg("decoded buffer has the wrong size".into()))?;
    Ok(Decoded { image, source_components })
}

/// Planes for a YCbCr JPEG with 4:2:0, 4:2:2 or 4:4:4 chroma (the last two
/// averaged to 4:2:0, as the encoder would); RGB for anything else.
fn decode_planes_or_rgb(
    decompressor: &mut Decompressor,
    jpeg: &[u8],
    summary: &JpegSummary,
) -> Result<DecodedFrame, CodecError> {
    let (header, source_components) = checked_header(decompressor, jpeg, summary)?;
    // Chroma subsampling factors of the source.
    let (sx, sy) = match (header.colorspace, header.subsamp) {
        (Colorspace::YCbCr, Subsamp::Sub2x2) => (2, 2),
        (Colorspace::YCbCr, Subsamp::Sub2x1) => (2, 1),
        (Colorspace::YCbCr, Subsamp::None) => (1, 1),
        _ => return decode_rgb(decompressor, jpeg, summary).map(DecodedFrame::from),
    };
    let (width, height) = (summary.width_px, summary.height_px);
    let mut raw =
        YuvImage { pixels: Vec::new(), width: header.width, align: 1, height: header.height, subsamp: header.subsamp };
    let len = turbojpeg::yuv_pixels_len(raw.width, 1, raw.height, raw.subsamp).map_err(corrupt)?;
    raw.pixels = vec![0u8; len];
    decompressor.decompress_to_yuv(jpeg, raw.as_deref_mut()).map_err(corrupt)?;
    let planes = if (sx, sy) == (2, 2) {
        Yuv420::from_raw(width, height, raw.pixels)
    } else {
        reduce_to_420(&raw.pixels, width as usize, height as usize, sx, sy)
    }
    .ok_or_else(|| CodecError::CorruptJpeg("decoded planes have the wrong size".into()))?;
    Ok(DecodedFrame { pixels: Pixels::Yuv420(planes), source_components })
}

/// 4:2:0 planes from TurboJPEG planes (alignment 1) whose chroma is
/// subsampled `sx` x `sy` (each 1 or 2): each chroma sample the rounded mean
/// of the source samples under its 2x2 block, edges repeated. `None` if
/// `src` is not that layout's size.
fn reduce_to_420(src: &[u8], width: usize, height: usize, sx: usize, sy: usize) -> Option<Yuv420> {
    // TurboJPEG pads each plane to whole chroma samples.
    let (lw, lh) = (width.div_ceil(sx) * sx, height.div_ceil(sy) * sy);
    let (sw, sh) = (lw / sx, lh / sy);
    if width == 0 || height == 0 || src.len() != lw * lh + 2 * sw * sh {
        return None;
    }
    let (luma, chroma) = src.split_at(lw * lh);
    let (cb_src, cr_src) = chroma.split_at(sw * sh);
    let mut out = Yuv420::filled(width as u32, height as u32, image::Rgb([0, 0, 0]));
    let (ys, cs) = (out.luma_stride(), out.chroma_stride());
    let (y_plane, cb_plane, cr_plane) = out.planes_mut();
    for (y, row) in y_plane.chunks_exact_mut(ys).enumerate() {
        let src_row = &luma[y.min(lh - 1) * lw..][..lw];
        for (x, v) in row.iter_mut().enumerate() {
            *v = src_row[x.min(lw - 1)];
        }
    }
    for (dst, src) in [(cb_plane, cb_src), (cr_plane, cr_src)] {
        for (cy, row) in dst.chunks_exact_mut(cs).enumerate() {
            let rows = [(2 * cy / sy).min(sh - 1), ((2 * cy + 1) / sy).min(sh - 1)];
            for (cx, v) in row.iter_mut().enumerate() {
                let cols = [(2 * cx / sx).min(sw - 1), ((2 * cx + 1) / sx).min(sw - 1)];
                let sum: u32 = rows.iter().flat_map(|&r| cols.iter().map(move |&c| u32::from(src[r * sw + c]))).sum();
                *v = ((sum + 2) / 4) as u8;
            }
        }
    }
    Some(out)
}

/// Our layout is TurboJPEG's 4:2:0 at alignment 1; checked, not assumed
/// (the crate panics on a short buffer).
fn check_yuv_len(image: &YuvImage<&[u8]>) -> Result<(), CodecError> {
    match turbojpeg::yuv_pixels_len(image.width, image.align, image.height, image.subsamp) {
        Ok(len) if len == image.pixels.len() => Ok(()),
        _ => Err(CodecError::Encode("the planes do not have TurboJPEG's 4:2:0 layout".into())),
    }
}

fn corrupt(e: turbojpeg::Error) -> CodecError {
    CodecError::CorruptJpeg(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{ZuneCodec, find_metadata_segment, tests::gradient};

    #[test]
    fn round_trips_and_agrees_with_the_pure_rust_backend() {
        let img = gradient(96, 64);
        let turbo = TurboCodec.encode(&img, 90).unwrap();
        assert_eq!(find_metadata_segment(&turbo), None, "no metadata in what we serve");
        // Each backend decodes the other's output to nearly the same pixels.
        let zune = ZuneCodec.encode(&img, 90).unwrap();
        for jpeg in [&turbo, &zune] {
            let a = TurboCodec.decode(jpeg, &DecodeLimits::default()).unwrap();
            let b = ZuneCodec.decode(jpeg, &DecodeLimits::default()).unwrap();
            assert_eq!((a.image.dimensions(), a.source_components), ((96, 64), 3));
            let diff = a.image.as_raw().iter().zip(b.image.as_raw()).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
            assert!(diff <= 8, "backends differ by {diff} on one JPEG");
            let err = a.image.as_raw().iter().zip(img.as_raw()).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
            assert!(err <= 24, "round trip error {err}");
        }
    }

    #[test]
    fn limits_corruption_and_truncation_are_errors() {
        let jpeg = TurboCodec.encode(&gradient(64, 48), 80).unwrap();
        let small = DecodeLimits { max_width_px: 32, ..DecodeLimits::default() };
        assert!(matches!(TurboCodec.decode(&jpeg, &small), Err(CodecError::TooLarge { .. })));
        let few_bytes = DecodeLimits { max_encoded_bytes: 100, ..DecodeLimits::default() };
        assert!(matches!(TurboCodec.decode(&jpeg, &few_bytes), Err(CodecError::TooManyBytes { .. })));
        assert!(TurboCodec.decode(&[], &DecodeLimits::default()).is_err());
        assert!(TurboCodec.decode(b"not a jpeg at all", &DecodeLimits::default()).is_err());
        for cut in [4, jpeg.len() / 3, jpeg.len() - 2] {
            assert!(TurboCodec.decode(&jpeg[..cut], &DecodeLimits::default()).is_err(), "cut at {cut}");
            // The thread's decoder still works after a failure.
            let ok = TurboCodec.decode(&jpeg, &DecodeLimits::default()).unwrap();
            assert_eq!(ok.image.dimensions(), (64, 48), "after a cut at {cut}");
        }
        let mut flipped = jpeg.clone();
        let mid = flipped.len() / 2;
        flipped[mid..mid + 64].iter_mut().for_each(|b| *b = 0xFF);
        let _ = TurboCodec.decode(&flipped, &DecodeLimits::default()); // an error or pixels, never a crash
    }

    #[test]
    fn a_grayscale_jpeg_reports_one_component() {
        let gray = image::GrayImage::from_fn(32, 32, |x, _| image::Luma([(x * 8) as u8]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 80).encode_image(&gray).unwrap();
        let d = TurboCodec.decode(&jpeg, &DecodeLimits::default()).unwrap();
        assert_eq!((d.image.dimensions(), d.source_components), ((32, 32), 1));
    }

    /// Camera JPEGs in 4:2:0, 4:2:2 and 4:4:4 decode to planes that show
    /// the RGB decode's picture; others (4:1:1, grayscale) decode to RGB.
    #[test]
    fn frames_decode_to_planes_that_match_the_rgb_decode() {
        use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
        let img = gradient(75, 41);
        let encode = |sampling| {
            let mut out = Vec::new();
            let mut e = Encoder::new(&mut out, 92);
            e.set_sampling_factor(sampling);
            e.encode(img.as_raw(), 75, 41, ColorType::Rgb).unwrap();
            out
        };
        let limits = DecodeLimits::default();
        for (what, sampling) in
            [("4:2:0", SamplingFactor::R_4_2_0), ("4:2:2", SamplingFactor::R_4_2_2), ("4:4:4", SamplingFactor::R_4_4_4)]
        {
            let jpeg = encode(sampling);
            let frame = TurboCodec.decode_frame(&jpeg, &limits).unwrap();
            let Pixels::Yuv420(planes) = &frame.pixels else { panic!("{what}: not decoded to planes") };
            assert_eq!((planes.dimensions(), frame.source_components), ((75, 41), 3), "{what}");
            let rgb = TurboCodec.decode(&jpeg, &limits).unwrap().image;
            let diff = planes.to_rgb().as_raw().iter().zip(rgb.as_raw()).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
            // Upsampled and converted as libjpeg does: 4:2:0 to the bit (up
            // to its SIMD rounding); 4:2:2 and 4:4:4 had their chroma averaged.
            let max = if what == "4:2:0" { 1 } else { 6 };
            assert!(diff <= max, "{what}: planes differ from the RGB decode by {diff}");
        }
        let jpeg = encode(SamplingFactor::R_4_1_1);
        assert!(matches!(TurboCodec.decode_frame(&jpeg, &limits).unwrap().pixels, Pixels::Rgb(_)));
        let gray = image::GrayImage::from_fn(32, 32, |x, _| image::Luma([(x * 8) as u8]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 80).encode_image(&gray).unwrap();
        let d = TurboCodec.decode_frame(&jpeg, &limits).unwrap();
        assert!(matches!(d.pixels, Pixels::Rgb(_)) && d.source_components == 1);
    }

    /// Planes are encoded as they are: the served JPEG decodes to them.
    #[test]
    fn planes_encode_to_a_jpeg_that_decodes_to_them() {
        let limits = DecodeLimits::default();
        let jpeg = TurboCodec.encode(&gradient(75, 41), 90).unwrap();
        let Pixels::Yuv420(planes) = TurboCodec.decode_frame(&jpeg, &limits).unwrap().pixels else {
            panic!("not decoded to planes")
        };
        let served = TurboCodec.encode_yuv420(&planes, 90).unwrap();
        assert_eq!(find_metadata_segment(&served), None, "no metadata in what we serve");
        let Pixels::Yuv420(back) = TurboCodec.decode_frame(&served, &limits).unwrap().pixels else {
            panic!("not decoded to planes")
        };
        let (a, b) = (planes.planes(), back.planes());
        for (name, x, y) in [("Y", a.0, b.0), ("Cb", a.1, b.1), ("Cr", a.2, b.2)] {
            let diff = x.iter().zip(y).map(|(p, q)| p.abs_diff(*q)).max().unwrap();
            assert!(diff <= 4, "{name} off by {diff} after a q90 round trip");
        }
        // The pure-Rust backend encodes planes too (through RGB).
        let zune = ZuneCodec.encode_yuv420(&planes, 90).unwrap();
        assert_eq!(ZuneCodec.decode(&zune, &limits).unwrap().image.dimensions(), (75, 41));
    }

    /// Damage fails the planar decode exactly as it fails the RGB one.
    #[test]
    fn damaged_frames_fail_the_planar_decode_too() {
        let jpeg = TurboCodec.encode(&gradient(64, 48), 80).unwrap();
        let limits = DecodeLimits::default();
        for cut in [4, jpeg.len() / 3, jpeg.len() - 2] {
            assert!(TurboCodec.decode_frame(&jpeg[..cut], &limits).is_err(), "cut at {cut}");
            assert!(TurboCodec.decode_frame(&jpeg, &limits).is_ok(), "after a cut at {cut}");
        }
        let small = DecodeLimits { max_width_px: 32, ..limits };
        assert!(matches!(TurboCodec.decode_frame(&jpeg, &small), Err(CodecError::TooLarge { .. })));
        // Planes of another size than their layout's are refused, not read.
        assert!(reduce_to_420(&[0; 5], 4, 4, 2, 1).is_none());
        assert!(reduce_to_420(&[0; 4 * 4 + 2 * 2 * 4], 4, 4, 2, 1).is_some());
    }
}
