//! Multi-target tracking (paper 9.2.4): one particle filter per marker,
//! born from detections, deleted when no longer confident, de-duplicated
//! when two filters follow the same marker; plus the privacy-first hold
//! (see [`super::hold`], an extension beyond the paper).
//!
//! Each frame, in this order:
//! 1. every filter takes one SIR step on the frame's η map;
//! 2. death: a filter none of whose particles scores above γ₂ is deleted;
//! 3. entanglement: of two filters whose most likely boxes overlap by an
//!    IOM above γ₃, the newer (higher id) is deleted, oldest first;
//! 4. birth: a detection whose IOM with every filter's most likely box
//!    (including filters born this frame) is at most γ₁ starts a filter;
//! 5. deleted filters leave held boxes; expired or replaced holds go;
//! 6. uncovered detections: a detection that no output box covers to at
//!    least [`MIN_DETECTION_COVERAGE`] of its area is output too;
//! 7. bridges: two disjoint boxes side by side (or one above the other)
//!    with a small gap are also output as their union.
//!
//! The output box of a filter is its **most likely particle** (the highest
//! score), not the weighted mean: it is the state the paper's birth and
//! entanglement tests use, and a box the observation model rated tight. A
//! mean of a split cloud (two markers drawing one filter apart as they
//! separate) can fall between the markers and cover neither face; and on
//! synthetic sequences the mean lags a moving marker by several pixels
//! (headings are nearly random from frame to frame, σ_θ·√t ≈ 1.5 rad at
//! 10 fps), where the best particle is within about 2 px.
//!
//! Steps 6 and 7 are privacy-first extensions beyond the paper, see
//! [`super::cover`]. So is the size memory: a filter's output (and held)
//! box is its best box grown back to the largest size it had over the last
//! [`crate::params::TrackerParams::size_memory_ms`], so a marker partly
//! hidden keeps its whole face covered (paper Figs. 6-7, see
//! [`super::size_memory`]); the memory passes to the filter that takes
//! over a deleted filter's marker (steps 2, 3 and 5). Birth, death and
//! entanglement still use the best box itself.

use super::cover::{MIN_DETECTION_COVERAGE, bridge, coverage};
use super::filter::ParticleFilter;
use super::hold::{HeldBox, Holds};
use super::integral::IntegralImage;
use super::observation::score;
use super::particle::{Bounds, Motion};
use super::size_memory::SizeMemory;
use crate::geometry::MarkerBox;
use crate::params::Params;
use crate::vision::{Detection, EtaMap};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Frame interval assumed when the caller's is NaN or negative, seconds
/// (the paper's 10 fps camera).
pub const DEFAULT_DT_S: f32 = 0.1;
/// Shortest frame interval the motion model uses, seconds. Zero would stop
/// the noise and collapse each cloud onto a few particles.
pub const MIN_DT_S: f32 = 0.001;
/// Longest frame interval the motion model uses, seconds. After a longer
/// stall a marker may be anywhere; the detector finds it again, and a
/// larger spread would only scatter the particles over the whole frame.
pub const MAX_DT_S: f32 = 1.0;
/// Longest step of the clock that ages held boxes, seconds.
const MAX_CLOCK_STEP_S: f32 = 3600.0;
/// Most filters at once. Detections past the cap are still output (as
/// [`TrackKind::Detection`]), so their faces stay covered.
pub const MAX_FILTERS: usize = 64;

/// Where an output box comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TrackKind {
    /// A live filter's most likely state (paper 9.2.4).
    Filter,
    /// A deleted filter's last box, kept by the privacy-first hold.
    Held,
    /// A detection no other box covered (merged markers, or past
    /// [`MAX_FILTERS`]); lives for this frame only.
    Detection,
    /// The union of two boxes with a small gap between them (a marker
    /// split by an occluder); lives for this frame only.
    Bridge,
    /// The top of a component too tall for a marker (a marker merged with
    /// clothes of its color, [`crate::params::DetectorParams::cover_merged_tops`]),
    /// added by the locator after the tracker; lives for this frame only.
    MergedTop,
    /// A part of a component too wide for a marker (markers merged sideways
    /// with something of their color,
    /// [`crate::params::DetectorParams::cover_merged_sides`]), added by the
    /// locator after the tracker; lives for this frame only.
    MergedSide,
}

/// One output box for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// The filter's id: stable, increasing with birth order, never reused.
    /// 0 for [`TrackKind::Detection`] and [`TrackKind::Bridge`], which
    /// belong to no filter.
    pub id: u64,
    /// The marker box.
    pub bbox: MarkerBox,
    /// Observation score of the box (eq. 18) in `[0, 1]`; for a held box,
    /// the filter's last score before it was deleted.
    pub confidence: f32,
    pub kind: TrackKind,
}

impl Track {
    /// True for a privacy-first hold (the filter was deleted; the box is
    /// where its marker was last seen).
    pub fn is_held(&self) -> bool {
        self.kind == TrackKind::Held
    }
}

/// Why a tracker could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackerError {
    #[error("invalid tracker parameters: {0}")]
    InvalidParams(#[from] crate::params::ParamsError),
}

/// The frame interval the motion model uses for a caller's `dt_s`: NaN or
/// negative becomes [`DEFAULT_DT_S`], anything else is clamped to
/// [`MIN_DT_S`]`..=`[`MAX_DT_S`] (so `+∞` after a stall becomes the maximum).
pub fn clamp_dt_s(dt_s: f32) -> f32 {
    if dt_s.is_nan() || dt_s < 0.0 { DEFAULT_DT_S } else { dt_s.clamp(MIN_DT_S, MAX_DT_S) }
}

/// A filter and its last confident box (what a hold keeps).
#[derive(Debug, Clone)]
struct Tracked {
    filter: ParticleFilter,
    last_box: MarkerBox,
    last_score: f32,
    /// Tracker clock when `last_box` was set, seconds.
    seen_s: f64,
    /// Moving average of `last_box`'s displacement, pixels per second.
    velocity_px_per_s: (f32, f32),
    /// Recent sizes of `last_box` (partial occlusion, see [`super::size_memory`]).
    sizes: SizeMemory,
}

impl Tracked {
    /// The box output for this filter: `last_box` grown back to its recent size.
    fn cover_box(&self) -> MarkerBox {
        self.sizes.cover(&self.last_box)
    }
}

/// The phase C tracker for one camera. Feed it every frame in order.
#[derive(Debug, Clone)]
pub struct Tracker {
    /// As given, in 640x480 units.
    params: Params,
    /// In pixel units of the current frame size.
    scaled: Params,
    seed: u64,
    frame: Option<(u32, u32)>,
    table: IntegralImage,
    tracked: Vec<Tracked>,
    holds: Holds,
    next_id: u64,
    /// Sum of the frame intervals, seconds (ages held boxes).
    clock_s: f64,
    tracks: Vec<Track>,
}

impl Tracker {
    /// A tracker with `params` (stated at 640x480, scaled to each frame's
    /// size) whose randomness all derives from `seed`.
    pub fn new(params: Params, seed: u64) -> Result<Self, TrackerError> {
        params.validate().map_err(TrackerError::InvalidParams)?;
        Ok(Self {
            params,
            scaled: params,
            seed,
            frame: None,
            table: IntegralImage::new(),
            tracked: Vec::new(),
            holds: Holds::default(),
            next_id: 1,
            clock_s: 0.0,
            tracks: Vec::new(),
        })
    }

    /// Forgets every filter and held box: on reconnect, or when the frame
    /// size changes (which [`Tracker::update`] detects by itself). Track ids
    /// keep increasing.
    pub fn reset(&mut self) {
        self.frame = None;
        self.tracked.clear();
        self.holds.clear();
        self.tracks.clear();
    }

    /// Tracks one frame: `eta` is the frame's η map, `detections` the static
    /// detector's markers in it, `dt_s` the real time since the previous
    /// frame in seconds (guarded by [`clamp_dt_s`]). Returns one box per
    /// filter, then the held boxes, then uncovered detections and bridges
    /// (see the module docs).
    pub fn update(&mut self, eta: &EtaMap, detections: &[Detection], dt_s: f32) -> &[Track] {
        self.track(eta, detections, dt_s);
        &self.tracks
    }

    /// [`Tracker::update`] with the integral image lent by the caller. The
    /// table is rebuilt from `eta` every frame, so nothing in it outlives
    /// the frame: the proxy's mask threads lend one table to all the
    /// cameras they serve (it stays in the cache), and a camera's tracker
    /// holds none between frames.
    pub fn update_with_table(
        &mut self,
        eta: &EtaMap,
        detections: &[Detection],
        dt_s: f32,
        table: &mut IntegralImage,
    ) -> &[Track] {
        std::mem::swap(&mut self.table, table);
        self.track(eta, detections, dt_s);
        std::mem::swap(&mut self.table, table);
        &self.tracks
    }

    /// The body of [`Tracker::update`]; fills `self.tracks`.
    fn track(&mut self, eta: &EtaMap, detections: &[Detection], dt_s: f32) {
        let (width, height) = (eta.width(), eta.height());
        if self.frame != Some((width, height)) {
            self.reset();
            self.frame = Some((width, height));
            self.scaled = self.params.scaled_to(width, height);
        }
        self.tracks.clear();
        if width == 0 || height == 0 {
            return;
        }
        // The hold clock takes the real interval (a stall expires holds),
        // capped so that +∞ cannot poison it.
        let clock_dt_s = if dt_s.is_nan() || dt_s < 0.0 { DEFAULT_DT_S } else { dt_s.min(MAX_CLOCK_STEP_S) };
        self.clock_s += f64::from(clock_dt_s);
        // The integral image is read by the filters, by births (detections)
        // and by bridges between held boxes: a frame with none of them (an
        // empty scene) skips building it. It is never read stale: nothing
        // below reads it unless one of these exists.
        if !self.tracked.is_empty() || !detections.is_empty() || !self.holds.is_empty() {
            self.table.rebuild(eta);
        }
        let bounds = Bounds::new(&self.scaled, width, height);
        let motion_dt_s = clamp_dt_s(dt_s);
        let motion = Motion::new(&self.scaled, bounds, motion_dt_s);

        let table = &self.table;
        let exponent = self.scaled.tracker.weight_exponent;
        self.tracked.par_iter_mut().for_each(|t| {
            t.filter.step(table, &motion, exponent);
        });
        self.remove_dead(motion_dt_s);
        self.remove_entangled();
        self.give_birth(detections, &bounds);

        let t = self.scaled.tracker;
        let live = self.tracked.iter().map(|t| (t.filter.id(), &t.last_box));
        let handovers = self.holds.retain_active(self.clock_s, f64::from(t.hold_ms) / 1000.0, t.birth_iom, live);
        let memory_s = f64::from(t.size_memory_ms) / 1000.0;
        for (id, sizes) in handovers {
            if let Some(heir) = self.tracked.iter_mut().find(|x| x.filter.id() == id) {
                heir.sizes.absorb(&sizes, memory_s);
            }
        }
        self.tracks.extend(self.tracked.iter().map(|t| Track {
            id: t.filter.id(),
            bbox: t.cover_box(),
            confidence: t.last_score,
            kind: TrackKind::Filter,
        }));
        let now_s = self.clock_s;
        self.tracks.extend(self.holds.iter().map(|h| Track {
            id: h.id,
            bbox: h.box_at(now_s),
            confidence: h.confidence,
            kind: TrackKind::Held,
        }));
        if t.cover_detections {
            self.add_uncovered(detections);
        }
        if t.bridge_gaps {
            self.add_bridges();
        }
    }

    /// Step 7: unions of box pairs split by a narrow gap.
    fn add_bridges(&mut self) {
        let d = self.scaled.detector;
        let primary = self.tracks.len();
        for i in 0..primary {
            for j in i + 1..primary {
                let (a, b) = (self.tracks[i].bbox, self.tracks[j].bbox);
                if let Some(union) = bridge(&a, &b, d.zeta2(), d.zeta3()) {
                    let confidence = score(&self.table, &union);
                    self.tracks.push(Track { id: 0, bbox: union, confidence, kind: TrackKind::Bridge });
                }
            }
        }
    }

    /// Step 6: detections no single output box covers well enough.
    fn add_uncovered(&mut self, detections: &[Detection]) {
        let filter_boxes = self.tracks.len();
        for d in detections.iter().filter(|d| usable(&d.bbox)) {
            if coverage(&d.bbox, self.tracks[..filter_boxes].iter().map(|t| &t.bbox)) < MIN_DETECTION_COVERAGE {
                let confidence = score(&self.table, &d.bbox);
                self.tracks.push(Track { id: 0, bbox: d.bbox, confidence, kind: TrackKind::Detection });
            }
        }
    }

    /// Death (9.2.4): no particle above γ₂. Survivors record their box,
    /// and a survivor on the same marker as a deleted filter (its box
    /// overlapping the deleted one's cover by an IOM above γ₁) absorbs the
    /// deleted filter's size memory.
    fn remove_dead(&mut self, dt_s: f32) {
        let gamma2 = self.scaled.tracker.death_score;
        let max_speed = self.scaled.tracker.max_speed_px_per_s;
        let memory_s = f64::from(self.scaled.tracker.size_memory_ms) / 1000.0;
        let (clock_s, next_id) = (self.clock_s, self.next_id);
        let holds = &mut self.holds;
        let mut deleted = Vec::new();
        self.tracked.retain_mut(|t| {
            let alive = t.filter.best_score() > gamma2;
            if alive {
                let b = t.filter.best_box();
                t.velocity_px_per_s = smoothed_velocity(t.velocity_px_per_s, &t.last_box, &b, dt_s, max_speed);
                t.last_box = b;
                t.last_score = t.filter.best_score();
                t.seen_s = clock_s;
                if memory_s > 0.0 {
                    t.sizes.record(clock_s, &b, memory_s);
                }
            } else {
                let held = hold_of(t, clock_s, next_id);
                deleted.push((held.bbox, held.sizes.clone()));
                holds.push(held);
            }
            alive
        });
        let birth_iom = self.scaled.tracker.birth_iom;
        for (cover, sizes) in &deleted {
            for t in self.tracked.iter_mut().filter(|t| t.last_box.iom(cover) > birth_iom) {
                t.sizes.absorb(sizes, memory_s);
            }
        }
    }

    /// Entanglement (9.2.4): the newer of two overlapping filters goes,
    /// and the older absorbs its size memory. Filters are kept in id
    /// order, so earlier means older.
    fn remove_entangled(&mut self) {
        let gamma3 = self.scaled.tracker.merge_iom;
        let memory_s = f64::from(self.scaled.tracker.size_memory_ms) / 1000.0;
        let mut i = 1;
        while i < self.tracked.len() {
            let b = self.tracked[i].last_box;
            if let Some(older) = self.tracked[..i].iter().position(|older| older.last_box.iom(&b) > gamma3) {
                let t = self.tracked.remove(i);
                self.tracked[older].sizes.absorb(&t.sizes, memory_s);
                self.holds.push(hold_of(&t, self.clock_s, self.next_id));
            } else {
                i += 1;
            }
        }
    }

    /// Birth (9.2.4) from the detections no filter covers by more than γ₁.
    fn give_birth(&mut self, detections: &[Detection], bounds: &Bounds) {
        let t = self.scaled.tracker;
        for d in detections {
            let b = d.bbox;
            if !usable(&b) || self.tracked.len() >= MAX_FILTERS {
                // Past the cap, step 6 still outputs the detection.
                continue;
            }
            if self.tracked.iter().any(|x| x.last_box.iom(&b) > t.birth_iom) {
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
            rng.set_stream(id);
            let mut filter = ParticleFilter::born(id, &b, t.particles, t.max_speed_px_per_s, bounds, rng);
            let birth_box = filter.best_box();
            let s = score(&self.table, &birth_box);
            filter.set_birth_score(s);
            let mut sizes = SizeMemory::default();
            if t.size_memory_ms > 0 {
                sizes.record(self.clock_s, &birth_box, f64::from(t.size_memory_ms) / 1000.0);
            }
            self.tracked.push(Tracked {
                filter,
                last_box: birth_box,
                last_score: s,
                seen_s: self.clock_s,
                velocity_px_per_s: (0.0, 0.0),
                sizes,
            });
        }
    }

    /// The parameters in the current frame's pixel units.
    pub fn scaled_params(&self) -> &Params {
        &self.scaled
    }

    /// The live filters, oldest first.
    pub fn filters(&self) -> impl Iterator<Item = &ParticleFilter> {
        self.tracked.iter().map(|t| &t.filter)
    }

    /// The output of the last [`Tracker::update`].
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }
}

/// Weight of the newest displacement in a filter's velocity average.
const VELOCITY_SMOOTHING: f32 = 0.5;

/// The moving average of a box's velocity after it moved from `from` to
/// `to` in `dt_s`, its length capped at `max_speed` (pixels per second).
fn smoothed_velocity(v: (f32, f32), from: &MarkerBox, to: &MarkerBox, dt_s: f32, max_speed: f32) -> (f32, f32) {
    let a = VELOCITY_SMOOTHING;
    let vx = (1.0 - a) * v.0 + a * (to.x - from.x) / dt_s;
    let vy = (1.0 - a) * v.1 + a * (to.y - from.y) / dt_s;
    let speed = vx.hypot(vy);
    if !speed.is_finite() {
        (0.0, 0.0)
    } else if speed > max_speed && speed > 0.0 {
        (vx * max_speed / speed, vy * max_speed / speed)
    } else {
        (vx, vy)
    }
}

/// A detection box the tracker can use: finite, with positive sides.
fn usable(b: &MarkerBox) -> bool {
    b.x.is_finite() && b.y.is_finite() && b.w > 0.0 && b.h > 0.0 && b.area().is_finite()
}

fn hold_of(t: &Tracked, clock_s: f64, next_id: u64) -> HeldBox {
    HeldBox {
        id: t.filter.id(),
        bbox: t.cover_box(),
        confidence: t.last_score,
        since_s: clock_s,
        seen_s: t.seen_s,
        velocity_px_per_s: t.velocity_px_per_s,
        newer_ids_from: next_id,
        sizes: t.sizes.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::TrackerParams;

    /// 320x240, noise-free: solid η 240 rectangles on η 10.
    fn frame(rects: &[MarkerBox]) -> (EtaMap, Vec<Detection>) {
        let eta = EtaMap::from_fn(320, 240, |u, v| {
            let c = (u as f32 + 0.5, v as f32 + 0.5);
            if rects.iter().any(|r| r.contains(c.0, c.1)) { 240 } else { 10 }
        });
        let dets = rects.iter().map(|r| Detection { bbox: *r, pixels: r.area() as u32, confidence: 0.94 }).collect();
        (eta, dets)
    }

    fn tracker(hold_ms: u32) -> Tracker {
        let mut p = Params::default();
        p.tracker.hold_ms = hold_ms;
        p.tracker.particles = 500;
        Tracker::new(p, 3).unwrap()
    }

    #[test]
    fn clamp_dt_guards_bad_intervals() {
        assert_eq!(clamp_dt_s(0.1), 0.1);
        assert_eq!(clamp_dt_s(f32::NAN), DEFAULT_DT_S);
        assert_eq!(clamp_dt_s(-0.5), DEFAULT_DT_S);
        assert_eq!(clamp_dt_s(0.0), MIN_DT_S);
        assert_eq!(clamp_dt_s(f32::INFINITY), MAX_DT_S);
        assert_eq!(clamp_dt_s(30.0), MAX_DT_S);
    }

    #[test]
    fn a_tracked_detection_gives_no_birth_and_a_new_one_does() {
        let mut t = tracker(0);
        let a = MarkerBox::from_pixel_bounds(40, 40, 72, 54);
        let (eta, dets) = frame(&[a]);
        assert_eq!(t.update(&eta, &dets, 0.1).len(), 1);
        // Same marker again: IOM with the filter is above γ₁, no birth.
        let out = t.update(&eta, &dets, 0.1).to_vec();
        assert_eq!(out.iter().filter(|x| x.kind == TrackKind::Filter).count(), 1, "{out:?}");
        assert_eq!(out[0].id, 1);
        let b = MarkerBox::from_pixel_bounds(200, 150, 232, 164);
        let (eta, dets) = frame(&[a, b]);
        let out = t.update(&eta, &dets, 0.1).to_vec();
        let ids: Vec<u64> = out.iter().filter(|x| x.kind == TrackKind::Filter).map(|x| x.id).collect();
        assert_eq!(ids, vec![1, 2], "{out:?}");
        assert!(out[1].bbox.iom(&b) > 0.99, "born at the detection's box");
    }

    #[test]
    fn a_filter_with_nothing_to_see_dies() {
        let mut t = tracker(0);
        let (eta, dets) = frame(&[MarkerBox::from_pixel_bounds(40, 40, 72, 54)]);
        t.update(&eta, &dets, 0.1);
        let (empty, none) = frame(&[]);
        assert!(t.update(&empty, &none, 0.1).is_empty());
        assert_eq!(t.filters().count(), 0);
    }

    #[test]
    fn entangled_filters_keep_the_older() {
        let mut t = tracker(0);
        // Two markers, two filters; then the second slides onto the first.
        let a0 = MarkerBox::from_pixel_bounds(100, 100, 132, 114);
        let b0 = MarkerBox::from_pixel_bounds(140, 100, 172, 114);
        let (eta, dets) = frame(&[a0, b0]);
        assert_eq!(t.update(&eta, &dets, 0.1).len(), 2);
        let mut ids = Vec::new();
        for k in 1..=8 {
            let shift = 5.0 * k as f32;
            let b = MarkerBox { x: (b0.x - shift).max(a0.x), ..b0 };
            let (eta, _) = frame(&[a0, b]);
            let one = MarkerBox::from_pixel_bounds(100, 100, b.right() as u32, 114);
            ids = t
                .update(&eta, &[Detection { bbox: one, pixels: 0, confidence: 0.9 }], 0.1)
                .iter()
                .filter(|x| x.kind == TrackKind::Filter)
                .map(|x| x.id)
                .collect();
        }
        assert_eq!(ids, vec![1], "the newer filter goes, the older stays");
    }

    /// A filter on a marker's visible part and a filter that saw it whole:
    /// when the second is deleted, the first covers the whole marker, and a
    /// filter on another marker is left alone.
    #[test]
    fn a_survivor_on_the_same_marker_takes_a_deleted_filters_sizes() {
        let mut t = tracker(500);
        let (eta, none) = frame(&[]);
        t.update(&eta, &none, 0.1);
        let bounds = Bounds::new(&t.scaled, 320, 240);
        let now_s = t.clock_s;
        let tracked = |id: u64, b: MarkerBox, score: f32, widths: &[f32]| {
            let mut filter = ParticleFilter::born(id, &b, 10, 0.0, &bounds, ChaCha8Rng::seed_from_u64(id));
            filter.set_birth_score(score);
            let mut sizes = SizeMemory::default();
            for (k, &w) in widths.iter().enumerate() {
                sizes.record(now_s - 1.0 + 0.1 * k as f64, &MarkerBox { w, ..b }, 3.0);
            }
            Tracked { filter, last_box: b, last_score: score, seen_s: now_s, velocity_px_per_s: (0.0, 0.0), sizes }
        };
        let whole = MarkerBox::new(160.0, 100.0, 64.0, 28.0);
        let part = MarkerBox::new(180.0, 100.0, 24.0, 28.0);
        let elsewhere = MarkerBox::new(40.0, 200.0, 24.0, 28.0);
        t.tracked = vec![
            tracked(1, whole, 0.0, &[64.0; 8]),
            tracked(2, part, 0.9, &[16.0, 20.0, 24.0]),
            tracked(3, elsewhere, 0.9, &[24.0; 3]),
        ];
        assert_eq!(t.tracked[1].cover_box().w, 24.0, "before, the part is all it knows");
        t.remove_dead(0.1);
        let ids: Vec<u64> = t.tracked.iter().map(|x| x.filter.id()).collect();
        assert_eq!(ids, vec![2, 3], "filter 1 scored nothing and died");
        let cover = t.tracked[0].cover_box();
        assert_eq!(cover.w, 2.0 * 64.0 - 24.0, "grown back to the whole hat on both sides: {cover:?}");
        assert!(cover.left() <= whole.left() && cover.right() >= whole.right());
        assert_eq!(t.tracked[1].cover_box(), elsewhere, "another marker's filter takes nothing");
        assert_eq!(t.holds.iter().next().map(|h| h.id), Some(1), "the deleted filter's box is held too");
    }

    #[test]
    fn output_box_is_the_best_particle() {
        let mut t = tracker(500);
        let a = MarkerBox::from_pixel_bounds(40, 40, 72, 54);
        let (eta, dets) = frame(&[a]);
        t.update(&eta, &dets, 0.1);
        let out = t.update(&eta, &dets, 0.1).to_vec();
        let f = t.filters().next().unwrap();
        assert_eq!(out[0].bbox, f.best_box());
        assert_eq!(out[0].confidence, f.best_score());
    }

    #[test]
    fn paper_mode_outputs_only_filter_boxes() {
        // Two touching markers seen as one blob: the blob's detection has
        // filters inside it (IOM > γ₁, no birth) that do not cover it.
        let a = MarkerBox::from_pixel_bounds(100, 100, 132, 114);
        let b = MarkerBox::from_pixel_bounds(140, 100, 172, 114);
        let blob = MarkerBox::from_pixel_bounds(100, 100, 172, 114);
        let run = |tracker_params: TrackerParams| {
            let params = Params { tracker: TrackerParams { particles: 500, ..tracker_params }, ..Params::default() };
            let mut t = Tracker::new(params, 3).unwrap();
            let (eta, dets) = frame(&[a, b]);
            t.update(&eta, &dets, 0.1);
            let (eta, _) = frame(&[a, b]);
            let one = [Detection { bbox: blob, pixels: 0, confidence: 0.9 }];
            t.update(&eta, &one, 0.1).iter().map(|x| x.kind).collect::<Vec<_>>()
        };
        let ours = run(TrackerParams::default());
        assert!(ours.iter().any(|k| matches!(k, TrackKind::Detection | TrackKind::Bridge)), "{ours:?}");
        let paper = run(TrackerParams::paper());
        assert!(paper.iter().all(|k| *k == TrackKind::Filter), "{paper:?}");
    }
}
