//! Phase A/B timings: `cargo bench --bench vision`.
//!
//! Prints medians of several runs, on one core (a one-thread rayon pool)
//! and on all cores: training (1,000 samples x 20 rounds), the table build,
//! and per-frame blur, classify, components and whole detect at 640x480,
//! next to exact per-pixel classification and the JPEG decode floor.

use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use respectful::codec::{DecodeLimits, Yuv420, decode_jpeg, encode_jpeg};
use respectful::params::DetectorParams;
use respectful::vision::components::ComponentFinder;
use respectful::vision::samples::{Label, Sample};
use respectful::vision::table::classify_exact_into;
use respectful::vision::working::Shrinker;
use respectful::vision::{Detector, EtaTable, GaussianBlur, TrainOptions, train};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

const W: u32 = 640;
const H: u32 = 480;

/// (median, minimum) of `runs` timed calls, in milliseconds.
fn time_ms(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    f(); // warm up caches and lazy tables
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

fn median_ms(runs: usize, f: impl FnMut()) -> f64 {
    time_ms(runs, f).0
}

/// Clutter, a yellow hat-like block and sensor noise.
fn frame(seed: u64) -> RgbImage {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut img = RgbImage::from_fn(W, H, |_, y| Rgb([90 + (y / 12) as u8, 110, 120 - (y / 16) as u8]));
    for _ in 0..30 {
        let (w, h) = (rng.random_range(10..120), rng.random_range(10..120));
        let (x0, y0) = (rng.random_range(0..W - w), rng.random_range(0..H - h));
        let c = Rgb([rng.random_range(0..200), rng.random_range(0..200), rng.random_range(50..255)]);
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                img.put_pixel(x, y, c);
            }
        }
    }
    for y in 150..190 {
        for x in 300..390 {
            img.put_pixel(x, y, Rgb([235, 195, 35]));
        }
    }
    for p in img.pixels_mut() {
        for c in p.0.iter_mut() {
            *c = c.saturating_add_signed(rng.random_range(-6..=6));
        }
    }
    img
}

/// 1,000 distinct samples: yellowish markers and varied background.
fn samples() -> Vec<Sample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut out: Vec<Sample> = (0..1000)
        .map(|i| {
            let label = if i % 5 == 0 { Label::Marker } else { Label::Background };
            let rgb = match label {
                Label::Marker => [rng.random_range(190..=255), rng.random_range(150..=215), rng.random_range(0..70)],
                Label::Background => rng.random(),
            };
            Sample { rgb, count: rng.random_range(1..50), label }
        })
        .collect();
    out.dedup_by_key(|s| (s.rgb, s.label));
    out
}

fn main() {
    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
    let threads = rayon::current_num_threads();
    println!("respectful vision benchmark: {W}x{H}, medians; 1 core and {threads} rayon threads");

    let samples = samples();
    let options = TrainOptions::default();
    let train_ms = median_ms(9, || {
        black_box(train(&samples, &options, |_| {}).expect("trainable"));
    });
    let (model, report) = train(&samples, &options, |_| {}).expect("trainable");
    println!(
        "train: {} samples x {} rounds: {train_ms:.2} ms (single-threaded code), final training error {:.4}",
        samples.len(),
        report.rounds.len(),
        model.training().training_error
    );

    let model = Arc::new(model);
    let tau = DetectorParams::default().eta_threshold;
    let build = |pool: Option<&rayon::ThreadPool>| {
        let mut times = Vec::new();
        for _ in 0..3 {
            let t = match pool {
                Some(p) => p.install(|| EtaTable::build(model.clone(), tau)),
                None => EtaTable::build(model.clone(), tau),
            };
            times.push(t.expect("valid threshold").build_time().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        times[1]
    };
    let build_1 = build(Some(&one_core));
    let build_n = build(None);
    let table = Arc::new(EtaTable::build(model.clone(), tau).expect("valid threshold"));
    println!(
        "table build ({} stumps, {} MiB): {build_1:.0} ms on 1 core, {build_n:.0} ms on {threads}",
        model.stumps().len(),
        table.size_bytes() >> 20
    );

    let img = frame(1);
    let sigma = model.blur_sigma_px();
    let mut blur = GaussianBlur::new(sigma);
    let mut blurred = RgbImage::new(W, H);
    blur.apply(&img, &mut blurred);
    let mut eta = vec![0u8; (W * H) as usize];
    table.classify_into(&blurred, &mut eta);
    let mut finder = ComponentFinder::new();
    let mut comps = Vec::new();
    let mut detector = Detector::with_table(table.clone(), DetectorParams::default()).expect("valid parameters");
    let jpeg = encode_jpeg(&img, 85).expect("encodable");
    let limits = DecodeLimits::default();

    // (name, 1-core median, all-threads median, 1-core minimum)
    let mut stages: Vec<(&str, f64, f64, f64)> = Vec::new();
    let mut measure = |name: &'static str, runs: usize, f: &mut (dyn FnMut() + Send)| {
        let (single, single_min) = one_core.install(|| time_ms(runs, &mut *f));
        let all = median_ms(runs, &mut *f);
        stages.push((name, single, all, single_min));
    };
    measure("blur (sigma 3.7 px)", 61, &mut || blur.apply(black_box(&img), &mut blurred));
    measure("classify via table", 61, &mut || table.classify_into(black_box(&blurred), &mut eta));
    measure("components", 61, &mut || finder.find(black_box(&eta), W, table.threshold_q(), &mut comps));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let noise: Vec<u8> = (0..W * H).map(|_| if rng.random_bool(0.5) { 255 } else { 0 }).collect();
    measure("components, 50% noise mask", 61, &mut || finder.find(black_box(&noise), W, 128, &mut comps));
    measure("detect (all of phase B)", 61, &mut || {
        black_box(detector.detect(black_box(&img)));
    });
    // The production path: the frame shrunk to the working size first
    // (factor 2 at 640x480, see `vision::working`), then the same stages.
    let factor = 2;
    let mut shrinker = Shrinker::new();
    let small = shrinker.shrink(&img, factor).clone();
    let (sw, sh) = small.dimensions();
    let mut small_blur = GaussianBlur::new(sigma / factor as f32);
    let mut small_blurred = RgbImage::new(sw, sh);
    small_blur.apply(&small, &mut small_blurred);
    let mut small_eta = vec![0u8; (sw * sh) as usize];
    table.classify_into(&small_blurred, &mut small_eta);
    measure("working: shrink by 2", 61, &mut || {
        black_box(shrinker.shrink(black_box(&img), factor));
    });
    // From YCbCr planes (the libjpeg-turbo build's decode).
    let planes = Yuv420::from_rgb(&img).expect("non-empty");
    measure("working: from YCbCr planes, by 2", 61, &mut || {
        black_box(shrinker.shrink_yuv420(black_box(&planes), factor));
    });
    let hd = RgbImage::from_fn(1280, 720, |x, y| *img.get_pixel(x % W, y % H));
    let hd_planes = Yuv420::from_rgb(&hd).expect("non-empty");
    let mut hd_shrinker = Shrinker::new();
    measure("1280x720: shrink by 3", 31, &mut || {
        black_box(hd_shrinker.shrink(black_box(&hd), 3));
    });
    measure("1280x720: from YCbCr planes, by 3", 31, &mut || {
        black_box(hd_shrinker.shrink_yuv420(black_box(&hd_planes), 3));
    });
    measure("YCbCr planes to RGB, full size", 61, &mut || {
        black_box(planes.to_rgb());
    });
    measure("working: blur", 61, &mut || small_blur.apply(black_box(&small), &mut small_blurred));
    measure("working: classify", 61, &mut || table.classify_into(black_box(&small_blurred), &mut small_eta));
    measure("working: components", 61, &mut || finder.find(black_box(&small_eta), sw, table.threshold_q(), &mut comps));
    measure("classify exact model", 5, &mut || classify_exact_into(&model, tau, black_box(&blurred), &mut eta));
    measure("JPEG decode (codec floor)", 61, &mut || {
        black_box(decode_jpeg(black_box(&jpeg), &limits).expect("decodable"));
    });

    println!(
        "{:<28} {:>10} {:>10} {:>12}",
        "per frame (medians)",
        "1 core ms",
        format!("{threads} thr ms"),
        "1 core min"
    );
    for (name, single, all, min) in &stages {
        println!("{name:<28} {single:>10.3} {all:>10.3} {min:>12.3}");
    }
    let get = |n: &str| stages.iter().find(|s| s.0.starts_with(n)).map(|s| (s.1, s.2)).unwrap_or((f64::NAN, f64::NAN));
    let (detect_1, detect_n) = get("detect");
    let (decode_1, decode_n) = get("JPEG");
    let (exact_1, _) = get("classify exact");
    let (table_1, _) = get("classify via");
    println!("detect / JPEG decode: {:.2} on 1 core, {:.2} on {threads}", detect_1 / decode_1, detect_n / decode_n);
    println!("exact / table classification: {:.0}x on 1 core", exact_1 / table_1);
}
