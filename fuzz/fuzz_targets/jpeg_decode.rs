//! Arbitrary bytes through the JPEG validator and every decode path in
//! the build (zune-jpeg always, libjpeg-turbo with the `turbojpeg`
//! feature: `cargo +nightly fuzz run jpeg_decode --features turbojpeg`).
//! Nothing may panic (libfuzzer-sys aborts on any panic, even one a
//! backend catches), and a backend may decode only what the validator
//! accepted, to the size its header says: a damaged frame is never a
//! picture (issue 10).
//!
//! Seeds: any JPEGs in fuzz/corpus/jpeg_decode, e.g. the fixtures in
//! tests/it/damaged/ and a few frames from the encoders.
#![no_main]

use libfuzzer_sys::fuzz_target;
use respectful::codec::{CodecError, DecodeLimits, JpegCodec, JpegSummary, ZuneCodec, validate_jpeg};

/// Small caps keep the fuzzer on the parsers, not on allocating pixels.
const LIMITS: DecodeLimits = DecodeLimits { max_width_px: 1024, max_height_px: 1024, max_encoded_bytes: 1 << 20 };

fn check(codec: &dyn JpegCodec, data: &[u8], validated: &Result<JpegSummary, CodecError>) {
    match (codec.decode(data, &LIMITS), validated) {
        (Ok(decoded), Ok(summary)) => {
            assert_eq!(decoded.image.dimensions(), (summary.width_px, summary.height_px), "{}", codec.name());
        }
        (Ok(_), Err(e)) => panic!("{} decoded a frame the validator rejects: {e}", codec.name()),
        (Err(_), _) => {}
    }
    // The mask step's decode (YCbCr planes with libjpeg-turbo) likewise.
    match (codec.decode_frame(data, &LIMITS), validated) {
        (Ok(frame), Ok(summary)) => {
            assert_eq!(frame.pixels.dimensions(), (summary.width_px, summary.height_px), "{}", codec.name());
        }
        (Ok(_), Err(e)) => panic!("{} decoded a frame for masking the validator rejects: {e}", codec.name()),
        (Err(_), _) => {}
    }
}

fuzz_target!(|data: &[u8]| {
    let validated = validate_jpeg(data, &LIMITS);
    check(&ZuneCodec, data, &validated);
    #[cfg(feature = "turbojpeg")]
    check(&respectful::codec::TurboCodec, data, &validated);
});
