//! Phase C tracker on synthetic sequences (paper 9.2, 10.1.2).
#![allow(clippy::unwrap_used)]

mod scene;

use respectful::geometry::MarkerBox;
use respectful::params::Params;
use respectful::tracking::{Track, TrackKind, Tracker};
use scene::{Scene, detect, face_coverage, hat, true_face};

const W: u32 = 640;
const H: u32 = 480;
/// The paper's lab camera: 10 fps.
const DT_S: f32 = 0.1;

/// What one frame showed and what the tracker said.
#[derive(Debug, Clone)]
struct Step {
    markers: Vec<MarkerBox>,
    tracks: Vec<Track>,
}

impl Step {
    /// The boxes of live filters.
    fn live(&self) -> Vec<&Track> {
        self.tracks.iter().filter(|t| t.kind == TrackKind::Filter).collect()
    }
    /// Worst face coverage over the frame's markers (1 = every face fully covered).
    fn worst_coverage(&self) -> f32 {
        self.markers.iter().map(|m| face_coverage(W, H, &true_face(m), &self.tracks)).fold(1.0, f32::min)
    }
}

/// Runs `frames` frames; `at(k)` gives frame k's markers, occluders and
/// whether the marker is visible at all (false = dropout).
fn run(
    params: Params,
    seed: u64,
    frames: u32,
    mut at: impl FnMut(u32) -> (Vec<MarkerBox>, Vec<MarkerBox>, bool),
) -> Vec<Step> {
    let mut scene = Scene::new(W, H, seed ^ 0x5eed);
    let mut tracker = Tracker::new(params, seed).expect("valid parameters");
    (0..frames)
        .map(|k| {
            let (markers, occluders, visible) = at(k);
            let drawn: &[MarkerBox] = if visible { &markers } else { &[] };
            let eta = scene.draw(drawn, &occluders);
            let detections = detect(&eta, &params);
            let tracks = tracker.update(&eta, &detections, DT_S).to_vec();
            Step { markers, tracks }
        })
        .collect()
}

/// Position along a back-and-forth path between `lo` and `hi` at `speed` px/s.
fn bounce(start: f32, speed: f32, lo: f32, hi: f32, t_s: f32) -> f32 {
    let span = hi - lo;
    let d = (start - lo + speed * t_s).rem_euclid(2.0 * span);
    if d <= span { lo + d } else { hi - (d - span) }
}

fn assert_faces_covered(steps: &[Step], min_coverage: f32, min_full_frames: f32) {
    let mut full = 0;
    for (k, s) in steps.iter().enumerate() {
        let c = s.worst_coverage();
        assert!(c >= min_coverage, "frame {k}: a face only {c} covered; {s:?}");
        if c >= 1.0 {
            full += 1;
        }
    }
    let frac = full as f32 / steps.len() as f32;
    assert!(frac >= min_full_frames, "only {frac} of the frames have every face fully covered");
}

#[test]
fn constant_velocity_track_error_is_bounded() {
    let path = |k: u32| {
        let t = k as f32 * DT_S;
        (vec![hat(100.0 + 80.0 * t, 150.0 + 30.0 * t)], vec![], true)
    };
    // The filter's own box: without the size memory, which may grow it.
    let mut filter_only = Params::default();
    filter_only.tracker.size_memory_ms = 0;
    let steps = run(filter_only, 1, 60, path);
    let first_id = steps[0].live()[0].id;
    let mut mean_err = 0.0;
    for (k, s) in steps.iter().enumerate() {
        let live = s.live();
        assert_eq!(live.len(), 1, "frame {k}: {s:?}");
        assert_eq!(live[0].id, first_id, "frame {k}: the id must be stable");
        let (b, m) = (live[0].bbox, s.markers[0]);
        let err = (b.x - m.x).hypot(b.y - m.y);
        assert!(err < 8.0, "frame {k}: center error {err} px");
        assert!((b.w / m.w - 1.0).abs() < 0.3 && (b.h / m.h - 1.0).abs() < 0.3, "frame {k}: size {b:?} vs {m:?}");
        mean_err += err / steps.len() as f32;
    }
    assert!(mean_err < 3.0, "mean center error {mean_err} px");
    // Uncovered-detection boxes may double the filter's box, never elsewhere.
    for s in &steps {
        assert!(s.tracks.iter().all(|t| t.bbox.iom(&s.markers[0]) > 0.5), "a box off the marker: {s:?}");
    }
    assert_faces_covered(&steps, 0.95, 0.95);
    // With it, the same boxes or larger ones about the same centers.
    let steps = run(Params::default(), 1, 60, path);
    for s in &steps {
        assert!(s.tracks.iter().all(|t| t.bbox.iom(&s.markers[0]) > 0.5), "a box off the marker: {s:?}");
    }
    assert_faces_covered(&steps, 0.95, 0.95);
}

/// Two hats on nearly the same row, bouncing between the frame's sides at
/// different speeds, so they cross several times (paper 10.1.2).
fn crossing(k: u32) -> (Vec<MarkerBox>, Vec<MarkerBox>, bool) {
    let t = k as f32 * DT_S;
    let a = hat(bounce(80.0, 150.0, 60.0, 580.0, t), 200.0);
    let b = hat(bounce(560.0, -90.0, 60.0, 580.0, t), 212.0);
    (vec![a, b], vec![], true)
}

#[test]
fn two_crossing_markers_keep_both_faces_covered() {
    let steps = run(Params::default(), 2, 200, crossing);
    let crossings = steps
        .windows(2)
        .filter(|w| {
            (w[0].markers[0].x - w[0].markers[1].x).signum() != (w[1].markers[0].x - w[1].markers[1].x).signum()
        })
        .count();
    assert!(crossings >= 3, "the scene must cross several times, got {crossings}");
    // Slivers at the edge of a face can stay uncovered while the two hats
    // touch and one box stands for both (its ellipse is shaped for one hat).
    assert_faces_covered(&steps, 0.98, 0.95);

    // Merge and split, as in Figs. 4-5: while the hats overlap, one filter
    // stands for both; after they part, a new filter is born for the other.
    let overlapping = |s: &Step| s.markers[0].iom(&s.markers[1]) > 0.3;
    let apart = |s: &Step| (s.markers[0].x - s.markers[1].x).abs() > 150.0;
    assert!(steps.iter().any(|s| overlapping(s) && s.live().len() == 1), "no merge");
    let mut ids: Vec<u64> = steps.iter().flat_map(|s| s.live().into_iter().map(|t| t.id)).collect();
    ids.sort_unstable();
    ids.dedup();
    assert!(ids.len() > 2, "no new filter after a merge: ids {ids:?}");
    for (k, s) in steps.iter().enumerate().filter(|(_, s)| apart(s)).skip(5) {
        assert_eq!(s.live().len(), 2, "frame {k}: two separate hats need two filters: {s:?}");
        for m in &s.markers {
            assert!(s.live().iter().any(|t| t.bbox.iom(m) > 0.7), "frame {k}: {m:?} not tracked: {s:?}");
        }
    }
}

#[test]
fn marker_occluded_by_a_moving_bar_stays_covered() {
    let bar_at = |k: u32| MarkerBox::new(420.0 - 150.0 * k as f32 * DT_S, 240.0, 16.0, 480.0);
    let steps = run(Params::default(), 3, 40, |k| {
        let m = hat(200.0 + 60.0 * k as f32 * DT_S, 200.0);
        (vec![m], vec![bar_at(k)], true)
    });
    let occluded =
        steps.iter().enumerate().filter(|(k, s)| bar_at(*k as u32).intersection_area(&s.markers[0]) > 0.0).count();
    assert!(occluded >= 4, "the bar must cross the marker for several frames, got {occluded}");
    // Across seeds, at worst a few pixels at a face's edge stay uncovered.
    assert_faces_covered(&steps, 0.99, 0.95);
}

#[test]
fn filter_of_a_marker_leaving_the_frame_is_deleted() {
    let params = Params::default();
    let steps = run(params, 4, 40, |k| (vec![hat(520.0 + 200.0 * k as f32 * DT_S, 240.0)], vec![], true));
    // The hat's left edge passes the right frame edge at x = 640 + 32.
    let gone = steps.iter().position(|s| s.markers[0].left() >= W as f32).expect("the hat leaves");
    assert!(!steps[gone - 3].live().is_empty(), "tracked while partly visible");
    let max_frames_to_delete = 3;
    for s in &steps[gone + max_frames_to_delete..] {
        assert!(s.live().is_empty(), "filter not deleted: {s:?}");
    }
    let hold_frames = (params.tracker.hold_ms as f32 / 1000.0 / DT_S).ceil() as usize;
    for s in &steps[gone + max_frames_to_delete + hold_frames..] {
        assert!(s.tracks.is_empty(), "held box not expired: {s:?}");
    }
}

fn dropout_run(params: Params) -> Vec<Step> {
    run(params, 5, 30, |k| (vec![hat(150.0 + 70.0 * k as f32 * DT_S, 220.0)], vec![], k != 15))
}

#[test]
fn one_frame_dropout_is_covered_by_the_hold() {
    let steps = dropout_run(Params::default());
    assert!(steps[15].tracks.iter().all(|t| t.is_held()) && !steps[15].tracks.is_empty(), "{:?}", steps[15]);
    assert_faces_covered(&steps, 1.0, 1.0);
    // The marker found again replaces the held box rather than doubling it.
    assert!(steps[17].tracks.iter().all(|t| !t.is_held()), "{:?}", steps[17]);
}

#[test]
fn without_the_hold_a_dropout_uncovers_the_face() {
    let mut params = Params::default();
    params.tracker.hold_ms = 0;
    let steps = dropout_run(params);
    assert!(steps[15].tracks.is_empty(), "the paper's behaviour: nothing to show");
    assert!(steps[15].worst_coverage() < 0.5);
    assert!(steps[16].worst_coverage() >= 1.0, "a new filter is born when the marker is back");
}

/// The tracks of the first frames of the crossing scene.
fn crossing_tracks(seed: u64, frames: u32) -> Vec<Vec<Track>> {
    run(Params::default(), seed, frames, crossing).into_iter().map(|s| s.tracks).collect()
}

#[test]
fn output_is_reproducible_for_a_seed_and_differs_across_seeds() {
    let a = crossing_tracks(7, 30);
    assert_eq!(a, crossing_tracks(7, 30));
    // Same scene noise, other tracker seed: run() derives both from the
    // seed, so compare with a tracker seeded apart by hand.
    let params = Params::default();
    let mut scene = Scene::new(W, H, 7 ^ 0x5eed);
    let mut other = Tracker::new(params, 8).unwrap();
    let b: Vec<Vec<Track>> = (0..30)
        .map(|k| {
            let eta = scene.draw(&crossing(k).0, &[]);
            other.update(&eta, &detect(&eta, &params), DT_S).to_vec()
        })
        .collect();
    assert_eq!(a[0], b[0], "frame 0 is births only: the detections, whatever the seed");
    assert_ne!(a, b);
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let in_pool = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| crossing_tracks(9, 15))
    };
    assert_eq!(in_pool(1), in_pool(2));
}

#[test]
fn frame_size_change_resets_and_bad_intervals_are_guarded() {
    let params = Params::default();
    let mut tracker = Tracker::new(params, 1).unwrap();
    let mut scene = Scene::new(W, H, 1);
    let eta = scene.draw(&[hat(200.0, 200.0)], &[]);
    let d = detect(&eta, &params);
    let first = tracker.update(&eta, &d, DT_S).to_vec();
    assert_eq!(first.len(), 1);
    for dt in [f32::NAN, -1.0, 0.0, f32::INFINITY, 1e9] {
        let tracks = tracker.update(&eta, &d, dt);
        assert!(tracks.iter().all(|t| t.bbox.x.is_finite() && t.bbox.w > 0.0), "dt {dt}: {tracks:?}");
        assert!(tracks.iter().any(|t| t.bbox.iom(&first[0].bbox) > 0.5), "dt {dt}: lost the marker");
    }
    let mut small = Scene::new(320, 240, 2);
    let eta = small.draw(&[MarkerBox::new(100.0, 100.0, 32.0, 14.0)], &[]);
    let tracks = tracker.update(&eta, &detect(&eta, &params), DT_S);
    assert_eq!(tracks.len(), 1, "reset: only the new frame's marker");
    assert!(tracks[0].id > first[0].id, "ids keep increasing across resets");
    assert_eq!(tracker.scaled_params().tracker.max_speed_px_per_s, 150.0, "parameters scaled to 320x240");
}

#[test]
fn invalid_parameters_are_rejected() {
    let mut params = Params::default();
    params.tracker.particles = 0;
    assert!(Tracker::new(params, 1).unwrap_err().to_string().contains("tracker.particles"));
}

/// A hat walking behind a static pillar narrower than itself (paper Figs.
/// 6-7): for many frames only part of the hat is visible, on one side and
/// then the other. The face must stay covered the whole time.
fn pillar_run(params: Params, seed: u64) -> (Vec<Step>, usize) {
    let pillar = MarkerBox::new(320.0, 240.0, 40.0, 480.0);
    let steps = run(params, seed, 50, |k| {
        let m = hat(230.0 + 40.0 * k as f32 * DT_S, 200.0);
        (vec![m], vec![pillar], true)
    });
    let partial = steps.iter().filter(|s| pillar.intersection_area(&s.markers[0]) > 0.0).count();
    (steps, partial)
}

#[test]
fn marker_partly_behind_a_pillar_keeps_its_face_covered() {
    // Eight random streams: whether the filter that follows the hat out
    // from behind the pillar is the one that saw it whole is down to chance.
    for seed in 5..13 {
        let (steps, partial) = pillar_run(Params::default(), seed);
        assert!(partial >= 25, "the pillar must hide part of the hat for many frames, got {partial}");
        assert_faces_covered(&steps, 0.99, 0.98);
    }
    let mut no_memory = Params::default();
    no_memory.tracker.size_memory_ms = 0;
    let worst = pillar_run(no_memory, 5).0.iter().map(Step::worst_coverage).fold(1.0, f32::min);
    assert!(worst < 0.99, "worst coverage {worst} without the size memory");
}

/// A person in front hides the lower half of a standing hat for a second:
/// the visible part is a thin strip, whose face ellipse would sit too high.
#[test]
fn marker_half_hidden_from_below_keeps_its_face_covered() {
    for seed in [8, 9] {
        let m = hat(300.0, 200.0);
        let front = MarkerBox::new(300.0, m.y + 150.0, 200.0, 300.0);
        let scene = |k: u32| {
            let occluders = if (10..30).contains(&k) { vec![front] } else { vec![] };
            (vec![m], occluders, true)
        };
        assert_faces_covered(&run(Params::default(), seed, 40, scene), 0.99, 0.98);
        // Without the size memory the cover follows the visible strip up.
        let mut no_memory = Params::default();
        no_memory.tracker.size_memory_ms = 0;
        let worst = run(no_memory, seed, 40, scene).iter().map(Step::worst_coverage).fold(1.0, f32::min);
        assert!(worst < 0.9, "seed {seed}: worst coverage {worst} without the size memory");
    }
}
