//! The whole proxy in one process: N fake cameras each serving pre-encoded
//! 640x480 JPEGs at 10 fps over real HTTP on loopback, the Proxy pulling
//! all of them, and one viewer per camera. Prints, per N: frames offered
//! and delivered per second, what was dropped or held and why, and the
//! added latency from the camera sending frame i to the viewer receiving
//! the part with `X-Frame-Seq: i` (p50, p99).
//!
//! `cargo bench --bench proxy` (release). Optional arguments: the camera
//! counts, e.g. `cargo bench --bench proxy -- 1 10`, `--queue-frames N` to
//! override the pipeline's queue length (default 2) and `--mask-workers N`
//! the number of mask threads (default one per core), `--tokio-workers N`
//! the proxy runtime's worker threads (default one per core, as `serve`).
//! `RAYON_NUM_THREADS` sizes rayon's pool as usual.
//!
//! After the table it prints, per thread group (by thread name: `mask-N`,
//! `proxy-tokio`, `rayon-N`, `bench-harness` for the fake cameras and
//! viewers), the cores used over the window and the context switches per
//! masked frame, from /proc/self/task/*/{stat,status}: the proxy's own share
//! apart from the benchmark's cameras and viewers.
//!
//! Cameras and viewers run on their own one-thread tokio runtime; the proxy
//! gets a runtime like `respectful serve`'s, plus its pool of mask threads
//! and rayon's pool, all on the same cores.
//!
//! Before the runs it times the worker step alone on the same clip (the
//! proxy's `MaskStep`, one core, a one-thread rayon pool, no HTTP): the
//! capacity `cores / step` is what the proxy could mask if the mask threads
//! had the cores to themselves and nothing else cost anything. It times the
//! step again after each run, and each run's masked frames/s is printed as
//! a share of the capacity by the step timed just before it and just after
//! it: a range, because this host's speed drifts over minutes (one run saw
//! the step's median at 3.45 ms with a 90th percentile of 5.14 ms). At
//! overload (`queue_full` above 0) that share is what the HTTP side, the
//! hand-offs and the sharing of the cores cost.

use bytes::{Buf, Bytes, BytesMut};
use futures_util::StreamExt;
use respectful::app::Proxy;
use respectful::codec::default_codec;
use respectful::config::CameraConfig;
use respectful::config::Config;
use respectful::frame::Frame;
use respectful::masking::{HoldReason, MaskedFrame};
use respectful::metrics::Metrics;
use respectful::params::DetectorParams;
use respectful::pipeline::{FaceLocator, LocatorSlot, MarkerLocator, MaskStep};
use respectful::sim::training::labeled_images;
use respectful::sim::{CAMERA_JPEG_QUALITY, scenario};
use respectful::vision::EtaTable;
use respectful::vision::calibrate::{CalibrateOptions, calibrate};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

const FRAME_INTERVAL: Duration = Duration::from_millis(100);
const WARMUP: Duration = Duration::from_secs(4);
const WINDOW: Duration = Duration::from_secs(20);
/// Distinct pre-encoded frames each camera loops over.
const CLIP_FRAMES: u32 = 40;

/// When each frame left a camera, by frame index (= ingest seq).
type SendTimes = Arc<Mutex<Vec<Instant>>>;

/// An Axis-style camera: one multipart response, Content-Length per part.
async fn camera(listener: TcpListener, clip: Arc<Vec<Bytes>>, offset: Duration, sent: SendTimes) {
    while let Ok((mut socket, _)) = listener.accept().await {
        let clip = Arc::clone(&clip);
        let sent = Arc::clone(&sent);
        tokio::spawn(async move {
            let _ = socket.set_nodelay(true);
            let mut head = [0u8; 4096];
            let _ = socket.read(&mut head).await;
            let reply = b"HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=myboundary\r\n\r\n";
            if socket.write_all(reply).await.is_err() {
                return;
            }
            tokio::time::sleep(offset).await;
            let mut ticks = tokio::time::interval(FRAME_INTERVAL);
            loop {
                ticks.tick().await;
                let index = sent.lock().expect("send times").len();
                let jpeg = &clip[index % clip.len()];
                let part = [
                    format!("--myboundary\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n", jpeg.len())
                        .as_bytes(),
                    jpeg,
                    b"\r\n",
                ]
                .concat();
                sent.lock().expect("send times").push(Instant::now());
                if socket.write_all(&part).await.is_err() {
                    return;
                }
            }
        });
    }
}

/// A received part: its `X-Frame-Seq`, arrival, and whether it is the hold frame.
struct Received {
    seq: u64,
    at: Instant,
    hold: bool,
}

/// One viewer reading a stream to the end; parts framed by Content-Length.
async fn viewer(url: String, hold_jpeg: Bytes, log: Arc<Mutex<Vec<Received>>>) {
    let client = reqwest::Client::builder().no_proxy().build().expect("client");
    let Ok(resp) = client.get(&url).send().await else { return };
    let mut body = resp.bytes_stream();
    let mut buf = BytesMut::new();
    loop {
        let Some(head_end) = buf.windows(4).position(|w| w == b"\r\n\r\n") else {
            match body.next().await {
                Some(Ok(b)) => buf.extend_from_slice(&b),
                _ => return,
            }
            continue;
        };
        let head = String::from_utf8_lossy(&buf[..head_end]).to_string();
        let field = |name: &str| {
            head.lines().find_map(|l| l.strip_prefix(name)).and_then(|v| v.trim().parse::<u64>().ok()).unwrap_or(0)
        };
        let (len, seq) = (field("Content-Length:") as usize, field("X-Frame-Seq:"));
        while buf.len() < head_end + 4 + len {
            match body.next().await {
                Some(Ok(b)) => buf.extend_from_slice(&b),
                _ => return,
            }
        }
        let at = Instant::now();
        buf.advance(head_end + 4);
        let jpeg = buf.split_to(len);
        log.lock().expect("log").push(Received { seq, at, hold: jpeg[..] == hold_jpeg[..] });
    }
}

fn scrape(text: &str) -> HashMap<String, f64> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.rsplit_once(' '))
        .filter_map(|(k, v)| Some((k.to_string(), v.parse().ok()?)))
        .collect()
}

/// Sum over cameras of `name{camera="…"[, reason="…"]}`.
fn total(m: &HashMap<String, f64>, name: &str, reason: Option<&str>) -> f64 {
    m.iter()
        .filter(|(k, _)| k.starts_with(&format!("{name}{{")))
        .filter(|(k, _)| reason.is_none_or(|r| k.contains(&format!("reason=\"{r}\""))))
        .map(|(_, v)| v)
        .sum()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// CPU time used by this process so far, seconds (Linux; USER_HZ = 100).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return f64::NAN };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some((_, rest)) = stat.rsplit_once(')') else { return f64::NAN };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (ticks(11) + ticks(12)) / 100.0
}

/// CPU time the hypervisor gave to others while this VM wanted it ("steal",
/// all cores), seconds since boot (Linux /proc/stat; 0 on bare metal).
fn steal_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/stat") else { return f64::NAN };
    // "cpu  user nice system idle iowait irq softirq steal ..."
    let steal = stat.lines().next().and_then(|l| l.split_whitespace().nth(8)).and_then(|f| f.parse::<f64>().ok());
    steal.map_or(f64::NAN, |t| t / 100.0)
}

/// CPU seconds and voluntary / involuntary context switches of one thread
/// group, summed over the threads whose name maps to it.
#[derive(Debug, Clone, Copy, Default)]
struct ThreadUse {
    cpu_s: f64,
    user_s: f64,
    voluntary: u64,
    involuntary: u64,
}

/// Which component a thread belongs to, by its name: the proxy's mask
/// threads (`mask-N`), its tokio runtime (`proxy-tokio`), rayon's shared
/// pool (`rayon-N`, named by this bench), the benchmark's own cameras and
/// viewers (`bench-harness`), and everything else (the main thread, tokio's
/// blocking threads).
fn thread_group(name: &str) -> &'static str {
    if name.starts_with("mask-") {
        "mask threads"
    } else if name.starts_with("proxy-tokio") {
        "proxy tokio"
    } else if name.starts_with("rayon-") {
        "rayon pool"
    } else if name.starts_with("bench-harness") {
        "bench cameras+viewers"
    } else {
        "other"
    }
}

/// Per-group thread use of this process so far (Linux; USER_HZ = 100).
fn thread_use() -> HashMap<&'static str, ThreadUse> {
    let mut groups: HashMap<&'static str, ThreadUse> = HashMap::new();
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return groups };
    for task in tasks.flatten() {
        let dir = task.path();
        let (Ok(stat), Ok(status)) =
            (std::fs::read_to_string(dir.join("stat")), std::fs::read_to_string(dir.join("status")))
        else {
            continue;
        };
        let Some((head, rest)) = stat.rsplit_once(')') else { continue };
        let name = head.split_once('(').map_or("", |(_, n)| n);
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
        let switches = |key: &str| {
            status.lines().find_map(|l| l.strip_prefix(key)).and_then(|v| v.trim().parse::<u64>().ok()).unwrap_or(0)
        };
        let g = groups.entry(thread_group(name)).or_default();
        g.user_s += ticks(11) / 100.0;
        g.cpu_s += (ticks(11) + ticks(12)) / 100.0;
        g.voluntary += switches("voluntary_ctxt_switches:");
        g.involuntary += switches("nonvoluntary_ctxt_switches:");
    }
    groups
}

/// Thread use over a window, per group: `after - before`.
fn thread_use_delta(
    before: &HashMap<&'static str, ThreadUse>,
    after: &HashMap<&'static str, ThreadUse>,
) -> Vec<(&'static str, ThreadUse)> {
    let mut rows: Vec<_> = after
        .iter()
        .map(|(k, a)| {
            let b = before.get(k).copied().unwrap_or_default();
            let d = ThreadUse {
                cpu_s: a.cpu_s - b.cpu_s,
                user_s: a.user_s - b.user_s,
                voluntary: a.voluntary.saturating_sub(b.voluntary),
                involuntary: a.involuntary.saturating_sub(b.involuntary),
            };
            (*k, d)
        })
        .collect();
    rows.sort_by_key(|(k, _)| *k);
    rows
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.trim().to_string()).unwrap_or_else(|_| "?".into())
}

struct Outcome {
    cameras: usize,
    offered_fps: f64,
    delivered_fps: f64,
    masked_fps: f64,
    hold_fps: f64,
    queue_full: f64,
    deadline: f64,
    viewer_lag: f64,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    /// Cores this process used over the window (proxy, cameras, viewers).
    cores_used: f64,
    /// Cores' worth of CPU the hypervisor took over the window.
    steal_cores: f64,
    /// Length of the window, seconds.
    secs: f64,
    /// Per thread group over the window.
    threads: Vec<(&'static str, ThreadUse)>,
}

/// Overrides of the defaults.
#[derive(Clone, Copy)]
struct Options {
    queue_frames: Option<usize>,
    mask_workers: Option<usize>,
    /// Worker threads of the proxy's tokio runtime (default: one per core, as `serve`).
    tokio_workers: Option<usize>,
}

fn run(
    n: usize,
    options: Options,
    table: &Arc<EtaTable>,
    clip: &Arc<Vec<Bytes>>,
    harness: &tokio::runtime::Runtime,
) -> Outcome {
    // Like `respectful serve`'s runtime (one worker per core), with named threads.
    let mut proxy_rt = tokio::runtime::Builder::new_multi_thread();
    if let Some(w) = options.tokio_workers {
        proxy_rt.worker_threads(w);
    }
    let proxy_rt = proxy_rt.enable_all().thread_name("proxy-tokio").build().expect("proxy runtime");
    let shutdown = CancellationToken::new();
    // Cameras on the harness runtime.
    let mut sends: Vec<SendTimes> = Vec::new();
    let mut urls = Vec::new();
    for i in 0..n {
        let listener = harness.block_on(TcpListener::bind("127.0.0.1:0")).expect("bind");
        urls.push(format!("http://{}/axis-cgi/mjpg/video.cgi", listener.local_addr().expect("addr")));
        let sent = SendTimes::default();
        sends.push(Arc::clone(&sent));
        let offset = FRAME_INTERVAL.mul_f64(i as f64 / n as f64);
        harness.spawn(camera(listener, Arc::clone(clip), offset, sent));
    }
    let first = reqwest::Url::parse(&urls[0]).expect("url");
    let mut config = Config::for_demo("127.0.0.1:0".parse().expect("addr"), first);
    let mut template = config.cameras.remove(0);
    if let Some(q) = options.queue_frames {
        template.pipeline.queue_frames = q;
    }
    if let Some(w) = options.mask_workers {
        config.server.mask_workers = w;
    }
    config.server.max_viewers = n.max(64);
    for (i, url) in urls.iter().enumerate() {
        let mut c = template.clone();
        c.id = format!("cam{i:02}");
        c.url = respectful::config::CameraUrl::new(reqwest::Url::parse(url).expect("url"));
        config.cameras.push(c);
    }
    config.server.default_camera = "cam00".into();
    let locators: HashMap<String, Box<dyn FaceLocator>> = config
        .cameras
        .iter()
        .map(|c| {
            let l = MarkerLocator::new(Arc::clone(table), c.params, c.face, c.pipeline.tracking, c.pipeline.seed)
                .expect("valid parameters");
            (c.id.clone(), Box::new(l) as Box<dyn FaceLocator>)
        })
        .collect();
    let (base, served) = proxy_rt.block_on(async {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let base = format!("http://{}", listener.local_addr().expect("addr"));
        let proxy = Proxy::start(&config, locators, Arc::new(Metrics::new()), default_codec(), shutdown.clone())
            .expect("proxy starts");
        (base, tokio::spawn(proxy.serve(listener)))
    });
    let cam = &config.cameras[0];
    let hold = MaskedFrame::privacy_hold(
        640,
        480,
        cam.pipeline.mask_color,
        HoldReason::Deadline,
        default_codec(),
        0,
        Instant::now(),
    )
    .expect("hold frame");
    let logs: Vec<Arc<Mutex<Vec<Received>>>> = (0..n).map(|_| Arc::default()).collect();
    for (c, log) in config.cameras.iter().zip(&logs) {
        let url = format!("{base}/cameras/{}/stream.mjpg", c.id);
        harness.spawn(viewer(url, hold.jpeg().clone(), Arc::clone(log)));
    }
    let client = reqwest::Client::builder().no_proxy().build().expect("client");
    let metrics = |client: &reqwest::Client| {
        let url = format!("{base}/metrics");
        let client = client.clone();
        harness.block_on(
            async move { scrape(&client.get(url).send().await.expect("metrics").text().await.expect("text")) },
        )
    };
    std::thread::sleep(WARMUP);
    let (t0, m0, cpu0, threads0, steal0) =
        (Instant::now(), metrics(&client), cpu_seconds(), thread_use(), steal_seconds());
    let sent0: usize = sends.iter().map(|s| s.lock().expect("sends").len()).sum();
    std::thread::sleep(WINDOW);
    let (t1, m1, cpu1, threads1, steal1) =
        (Instant::now(), metrics(&client), cpu_seconds(), thread_use(), steal_seconds());
    let sent1: usize = sends.iter().map(|s| s.lock().expect("sends").len()).sum();
    let secs = (t1 - t0).as_secs_f64();

    let (mut latencies, mut delivered, mut holds) = (Vec::new(), 0usize, 0usize);
    for (log, sent) in logs.iter().zip(&sends) {
        let sent = sent.lock().expect("sends");
        for r in log.lock().expect("log").iter().filter(|r| r.at >= t0 && r.at < t1) {
            delivered += 1;
            if r.hold {
                holds += 1;
            } else if let Some(s) = sent.get(r.seq as usize) {
                latencies.push(r.at.saturating_duration_since(*s).as_secs_f64() * 1e3);
            }
        }
    }
    latencies.sort_by(f64::total_cmp);
    let delta = |name: &str, reason: Option<&str>| total(&m1, name, reason) - total(&m0, name, reason);
    let upstream_drops = delta("respectful_frames_dropped_total", None)
        - delta("respectful_frames_dropped_total", Some("queue_full"))
        - delta("respectful_frames_dropped_total", Some("viewer_lag"));
    if upstream_drops > 0.0 {
        eprintln!("warning: {upstream_drops} parts dropped by ingest; X-Frame-Seq no longer names camera frames");
    }
    shutdown.cancel();
    let _ = proxy_rt.block_on(served);
    proxy_rt.shutdown_timeout(Duration::from_secs(5));
    Outcome {
        cameras: n,
        offered_fps: (sent1 - sent0) as f64 / secs,
        delivered_fps: delivered as f64 / secs,
        masked_fps: (delivered - holds) as f64 / secs,
        hold_fps: holds as f64 / secs,
        queue_full: delta("respectful_frames_dropped_total", Some("queue_full")) / secs,
        deadline: delta("respectful_privacy_holds_total", Some("deadline")) / secs,
        viewer_lag: delta("respectful_frames_dropped_total", Some("viewer_lag")) / secs,
        p50_ms: percentile(&latencies, 0.50),
        p99_ms: percentile(&latencies, 0.99),
        max_ms: latencies.last().copied().unwrap_or(f64::NAN),
        cores_used: (cpu1 - cpu0) / secs,
        steal_cores: (steal1 - steal0) / secs,
        secs,
        threads: thread_use_delta(&threads0, &threads1),
    }
}

/// The options that take a value.
const VALUE_FLAGS: [&str; 3] = ["--queue-frames", "--mask-workers", "--tokio-workers"];

/// Passes over the clip when timing the step alone (after one warm-up pass).
const STEP_PASSES: usize = 3;

/// The worker step alone on `clip`, ms per frame, median, 10th and 90th
/// percentile: `threads` plain threads at once (each a one-thread rayon
/// pool, as a mask thread is), each stepping `cameras` cameras' own
/// `MaskStep`s (as `cam` configures them) in turn, one frame each, every
/// camera looping the clip (one connection, frames 100 ms apart, so its
/// tracker runs on as in the proxy). With one camera and one thread this
/// is the step the capacity is measured by; more cameras add their state's
/// cache misses, more threads the sharing of the caches and memory.
fn step_alone(table: &Arc<EtaTable>, clip: &[Bytes], cam: &CameraConfig, cameras: usize, threads: usize) -> Stats {
    let per_thread = cameras.div_ceil(threads).max(1);
    let mut ms: Vec<f64> = std::thread::scope(|scope| {
        let runs: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(move || {
                    let mut steps: Vec<MaskStep> = (0..per_thread)
                        .map(|_| {
                            let locator = MarkerLocator::new(
                                Arc::clone(table),
                                cam.params,
                                cam.face,
                                cam.pipeline.tracking,
                                cam.pipeline.seed,
                            )
                            .expect("valid parameters");
                            let slot: LocatorSlot =
                                Arc::new(Mutex::new(Some(Box::new(locator) as Box<dyn FaceLocator>)));
                            MaskStep::new(default_codec(), &cam.pipeline, slot)
                        })
                        .collect();
                    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
                    let start = Instant::now();
                    let mut ms = Vec::with_capacity(clip.len() * STEP_PASSES);
                    one_core.install(|| {
                        for n in 0..clip.len() * (1 + STEP_PASSES) {
                            let (camera, seq) = (n % per_thread, n / per_thread);
                            let frame = Frame {
                                seq: seq as u64,
                                captured_at: start + FRAME_INTERVAL * seq as u32,
                                connection: 0,
                                jpeg: clip[seq % clip.len()].clone(),
                            };
                            let t = Instant::now();
                            let report = steps[camera].step(&frame);
                            let elapsed = t.elapsed().as_secs_f64() * 1e3;
                            assert!(report.outcome.is_ok(), "the clip's frames mask");
                            if n >= clip.len() {
                                ms.push(elapsed);
                            }
                        }
                    });
                    ms
                })
            })
            .collect();
        runs.into_iter().flat_map(|r| r.join().expect("a step thread")).collect()
    });
    ms.sort_by(f64::total_cmp);
    Stats { median: percentile(&ms, 0.5), p10: percentile(&ms, 0.1), p90: percentile(&ms, 0.9) }
}

/// Median and spread of some timings, ms.
#[derive(Debug, Clone, Copy)]
struct Stats {
    median: f64,
    p10: f64,
    p90: f64,
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.2} ms [{:.2}-{:.2}]", self.median, self.p10, self.p90)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)?.parse().ok());
    let options = Options {
        queue_frames: flag("--queue-frames"),
        mask_workers: flag("--mask-workers"),
        tokio_workers: flag("--tokio-workers"),
    };
    let counts: Vec<usize> = args
        .iter()
        .enumerate()
        // Not the value of a flag above (cargo passes `--bench` first, a flag without one).
        .filter(|(i, _)| *i == 0 || !VALUE_FLAGS.contains(&args[i - 1].as_str()))
        .filter_map(|(_, a)| a.parse().ok())
        .collect();
    let counts = if counts.is_empty() { vec![1, 10, 40] } else { counts };
    // Named, so the per-thread figures can tell rayon's pool apart (sized as rayon would: RAYON_NUM_THREADS or one per core).
    rayon::ThreadPoolBuilder::new().thread_name(|i| format!("rayon-{i}")).build_global().expect("rayon's pool");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("respectful proxy benchmark: {cores} cores, load average before: {}", loadavg());
    let t = Instant::now();
    let s = scenario("crossing").expect("the crossing scenario");
    // Calibrated as `respectful train` does: the labelled markers' sizes
    // set ζ₁ and so the working factor, as on a deployed camera.
    let images = labeled_images(&s.training_scene(), &s.training_indices(), default_codec(), Some(CAMERA_JPEG_QUALITY))
        .expect("labelled frames");
    let model = calibrate(&images, &CalibrateOptions::default(), |_, _| {}, |_| {}).expect("trainable").model;
    let detector = DetectorParams::default().with_marker_sizes(model.marker_sizes());
    println!(
        "model: ζ₁ {:.1} px at 640x480 (the paper's: 300); a component touching the frame's edge needs {:.1} px",
        detector.zeta1_px(),
        detector.edge_min_px()
    );
    let table = Arc::new(EtaTable::build(Arc::new(model), DetectorParams::default().eta_threshold).expect("table"));
    let clip: Vec<Bytes> = (0..CLIP_FRAMES)
        .map(|i| {
            let img = s.scene().render_image(i * 3);
            Bytes::from(default_codec().encode(&img, CAMERA_JPEG_QUALITY).expect("encodable"))
        })
        .collect();
    let mean_kb = clip.iter().map(Bytes::len).sum::<usize>() as f64 / clip.len() as f64 / 1024.0;
    println!(
        "model calibrated on the crossing scenario's training clip, {} pre-encoded 640x480 frames of ~{mean_kb:.0} KiB \
         (q{CAMERA_JPEG_QUALITY}), ready in {:.1} s",
        clip.len(),
        t.elapsed().as_secs_f64()
    );
    println!(
        "each camera sends at 10 fps; {:.0} s warm-up, then a {:.0} s window; rates are frames/s over the window; \
         queue_frames {}, mask_workers {}, rayon threads {}, proxy tokio workers {}",
        WARMUP.as_secs_f64(),
        WINDOW.as_secs_f64(),
        options.queue_frames.map_or("2 (default)".to_string(), |q| q.to_string()),
        options
            .mask_workers
            .map_or(format!("{} (default)", respectful::config::default_mask_workers()), |w| w.to_string()),
        rayon::current_num_threads(),
        options.tokio_workers.map_or(format!("{cores} (default)"), |w| w.to_string())
    );
    // The camera configuration every run's cameras get (see `run`).
    let demo = Config::for_demo(
        "127.0.0.1:0".parse().expect("addr"),
        reqwest::Url::parse("http://127.0.0.1:9/axis-cgi/mjpg/video.cgi").expect("url"),
    );
    let most = counts.iter().copied().max().unwrap_or(1);
    // The first timing after the model's training runs slow on this host
    // (4.48 ms against 2.97 and 2.89 after the runs, in one session): a
    // throwaway pass first.
    step_alone(&table, &clip, &demo.cameras[0], 1, 1);
    let alone = step_alone(&table, &clip, &demo.cameras[0], 1, 1);
    let capacity_fps = cores as f64 * 1e3 / alone.median;
    println!(
        "worker step alone on this clip (median [10th-90th percentile] of {} frames per thread), one camera on one \
         core: {alone}; capacity = {cores} cores / step = {capacity_fps:.0} frames/s",
        clip.len() * STEP_PASSES
    );
    let rotating = step_alone(&table, &clip, &demo.cameras[0], most, 1);
    println!("  {most} cameras' state in turn, one thread: {rotating}");
    // With every core stepping at once each step is slower (shared caches
    // and memory, the hypervisor): the capacity the proxy could reach at
    // best is cores / this step, not cores / the step alone.
    let shared = (cores > 1).then(|| step_alone(&table, &clip, &demo.cameras[0], most, cores));
    if let Some(shared) = &shared {
        println!("  {most} cameras, {cores} threads at once: {shared}");
    }
    let clip = Arc::new(clip);
    let harness = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("bench-harness")
        .enable_all()
        .build()
        .expect("rt");
    // The step alone again after every run: the host's speed drifts over
    // minutes, so each run's share of capacity is given against the step
    // timed just before it and just after it (a range, not one figure).
    let mut rows = Vec::new();
    let mut before = alone.median;
    for n in counts {
        let o = run(n, options, &table, &clip, &harness);
        let after = step_alone(&table, &clip, &demo.cameras[0], 1, 1);
        println!("  done: {n} camera(s), load average {}; the step alone after it: {after}", loadavg());
        rows.push((o, before, after.median));
        before = after.median;
    }
    println!(
        "\n{:>7} {:>8} {:>9} {:>8} {:>8} {:>7} {:>10} {:>9} {:>9} {:>8} {:>8} {:>8} {:>6} {:>6} {:>12} {:>9}",
        "cameras",
        "offered",
        "delivered",
        "per cam",
        "masked",
        "holds",
        "queue_full",
        "deadline",
        "view_lag",
        "p50 ms",
        "p99 ms",
        "max ms",
        "cores",
        "steal",
        "of capacity",
        "of shared"
    );
    for (o, step_before_ms, step_after_ms) in &rows {
        let share = |step_ms: f64| 100.0 * o.masked_fps * step_ms / (cores as f64 * 1e3);
        let (lo, hi) =
            (share(*step_before_ms).min(share(*step_after_ms)), share(*step_before_ms).max(share(*step_after_ms)));
        println!(
            "{:>7} {:>8.1} {:>9.1} {:>8.2} {:>8.1} {:>7.1} {:>10.1} {:>9.1} {:>9.1} {:>8.1} {:>8.1} {:>8.1} {:>6.2} {:>6.2} {:>7.0}-{:.0}% {:>8}",
            o.cameras,
            o.offered_fps,
            o.delivered_fps,
            o.delivered_fps / o.cameras as f64,
            o.masked_fps,
            o.hold_fps,
            o.queue_full,
            o.deadline,
            o.viewer_lag,
            o.p50_ms,
            o.p99_ms,
            o.max_ms,
            o.cores_used,
            o.steal_cores,
            lo,
            hi,
            shared.as_ref().map_or("-".to_string(), |s| format!("{:.0}%", share(s.median)))
        );
    }
    println!("\nper thread group over the window: cores (user share), context switches per masked frame");
    for (o, _, _) in &rows {
        let secs = o.secs;
        let masked = (o.masked_fps * secs).max(1.0);
        let proxy: f64 = o
            .threads
            .iter()
            .filter(|(g, _)| g.starts_with("mask") || g.starts_with("proxy") || g.starts_with("rayon"))
            .map(|(_, t)| t.cpu_s)
            .sum();
        println!(
            "  {:>3} cameras: proxy {:.2} cores ({:.2} ms CPU per masked frame)",
            o.cameras,
            proxy / secs,
            proxy * 1e3 / masked
        );
        for (group, t) in &o.threads {
            println!(
                "      {:<22} {:>5.2} cores ({:>3.0}% user)  {:>6.2} voluntary + {:>5.2} involuntary switches per frame",
                group,
                t.cpu_s / secs,
                if t.cpu_s > 0.0 { 100.0 * t.user_s / t.cpu_s } else { 0.0 },
                t.voluntary as f64 / masked,
                t.involuntary as f64 / masked
            );
        }
    }
    println!("(latency over masked parts only: camera send of frame i -> viewer receipt of X-Frame-Seq i;");
    println!(" cores = CPU time this process got over the window / wall time, out of {cores};");
    println!(" steal = cores' worth of time the hypervisor gave to other guests while this machine wanted it;");
    println!(
        " of capacity = masked / ({cores} cores / the step alone), the share the proxy delivers at overload, against \
         the step timed before the run and after it;"
    );
    println!(" of shared = the same against the step timed with {cores} threads at once, before the runs)");
    println!("load average after: {}", loadavg());
}
