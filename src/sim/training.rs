//! A marker model from a scene's own labels (paper 6.1 and 7.2, with the
//! scene's exact label masks instead of a supervisor's clicks): the demo
//! boosts on [`labeled_samples`] at start-up; the evaluation takes
//! [`labeled_images`] and trains on them as `respectful train` does.
//!
//! Frames go through camera-quality JPEG first (and, for the samples, the
//! detector's blur), exactly as frames will reach the detector at run time.

use super::{CAMERA_JPEG_QUALITY, Scenario, Scene};
use crate::codec::{CodecError, JpegCodec};
use crate::params::linear_scale;
use crate::vision::calibrate::LabeledImage;
use crate::vision::samples::ColorCounts;
use crate::vision::train::{TrainError, TrainOptions, TrainReport, train};
use crate::vision::{Model, Sample, gaussian_blur};
use rayon::prelude::*;

#[derive(Debug, thiserror::Error)]
pub enum SimTrainError {
    #[error("training frame {index}: {source}")]
    Codec { index: u32, source: CodecError },
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// The marker and background samples `(r, g, b, m)` of frames `indices` of
/// `scene` (paper T+ and T-, eqs. 2-3), after a JPEG round trip at
/// `jpeg_quality` (`None`: raw pixels) and the blur σ_l (`blur_sigma_px` at
/// 640x480, scaled to the scene's size). Frames are rendered and counted
/// in parallel.
pub fn labeled_samples(
    scene: &Scene,
    indices: &[u32],
    codec: &dyn JpegCodec,
    jpeg_quality: Option<u8>,
    blur_sigma_px: f32,
) -> Result<Vec<Sample>, SimTrainError> {
    let sigma = blur_sigma_px * linear_scale(scene.width(), scene.height());
    let counts = indices
        .par_iter()
        .map(|&index| -> Result<ColorCounts, SimTrainError> {
            let mut frame = scene.render(index);
            if let Some(q) = jpeg_quality {
                frame.compress(codec, q).map_err(|source| SimTrainError::Codec { index, source })?;
            }
            let blurred = gaussian_blur(&frame.image, sigma);
            let mut counts = ColorCounts::default();
            // A rendered frame and its labels always have one size.
            counts.add_gray_labeled(&blurred, &frame.labels);
            Ok(counts)
        })
        .try_reduce(ColorCounts::default, |a, b| Ok(a.merge(b)))?;
    Ok(counts.into_samples())
}

// The simulator's labels are the values `respectful train` reads from a mask.
const _: () = assert!(
    super::LABEL_MARKER == crate::vision::calibrate::LABEL_MARKER
        && super::LABEL_BACKGROUND == crate::vision::calibrate::LABEL_BACKGROUND
);

/// Frames `indices` of `scene` with their labels, after the camera's JPEG
/// at `jpeg_quality` (`None`: raw pixels) and `decoder`: what a user hands
/// `respectful train --image --mask` (the labels' values are the ones it
/// reads). Rendered in parallel.
pub fn labeled_images(
    scene: &Scene,
    indices: &[u32],
    decoder: &dyn JpegCodec,
    jpeg_quality: Option<u8>,
) -> Result<Vec<LabeledImage>, SimTrainError> {
    indices
        .par_iter()
        .map(|&index| {
            let mut frame = scene.render(index);
            if let Some(q) = jpeg_quality {
                frame.compress(decoder, q).map_err(|source| SimTrainError::Codec { index, source })?;
            }
            Ok(LabeledImage { name: frame.truth.frame, image: frame.image, labels: frame.labels })
        })
        .collect()
}

/// Trains a model on `scenario`'s training clip (a different seed from the
/// frames it is evaluated on).
pub fn train_on_scenario(
    scenario: &Scenario,
    codec: &dyn JpegCodec,
    options: &TrainOptions,
) -> Result<(Model, TrainReport), SimTrainError> {
    let samples = labeled_samples(
        &scenario.training_scene(),
        &scenario.training_indices(),
        codec,
        Some(CAMERA_JPEG_QUALITY),
        options.blur_sigma_px,
    )?;
    Ok(train(&samples, options, |_| {})?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::default_codec;
    use crate::sim::{LABEL_BACKGROUND, LABEL_MARKER};
    use crate::vision::Label;

    #[test]
    fn samples_come_from_marker_and_background_labels_only() {
        let scenario = crate::sim::scenario("crossing").unwrap();
        let scene = scenario.training_scene();
        let indices = &scenario.training_indices()[..2];
        let labels: Vec<_> = indices.iter().map(|&i| scene.render(i).labels).collect();
        let count_labels = |want: u8| labels.iter().flat_map(|l| l.as_raw()).filter(|&&l| l == want).count() as u64;
        let samples = labeled_samples(&scene, indices, default_codec(), Some(75), 3.7).unwrap();
        let count = |l: Label| samples.iter().filter(|s| s.label == l).map(|s| s.count).sum::<u64>();
        assert_eq!(count(Label::Marker), count_labels(LABEL_MARKER));
        assert_eq!(count(Label::Background), count_labels(LABEL_BACKGROUND));
        assert!(count(Label::Marker) > 0);
    }
}
