//! The runner on a tiny custom scene: real rendering, JPEG, training,
//! detection and tracking, and locators with known answers.

use super::model::{PreparedModel, spread, train_model, training_set};
use super::run::{EvalFrame, Progress, SceneFrames, evaluate, models_for, run_scene};
use super::*;
use crate::codec::default_codec;
use crate::geometry::Ellipse;
use crate::masking::Faces;
use crate::masking::MarkerPreset;
use crate::pipeline::{FaceLocator, Located, LocatorSlot, MaskStep, PipelineConfig};
use crate::sim::Scene;
use crate::sim::palette::HAT_YELLOW;
use crate::sim::scenarios::{Cast, Walk};
use crate::sim::script::{BackgroundStyle, MarkerSpec};
use crate::vision::FeatureSet;
use image::RgbImage;
use std::sync::OnceLock;
use std::sync::{Arc, Mutex};

const HAT: MarkerSpec = MarkerSpec { kind: MarkerPreset::Hat, color: HAT_YELLOW, stripes: false };

/// 320x240, 3 s: a hat wearer walks across, stops, and walks out; a
/// bystander without a marker stands still.
fn tiny_scene(seed: u64) -> Scene {
    let mut c = Cast::new(320, 240, 3.0, seed, HAT, BackgroundStyle::Lab);
    // A diagonal strip on the floor would pass ζ₂/ζ₃ (a known false positive).
    c.script.background.strips = 0;
    c.script.background.specks = 4;
    let walk = Walk::start(0.0, 60.0, 440.0, 44.0).to(320.0, 440.0, 260.0).wait(0.6).to(760.0, 445.0, 300.0);
    c.person(walk, true, None, None);
    c.person(Walk::start(0.0, 520.0, 430.0, 40.0).wait(3.0), false, None, None);
    Scene::new(c.finish(), seed).expect("a valid scene")
}

/// A model trained on another seed of the tiny scene, built once.
fn model() -> &'static PreparedModel {
    static MODEL: OnceLock<PreparedModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let train = tiny_scene(99);
        let indices = spread(&(0..train.frame_count()).collect::<Vec<_>>(), Some(10));
        let set = training_set(&train, &indices, Some(75)).unwrap();
        assert_eq!(set.images.len(), 10);
        train_model(&set, FeatureSet::All, 0.5).unwrap()
    })
}

fn no_progress(_: Progress) {}

/// The suite's model is the one `respectful train --image --mask` makes
/// with its defaults: the labelled markers' sizes recorded for the
/// detector, figures on a held-out quarter of the labels.
#[test]
fn the_suite_trains_the_model_a_user_would_deploy() {
    let m = model().table.model();
    let sizes = m.marker_sizes().expect("the labelled markers' sizes are recorded");
    assert!(sizes.markers > 0, "{sizes:?}");
    let figures = m.training().figures.as_ref().expect("the trainer's figures are recorded");
    assert!(figures.validation.is_some(), "a quarter of the labels is held out");
}

/// Paints `ellipses(image)` every frame.
#[derive(Debug)]
struct Fixed(fn(&RgbImage) -> Vec<Ellipse>);

impl FaceLocator for Fixed {
    fn locate(&mut self, image: &RgbImage, _dt_s: Option<f32>) -> Located {
        Located { faces: Faces::found_in(image.dimensions(), (self.0)(image)), ..Located::default() }
    }
    fn reset(&mut self) {}
}

fn frames(scene: &Scene) -> Vec<EvalFrame> {
    SceneFrames::new(scene, None, Some(75)).collect::<Result<Vec<_>, _>>().unwrap()
}

#[test]
fn known_answers_from_fixed_locators() {
    let scene = tiny_scene(1);
    let all = frames(&scene);
    assert_eq!(all.len() as u32, scene.frame_count());
    let with_face = all.iter().filter(|f| score_frame(&f.map, &[]).face_visible_px > 0).count();
    assert!(with_face > 10 && with_face < all.len(), "the wearer walks in and out: {with_face}");
    let step = |l: Fixed| {
        let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(l) as Box<dyn FaceLocator>)));
        MaskStep::new(default_codec(), &PipelineConfig::default(), slot)
    };
    let mut steps = vec![
        step(Fixed(|_| vec![])),
        step(Fixed(|img| vec![Ellipse::new(160.0, 120.0, img.width() as f32, img.height() as f32)])),
    ];
    let rows = evaluate(all.into_iter().map(Ok), &mut steps, 10.0, false, &mut no_progress).unwrap();
    let (nothing, everything) = (Summary::of_rows(&rows[0]), Summary::of_rows(&rows[1]));
    // Nothing painted: every frame with a visible face is a false negative, the rest correct.
    assert_eq!((nothing.fn_only, nothing.fp_only, nothing.fp_fn), (with_face as u64, 0, 0));
    assert_eq!(nothing.face_uncovered_fraction, Some(1.0));
    // The whole frame painted: never a false negative; a false positive only
    // when no wearer's face is in the frame.
    assert_eq!((everything.fn_only, everything.fp_fn), (0, 0));
    let no_face_in_frame = rows[1].iter().filter(|r| r.score.faces == 0).count() as u64;
    assert_eq!(everything.fp_only, no_face_in_frame);
    assert_eq!(everything.face_uncovered_fraction, Some(0.0));
}

#[test]
fn the_real_locator_covers_the_tiny_scene_and_is_deterministic() {
    let scene = tiny_scene(1);
    let m = model();
    let variants = [Variant::new(Mode::Tracker, FeatureSet::All), Variant::new(Mode::Static, FeatureSet::All)];
    let runs = models_for(&variants, Some(m), || unreachable!(), 0.5, &mut no_progress).unwrap();
    let mut frames_seen = 0;
    let mut count = |p: Progress| frames_seen += matches!(p, Progress::Frame) as u32;
    let options = RunOptions { frames_limit: Some(25), ..RunOptions::default() };
    let a = run_scene("tiny", &scene, &runs, &options, &mut count).unwrap();
    assert_eq!(frames_seen, 25, "one progress tick per frame for all variants");
    assert_eq!(a.len(), 2);
    for r in &a {
        assert_eq!(r.rows.len(), 25);
        let s = &r.summary;
        assert_eq!(s.correct + s.fp_only + s.fn_only + s.fp_fn, 25);
        // The wearer is in view most of the time and the scene is easy.
        assert!(s.frames_with_faces >= 15, "{s:?}");
        assert!(s.correct_pct >= 70.0, "{} {s:?}", r.variant().label());
        assert!(s.face_uncovered_fraction.unwrap() < 0.05, "{s:?}");
        assert!(r.rows.iter().any(|row| row.detections > 0));
    }
    assert!(a[0].rows.iter().any(|r| r.tracks > 0) && a[1].rows.iter().all(|r| r.tracks == 0));
    // Same seed, same rows (timings aside).
    let b = run_scene("tiny", &scene, &runs, &options, &mut no_progress).unwrap();
    let strip = |r: &RunReport| r.rows.iter().map(|row| (row.score, row.detections, row.tracks)).collect::<Vec<_>>();
    assert_eq!(strip(&a[0]), strip(&b[0]));
    assert_eq!(strip(&a[1]), strip(&b[1]));
}

#[test]
fn training_runs_once_per_feature_set() {
    let scene = tiny_scene(5);
    let mut trained = 0;
    let variants = [
        Variant::new(Mode::Tracker, FeatureSet::Hsv),
        Variant::new(Mode::Static, FeatureSet::Hsv),
        Variant::new(Mode::Paper, FeatureSet::Rgb),
    ];
    let set = || training_set(&scene, &[0, 10, 20], None);
    let runs = models_for(&variants, None, set, 0.5, &mut |p| {
        if let Progress::Stage(s) = p {
            trained += s.starts_with("training") as u32;
        }
    })
    .unwrap();
    assert_eq!(trained, 2);
    assert_eq!(
        runs.iter().map(|(_, m)| m.info.features).collect::<Vec<_>>(),
        [FeatureSet::Hsv, FeatureSet::Hsv, FeatureSet::Rgb]
    );
    assert!(std::sync::Arc::ptr_eq(&runs[0].1.table, &runs[1].1.table));
    assert_eq!(runs[0].1.info.training_frames, Some(3));
    // A given model overrides the variants' features.
    let given = models_for(&variants, Some(model()), || unreachable!(), 0.5, &mut no_progress).unwrap();
    assert!(given.iter().all(|(v, _)| v.features == FeatureSet::All));
}
