//! The algorithm's parameters, with the paper's section 10 values as defaults.
//!
//! The paper calibrated its parameters on 640x480 frames. Lengths (blur
//! sigma, box size noise, speeds) and pixel counts (ζ₁) only mean the same
//! thing at another resolution if they scale with it, so every value here is
//! stated *at the reference resolution* [`REFERENCE_WIDTH`] x
//! [`REFERENCE_HEIGHT`] and [`Params::scaled_to`] converts it for a frame:
//!
//! * the linear factor is `k = sqrt(W * H / (640 * 480))`, the geometric mean
//!   of the width and height ratios, so a 1280x720 frame has `k = 1.73` and a
//!   320x240 frame `k = 0.5`;
//! * lengths in pixels (and speeds in pixels per second) are multiplied by `k`;
//! * pixel counts (ζ₁) are multiplied by `k²`;
//! * ratios, probabilities, angles and counts of particles do not change.
//!
//! Times are in seconds of real time between frames (the paper's `t_i`,
//! section 6.3.1), so a frame rate change or a dropped frame is handled by the
//! `sqrt(t_i)` scaling of eq. 13. Noise terms of eq. 13 therefore have units
//! of "pixels per square root of a second".

use crate::vision::MarkerSizes;
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;

/// Width of the frames the paper's parameters were calibrated on (section 10).
pub const REFERENCE_WIDTH: u32 = 640;
/// Height of the frames the paper's parameters were calibrated on (section 10).
pub const REFERENCE_HEIGHT: u32 = 480;

/// Cap on [`TrackerParams::hold_ms`]: a held box is a guess about where a
/// face still is, and after ten seconds it is no longer one.
pub const MAX_HOLD_MS: u32 = 10_000;

/// `detector.blur_sigma_px`, pixels at 640x480.
pub const BLUR_SIGMA_PX_RANGE: RangeInclusive<f32> = 0.0..=50.0;
/// `detector.min_marker_pixels` (ζ₁), pixels at 640x480: up to the whole frame.
pub const MIN_MARKER_PIXELS_RANGE: RangeInclusive<f32> = 1.0..=307_200.0;
/// `detector.min_aspect` and `max_aspect` (ζ₂, ζ₃).
pub const ASPECT_RANGE: RangeInclusive<f32> = 0.001..=1000.0;
/// Fractions and probabilities.
pub const UNIT_RANGE: RangeInclusive<f32> = 0.0..=1.0;
/// `tracker.particles` per filter.
pub const PARTICLES_RANGE: RangeInclusive<usize> = 1..=100_000;
/// `tracker.sigma_dx_px` and `sigma_dy_px`, pixels per sqrt(second) at 640x480.
pub const NOISE_PX_RANGE: RangeInclusive<f32> = 0.0..=10_000.0;
/// `tracker.mu_dx_px` and `mu_dy_px`, pixels per sqrt(second) at 640x480.
pub const BIAS_PX_RANGE: RangeInclusive<f32> = -10_000.0..=10_000.0;
/// `tracker.sigma_speed_px_per_s` and `max_speed_px_per_s` at 640x480.
pub const SPEED_PX_PER_S_RANGE: RangeInclusive<f32> = 0.0..=100_000.0;
/// `tracker.sigma_theta_rad`, radians per sqrt(second).
pub const SIGMA_THETA_RAD_RANGE: RangeInclusive<f32> = 0.0..=100.0;
/// `tracker.weight_exponent`.
pub const WEIGHT_EXPONENT_RANGE: RangeInclusive<f32> = 1.0..=32.0;

/// The paper's ζ₁ (section 10), pixels at 640x480.
pub const PAPER_MIN_MARKER_PIXELS: f32 = 300.0;
/// The paper's ζ₂ (section 10).
pub const PAPER_MIN_ASPECT: f32 = 1.0 / 5.0;
/// The paper's ζ₃ (section 10).
pub const PAPER_MAX_ASPECT: f32 = 5.0;

/// Phase B (static marker detector, sections 7.2 and 8) parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorParams {
    /// σ_l: standard deviation of the Gaussian blur applied before training
    /// and detection, pixels at 640x480. Default 3.7.
    pub blur_sigma_px: f32,
    /// A pixel is a marker pixel when η (the classifier's probability) is at
    /// least this. Default 0.5 (the sign of the AdaBoost sum, eq. 6).
    pub eta_threshold: f32,
    /// ζ₁: minimum number of pixels of a marker component, pixels at 640x480.
    /// Unset (the default): derived from the sizes of the markers labelled
    /// in the model's training images when the model records them (see
    /// [`DetectorParams::with_marker_sizes`]), else the paper's 300.
    pub min_marker_pixels: Option<f32>,
    /// ζ₂: minimum width/height ratio of a marker component (eq. 11).
    /// Unset: from the model's labelled markers, else the paper's 1/5.
    pub min_aspect: Option<f32>,
    /// ζ₃: maximum width/height ratio of a marker component (eq. 11).
    /// Unset: from the model's labelled markers, else the paper's 5.
    pub max_aspect: Option<f32>,
    /// An extension beyond the paper: the least fraction of its bounding box
    /// a marker component must fill. ζ₂ and ζ₃ reject long horizontal and
    /// vertical strips of marker color (8.1), but a *diagonal* strip has a
    /// squarish box; it fills a few percent of it, a hard hat's dome or a
    /// vest well over half. Default 0.2; 0 gives the paper's behaviour.
    pub min_fill: f32,
    /// An extension beyond the paper: a component touching the frame's edge
    /// needs only this fraction of ζ₁. The frame cuts off part of a marker
    /// that is leaving or entering it, so its visible pixels understate it,
    /// and its wearer's face is often still in view. Default 0.5; 1 gives
    /// the paper's behaviour.
    pub edge_min_pixels_fraction: f32,
    /// ζ₁ for components touching the frame's edge, before
    /// `edge_min_pixels_fraction`, pixels at 640x480. Not a configuration
    /// key: [`DetectorParams::with_marker_sizes`] sets it from the model's
    /// smallest labelled marker when it derives ζ₁ (see
    /// [`crate::vision::sizes`]); unset, the edge uses ζ₁.
    #[serde(skip)]
    pub edge_min_marker_pixels: Option<f32>,
    /// An extension beyond the paper: a component too tall for a marker
    /// (`Δx/Δy` below ζ₂) is often a marker merged with clothes of its
    /// color below it (a red hat over a red jacket, a vest over trousers),
    /// and ζ₂ alone drops it with the face beside it. Its top, cut to the
    /// aspect `√(ζ₂·ζ₃)`, is painted like a marker for that frame; it never
    /// starts a filter, so a pole of marker color costs one ellipse per
    /// frame, not a track. Default true; false gives the paper's behaviour.
    pub cover_merged_tops: bool,
    /// An extension beyond the paper: a component too wide for a marker
    /// (`Δx/Δy` above ζ₃) is often markers merged sideways with something
    /// of their color (two hats touching, a hat against a yellow ceiling or
    /// beam behind it), and ζ₃ alone drops it with every face under it.
    /// Its columns at least half as tall as its tallest are cut into runs,
    /// and each run that passes the marker tests on its own is painted like
    /// a marker for that frame, never tracked ([`crate::vision::detector`]).
    /// A strip of even thickness is one run as wide as the component, so it
    /// costs nothing. Default true; false gives the paper's behaviour.
    pub cover_merged_sides: bool,
    /// An extension beyond the paper: detection and tracking run on the
    /// frame shrunk by the largest whole factor up to this that keeps σ_l at
    /// least 1.5 px and ζ₁ at least 8 px at the smaller size (see
    /// [`crate::vision::working`]); boxes are mapped back rounded outwards.
    /// Default 8 (2 at 640x480, 3 or 4 at 1280x720, 5 or 6 at 1920x1080); 1 runs
    /// them at the frame's own size, as the paper does.
    pub max_downscale: u32,
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self {
            blur_sigma_px: 3.7,
            eta_threshold: 0.5,
            min_marker_pixels: None,
            min_aspect: None,
            max_aspect: None,
            min_fill: 0.2,
            edge_min_pixels_fraction: 0.5,
            edge_min_marker_pixels: None,
            cover_merged_tops: true,
            cover_merged_sides: true,
            max_downscale: 8,
        }
    }
}

/// Phase C (particle filter tracker, section 9.2) parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerParams {
    /// Particles per filter. Default 2000.
    pub particles: usize,
    /// σ_Δx: noise on the box width, pixels per sqrt(second) at 640x480. Default 25.
    pub sigma_dx_px: f32,
    /// σ_Δy: noise on the box height, pixels per sqrt(second) at 640x480. Default 25.
    pub sigma_dy_px: f32,
    /// μ_Δx: growth bias of the box width, pixels per sqrt(second) at 640x480.
    /// Default 12.5 (the bias that keeps two crossing faces covered, 10.1.2).
    pub mu_dx_px: f32,
    /// μ_Δy: growth bias of the box height, pixels per sqrt(second) at 640x480. Default 12.5.
    pub mu_dy_px: f32,
    /// σ_s: noise on the speed, pixels per second per sqrt(second) at 640x480. Default 100.
    pub sigma_speed_px_per_s: f32,
    /// σ_θ: noise on the heading, radians per sqrt(second). Default 3π/2.
    pub sigma_theta_rad: f32,
    /// s_max: maximum speed, pixels per second at 640x480. Default 300.
    pub max_speed_px_per_s: f32,
    /// γ₁: a detection whose IOM (eq. 19) with every filter is at most this
    /// starts a new filter. Default 0.2.
    pub birth_iom: f32,
    /// γ₂: a filter none of whose particles scores above this is deleted. Default 0.4.
    pub death_score: f32,
    /// γ₃: when two filters overlap by more than this IOM the newer is removed. Default 0.2.
    pub merge_iom: f32,
    /// Particle weight = observation score (eq. 18) to this power. 1 is the
    /// paper, which uses the score itself; but the score is flat near its
    /// optimum (a box off by a tenth of its width keeps ~85% of the best
    /// score), so resampling barely concentrates the cloud and the track
    /// drifts by several pixels per frame. Sharpening the weights keeps the
    /// score's optimum (and the γ₂ test, which uses the score) and makes the
    /// filter follow it. An extension beyond the paper. Default 16 (on
    /// synthetic sequences: mean error about a quarter of the paper's
    /// weights'; 8 is close, but sizes wander more).
    pub weight_exponent: f32,
    /// Privacy-first hold, an extension beyond the paper: after a filter is
    /// deleted, its last box stays in the output (flagged `held`) for this
    /// long, so a marker lost for a frame or two does not uncover a face.
    /// Milliseconds of real time; default 500; 0 gives the paper's behaviour.
    pub hold_ms: u32,
    /// An extension beyond the paper: a detection that no tracked box covers
    /// is output too, for that frame. When two markers touch, the detector
    /// sees one blob and no filter is born for it; without this its faces
    /// depend on the old filters growing over it. Default true; false gives
    /// the paper's behaviour.
    pub cover_detections: bool,
    /// An extension beyond the paper: two boxes split by a narrow gap (a
    /// marker cut in two by an occluder) are also output as their union, so
    /// the face behind the gap is covered. Default true; false gives the
    /// paper's behaviour.
    pub bridge_gaps: bool,
    /// An extension beyond the paper (Figs. 6-7): a filter's output box
    /// keeps the size its box had over this many milliseconds; a box that
    /// shrank (part of the marker hidden by an occluder, a person in front
    /// or the frame edge) is grown back on both sides (see
    /// [`crate::tracking::size_memory`]). Default 3000; 0 gives the paper's
    /// behaviour.
    pub size_memory_ms: u32,
}

impl DetectorParams {
    /// Section 8 exactly: no fill constraint, the same ζ₁ at the edges, and
    /// the section 10 values of ζ₁, ζ₂, ζ₃ whatever the model's labels say.
    pub fn paper() -> Self {
        Self {
            min_fill: 0.0,
            edge_min_pixels_fraction: 1.0,
            cover_merged_tops: false,
            cover_merged_sides: false,
            max_downscale: 1,
            min_marker_pixels: Some(PAPER_MIN_MARKER_PIXELS),
            min_aspect: Some(PAPER_MIN_ASPECT),
            max_aspect: Some(PAPER_MAX_ASPECT),
            ..Self::default()
        }
    }

    /// ζ₁, pixels at 640x480: the set value, else the paper's.
    pub fn zeta1_px(&self) -> f32 {
        self.min_marker_pixels.unwrap_or(PAPER_MIN_MARKER_PIXELS)
    }

    /// The least pixels of a component touching the frame's edge, at
    /// 640x480: `edge_min_pixels_fraction` of the edge's ζ₁ (never above ζ₁).
    pub fn edge_min_px(&self) -> f32 {
        let z1 = self.zeta1_px();
        self.edge_min_marker_pixels.map_or(z1, |e| e.min(z1)) * self.edge_min_pixels_fraction
    }
    /// ζ₂: the set value, else the paper's.
    pub fn zeta2(&self) -> f32 {
        self.min_aspect.unwrap_or(PAPER_MIN_ASPECT)
    }
    /// ζ₃: the set value, else the paper's.
    pub fn zeta3(&self) -> f32 {
        self.max_aspect.unwrap_or(PAPER_MAX_ASPECT)
    }

    /// These parameters with every unset ζ filled from the markers labelled
    /// in a model's training images ([`MarkerSizes::zeta`]); values set
    /// explicitly win, and without sizes nothing changes (the paper's values
    /// apply through [`Self::zeta1_px`] and friends).
    pub fn with_marker_sizes(mut self, sizes: Option<&MarkerSizes>) -> Self {
        if let Some(z) = sizes.and_then(MarkerSizes::zeta) {
            if self.min_marker_pixels.is_none() {
                self.min_marker_pixels = Some(z.min_marker_pixels);
                self.edge_min_marker_pixels = Some(z.edge_min_marker_pixels);
            }
            self.min_aspect = self.min_aspect.or(Some(z.min_aspect));
            self.max_aspect = self.max_aspect.or(Some(z.max_aspect));
        }
        self
    }

    /// ζ₁, ζ₂, ζ₃ as the detector will use them on a `width` x `height`
    /// frame, each with where it came from. `respectful params` and
    /// `check-config` print this.
    pub fn effective_zeta(&self, sizes: Option<&MarkerSizes>, width: u32, height: u32) -> [EffectiveValue; 3] {
        let derived = sizes.and_then(MarkerSizes::zeta);
        let pick = |set: Option<f32>, label: Option<f32>, paper: f32| match (set, label) {
            (Some(v), _) => (v, ValueSource::Config),
            (None, Some(v)) => (v, ValueSource::ModelLabels),
            (None, None) => (paper, ValueSource::Paper),
        };
        let k2 = linear_scale(width, height).powi(2);
        let (z1, s1) = pick(self.min_marker_pixels, derived.map(|z| z.min_marker_pixels), PAPER_MIN_MARKER_PIXELS);
        let (z2, s2) = pick(self.min_aspect, derived.map(|z| z.min_aspect), PAPER_MIN_ASPECT);
        let (z3, s3) = pick(self.max_aspect, derived.map(|z| z.max_aspect), PAPER_MAX_ASPECT);
        [
            EffectiveValue {
                name: "detector.min_marker_pixels", symbol: "ζ₁", value: z1 * k2, unit: "px", source: s1
            },
            EffectiveValue { name: "detector.min_aspect", symbol: "ζ₂", value: z2, unit: "", source: s2 },
            EffectiveValue { name: "detector.max_aspect", symbol: "ζ₃", value: z3, unit: "", source: s3 },
        ]
    }
}

/// The lines `respectful params` prints for ζ₁, ζ₂, ζ₃ on a `width` x
/// `height` frame: value and source (paper default, model labels, config),
/// e.g. `detector.min_marker_pixels (ζ₁) = 38.000 px  [model labels]`.
/// `params` are the configured detector parameters (unset ζ left `None`).
/// For `check-config` and anything else that shows a camera's settings.
pub fn effective_zeta_lines(
    params: &DetectorParams,
    model: Option<&crate::vision::Model>,
    width: u32,
    height: u32,
) -> Vec<String> {
    let sizes = model.and_then(crate::vision::Model::marker_sizes);
    let mut lines: Vec<String> =
        params.effective_zeta(sizes, width, height).iter().map(|v| format!("{v} at {width}x{height}")).collect();
    let resolved =
        Params { detector: params.with_marker_sizes(sizes), ..Params::default() }.scaled_to(width, height).detector;
    let from = if resolved.edge_min_marker_pixels.is_some_and(|e| e < resolved.zeta1_px()) {
        "of the smallest labelled marker's ζ₁"
    } else {
        "of ζ₁"
    };
    lines.push(format!(
        "a component touching the frame's edge needs {:.0} px at {width}x{height} \
         (detector.edge_min_pixels_fraction = {} {from})",
        resolved.edge_min_px(),
        params.edge_min_pixels_fraction
    ));
    if let Some(s) = sizes {
        lines.push(format!(
            "model labels: {} markers found, {:.3}%..{:.3}% of the frame area (zeta_1 follows {:.3}%), aspect {:.2}..{:.2}",
            s.markers,
            100.0 * s.min_area_fraction,
            100.0 * s.max_area_fraction,
            100.0 * s.zeta1_area_fraction(),
            s.min_aspect,
            s.max_aspect
        ));
    }
    lines
}

/// Where an effective parameter value came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueSource {
    /// The paper's section 10 value (nothing else said otherwise).
    Paper,
    /// Derived from the markers labelled in the model's training images.
    ModelLabels,
    /// Set in the configuration (or on the command line).
    Config,
}

impl ValueSource {
    pub fn describe(self) -> &'static str {
        match self {
            ValueSource::Paper => "paper default",
            ValueSource::ModelLabels => "model labels",
            ValueSource::Config => "config",
        }
    }
}

/// One parameter as it applies to a frame size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectiveValue {
    /// The config key.
    pub name: &'static str,
    /// The paper's symbol.
    pub symbol: &'static str,
    /// In the frame's pixels where `unit` is `px`.
    pub value: f32,
    pub unit: &'static str,
    pub source: ValueSource,
}

impl std::fmt::Display for EffectiveValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        write!(f, "{} ({}) = {:.3}{unit}  [{}]", self.name, self.symbol, self.value, self.source.describe())
    }
}

impl TrackerParams {
    /// Section 9.2 exactly: none of the extensions beyond the paper (weight
    /// exponent 1, no hold, no uncovered detections, no bridges). Used by the
    /// evaluation to compare against the paper; not a good default, see the
    /// fields' docs.
    pub fn paper() -> Self {
        Self {
            weight_exponent: 1.0,
            hold_ms: 0,
            cover_detections: false,
            bridge_gaps: false,
            size_memory_ms: 0,
            ..Self::default()
        }
    }
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            particles: 2000,
            sigma_dx_px: 25.0,
            sigma_dy_px: 25.0,
            mu_dx_px: 12.5,
            mu_dy_px: 12.5,
            sigma_speed_px_per_s: 100.0,
            sigma_theta_rad: 1.5 * std::f32::consts::PI,
            max_speed_px_per_s: 300.0,
            birth_iom: 0.2,
            death_score: 0.4,
            merge_iom: 0.2,
            weight_exponent: 16.0,
            hold_ms: 500,
            cover_detections: true,
            bridge_gaps: true,
            size_memory_ms: 3000,
        }
    }
}

/// All algorithm parameters, stated at 640x480 (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    pub detector: DetectorParams,
    pub tracker: TrackerParams,
}

/// The linear scale factor `k` between a `width` x `height` frame and the
/// 640x480 reference (see the module docs).
pub fn linear_scale(width: u32, height: u32) -> f32 {
    let ref_area = (REFERENCE_WIDTH as f64) * (REFERENCE_HEIGHT as f64);
    ((width as f64 * height as f64) / ref_area).sqrt() as f32
}

impl Params {
    /// The paper's phases B and C exactly ([`DetectorParams::paper`],
    /// [`TrackerParams::paper`]): every extension beyond the paper off.
    pub fn paper() -> Self {
        Self { detector: DetectorParams::paper(), tracker: TrackerParams::paper() }
    }

    /// The parameters in pixel units of a `width` x `height` frame: lengths
    /// multiplied by `k`, pixel counts by `k²` (see the module docs).
    pub fn scaled_to(&self, width: u32, height: u32) -> Params {
        let k = linear_scale(width, height);
        let d = self.detector;
        let t = self.tracker;
        Params {
            detector: DetectorParams {
                blur_sigma_px: d.blur_sigma_px * k,
                min_marker_pixels: Some(d.zeta1_px() * k * k),
                edge_min_marker_pixels: d.edge_min_marker_pixels.map(|e| e * k * k),
                min_aspect: Some(d.zeta2()),
                max_aspect: Some(d.zeta3()),
                ..d
            },
            tracker: TrackerParams {
                sigma_dx_px: t.sigma_dx_px * k,
                sigma_dy_px: t.sigma_dy_px * k,
                mu_dx_px: t.mu_dx_px * k,
                mu_dy_px: t.mu_dy_px * k,
                sigma_speed_px_per_s: t.sigma_speed_px_per_s * k,
                max_speed_px_per_s: t.max_speed_px_per_s * k,
                ..t
            },
        }
    }

    /// Checks that every value is finite and in its range; the error names
    /// the field. Config files, `--param` flags and model files all come
    /// through here, so an absurd value (`min_marker_pixels = inf` would turn
    /// detection off) never reaches the detector or the tracker.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let d = &self.detector;
        let t = &self.tracker;
        let finite = [
            ("detector.blur_sigma_px", d.blur_sigma_px),
            ("detector.eta_threshold", d.eta_threshold),
            ("detector.min_marker_pixels", d.zeta1_px()),
            ("detector.min_aspect", d.zeta2()),
            ("detector.max_aspect", d.zeta3()),
            ("detector.min_fill", d.min_fill),
            ("detector.edge_min_pixels_fraction", d.edge_min_pixels_fraction),
            ("tracker.sigma_dx_px", t.sigma_dx_px),
            ("tracker.sigma_dy_px", t.sigma_dy_px),
            ("tracker.mu_dx_px", t.mu_dx_px),
            ("tracker.mu_dy_px", t.mu_dy_px),
            ("tracker.sigma_speed_px_per_s", t.sigma_speed_px_per_s),
            ("tracker.sigma_theta_rad", t.sigma_theta_rad),
            ("tracker.max_speed_px_per_s", t.max_speed_px_per_s),
            ("tracker.birth_iom", t.birth_iom),
            ("tracker.death_score", t.death_score),
            ("tracker.merge_iom", t.merge_iom),
            ("tracker.weight_exponent", t.weight_exponent),
        ];
        for (field, v) in finite {
            if !v.is_finite() {
                return Err(ParamsError::new(field, format!("must be a finite number, got {v}")));
            }
        }
        let in_range = |field: &'static str, v: f32, range: &RangeInclusive<f32>| {
            if range.contains(&v) {
                Ok(())
            } else {
                Err(ParamsError::new(field, format!("must be in {}..={}, got {v}", range.start(), range.end())))
            }
        };
        in_range("detector.blur_sigma_px", d.blur_sigma_px, &BLUR_SIGMA_PX_RANGE)?;
        if !(d.eta_threshold > 0.0 && d.eta_threshold < 1.0) {
            return Err(ParamsError::new(
                "detector.eta_threshold",
                format!("must be in (0, 1), got {}", d.eta_threshold),
            ));
        }
        in_range("detector.min_marker_pixels", d.zeta1_px(), &MIN_MARKER_PIXELS_RANGE)?;
        in_range("detector.min_aspect", d.zeta2(), &ASPECT_RANGE)?;
        in_range("detector.max_aspect", d.zeta3(), &ASPECT_RANGE)?;
        if d.zeta2() > d.zeta3() {
            return Err(ParamsError::new("detector.min_aspect", "must be at most max_aspect"));
        }
        in_range("detector.min_fill", d.min_fill, &UNIT_RANGE)?;
        if !(d.edge_min_pixels_fraction > 0.0 && d.edge_min_pixels_fraction <= 1.0) {
            return Err(ParamsError::new(
                "detector.edge_min_pixels_fraction",
                format!("must be in (0, 1], got {}", d.edge_min_pixels_fraction),
            ));
        }
        if !(1..=crate::vision::working::MAX_DOWNSCALE).contains(&d.max_downscale) {
            return Err(ParamsError::new(
                "detector.max_downscale",
                format!("must be in 1..={}, got {}", crate::vision::working::MAX_DOWNSCALE, d.max_downscale),
            ));
        }
        if !PARTICLES_RANGE.contains(&t.particles) {
            return Err(ParamsError::new(
                "tracker.particles",
                format!("must be in {}..={}, got {}", PARTICLES_RANGE.start(), PARTICLES_RANGE.end(), t.particles),
            ));
        }
        in_range("tracker.sigma_dx_px", t.sigma_dx_px, &NOISE_PX_RANGE)?;
        in_range("tracker.sigma_dy_px", t.sigma_dy_px, &NOISE_PX_RANGE)?;
        in_range("tracker.mu_dx_px", t.mu_dx_px, &BIAS_PX_RANGE)?;
        in_range("tracker.mu_dy_px", t.mu_dy_px, &BIAS_PX_RANGE)?;
        in_range("tracker.sigma_speed_px_per_s", t.sigma_speed_px_per_s, &SPEED_PX_PER_S_RANGE)?;
        in_range("tracker.sigma_theta_rad", t.sigma_theta_rad, &SIGMA_THETA_RAD_RANGE)?;
        in_range("tracker.max_speed_px_per_s", t.max_speed_px_per_s, &SPEED_PX_PER_S_RANGE)?;
        in_range("tracker.birth_iom", t.birth_iom, &UNIT_RANGE)?;
        in_range("tracker.death_score", t.death_score, &UNIT_RANGE)?;
        in_range("tracker.merge_iom", t.merge_iom, &UNIT_RANGE)?;
        in_range("tracker.weight_exponent", t.weight_exponent, &WEIGHT_EXPONENT_RANGE)?;
        if t.hold_ms > MAX_HOLD_MS {
            return Err(ParamsError::new(
                "tracker.hold_ms",
                format!("must be at most {MAX_HOLD_MS}, got {}", t.hold_ms),
            ));
        }
        if t.size_memory_ms > MAX_HOLD_MS {
            return Err(ParamsError::new(
                "tracker.size_memory_ms",
                format!("must be at most {MAX_HOLD_MS}, got {}", t.size_memory_ms),
            ));
        }
        Ok(())
    }
}

/// A parameter out of its range: which field (`detector.min_fill`), and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} {reason}")]
pub struct ParamsError {
    /// Dotted name as in the config file, e.g. `tracker.particles`.
    pub field: &'static str,
    pub reason: String,
}

impl ParamsError {
    fn new(field: &'static str, reason: impl Into<String>) -> Self {
        Self { field, reason: reason.into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_section_10_values() {
        let p = Params::default();
        assert_eq!(p.detector.blur_sigma_px, 3.7);
        assert_eq!(p.detector.zeta1_px(), 300.0);
        assert_eq!(p.detector.zeta2(), 0.2);
        assert_eq!(p.detector.zeta3(), 5.0);
        assert_eq!(p.detector.min_marker_pixels, None, "unset: from the model's labels if it has them");
        assert_eq!(p.tracker.particles, 2000);
        assert_eq!(p.tracker.sigma_dx_px, 25.0);
        assert_eq!(p.tracker.mu_dy_px, 12.5);
        assert_eq!(p.tracker.sigma_speed_px_per_s, 100.0);
        assert!((p.tracker.sigma_theta_rad - 4.712389).abs() < 1e-5);
        assert_eq!(p.tracker.max_speed_px_per_s, 300.0);
        assert_eq!((p.tracker.birth_iom, p.tracker.death_score, p.tracker.merge_iom), (0.2, 0.4, 0.2));
        assert_eq!(p.tracker.hold_ms, 500, "extension beyond the paper, not scaled");
        assert_eq!(p.tracker.weight_exponent, 16.0, "extension beyond the paper");
        p.validate().unwrap();
    }

    #[test]
    fn scaling_is_identity_at_reference_and_quadratic_for_counts() {
        let p = Params::default();
        assert_eq!(p.scaled_to(640, 480).detector.zeta1_px(), 300.0);
        assert_eq!(p.scaled_to(640, 480).tracker, p.tracker);
        let half = p.scaled_to(320, 240);
        assert!((half.detector.blur_sigma_px - 1.85).abs() < 1e-5);
        assert!((half.detector.zeta1_px() - 75.0).abs() < 1e-3);
        assert!((half.tracker.max_speed_px_per_s - 150.0).abs() < 1e-3);
        assert_eq!(half.detector.zeta2(), p.detector.zeta2());
        assert_eq!(half.tracker.particles, p.tracker.particles);
        let hd = p.scaled_to(1280, 720);
        assert!((linear_scale(1280, 720) - 1.7320508).abs() < 1e-5);
        assert!((hd.detector.zeta1_px() - 900.0).abs() < 0.01);
    }

    #[test]
    fn effective_zeta_says_where_each_value_comes_from() {
        let sizes = MarkerSizes::from_measurements(&crate::vision::sizes::MeasuredMarker::alike(&[
            (0.002, 1.5),
            (0.01, 2.0),
            (0.004, 1.2),
        ]))
        .unwrap();
        let explicit = DetectorParams { max_aspect: Some(3.0), ..DetectorParams::default() };
        let [z1, z2, z3] = explicit.effective_zeta(Some(&sizes), 320, 240);
        assert_eq!(
            (z1.source, z2.source, z3.source),
            (ValueSource::ModelLabels, ValueSource::ModelLabels, ValueSource::Config)
        );
        assert!((z1.value - 307.2 / 4.0).abs() < 0.01, "{z1}");
        assert_eq!(z3.value, 3.0);
        let [p1, ..] = explicit.effective_zeta(None, 640, 480);
        assert_eq!((p1.value, p1.source), (300.0, ValueSource::Paper));
        assert!(p1.to_string().contains("[paper default]"), "{p1}");
        // The detector uses the same: labels fill what is unset, config wins.
        let resolved = explicit.with_marker_sizes(Some(&sizes));
        assert_eq!(resolved.max_aspect, Some(3.0));
        assert!((resolved.zeta1_px() - 307.2).abs() < 0.01);
        // The paper's variant ignores the labels.
        assert_eq!(DetectorParams::paper().with_marker_sizes(Some(&sizes)).zeta1_px(), 300.0);
        // The edge follows the smallest labelled marker when ζ₁ comes from
        // the labels, scaled like ζ₁; a configured ζ₁ holds at the edge too.
        let mut found = vec![(0.002, 1.5); 60];
        found.push((3e-4, 1.0));
        let sizes = MarkerSizes::from_measurements(&crate::vision::sizes::MeasuredMarker::alike(&found)).unwrap();
        let labelled = DetectorParams::default().with_marker_sizes(Some(&sizes));
        assert!((labelled.zeta1_px() - 307.2).abs() < 0.01, "{labelled:?}");
        assert!((labelled.edge_min_px() - 0.5 * 46.08).abs() < 0.01, "{labelled:?}");
        let half = Params { detector: labelled, ..Params::default() }.scaled_to(320, 240).detector;
        assert!((half.edge_min_px() - 0.5 * 46.08 / 4.0).abs() < 0.01, "{half:?}");
        let configured = DetectorParams { min_marker_pixels: Some(200.0), ..DetectorParams::default() };
        let configured = configured.with_marker_sizes(Some(&sizes));
        assert_eq!((configured.zeta1_px(), configured.edge_min_px()), (200.0, 100.0));
    }

    #[test]
    fn validate_names_the_field() {
        let mut p = Params::default();
        p.detector.eta_threshold = 1.5;
        assert_eq!(p.validate().unwrap_err().field, "detector.eta_threshold");
        let mut p = Params::default();
        p.tracker.particles = 0;
        assert_eq!(p.validate().unwrap_err().field, "tracker.particles");
        let mut p = Params::default();
        p.detector.min_marker_pixels = Some(f32::INFINITY);
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "detector.min_marker_pixels");
        assert!(e.to_string().contains("finite"), "{e}");
        let mut p = Params::default();
        p.tracker.sigma_dx_px = f32::NAN;
        assert_eq!(p.validate().unwrap_err().field, "tracker.sigma_dx_px");
        let mut p = Params::default();
        p.detector.max_aspect = Some(1e9);
        assert!(p.validate().unwrap_err().to_string().contains("0.001..=1000"));
    }
}
