//! `respectful train`: phase A, offline training of the marker classifier
//! (paper 6.1, 7).

use crate::codec::DecodeLimits;
use crate::params::DetectorParams;
use crate::vision::calibrate::{
    CalibrateOptions, LABEL_BACKGROUND, LABEL_MARKER, LIGHTING_GAINS, LabeledImage, SplitFigures, calibrate,
};
use crate::vision::features::FeatureSet;
use crate::vision::samples::{self, Sample};
use crate::vision::train::{DEFAULT_ROUNDS, RoundReport, TrainError, TrainOptions, train};
use anyhow::{Context, bail};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Samples CSV with the header `r,g,b,count,label` (label `marker` or
    /// `background`); colors as seen after the blur. Repeatable.
    #[arg(long, value_name = "FILE.csv", required_unless_present = "image")]
    samples: Vec<PathBuf>,
    /// Training image (JPEG or PNG). Repeatable; the n-th --image pairs with the n-th --mask.
    #[arg(long, value_name = "IMG", requires = "mask")]
    image: Vec<PathBuf>,
    /// Label mask PNG of the same size as its image: pure white = marker,
    /// pure black = background, anything else = unlabeled.
    #[arg(long, value_name = "MASK.png", requires = "image")]
    mask: Vec<PathBuf>,
    /// Boosting rounds (weak hypotheses); training may stop earlier.
    #[arg(long, default_value_t = DEFAULT_ROUNDS)]
    rounds: usize,
    /// Color dimensions the classifier may use.
    #[arg(long, value_enum, default_value_t = FeatureSet::All)]
    features: FeatureSet,
    /// Share held out for validation, in [0, 1): of the labelled images'
    /// area (tiles, each marker whole; default 0.25), or with --samples of
    /// each class's distinct colors (default 0).
    #[arg(long, value_name = "FRACTION")]
    validation: Option<f64>,
    /// Calibration passes (paper 7.1): retrain up to N times with the
    /// labelled pixels the model gets wrong added again, printing the
    /// figures after each pass. Needs --image/--mask.
    #[arg(long, value_name = "N", default_value_t = 0)]
    calibrate: usize,
    /// Seed of the validation split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// σ_l of the Gaussian blur applied to training images (and recorded
    /// in the model for detection), pixels at 640x480; scaled to each image.
    #[arg(long, value_name = "PX", default_value_t = DetectorParams::default().blur_sigma_px)]
    blur_sigma: f32,
    /// Weight samples by pixel count only (eqs. 2-3), not class-balanced.
    #[arg(long)]
    no_balance: bool,
    /// Train on the labelled colors only, as the paper does: without their
    /// copies under less and more light (with --image/--mask; see
    /// docs/evaluation.md, "Training frames a camera has not seen").
    #[arg(long)]
    no_lighting_variants: bool,
    /// Share of the background weight given to a uniform prior over all colors, in [0, 1).
    #[arg(long, value_name = "SHARE", default_value_t = crate::vision::train::DEFAULT_COLOR_PRIOR)]
    color_prior: f64,
    /// Share of the training split's marker pixels the operating point keeps
    /// (the model's bias is set so that this share has eta >= 0.5); 1 keeps
    /// all, `--target-recall none` keeps the sign of the boosted sum (eq. 6).
    #[arg(long, value_name = "SHARE", default_value = "0.98", value_parser = parse_recall)]
    target_recall: Recall,
    /// Where to write the model (JSON).
    #[arg(long, value_name = "model.json")]
    out: PathBuf,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    if args.image.len() != args.mask.len() {
        bail!("every --image needs a --mask: got {} images and {} masks", args.image.len(), args.mask.len());
    }
    if !(0.0..=50.0).contains(&args.blur_sigma) {
        bail!("--blur-sigma must be in 0..=50 pixels, got {}", args.blur_sigma);
    }
    if !args.image.is_empty() {
        if !args.samples.is_empty() {
            bail!("give either --samples or --image/--mask pairs, not both");
        }
        return run_labels(&args);
    }
    if args.calibrate > 0 {
        bail!("--calibrate needs labelled images (--image/--mask): it retrains on the pixels the model gets wrong");
    }
    let mut all: Vec<Sample> = Vec::new();
    let mut sources = Vec::new();
    for path in &args.samples {
        let s = samples::read_csv(path)?;
        println!("{}: {} distinct colors", path.display(), s.len());
        all.extend(s);
        sources.push(path.display().to_string());
    }
    let all = samples::aggregate(all);

    let options = TrainOptions { validation_fraction: args.validation.unwrap_or(0.0), ..options(&args) };
    let started = Instant::now();
    let (model, report) = train(&all, &options, print_round).map_err(|e| match e {
        TrainError::MissingClass(_) => anyhow::anyhow!("{e} in {}", sources.join(", ")),
        other => other.into(),
    })?;
    let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    let summary = model.training();
    println!("{} after {} rounds in {elapsed_ms:.1} ms", report.stop.describe(), report.rounds.len());
    println!("final training error {:.6} ({} distinct colors)", summary.training_error, report.training_colors);
    match summary.validation_error {
        Some(v) => println!("final validation error {v:.6} ({} distinct colors)", report.validation_colors),
        None => println!("no validation split (use --validation FRACTION)"),
    }
    model.save(&args.out).context("writing the model")?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn options(args: &TrainArgs) -> TrainOptions {
    TrainOptions {
        rounds: args.rounds,
        features: args.features,
        validation_fraction: 0.0,
        seed: args.seed,
        blur_sigma_px: args.blur_sigma,
        balance_classes: !args.no_balance,
        color_prior: args.color_prior,
        target_recall: args.target_recall.0,
    }
}

/// Training from labelled images: [`calibrate`], then figures a user can act on.
fn run_labels(args: &TrainArgs) -> anyhow::Result<()> {
    let limits = DecodeLimits::default();
    let mut images = Vec::new();
    for (image, mask) in args.image.iter().zip(&args.mask) {
        let li = LabeledImage::load(image, mask, &limits)?;
        let raw = li.labels.as_raw();
        let m = raw.iter().filter(|&&l| l == LABEL_MARKER).count();
        let b = raw.iter().filter(|&&l| l == LABEL_BACKGROUND).count();
        if m + b == 0 {
            bail!("mask {} labels no pixel (pure white = marker, pure black = background)", mask.display());
        }
        println!("{} + {}: {m} marker and {b} background pixels", image.display(), mask.display());
        images.push(li);
    }
    let options = CalibrateOptions {
        train: options(args),
        validation_fraction: args.validation.unwrap_or(CalibrateOptions::default().validation_fraction),
        seed: args.seed,
        passes: args.calibrate,
        detector: DetectorParams::default(),
        lighting_gains: if args.no_lighting_variants { &[] } else { &LIGHTING_GAINS },
    };
    let started = Instant::now();
    let calibration = calibrate(
        &images,
        &options,
        |pass, r| {
            if pass == 0 {
                print_round(r)
            }
        },
        |p| {
            let f = &p.figures;
            println!("pass {}: training split: {}", p.pass, f.training.describe());
            if let Some(v) = &f.validation {
                println!("pass {}: validation split: {}", p.pass, v.describe());
            }
            if p.mistakes_added_px > 0 {
                println!(
                    "pass {}: adding the {} misclassified training pixels and training again",
                    p.pass, p.mistakes_added_px
                );
            }
        },
    )?;
    let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    let model = &calibration.model;
    let summary = model.training();
    let last = calibration.passes.last().map(|p| &p.train);
    if let Some(r) = last {
        println!("{} after {} rounds in {elapsed_ms:.1} ms", r.stop.describe(), r.rounds.len());
    }
    println!(
        "final training error {:.6} (pixel-weighted, {} distinct colors)",
        summary.training_error, summary.training_colors
    );
    let figures = &calibration.figures;
    match &figures.validation {
        Some(v) => println!(
            "final validation error {:.6} (pixel-weighted; validation split: {})",
            pixel_error(v),
            v.describe()
        ),
        None => println!(
            "no validation split (--validation 0, or the held-out area holds no labelled marker): \
             the verdict is on the training split"
        ),
    }
    println!("per image (training + validation splits):");
    for r in &calibration.images {
        let mut all = r.training;
        merge(&mut all, &r.validation);
        println!("  {}: {}", r.name, all.describe());
        let missed: Vec<String> = r.markers.iter().filter(|m| !m.found).map(|m| rect(&m.bounds)).collect();
        if !missed.is_empty() {
            println!("    missed markers (label more of these colors): {}", missed.join(" "));
        }
        for f in &r.false_detections {
            let what = if f.labelled_background_px > 0 {
                format!("{} labelled background px detected as marker", f.labelled_background_px)
            } else {
                "on unlabeled pixels: label it marker or background".to_string()
            };
            println!("    false detection {} ({} px): {what}", rect(&f.bounds), f.pixels);
        }
    }
    match calibration.marker_sizes.as_ref().and_then(|s| s.zeta().map(|z| (s, z))) {
        Some((s, z)) => println!(
            "labelled marker sizes: {} found, area {:.3}%..{:.3}% of the frame (zeta_1 follows {:.3}%), \
             aspect {:.2}..{:.2}; detector defaults at 640x480: zeta_1 = {:.0} px ({:.0} px at the frame's edge), \
             zeta_2 = {:.2}, zeta_3 = {:.2}",
            s.markers,
            100.0 * s.min_area_fraction,
            100.0 * s.max_area_fraction,
            100.0 * s.zeta1_area_fraction(),
            s.min_aspect,
            s.max_aspect,
            z.min_marker_pixels,
            z.edge_min_marker_pixels,
            z.min_aspect,
            z.max_aspect
        ),
        None => println!("too few labelled markers found to derive marker sizes: the paper's zeta values apply"),
    }
    model.save(&args.out).context("writing the model")?;
    println!("wrote {}", args.out.display());
    if !figures.usable() {
        bail!(
            "the model in {} is not usable: {}. Label more marker pixels in the images with missed markers, \
             and label the false detections listed above as background, then train again (or try --calibrate 3)",
            args.out.display(),
            figures.problems.join("; ")
        );
    }
    let (judged, split) = figures.judged();
    println!("model usable, on {split}: {}", judged.describe());
    Ok(())
}

/// `--target-recall`: a share or `none`.
#[derive(Debug, Clone, Copy)]
struct Recall(Option<f64>);

fn parse_recall(s: &str) -> Result<Recall, String> {
    if s == "none" {
        return Ok(Recall(None));
    }
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(Recall(Some(v))),
        _ => Err(format!("expected a share in (0, 1] or `none`, got {s:?}")),
    }
}

fn merge(a: &mut SplitFigures, b: &SplitFigures) {
    let hits = a.marker_recall * a.marker_pixels as f64 + b.marker_recall * b.marker_pixels as f64;
    let fps = a.background_fpr * a.background_pixels as f64 + b.background_fpr * b.background_pixels as f64;
    a.marker_pixels += b.marker_pixels;
    a.background_pixels += b.background_pixels;
    a.marker_recall = if a.marker_pixels > 0 { hits / a.marker_pixels as f64 } else { 0.0 };
    a.background_fpr = if a.background_pixels > 0 { fps / a.background_pixels as f64 } else { 0.0 };
    a.markers += b.markers;
    a.markers_found += b.markers_found;
}

fn pixel_error(f: &SplitFigures) -> f64 {
    let wrong = (1.0 - f.marker_recall) * f.marker_pixels as f64 + f.background_fpr * f.background_pixels as f64;
    let total = (f.marker_pixels + f.background_pixels) as f64;
    if total > 0.0 { wrong / total } else { 0.0 }
}

fn rect(r: &crate::geometry::PixelRect) -> String {
    format!("x {}..{} y {}..{}", r.x0, r.x1, r.y0, r.y1)
}

fn print_round(r: &RoundReport) {
    let s = &r.stump;
    let side = match s.polarity {
        crate::vision::Polarity::AtLeast => ">=",
        crate::vision::Polarity::Below => "<",
    };
    let validation = r.validation_error.map(|v| format!("  validation error {v:.6}")).unwrap_or_default();
    println!(
        "round {:>3}: marker if {} {side} {:<9.3} alpha {:.4}  weighted error {:.6}  training error {:.6}{validation}",
        r.round, s.dim, s.threshold, s.alpha, r.weighted_error, r.training_error
    );
}
