//! Per-stage cost of one camera frame through the mask pipeline, on one
//! core: JPEG decode, detect (shrink to the working size, blur, classify,
//! components, paper 8), track (2000 particles per filter, paper 9), paint
//! the face ellipses, JPEG encode; their sum; the whole worker step
//! measured as one; and the ratios to the codec floor, which any proxy
//! that re-encodes pays: the bare decoder's RGB decode (zune-jpeg or
//! libjpeg-turbo called directly, without the JPEG validation and the
//! drift test ours runs, which a proxy without them would not pay) + the
//! RGB encode. Decode,
//! validation and encode are timed alone, in the form the step uses (YCbCr
//! planes with libjpeg-turbo, RGB with the pure-Rust codec), and so is the
//! floor in that form ("planes floor": what a proxy that never leaves
//! YCbCr pays); detect, track and paint are the step's own stage timings.
//!
//! `cargo bench --bench pipeline [-- 640x480 ...]` (sizes to run; all by
//! default). Frames are synthetic scenes (hat
//! wearers walking in a cluttered lab, sensor noise) through JPEG at camera
//! quality, at 640x480, 1280x720 and 1920x1080, with 1 and 3 wearers.
//! Every figure is a median with its spread (10th-90th percentile) and a
//! ratio to the codec floor measured in the same run. The measurements are
//! interleaved: each frame goes through the step, then through each codec
//! operation of the floor, before the next frame, and the step's ratio is
//! also taken frame by frame (step over that frame's floor) with its
//! spread. A machine that slows down or speeds up during the run (a
//! neighbour on the host, the clock) then moves a figure and its floor
//! together, instead of making one scene's floor look 20% slower than
//! the next one's. The model is
//! trained beforehand on another take of the same scene, as the demo does.

use bytes::Bytes;
use image::RgbImage;
use respectful::codec::{DecodeLimits, JpegCodec, Pixels, default_codec, validate_jpeg};
use respectful::frame::Frame;
use respectful::masking::MarkerPreset;
use respectful::params::{DetectorParams, Params};
use respectful::pipeline::{FaceLocator, LocatorSlot, MarkerLocator, MaskStep, PipelineConfig};
use respectful::sim::palette::HAT_YELLOW;
use respectful::sim::scenarios::{Cast, Walk};
use respectful::sim::script::{BackgroundStyle, MarkerSpec, SceneScript};
use respectful::sim::training::labeled_images;
use respectful::sim::{CAMERA_JPEG_QUALITY, Scene};
use respectful::vision::EtaTable;
use respectful::vision::calibrate::{CalibrateOptions, calibrate};
use std::hint::black_box;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Frames per scene (3 s at 10 fps); every stage runs over all of them.
const FRAMES: u32 = 30;
/// Passes over the frames; the median is over all passes' frames.
const PASSES: usize = 3;
/// JPEG quality of the served frames (the config default).
const SERVED_QUALITY: u8 = 80;
const DT_S: f32 = 0.1;

const HAT: MarkerSpec = MarkerSpec { kind: MarkerPreset::Hat, color: HAT_YELLOW, stripes: false };

/// `wearers` hat wearers (1..=3) walking across a cluttered lab.
fn script(width: u32, height: u32, wearers: usize, seed: u64) -> SceneScript {
    let mut c = Cast::new(width, height, FRAMES as f32 / 10.0, seed, HAT, BackgroundStyle::Lab);
    let lanes = [(110.0, 445.0, 44.0, 30.0), (330.0, 415.0, 40.0, -25.0), (520.0, 395.0, 36.0, -20.0)];
    for &(x, feet, face, speed) in lanes.iter().take(wearers) {
        let x = c.j(x, 10.0);
        let walk = Walk::start(0.0, x, feet, face).to(x + speed * 3.0, feet, speed.abs());
        c.person(walk, true, None, None);
    }
    // A bystander without a marker, and a non-marker hat.
    let hat = c.other_color();
    c.person(Walk::start(0.0, 240.0, 360.0, 30.0).to(300.0, 360.0, 20.0), false, Some(hat), None);
    c.finish()
}

/// Median and spread (10th and 90th percentiles) of some timings, ms.
#[derive(Debug, Clone, Copy)]
struct Stats {
    median: f64,
    p10: f64,
    p90: f64,
}

fn stats(mut samples: Vec<f64>) -> Stats {
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    Stats { median: at(0.5), p10: at(0.1), p90: at(0.9) }
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs `f` once, ms.
fn time_ms<T>(f: impl FnOnce() -> T) -> f64 {
    let t = Instant::now();
    black_box(f());
    ms_since(t)
}

#[path = "support/bare_decode.rs"]
mod bare_decode;

/// The floor's decode: the default backend's bare decoder.
fn bare_decode(jpeg: &[u8]) -> Vec<u8> {
    #[cfg(feature = "turbojpeg")]
    return bare_decode::turbo(jpeg);
    #[cfg(not(feature = "turbojpeg"))]
    return bare_decode::zune(jpeg);
}

/// Per-frame samples of one scene, ms (the ratio: step over its frame's floor).
#[derive(Default)]
struct Timings {
    whole: Vec<f64>,
    detect: Vec<f64>,
    track: Vec<f64>,
    paint: Vec<f64>,
    decode: Vec<f64>,
    bare_decode: Vec<f64>,
    validate: Vec<f64>,
    rgb_encode: Vec<f64>,
    encode: Vec<f64>,
    ratio: Vec<f64>,
}

struct Row {
    label: String,
    megapixels: f64,
    stages: Vec<(&'static str, Stats)>,
    /// The validation inside `decode`.
    validate: Stats,
    /// The bare decoder's RGB decode, and the codec's RGB encode.
    bare_decode: Stats,
    rgb_encode: Stats,
    whole: Stats,
    /// The step over the codec floor, frame by frame (both timed on the same frame, one after the other).
    ratio: Stats,
    tracks: f64,
    /// Output boxes per frame by kind, and detections per frame.
    kinds: String,
    jpeg_kb: f64,
}

impl Row {
    fn stage(&self, name: &str) -> f64 {
        self.stages.iter().find(|s| s.0 == name).map_or(f64::NAN, |s| s.1.median)
    }

    /// The codec floor: the bare RGB decode and the RGB encode, medians, ms.
    fn floor(&self) -> f64 {
        self.bare_decode.median + self.rgb_encode.median
    }

    /// Our decode in the step's own pixel form (planes or RGB), less the
    /// validation, and the encode from it, ms.
    fn form_floor(&self) -> f64 {
        self.stage("decode") - self.validate.median + self.stage("encode")
    }
}

fn bench_scene(table: &Arc<EtaTable>, width: u32, height: u32, wearers: usize) -> Row {
    let codec = default_codec();
    let limits = DecodeLimits::default();
    let scene = Scene::new(script(width, height, wearers, 11), 11).expect("valid script");
    let jpegs: Vec<Vec<u8>> =
        (0..FRAMES).map(|i| codec.encode(&scene.render_image(i), CAMERA_JPEG_QUALITY).expect("encodable")).collect();
    let params = Params::default();
    let face = MarkerPreset::Hat.mapping();

    let images: Vec<RgbImage> = jpegs.iter().map(|j| codec.decode(j, &limits).expect("decodable").image).collect();
    let frames: Vec<Pixels> = jpegs.iter().map(|j| codec.decode_frame(j, &limits).expect("decodable").pixels).collect();
    let form = if matches!(frames[0], Pixels::Yuv420(_)) { "YCbCr planes" } else { "RGB" };

    // The worker's step as one, the proxy's own MaskStep: decode → chroma →
    // locate (shrink to the working size, detect, track) → paint → encode.
    // The locate and paint stages are the step's own timings.
    let locator = MarkerLocator::new(Arc::clone(table), params, face, true, 0).expect("valid parameters");
    let factor = locator.working_factor(width, height);
    let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(locator) as Box<dyn FaceLocator>)));
    let config = PipelineConfig { jpeg_quality: SERVED_QUALITY, limits, ..PipelineConfig::default() };
    let mut step = MaskStep::new(codec, &config, slot);
    let mut t = Timings::default();
    let mut tracks = 0usize;
    let mut kinds: std::collections::BTreeMap<String, usize> = Default::default();
    let mut detections = 0usize;
    let mut served_bytes = 0usize;
    let interval = Duration::from_secs_f32(DT_S);
    let start = Instant::now();
    // Interleaved: every frame goes through the step and through each
    // codec operation of the floor in turn, so that a machine slowing down
    // or speeding up during the run moves the step and its floor together.
    // Pass 0 warms up and is not recorded.
    for pass in 0..=PASSES {
        for (seq, j) in jpegs.iter().enumerate() {
            // Each pass is a new connection, so the tracker starts afresh.
            let frame = Frame {
                seq: seq as u64,
                captured_at: start + interval * (pass * FRAMES as usize + seq) as u32,
                connection: pass as u64,
                jpeg: Bytes::from(j.clone()),
            };
            let t0 = Instant::now();
            let report = step.step(&frame);
            let whole = ms_since(t0);
            let located = report.located.expect("located");
            let served = report.outcome.expect("maskable");
            // The step's decode: YCbCr planes where the codec has them.
            let decode = time_ms(|| codec.decode_frame(j, &limits).expect("decodable"));
            let bare_decode = time_ms(|| bare_decode(j));
            // The fail-closed check every decode runs first (issue 10).
            let validate = time_ms(|| validate_jpeg(j, &limits).expect("valid"));
            let rgb_encode = time_ms(|| codec.encode(&images[seq], SERVED_QUALITY).expect("encodable"));
            let encode = time_ms(|| {
                match &frames[seq] {
                    Pixels::Rgb(img) => codec.encode(img, SERVED_QUALITY),
                    Pixels::Yuv420(planes) => codec.encode_yuv420(planes, SERVED_QUALITY),
                }
                .expect("encodable")
            });
            if pass == 0 {
                continue;
            }
            t.whole.push(whole);
            t.detect.push(report.times.detect.as_secs_f64() * 1e3);
            t.track.push(report.times.track.as_secs_f64() * 1e3);
            t.paint.push(report.times.mask.as_secs_f64() * 1e3);
            t.decode.push(decode);
            t.bare_decode.push(bare_decode);
            t.validate.push(validate);
            t.rgb_encode.push(rgb_encode);
            t.encode.push(encode);
            t.ratio.push(whole / (bare_decode + rgb_encode));
            served_bytes += served.jpeg().len();
            tracks += located.tracks.len();
            for b in &located.tracks {
                *kinds.entry(format!("{:?}", b.kind)).or_default() += 1;
            }
            detections += located.detections.len();
        }
    }
    let (detect, track, paint) = (stats(t.detect), stats(t.track), stats(t.paint));
    let (decode, encode) = (stats(t.decode), stats(t.encode));
    let n = (FRAMES as usize * PASSES) as f64;
    Row {
        label: format!(
            "{width}x{height}, {wearers} wearer{} (detected at 1/{factor}: {}x{}; {form})",
            if wearers == 1 { "" } else { "s" },
            width.div_ceil(factor),
            height.div_ceil(factor)
        ),
        megapixels: f64::from(width) * f64::from(height) / 1e6,
        validate: stats(t.validate),
        bare_decode: stats(t.bare_decode),
        rgb_encode: stats(t.rgb_encode),
        ratio: stats(t.ratio),
        stages: vec![("decode", decode), ("detect", detect), ("track", track), ("paint", paint), ("encode", encode)],
        whole: stats(t.whole),
        tracks: tracks as f64 / n,
        kinds: {
            let mut k: Vec<String> = kinds.iter().map(|(k, v)| format!("{k} {:.1}", *v as f64 / n)).collect();
            k.push(format!("detections {:.1}", detections as f64 / n));
            k.join(", ")
        },
        jpeg_kb: served_bytes as f64 / n / 1024.0,
    }
}

fn main() {
    let codec: &dyn JpegCodec = default_codec();
    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
    println!(
        "respectful pipeline benchmark: one core (1-thread rayon pool), codec {}, camera JPEG q{CAMERA_JPEG_QUALITY}, \
         served q{SERVED_QUALITY}",
        codec.name()
    );
    let t = Instant::now();
    let training = Scene::new(script(640, 480, 3, 0x5EED), 0x5EED).expect("valid script");
    let indices: Vec<u32> = (0..FRAMES).step_by(3).collect();
    // Trained as `respectful train` and the admin page train (calibrated:
    // the model records its labelled markers' sizes, which set ζ₁ and so
    // the working factor), so the step is the one a deployed camera runs.
    let images = labeled_images(&training, &indices, codec, Some(CAMERA_JPEG_QUALITY)).expect("labelled frames");
    let model = calibrate(&images, &CalibrateOptions::default(), |_, _| {}, |_| {}).expect("trainable").model;
    let zeta1 = DetectorParams::default().with_marker_sizes(model.marker_sizes()).zeta1_px();
    match model.marker_sizes() {
        Some(m) => println!(
            "model: {} labelled markers recovered, the smallest {:.0} px at 640x480, the 2nd percentile {:.0} px: \
             ζ₁ {zeta1:.1} px (the paper's: 300)",
            m.markers,
            m.min_area_fraction * 640.0 * 480.0,
            m.zeta1_area_fraction() * 640.0 * 480.0
        ),
        None => println!("model: no labelled marker sizes, ζ₁ the paper's {zeta1:.1} px at 640x480"),
    }
    let table = Arc::new(EtaTable::build(Arc::new(model), DetectorParams::default().eta_threshold).expect("table"));
    println!("model calibrated and eta table built in {:.1} s (not timed below)", t.elapsed().as_secs_f64());
    println!(
        "ms per frame: median over {FRAMES} frames x {PASSES} passes; each frame goes through the step and each codec \
         operation in turn (interleaved), so drift moves a figure and its floor together"
    );

    // `cargo bench --bench pipeline -- 640x480` runs only the scenes whose
    // size is named (for profiling one size, or a quick A/B run).
    let sizes: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let rows: Vec<Row> = one_core.install(|| {
        [(640, 480, 1), (640, 480, 3), (1280, 720, 1), (1280, 720, 3), (1920, 1080, 1), (1920, 1080, 3)]
            .into_iter()
            .filter(|(w, h, _)| sizes.is_empty() || sizes.contains(&format!("{w}x{h}")))
            .map(|(w, h, n)| bench_scene(&table, w, h, n))
            .collect()
    });
    println!(
        "figures: median [10th-90th percentile] ms, and the median over the codec floor: the bare decoder's RGB \
         decode (without our JPEG validation and drift test) + RGB encode"
    );
    for row in &rows {
        println!(
            "\n{}: {:.1} output boxes per frame ({}), served JPEG {:.0} KiB",
            row.label, row.tracks, row.kinds, row.jpeg_kb
        );
        let floor = row.floor();
        for (name, s) in &row.stages {
            println!("  {name:<8} {:>7.2} [{:>6.2}-{:>6.2}]  {:>5.2}x floor", s.median, s.p10, s.p90, s.median / floor);
            if *name == "decode" {
                let v = row.validate;
                println!(
                    "   validate {:>6.2} [{:>6.2}-{:>6.2}]  {:>5.2}x floor  (in decode)",
                    v.median,
                    v.p10,
                    v.p90,
                    v.median / floor
                );
            }
        }
        let sum: f64 = row.stages.iter().map(|s| s.1.median).sum();
        println!("  {:<8} {sum:>7.2}                  {:>5.2}x floor", "sum", sum / floor);
        let w = row.whole;
        println!(
            "  {:<8} {:>7.2} [{:>6.2}-{:>6.2}]  {:>5.2}x floor = {:.0} frames/s on one core",
            "worker",
            w.median,
            w.p10,
            w.p90,
            w.median / floor,
            1e3 / w.median
        );
        let r = row.ratio;
        println!("  {:<8} {:>6.2}x [{:>5.2}-{:>5.2}]  step / floor of the same frame", "ratio", r.median, r.p10, r.p90);
        let (d, e) = (row.bare_decode, row.rgb_encode);
        println!(
            "  codec floor (bare RGB decode {:.2} + RGB encode {:.2}) {floor:.2} ms; our decode less validate + \
             encode in the step's form {:.2} ms",
            d.median,
            e.median,
            row.form_floor()
        );
    }
    println!("\nsummary (worker step = the proxy's MaskStep, one core)");
    println!(
        "  {:<64} {:>8} {:>8} {:>6} {:>13} {:>13} {:>12} {:>12} {:>12}",
        "scene",
        "floor ms",
        "step ms",
        "ratio",
        "per frame",
        "w/o validate",
        "vs its form",
        "floor ms/Mpx",
        "step ms/Mpx"
    );
    for row in &rows {
        let floor = row.floor();
        let step = row.whole.median;
        println!(
            "  {:<64} {floor:>8.2} {step:>8.2} {:>5.2}x {:>13} {:>12.2}x {:>11.2}x {:>12.2} {:>12.2}",
            row.label,
            step / floor,
            format!("[{:.2}-{:.2}]", row.ratio.p10, row.ratio.p90),
            (step - row.validate.median) / floor,
            step / row.form_floor(),
            floor / row.megapixels,
            step / row.megapixels
        );
    }
}
