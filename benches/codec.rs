//! What the strict JPEG validation costs next to a decode. Every camera
//! frame is validated (`codec::validate_jpeg`: structure, tables, and a
//! Huffman pass over every restart interval) before it is decoded, so the
//! figure that matters is validate / decode; the target is well under 20%.
//!
//! `cargo bench --bench codec` (add `--features turbojpeg` for libjpeg-turbo).
//! Frames are synthetic camera scenes (a hat wearer in a cluttered lab,
//! sensor noise) at 640x480 and 1920x1080, encoded at camera quality by
//! jpeg-encoder in the layouts cameras send: 4:2:0, 4:2:0 with a restart
//! marker every MCU row, 4:2:2 with restarts, and progressive. Columns, ms
//! per frame: `validate` alone, the bare decoder (`raw decode`: zune-jpeg
//! or libjpeg-turbo called directly), and the backend's `decode`, which is
//! validate + decode. Each is the sum over the frames of each frame's
//! fastest pass, divided by the frame count: the machine is shared, and the
//! fastest pass is the one least disturbed; the ratio is taken from those.

use image::RgbImage;
use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
use respectful::codec::{DecodeLimits, JpegCodec, ZuneCodec, validate_jpeg};
use respectful::masking::MarkerPreset;
use respectful::sim::palette::HAT_YELLOW;
use respectful::sim::scenarios::{Cast, Walk};
use respectful::sim::script::{BackgroundStyle, MarkerSpec};
use respectful::sim::{CAMERA_JPEG_QUALITY, Scene};
use std::hint::black_box;
use std::time::Instant;

/// Frames per size; each is timed `PASSES` times after a warm-up.
const FRAMES: u32 = 6;
const PASSES: usize = 15;

fn frames(width: u32, height: u32) -> Vec<RgbImage> {
    let hat = MarkerSpec { kind: MarkerPreset::Hat, color: HAT_YELLOW, stripes: false };
    let mut cast = Cast::new(width, height, 1.0, 7, hat, BackgroundStyle::Lab);
    let (x, feet, face) = (width as f32 * 0.3, height as f32 * 0.9, height as f32 * 0.09);
    cast.person(Walk::start(0.0, x, feet, face).to(x + 60.0, feet, 60.0), true, None, None);
    let scene = Scene::new(cast.finish(), 7).expect("valid script");
    (0..FRAMES).map(|i| scene.render_image(i * 3)).collect()
}

fn encode(img: &RgbImage, sampling: SamplingFactor, restart_mcus: u16, progressive: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = Encoder::new(&mut out, CAMERA_JPEG_QUALITY);
    e.set_sampling_factor(sampling);
    e.set_restart_interval(restart_mcus);
    e.set_progressive(progressive);
    e.encode(img.as_raw(), img.width() as u16, img.height() as u16, ColorType::Rgb).expect("encodable");
    out
}

/// Mean over the frames of each frame's fastest of `PASSES` runs of `f`, ms.
fn fastest_ms(jpegs: &[Vec<u8>], mut f: impl FnMut(&[u8])) -> f64 {
    jpegs.iter().for_each(|j| f(j));
    let mut best = vec![f64::INFINITY; jpegs.len()];
    for _ in 0..PASSES {
        for (j, best) in jpegs.iter().zip(&mut best) {
            let t = Instant::now();
            f(j);
            *best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    best.iter().sum::<f64>() / jpegs.len() as f64
}

#[path = "support/bare_decode.rs"]
mod bare_decode;

fn zune_raw(jpeg: &[u8]) {
    black_box(bare_decode::zune(jpeg));
}

#[cfg(feature = "turbojpeg")]
fn turbo_raw(jpeg: &[u8]) {
    black_box(bare_decode::turbo(jpeg));
}

fn main() {
    let limits = DecodeLimits::default();
    type Raw = fn(&[u8]);
    let backends: Vec<(&dyn JpegCodec, Raw)> = vec![
        (&ZuneCodec, zune_raw as Raw),
        #[cfg(feature = "turbojpeg")]
        (&respectful::codec::TurboCodec, turbo_raw as Raw),
    ];
    println!("respectful codec benchmark: validate vs decode, camera JPEG q{CAMERA_JPEG_QUALITY}, one thread");
    println!("ms per frame: each frame's fastest of {PASSES} passes, mean over {FRAMES} frames");
    for (width, height) in [(640, 480), (1920, 1080)] {
        let images = frames(width, height);
        let mcu_row = (width as u16).div_ceil(16);
        let layouts = [
            ("4:2:0", SamplingFactor::R_4_2_0, 0, false),
            ("4:2:0, RST every MCU row", SamplingFactor::R_4_2_0, mcu_row, false),
            ("4:2:2, RST every 8 MCUs", SamplingFactor::R_4_2_2, 8, false),
            ("4:2:0 progressive", SamplingFactor::R_4_2_0, 0, true),
        ];
        println!("\n{width}x{height}");
        println!(
            "  {:<28} {:>7} {:>9} {:>9} {:>10} {:>14}",
            "layout", "KiB", "validate", "backend", "raw decode", "validate/raw"
        );
        for (name, sampling, restart, progressive) in layouts {
            let jpegs: Vec<Vec<u8>> = images.iter().map(|img| encode(img, sampling, restart, progressive)).collect();
            let kib = jpegs.iter().map(Vec::len).sum::<usize>() as f64 / jpegs.len() as f64 / 1024.0;
            let validate = fastest_ms(&jpegs, |j| {
                black_box(validate_jpeg(j, &limits).expect("valid"));
            });
            for (codec, raw) in &backends {
                let raw_ms = fastest_ms(&jpegs, raw);
                let decode = fastest_ms(&jpegs, |j| {
                    black_box(codec.decode(j, &limits).expect("decodes"));
                });
                println!(
                    "  {:<28} {kib:>7.0} {validate:>9.3} {decode:>9.3} {raw_ms:>10.3} {:>13.1}%  ({})",
                    name,
                    100.0 * validate / raw_ms,
                    codec.name()
                );
            }
        }
    }
}
