//! The mask step: one camera's frames, in order, from camera JPEG to a
//! frame that may be served. Written once; the pool's
//! [`Worker`](super::Worker) (the live proxy), `respectful mask` and
//! `respectful eval` are thin drivers of it, so what they mask and measure
//! is what the proxy serves.
//!
//! ```text
//! camera JPEG ─decode (caps)─► DecodedFrame ─chroma?─► tracker reset? ─t_i─► locate ─► Faces ─paint─► MaskedImage ─encode─► MaskedFrame
//!                   │                         │                                 │ (detect + track)                 │
//!                   └──── Held { reason, size } ◄────────────────────────────────┴─────── (panics caught) ─────────┘
//! ```
//!
//! * **Decode** with the camera's [`DecodeLimits`]; any error is a hold
//!   (`decode`). The frame stays in the form the codec gives: YCbCr planes
//!   with libjpeg-turbo ([`crate::codec::Yuv420`]: located from, painted
//!   and encoded without an RGB conversion), RGB with the pure-Rust codec.
//! * **Chroma**: markers are found by color (paper 7.2); a grayscale or
//!   infrared frame is a hold (`no_chroma`), since a face in it would be missed.
//! * **Tracker reset** on a new connection (ingest counts them) or a new
//!   frame size: the tracker's state belongs to one stream of one size.
//! * **t_i** (paper 6.3.1) is the real time between this frame and the
//!   previous frame of the same connection and size that reached the
//!   locator; frames that failed in between took time too.
//! * **Locate**: the camera's [`FaceLocator`](super::FaceLocator)
//!   (detector, tracker, face mapping); a panic is a hold (`panic`) and
//!   the tracker starts afresh.
//! * **Paint** takes the locator's [`Faces`](crate::masking::Faces), never
//!   free ellipses: a painted frame is one in which faces were looked for.
//! * **Encode** from the painted pixels only; no camera byte rides along.
//!
//! The step is sans-IO: it takes frames and returns outcomes with their
//! stage times. Deadlines, hold frames, metrics and publishing belong to the
//! driver.

use super::LocatorSlot;
use super::chroma::{has_chroma, has_chroma_yuv420};
use super::config::PipelineConfig;
use crate::codec::{CodecError, DecodeLimits, DecodedFrame, JpegCodec, Pixels};
use crate::frame::Frame;
use crate::masking::{HoldReason, MaskedFrame, MaskedImage};
use image::Rgb;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use super::Located;

/// A frame that could not be masked; the driver sends a hold frame or nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Held {
    pub reason: HoldReason,
    /// The frame size if known (a hold frame needs one). `None` when the
    /// frame never decoded, or is over the caps (so a hold frame would be).
    pub size: Option<(u32, u32)>,
    /// What went wrong, for logs and the offline commands' messages.
    pub detail: String,
}

impl Held {
    fn new(reason: HoldReason, size: Option<(u32, u32)>, detail: impl Into<String>) -> Self {
        Self { reason, size, detail: detail.into() }
    }
}

/// Why the tracker started afresh at a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reset {
    /// The first frame of a connection (or of the step).
    NewConnection,
    /// The frame size changed within a connection.
    SizeChanged { from: (u32, u32), to: (u32, u32) },
}

/// Time spent in each stage of one frame (zero for stages not reached).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub decode: Duration,
    pub detect: Duration,
    pub track: Duration,
    pub mask: Duration,
    pub encode: Duration,
}

/// One frame through the step up to the painted pixels.
#[derive(Debug)]
pub struct PaintReport {
    pub outcome: Result<MaskedImage, Held>,
    /// What the locator found, when the frame reached it.
    pub located: Option<Located>,
    /// Set when the tracker started afresh at this frame.
    pub reset: Option<Reset>,
    pub times: StageTimes,
}

/// One frame through the whole step.
#[derive(Debug)]
pub struct StepReport {
    pub outcome: Result<MaskedFrame, Held>,
    pub located: Option<Located>,
    pub reset: Option<Reset>,
    pub times: StageTimes,
}

/// The state of one camera's stream that outlives a frame.
#[derive(Debug, Default)]
struct StreamState {
    connection: Option<u64>,
    size: Option<(u32, u32)>,
    /// Arrival of the last frame that reached the locator.
    prev_captured_at: Option<Instant>,
    /// Size of the last frame that decoded (for hold frames).
    decoded_size: Option<(u32, u32)>,
}

/// The per-frame path of one camera. Frames must be given in order; one
/// step serves one camera (its tracker is sequential, paper 9.2).
#[derive(Debug)]
pub struct MaskStep {
    codec: &'static dyn JpegCodec,
    limits: DecodeLimits,
    jpeg_quality: u8,
    mask_color: Rgb<u8>,
    locator: LocatorSlot,
    state: StreamState,
}

/// The time between frames of a stream recorded at `fps`, in whole
/// nanoseconds: the offline drivers stamp frame `k` of a sequence `k`
/// intervals after its first, so every driver computes the same `t_i`.
pub fn frame_interval(fps: f32) -> Duration {
    Duration::from_nanos((1e9 / f64::from(fps)).round() as u64)
}

/// Decodes a camera JPEG as the step does: the codec with `limits`.
/// Shared with drivers that decode ahead (the evaluation decodes frames in
/// parallel, then steps through them).
pub fn decode_frame(codec: &dyn JpegCodec, limits: &DecodeLimits, jpeg: &[u8]) -> Result<DecodedFrame, CodecError> {
    codec.decode_frame(jpeg, limits)
}

impl MaskStep {
    /// A step for a camera with `config` (its caps, JPEG quality and mask
    /// color) that locates faces with whatever `locator` holds (nothing:
    /// every frame is a `no_model` hold).
    pub fn new(codec: &'static dyn JpegCodec, config: &PipelineConfig, locator: LocatorSlot) -> Self {
        Self {
            codec,
            limits: config.limits,
            jpeg_quality: config.jpeg_quality,
            mask_color: config.mask_color,
            locator,
            state: StreamState::default(),
        }
    }

    pub fn codec(&self) -> &'static dyn JpegCodec {
        self.codec
    }

    pub fn limits(&self) -> &DecodeLimits {
        &self.limits
    }

    /// The size of the last frame that decoded (a hold frame for a later
    /// failure needs one).
    pub fn last_size(&self) -> Option<(u32, u32)> {
        self.state.decoded_size
    }

    /// Forgets the stream: the next frame starts the tracker afresh, as on
    /// a new connection (after a panic in the driver, for instance).
    pub fn forget_stream(&mut self) {
        self.state.connection = None;
    }

    /// The whole step: decode, check, locate, paint and encode `frame`.
    pub fn step(&mut self, frame: &Frame) -> StepReport {
        let PaintReport { outcome, located, reset, mut times } = self.paint(frame);
        let outcome = outcome.and_then(|masked| {
            let t = Instant::now();
            let encoded = self.encode(&masked, frame.seq, frame.captured_at);
            times.encode = t.elapsed();
            encoded
        });
        StepReport { outcome, located, reset, times }
    }

    /// Encodes painted pixels at the camera's JPEG quality: the frame that
    /// is served for camera frame `seq`.
    pub fn encode(&self, masked: &MaskedImage, seq: u64, captured_at: Instant) -> Result<MaskedFrame, Held> {
        let encoded = catch_unwind(AssertUnwindSafe(|| {
            MaskedFrame::encode(masked, self.codec, self.jpeg_quality, seq, captured_at)
        }));
        let size = Some(masked.dimensions());
        match encoded {
            Ok(Ok(f)) => Ok(f),
            Ok(Err(e)) => Err(Held::new(HoldReason::Encode, size, e.to_string())),
            Err(_) => Err(Held::new(HoldReason::Panic, size, "the encoder panicked")),
        }
    }

    /// Decode, check, locate and paint `frame`, without the encode (for
    /// drivers that write the pixels elsewhere, e.g. as PNG).
    pub fn paint(&mut self, frame: &Frame) -> PaintReport {
        let t = Instant::now();
        let decoded = decode_frame(self.codec, &self.limits, &frame.jpeg);
        let decode = t.elapsed();
        let mut report = match decoded {
            Ok(decoded) => self.paint_decoded(decoded, frame.captured_at, frame.connection),
            Err(e) => {
                let size = match e {
                    // Too large for us: a hold frame of that size would be too.
                    CodecError::TooLarge { .. } | CodecError::TooManyBytes { .. } => None,
                    _ => self.state.decoded_size,
                };
                let held = Held::new(HoldReason::Decode, size, e.to_string());
                PaintReport { outcome: Err(held), located: None, reset: None, times: StageTimes::default() }
            }
        };
        report.times.decode = decode;
        report
    }

    /// The step after the decode, for a frame decoded elsewhere (by
    /// [`decode_frame`], or an image file) that arrived at `captured_at`
    /// on `connection`.
    pub fn paint_decoded(
        &mut self,
        decoded: impl Into<DecodedFrame>,
        captured_at: Instant,
        connection: u64,
    ) -> PaintReport {
        let decoded: DecodedFrame = decoded.into();
        let mut times = StageTimes::default();
        let size = decoded.pixels.dimensions();
        self.state.decoded_size = Some(size);
        let held = |reason, detail: &str| PaintReport {
            outcome: Err(Held::new(reason, Some(size), detail)),
            located: None,
            reset: None,
            times,
        };
        let chroma = match &decoded.pixels {
            Pixels::Rgb(image) => has_chroma(image),
            Pixels::Yuv420(planes) => has_chroma_yuv420(planes),
        };
        if decoded.source_components < 3 || !chroma {
            return held(HoldReason::NoChroma, "the frame has no color, so no marker can be seen in it");
        }

        let s = &mut self.state;
        let reset = match (s.connection, s.size) {
            (Some(c), _) if c != connection => Some(Reset::NewConnection),
            (None, _) => Some(Reset::NewConnection),
            (_, Some(from)) if from != size => Some(Reset::SizeChanged { from, to: size }),
            _ => None,
        };
        s.connection = Some(connection);
        s.size = Some(size);
        // Paper 6.3.1: t_i, the real time since the previous frame.
        let dt_s = match (reset, s.prev_captured_at) {
            (None, Some(prev)) => Some(captured_at.saturating_duration_since(prev).as_secs_f32()),
            _ => None,
        };
        s.prev_captured_at = Some(captured_at);

        let mut slot = self.locator.lock().unwrap_or_else(|p| p.into_inner());
        let Some(locator) = slot.as_mut() else {
            return held(HoldReason::NoModel, "no marker model is loaded");
        };
        if reset.is_some() {
            locator.reset();
        }
        let pixels = decoded.pixels;
        let Ok(located) = catch_unwind(AssertUnwindSafe(|| locator.locate_pixels(&pixels, dt_s))) else {
            // The tracker may be half-updated: start it afresh.
            let _ = catch_unwind(AssertUnwindSafe(|| locator.reset()));
            self.state.connection = None;
            return held(HoldReason::Panic, "the face locator panicked; the tracker starts afresh");
        };
        drop(slot);
        times.detect = located.detect;
        times.track = located.track;

        let t = Instant::now();
        let painted = MaskedImage::paint_pixels(pixels, &located.faces, self.mask_color);
        times.mask = t.elapsed();
        match painted {
            Ok(masked) => PaintReport { outcome: Ok(masked), located: Some(located), reset, times },
            Err(e) => {
                // A locator bug; never paint faces found elsewhere.
                tracing::error!(error = %e, "the face locator answered for another frame");
                PaintReport {
                    outcome: Err(Held::new(HoldReason::Panic, Some(size), e.to_string())),
                    located: None,
                    reset,
                    times,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::default_codec;
    use crate::geometry::Ellipse;
    use crate::masking::Faces;
    use crate::pipeline::{FaceLocator, Located};
    use bytes::Bytes;
    use image::RgbImage;
    use std::sync::{Arc, Mutex};

    /// Per `locate` call: its `t_i`, and whether a reset came before it.
    type Calls = Arc<Mutex<Vec<(Option<f32>, bool)>>>;

    /// Records what the step asks of it; covers a fixed ellipse.
    #[derive(Debug, Default)]
    struct Probe {
        calls: Calls,
        reset_pending: bool,
        wrong_size: bool,
    }

    impl FaceLocator for Probe {
        fn locate(&mut self, image: &RgbImage, dt_s: Option<f32>) -> Located {
            self.calls.lock().unwrap().push((dt_s, std::mem::take(&mut self.reset_pending)));
            let found_in = if self.wrong_size { RgbImage::new(8, 8) } else { image.clone() };
            Located {
                faces: Faces::found_in(found_in.dimensions(), vec![Ellipse::new(8.0, 8.0, 4.0, 4.0)]),
                ..Located::default()
            }
        }
        fn reset(&mut self) {
            self.reset_pending = true;
        }
    }

    fn colorful(w: u32, h: u32) -> Bytes {
        let img = RgbImage::from_fn(w, h, |x, y| Rgb([(x * 4) as u8, (y * 5) as u8, 200]));
        Bytes::from(default_codec().encode(&img, 90).unwrap())
    }

    fn step_with(probe: Probe) -> (MaskStep, Calls) {
        let calls = Arc::clone(&probe.calls);
        let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(probe) as Box<dyn FaceLocator>)));
        (MaskStep::new(default_codec(), &PipelineConfig::default(), slot), calls)
    }

    #[test]
    fn resets_and_time_steps_follow_connections_sizes_and_failures() {
        let (mut step, calls) = step_with(Probe::default());
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let frame =
            |seq, ms, connection, jpeg: &Bytes| Frame { seq, captured_at: at(ms), connection, jpeg: jpeg.clone() };
        let (big, small) = (colorful(64, 48), colorful(32, 24));
        let r = step.step(&frame(0, 0, 7, &big));
        assert_eq!(r.reset, Some(Reset::NewConnection));
        assert!(r.outcome.is_ok());
        assert_eq!(step.step(&frame(1, 100, 7, &big)).reset, None);
        // A damaged frame in between: held, and the next time step spans it.
        let r = step.step(&frame(2, 200, 7, &Bytes::from_static(b"\xFF\xD8\xFF\xD9")));
        assert_eq!(r.outcome.unwrap_err().reason, HoldReason::Decode);
        assert_eq!(step.step(&frame(3, 300, 7, &big)).reset, None);
        let r = step.step(&frame(4, 400, 7, &small));
        assert_eq!(r.reset, Some(Reset::SizeChanged { from: (64, 48), to: (32, 24) }));
        step.step(&frame(5, 500, 7, &small));
        assert_eq!(step.step(&frame(6, 600, 8, &small)).reset, Some(Reset::NewConnection));
        let calls = calls.lock().unwrap().clone();
        let dts: Vec<Option<f32>> = calls.iter().map(|c| c.0).collect();
        assert_eq!(dts, [None, Some(0.1), Some(0.2), None, Some(0.1), None], "t_i spans the held frame");
        let resets: Vec<bool> = calls.iter().map(|c| c.1).collect();
        assert_eq!(resets, [true, false, false, true, false, true], "reset before each fresh start");
        assert_eq!(step.last_size(), Some((32, 24)));
    }

    #[test]
    fn holds_name_their_reason_and_size() {
        let (mut step, _) = step_with(Probe::default());
        let f = |jpeg: Bytes| Frame { seq: 0, captured_at: Instant::now(), connection: 0, jpeg };
        let gray = RgbImage::from_fn(40, 30, |x, _| Rgb([x as u8 * 6; 3]));
        let held = step.step(&f(Bytes::from(default_codec().encode(&gray, 90).unwrap()))).outcome.unwrap_err();
        assert_eq!((held.reason, held.size), (HoldReason::NoChroma, Some((40, 30))));
        // Undecodable: the hold frame takes the last size that decoded.
        let held = step.step(&f(Bytes::from_static(b"\xFF\xD8garbage"))).outcome.unwrap_err();
        assert_eq!((held.reason, held.size), (HoldReason::Decode, Some((40, 30))));
        // No model.
        let mut empty = MaskStep::new(default_codec(), &PipelineConfig::default(), Arc::new(Mutex::new(None)));
        let held = empty.step(&f(colorful(16, 16))).outcome.unwrap_err();
        assert_eq!((held.reason, held.size), (HoldReason::NoModel, Some((16, 16))));
        // A locator that answers for another frame never gets painted.
        let (mut wrong, _) = step_with(Probe { wrong_size: true, ..Probe::default() });
        let report = wrong.step(&f(colorful(16, 16)));
        assert_eq!(report.outcome.unwrap_err().reason, HoldReason::Panic);
        assert!(report.located.is_none());
    }

    /// With libjpeg-turbo the step works in YCbCr planes end to end; the
    /// served frame has the face covered and the rest of the picture.
    #[cfg(feature = "turbojpeg")]
    #[test]
    fn the_planar_path_serves_the_face_covered() {
        use crate::codec::{Pixels, TurboCodec};
        static TURBO: TurboCodec = TurboCodec;
        let probe = Probe::default();
        let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(probe) as Box<dyn FaceLocator>)));
        let mut step = MaskStep::new(&TURBO, &PipelineConfig::default(), slot);
        let img = RgbImage::from_fn(40, 30, |x, y| Rgb([200, (x * 5) as u8, (y * 7) as u8]));
        let jpeg = Bytes::from(TURBO.encode(&img, 95).unwrap());
        let frame = Frame { seq: 0, captured_at: Instant::now(), connection: 0, jpeg: jpeg.clone() };
        assert!(matches!(TURBO.decode_frame(&jpeg, step.limits()).unwrap().pixels, Pixels::Yuv420(_)));
        let PaintReport { outcome, .. } = step.paint(&frame);
        assert!(matches!(outcome.unwrap().pixels(), Pixels::Yuv420(_)), "painted in the planes");
        let served = step.step(&frame).outcome.unwrap();
        let out = TURBO.decode(served.jpeg(), step.limits()).unwrap().image;
        // The probe's ellipse at (8, 8), radius 4, in the default black.
        for (x, y) in [(8, 8), (6, 9), (10, 7)] {
            assert!(out.get_pixel(x, y).0.iter().all(|&c| c < 24), "({x}, {y}) is {:?}", out.get_pixel(x, y));
        }
        let far = out.get_pixel(30, 20).0;
        assert!(far.iter().zip(img.get_pixel(30, 20).0).all(|(a, b)| a.abs_diff(b) < 16), "{far:?}");
    }

    #[test]
    fn frame_intervals_are_whole_nanoseconds() {
        assert_eq!(frame_interval(10.0), Duration::from_millis(100));
        assert_eq!(frame_interval(6.0), Duration::from_nanos(166_666_667));
        assert_eq!((frame_interval(10.0) * 3).as_secs_f32(), 0.3);
    }
}
