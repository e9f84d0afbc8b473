//! Discrete AdaBoost over decision stumps (paper 7.1, 7.2): the trainer of
//! phase A.
//!
//! Each round picks the stump `±h_{d,j}` (eq. 10) of least weighted error
//! over every selected dimension, every threshold (midpoints between
//! consecutive distinct values of the training samples) and both
//! polarities: the paper's greedy choice. Each dimension is sorted once;
//! a round is then one cumulative-weight scan per dimension, `O(dims · N)`.
//! Samples are weighted by their pixel count `m` (eqs. 2-3), and the
//! reported errors are pixel-weighted too.
//!
//! Round `t` sets `α_t = ½ ln((1 − ε_t) / ε_t)` with ε clamped to at least
//! [`MIN_WEIGHTED_ERROR`], and reweights samples to `w_i ∝ m_i e^{−y_i f(x_i)}`.
//! Training stops early when
//! * a stump is perfect (it misclassifies no training pixel): reweighting by
//!   it would leave the weights unchanged and pick it forever. Since every
//!   weight is positive, a perfect stump has zero error under any weights, so
//!   it is always found in round 1 and becomes the whole model, with
//!   `α = α_max` (ε clamped), and zero training error;
//! * the best stump is no better than chance (ε ≥ ½).

use super::adaboost::{Model, Polarity, Stump, TrainingSummary};
use super::features::{ColorSpaces, FeatureSet, features_in};
use super::samples::{Label, Sample, class_totals};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// Default number of boosting rounds (paper section 10: 20 weak hypotheses).
pub const DEFAULT_ROUNDS: usize = 20;
/// Default [`TrainOptions::color_prior`]. Measured (accuracy report): on the
/// synthetic suite 0.3 took frames with a false positive from 21% to 14%
/// and with a false negative from 10.7% to 9.8%; on real stills it cut
/// false-positive frames by 4-5 points at about the same misses.
pub const DEFAULT_COLOR_PRIOR: f64 = 0.3;
/// Default [`TrainOptions::target_recall`]: at most 2% of the labelled
/// marker pixels (the most background-like, mostly blurred edges) may fall
/// below the threshold.
pub const DEFAULT_TARGET_RECALL: f64 = 0.98;
/// Cap on the number of rounds.
pub const MAX_ROUNDS: usize = 1000;
/// Cap on distinct training samples (every 24-bit color, once per label).
pub const MAX_SAMPLES: usize = 2 << 24;
/// ε is clamped to at least this when computing α (α ≤ 6.9).
pub const MIN_WEIGHTED_ERROR: f64 = 1e-6;
/// A stump whose weighted error is below this is perfect.
const PERFECT_ERROR: f64 = 1e-12;

/// How to train.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainOptions {
    /// Boosting rounds `n` (at most; training can stop early). Default 20.
    pub rounds: usize,
    /// Dimensions the stumps may use. Default all nine.
    pub features: FeatureSet,
    /// Fraction of each class's distinct colors held out for validation,
    /// in `[0, 1)`. Default 0 (no validation).
    pub validation_fraction: f64,
    /// Seed of the validation split.
    pub seed: u64,
    /// σ_l the samples were blurred with, pixels at 640x480; recorded in the
    /// model so detection blurs the same way (7.2). Default 3.7.
    pub blur_sigma_px: f32,
    /// Class-balanced start: each class begins with half of the total
    /// weight, whatever its pixel count (paper section 7 trains on balanced
    /// sets). Label masks hold hundreds of background pixels per marker
    /// pixel; weighted by pixel count alone, "everything is background" is
    /// already 99.8% right and the rounds never learn the marker. Default
    /// true; false weights samples by their pixel count only (eqs. 2-3).
    pub balance_classes: bool,
    /// Share of the background class's starting weight given to a uniform
    /// color prior: one background sample at every point of a
    /// [`PRIOR_GRID_STEP`] grid over the RGB cube. An extension beyond the
    /// paper. The labelled background is a few photos' worth of colors;
    /// colors no label mentions are otherwise decided by where the stumps
    /// happened to put their thresholds, and axis-aligned thresholds fit to
    /// a yellow hat also take in green foliage, beige walls and orange pipes.
    /// The prior says "a color nobody labelled is background unless it is
    /// close to labelled marker colors". In `[0, 1)`; 0 turns it off.
    pub color_prior: f64,
    /// The operating point, an extension beyond the paper: after boosting,
    /// `f` is shifted by a constant (the model's bias) so that exactly this
    /// share of the training split's marker pixels has `f ≥ 0`. Balanced
    /// weights rank colors well but put the sign of `f` where the two
    /// classes weigh the same, which is far into the background's colors
    /// when the background has hundreds of times the marker's pixels; the
    /// shift puts it where the labels say the marker ends. `None` keeps the
    /// sign of the sum (eq. 6).
    pub target_recall: Option<f64>,
}

/// Spacing of the uniform color prior's grid over each RGB channel.
pub const PRIOR_GRID_STEP: usize = 8;

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            rounds: DEFAULT_ROUNDS,
            features: FeatureSet::All,
            validation_fraction: 0.0,
            seed: 0,
            blur_sigma_px: crate::params::DetectorParams::default().blur_sigma_px,
            balance_classes: true,
            color_prior: DEFAULT_COLOR_PRIOR,
            target_recall: Some(DEFAULT_TARGET_RECALL),
        }
    }
}

/// What one round chose and how well the classifier does after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundReport {
    /// 1-based.
    pub round: usize,
    pub stump: Stump,
    /// ε_t: the stump's error under the round's sample weights.
    pub weighted_error: f64,
    /// Pixel-weighted error of the ensemble so far on the training split.
    pub training_error: f64,
    /// Same on the validation split, when there is one.
    pub validation_error: Option<f64>,
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    RoundsDone,
    PerfectStump,
    NoBetterThanChance,
}

impl StopReason {
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::RoundsDone => "ran all rounds",
            StopReason::PerfectStump => "stopped early: a stump separates the training samples perfectly",
            StopReason::NoBetterThanChance => "stopped early: no stump is better than chance on the reweighted samples",
        }
    }
}

/// The whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    pub rounds: Vec<RoundReport>,
    pub stop: StopReason,
    /// Distinct colors in the training and validation splits.
    pub training_colors: usize,
    pub validation_colors: usize,
}

/// Why no model could be trained.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    #[error("no {} samples", .0.name())]
    MissingClass(Label),
    #[error("rounds must be in 1..={MAX_ROUNDS}, got {0}")]
    BadRounds(usize),
    #[error("validation fraction must be in [0, 1), got {0}")]
    BadValidationFraction(f64),
    #[error("color prior must be in [0, 1), got {0}")]
    BadColorPrior(f64),
    #[error("target recall must be in (0, 1], got {0}")]
    BadTargetRecall(f64),
    #[error("{0} distinct samples, over the limit of {MAX_SAMPLES}")]
    TooManySamples(usize),
    #[error("no {} stump separates marker from background at all (do both sets hold the same colors?)", .0.name())]
    Inseparable(FeatureSet),
    #[error(transparent)]
    InvalidModel(#[from] InvalidModel),
}

/// The trained parts did not form a valid model (a bug or a bad option).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid model: {0}")]
pub struct InvalidModel(String);

/// Samples as the trainer sees them.
struct Split {
    x: Vec<[f32; 9]>,
    /// +1 marker, −1 background.
    y: Vec<f64>,
    /// Pixel counts `m_i` (0 for the color prior's samples): what errors are measured in.
    m: Vec<f64>,
    /// Starting weights (the class balance and the prior applied to `m`).
    w0: Vec<f64>,
    /// f(x_i) so far.
    f: Vec<f64>,
}

impl Split {
    fn new(samples: &[&Sample], spaces: ColorSpaces) -> Self {
        let m: Vec<f64> = samples.iter().map(|s| s.count as f64).collect();
        Self {
            x: samples.iter().map(|s| features_in(s.rgb[0], s.rgb[1], s.rgb[2], spaces)).collect(),
            y: samples.iter().map(|s| if s.label == Label::Marker { 1.0 } else { -1.0 }).collect(),
            w0: m.clone(),
            m,
            f: vec![0.0; samples.len()],
        }
    }

    /// Rescales the starting weights: each class to half of the total when
    /// `balance`, and `prior` of the background's share to a uniform grid of
    /// background colors (samples with `m = 0`, so they never count as
    /// errors).
    fn weigh(&mut self, balance: bool, prior: f64, spaces: ColorSpaces) {
        let (pos, neg) = self.class_sums(&self.w0);
        let total = pos + neg;
        let (pos_share, neg_share) = if balance { (0.5, 0.5) } else { (pos / total, neg / total) };
        let (scale_pos, scale_neg) = (pos_share / pos, neg_share * (1.0 - prior) / neg);
        for (w, y) in self.w0.iter_mut().zip(&self.y) {
            *w *= if *y > 0.0 { scale_pos } else { scale_neg };
        }
        if prior > 0.0 {
            let grid: Vec<u8> =
                (0..256).step_by(PRIOR_GRID_STEP).map(|v| (v + PRIOR_GRID_STEP / 2).min(255) as u8).collect();
            let n = grid.len().pow(3);
            let each = neg_share * prior / n as f64;
            for &r in &grid {
                for &g in &grid {
                    for &b in &grid {
                        self.x.push(features_in(r, g, b, spaces));
                        self.y.push(-1.0);
                        self.m.push(0.0);
                        self.w0.push(each);
                        self.f.push(0.0);
                    }
                }
            }
        }
    }

    /// `(marker, background)` sums of a per-sample quantity.
    fn class_sums(&self, v: &[f64]) -> (f64, f64) {
        self.y.iter().zip(v).fold((0.0, 0.0), |(p, n), (y, v)| if *y > 0.0 { (p + v, n) } else { (p, n + v) })
    }

    fn add(&mut self, stump: &Stump) {
        for (f, x) in self.f.iter_mut().zip(&self.x) {
            *f += stump.alpha as f64 * stump.vote(x) as f64;
        }
    }

    /// Pixel-weighted error of `sign(f)`, with `f >= 0` meaning marker (η ≥ ½).
    fn error(&self) -> f64 {
        let total: f64 = self.m.iter().sum();
        let wrong: f64 = self
            .f
            .iter()
            .zip(&self.y)
            .zip(&self.m)
            .filter(|((f, y), _)| (**f >= 0.0) != (**y > 0.0))
            .fold(0.0, |acc, (_, m)| acc + m); // not `sum()`: an empty f64 sum is -0.0
        if total > 0.0 { wrong / total } else { 0.0 }
    }

    /// `w_i ∝ w0_i e^{−y_i f_i}`, shifted by the largest exponent so it cannot overflow.
    fn weights(&self, w: &mut Vec<f64>) {
        let shift = self.f.iter().zip(&self.y).map(|(f, y)| -y * f).fold(f64::NEG_INFINITY, f64::max);
        w.clear();
        w.extend(self.f.iter().zip(&self.y).zip(&self.w0).map(|((f, y), m)| m * (-y * f - shift).exp()));
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|v| *v /= total);
    }
}

/// Trains a model on `samples`, calling `on_round` after every round.
pub fn train(
    samples: &[Sample],
    options: &TrainOptions,
    mut on_round: impl FnMut(&RoundReport),
) -> Result<(Model, TrainReport), TrainError> {
    if !(1..=MAX_ROUNDS).contains(&options.rounds) {
        return Err(TrainError::BadRounds(options.rounds));
    }
    if !(0.0..1.0).contains(&options.validation_fraction) {
        return Err(TrainError::BadValidationFraction(options.validation_fraction));
    }
    if !(0.0..1.0).contains(&options.color_prior) {
        return Err(TrainError::BadColorPrior(options.color_prior));
    }
    if let Some(r) = options.target_recall.filter(|r| !(*r > 0.0 && *r <= 1.0)) {
        return Err(TrainError::BadTargetRecall(r));
    }
    if samples.len() > MAX_SAMPLES {
        return Err(TrainError::TooManySamples(samples.len()));
    }
    let (marker_px, background_px) = class_totals(samples);
    if marker_px == 0 {
        return Err(TrainError::MissingClass(Label::Marker));
    }
    if background_px == 0 {
        return Err(TrainError::MissingClass(Label::Background));
    }
    let (train_set, valid_set) = split(samples, options.validation_fraction, options.seed);
    let spaces = ColorSpaces::for_dims(options.features.dims().iter().copied());
    let mut train = Split::new(&train_set, spaces);
    train.weigh(options.balance_classes, options.color_prior, spaces);
    let mut valid = (!valid_set.is_empty()).then(|| Split::new(&valid_set, spaces));

    let dims = options.features.dims();
    let order: Vec<Vec<u32>> = dims
        .iter()
        .map(|d| {
            let mut idx: Vec<u32> = (0..train.x.len() as u32).collect();
            idx.sort_by(|&a, &b| train.x[a as usize][d.index()].total_cmp(&train.x[b as usize][d.index()]));
            idx
        })
        .collect();

    let mut stumps: Vec<Stump> = Vec::new();
    let mut reports = Vec::new();
    let mut weights = Vec::new();
    let mut stop = StopReason::RoundsDone;
    for round in 1..=options.rounds {
        train.weights(&mut weights);
        let Some(best) = best_stump(&train, &weights, dims, &order) else {
            return Err(TrainError::Inseparable(options.features));
        };
        let epsilon = best.error.max(0.0);
        if epsilon >= 0.5 {
            if stumps.is_empty() {
                return Err(TrainError::Inseparable(options.features));
            }
            stop = StopReason::NoBetterThanChance;
            break;
        }
        let eps = epsilon.max(MIN_WEIGHTED_ERROR);
        let alpha = 0.5 * ((1.0 - eps) / eps).ln();
        let stump = Stump { dim: best.dim, threshold: best.threshold, polarity: best.polarity, alpha: alpha as f32 };
        // Tiny weights can make ε ≈ 0 while a pixel is still misclassified.
        let perfect = epsilon < PERFECT_ERROR && train.x.iter().zip(&train.y).all(|(x, y)| stump.vote(x) as f64 == *y);
        train.add(&stump);
        if let Some(v) = valid.as_mut() {
            v.add(&stump);
        }
        stumps.push(stump);
        let report = RoundReport {
            round,
            stump,
            weighted_error: epsilon,
            training_error: train.error(),
            validation_error: valid.as_ref().map(Split::error),
        };
        on_round(&report);
        reports.push(report);
        if perfect {
            stop = StopReason::PerfectStump;
            break;
        }
    }

    let bias = match options.target_recall {
        Some(target) => operating_point(&train, target),
        None => 0.0,
    };
    if bias != 0.0 {
        train.f.iter_mut().for_each(|f| *f -= bias as f64);
        if let Some(v) = valid.as_mut() {
            v.f.iter_mut().for_each(|f| *f -= bias as f64);
        }
    }
    let (train_marker_px, train_background_px) = class_totals_of(&train_set);
    let summary = TrainingSummary {
        rounds: reports.len(),
        training_colors: train_set.len(),
        marker_pixels: train_marker_px,
        background_pixels: train_background_px,
        training_error: train.error(),
        validation_error: valid.as_ref().map(Split::error),
        stopped: stop.describe().into(),
        figures: None,
    };
    let model = Model::new(options.features, options.blur_sigma_px, stumps, summary)
        .and_then(|m| m.with_bias(bias))
        .map_err(InvalidModel)?;
    let report =
        TrainReport { rounds: reports, stop, training_colors: train_set.len(), validation_colors: valid_set.len() };
    Ok((model, report))
}

/// The bias that leaves `target` of the marker pixels at `f − bias ≥ 0`:
/// the `1 − target` quantile `f_q` of `f` over marker pixels
/// (pixel-weighted). `f` takes few distinct values (sums of stump votes),
/// so the threshold goes halfway between `f_q` and the next lower value
/// of any training sample, as a stump's threshold goes between samples:
/// the colors at `f_q` keep a margin instead of sitting at η = ½.
fn operating_point(s: &Split, target: f64) -> f32 {
    let mut marker: Vec<(f64, f64)> =
        s.f.iter()
            .zip(&s.y)
            .zip(&s.m)
            .filter(|((_, y), m)| **y > 0.0 && **m > 0.0)
            .map(|((f, _), m)| (*f, *m))
            .collect();
    marker.sort_by(|a, b| b.0.total_cmp(&a.0));
    let total: f64 = marker.iter().map(|m| m.1).sum();
    let mut kept = 0.0;
    let mut f_q = marker.last().map_or(0.0, |m| m.0);
    for (f, m) in &marker {
        kept += m;
        if kept >= target * total {
            f_q = *f;
            break;
        }
    }
    let below = s.f.iter().copied().filter(|f| *f < f_q).fold(f64::NEG_INFINITY, f64::max);
    let threshold = if below.is_finite() { 0.5 * (f_q + below) } else { f_q - 1.0 };
    threshold as f32
}

fn class_totals_of(samples: &[&Sample]) -> (u64, u64) {
    class_totals(&samples.iter().map(|s| **s).collect::<Vec<_>>())
}

/// Holds out `fraction` of each class's distinct colors (seeded shuffle),
/// always leaving at least one color of each class for training.
fn split(samples: &[Sample], fraction: f64, seed: u64) -> (Vec<&Sample>, Vec<&Sample>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut train, mut valid) = (Vec::new(), Vec::new());
    for label in [Label::Marker, Label::Background] {
        let mut class: Vec<&Sample> = samples.iter().filter(|s| s.label == label).collect();
        let held = ((class.len() as f64 * fraction).round() as usize).min(class.len().saturating_sub(1));
        if held > 0 {
            class.shuffle(&mut rng);
        }
        valid.extend_from_slice(&class[..held]);
        train.extend_from_slice(&class[held..]);
    }
    (train, valid)
}

struct Best {
    error: f64,
    dim: super::features::Dim,
    threshold: f32,
    polarity: Polarity,
}

/// The stump of least weighted error; `None` when every dimension is constant.
fn best_stump(s: &Split, w: &[f64], dims: &[super::features::Dim], order: &[Vec<u32>]) -> Option<Best> {
    let (w_pos, w_neg) =
        s.y.iter().zip(w).fold((0.0, 0.0), |(p, n), (y, w)| if *y > 0.0 { (p + w, n) } else { (p, n + w) });
    let total = w_pos + w_neg;
    let mut best: Option<Best> = None;
    for (dim, idx) in dims.iter().zip(order) {
        let d = dim.index();
        let (mut pos_below, mut neg_below) = (0.0, 0.0);
        for pair in idx.windows(2) {
            let (i, next) = (pair[0] as usize, pair[1] as usize);
            if s.y[i] > 0.0 {
                pos_below += w[i];
            } else {
                neg_below += w[i];
            }
            let (lo, hi) = (s.x[i][d], s.x[next][d]);
            if hi <= lo {
                continue; // no threshold between equal values
            }
            // Samples below the threshold vote −1 for `AtLeast`, +1 for `Below`.
            let at_least = pos_below + (w_neg - neg_below);
            let below = neg_below + (w_pos - pos_below);
            let (error, polarity) =
                if below < at_least { (below, Polarity::Below) } else { (at_least, Polarity::AtLeast) };
            let error = error / total;
            if best.as_ref().is_none_or(|b| error < b.error) {
                best = Some(Best { error, dim: *dim, threshold: midpoint(lo, hi), polarity });
            }
        }
    }
    best
}

/// A threshold `j` with `lo < j <= hi`.
fn midpoint(lo: f32, hi: f32) -> f32 {
    let mid = lo + (hi - lo) * 0.5;
    if mid > lo { mid.min(hi) } else { hi }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::features::Dim;
    use rand::{Rng, SeedableRng};

    /// Boosting as the paper describes it (balanced start aside): no color
    /// prior, no operating point.
    fn plain() -> TrainOptions {
        TrainOptions { color_prior: 0.0, target_recall: None, ..TrainOptions::default() }
    }

    #[test]
    fn the_operating_point_keeps_the_target_share_of_marker_pixels() {
        let samples = super::super::samples::aggregate(noisy_samples(2000, 5));
        for target in [0.9, 0.99] {
            let opts = TrainOptions { target_recall: Some(target), ..plain() };
            let (model, _) = train(&samples, &opts, |_| {}).unwrap();
            let (kept, total) = samples
                .iter()
                .filter(|s| s.label == Label::Marker)
                .fold((0, 0), |(k, t), s| (k + if model.f(s.rgb) >= 0.0 { s.count } else { 0 }, t + s.count));
            let recall = kept as f64 / total as f64;
            assert!(recall >= target && recall < target + 0.03, "target {target}: recall {recall}");
            // The threshold sits halfway between adjacent plateaus of f, not
            // on the kept colors: the nearest colors on either side are the
            // same distance from it (plateaus can be close; sums of votes).
            let fs: Vec<f32> = samples.iter().map(|s| model.f(s.rgb)).collect();
            let above = fs.iter().copied().filter(|f| *f >= 0.0).fold(f32::INFINITY, f32::min);
            let below = fs.iter().copied().filter(|f| *f < 0.0).fold(f32::NEG_INFINITY, f32::max);
            assert!(above > 0.0, "a kept color sits on the threshold");
            assert!((above + below).abs() < 1e-5 * above.max(1.0), "threshold not halfway: {below} .. {above}");
            assert!(model.bias() != 0.0);
            let back = Model::from_json(&model.to_json(), "m.json").unwrap();
            assert_eq!(back.f([230, 200, 40]), model.f([230, 200, 40]), "the bias is stored");
        }
        let bad = TrainOptions { target_recall: Some(0.0), ..plain() };
        assert_eq!(train(&samples, &bad, |_| {}).unwrap_err(), TrainError::BadTargetRecall(0.0));
    }

    #[test]
    fn the_color_prior_makes_unlabelled_colors_background() {
        // Yellow marker against dark blue background: nothing says what magenta is.
        let samples = vec![
            s([230, 200, 30], 50, Label::Marker),
            s([220, 190, 50], 50, Label::Marker),
            s([20, 30, 120], 100, Label::Background),
            s([40, 40, 90], 100, Label::Background),
        ];
        let magenta = [250, 40, 220];
        let (without, _) = train(&samples, &plain(), |_| {}).unwrap();
        assert!(without.f(magenta) >= 0.0, "the perfect stump R >= 130 takes in magenta: {:?}", without.stumps());
        let with_prior = TrainOptions { color_prior: 0.3, rounds: 40, ..plain() };
        let (with, _) = train(&samples, &with_prior, |_| {}).unwrap();
        assert!(with.f(magenta) < 0.0, "{:?}", with.stumps());
        assert!(with.f([230, 200, 30]) >= 0.0 && with.f([20, 30, 120]) < 0.0);
        let bad = TrainOptions { color_prior: 1.0, ..plain() };
        assert_eq!(train(&samples, &bad, |_| {}).unwrap_err(), TrainError::BadColorPrior(1.0));
    }

    fn s(rgb: [u8; 3], count: u64, label: Label) -> Sample {
        Sample { rgb, count, label }
    }

    /// Brute force: every dim, every midpoint, both polarities, first minimum.
    fn brute_best(samples: &[Sample], w: &[f64], dims: &[Dim]) -> f64 {
        let x: Vec<[f32; 9]> =
            samples.iter().map(|s| super::super::features::features9(s.rgb[0], s.rgb[1], s.rgb[2])).collect();
        let mut best = f64::INFINITY;
        for d in dims {
            let mut vals: Vec<f32> = x.iter().map(|v| v[d.index()]).collect();
            vals.sort_by(f32::total_cmp);
            vals.dedup();
            for pair in vals.windows(2) {
                let j = midpoint(pair[0], pair[1]);
                for pol in [Polarity::AtLeast, Polarity::Below] {
                    let st = Stump { dim: *d, threshold: j, polarity: pol, alpha: 1.0 };
                    let err: f64 = samples
                        .iter()
                        .zip(&x)
                        .zip(w)
                        .filter(|((s, x), _)| (st.vote(x) > 0.0) != (s.label == Label::Marker))
                        .map(|(_, w)| w)
                        .sum();
                    best = best.min(err);
                }
            }
        }
        best
    }

    fn noisy_samples(n: usize, seed: u64) -> Vec<Sample> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let rgb: [u8; 3] = rng.random();
                // Yellowish is marker (about 16% of colors), with 3% label noise.
                let yellow = rgb[0] > 120 && rgb[1] > 100 && rgb[2] < 130;
                let flip = rng.random_bool(0.03);
                let label = if yellow != flip { Label::Marker } else { Label::Background };
                s(rgb, rng.random_range(1..5), label)
            })
            .collect()
    }

    #[test]
    fn first_stump_is_the_brute_force_minimum() {
        let samples = super::super::samples::aggregate(noisy_samples(300, 1));
        // Class-balanced starting weights: each class sums to one half.
        let (pos, neg) = class_totals(&samples);
        let w: Vec<f64> = samples
            .iter()
            .map(|s| s.count as f64 / if s.label == Label::Marker { 2.0 * pos as f64 } else { 2.0 * neg as f64 })
            .collect();
        let opts = TrainOptions { rounds: 1, ..plain() };
        let (_, report) = train(&samples, &opts, |_| {}).unwrap();
        let want = brute_best(&samples, &w, &Dim::ALL);
        assert!((report.rounds[0].weighted_error - want).abs() < 1e-9, "{} vs {want}", report.rounds[0].weighted_error);
    }

    #[test]
    fn boosting_reduces_training_error_on_a_box_shaped_class() {
        let samples = super::super::samples::aggregate(noisy_samples(1000, 2));
        // Pixel-weighted (eqs. 2-3), so the training error is what boosting minimizes.
        let opts = TrainOptions { rounds: 20, features: FeatureSet::Rgb, balance_classes: false, ..plain() };
        let mut seen = 0;
        let (model, report) = train(&samples, &opts, |r| {
            seen += 1;
            assert_eq!(r.round, seen);
        })
        .unwrap();
        assert_eq!(report.stop, StopReason::RoundsDone);
        assert_eq!(model.stumps().len(), 20);
        assert!(model.stumps().iter().all(|s| FeatureSet::Rgb.contains(s.dim)));
        let first = report.rounds[0].training_error;
        let last = report.rounds[19].training_error;
        // Three stumps and a bias make the box; label noise is 3%.
        assert!(last < first && last < 0.07, "training error {first} -> {last}");
        assert!(model.eta([230, 200, 40]) > 0.5 && model.eta([40, 60, 200]) < 0.5);
        assert_eq!(model.training().rounds, 20);
    }

    #[test]
    fn validation_split_is_seeded_and_reported() {
        let samples = super::super::samples::aggregate(noisy_samples(1000, 3));
        let opts = TrainOptions { rounds: 5, validation_fraction: 0.25, seed: 9, ..plain() };
        let (m1, r1) = train(&samples, &opts, |_| {}).unwrap();
        let (m2, r2) = train(&samples, &opts, |_| {}).unwrap();
        assert_eq!(m1, m2);
        assert_eq!(r1, r2);
        assert!(r1.validation_colors > 200 && r1.validation_colors < 300, "{}", r1.validation_colors);
        assert_eq!(r1.training_colors + r1.validation_colors, samples.len());
        let v = r1.rounds.last().unwrap().validation_error.unwrap();
        assert!(v > 0.0 && v < 0.3, "validation error {v}");
        let (_, r3) = train(&samples, &TrainOptions { seed: 10, ..opts }, |_| {}).unwrap();
        assert_ne!(r1.rounds, r3.rounds, "another seed must give another split");
    }

    #[test]
    fn perfect_stump_stops_early_with_zero_error() {
        let samples = vec![
            s([250, 10, 10], 5, Label::Marker),
            s([240, 30, 20], 1, Label::Marker),
            s([10, 10, 250], 7, Label::Background),
            s([30, 90, 100], 2, Label::Background),
        ];
        let (model, report) = train(&samples, &plain(), |_| {}).unwrap();
        assert_eq!(report.stop, StopReason::PerfectStump);
        assert_eq!(report.rounds.len(), 1);
        assert!(report.rounds[0].training_error == 0.0 && report.rounds[0].training_error.is_sign_positive());
        let st = model.stumps()[0];
        assert_eq!((st.dim, st.polarity), (Dim::Red, Polarity::AtLeast));
        assert!(st.threshold > 30.0 && st.threshold <= 240.0);
        assert!(st.alpha.is_finite() && st.alpha > 6.0);
        assert!(model.eta([250, 10, 10]) > 0.99);
    }

    #[test]
    fn one_mistake_is_not_perfect() {
        let samples = vec![
            s([250, 10, 10], 5, Label::Marker),
            s([240, 30, 20], 1, Label::Marker),
            s([10, 10, 250], 7, Label::Background),
            s([245, 20, 15], 1, Label::Background), // red, but background
        ];
        let (_, report) = train(&samples, &plain(), |_| {}).unwrap();
        assert_ne!(report.stop, StopReason::PerfectStump);
        assert!(report.rounds.len() > 1);
        assert!(report.rounds[0].weighted_error > 0.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let only_marker = vec![s([1, 2, 3], 1, Label::Marker)];
        assert_eq!(train(&only_marker, &plain(), |_| {}).unwrap_err(), TrainError::MissingClass(Label::Background));
        assert_eq!(TrainError::MissingClass(Label::Marker).to_string(), "no marker samples");
        let same = vec![s([1, 2, 3], 1, Label::Marker), s([1, 2, 3], 1, Label::Background)];
        assert!(matches!(train(&same, &plain(), |_| {}), Err(TrainError::Inseparable(_))));
        let ok = vec![s([1, 2, 3], 1, Label::Marker), s([9, 2, 3], 1, Label::Background)];
        let bad_rounds = TrainOptions { rounds: 0, ..plain() };
        assert_eq!(train(&ok, &bad_rounds, |_| {}).unwrap_err(), TrainError::BadRounds(0));
        let bad_val = TrainOptions { validation_fraction: 1.0, ..plain() };
        assert!(matches!(train(&ok, &bad_val, |_| {}), Err(TrainError::BadValidationFraction(_))));
        // A one-color class stays in training even with a large validation fraction.
        let val = TrainOptions { validation_fraction: 0.9, ..plain() };
        let (_, r) = train(&ok, &val, |_| {}).unwrap();
        assert_eq!(r.validation_colors, 0);
    }
}
