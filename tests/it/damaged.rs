//! Damaged camera frames must never decode "fine" (issue 10): every backend
//! returns a [`CodecError::Damaged`] saying what was wrong and where, and
//! every undamaged kind of frame the README lists still decodes.
//!
//! Why it matters: the pipeline turns a decode error into a privacy hold,
//! but a decoder that papers over damage hands it a picture. Left to
//! themselves, zune-jpeg and libjpeg-turbo resynchronise at the next RSTn
//! after garbage, ignore RST numbering, and fill what a truncated scan
//! lacks with grey; when the damage covers the rows with the colored marker
//! (paper section 6) the face rows still decode and are served in the
//! clear. Measured on the frames below before the validator existed
//! (zune-jpeg in its default mode, libjpeg-turbo through `turbojpeg` 0.5):
//! 99% of garbage runs inside an interval, 100% of removed, duplicated or
//! renumbered RST markers and 99% of truncations decoded without an error.
//!
//! Frames come from the real encoders (jpeg-encoder in every sampling,
//! with and without restart intervals, progressive, without DHT;
//! libjpeg-turbo's progressive and optimized output as fixtures, and its
//! baseline and progressive transform with the `turbojpeg` feature), and
//! are then damaged the ways networks and cameras damage them (T.81 B.1,
//! F.1.2.3 for restart intervals). Where the damage lies is found by a
//! marker walk of the test's own (`frames::layout`), not the validator's.
//!
//! Bytes after EOI are accepted: cameras pad frames, neither decoder reads
//! past EOI, and the proxy serves its own encode, never the camera's bytes.

pub mod frames;

use frames::{ScanLayout, Variant, cut_out, insert, layout, overwrite, variants};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use respectful::codec::{
    CodecError, DamageKind, DecodeLimits, JpegCodec, JpegDamage, JpegSummary, Plane, ScanPos, ZuneCodec, validate_jpeg,
};
use std::sync::OnceLock;

/// Every JPEG backend in this build.
fn backends() -> Vec<&'static dyn JpegCodec> {
    #[allow(unused_mut)]
    let mut out: Vec<&'static dyn JpegCodec> = vec![&ZuneCodec];
    #[cfg(feature = "turbojpeg")]
    out.push(&respectful::codec::TurboCodec);
    out
}

/// The variants, built once for the whole test binary.
fn all_variants() -> &'static [Variant] {
    static VARIANTS: OnceLock<Vec<Variant>> = OnceLock::new();
    VARIANTS.get_or_init(variants)
}

/// Variants with restart markers.
fn with_restarts() -> impl Iterator<Item = (&'static Variant, Vec<ScanLayout>)> {
    all_variants().iter().map(|v| (v, layout(&v.jpeg))).filter(|(_, l)| l.iter().any(|s| !s.restarts.is_empty()))
}

/// What every backend says about `jpeg`, which must be damaged: one and
/// the same [`JpegDamage`] (all of them validate first).
fn damage(jpeg: &[u8], what: &str) -> JpegDamage {
    let mut found: Option<JpegDamage> = None;
    for codec in backends() {
        match codec.decode(jpeg, &DecodeLimits::default()) {
            Err(CodecError::Damaged(d)) => {
                if let Some(first) = &found {
                    assert_eq!(&d, first, "{what}: backends disagree");
                }
                found = Some(d);
            }
            Err(other) => panic!("{what}: {} returned {other:?}, not a damage report", codec.name()),
            Ok(_) => panic!("{what}: {} decoded a damaged frame", codec.name()),
        }
    }
    found.unwrap()
}

/// A damage in the entropy-coded data is reported at the first byte of the
/// symbol (or run of symbols) that does not decode, which may start this
/// many bytes before the damaged byte: a code of up to 16 bits and up to
/// 15 magnitude bits.
const SYMBOL_BYTES: usize = 4;

/// Where in the entropy-coded data a damage was found, if it was there.
fn scan_pos(kind: &DamageKind) -> Option<ScanPos> {
    use DamageKind as K;
    match *kind {
        K::BadHuffmanCode { at }
        | K::BadSymbol { at, .. }
        | K::CoefficientPastBand { at }
        | K::DcOutOfRange { at, .. }
        | K::AcOutOfRange { at, .. }
        | K::ZeroRunAtEnd { at }
        | K::EobRunPastInterval { at }
        | K::EndsInScan { at }
        | K::IntervalOverrun { at }
        | K::ExtraBytes { at, .. }
        | K::BadPadding { at }
        | K::MissingRestart { at, .. }
        | K::RestartOutOfSequence { at, .. }
        | K::ExtraRestart { at } => Some(at),
        _ => None,
    }
}

/// (scan, interval) of a damage that must have been found in the
/// entropy-coded data.
fn where_found(d: &JpegDamage, what: &str) -> (u16, u32) {
    let at = scan_pos(&d.kind).unwrap_or_else(|| panic!("{what}: {d} is not located in a scan"));
    (at.scan, at.interval)
}

/// Checks that damage at (scan, interval) `damaged` was reported there:
/// in a progressive frame, a later scan may be the first to see it (an AC
/// refinement scan reads which coefficients the earlier scans made
/// nonzero, T.81 G.1.2.3).
fn assert_found_in(d: &JpegDamage, damaged: (u16, u32), progressive: bool, what: &str) -> Result<(), String> {
    let Some(at) = scan_pos(&d.kind) else { return Ok(()) };
    let later_scan = progressive && at.scan > damaged.0;
    if (at.scan, at.interval) == damaged || later_scan {
        Ok(())
    } else {
        Err(format!("{what}: damage in scan {}, interval {}, reported as {d}", damaged.0, damaged.1))
    }
}

/// (scan, interval) holding byte `offset` of the data, if it is entropy
/// data or a marker between intervals (which counts for the interval it
/// ends).
fn interval_of(layout: &[ScanLayout], offset: usize) -> Option<(u16, u32)> {
    for (s, scan) in layout.iter().enumerate() {
        let (start, end) = (scan.intervals[0].start, scan.intervals.last().unwrap().end);
        if (start..=end).contains(&offset) {
            let i = scan.restarts.iter().filter(|&&m| m + 2 <= offset).count();
            return Some((s as u16, i as u32));
        }
    }
    None
}

/// Every kind of frame the README lists decodes on every backend, to the
/// size its header says, and the backends agree on the pixels (which is
/// how zune-jpeg's 4:1:1 restart bug was found: ZuneCodec refuses those).
#[test]
fn every_undamaged_variant_decodes_on_every_backend() {
    let names: Vec<&str> = all_variants().iter().map(|v| v.name.as_str()).collect();
    for listed in ["4:4:4", "4:2:2", "4:2:0", "4:1:1", "restart 7", "progressive", "no Huffman tables"] {
        assert!(names.iter().any(|n| n.contains(listed)), "no {listed} variant in {names:?}");
    }
    for v in all_variants() {
        let s = validate_jpeg(&v.jpeg, &DecodeLimits::default()).unwrap_or_else(|e| panic!("{}: {e}", v.name));
        let mut decoded = Vec::new();
        for codec in backends() {
            if zune_refuses(codec, &s) {
                // zune-jpeg misdecodes these; ZuneCodec refuses them.
                let refused = codec.decode(&v.jpeg, &DecodeLimits::default());
                assert!(matches!(refused, Err(CodecError::Unsupported(_))), "{}: {refused:?}", v.name);
                continue;
            }
            let d = codec.decode(&v.jpeg, &DecodeLimits::default()).unwrap_or_else(|e| panic!("{}: {e}", v.name));
            assert_eq!(d.image.dimensions(), (s.width_px, s.height_px), "{} by {}", v.name, codec.name());
            decoded.push(d.image);
        }
        for other in decoded.iter().skip(1) {
            let diff = other.as_raw().iter().zip(decoded[0].as_raw()).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
            assert!(diff <= 12, "{}: backends differ by {diff}", v.name);
        }
    }
}

/// Whether `codec` is ZuneCodec and refuses this valid frame (4:1:1 with
/// restarts mid-row, which zune-jpeg misdecodes; see `codec::zune`).
fn zune_refuses(codec: &dyn JpegCodec, s: &JpegSummary) -> bool {
    codec.name() == ZuneCodec.name() && s.max_sampling.0 == 4 && s.restarts_mid_row
}

/// Bytes after EOI are accepted and change nothing.
#[test]
fn junk_after_eoi_is_accepted_and_not_decoded() {
    for v in all_variants().iter().take(6) {
        let padded = [&v.jpeg[..], &[0u8; 37], &[0xFF, 0xD8, 0xFF, 0x00, 0x12]].concat();
        let s = validate_jpeg(&padded, &DecodeLimits::default()).unwrap();
        assert_eq!((s.end_bytes, s.trailing_bytes), (v.jpeg.len(), 42));
        for codec in backends() {
            let plain = codec.decode(&v.jpeg, &DecodeLimits::default()).unwrap();
            let padded = codec.decode(&padded, &DecodeLimits::default()).unwrap();
            assert_eq!(plain.image, padded.image, "{} by {}", v.name, codec.name());
        }
    }
}

#[test]
fn a_missing_eoi_is_an_error() {
    for v in all_variants() {
        let end = v.jpeg.len() - 2;
        assert_eq!(&v.jpeg[end..], &[0xFF, 0xD9]);
        let d = damage(&v.jpeg[..end], &v.name);
        assert_eq!((d.kind, d.offset), (DamageKind::MissingEoi, end), "{}", v.name);
        // Something else where EOI belongs.
        let d = damage(&[&v.jpeg[..end], &[0x12, 0x34, 0x56]].concat(), &v.name);
        assert!(d.offset >= end && d.offset <= end + 3, "{}: {d}", v.name);
    }
}

/// A restart marker taken out: interval k runs on into interval k + 1's
/// data, which the validator sees at the end of interval k.
#[test]
fn a_removed_restart_marker_is_an_error_at_its_interval() {
    for (v, layout) in with_restarts() {
        for (s, scan) in layout.iter().enumerate() {
            for (k, &m) in scan.restarts.iter().enumerate() {
                let what = format!("{}: RST {k} of scan {s} removed", v.name);
                let d = damage(&cut_out(&v.jpeg, m..m + 2), &what);
                assert_eq!(where_found(&d, &what), (s as u16, k as u32), "{what}: {d}");
                assert!(
                    matches!(d.kind, DamageKind::ExtraBytes { .. } | DamageKind::BadPadding { .. })
                        || matches!(d.kind, DamageKind::MissingRestart { .. } | DamageKind::EobRunPastInterval { .. }),
                    "{what}: {d}"
                );
            }
        }
    }
}

/// A restart marker sent twice: an empty interval between them.
#[test]
fn a_duplicated_restart_marker_is_an_error() {
    for (v, layout) in with_restarts() {
        for (s, scan) in layout.iter().enumerate() {
            for (k, &m) in scan.restarts.iter().enumerate() {
                let what = format!("{}: RST {k} of scan {s} duplicated", v.name);
                let d = damage(&insert(&v.jpeg, m, &v.jpeg[m..m + 2]), &what);
                let (ds, di) = where_found(&d, &what);
                assert!(ds == s as u16 && (di == k as u32 || di == k as u32 + 1), "{what}: {d}");
            }
        }
    }
}

/// RSTn numbers must run 0..7 in sequence: one renumbered, or two
/// neighbours swapped, is found at the first wrong one.
#[test]
fn renumbered_and_reordered_restart_markers_are_errors() {
    for (v, layout) in with_restarts() {
        for (s, scan) in layout.iter().enumerate() {
            for (k, &m) in scan.restarts.iter().enumerate() {
                let expected = (k % 8) as u8;
                assert_eq!(v.jpeg[m + 1], 0xD0 + expected, "{}: test layout", v.name);
                let what = format!("{}: RST {k} of scan {s} renumbered", v.name);
                let mut jpeg = v.jpeg.clone();
                jpeg[m + 1] = 0xD0 + (expected + 3) % 8;
                let d = damage(&jpeg, &what);
                assert_eq!(where_found(&d, &what), (s as u16, k as u32), "{what}: {d}");
                assert!(
                    matches!(d.kind, DamageKind::RestartOutOfSequence { expected: e, found: f, .. }
                        if e == expected && f == (expected + 3) % 8),
                    "{what}: {d}"
                );
                if let Some(&next) = scan.restarts.get(k + 1) {
                    let what = format!("{}: RST {k} and {} of scan {s} swapped", v.name, k + 1);
                    let mut jpeg = v.jpeg.clone();
                    jpeg.swap(m + 1, next + 1);
                    let d = damage(&jpeg, &what);
                    assert_eq!(where_found(&d, &what), (s as u16, k as u32), "{what}: {d}");
                    assert!(matches!(d.kind, DamageKind::RestartOutOfSequence { .. }), "{what}: {d}");
                }
            }
        }
    }
}

/// A frame cut exactly where an interval ends (before its RST, or right
/// after it), with or without an EOI put after the cut: every interval
/// decodes cleanly, but the frame has too few of them.
#[test]
fn a_frame_cut_at_an_interval_boundary_is_an_error() {
    for (v, layout) in with_restarts() {
        for (s, scan) in layout.iter().enumerate() {
            for (k, &m) in scan.restarts.iter().enumerate() {
                for (cut, interval) in [(m, k), (m + 2, k + 1)] {
                    for eoi in [&[][..], &[0xFF, 0xD9]] {
                        let what = format!("{}: cut at {cut} (RST {k} of scan {s}) + {eoi:02x?}", v.name);
                        let d = damage(&[&v.jpeg[..cut], eoi].concat(), &what);
                        assert!(d.offset <= cut + eoi.len(), "{what}: {d}");
                        assert_eq!(where_found(&d, &what), (s as u16, interval as u32), "{what}: {d}");
                    }
                }
            }
        }
    }
}

/// Truncated every few bytes through every scan, the cut end alone or with
/// an EOI after it: always an error, found where the cut is.
#[test]
fn truncation_anywhere_in_the_scans_is_an_error() {
    let mut cuts = 0;
    for v in all_variants() {
        let layout = layout(&v.jpeg);
        let first = layout[0].intervals[0].start;
        let last = layout.last().unwrap().intervals.last().unwrap().end;
        // `last` is where EOI starts: cut there, the frame is only missing
        // its EOI (`a_missing_eoi_is_an_error`).
        for cut in (first..last).step_by(11).chain([last - 1]) {
            for eoi in [&[][..], &[0xFF, 0xD9]] {
                let what = format!("{}: cut at {cut} of {} + {eoi:02x?}", v.name, v.jpeg.len());
                let d = damage(&[&v.jpeg[..cut], eoi].concat(), &what);
                assert!(d.offset <= cut + eoi.len(), "{what}: {d}");
                if let (Some(found), Some(cut_in)) = (scan_pos(&d.kind), interval_of(&layout, cut)) {
                    assert_eq!((found.scan, found.interval), cut_in, "{what}: {d}");
                }
                cuts += 1;
            }
        }
    }
    assert!(cuts > 3000, "{cuts} cuts");
}

/// One byte of the scan data XORed with a random value. Not every such
/// flip is detectable (one inside a coefficient's magnitude bits is other
/// valid data: a slightly different, complete picture), so this asserts
/// that each detected one is reported where it is (at most [`SYMBOL_BYTES`] before), and that most are
/// detected (without the validator: under 4%, with it: about half).
#[test]
fn flipped_bytes_in_the_scan_are_found_where_they_are() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (mut flips, mut found) = (0, 0);
    for v in all_variants() {
        let layout = layout(&v.jpeg);
        let progressive = validate_jpeg(&v.jpeg, &DecodeLimits::default()).unwrap().progressive;
        let data: Vec<usize> = layout.iter().flat_map(|s| s.intervals.iter().cloned().flatten()).collect();
        for _ in 0..40 {
            let at = data[rng.random_range(0..data.len())];
            let mut jpeg = v.jpeg.clone();
            jpeg[at] ^= rng.random_range(1..=255u8);
            flips += 1;
            if let Some(d) = outcome(&jpeg, &format!("{}: byte {at} flipped", v.name)) {
                found += 1;
                assert!(d.offset + SYMBOL_BYTES >= at, "{}: byte {at} flipped, reported before it: {d}", v.name);
                if let Some(flipped_in) = interval_of(&layout, at) {
                    assert_found_in(&d, flipped_in, progressive, &format!("{}: byte {at} flipped", v.name)).unwrap();
                }
            }
        }
    }
    assert!(found * 10 >= flips * 3, "only {found} of {flips} flipped bytes found");
}

/// Every backend's verdict on a possibly damaged frame: the damage, or
/// `None` when the validator accepts it.
fn outcome(jpeg: &[u8], what: &str) -> Option<JpegDamage> {
    match validate_jpeg(jpeg, &DecodeLimits::default()) {
        Ok(s) => {
            for codec in backends() {
                // A backend may refuse more than the validator (that fails
                // closed: libjpeg-turbo finds a bad Huffman code in a few
                // frames without DHT that the validator accepts), but what
                // it decodes has the header's size.
                if let Ok(d) = codec.decode(jpeg, &DecodeLimits::default()) {
                    assert_eq!(d.image.dimensions(), (s.width_px, s.height_px), "{what}");
                }
            }
            None
        }
        Err(CodecError::Damaged(_)) => Some(damage(jpeg, what)),
        Err(e) => panic!("{what}: {e:?} is not a damage report"),
    }
}

/// Random bytes over part of an interval (the fault the issue measured:
/// garbage over the marker's rows), never starting right after a 0xFF, so
/// that the damage stays inside the interval's data.
fn garbage_in_an_interval(jpeg: &[u8], layout: &[ScanLayout], rng: &mut ChaCha8Rng) -> (Vec<u8>, (u16, u32), usize) {
    let intervals: Vec<(u16, u32, std::ops::Range<usize>)> = layout
        .iter()
        .enumerate()
        .flat_map(|(s, scan)| scan.intervals.iter().enumerate().map(move |(i, r)| (s as u16, i as u32, r.clone())))
        .filter(|(_, _, r)| r.len() >= 4)
        .collect();
    loop {
        let (s, i, r) = intervals[rng.random_range(0..intervals.len())].clone();
        let n = rng.random_range(4..=32usize).min(r.len());
        let at = rng.random_range(r.start..=r.end - n);
        if jpeg[at - 1] == 0xFF {
            continue;
        }
        let bytes: Vec<u8> = (0..n).map(|_| rng.random_range(0..0xFFu8)).collect();
        return (overwrite(jpeg, at, &bytes), (s, i), at);
    }
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config { cases: 48, ..Default::default() })]

    /// Garbage inside restart intervals, 32 frames per case. Each one
    /// detected is reported in the interval that holds the garbage, not
    /// before its first symbol; and at least a quarter are detected (garbage
    /// that decodes to exactly the interval's MCUs and padding is valid
    /// data: about 12% of these; without the validator over 97% decode).
    #[test]
    fn garbage_inside_restart_intervals_is_found_in_its_interval(variant in 0usize..1000, seed in proptest::prelude::any::<u64>()) {
        let v = &all_variants()[variant % all_variants().len()];
        let layout = layout(&v.jpeg);
        let progressive = validate_jpeg(&v.jpeg, &DecodeLimits::default()).unwrap().progressive;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut found = 0;
        for _ in 0..32 {
            let (jpeg, interval, at) = garbage_in_an_interval(&v.jpeg, &layout, &mut rng);
            let what = format!("{}: garbage at {at}", v.name);
            if let Some(d) = outcome(&jpeg, &what) {
                found += 1;
                proptest::prop_assert!(d.offset + SYMBOL_BYTES >= at, "{}: reported before it: {}", what, d);
                proptest::prop_assert!(scan_pos(&d.kind).is_some(), "{}: {} is not located in a scan", what, d);
                if let Err(e) = assert_found_in(&d, interval, progressive, &what) {
                    proptest::prop_assert!(false, "{}", e);
                }
            }
        }
        proptest::prop_assert!(found >= 8, "{}: only {} of 32 found", v.name, found);
    }
}

/// A picture that is offset in brightness from one MCU to the end of the
/// scan, as a flipped bit in a DC difference leaves it, is refused by every
/// backend with where the offset starts (`codec::drift`), while the same
/// picture without it decodes. The offset is drawn into the picture before
/// encoding, so the JPEG itself is valid: no check of the data could tell.
#[test]
fn a_picture_offset_from_one_mcu_on_is_refused_by_every_backend() {
    use jpeg_encoder::SamplingFactor;
    // A smooth, camera-like picture: shading, soft shapes, a little noise.
    let (w, h) = (320u32, 240u32);
    let clean = image::RgbImage::from_fn(w, h, |x, y| {
        let noise = ((x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)) % 5) as f32 - 2.0;
        let shade = 70.0 + 0.25 * x as f32 + 0.2 * y as f32 + 25.0 * (x as f32 / 41.0).sin() + noise;
        let px = |v: f32| v.clamp(0.0, 255.0) as u8;
        image::Rgb([px(shade + 20.0), px(shade), px(shade * 0.8)])
    });
    for (sampling, mcu) in [(SamplingFactor::R_4_2_0, 16u32), (SamplingFactor::R_4_4_4, 8)] {
        let (from_row, from_col, delta) = (96 / mcu, 112 / mcu, 40i32);
        let cols = w / mcu;
        let drifted = image::RgbImage::from_fn(w, h, |x, y| {
            let p = *clean.get_pixel(x, y);
            if (y / mcu) * cols + x / mcu < from_row * cols + from_col {
                return p;
            }
            image::Rgb(p.0.map(|c| (i32::from(c) + delta).clamp(0, 255) as u8))
        });
        let ok = frames::encode(&clean, sampling, 0, false);
        let bad = frames::encode(&drifted, sampling, 0, false);
        // With restart markers a drift ends at the interval's end; not looked for.
        let with_restarts = frames::encode(&drifted, sampling, 4, false);
        for codec in backends() {
            let limits = DecodeLimits::default();
            codec.decode(&ok, &limits).unwrap_or_else(|e| panic!("{} {sampling:?}: {e}", codec.name()));
            for result in [codec.decode(&bad, &limits).map(|_| ()), codec.decode_frame(&bad, &limits).map(|_| ())] {
                let Err(CodecError::Drift(d)) = result else {
                    panic!("{} {sampling:?}: {result:?}", codec.name());
                };
                assert_eq!((d.mcu_row, d.mcu_col), (from_row, from_col), "{} {sampling:?}", codec.name());
                assert!((i32::from(d.levels) - delta).abs() <= 6, "{} {sampling:?}: {d:?}", codec.name());
                assert!(d.to_string().contains("damaged JPEG"), "{d}");
            }
            codec.decode(&with_restarts, &limits).unwrap_or_else(|e| panic!("{} {sampling:?}: {e}", codec.name()));
        }
    }
}

/// A color cast from one MCU on, as a flipped bit in a Cb or Cr DC
/// difference leaves it, is refused by every backend, even one strong
/// enough to clip most of the picture's red to 0 (in RGB its chroma could
/// not be read back, which once let such a frame through the pure-Rust
/// backend with two wearers' hats out of the classifier's range). The
/// picture is written in YCbCr, so the cast is in the JPEG as it is.
#[test]
fn a_color_cast_from_one_mcu_on_is_refused_by_every_backend() {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
    let (w, h) = (320u32, 240u32);
    let (from_row, from_col) = (5u32, 7u32);
    let ycbcr = |cast: f32| -> Vec<u8> {
        let mut out = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let noise = ((x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)) % 5) as f32 - 2.0;
                // Shapes of all brightnesses, so how much of the red clips
                // varies from MCU to MCU.
                let shapes = 45.0 * (x as f32 / 7.0).sin() * (y as f32 / 9.0).cos();
                let luma = 85.0 + 0.1 * x as f32 + shapes + noise;
                let cb = 120.0 + 6.0 * (y as f32 / 37.0).cos();
                let mut cr = 140.0 + 5.0 * (x as f32 / 53.0).sin();
                if (y / 16) * (w / 16) + x / 16 >= from_row * (w / 16) + from_col {
                    cr += cast;
                }
                out.extend([luma, cb, cr].map(|v| v.clamp(0.0, 255.0) as u8));
            }
        }
        out
    };
    let encode = |pixels: &[u8]| {
        let mut jpeg = Vec::new();
        let mut encoder = Encoder::new(&mut jpeg, 90);
        encoder.set_sampling_factor(SamplingFactor::R_4_2_0);
        encoder.encode(pixels, w as u16, h as u16, ColorType::Ycbcr).expect("encode");
        jpeg
    };
    // A strong cast takes most of its pixels' red below 0
    // (R = Y + 1.402 (Cr - 128)), a mild one none.
    let strong = ycbcr(-95.0);
    let cast_px: Vec<&[u8]> = strong.chunks_exact(3).filter(|p| p[2] < 100).collect();
    let clipped = cast_px.iter().filter(|p| f32::from(p[0]) + 1.402 * (f32::from(p[2]) - 128.0) < 0.0).count();
    assert!(3 * clipped > 2 * cast_px.len(), "{clipped} of {} pixels clip", cast_px.len());
    let limits = DecodeLimits::default();
    let ok = encode(&ycbcr(0.0));
    for codec in backends() {
        codec.decode(&ok, &limits).unwrap_or_else(|e| panic!("{}: {e}", codec.name()));
    }
    for (cast, pixels) in [(-95.0, strong.clone()), (-30.0, ycbcr(-30.0))] {
        let bad = encode(&pixels);
        for codec in backends() {
            for result in [codec.decode(&bad, &limits).map(|_| ()), codec.decode_frame(&bad, &limits).map(|_| ())] {
                let Err(CodecError::Drift(d)) = result else {
                    panic!("{} {cast}: {result:?}", codec.name());
                };
                assert_eq!(
                    (d.plane, d.mcu_row, d.mcu_col),
                    (Plane::Cr, from_row, from_col),
                    "{} {cast}: {d:?}",
                    codec.name()
                );
                // Read from upsampled chroma, a cast shows at least half its size.
                assert!(f32::from(d.levels) <= 0.5 * cast, "{} {cast}: {d:?}", codec.name());
            }
        }
    }
}

/// Undamaged pictures of a hash texture (power-of-two periods, every level
/// in one MCU) are not taken for damage by any backend: such frames once
/// failed when a drift's short run near a row's end was allowed to be a
/// single MCU (one frame in 256 at 1 MCU, another at 2).
#[test]
fn hash_textures_are_not_drifts() {
    let limits = DecodeLimits::default();
    for n in 0..=255u8 {
        let img = image::RgbImage::from_fn(320, 240, |x, y| {
            let h = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503) ^ u32::from(n)) as u8;
            image::Rgb([n, h, h.wrapping_mul(7)])
        });
        for codec in backends() {
            let jpeg = codec.encode(&img, 95).expect("encodable");
            codec.decode(&jpeg, &limits).unwrap_or_else(|e| panic!("{} frame {n}: {e}", codec.name()));
        }
    }
}
