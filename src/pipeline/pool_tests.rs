//! The pool's scheduling: fairness, one thread per camera at a time, frames
//! in order, shutdown. Real JPEG frames through the real mask step; the
//! locator is a fake that records which frame of which camera it saw.

use super::*;
use crate::codec::default_codec;
use crate::geometry::Ellipse;
use crate::masking::{Faces, FrameContent};
use crate::metrics::Metrics;
use crate::pipeline::PipelineConfig;
use crate::pipeline::{CameraStatus, FaceLocator, Located, LocatorSlot, MaskStep, Subscriber, publish};
use bytes::Bytes;
use image::{Rgb, RgbImage};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Frame `seq` is (`BASE_WIDTH_PX` + seq) pixels wide, so the locator can tell frames apart.
const BASE_WIDTH_PX: u32 = 16;
/// Bounds every wait so a broken pool fails instead of hanging; not a speed check.
const LIMIT: Duration = Duration::from_secs(60);

/// (camera, frame seq) in the order the locators saw them, over all cameras.
type Log = Arc<Mutex<Vec<(usize, u64)>>>;

/// Makes the first `locate` call wait until the test releases it.
#[derive(Debug)]
struct Gate {
    entered: mpsc::Sender<()>,
    release: mpsc::Receiver<()>,
}

#[derive(Debug)]
struct Recorder {
    camera: usize,
    log: Log,
    gate: Option<Gate>,
    work: Duration,
}

impl FaceLocator for Recorder {
    fn locate(&mut self, image: &RgbImage, _dt_s: Option<f32>) -> Located {
        if let Some(gate) = self.gate.take() {
            gate.entered.send(()).unwrap();
            gate.release.recv().unwrap();
        }
        std::thread::sleep(self.work);
        self.log.lock().unwrap().push((self.camera, u64::from(image.width() - BASE_WIDTH_PX)));
        Located {
            faces: Faces::found_in(image.dimensions(), vec![Ellipse::new(4.0, 4.0, 2.0, 2.0)]),
            ..Located::default()
        }
    }
    fn reset(&mut self) {}
}

struct Rig {
    log: Log,
    metrics: Arc<Metrics>,
    workers: Vec<Worker>,
    subs: Vec<Subscriber>,
}

impl Rig {
    fn new() -> Rig {
        Rig { log: Log::default(), metrics: Arc::new(Metrics::new()), workers: Vec::new(), subs: Vec::new() }
    }

    /// Adds a camera whose queue holds `queue_frames`; returns its index.
    fn camera(&mut self, queue_frames: usize, gate: Option<Gate>, work: Duration) -> usize {
        let camera = self.workers.len();
        let id = format!("cam{camera}");
        let locator = Recorder { camera, log: Arc::clone(&self.log), gate, work };
        let slot: LocatorSlot = Arc::new(Mutex::new(Some(Box::new(locator) as Box<dyn FaceLocator>)));
        let (publisher, sub) = publish::channel();
        // No deadline holds: these tests are about order, not speed.
        let config = PipelineConfig { queue_frames, deadline: Duration::from_secs(3600), ..PipelineConfig::default() };
        self.workers.push(Worker {
            camera_id: id.clone(),
            step: MaskStep::new(default_codec(), &config, slot),
            config,
            publisher,
            status: Arc::new(CameraStatus::default()),
            metrics: self.metrics.camera(&id),
        });
        self.subs.push(sub);
        camera
    }

    fn start(&mut self, threads: usize) -> (MaskPool, Vec<Inbox>) {
        let pool = MaskPool::start(threads, std::mem::take(&mut self.workers)).unwrap();
        let inboxes = pool.inboxes();
        (pool, inboxes)
    }

    fn wait_for_log(&self, entries: usize) -> Vec<(usize, u64)> {
        let t = Instant::now();
        loop {
            let log = self.log.lock().unwrap().clone();
            if log.len() >= entries {
                return log;
            }
            assert!(t.elapsed() < LIMIT, "only {} of {entries} frames masked: {log:?}", log.len());
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn frame(seq: u64) -> Frame {
    let width = BASE_WIDTH_PX + seq as u32;
    let img = RgbImage::from_fn(width, 24, |x, y| Rgb([(x * 4) as u8, (y * 9) as u8, 200]));
    let jpeg = Bytes::from(default_codec().encode(&img, 90).unwrap());
    Frame { seq, captured_at: Instant::now(), connection: 0, jpeg }
}

fn gate() -> (Gate, mpsc::Receiver<()>, mpsc::Sender<()>) {
    let (entered, entered_rx) = mpsc::channel();
    let (release_tx, release) = mpsc::channel();
    (Gate { entered, release }, entered_rx, release_tx)
}

/// True once the camera's publisher is gone (its worker was dropped).
fn publisher_dropped(sub: &Subscriber) -> bool {
    let rt = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
    let mut sub = sub.clone();
    sub.mark_seen();
    rt.block_on(async { matches!(tokio::time::timeout(LIMIT, sub.next()).await, Ok(None)) })
}

#[test]
fn a_flooding_camera_cannot_starve_a_slow_one() {
    let mut rig = Rig::new();
    let (gate, entered, release) = gate();
    let flood = rig.camera(64, Some(gate), Duration::ZERO);
    let slow = rig.camera(64, None, Duration::ZERO);
    let (pool, inboxes) = rig.start(1);
    // The only thread is held inside the flooding camera's first frame...
    inboxes[flood].push(frame(1));
    entered.recv_timeout(LIMIT).unwrap();
    // ... while it queues 39 more and the slow camera 10.
    for seq in 2..=40 {
        assert!(!inboxes[flood].push(frame(seq)));
    }
    for seq in 1..=10 {
        assert!(!inboxes[slow].push(frame(seq)));
    }
    release.send(()).unwrap();
    let log = rig.wait_for_log(50);
    // Strict turns while both have frames, then the flood alone.
    let mut expected = vec![(flood, 1)];
    for seq in 1..=10 {
        expected.extend([(slow, seq), (flood, seq + 1)]);
    }
    expected.extend((12..=40).map(|seq| (flood, seq)));
    assert_eq!(log, expected);
    pool.join();
    assert_eq!(rig.subs[slow].latest().unwrap().frame.seq(), 10);
    assert_eq!(rig.subs[flood].latest().unwrap().index, 40, "every frame published once");
}

#[test]
fn a_cameras_frames_are_masked_in_order_by_one_thread_at_a_time() {
    const FRAMES: u64 = 25;
    let mut rig = Rig::new();
    let cameras: Vec<usize> = (0..3).map(|_| rig.camera(64, None, Duration::from_millis(1))).collect();
    // More threads than cameras: idle threads must not take a busy camera.
    let (pool, inboxes) = rig.start(4);
    let producers: Vec<_> = inboxes
        .iter()
        .cloned()
        .map(|inbox| {
            std::thread::spawn(move || {
                for seq in 1..=FRAMES {
                    assert!(!inbox.push(frame(seq)), "no frame may be dropped in this test");
                    std::thread::sleep(Duration::from_micros(300));
                }
            })
        })
        .collect();
    for p in producers {
        p.join().unwrap();
    }
    let log = rig.wait_for_log(3 * FRAMES as usize);
    pool.join();
    for &c in &cameras {
        let seqs: Vec<u64> = log.iter().filter(|(cam, _)| *cam == c).map(|(_, s)| *s).collect();
        assert_eq!(seqs, (1..=FRAMES).collect::<Vec<_>>(), "camera {c}: every frame once, in order");
        let last = rig.subs[c].latest().unwrap();
        assert_eq!((last.index, last.frame.seq()), (FRAMES, FRAMES));
        assert_eq!(last.frame.content(), FrameContent::Masked { ellipses: 1 });
    }
}

#[test]
fn shutdown_finishes_the_frame_in_flight_discards_the_rest_and_joins() {
    let mut rig = Rig::new();
    let (gate, entered, release) = gate();
    let held = rig.camera(8, Some(gate), Duration::ZERO);
    let other = rig.camera(8, None, Duration::ZERO);
    let (pool, inboxes) = rig.start(2);
    inboxes[held].push(frame(1));
    entered.recv_timeout(LIMIT).unwrap();
    for seq in 2..=5 {
        inboxes[held].push(frame(seq));
    }
    pool.close();
    assert!(inboxes[held].queue().is_empty(), "queued frames are discarded at close");
    assert!(!inboxes[other].push(frame(1)) && inboxes[other].queue().is_empty(), "a closed pool takes nothing");
    release.send(()).unwrap();
    pool.join();
    let last = rig.subs[held].latest().expect("the frame in flight was published");
    assert_eq!((last.index, last.frame.seq()), (1, 1));
    assert_eq!(rig.log.lock().unwrap().clone(), vec![(held, 1)]);
    assert!(rig.subs[other].latest().is_none());
    for sub in &rig.subs {
        assert!(publisher_dropped(sub), "every thread exited and dropped its cameras");
    }
}

#[test]
fn dropping_the_pool_stops_its_threads() {
    let mut rig = Rig::new();
    let cam = rig.camera(2, None, Duration::ZERO);
    let (pool, inboxes) = rig.start(0);
    assert_eq!(pool.threads(), 1, "at least one thread");
    inboxes[cam].push(frame(1));
    rig.wait_for_log(1);
    drop(pool);
    assert!(publisher_dropped(&rig.subs[cam]));
    assert!(!inboxes[cam].push(frame(2)));
}
