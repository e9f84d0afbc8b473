//! `respectful mask`: cover the faces of marker wearers in still images and
//! in sequences (directories of frames, MJPEG files, `--sequence` lists).
//!
//! Frames go through the proxy's own [`FaceLocator`]: the static detector
//! (phase B, section 8) for still images and with `--static`, the tracker
//! (phase C, section 9) for sequences, then the face mapping (sections 4-5).
//! The only image ever written is a [`MaskedImage`]; a frame that cannot be
//! decoded, or has no color (a marker cannot be seen in it, so a face would
//! be missed), stops the run or, with `--skip-bad`, is reported and never
//! written.
//!
//! ```text
//! input::plan ─► Unit ─► EncodedFrame ─decode─► locate ─► paint ─► output::Sink (image + JSON line)
//! ```

mod concat;
mod input;
mod output;
mod stream;

use super::camera_config::CameraConfigArgs;
use crate::codec::{DecodeLimits, decode_image_bytes};
use crate::masking::{DEFAULT_MASK_COLOR, FaceMapping, MarkerPreset, MaskedImage};
use crate::params::Params;
use crate::pipeline::chroma::has_chroma;
use crate::pipeline::{FaceLocator, MarkerLocator};
use crate::vision::{EtaTable, Model};
use anyhow::{Context, bail};
use image::Rgb;
use input::{PlanOptions, Pulled, Unit};
use output::{FrameRecord, MarkerRecord, Sink, TrackRecord};
use std::path::PathBuf;
use std::sync::Arc;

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

const NO_CHROMA: &str = "the image has no color, so markers cannot be detected; refusing to output it";

pub fn run(args: MaskArgs) -> anyhow::Result<()> {
    let limits = DecodeLimits::default();
    let opts = PlanOptions {
        sequence: args.sequence,
        skip_bad: args.skip_bad,
        frame_ext: args.frame_format.ext(),
        limits,
        out_dir: &args.out,
    };
    // Everything checkable is checked before the table build.
    let units = input::plan(&args.inputs, &opts)?;
    let settings = Settings::of(&args)?;
    let model = Model::load(&settings.model)?;
    let table =
        EtaTable::build(Arc::new(model), settings.params.detector.eta_threshold).context("building the eta table")?;
    tracing::debug!(build_ms = table.build_time().as_millis() as u64, "eta table built");
    let table = Arc::new(table);
    let Settings { params, face, seed, .. } = settings;
    let mut still = MarkerLocator::new(table.clone(), params, face, false, seed).context("preparing the detector")?;
    let mut tracked =
        MarkerLocator::new(table, params, face, settings.tracking, seed).context("preparing the tracker")?;

    let mut sink = Sink::create(&args.out, args.json.as_deref())?;
    let mut state = RunState {
        limits,
        fps: args.fps,
        skip_bad: args.skip_bad,
        mask_color: settings.mask_color,
        next_index: 0,
        skipped: 0,
    };
    for mut unit in units {
        let locator = if unit.sequence { &mut tracked } else { &mut still };
        state.mask_unit(&mut unit, locator, &mut sink)?;
    }
    sink.finish()?;
    if state.skipped > 0 {
        eprintln!("skipped {} bad frame(s); none of them was written", state.skipped);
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
    mask_color: Rgb<u8>,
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
        let face = match (args.marker, &camera) {
            (Some(preset), _) => preset.mapping(),
            (None, Some(cam)) => cam.face,
            (None, None) => MarkerPreset::Hat.mapping(),
        };
        let tracking = !args.static_only && camera.as_ref().is_none_or(|c| c.pipeline.tracking);
        let seed = args.seed.or(camera.as_ref().map(|c| c.pipeline.seed)).unwrap_or(0);
        let mask_color = camera.as_ref().map_or(DEFAULT_MASK_COLOR, |c| c.pipeline.mask_color);
        Ok(Settings { model, params, face, tracking, seed, mask_color })
    }
}

/// Counters and settings of one run.
#[derive(Debug)]
struct RunState {
    limits: DecodeLimits,
    fps: f32,
    skip_bad: bool,
    mask_color: Rgb<u8>,
    /// JSON `index` of the next frame slot.
    next_index: usize,
    skipped: usize,
}

impl RunState {
    /// Masks every frame of `unit` in order. A sequence's tracker starts
    /// afresh at its first frame and whenever the frame size changes.
    fn mask_unit(&mut self, unit: &mut Unit, locator: &mut MarkerLocator, sink: &mut Sink) -> anyhow::Result<()> {
        locator.reset();
        let mut size: Option<(u32, u32)> = None;
        // Frame intervals since the last masked frame: skipped frames took time too.
        let mut intervals = 1u32;
        let mut slots = 0usize;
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
                    intervals = intervals.saturating_add(1);
                    continue;
                }
                Pulled::Frame(frame) => frame,
            };
            let index = self.next_index;
            self.next_index += 1;
            slots += 1;
            let decoded = decode_image_bytes(&frame.bytes, &self.limits).map_err(|e| e.to_string());
            let image = match decoded.and_then(|i| if has_chroma(&i) { Ok(i) } else { Err(NO_CHROMA.to_string()) }) {
                Ok(image) => image,
                Err(reason) => {
                    self.bad(&frame.origin, &reason)?;
                    intervals = intervals.saturating_add(1);
                    continue;
                }
            };
            let (width, height) = image.dimensions();
            let tracker_reset = unit.sequence && size.is_some_and(|s| s != (width, height));
            if tracker_reset {
                let (w0, h0) = size.unwrap_or_default();
                eprintln!(
                    "note: {}: the frame size changed from {w0}x{h0} to {width}x{height}; tracking starts afresh",
                    frame.origin
                );
                locator.reset();
            }
            // Paper 6.3.1: t_i, the real time since the previous frame.
            let dt_s = match size {
                Some(s) if s == (width, height) => Some(intervals as f32 / self.fps),
                _ => None,
            };
            size = Some((width, height));
            intervals = 1;

            let located = locator.locate(&image, dt_s);
            let masked = MaskedImage::paint(image, located.ellipses, self.mask_color);
            let path = sink.write_frame(&frame.file_name, &frame.origin, &masked)?;
            let name = frame.file_name.to_string_lossy();
            let markers: Vec<MarkerRecord> = located.detections.iter().map(MarkerRecord::from).collect();
            let tracks: Option<Vec<TrackRecord>> =
                unit.sequence.then(|| located.tracks.iter().map(TrackRecord::from).collect());
            match &tracks {
                Some(t) => println!("{name}: {} marker(s), {} track(s) -> {}", markers.len(), t.len(), path.display()),
                None => println!("{name}: {} marker(s) -> {}", markers.len(), path.display()),
            }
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
