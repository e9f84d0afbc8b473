//! `respectful mask`: cover the faces of marker wearers in still images and
//! in sequences (directories of frames, MJPEG files, `--sequence` lists).
//!
//! Frames go through the proxy's own [`MaskStep`], the code the live proxy
//! runs per frame: the static detector (phase B, section 8) for still
//! images, `--stills` and `--static`, the tracker (phase C, section 9) for
//! sequences, then the face mapping (sections 4-5). Each unit is one
//! "connection" of the step, so its tracker starts afresh; frame `k` of a
//! unit arrives `k / fps` seconds after its first. JPEG outputs are the
//! step's own encode, byte for byte what `serve` would send for that frame
//! (with `--config`, at the camera's `jpeg_quality`). A frame the proxy
//! would hold (undecodable, damaged, no color) stops the run or, with
//! `--skip-bad`, is reported and never written.
//!
//! ```text
//! input::plan ─► Unit ─► EncodedFrame ─► MaskStep::paint ─► [MaskStep::encode] ─► output::Sink (image + JSON line)
//! ```

mod concat;
mod frames;
mod input;
mod output;
mod stream;

use super::camera_config::{CameraConfigArgs, ParamArgs};
use crate::codec::{DecodeLimits, decode_image, default_codec};
use crate::frame::Frame;
use crate::masking::{FaceMapping, HoldReason, MarkerPreset};
use crate::params::Params;
use crate::pipeline::step::frame_interval;
use crate::pipeline::{FaceLocator, Held, LocatorSlot, MarkerLocator, MaskStep, PipelineConfig, Reset};
use crate::vision::{EtaTable, Model};
use anyhow::{Context, bail};
use frames::Pulled;
use input::{PlanOptions, Unit};
use output::{FrameRecord, MarkerRecord, Sink, TrackRecord};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Highest `--fps`: a faster "camera" would only make `t_i` meaningless.
pub const MAX_FPS: f32 = 1000.0;

#[derive(Debug, clap::Args)]
pub struct MaskArgs {
    /// Marker model written by `respectful train` (with --config: the
    /// camera's model unless given).
    #[arg(long, value_name = "model.json", required_unless_present = "config")]
    model: Option<PathBuf>,
    /// Where the face is relative to the marker [default: hat, or with
    /// --config the camera's face mapping].
    #[arg(long, value_enum)]
    marker: Option<MarkerPreset>,
    #[command(flatten)]
    camera: CameraConfigArgs,
    #[command(flatten)]
    params: ParamArgs,
    /// JPEG or PNG images, directories of frames (taken in file-name order)
    /// or MJPEG files (concatenated JPEGs or a captured multipart body).
    #[arg(value_name = "INPUT", required = true)]
    inputs: Vec<PathBuf>,
    /// Directory for the masked frames (created if missing): images and
    /// directory frames keep their names, MJPEG frames become NAME-000123.jpg.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Also write one JSON line per frame with the markers, ellipses and,
    /// for sequences, the tracks.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// The image files are one sequence, in the order given (tracked).
    #[arg(long)]
    sequence: bool,
    /// The frames of directories and MJPEG files are unrelated stills (a
    /// folder of sampled photos, say): each is masked on its own by the
    /// static detector, with no state carried from one to the next.
    #[arg(long, conflicts_with = "sequence")]
    stills: bool,
    /// Static detector only (phase B), no tracking, even for sequences.
    #[arg(long = "static")]
    static_only: bool,
    /// The paper's tracker (section 9.2) exactly, without this project's
    /// extensions: weights = eq. 18's score, no hold, no detection or bridge boxes.
    #[arg(long)]
    paper: bool,
    /// Seed of the tracker's random numbers (same seed, same output)
    /// [default: 0, or with --config the camera's pipeline.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Frame rate of sequences: the tracker's time between frames is 1/FPS seconds.
    #[arg(long, value_name = "FPS", default_value_t = 10.0, value_parser = parse_fps)]
    fps: f32,
    /// Report and skip frames that cannot be read, decoded or masked,
    /// instead of stopping. Skipped frames are never written.
    #[arg(long)]
    skip_bad: bool,
    /// Image format of the frames cut from MJPEG files.
    #[arg(long, value_enum, default_value_t = FrameFormat::Jpg)]
    frame_format: FrameFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FrameFormat {
    Jpg,
    Png,
}

impl FrameFormat {
    fn ext(self) -> &'static str {
        match self {
            FrameFormat::Jpg => "jpg",
            FrameFormat::Png => "png",
        }
    }
}

fn parse_fps(s: &str) -> Result<f32, String> {
    let fps: f32 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if fps.is_finite() && fps > 0.0 && fps <= MAX_FPS {
        Ok(fps)
    } else {
        Err(format!("must be above 0 and at most {MAX_FPS}"))
    }
}

pub fn run(args: MaskArgs) -> anyhow::Result<()> {
    let settings = Settings::of(&args)?;
    let opts = PlanOptions {
        sequence: args.sequence,
        stills: args.stills,
        skip_bad: args.skip_bad,
        frame_ext: args.frame_format.ext(),
        limits: settings.pipeline.limits,
        out_dir: &args.out,
    };
    // Everything checkable is checked before the table build.
    let units = input::plan(&args.inputs, &opts)?;
    let model = Model::load(&settings.model)?;
    let table =
        EtaTable::build(Arc::new(model), settings.params.detector.eta_threshold).context("building the eta table")?;
    tracing::debug!(build_ms = table.build_time().as_millis() as u64, "eta table built");
    let table = Arc::new(table);
    let Settings { params, face, seed, tracking, ref pipeline, .. } = settings;
    let locator = |tracking: bool| -> anyhow::Result<LocatorSlot> {
        let l = MarkerLocator::new(table.clone(), params, face, tracking, seed).context("preparing the locator")?;
        Ok(Arc::new(Mutex::new(Some(Box::new(l) as Box<dyn FaceLocator>))))
    };
    let codec = default_codec();
    let mut still = MaskStep::new(codec, pipeline, locator(false)?);
    let mut tracked = MaskStep::new(codec, pipeline, locator(tracking)?);

    let mut sink = Sink::create(&args.out, args.json.as_deref())?;
    let mut run = Run::new(args.fps, args.skip_bad);
    for (connection, mut unit) in units.into_iter().enumerate() {
        let step = if unit.sequence { &mut tracked } else { &mut still };
        run.mask_unit(&mut unit, connection as u64, step, &mut sink)?;
    }
    sink.finish()?;
    if run.skipped > 0 {
        eprintln!("skipped {} bad frame(s); none of them was written", run.skipped);
    }
    Ok(())
}

/// What masks the frames: the flags, else the `--config` camera's
/// settings, else the defaults.
#[derive(Debug)]
struct Settings {
    model: PathBuf,
    params: Params,
    face: FaceMapping,
    /// Track sequences (false: the static detector for everything).
    tracking: bool,
    seed: u64,
    /// The camera's pipeline settings (caps, JPEG quality, mask color);
    /// without `--config`, the defaults with the caps of image files.
    pipeline: PipelineConfig,
}

impl Settings {
    fn of(args: &MaskArgs) -> anyhow::Result<Settings> {
        let camera = args.camera.load()?;
        let model = match (&args.model, &camera) {
            (Some(path), _) => path.clone(),
            (None, Some(cam)) => cam.model_path.clone(),
            (None, None) => bail!("--model is required without --config"),
        };
        let params = match (&camera, args.paper) {
            (_, true) => Params::paper(),
            (Some(cam), false) => cam.params,
            (None, false) => Params::default(),
        };
        let params = args.params.apply(params)?;
        let face = match (args.marker, &camera) {
            (Some(preset), _) => preset.mapping(),
            (None, Some(cam)) => cam.face,
            (None, None) => MarkerPreset::Hat.mapping(),
        };
        let tracking = !args.static_only && !args.stills && camera.as_ref().is_none_or(|c| c.pipeline.tracking);
        let seed = args.seed.or(camera.as_ref().map(|c| c.pipeline.seed)).unwrap_or(0);
        let pipeline = match camera {
            Some(cam) => cam.pipeline,
            None => PipelineConfig { limits: DecodeLimits::default(), ..PipelineConfig::default() },
        };
        Ok(Settings { model, params, face, tracking, seed, pipeline })
    }
}

/// Counters and settings of one run.
#[derive(Debug)]
struct Run {
    /// Time between frames of a sequence (paper `t_i`), whole nanoseconds
    /// so every driver computes the same intervals.
    interval: Duration,
    /// Arrival time of the first frame of every unit; frame `k` "arrives"
    /// `k` intervals later.
    base: Instant,
    skip_bad: bool,
    /// JSON `index` of the next frame slot.
    next_index: usize,
    skipped: usize,
}

impl Run {
    fn new(fps: f32, skip_bad: bool) -> Self {
        Self { interval: frame_interval(fps), base: Instant::now(), skip_bad, next_index: 0, skipped: 0 }
    }

    /// Masks every frame of `unit` in order as stream `connection` of
    /// `step`, so a sequence's tracker starts afresh at its first frame
    /// (and, in the step, whenever the frame size changes).
    fn mask_unit(
        &mut self,
        unit: &mut Unit,
        connection: u64,
        step: &mut MaskStep,
        sink: &mut Sink,
    ) -> anyhow::Result<()> {
        // Frame slots of the unit; bad frames took time too.
        let mut slots = 0u32;
        while let Some(pulled) = unit.next()? {
            let frame = match pulled {
                Pulled::Note(note) => {
                    eprintln!("note: {note}");
                    continue;
                }
                Pulled::Bad { origin, reason } => {
                    self.next_index += 1;
                    slots += 1;
                    self.bad(&origin, &reason)?;
                    continue;
                }
                Pulled::Frame(frame) => frame,
            };
            let index = self.next_index;
            self.next_index += 1;
            // Stills are unrelated: each one a stream of its own.
            let connection = if unit.stills { connection << 32 | u64::from(slots) } else { connection };
            let captured_at = self.base + self.interval * slots;
            slots += 1;
            let camera_frame = Frame { seq: index as u64, captured_at, connection, jpeg: frame.bytes.clone() };
            let report = if frame.bytes.starts_with(PNG_MAGIC) {
                match decode_image(&frame.bytes, step.limits()) {
                    Ok(decoded) => step.paint_decoded(decoded, captured_at, connection),
                    Err(e) => {
                        self.bad(&frame.origin, &e.to_string())?;
                        continue;
                    }
                }
            } else {
                step.paint(&camera_frame)
            };
            let masked = match report.outcome {
                Ok(masked) => masked,
                Err(held) => {
                    self.bad(&frame.origin, &held_message(&held))?;
                    continue;
                }
            };
            let tracker_reset = matches!(report.reset, Some(Reset::SizeChanged { .. }));
            if let Some(Reset::SizeChanged { from: (w0, h0), to: (w, h) }) = report.reset {
                eprintln!(
                    "note: {}: the frame size changed from {w0}x{h0} to {w}x{h}; tracking starts afresh",
                    frame.origin
                );
            }
            // A JPEG output is the frame the proxy would serve, byte for byte.
            let encoded = match is_jpeg_name(&frame.file_name) {
                true => match step.encode(&masked, camera_frame.seq, captured_at) {
                    Ok(f) => Some(f),
                    Err(held) => {
                        self.bad(&frame.origin, &held_message(&held))?;
                        continue;
                    }
                },
                false => None,
            };
            let path = sink.write_frame(&frame.file_name, &frame.origin, &masked, encoded.as_ref())?;
            let located = report.located.unwrap_or_default();
            let name = frame.file_name.to_string_lossy();
            let markers: Vec<MarkerRecord> = located.detections.iter().map(MarkerRecord::from).collect();
            let tracks: Option<Vec<TrackRecord>> =
                unit.sequence.then(|| located.tracks.iter().map(TrackRecord::from).collect());
            match &tracks {
                Some(t) => println!("{name}: {} marker(s), {} track(s) -> {}", markers.len(), t.len(), path.display()),
                None => println!("{name}: {} marker(s) -> {}", markers.len(), path.display()),
            }
            let (width, height) = masked.dimensions();
            sink.write_record(&FrameRecord {
                frame: &name,
                index,
                width,
                height,
                markers,
                ellipses: masked.ellipses(),
                tracks,
                tracker_reset,
            })?;
        }
        if slots == 0 {
            bail!("{}: no frames found", unit.label);
        }
        Ok(())
    }

    /// A frame that cannot be masked: the run stops, or with `--skip-bad`
    /// the frame is reported and left out.
    fn bad(&mut self, origin: &str, reason: &str) -> anyhow::Result<()> {
        if !self.skip_bad {
            bail!("{origin}: {reason} (--skip-bad skips bad frames)");
        }
        self.skipped += 1;
        eprintln!("skipped {origin}: {reason}");
        Ok(())
    }
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

fn is_jpeg_name(name: &std::ffi::OsStr) -> bool {
    let ext = std::path::Path::new(name).extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    matches!(ext.as_deref(), Some("jpg") | Some("jpeg"))
}

/// Why a frame was not written, in the words of the privacy hold it would
/// have been in the proxy.
fn held_message(held: &Held) -> String {
    match held.reason {
        HoldReason::NoChroma => "the image has no color, so markers cannot be detected; refusing to output it".into(),
        HoldReason::Decode => format!("not a decodable image: {}", held.detail),
        _ => format!("{} ({})", held.detail, held.reason.as_str()),
    }
}
