//! Where frames come from: a synthetic scene (rendered, then passed through
//! the camera's JPEG) or annotated footage on disk.

use super::error::EvalError;
use super::metrics::FaceTruthMap;
use crate::codec::{DecodeLimits, Decoded, DecodedFrame, ImageFileError, decode_image, default_codec};
use crate::masking::{FaceMapping, MarkerPreset};
use crate::pipeline::step::decode_frame;
use crate::sim::{FrameTruth, Scene, camera_jpeg, read_truth_jsonl};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Largest truth file accepted for footage, bytes.
pub const MAX_TRUTH_FILE_BYTES: u64 = 1 << 30;
/// Frames rendered ahead, in parallel, per CPU thread.
const PREFETCH_PER_THREAD: usize = 2;

/// A frame ready to score: decoded as the mask step decodes camera frames.
#[derive(Debug, Clone)]
pub struct EvalFrame {
    pub index: u32,
    /// The frame's file name (sim: as `respectful sim` would write it).
    pub name: String,
    pub decoded: DecodedFrame,
    pub map: FaceTruthMap,
}

/// The frames of a synthetic scene, rendered (and compressed) a few at a
/// time in parallel, in order.
#[derive(Debug)]
pub struct SceneFrames<'a> {
    scene: &'a Scene,
    next: u32,
    end: u32,
    jpeg_quality: Option<u8>,
    ready: VecDeque<Result<EvalFrame, EvalError>>,
}

impl<'a> SceneFrames<'a> {
    /// Frames `0..min(limit, frame_count)`.
    pub fn new(scene: &'a Scene, frames_limit: Option<u32>, jpeg_quality: Option<u8>) -> Self {
        let end = frames_limit.map_or(scene.frame_count(), |n| n.min(scene.frame_count()));
        Self { scene, next: 0, end, jpeg_quality, ready: VecDeque::new() }
    }
    pub fn len(&self) -> u32 {
        self.end
    }
    pub fn is_empty(&self) -> bool {
        self.end == 0
    }

    fn frame(&self, index: u32) -> Result<EvalFrame, EvalError> {
        let f = self.scene.render(index);
        let decoded = match self.jpeg_quality {
            // The camera's JPEG, decoded as the mask step decodes it.
            Some(q) => {
                let jpeg = camera_jpeg(&f.image, q).map_err(|source| EvalError::Codec { index, source })?;
                decode_frame(default_codec(), &DecodeLimits::default(), &jpeg)
                    .map_err(|source| EvalError::Codec { index, source })?
            }
            None => Decoded { image: f.image, source_components: 3 }.into(),
        };
        let map = FaceTruthMap::from_sim(&f.truth, &f.face_ids);
        Ok(EvalFrame { index, name: f.truth.frame, decoded, map })
    }
}

impl Iterator for SceneFrames<'_> {
    type Item = Result<EvalFrame, EvalError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.ready.is_empty() && self.next < self.end {
            let batch = (rayon::current_num_threads() * PREFETCH_PER_THREAD) as u32;
            let stop = (self.next + batch).min(self.end);
            let frames: Vec<_> = (self.next..stop).into_par_iter().map(|i| self.frame(i)).collect();
            self.ready.extend(frames);
            self.next = stop;
        }
        self.ready.pop_front()
    }
}

/// Annotated footage: a frames directory and its truth (docs/truth-format.md).
#[derive(Debug, Clone)]
pub struct Footage {
    pub dir: PathBuf,
    pub truth: Vec<FrameTruth>,
    /// The marker kind, `None` for a custom face mapping.
    pub marker: Option<MarkerPreset>,
    pub face: FaceMapping,
    pub fps: f32,
}

impl Footage {
    /// Reads the truth file (at most [`MAX_TRUTH_FILE_BYTES`]). Faces are
    /// placed from markers by `face`, the mapping of `marker` unless it is a
    /// custom one (`marker` is `None`).
    pub fn load(
        dir: &Path,
        truth_path: &Path,
        marker: Option<MarkerPreset>,
        face: FaceMapping,
        fps: f32,
    ) -> Result<Self, EvalError> {
        let path = truth_path.display().to_string();
        let io = |source| EvalError::TruthIo { path: path.clone(), source };
        let len = std::fs::metadata(truth_path).map_err(io)?.len();
        if len > MAX_TRUTH_FILE_BYTES {
            return Err(EvalError::TruthTooLarge { path, len });
        }
        let file = std::fs::File::open(truth_path).map_err(io)?;
        let truth = read_truth_jsonl(std::io::BufReader::new(file))
            .map_err(|source| EvalError::Truth { path: path.clone(), source })?;
        if truth.is_empty() {
            return Err(EvalError::NoFrames { path });
        }
        Ok(Self { dir: dir.to_path_buf(), truth, marker, face, fps })
    }

    /// The frames in truth order, decoded one at a time.
    pub fn frames(&self, frames_limit: Option<u32>) -> impl Iterator<Item = Result<EvalFrame, EvalError>> + '_ {
        let limits = DecodeLimits::default();
        let n = frames_limit.map_or(self.truth.len(), |n| (n as usize).min(self.truth.len()));
        let mut first_size = None;
        self.truth[..n].iter().enumerate().map(move |(k, t)| {
            let decoded = read_frame(&self.dir.join(&t.frame), &limits)
                .map_err(|source| EvalError::Frame { frame: t.frame.clone(), source })?;
            let (width, height) = decoded.pixels.dimensions();
            let size_err = |expected: String| EvalError::FrameSize { frame: t.frame.clone(), width, height, expected };
            if let (Some(tw), Some(th)) = (t.width, t.height) {
                if (tw, th) != (width, height) {
                    return Err(size_err(format!("its truth line says {tw}x{th}")));
                }
            }
            // The tracker follows one camera; a size change is another stream.
            let (w0, h0) = *first_size.get_or_insert((width, height));
            if (w0, h0) != (width, height) {
                return Err(size_err(format!("the first frame is {w0}x{h0}")));
            }
            let map = FaceTruthMap::from_boxes(t, width, height);
            Ok(EvalFrame {
                index: t.index.map_or(k as u32, |i| i.min(u32::MAX as u64) as u32),
                name: t.frame.clone(),
                decoded,
                map,
            })
        })
    }
}

/// A footage frame file (JPEG, decoded like a camera frame, or PNG),
/// checked against `limits` before it is read.
fn read_frame(path: &Path, limits: &DecodeLimits) -> Result<DecodedFrame, ImageFileError> {
    let name = path.display().to_string();
    let io = |source| ImageFileError::Io { path: name.clone(), source };
    let codec = |source| ImageFileError::Codec { path: name.clone(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    limits.check_encoded_len(usize::try_from(len).unwrap_or(usize::MAX)).map_err(codec)?;
    let bytes = std::fs::read(path).map_err(io)?;
    if bytes.starts_with(&[0xFF, 0xD8]) {
        decode_frame(default_codec(), limits, &bytes).map_err(codec)
    } else {
        decode_image(&bytes, limits).map(DecodedFrame::from).map_err(codec)
    }
}
