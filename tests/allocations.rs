//! What the mask step allocates per frame (issue 13: no per-frame
//! allocation on the hot path), counted by `dhat` as the global allocator
//! of this test binary. One test only: the count is process-wide.
//!
//! The step must allocate what it hands out (the served JPEG, the report's
//! boxes and ellipses) and cannot help what the JPEG codecs allocate
//! inside. Everything else (the blur's, the shrink's and the conversion's
//! row buffers, the tracker's particles and sums) is kept from frame to
//! frame. Before that, the row loops alone made 45 allocations per frame
//! in the default build and about 120 with libjpeg-turbo.
#![allow(clippy::unwrap_used)]

use bytes::Bytes;
use respectful::codec::{DecodeLimits, Pixels, default_codec};
use respectful::frame::Frame;
use respectful::masking::MarkerPreset;
use respectful::params::{DetectorParams, Params};
use respectful::pipeline::{FaceLocator, LocatorSlot, MarkerLocator, MaskStep, PipelineConfig};
use respectful::sim::palette::HAT_YELLOW;
use respectful::sim::scenarios::{Cast, Walk};
use respectful::sim::script::{BackgroundStyle, MarkerSpec};
use respectful::sim::{CAMERA_JPEG_QUALITY, Scene};
use respectful::vision::{EtaTable, Model};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[global_allocator]
static ALLOC: dhat::Alloc = dhat::Alloc;

/// Allocations per frame the step may make beyond its codec's: the served
/// JPEG's `Bytes`, the report's tracks, ellipses and detections, and the
/// size memory's and the encoder's small buffers (about 14 measured).
const OWN_ALLOCATIONS_PER_FRAME: f64 = 20.0;

const FRAMES: u32 = 20;

fn blocks() -> u64 {
    dhat::HeapStats::get().total_blocks
}

#[test]
fn a_frame_allocates_little_beyond_what_the_codec_and_the_report_need() {
    let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/models/demo-hat.json").as_ref()).unwrap();
    let table = Arc::new(EtaTable::build(Arc::new(model), DetectorParams::default().eta_threshold).unwrap());
    // Two hat wearers walking across a cluttered lab at 640x480 (detected
    // at half size), through the camera's JPEG.
    let hat = MarkerSpec { kind: MarkerPreset::Hat, color: HAT_YELLOW, stripes: false };
    let mut cast = Cast::new(640, 480, FRAMES as f32 / 10.0, 3, hat, BackgroundStyle::Lab);
    cast.person(Walk::start(0.0, 140.0, 440.0, 42.0).to(220.0, 440.0, 40.0), true, None, None);
    cast.person(Walk::start(0.0, 480.0, 410.0, 38.0).to(420.0, 410.0, 30.0), true, None, None);
    let scene = Scene::new(cast.finish(), 3).unwrap();
    let codec = default_codec();
    let jpegs: Vec<Bytes> =
        (0..FRAMES).map(|i| Bytes::from(codec.encode(&scene.render_image(i), CAMERA_JPEG_QUALITY).unwrap())).collect();

    let locator = MarkerLocator::new(table, Params::default(), MarkerPreset::Hat.mapping(), true, 0).unwrap();
    let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(locator) as Box<dyn FaceLocator>)));
    let config = PipelineConfig::default();
    let mut step = MaskStep::new(codec, &config, slot);
    let start = Instant::now();
    let frames: Vec<Frame> = (0..2 * FRAMES)
        .map(|k| Frame {
            seq: u64::from(k),
            captured_at: start + Duration::from_millis(100 * u64::from(k)),
            connection: 0,
            jpeg: jpegs[(k % FRAMES) as usize].clone(),
        })
        .collect();
    let (warm_up, measured) = frames.split_at(FRAMES as usize);
    // A pool of a fixed size, so that the warm-up has given every thread
    // its row buffers whatever the machine's core count.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(|| count(&mut step, warm_up, measured, config.jpeg_quality));
}

/// Steps through `warm_up`, then counts the allocations of stepping through
/// `measured` and of the codec alone on the same frames.
fn count(step: &mut MaskStep, warm_up: &[Frame], measured: &[Frame], quality: u8) {
    let codec = step.codec();
    let _profiler = dhat::Profiler::builder().testing().build();
    for f in warm_up {
        let report = step.step(f);
        assert!(report.outcome.is_ok(), "frame {} was held", f.seq);
    }
    let before = blocks();
    let mut tracked = 0;
    for f in measured {
        let report = step.step(f);
        tracked += report.located.as_ref().map_or(0, |l| l.tracks.len());
        std::hint::black_box(&report);
    }
    let step_per_frame = (blocks() - before) as f64 / measured.len() as f64;
    assert!(tracked >= measured.len(), "the scene must keep the tracker busy: {tracked} tracks");

    // The codec alone on the same frames, in the form the step uses.
    let limits = DecodeLimits::default();
    let before = blocks();
    for f in measured {
        let decoded = codec.decode_frame(&f.jpeg, &limits).unwrap();
        let jpeg = match decoded.pixels {
            Pixels::Rgb(image) => codec.encode(&image, quality),
            Pixels::Yuv420(planes) => codec.encode_yuv420(&planes, quality),
        };
        std::hint::black_box(jpeg.unwrap());
    }
    let codec_per_frame = (blocks() - before) as f64 / measured.len() as f64;

    let own = step_per_frame - codec_per_frame;
    eprintln!("allocations per frame: step {step_per_frame:.1}, codec alone {codec_per_frame:.1}, own {own:.1}");
    assert!(
        own <= OWN_ALLOCATIONS_PER_FRAME,
        "the step allocates {own:.1} times per frame beyond its codec's {codec_per_frame:.1} (at most {OWN_ALLOCATIONS_PER_FRAME})"
    );
}
