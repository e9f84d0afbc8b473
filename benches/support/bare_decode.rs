//! The bare decoders to RGB, as a proxy without our JPEG validation and
//! drift test would call them (the benchmarks' codec floor).

/// zune-jpeg to RGB (with the standard Huffman tables MJPEG frames leave out).
#[allow(dead_code)]
pub fn zune(jpeg: &[u8]) -> Vec<u8> {
    use zune_core::{bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions};
    let options = DecoderOptions::new_fast().jpeg_set_out_colorspace(ColorSpace::RGB);
    let jpeg = respectful::codec::with_standard_huffman_tables(jpeg);
    zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(&jpeg[..]), options).decode().expect("decodes")
}

/// libjpeg-turbo to RGB.
#[cfg(feature = "turbojpeg")]
pub fn turbo(jpeg: &[u8]) -> Vec<u8> {
    let mut d = turbojpeg::Decompressor::new().expect("handle");
    let h = d.read_header(jpeg).expect("header");
    let mut px = vec![0u8; h.width * h.height * 3];
    let out = turbojpeg::Image {
        pixels: px.as_mut_slice(),
        width: h.width,
        pitch: h.width * 3,
        height: h.height,
        format: turbojpeg::PixelFormat::RGB,
    };
    d.decompress(jpeg, out).expect("decodes");
    px
}
