//! The fail-closed rules of the worker, with injected faults. End-to-end
//! behaviour with the real detector and tracker is in tests/it.

use super::worker::LoopState;
use super::*;
use crate::codec::{DecodeLimits, default_codec, find_metadata_segment};
use crate::frame::Frame;
use crate::geometry::Ellipse;
use crate::masking::{Faces, FrameContent, HoldReason};
use crate::metrics::Metrics;
use crate::pipeline::{FailurePolicy, PipelineConfig};
use bytes::Bytes;
use image::Rgb;
use std::time::Instant;

/// Covers a fixed ellipse; counts resets; can be told to panic.
#[derive(Debug, Default)]
struct FixedLocator {
    panic_next: bool,
    resets: Arc<Mutex<u32>>,
    dts: Arc<Mutex<Vec<Option<f32>>>>,
}

impl FaceLocator for FixedLocator {
    fn locate(&mut self, image: &RgbImage, dt_s: Option<f32>) -> Located {
        self.dts.lock().unwrap().push(dt_s);
        if std::mem::take(&mut self.panic_next) {
            panic!("injected fault");
        }
        Located {
            faces: Faces::found_in(image.dimensions(), vec![Ellipse::new(32.0, 24.0, 8.0, 8.0)]),
            ..Located::default()
        }
    }
    fn reset(&mut self) {
        *self.resets.lock().unwrap() += 1;
    }
}

fn colorful(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| Rgb([(x * 4) as u8, (y * 5) as u8, 200]))
}

fn jpeg_of(img: &RgbImage) -> Bytes {
    Bytes::from(default_codec().encode(img, 90).unwrap())
}

fn frame(seq: u64, connection: u64, jpeg: Bytes) -> Frame {
    Frame { seq, captured_at: Instant::now(), connection, jpeg }
}

struct Rig {
    worker: Worker,
    slot: LocatorSlot,
    sub: Subscriber,
    state: LoopState,
    metrics: Arc<Metrics>,
}

fn rig(locator: Option<FixedLocator>, on_failure: FailurePolicy) -> Rig {
    let metrics = Arc::new(Metrics::new());
    let (publisher, sub) = publish::channel();
    let slot: LocatorSlot = Arc::new(Mutex::new(locator.map(|l| Box::new(l) as Box<dyn FaceLocator>)));
    let config = PipelineConfig { on_failure, ..PipelineConfig::default() };
    let worker = Worker {
        camera_id: "test".into(),
        step: MaskStep::new(default_codec(), &config, Arc::clone(&slot)),
        config,
        publisher,
        status: Arc::new(CameraStatus::default()),
        metrics: metrics.camera("test"),
    };
    Rig { worker, slot, sub, state: LoopState::default(), metrics }
}

impl Rig {
    fn feed(&mut self, f: Frame) -> Option<Arc<Published>> {
        let before = self.sub.latest().map(|p| p.index);
        self.worker.step(f, &mut self.state);
        let after = self.sub.latest();
        if after.as_ref().map(|p| p.index) == before { None } else { after }
    }
}

fn decoded(p: &Published) -> RgbImage {
    default_codec().decode(p.frame.jpeg(), &DecodeLimits::default()).unwrap().image
}

#[test]
fn good_frame_is_masked_and_never_the_camera_bytes() {
    let mut r = rig(Some(FixedLocator::default()), FailurePolicy::Hold);
    let img = colorful(64, 48);
    let mut camera_jpeg = jpeg_of(&img).to_vec();
    // The camera adds an EXIF segment (which could hold an unmasked thumbnail).
    let exif = [0xFF, 0xE1, 0x00, 0x08, b'E', b'x', b'i', b'f', 0, 0];
    camera_jpeg.splice(2..2, exif);
    assert!(find_metadata_segment(&camera_jpeg).is_some());
    let p = r.feed(frame(1, 0, Bytes::from(camera_jpeg.clone()))).expect("published");
    assert_eq!(p.frame.content(), FrameContent::Masked { ellipses: 1 });
    assert_ne!(p.frame.jpeg().as_ref(), camera_jpeg.as_slice());
    assert_eq!(find_metadata_segment(p.frame.jpeg()), None, "no metadata may pass through");
    let out = decoded(&p);
    assert!(out.get_pixel(32, 24).0.iter().all(|&c| c < 30), "face ellipse painted");
    assert!(r.worker.status.snapshot().last_masked_age.is_some());
}

#[test]
fn corrupt_frame_becomes_a_hold_of_the_last_size() {
    let mut r = rig(Some(FixedLocator::default()), FailurePolicy::Hold);
    r.feed(frame(1, 0, jpeg_of(&colorful(64, 48)))).unwrap();
    let good = jpeg_of(&colorful(64, 48));
    let truncated = good.slice(..good.len() / 2);
    let p = r.feed(frame(2, 0, truncated)).expect("a hold frame is published");
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::Decode));
    let out = decoded(&p);
    assert_eq!(out.dimensions(), (64, 48));
    assert!(out.pixels().all(|px| px.0.iter().all(|&c| c < 8)), "hold frame is blank");
    // Garbage with no size known yet: nothing is sent.
    let mut fresh = rig(Some(FixedLocator::default()), FailurePolicy::Hold);
    assert!(fresh.feed(frame(1, 0, Bytes::from_static(b"not a jpeg"))).is_none());
    assert!(fresh.metrics.encode().contains("reason=\"decode\"} 1"));
}

#[test]
fn panic_in_the_locator_is_a_hold_and_resets_the_tracker() {
    let resets = Arc::new(Mutex::new(0));
    let loc = FixedLocator { panic_next: false, resets: Arc::clone(&resets), ..FixedLocator::default() };
    let mut r = rig(Some(loc), FailurePolicy::Hold);
    let jpeg = jpeg_of(&colorful(64, 48));
    r.feed(frame(1, 0, jpeg.clone())).unwrap();
    let resets_before = *resets.lock().unwrap();
    {
        // Arm the fault through the slot.
        let mut slot = r.slot.lock().unwrap();
        *slot =
            Some(Box::new(FixedLocator { panic_next: true, resets: Arc::clone(&resets), ..FixedLocator::default() }));
    }
    let p = r.feed(frame(2, 0, jpeg.clone())).unwrap();
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::Panic));
    assert!(*resets.lock().unwrap() > resets_before, "tracker reset after a panic");
    let p = r.feed(frame(3, 0, jpeg)).unwrap();
    assert_eq!(p.frame.content(), FrameContent::Masked { ellipses: 1 }, "recovers on the next frame");
}

#[test]
fn late_frame_is_a_hold() {
    let mut r = rig(Some(FixedLocator::default()), FailurePolicy::Hold);
    r.feed(frame(1, 0, jpeg_of(&colorful(64, 48)))).unwrap();
    let mut late = frame(2, 0, jpeg_of(&colorful(64, 48)));
    late.captured_at = Instant::now() - Duration::from_secs(5);
    let p = r.feed(late).unwrap();
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::Deadline));
}

#[test]
fn no_model_and_grayscale_frames_are_holds() {
    let mut r = rig(None, FailurePolicy::Hold);
    let p = r.feed(frame(1, 0, jpeg_of(&colorful(64, 48)))).unwrap();
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::NoModel));

    let mut r = rig(Some(FixedLocator::default()), FailurePolicy::Hold);
    let gray: Vec<u8> = (0..64 * 48).map(|i| (i % 251) as u8).collect();
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 90).encode(&gray, 64, 48, jpeg_encoder::ColorType::Luma).unwrap();
    let p = r.feed(frame(1, 0, Bytes::from(jpeg))).unwrap();
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::NoChroma));
    // A color JPEG of a gray (infrared) scene is held too.
    let ir = RgbImage::from_fn(64, 48, |x, _| Rgb([x as u8 * 3, x as u8 * 3, x as u8 * 3]));
    let p = r.feed(frame(2, 0, jpeg_of(&ir))).unwrap();
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::NoChroma));
}

#[test]
fn skip_policy_sends_nothing_on_failure() {
    let mut r = rig(Some(FixedLocator::default()), FailurePolicy::Skip);
    let first = r.feed(frame(1, 0, jpeg_of(&colorful(64, 48)))).unwrap();
    assert!(r.feed(frame(2, 0, Bytes::from_static(b"\xFF\xD8garbage"))).is_none());
    assert_eq!(r.sub.latest().unwrap().index, first.index, "viewers keep the last masked frame");
    assert!(r.metrics.encode().contains("respectful_frames_dropped_total{camera=\"test\",reason=\"skip\"} 1"));
}

#[test]
fn reconnect_and_size_change_reset_the_tracker_and_dt() {
    let resets = Arc::new(Mutex::new(0));
    let dts = Arc::new(Mutex::new(Vec::new()));
    let loc = FixedLocator { panic_next: false, resets: Arc::clone(&resets), dts: Arc::clone(&dts) };
    let mut r = rig(Some(loc), FailurePolicy::Hold);
    let small = jpeg_of(&colorful(64, 48));
    r.feed(frame(1, 0, small.clone())).unwrap();
    r.feed(frame(2, 0, small.clone())).unwrap();
    r.feed(frame(3, 1, small.clone())).unwrap(); // reconnect
    r.feed(frame(4, 1, jpeg_of(&colorful(80, 60)))).unwrap(); // new size
    let dts = dts.lock().unwrap().clone();
    assert!(dts[0].is_none() && dts[1].is_some() && dts[2].is_none() && dts[3].is_none(), "{dts:?}");
    assert_eq!(*resets.lock().unwrap(), 3, "first frame, reconnect and size change");
}

/// The default codec, except that it panics decoding [`PANIC_JPEG`].
#[derive(Debug)]
struct PanickyDecoder;

const PANIC_JPEG: &[u8] = b"\xFF\xD8panic";

impl crate::codec::JpegCodec for PanickyDecoder {
    fn name(&self) -> &'static str {
        "panicky"
    }
    fn decode(&self, jpeg: &[u8], limits: &DecodeLimits) -> Result<crate::codec::Decoded, crate::codec::CodecError> {
        assert!(jpeg != PANIC_JPEG, "injected decoder fault");
        default_codec().decode(jpeg, limits)
    }
    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, crate::codec::CodecError> {
        default_codec().encode(image, quality)
    }
}

#[test]
fn panic_outside_the_locator_is_a_hold_and_resets_the_tracker() {
    static PANICKY: PanickyDecoder = PanickyDecoder;
    let resets = Arc::new(Mutex::new(0));
    let dts = Arc::new(Mutex::new(Vec::new()));
    let loc = FixedLocator { panic_next: false, resets: Arc::clone(&resets), dts: Arc::clone(&dts) };
    let mut r = rig(Some(loc), FailurePolicy::Hold);
    r.worker.step = MaskStep::new(&PANICKY, &r.worker.config, Arc::clone(&r.slot));
    let jpeg = jpeg_of(&colorful(64, 48));
    r.feed(frame(1, 0, jpeg.clone())).unwrap();
    r.feed(frame(2, 0, jpeg.clone())).unwrap();
    let p = r.feed(frame(3, 0, Bytes::from_static(PANIC_JPEG))).expect("a hold frame is published");
    assert_eq!(p.frame.content(), FrameContent::PrivacyHold(HoldReason::Panic));
    assert_eq!(decoded(&p).dimensions(), (64, 48));
    assert!(r.metrics.encode().contains("reason=\"panic\"} 1"));
    let resets_before = *resets.lock().unwrap();
    let p = r.feed(frame(4, 0, jpeg)).unwrap();
    assert_eq!(p.frame.content(), FrameContent::Masked { ellipses: 1 }, "recovers on the next frame");
    assert_eq!(*resets.lock().unwrap(), resets_before + 1, "tracker reset after the panic");
    assert_eq!(dts.lock().unwrap().last(), Some(&None), "no time step across a reset");
}
