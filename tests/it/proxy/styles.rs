//! Every camera style the ingest handles, through the whole proxy: frames
//! reach the viewer masked, at the camera's size, without metadata, never
//! as the camera's bytes, with `X-Frame-Seq` naming the camera frame.

use super::scene::{CLIP_FRAMES, Shown, check_served, fixture};
use super::{CAMERA_INTERVAL, LIMIT, TestProxy, camera, config, eventually};
use crate::support::fake_camera::{DigestAlgo, FakeCamera, Style};
use crate::support::relay::Relay;
use respectful::config::{Credentials, SourceMode};

/// Served parts checked per style.
const PARTS: usize = 12;

struct Case {
    style: Style,
    path: &'static str,
    digest: Option<(&'static str, &'static str)>,
    frames_per_connection: Option<u64>,
    /// Forward the camera's bytes in random writes of at most this many bytes.
    rechunk: Option<usize>,
    snapshot: bool,
    /// Leave the Huffman tables out of every frame, as many MJPEG cameras do.
    no_huffman_tables: bool,
}

fn case(style: Style, path: &'static str) -> Case {
    Case {
        style,
        path,
        digest: None,
        frames_per_connection: None,
        rechunk: None,
        snapshot: false,
        no_huffman_tables: false,
    }
}

/// `jpeg` without its DHT segments, which must be the standard tables (so
/// that a decoder falling back on them sees the same picture).
fn without_huffman_tables(jpeg: &[u8]) -> Vec<u8> {
    let (frame, tables) = respectful::codec::split_huffman_tables(jpeg).expect("a JPEG");
    assert_eq!(tables, respectful::codec::STANDARD_DHT_SEGMENTS, "the clip uses the standard tables");
    frame
}

async fn masked_end_to_end(case: Case) {
    let fx = fixture();
    let mut frames = fx.camera_jpegs();
    if case.no_huffman_tables {
        frames = frames.iter().map(|j| without_huffman_tables(j)).collect();
    }
    let mut builder = FakeCamera::builder().style(case.style).frames(frames).interval(CAMERA_INTERVAL);
    if let Some((user, pass)) = case.digest {
        builder = builder.digest(user, pass, DigestAlgo::Md5);
    }
    if let Some(n) = case.frames_per_connection {
        builder = builder.frames_per_connection(n);
    }
    let cam = builder.start().await;
    let relay = match case.rechunk {
        Some(max) => Some(Relay::start_rechunking(cam.addr(), max, 42).await),
        None => None,
    };
    let url = relay.as_ref().map_or_else(|| cam.url(case.path), |r| r.url(case.path));
    let mut cc = camera("cam", url);
    cc.credentials = case.digest.map(|(u, p)| Credentials::new(u, p));
    if case.snapshot {
        cc.mode = SourceMode::Snapshot { interval: CAMERA_INTERVAL };
    }
    let proxy = TestProxy::start(&config(vec![cc])).await;

    let mut viewer = proxy.stream("cam").await;
    let mut last_seq = None;
    for i in 0..PARTS {
        let part = viewer.next_within(LIMIT).await.expect("the stream goes on");
        let seq = part.seq();
        assert!(last_seq.is_none_or(|l| seq > l), "X-Frame-Seq increases: {last_seq:?} then {seq}");
        last_seq = Some(seq);
        let what = format!("{:?} part {i} (seq {seq})", case.style);
        match check_served(fx, &part.body, &what) {
            // Nothing is dropped upstream in these styles, so the ingest
            // sequence number is the camera's frame index.
            Shown::Masked(p) => assert_eq!(p, seq as usize % CLIP_FRAMES, "{what}: X-Frame-Seq names the camera frame"),
            Shown::Hold => panic!("{what}: a privacy hold from a clean camera"),
        }
    }
    // The worker counts a frame just after publishing it.
    eventually("frames_masked counts every part", || async {
        proxy.scrape().await.camera("respectful_frames_masked_total", "cam") >= PARTS as f64
    })
    .await;
    let m = proxy.scrape().await;
    for reason in ["decode", "panic", "deadline", "no_model", "no_chroma", "encode"] {
        assert_eq!(m.hold("cam", reason), 0.0, "{reason} holds");
    }
    if let Some((_, pass)) = case.digest {
        let text = proxy.metrics_text().await;
        let ready = proxy.get("/readyz").await.text().await.unwrap();
        assert!(!text.contains(pass) && !ready.contains(pass), "the password leaks");
        assert!(cam.requests().iter().any(|r| r.status == 401), "the camera asked for Digest");
    }
    if case.frames_per_connection.is_some() {
        assert!(cam.connections() >= 2, "the close-delimited stream ended and the proxy reconnected");
    }
    drop(viewer);
    proxy.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn panasonic_style_stream_is_masked() {
    masked_end_to_end(case(Style::Panasonic, "/nphMotionJpeg?Resolution=640x480&Quality=Standard")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn axis_style_stream_is_masked() {
    masked_end_to_end(case(Style::Axis, "/axis-cgi/mjpg/video.cgi?resolution=640x480")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_without_content_length_is_masked() {
    masked_end_to_end(case(Style::NoContentLength, "/video.mjpg")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_with_lying_content_length_is_masked() {
    masked_end_to_end(case(Style::LyingContentLength, "/video.mjpg")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chunked_stream_is_masked() {
    masked_end_to_end(case(Style::Chunked, "/video.mjpg")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http10_close_delimited_stream_is_masked_across_reconnects() {
    let c = Case { frames_per_connection: Some(5), ..case(Style::Http10, "/video.mjpg") };
    masked_end_to_end(c).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn digest_protected_stream_is_masked() {
    let c = Case { digest: Some(("admin", "s3cret-Pw")), ..case(Style::Axis, "/axis-cgi/mjpg/video.cgi") };
    masked_end_to_end(c).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn panasonic_stream_cut_into_random_small_writes_is_masked() {
    let c = Case { rechunk: Some(700), ..case(Style::Panasonic, "/nphMotionJpeg?Resolution=640x480") };
    masked_end_to_end(c).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chunked_stream_cut_into_random_small_writes_is_masked() {
    let c = Case { rechunk: Some(97), ..case(Style::Chunked, "/video.mjpg") };
    masked_end_to_end(c).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn polled_snapshots_are_masked() {
    let c = Case { snapshot: true, ..case(Style::Snapshot, "/SnapshotJPEG?Resolution=640x480") };
    masked_end_to_end(c).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_without_huffman_tables_are_masked() {
    let c = Case { no_huffman_tables: true, ..case(Style::Panasonic, "/nphMotionJpeg?Resolution=640x480") };
    masked_end_to_end(c).await;
}
