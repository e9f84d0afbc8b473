//! Synthetic scenes: determinism, exact truth, labels, the suite, the demo camera.
#![allow(clippy::unwrap_used)]

use respectful::codec::{DecodeLimits, default_codec};
use respectful::geometry::Ellipse;
use respectful::masking::MarkerPreset;
use respectful::sim::palette::HAT_YELLOW;
use respectful::sim::scenarios::{Cast, FEET_BELOW_FACE, Walk};
use respectful::sim::script::{BackgroundStyle, MarkerSpec, SceneScript};
use respectful::sim::{self, LABEL_BACKGROUND, LABEL_MARKER, LABEL_UNLABELED, Scene, SimFrame};

const HAT: MarkerSpec = MarkerSpec { kind: MarkerPreset::Hat, color: HAT_YELLOW, stripes: false };

/// FNV-1a over bytes: a digest that is the same on every platform.
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// A small, still scene with neutral light and no sensor noise: a hat
/// wearer standing at reference x `wearer_x` and a bystander without a marker.
fn still_scene(wearer_x: f32, with_pillar_at: Option<f32>) -> SceneScript {
    let mut c = Cast::new(320, 240, 2.0, 42, HAT, BackgroundStyle::Lab);
    c.script.background.strips = 0;
    c.script.background.specks = 0;
    c.person(Walk::start(0.0, wearer_x, 440.0, 40.0).wait(2.0), true, None, None);
    c.person(Walk::start(0.0, 520.0, 430.0, 36.0).wait(2.0), false, None, None);
    if let Some(x) = with_pillar_at {
        c.pole(x, 240.0, 90.0, 480.0, [120, 120, 120]);
    }
    let mut s = c.finish();
    s.sensor_noise = 0.0;
    s
}

fn assert_frames_equal(a: &SimFrame, b: &SimFrame) {
    assert!(a.image == b.image, "frame {} pixels differ", a.index);
    assert!(a.labels == b.labels, "frame {} labels differ", a.index);
    assert_eq!(a.face_ids, b.face_ids);
    assert_eq!(a.truth, b.truth);
}

#[test]
fn same_seed_renders_identical_frames_and_truth_in_any_order_and_thread() {
    let a = sim::scenario("crossing").unwrap();
    let b = sim::scenario("crossing").unwrap();
    let indices = [0u32, 57, 123, 359];
    let from_a: Vec<SimFrame> = indices.iter().map(|&i| a.render(i)).collect();
    // Reverse order, on other threads: random access is stateless.
    let from_b: Vec<SimFrame> = std::thread::scope(|s| {
        let handles: Vec<_> = indices
            .iter()
            .rev()
            .map(|&i| {
                let b = &b;
                s.spawn(move || b.render(i))
            })
            .collect();
        let mut v: Vec<SimFrame> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        v.reverse();
        v
    });
    for (x, y) in from_a.iter().zip(&from_b) {
        assert_frames_equal(x, y);
    }
    let other = sim::scenario_with_seed("crossing", 12345).unwrap();
    let f = other.render(123);
    assert!(f.image != from_a[2].image, "another seed must give another scene");
    assert_ne!(f.truth.faces, from_a[2].truth.faces);
}

#[test]
fn rendering_is_bit_stable_across_machines_and_builds() {
    // Pixels use only IEEE basic arithmetic and ChaCha8, so this digest is
    // the same on every platform and at every optimization level (checked
    // with debug and release builds). A deliberate change to the renderer
    // changes it: take the new value from the failure message.
    const EXPECTED: &str = "6ada16b10f45cdcc:636bce645ae87c60";
    let f = sim::scenario("lab-lighting").unwrap().render(200);
    let got = format!("{:016x}:{:016x}", fnv(f.image.as_raw()), fnv(f.labels.as_raw()));
    assert_eq!(got, EXPECTED, "lab-lighting frame 200 (image:labels digest)");
}

#[test]
fn every_scenario_renders_its_first_and_last_frame() {
    let infos = sim::scenario_infos();
    assert!(infos.len() >= 7);
    for name in sim::scenario_names() {
        let s = sim::scenario(name).unwrap();
        assert!(s.frame_count() >= 300, "{name} has {} frames", s.frame_count());
        assert_eq!(s.fps(), 10);
        if *name != "hd-crossing" {
            assert_eq!((s.width(), s.height()), (640, 480), "{name}");
        }
        for i in [0, s.frame_count() - 1] {
            let f = s.render(i);
            assert_eq!(f.image.dimensions(), (s.width(), s.height()), "{name} frame {i}");
            assert_eq!(f.labels.dimensions(), (s.width(), s.height()));
            assert_eq!(f.truth.index, Some(i as u64));
            assert_eq!(f.truth.frame, format!("{i:06}.jpg"));
        }
    }
    let hd = sim::scenario("hd-crossing").unwrap();
    assert_eq!((hd.width(), hd.height()), (1280, 720));
    assert_eq!(sim::scenario("construction-pan").unwrap().marker_kind(), MarkerPreset::Vest);
    assert!(sim::scenario("no-such-scene").is_none());
}

#[test]
fn each_scenario_has_wearers_and_a_distinct_training_clip() {
    for name in ["lab-lighting", "crossing", "construction-pan", "occlusion", "distractors"] {
        let s = sim::scenario(name).unwrap();
        let seen = (0..s.frame_count()).step_by(10).filter(|&i| !s.render(i).truth.faces.is_empty()).count();
        assert!(seen * 10 >= s.frame_count() as usize * 7 / 10, "{name}: wearers in only {seen} sampled frames");
        let train: Vec<SimFrame> = s.training_frames().take(2).collect();
        assert_eq!(train.len(), 2);
        assert!(train[0].image != s.render(0).image, "{name}: training clip must differ from the evaluation clip");
        assert!(s.training_indices().len() as u32 == sim::scenarios::TRAINING_FRAMES);
    }
}

/// Checks the truth of one frame against its face id map and geometry.
fn check_truth(f: &SimFrame) {
    let (w, h) = f.image.dimensions();
    for face in &f.truth.faces {
        let id = face.id.unwrap() as u16;
        let e = face.ellipse();
        // visible_pixels is exactly the face id map's count...
        assert_eq!(face.visible_pixels, Some(f.face_ids.count(id)), "frame {} face {id}", f.index);
        // ...and every such pixel's center lies in the face ellipse.
        for v in 0..h {
            for u in 0..w {
                if f.face_ids.get(u, v) == id {
                    assert!(e.contains(u as f32 + 0.5, v as f32 + 0.5), "frame {} pixel ({u},{v})", f.index);
                }
            }
        }
    }
    for m in &f.truth.markers {
        let frac = m.visible_fraction.unwrap();
        assert!((0.0..=1.0).contains(&frac));
    }
}

#[test]
fn truth_matches_the_face_id_map_across_the_suite() {
    for name in ["crossing", "occlusion", "construction-pan", "distractors"] {
        let s = sim::scenario(name).unwrap();
        for i in (0..s.frame_count()).step_by(37) {
            check_truth(&s.render(i));
        }
    }
}

#[test]
fn face_pixels_are_the_ellipse_minus_what_covers_it_and_are_skin() {
    let scene = Scene::new(still_scene(200.0, None), 1).unwrap();
    let f = scene.render(5);
    assert_eq!(f.truth.faces.len(), 1);
    assert_eq!(f.truth.other_faces.len(), 1);
    let face = f.truth.faces[0];
    let e = face.ellipse();
    // At 320x240 sizes scale by 0.5: face width 20 px, 26 px tall.
    assert!((face.w - 20.0).abs() < 1e-3 && (face.h - 26.0).abs() < 1e-3, "{face:?}");
    assert!((face.y - (440.0 * 0.5 - FEET_BELOW_FACE * 20.0)).abs() < 1e-3);
    // Independent count: pixel centers in the ellipse, minus those under the hat.
    let f_px = face.w;
    let hat_bottom = face.y - 0.65 * f_px + 0.13 * f_px;
    let dome = Ellipse::new(face.x, hat_bottom - 0.1 * f_px, 0.55 * f_px, 0.6 * f_px);
    let brim = Ellipse::new(face.x, hat_bottom - 0.08 * f_px, 0.8 * f_px, 0.08 * f_px);
    let mut expected = 0;
    let skin = scene.script().people[0].skin;
    let mut err = 0.0f64;
    for v in 0..240u32 {
        for u in 0..320u32 {
            let (x, y) = (u as f32 + 0.5, v as f32 + 0.5);
            let under_hat = (dome.contains(x, y) && y <= dome.y) || brim.contains(x, y);
            if e.contains(x, y) && !under_hat {
                expected += 1;
                assert_eq!(f.face_ids.get(u, v), face.id.unwrap() as u16, "pixel ({u},{v})");
                let p = f.image.get_pixel(u, v).0;
                err += (0..3).map(|k| (p[k] as f64 - skin[k] as f64).abs()).sum::<f64>() / 3.0;
            }
        }
    }
    assert!(expected > 300);
    assert_eq!(face.visible_pixels, Some(expected));
    // Skin, give or take texture, shading and the eyes and mouth.
    assert!(err / (expected as f64) < 18.0, "mean skin error {}", err / expected as f64);
    // The bystander's face is in other_faces and not in the id map.
    let other = f.truth.other_faces[0];
    assert_eq!(f.face_ids.get(other.x as u32, other.y as u32), 0);
    assert!(other.visible_pixels.unwrap() > 300);
}

#[test]
fn a_face_behind_a_pillar_has_no_visible_pixels() {
    let scene = Scene::new(still_scene(200.0, Some(200.0)), 1).unwrap();
    let f = scene.render(3);
    let face = f.truth.faces[0];
    assert_eq!(face.visible_pixels, Some(0));
    assert_eq!(f.face_ids.as_raw().iter().filter(|&&v| v != 0).count(), 0);
    assert_eq!(f.truth.markers[0].visible_fraction, Some(0.0));
    // In the suite: the occlusion scene hides a wearer completely at times.
    let s = sim::scenario("occlusion").unwrap();
    let hidden = (0..s.frame_count())
        .step_by(3)
        .map(|i| s.render(i))
        .find(|f| f.truth.faces.iter().any(|face| face.visible_pixels == Some(0) && face.x > 50.0 && face.x < 590.0));
    let hidden = hidden.expect("a wearer fully hidden behind the pillar");
    check_truth(&hidden);
}

#[test]
fn labels_mark_the_marker_white_its_edge_gray_and_the_rest_black() {
    let scene = Scene::new(still_scene(200.0, None), 1).unwrap();
    let f = scene.render(0);
    let m = f.truth.markers[0];
    assert_eq!(m.visible_fraction, Some(1.0));
    let bx = m.bbox();
    let (mut white, mut inner) = (0, 0);
    for v in 0..240u32 {
        for u in 0..320u32 {
            let (x, y) = (u as f32 + 0.5, v as f32 + 0.5);
            let label = f.labels.get_pixel(u, v).0[0];
            assert!([LABEL_MARKER, LABEL_BACKGROUND, LABEL_UNLABELED].contains(&label));
            if label == LABEL_MARKER {
                white += 1;
                assert!(bx.contains(x, y), "white label at ({u},{v}) outside the marker box {bx:?}");
                // Marker color, under neutral light.
                let p = f.image.get_pixel(u, v).0;
                assert!(p[0] > 150 && p[1] > 120 && p[2] < 90, "white label on {p:?}");
            }
            // Far from the marker box, nothing is marker or unlabeled.
            let far = x < bx.left() - 4.0 || x > bx.right() + 4.0 || y < bx.top() - 4.0 || y > bx.bottom() + 4.0;
            if far {
                assert_eq!(label, LABEL_BACKGROUND, "({u},{v})");
            }
            // The dome's core (2 px inside its edge) is white.
            let core = Ellipse::new(bx.x, bx.bottom() - 0.1 * 20.0, 0.55 * 20.0 - 2.5, 0.6 * 20.0 - 2.5);
            if core.contains(x, y) && y < core.y - 2.5 {
                inner += 1;
                assert_eq!(label, LABEL_MARKER, "dome core ({u},{v})");
            }
        }
    }
    assert!(inner > 20 && white >= inner, "white {white}, core {inner}");
}

#[test]
fn distractor_colors_are_unlabeled_not_negative() {
    let s = sim::scenario("distractors").unwrap();
    let f = s.render(0);
    let gray = f.labels.as_raw().iter().filter(|&&l| l == LABEL_UNLABELED).count();
    let white = f.labels.as_raw().iter().filter(|&&l| l == LABEL_MARKER).count();
    assert!(white > 200, "wearers' hats are labeled ({white})");
    assert!(gray > white, "strips and specks are unlabeled ({gray} gray)");
}

#[test]
fn jpeg_round_trip_keeps_size_and_truth() {
    let s = sim::scenario("crossing").unwrap();
    let mut f = s.render(40);
    let before = f.clone();
    let jpeg = f.compress(default_codec(), sim::CAMERA_JPEG_QUALITY).unwrap();
    assert_eq!(f.image.dimensions(), before.image.dimensions());
    assert!(f.image != before.image, "compression is lossy");
    assert_eq!(f.truth, before.truth);
    let back = default_codec().decode(&jpeg, &DecodeLimits::default()).unwrap();
    assert_eq!(back.image, f.image, "the frame is exactly what the JPEG decodes to");
    let mean_err = before.image.as_raw().iter().zip(f.image.as_raw()).map(|(a, b)| a.abs_diff(*b) as u64).sum::<u64>()
        as f64
        / f.image.as_raw().len() as f64;
    assert!(mean_err < 6.0, "camera quality, not mush: mean error {mean_err}");
}

/// The simulated camera encodes the same bytes whichever decoder the build
/// uses, so the default and `turbojpeg` builds are measured on one input
/// and differ only in their decoding (the suite once mixed the two
/// encoders' artefacts into a "decoder" difference).
#[test]
fn the_camera_bytes_do_not_depend_on_the_build_codec() {
    let s = sim::scenario("crossing").unwrap();
    let mut pure = s.render(40);
    let mut build = pure.clone();
    let from_pure = pure.compress(&respectful::codec::ZuneCodec, sim::CAMERA_JPEG_QUALITY).unwrap();
    let from_build = build.compress(default_codec(), sim::CAMERA_JPEG_QUALITY).unwrap();
    assert!(from_build == from_pure, "{} encoded other bytes than the camera", default_codec().name());
    assert_eq!(from_build, sim::camera_jpeg(&s.render(40).image, sim::CAMERA_JPEG_QUALITY).unwrap());
}

#[test]
fn truth_lines_round_trip_through_jsonl() {
    let s = sim::scenario("occlusion").unwrap();
    let truths: Vec<_> = (0..20).map(|i| s.render(i * 15).truth).collect();
    let mut buf = Vec::new();
    for t in &truths {
        sim::write_truth_line(&mut buf, t).unwrap();
    }
    assert_eq!(sim::read_truth_jsonl(buf.as_slice()).unwrap(), truths);
    let first = String::from_utf8(buf).unwrap().lines().next().unwrap().to_owned();
    for key in ["\"frame\"", "\"faces\"", "\"other_faces\"", "\"markers\"", "\"ignore\"", "\"width\""] {
        assert!(first.contains(key), "{first}");
    }
}

#[test]
fn scripts_are_validated_with_named_errors() {
    let mut s = still_scene(200.0, None);
    s.people[1].face_width_px = f32::NAN;
    let e = Scene::new(s, 1).unwrap_err().to_string();
    assert!(e.contains("person 1"), "{e}");
    let mut s = still_scene(200.0, None);
    s.background.world_width = 100;
    assert!(Scene::new(s, 1).unwrap_err().to_string().contains("world"));
    let mut s = still_scene(200.0, None);
    s.width = 100_000;
    assert!(Scene::new(s, 1).is_err());
}

mod camera {
    use super::*;
    use respectful::sim::camera::{AXIS_CONTENT_TYPE, DemoCamera, PANASONIC_CONTENT_TYPE};
    use std::sync::Arc;
    use std::time::Duration;
    use tokio_util::sync::CancellationToken;

    /// Hang guard for network reads (not a timing assertion).
    const GUARD: Duration = Duration::from_secs(30);

    /// Reads `n` parts delimited by `--myboundary` lines; returns each
    /// part's headers (lowercased) and body.
    async fn read_parts(resp: reqwest::Response, n: usize) -> Vec<(String, Vec<u8>)> {
        use futures_util::StreamExt;
        let mut stream = resp.bytes_stream();
        let mut buf: Vec<u8> = Vec::new();
        let mut out = Vec::new();
        while out.len() < n {
            // Try to parse a complete part from the buffer.
            if let Some((headers, body, used)) = parse_part(&buf) {
                out.push((headers, body));
                buf.drain(..used);
                continue;
            }
            let chunk = tokio::time::timeout(GUARD, stream.next()).await.expect("stream stalled");
            buf.extend_from_slice(&chunk.expect("stream ended early").unwrap());
        }
        out
    }

    fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
        hay.windows(needle.len()).position(|w| w == needle)
    }

    fn parse_part(buf: &[u8]) -> Option<(String, Vec<u8>, usize)> {
        let start = find(buf, b"--myboundary\r\n")?;
        assert_eq!(start, 0, "parts follow each other with nothing in between");
        let head_end = find(buf, b"\r\n\r\n")?;
        let headers = String::from_utf8(buf[14..head_end].to_vec()).unwrap().to_ascii_lowercase();
        let len: usize = headers
            .lines()
            .find_map(|l| l.strip_prefix("content-length:"))
            .expect("every part has a content-length")
            .trim()
            .parse()
            .unwrap();
        let body_start = head_end + 4;
        if buf.len() < body_start + len + 2 {
            return None;
        }
        assert_eq!(&buf[body_start + len..body_start + len + 2], b"\r\n");
        Some((headers, buf[body_start..body_start + len].to_vec(), body_start + len + 2))
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn serves_panasonic_and_axis_mjpeg_to_two_clients_and_stops_on_shutdown() {
        let scene = Arc::new(sim::scenario("demo").unwrap().scene().clone());
        let shutdown = CancellationToken::new();
        let cam = DemoCamera::start("127.0.0.1:0".parse().unwrap(), scene, shutdown.clone()).await.unwrap();
        let base = format!("http://{}", cam.addr());
        let client = reqwest::Client::new();

        let pana = client.get(format!("{base}/nphMotionJpeg?Resolution=640x480&Quality=Standard")).send();
        let axis = client.get(format!("{base}/axis-cgi/mjpg/video.cgi")).send();
        let (pana, axis) = tokio::join!(pana, axis);
        let (pana, axis) = (pana.unwrap(), axis.unwrap());
        assert_eq!(pana.status(), 200);
        assert_eq!(pana.headers()["content-type"], PANASONIC_CONTENT_TYPE);
        assert_eq!(axis.headers()["content-type"], AXIS_CONTENT_TYPE);
        assert!(PANASONIC_CONTENT_TYPE.ends_with("boundary=--myboundary"));

        let (pana_parts, axis_parts) = tokio::join!(read_parts(pana, 3), read_parts(axis, 3));
        for (headers, jpeg) in pana_parts.iter().chain(&axis_parts) {
            assert!(headers.contains("content-type: image/jpeg"), "{headers}");
            let img = default_codec().decode(jpeg, &DecodeLimits::default()).expect("a valid JPEG");
            assert_eq!(img.image.dimensions(), (640, 480));
        }
        // Panasonic's part headers are spelled its way.
        let raw = client.get(format!("{base}/nphMotionJpeg")).send().await.unwrap();
        let mut first = Vec::new();
        {
            use futures_util::StreamExt;
            let mut s = raw.bytes_stream();
            while first.len() < 60 {
                first.extend_from_slice(&tokio::time::timeout(GUARD, s.next()).await.unwrap().unwrap().unwrap());
            }
        }
        assert!(first.starts_with(b"--myboundary\r\nContent-length: "), "{:?}", String::from_utf8_lossy(&first[..60]));

        let snap = client.get(format!("{base}/SnapshotJPEG?Resolution=640x480")).send().await.unwrap();
        assert_eq!(snap.headers()["content-type"], "image/jpeg");
        let bytes = snap.bytes().await.unwrap();
        assert_eq!(default_codec().decode(&bytes, &DecodeLimits::default()).unwrap().image.width(), 640);
        assert_eq!(client.get(format!("{base}/nope")).send().await.unwrap().status(), 404);

        // An open stream ends when the camera shuts down.
        let open = client.get(format!("{base}/axis-cgi/mjpg/video.cgi")).send().await.unwrap();
        let (started_tx, started) = tokio::sync::oneshot::channel();
        let reader = tokio::spawn(async move {
            use futures_util::StreamExt;
            let mut s = open.bytes_stream();
            let mut n = 0usize;
            let mut started_tx = Some(started_tx);
            while let Some(Ok(chunk)) = s.next().await {
                n += chunk.len();
                if let Some(tx) = started_tx.take() {
                    let _ = tx.send(());
                }
            }
            n
        });
        tokio::time::timeout(GUARD, started).await.expect("stream started").unwrap();
        let counts = cam.counts();
        assert!(counts.frames_rendered >= 1 && counts.parts_sent >= 7, "{counts:?}");
        shutdown.cancel();
        let received = tokio::time::timeout(GUARD, reader).await.expect("stream ends on shutdown").unwrap();
        assert!(received > 0);
        tokio::time::timeout(GUARD, cam.join()).await.expect("server stops").unwrap();
    }
}

#[test]
fn sim_command_writes_frames_truth_and_training_labels() {
    let exe = env!("CARGO_BIN_EXE_respectful");
    let list = std::process::Command::new(exe).args(["sim", "--list"]).output().unwrap();
    assert!(list.status.success());
    let text = String::from_utf8(list.stdout).unwrap();
    for name in sim::scenario_names() {
        assert!(text.lines().any(|l| l.starts_with(name)), "{name} missing from:\n{text}");
    }
    let dir = std::env::temp_dir().join(format!("respectful-sim-cli-{}", std::process::id()));
    let out = std::process::Command::new(exe)
        .args(["sim", "--scenario", "occlusion", "--frames", "4", "--train-frames", "2", "--jpeg-quality", "80"])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth =
        sim::read_truth_jsonl(std::io::BufReader::new(std::fs::File::open(dir.join("truth.jsonl")).unwrap())).unwrap();
    assert_eq!(truth.len(), 4);
    let s = sim::scenario("occlusion").unwrap();
    for t in &truth {
        assert_eq!(*t, s.render(t.index.unwrap() as u32).truth, "the file holds the scenario's truth");
        let jpeg = std::fs::read(dir.join("frames").join(&t.frame)).unwrap();
        assert_eq!(default_codec().decode(&jpeg, &DecodeLimits::default()).unwrap().image.dimensions(), (640, 480));
    }
    let train = sim::read_truth_jsonl(std::io::BufReader::new(
        std::fs::File::open(dir.join("train").join("truth.jsonl")).unwrap(),
    ))
    .unwrap();
    assert_eq!(train.len(), 2);
    for t in &train {
        let png = dir.join("train").join("labels").join(t.frame.replace(".jpg", ".png"));
        let mask = image::open(&png).unwrap();
        assert_eq!(mask.color(), image::ColorType::L8, "labels are single-channel");
        let mask = mask.to_luma8();
        assert!(mask.as_raw().iter().all(|v| [LABEL_MARKER, LABEL_BACKGROUND, LABEL_UNLABELED].contains(v)));
        assert!(dir.join("train").join("frames").join(&t.frame).exists());
    }
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("scenario.json")).unwrap()).unwrap();
    assert_eq!(meta["marker"], "hat");
    assert_eq!(meta["jpeg_quality"], 80);
    let bad = std::process::Command::new(exe).args(["sim", "--scenario", "nope", "--out"]).arg(&dir).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown scenario"));
    std::fs::remove_dir_all(&dir).ok();
}
