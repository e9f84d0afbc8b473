//! Rendered frames with their ground truth.

use super::labels::{FaceIdMap, count_truth};
use super::scene::Scene;
use super::truth::FrameTruth;
use crate::codec::{CodecError, DecodeLimits, JpegCodec, ZuneCodec};
use image::{GrayImage, RgbImage};

/// The JPEG quality of a typical network camera's stream.
pub const CAMERA_JPEG_QUALITY: u8 = 75;

/// Encodes `image` as the simulated camera does: with the pure-Rust
/// encoder (jpeg-encoder, 4:2:0) in every build. A real camera's encoder is
/// not the proxy's either; fixing this one means the default and the
/// `turbojpeg` builds are handed the same bytes and differ only in how they
/// decode them, which is the part of the pipeline that is ours. (With the
/// build's own encoder, the suite's figures mixed two encoders' artefacts
/// into what looked like a decoder difference.)
pub fn camera_jpeg(image: &RgbImage, quality: u8) -> Result<Vec<u8>, CodecError> {
    ZuneCodec.encode(image, quality)
}

/// One rendered frame and everything that is true about it.
#[derive(Debug, Clone)]
pub struct SimFrame {
    pub index: u32,
    pub image: RgbImage,
    pub truth: FrameTruth,
    /// Training labels: see [`super::LABEL_MARKER`] and friends.
    pub labels: GrayImage,
    /// Which wearer's face is visible at each pixel.
    pub face_ids: FaceIdMap,
}

impl SimFrame {
    /// Passes the image through the camera's JPEG at `quality`
    /// ([`camera_jpeg`]) and back through `decoder`, as the proxy would
    /// see it, and returns the JPEG. The truth is geometric and does not
    /// change.
    pub fn compress(&mut self, decoder: &dyn JpegCodec, quality: u8) -> Result<Vec<u8>, CodecError> {
        let jpeg = camera_jpeg(&self.image, quality)?;
        self.image = decoder.decode(&jpeg, &DecodeLimits::default())?.image;
        Ok(jpeg)
    }
}

impl Scene {
    /// Renders frame `index` with its truth, face id map and labels.
    /// Deterministic: the same scene and index give the same bytes on any
    /// machine. Indices past [`Scene::frame_count`] continue the scene's
    /// time (people whose paths have ended are gone).
    pub fn render(&self, index: u32) -> SimFrame {
        let composed = self.compose(index);
        let (truth, face_ids, labels) = count_truth(self, index, &composed);
        let image = into_image(composed.canvas);
        SimFrame { index, image, truth, labels, face_ids }
    }

    /// Renders only the pixels of frame `index` (no truth): the demo camera's path.
    pub fn render_image(&self, index: u32) -> RgbImage {
        into_image(self.compose(index).canvas)
    }
}

fn into_image(canvas: super::raster::Canvas) -> RgbImage {
    RgbImage::from_raw(canvas.width, canvas.height, canvas.rgb).expect("canvas buffer is width * height * 3")
}
