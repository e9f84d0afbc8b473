//! Tracker cost per frame at 640x480 with 2000 particles per filter and 1,
//! 3 and 10 markers (paper phase C), next to a 640x480 JPEG decode.
//!
//! `cargo bench --bench tracking`. The frames (η maps with noise and the
//! detections of the drawn rectangles) are made before timing; the timed
//! call is `Tracker::update`, which includes building the integral image.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use respectful::codec::{DecodeLimits, decode_jpeg, encode_jpeg};
use respectful::geometry::MarkerBox;
use respectful::params::Params;
use respectful::tracking::{Bounds, IntegralImage, Motion, Particle, Tracker, observe};
use respectful::vision::{Detection, EtaMap};
use std::time::Instant;

const W: u32 = 640;
const H: u32 = 480;
const DT_S: f32 = 0.1;
const WARMUP_FRAMES: usize = 10;
const TIMED_FRAMES: usize = 60;

fn bounce(start: f32, speed: f32, lo: f32, hi: f32, t_s: f32) -> f32 {
    let span = hi - lo;
    let d = (start - lo + speed * t_s).rem_euclid(2.0 * span);
    if d <= span { lo + d } else { hi - (d - span) }
}

/// `n` hats (64x28) on a grid, each moving back and forth at its own speed.
fn markers(n: usize, k: usize) -> Vec<MarkerBox> {
    let t = k as f32 * DT_S;
    (0..n)
        .map(|i| {
            let row = (i / 5) as f32;
            let col = (i % 5) as f32;
            let x = bounce(60.0 + 120.0 * col, 40.0 + 13.0 * i as f32, 40.0, 600.0, t);
            let y = bounce(60.0 + 150.0 * row, 25.0 + 7.0 * i as f32, 30.0, 450.0, t);
            MarkerBox::new(x, y, 64.0, 28.0)
        })
        .collect()
}

fn eta_map(rng: &mut ChaCha8Rng, boxes: &[MarkerBox]) -> EtaMap {
    let mut data: Vec<u8> = (0..(W * H) as usize).map(|_| rng.random_range(0..=40)).collect();
    for b in boxes {
        if let Some(r) = b.pixel_rect(W, H) {
            for v in r.y0..r.y1 {
                for u in r.x0..r.x1 {
                    data[(v * W + u) as usize] = rng.random_range(190..=255);
                }
            }
        }
    }
    EtaMap::from_raw(W, H, data).expect("sized")
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// (median, fastest) ms per frame, and the mean number of filters.
fn time_tracker(n: usize, threads: usize) -> (f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let frames: Vec<(EtaMap, Vec<Detection>)> = (0..WARMUP_FRAMES + TIMED_FRAMES)
        .map(|k| {
            let boxes = markers(n, k);
            let dets =
                boxes.iter().map(|b| Detection { bbox: *b, pixels: b.area() as u32, confidence: 0.87 }).collect();
            (eta_map(&mut rng, &boxes), dets)
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    pool.install(|| {
        let mut tracker = Tracker::new(Params::default(), 1).expect("valid parameters");
        let mut samples = Vec::with_capacity(TIMED_FRAMES);
        let mut filters = 0usize;
        for (k, (eta, dets)) in frames.iter().enumerate() {
            let start = Instant::now();
            tracker.update(eta, dets, DT_S);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            if k >= WARMUP_FRAMES {
                samples.push(ms);
                filters += tracker.filters().count();
            }
        }
        let fastest = samples.iter().copied().fold(f64::INFINITY, f64::min);
        (median_ms(samples), fastest, filters as f64 / TIMED_FRAMES as f64)
    })
}

fn main() {
    // A textured 640x480 frame, so the JPEG has realistic entropy.
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let img = image::RgbImage::from_fn(W, H, |x, y| {
        let n: u8 = rng.random_range(0..48);
        image::Rgb([(x / 3) as u8 ^ n, (y / 2) as u8 + n, ((x + y) / 5) as u8])
    });
    let jpeg = encode_jpeg(&img, 80).expect("encode");
    let limits = DecodeLimits::default();
    let decode_ms = median_ms(
        (0..40)
            .map(|_| {
                let start = Instant::now();
                let d = decode_jpeg(&jpeg, &limits).expect("decode");
                std::hint::black_box(d);
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let eta = eta_map(&mut rng, &markers(3, 0));
    let mut table = IntegralImage::new();
    let integral_ms = median_ms(
        (0..40)
            .map(|_| {
                let start = Instant::now();
                table.rebuild(&eta);
                std::hint::black_box(&table);
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    // The two per-particle costs, on their own.
    let params = Params::default();
    let motion = Motion::new(&params, Bounds::new(&params, W, H), DT_S);
    // The generator the filters' particle chunks use.
    let mut prng = ChaCha8Rng::seed_from_u64(5);
    let start_p = Particle { x: 200.0, y: 100.0, w: 64.0, h: 28.0, theta_rad: 1.0, speed_px_per_s: 100.0 };
    // Best of 5 rounds: the machine is shared, the minimum is the cost.
    let (mut advance_ns, mut observe_ns) = (f64::INFINITY, f64::INFINITY);
    table.rebuild(&eta_map(&mut rng, &[start_p.bbox()]));
    for _ in 0..5 {
        let mut parts = vec![start_p; 100_000];
        let start = Instant::now();
        for p in parts.iter_mut() {
            motion.advance(p, &mut prng);
        }
        advance_ns = advance_ns.min(start.elapsed().as_secs_f64() * 1e9 / parts.len() as f64);
        let start = Instant::now();
        let total: f32 = parts.iter().map(|p| observe(&table, &p.bbox()).score).sum();
        std::hint::black_box(total);
        observe_ns = observe_ns.min(start.elapsed().as_secs_f64() * 1e9 / parts.len() as f64);
    }
    println!("per particle: transition {advance_ns:.0} ns, observation {observe_ns:.0} ns");
    println!("640x480 JPEG decode ({} bytes): {decode_ms:.2} ms (median)", jpeg.len());
    println!("integral image build: {integral_ms:.3} ms (median)");
    println!("tracker update, 2000 particles per filter, median ms/frame over {TIMED_FRAMES} frames:");
    println!("(on a shared machine the medians carry other processes' load; see the fastest frames)");
    for threads in [1, 2] {
        for n in [1, 3, 10] {
            let (ms, fastest, filters) = time_tracker(n, threads);
            println!(
                "  {threads} thread(s), {n:>2} markers ({filters:.1} filters): {ms:6.2} ms/frame = {:.2}x a JPEG decode \
                 (fastest frame {fastest:.2} ms)",
                ms / decode_ms
            );
        }
    }
}
