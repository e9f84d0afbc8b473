//! Test frames from real encoders, where their entropy-coded data lies, and
//! the ways a network or a camera damages them.
//!
//! The `pillow_*.jpg` fixtures are libjpeg-turbo's own progressive
//! (successive approximation) and optimized-table output, which the
//! pure-Rust encoder cannot write. They are a synthetic 96x64 pattern, made
//! with Pillow 11 (libjpeg-turbo 3):
//!
//! ```python
//! im = Image.new("RGB", (96, 64)); px = im.load()
//! for y in range(64):
//!     for x in range(96):
//!         px[x, y] = (int(128 + 100 * math.sin(x / 5.0)), (x * y) % 256, int(255 * y / 64))
//! im.save("pillow_progressive_restarts_420.jpg", quality=85, progressive=True, restart_marker_blocks=3)
//! im.save("pillow_progressive_444.jpg", quality=85, progressive=True, subsampling=0)
//! im.save("pillow_optimized_restarts_422.jpg", quality=85, optimize=True, restart_marker_blocks=5, subsampling=1)
//! ```

use image::RgbImage;
use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
use respectful::codec::split_huffman_tables;
use std::ops::Range;

/// libjpeg-turbo's progressive and optimized output (see the module docs).
pub const FIXTURES: [(&str, &[u8]); 3] = [
    ("libjpeg progressive 4:2:0, restarts every 3 MCUs", include_bytes!("pillow_progressive_restarts_420.jpg")),
    ("libjpeg progressive 4:4:4", include_bytes!("pillow_progressive_444.jpg")),
    ("libjpeg optimized tables 4:2:2, restarts every 5 MCUs", include_bytes!("pillow_optimized_restarts_422.jpg")),
];

/// Frame size for the damage tests: a few MCU rows of each kind.
pub const WIDTH_PX: u32 = 160;
pub const HEIGHT_PX: u32 = 96;

/// A camera-like picture: gradients, edges and fine texture, so that the
/// entropy-coded data has the variety of a real frame (long and short
/// codes, big and small coefficients).
pub fn scene(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        let hash = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)).rotate_left(13);
        let grain = (hash % 40) as i32 - 20;
        let check = if (x / 12 + y / 9) % 2 == 0 { 50 } else { -30 };
        let disc = if (x as i32 - 60).pow(2) + (y as i32 - 40).pow(2) < 400 { 90 } else { 0 };
        let px = |base: i32| (base + grain + check + disc).clamp(0, 255) as u8;
        image::Rgb([px((x * 200 / width) as i32), px((y * 180 / height) as i32 + 30), px(128 - disc)])
    })
}

/// jpeg-encoder output of `img` at quality 80.
pub fn encode(img: &RgbImage, sampling: SamplingFactor, restart_mcus: u16, progressive: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = Encoder::new(&mut out, 80);
    e.set_sampling_factor(sampling);
    e.set_restart_interval(restart_mcus);
    e.set_progressive(progressive);
    e.encode(img.as_raw(), img.width() as u16, img.height() as u16, ColorType::Rgb).unwrap();
    out
}

/// An undamaged frame and what it is.
pub struct Variant {
    pub name: String,
    pub jpeg: Vec<u8>,
}

/// Every kind of frame the README says cameras send, from the encoders we
/// have (the pure-Rust one always, libjpeg-turbo's through the fixtures
/// and, with the `turbojpeg` feature, directly).
pub fn variants() -> Vec<Variant> {
    let img = scene(WIDTH_PX, HEIGHT_PX);
    let odd = scene(75, 41);
    let mut out = Vec::new();
    let samplings = [
        ("4:4:4", SamplingFactor::R_4_4_4),
        ("4:2:2", SamplingFactor::R_4_2_2),
        ("4:2:0", SamplingFactor::R_4_2_0),
        ("4:1:1", SamplingFactor::R_4_1_1),
    ];
    for (name, sampling) in samplings {
        for restart in [0, 1, 7] {
            out.push(Variant {
                name: format!("{name}, restart {restart}"),
                jpeg: encode(&img, sampling, restart, false),
            });
        }
        out.push(Variant { name: format!("{name}, 75x41, restart 3"), jpeg: encode(&odd, sampling, 3, false) });
        out.push(Variant { name: format!("{name}, progressive"), jpeg: encode(&img, sampling, 0, true) });
        out.push(Variant { name: format!("{name}, progressive, restart 5"), jpeg: encode(&img, sampling, 5, true) });
    }
    for restart in [0, 4] {
        let (bare, _) = split_huffman_tables(&encode(&img, SamplingFactor::R_4_2_2, restart, false)).unwrap();
        out.push(Variant { name: format!("4:2:2, no Huffman tables, restart {restart}"), jpeg: bare });
    }
    let gray = image::DynamicImage::ImageRgb8(img.clone()).to_luma8();
    let mut jpeg = Vec::new();
    let mut e = Encoder::new(&mut jpeg, 80);
    e.set_restart_interval(6);
    e.encode(gray.as_raw(), WIDTH_PX as u16, HEIGHT_PX as u16, ColorType::Luma).unwrap();
    out.push(Variant { name: "grayscale, restart 6".into(), jpeg });
    for (name, bytes) in FIXTURES {
        out.push(Variant { name: name.into(), jpeg: bytes.to_vec() });
    }
    #[cfg(feature = "turbojpeg")]
    out.extend(turbo_variants(&img));
    out
}

/// libjpeg-turbo's own baseline output, and its lossless progressive
/// transform of it (successive approximation).
#[cfg(feature = "turbojpeg")]
fn turbo_variants(img: &RgbImage) -> Vec<Variant> {
    use respectful::codec::{JpegCodec, TurboCodec};
    let baseline = TurboCodec.encode(img, 80).unwrap();
    let mut transform = turbojpeg::Transform::default();
    transform.progressive = true;
    let progressive = turbojpeg::Transformer::new().unwrap().transform_to_vec(&transform, &baseline).unwrap();
    vec![
        Variant { name: "libjpeg-turbo 4:2:0".into(), jpeg: baseline },
        Variant { name: "libjpeg-turbo progressive transform".into(), jpeg: progressive },
    ]
}

/// Where one scan's entropy-coded data lies, found by a walk independent
/// of the validator under test.
#[derive(Debug, Clone)]
pub struct ScanLayout {
    /// The data of each restart interval (markers excluded).
    pub intervals: Vec<Range<usize>>,
    /// Offsets of the RST markers between the intervals.
    pub restarts: Vec<usize>,
}

/// The scans of `jpeg`, in order.
pub fn layout(jpeg: &[u8]) -> Vec<ScanLayout> {
    let mut scans = Vec::new();
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        assert_eq!(jpeg[i], 0xFF, "test frame structure at {i}");
        let marker = jpeg[i + 1];
        if marker == 0xD9 {
            break;
        }
        let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
        i += 2 + len;
        if marker != 0xDA {
            continue;
        }
        let mut scan = ScanLayout { intervals: Vec::new(), restarts: Vec::new() };
        let mut start = i;
        loop {
            if jpeg[i] == 0xFF && jpeg[i + 1] != 0x00 {
                scan.intervals.push(start..i);
                if (0xD0..=0xD7).contains(&jpeg[i + 1]) {
                    scan.restarts.push(i);
                    i += 2;
                    start = i;
                    continue;
                }
                break;
            }
            i += if jpeg[i] == 0xFF { 2 } else { 1 };
        }
        scans.push(scan);
    }
    scans
}

/// `jpeg` with `bytes` in place of `jpeg[at..at + bytes.len()]`.
pub fn overwrite(jpeg: &[u8], at: usize, bytes: &[u8]) -> Vec<u8> {
    let mut out = jpeg.to_vec();
    out[at..at + bytes.len()].copy_from_slice(bytes);
    out
}

/// `jpeg` without `jpeg[range]`.
pub fn cut_out(jpeg: &[u8], range: Range<usize>) -> Vec<u8> {
    [&jpeg[..range.start], &jpeg[range.end..]].concat()
}

/// `jpeg` with `bytes` inserted at `at`.
pub fn insert(jpeg: &[u8], at: usize, bytes: &[u8]) -> Vec<u8> {
    [&jpeg[..at], bytes, &jpeg[at..]].concat()
}
