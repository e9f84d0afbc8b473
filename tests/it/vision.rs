//! Phases A and B end to end: train on a synthetic frame's image + label
//! mask, detect in another frame, mask with the hat preset.

mod cli;
mod scene;

use respectful::codec::{DecodeLimits, decode_jpeg, encode_jpeg, write_image_file};
use respectful::masking::{DEFAULT_MASK_COLOR, MarkerPreset, MaskedImage, ellipse_coverage};
use respectful::params::{DetectorParams, Params};
use respectful::pipeline::{FaceLocator, MarkerLocator};
use respectful::vision::samples::{self, Label};
use respectful::vision::table::classify_exact_into;
use respectful::vision::{Detector, EtaTable, Model, TrainOptions, train};
use scene::{Scene, detection_spec, training_spec};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

/// The training frame and its label mask as PNG files, written once.
pub struct TrainingFiles {
    pub dir: PathBuf,
    pub image: PathBuf,
    pub mask: PathBuf,
}

pub fn training_files() -> &'static TrainingFiles {
    static FILES: OnceLock<TrainingFiles> = OnceLock::new();
    FILES.get_or_init(|| {
        // Under target/tmp, cleared at the start of each run.
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("it-vision");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let scene = Scene::draw(training_spec());
        let (image, mask) = (dir.join("train.png"), dir.join("train-mask.png"));
        write_image_file(&image, &scene.image).unwrap();
        write_image_file(&mask, &scene.label_mask()).unwrap();
        TrainingFiles { dir, image, mask }
    })
}

/// The model trained on [`training_files`] and its table, built once.
pub struct Fixture {
    pub table: Arc<EtaTable>,
}

pub fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let files = training_files();
        let blur = DetectorParams::default().blur_sigma_px;
        let samples = samples::from_image_and_mask(&files.image, &files.mask, blur, &DecodeLimits::default()).unwrap();
        let (model, _) = train(&samples, &TrainOptions::default(), |_| {}).unwrap();
        let table = Arc::new(EtaTable::build(Arc::new(model), DetectorParams::default().eta_threshold).unwrap());
        Fixture { table }
    })
}

fn detector() -> Detector {
    Detector::with_table(fixture().table.clone(), DetectorParams::default()).unwrap()
}

/// Phase B with the hat preset, as the proxy runs it with `tracking = false`.
fn static_locator() -> MarkerLocator {
    MarkerLocator::new(fixture().table.clone(), Params::default(), MarkerPreset::Hat.mapping(), false, 0).unwrap()
}

/// The detection frame as a camera would deliver it: through JPEG.
fn camera_frame(scene: &Scene) -> image::RgbImage {
    let jpeg = encode_jpeg(&scene.image, 85).unwrap();
    decode_jpeg(&jpeg, &DecodeLimits::default()).unwrap().image
}

#[test]
fn training_sees_both_classes_and_separates_them() {
    let model: &Model = fixture().table.model();
    let files = training_files();
    let s = samples::from_image_and_mask(&files.image, &files.mask, 3.7, &DecodeLimits::default()).unwrap();
    let (marker, background) = samples::class_totals(&s);
    assert!(marker > 1000 && background > 200_000, "{marker} marker, {background} background pixels");
    assert!(s.iter().any(|s| s.label == Label::Marker));
    assert!(model.training().training_error < 0.001, "{:?}", model.training());
    // The operating point (98% of the labelled marker pixels) sits just
    // below the hat's own colors, so η there is above ½ but not near 1.
    assert!(model.eta([235, 195, 35]) > 0.5, "hat yellow {}", model.eta([235, 195, 35]));
    assert!(model.eta([224, 172, 140]) < 0.1, "skin");
    assert!(model.eta([220, 110, 30]) < 0.5, "orange clutter");
}

#[test]
fn the_hat_wearers_face_is_covered_and_nothing_else_changes() {
    let scene = Scene::draw(detection_spec());
    let frame = camera_frame(&scene);
    let out = detector().detect(&frame);

    assert_eq!(out.detections.len(), 1, "{:#?}", out.detections);
    let hat = scene.spec.person.hat_box();
    let found = out.detections[0].bbox;
    assert!(found.iom(&hat) > 0.8 && hat.iom(&found) > 0.8, "found {found:?}, hat {hat:?}");
    assert!(out.detections[0].confidence > 0.8, "{:?}", out.detections[0]);

    // The proxy's own locator (static), then the masker.
    let located = static_locator().locate(&frame, None);
    let masked = MaskedImage::paint(frame.clone(), &located.faces, DEFAULT_MASK_COLOR).unwrap();
    let ellipses = located.faces.ellipses();
    let mapping = MarkerPreset::Hat.mapping();
    // The locator detects at the working size (640x480: half) and maps its
    // box back rounded outwards: its ellipse is the full-size one to within
    // a working pixel, never smaller; the face pixels below must all be
    // covered. The hat preset paints the box too.
    assert_eq!(ellipses.len(), 2);
    let full = mapping.face_ellipses(&out.detections[0].bbox);
    for (&got, full) in ellipses.iter().zip(full) {
        assert!(
            (got.x - full.x).abs() <= 2.0 && (got.y - full.y).abs() <= 2.0 && got.rx >= full.rx && got.ry >= full.ry,
            "{got:?} against the full-size {full:?}"
        );
    }
    let covered = ellipse_coverage(scene::WIDTH, scene::HEIGHT, ellipses);

    let face = scene.face_pixels();
    assert!(face.len() > 3000);
    for &(x, y) in &face {
        assert!(covered[(y * scene::WIDTH + x) as usize], "face pixel ({x}, {y}) not covered by {ellipses:?}");
        assert_eq!(masked.to_rgb().get_pixel(x, y), &DEFAULT_MASK_COLOR);
    }
    let mut changed_outside = 0;
    for (i, (a, b)) in frame.pixels().zip(masked.to_rgb().pixels()).enumerate() {
        if !covered[i] && a != b {
            changed_outside += 1;
        }
    }
    assert_eq!(changed_outside, 0);
    // Covering the face must not mean covering the frame. The hat preset's
    // margins (src/masking/face.rs) cost about 3.6x the face's area, and
    // completing the box to a real hat's aspect (the simulator's domes are
    // flatter than `HAT_MARKER_ASPECT`) another 1.4x: about 5x.
    let painted = covered.iter().filter(|&&c| c).count();
    assert!(painted < 6 * face.len(), "{painted} pixels painted for a {}-pixel face", face.len());
}

#[test]
fn strip_and_specks_of_marker_color_are_rejected() {
    let scene = Scene::draw(detection_spec());
    let out = detector().detect(&camera_frame(&scene));
    let strip = scene.spec.strip.to_box();
    let rejected_strip: Vec<_> = out.rejected.bad_aspect.iter().filter(|d| d.bbox.iom(&strip) > 0.5).collect();
    assert_eq!(rejected_strip.len(), 1, "strip must be found and rejected by ζ₂/ζ₃: {:?}", out.rejected);
    assert!(rejected_strip[0].bbox.aspect() > 5.0 && rejected_strip[0].pixels >= 300);
    assert!(out.rejected.too_small >= 1, "the specks are marker-colored components below ζ₁");
    for speck in &scene.spec.specks {
        assert!(out.detections.iter().all(|d| d.bbox.iom(&speck.to_box()) == 0.0));
    }
}

#[test]
fn a_frame_without_the_marker_gets_no_ellipse() {
    let mut spec = detection_spec();
    spec.person.wears_hat = false; // the strip and specks stay
    let scene = Scene::draw(spec);
    let frame = camera_frame(&scene);
    let out = detector().detect(&frame);
    assert!(out.detections.is_empty(), "{:?}", out.detections);
    let located = static_locator().locate(&frame, None);
    assert!(located.faces.ellipses().is_empty());
    let masked = MaskedImage::paint(frame.clone(), &located.faces, DEFAULT_MASK_COLOR).unwrap();
    assert_eq!(*masked.to_rgb(), frame);
}

#[test]
fn table_and_exact_model_agree_on_the_frames() {
    let table = &fixture().table;
    for spec in [training_spec(), detection_spec()] {
        let blurred = respectful::vision::gaussian_blur(&Scene::draw(spec).image, 3.7);
        let n = (scene::WIDTH * scene::HEIGHT) as usize;
        let (mut a, mut b) = (vec![0u8; n], vec![0u8; n]);
        table.classify_into(&blurred, &mut a);
        classify_exact_into(table.model(), table.eta_threshold(), &blurred, &mut b);
        let tq = table.threshold_q();
        let flips = a.iter().zip(&b).filter(|(x, y)| (**x >= tq) != (**y >= tq)).count();
        assert_eq!(flips, 0);
        assert_eq!(a, b);
        let markers = a.iter().filter(|&&q| q >= tq).count();
        assert!(markers > 1000, "{markers} marker pixels");
    }
}
