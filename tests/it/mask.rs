//! `respectful mask` on sequences through the real binary: a simulated
//! crossing (paper 10.1.2) as a directory of frames, as concatenated JPEGs
//! and as a captured multipart body; tracking, seeds, `--static`,
//! `--paper`, size changes and bad inputs.

use respectful::masking::ellipse_coverage;
use respectful::sim::{FaceTruth, FrameTruth, read_truth_jsonl};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const FRAMES: usize = 30;
const BOUNDARY: &str = "myboundary";

fn respectful(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_respectful")).args(args).output().expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The simulated clip, its truth, a model trained on the scene's training
/// clip, and the clip as two kinds of MJPEG file; made once per test binary.
struct Clip {
    dir: PathBuf,
    frames: PathBuf,
    jpegs: Vec<Vec<u8>>,
    truth: Vec<FrameTruth>,
    model: PathBuf,
    concat: PathBuf,
    multipart: PathBuf,
}

fn multipart_body(jpegs: &[Vec<u8>]) -> Vec<u8> {
    let mut body = Vec::new();
    for j in jpegs {
        let head = format!("--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n", j.len());
        body.extend_from_slice(head.as_bytes());
        body.extend_from_slice(j);
        body.extend_from_slice(b"\r\n");
    }
    body
}

fn clip() -> &'static Clip {
    static CLIP: OnceLock<Clip> = OnceLock::new();
    CLIP.get_or_init(|| {
        // Under target/tmp, cleared at the start of each run.
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("it-mask");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let sim = dir.join("sim");
        let n = FRAMES.to_string();
        let out =
            respectful(&["sim", "--scenario", "crossing", "--frames", &n, "--train-frames", "4", "--out", s(&sim)]);
        assert!(out.status.success(), "{}", text(&out.stderr));

        let mut train: Vec<String> = Vec::new();
        for entry in std::fs::read_dir(sim.join("train/frames")).unwrap() {
            let image = entry.unwrap().path();
            let mask = sim.join("train/labels").join(image.file_name().unwrap()).with_extension("png");
            train.extend(["--image".into(), s(&image).into(), "--mask".into(), s(&mask).into()]);
        }
        let model = dir.join("model.json");
        let args: Vec<&str> = ["train"].into_iter().chain(train.iter().map(String::as_str)).collect();
        let out = respectful(&[&args[..], &["--out", s(&model)]].concat());
        assert!(out.status.success(), "{}", text(&out.stderr));

        let frames = sim.join("frames");
        let mut names: Vec<PathBuf> = std::fs::read_dir(&frames).unwrap().map(|e| e.unwrap().path()).collect();
        names.sort();
        let jpegs: Vec<Vec<u8>> = names.iter().map(|p| std::fs::read(p).unwrap()).collect();
        assert_eq!(jpegs.len(), FRAMES);
        let concat = dir.join("crossing.mjpeg");
        std::fs::write(&concat, jpegs.concat()).unwrap();
        let multipart = dir.join("capture.mjpeg");
        std::fs::write(&multipart, multipart_body(&jpegs)).unwrap();
        let truth = read_truth_jsonl(std::io::BufReader::new(std::fs::File::open(sim.join("truth.jsonl")).unwrap()));
        Clip { dir, frames, jpegs, truth: truth.unwrap(), model, concat, multipart }
    })
}

/// A fresh directory under the clip's.
fn scratch(name: &str) -> PathBuf {
    let d = clip().dir.join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A successful run's stderr and JSON lines.
struct Run {
    stderr: String,
    lines: Vec<Value>,
}

/// `mask --model M INPUTS... --out DIR/out --json DIR/frames.jsonl EXTRA...`, which must succeed.
fn mask_ok(dir: &Path, inputs: &[&Path], extra: &[&str]) -> Run {
    let out = mask(dir, inputs, extra);
    let stderr = text(&out.stderr);
    assert!(out.status.success(), "{inputs:?} {extra:?}: {stderr}");
    let json = std::fs::read_to_string(dir.join("frames.jsonl")).unwrap();
    Run { stderr, lines: json.lines().map(|l| serde_json::from_str(l).unwrap()).collect() }
}

fn mask(dir: &Path, inputs: &[&Path], extra: &[&str]) -> Output {
    let (out_dir, json) = (dir.join("out"), dir.join("frames.jsonl"));
    let mut args = vec!["mask", "--model", s(&clip().model)];
    args.extend(inputs.iter().map(|p| s(p)));
    args.extend(["--out", s(&out_dir), "--json", s(&json)]);
    args.extend(extra);
    respectful(&args)
}

/// Runs a command that must fail cleanly; returns its stderr.
fn mask_fails(dir: &Path, inputs: &[&Path], extra: &[&str]) -> String {
    let out = mask(dir, inputs, extra);
    let stderr = text(&out.stderr);
    assert!(!out.status.success(), "{inputs:?} {extra:?} succeeded: {}", text(&out.stdout));
    assert!(!stderr.contains("panicked"), "{inputs:?} panicked: {stderr}");
    stderr
}

/// The clip's directory masked with `--seed 7`, shared by the tests that compare against it.
fn seeded() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| mask_ok(&scratch("seeded-dir"), &[&clip().frames], &["--seed", "7"]))
}

/// The line without its `frame` name.
fn without_name(line: &Value) -> Value {
    let mut v = line.clone();
    v.as_object_mut().unwrap().remove("frame");
    v
}

fn ellipses(line: &Value) -> Vec<respectful::geometry::Ellipse> {
    serde_json::from_value(line["ellipses"].clone()).unwrap()
}

/// The hat preset's ellipses for the boxes of a JSON line's `tracks` or
/// `markers`, in order.
fn hat_covers(boxes: &Value) -> Vec<respectful::geometry::Ellipse> {
    let hat = respectful::masking::MarkerPreset::Hat.mapping();
    let f = |b: &Value, k: &str| b[k].as_f64().unwrap() as f32;
    let boxes = boxes.as_array().unwrap().iter();
    boxes
        .flat_map(|b| {
            hat.face_ellipses(&respectful::geometry::MarkerBox::new(f(b, "x"), f(b, "y"), f(b, "w"), f(b, "h")))
        })
        .collect()
}

/// The face's pixels: those whose centers lie in the ellipse inscribed in
/// its box (docs/truth-format.md).
fn face_pixels(face: &FaceTruth, width: u32, height: u32) -> Vec<(u32, u32)> {
    let (rx, ry) = (face.w / 2.0, face.h / 2.0);
    let mut out = Vec::new();
    for v in 0..height {
        for u in 0..width {
            let (dx, dy) = ((u as f32 + 0.5 - face.x) / rx, (v as f32 + 0.5 - face.y) / ry);
            if dx * dx + dy * dy <= 1.0 {
                out.push((u, v));
            }
        }
    }
    out
}

/// Per frame, the worst covered fraction of a visible wearer's face.
fn worst_face_coverage(lines: &[Value], truth: &[FrameTruth]) -> Vec<f32> {
    lines
        .iter()
        .zip(truth)
        .map(|(line, t)| {
            let (w, h) = (line["width"].as_u64().unwrap() as u32, line["height"].as_u64().unwrap() as u32);
            let covered = ellipse_coverage(w, h, &ellipses(line));
            t.faces
                .iter()
                .filter(|f| f.visible_pixels != Some(0))
                .map(|f| {
                    let px = face_pixels(f, w, h);
                    px.iter().filter(|&&(u, v)| covered[(v * w + u) as usize]).count() as f32 / px.len() as f32
                })
                .fold(1.0, f32::min)
        })
        .collect()
}

#[test]
fn a_directory_and_both_mjpeg_forms_give_the_same_masked_sequence() {
    let c = clip();
    let dir_run = seeded();
    let concat_dir = scratch("seeded-concat");
    let concat_run = mask_ok(&concat_dir, &[&c.concat], &["--seed", "7"]);
    let multipart_run = mask_ok(&scratch("seeded-multipart"), &[&c.multipart], &["--seed", "7"]);

    assert_eq!(dir_run.lines.len(), FRAMES);
    for (i, line) in dir_run.lines.iter().enumerate() {
        assert_eq!(line["frame"], format!("{i:06}.jpg"));
        assert_eq!(line["index"], i);
        assert_eq!(concat_run.lines[i]["frame"], format!("crossing-{i:06}.jpg"));
        assert_eq!(multipart_run.lines[i]["frame"], format!("capture-{i:06}.jpg"));
        // Same pixels, same seed: the same markers, tracks and ellipses, in three processes.
        assert_eq!(without_name(line), without_name(&concat_run.lines[i]), "frame {i}");
        assert_eq!(without_name(line), without_name(&multipart_run.lines[i]), "frame {i}");
    }
    for i in 0..FRAMES {
        assert!(concat_dir.join(format!("out/crossing-{i:06}.jpg")).is_file(), "frame {i} written");
    }

    // Tracks: the two wearers get filters 1 and 2 and keep them until they
    // meet (past the middle of the clip); after the crossing two filters
    // follow them again (paper 10.1.2).
    let filters = |line: &Value| -> Vec<u64> {
        let tracks = line["tracks"].as_array().unwrap();
        tracks.iter().filter(|t| t["kind"] == "filter").map(|t| t["id"].as_u64().unwrap()).collect()
    };
    for line in &dir_run.lines[..FRAMES / 2] {
        assert_eq!(filters(line), vec![1, 2], "{line}");
    }
    assert!(filters(&dir_run.lines[FRAMES - 1]).len() >= 2, "{}", dir_run.lines[FRAMES - 1]);
    for line in &dir_run.lines {
        for t in line["tracks"].as_array().unwrap() {
            for key in ["x", "y", "w", "h", "confidence"] {
                assert!(t[key].is_f64(), "track field {key}: {t}");
            }
            let kind = t["kind"].as_str().unwrap();
            assert!(["filter", "held", "detection", "bridge"].contains(&kind), "{t}");
            assert_eq!(t["id"] == 0, kind == "detection" || kind == "bridge", "{t}");
        }
        // The hat preset's cover of each track: its face ellipse and its box
        // (and the top's face for a box taller than two hats).
        assert_eq!(ellipses(line).len(), hat_covers(&line["tracks"]).len(), "{line}");
    }

    // Faces per truth.jsonl: fully covered in most frames (the misses are a
    // few edge pixels while the wearers cross), never largely visible.
    let worst = worst_face_coverage(&dir_run.lines, &c.truth);
    let full = worst.iter().filter(|&&w| w >= 1.0).count();
    assert!(worst.iter().all(|&w| w >= 0.9), "worst face coverage per frame: {worst:?}");
    assert!(full >= FRAMES * 4 / 5, "every face fully covered in only {full} frames: {worst:?}");

    // The written images are the masked ones: face centers are black.
    for (i, t) in c.truth.iter().enumerate() {
        let img = image::load_from_memory(&std::fs::read(concat_dir.join(format!("out/crossing-{i:06}.jpg"))).unwrap())
            .unwrap()
            .to_rgb8();
        for f in t.faces.iter().filter(|f| f.visible_pixels != Some(0)) {
            let p = img.get_pixel(f.x as u32, f.y as u32).0;
            assert!(p.iter().all(|&c| c < 40), "frame {i}: face center {p:?} is not masked");
        }
    }
}

#[test]
fn seeds_change_tracks_but_not_markers_and_static_has_no_tracks() {
    let c = clip();
    let seeded = seeded();
    let other = mask_ok(&scratch("seed-8"), &[&c.frames], &["--seed", "8"]);
    let stat = mask_ok(&scratch("static"), &[&c.frames], &["--static"]);
    assert_eq!(other.lines.len(), FRAMES);
    let differing = seeded.lines.iter().zip(&other.lines).filter(|(a, b)| a["tracks"] != b["tracks"]).count();
    assert!(differing > FRAMES / 2, "another seed changed the tracks of only {differing} frames");
    for ((a, b), st) in seeded.lines.iter().zip(&other.lines).zip(&stat.lines) {
        // Phase B does not depend on the seed or on tracking.
        assert_eq!(a["markers"], b["markers"]);
        assert_eq!(a["markers"], st["markers"]);
        assert_eq!(st["tracks"], Value::Array(vec![]), "{st}");
        assert_eq!(ellipses(st).len(), hat_covers(&st["markers"]).len(), "{st}");
    }
}

#[test]
fn a_size_change_restarts_tracking_and_paper_mode_has_no_extensions() {
    let c = clip();
    let dir = scratch("sizes");
    let mut inputs = Vec::new();
    for i in 0..6 {
        let path = dir.join(format!("f{i}.png"));
        let img = image::load_from_memory(&c.jpegs[i]).unwrap().to_rgb8();
        let img = if i < 4 { img } else { image::imageops::resize(&img, 320, 240, image::imageops::Triangle) };
        img.save(&path).unwrap();
        inputs.push(path);
    }
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let run = mask_ok(&dir, &refs, &["--sequence", "--paper"]);
    assert_eq!(run.lines.len(), 6);
    let resets: Vec<bool> = run.lines.iter().map(|l| l.get("tracker_reset") == Some(&Value::Bool(true))).collect();
    assert_eq!(resets, [false, false, false, false, true, false]);
    assert!(run.stderr.contains("f4.png") && run.stderr.contains("from 640x480 to 320x240"), "{}", run.stderr);
    assert_eq!(run.lines[4]["width"], 320);
    for line in &run.lines {
        assert_eq!(line["frame"].as_str().map(|f| f.ends_with(".png")), Some(true));
        let tracks = line["tracks"].as_array().unwrap();
        assert!(!tracks.is_empty(), "{line}");
        // The paper's tracker: filters only (no hold, no detection boxes, no bridges).
        assert!(tracks.iter().all(|t| t["kind"] == "filter"), "{line}");
    }
    let max_id = |l: &Value| l["tracks"].as_array().unwrap().iter().map(|t| t["id"].as_u64().unwrap()).max();
    let min_id = |l: &Value| l["tracks"].as_array().unwrap().iter().map(|t| t["id"].as_u64().unwrap()).min();
    assert!(min_id(&run.lines[4]) > max_id(&run.lines[3]), "new filters after the reset: {}", run.lines[4]);
}

#[test]
fn a_truncated_mjpeg_stops_after_the_last_whole_frame_or_is_skipped() {
    let c = clip();
    let whole: usize = c.jpegs[..3].iter().map(Vec::len).sum();
    let cut_len = whole + c.jpegs[3].len() / 2;

    let dir = scratch("cut-concat");
    let cut = dir.join("cut.mjpeg");
    std::fs::write(&cut, &c.jpegs.concat()[..cut_len]).unwrap();
    let err = mask_fails(&dir, &[&cut], &[]);
    assert!(err.contains("cut.mjpeg frame 3") && err.contains("truncated"), "{err}");
    assert!(err.contains(&format!("byte offset {whole}")), "{err}");
    assert!(dir.join("out/cut-000002.jpg").is_file());
    assert!(!dir.join("out/cut-000003.jpg").exists(), "a frame that was never masked is never written");
    let run = mask_ok(&dir, &[&cut], &["--skip-bad", "--frame-format", "png"]);
    assert_eq!(run.lines.len(), 3);
    assert!(run.stderr.contains("skipped") && run.stderr.contains("cut.mjpeg frame 3"), "{}", run.stderr);
    assert!(dir.join("out/cut-000002.png").is_file());

    let dir = scratch("cut-multipart");
    let cut = dir.join("cut-capture.mjpeg");
    let body = multipart_body(&c.jpegs[..4]);
    std::fs::write(&cut, &body[..body.len() - c.jpegs[3].len() / 2]).unwrap();
    let err = mask_fails(&dir, &[&cut], &[]);
    assert!(err.contains("cut-capture.mjpeg frame 3") && err.contains("truncated"), "{err}");
    assert!(!dir.join("out/cut-capture-000003.jpg").exists());

    // A part that is not a JPEG keeps its slot, so later names match the stream.
    let mut body = multipart_body(&[c.jpegs[0].clone(), b"<html>oops</html>".to_vec(), c.jpegs[1].clone()]);
    body.extend_from_slice(format!("--{BOUNDARY}--\r\nepilogue\r\n").as_bytes());
    std::fs::write(&cut, body).unwrap();
    let run = mask_ok(&dir, &[&cut], &["--skip-bad"]);
    let names: Vec<&str> = run.lines.iter().map(|l| l["frame"].as_str().unwrap()).collect();
    assert_eq!(names, ["cut-capture-000000.jpg", "cut-capture-000002.jpg"]);
    assert!(run.stderr.contains("cut-capture.mjpeg frame 1") && run.stderr.contains("not a JPEG"), "{}", run.stderr);
    assert!(run.stderr.contains("note:") && run.stderr.contains("outside any part"), "{}", run.stderr);
}

#[test]
fn a_corrupt_frame_in_a_directory_stops_the_run_or_is_skipped() {
    let c = clip();
    let dir = scratch("corrupt-dir");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for i in 0..4 {
        let bytes: &[u8] = if i == 2 { b"\xFF\xD8 not really a JPEG" } else { &c.jpegs[i] };
        std::fs::write(frames.join(format!("{i:06}.jpg")), bytes).unwrap();
    }
    std::fs::write(frames.join("notes.txt"), "not a frame").unwrap();
    let err = mask_fails(&dir, &[&frames], &[]);
    assert!(err.contains("000002.jpg (frame 2 of") && err.contains("--skip-bad"), "{err}");
    assert!(err.contains("ignoring 1 entry") && err.contains("notes.txt"), "{err}");
    assert!(dir.join("out/000001.jpg").is_file() && !dir.join("out/000002.jpg").exists());

    let run = mask_ok(&dir, &[&frames], &["--skip-bad"]);
    let indices: Vec<u64> = run.lines.iter().map(|l| l["index"].as_u64().unwrap()).collect();
    assert_eq!(indices, [0, 1, 3], "the skipped frame keeps its index");
    assert!(run.stderr.contains("skipped") && run.stderr.contains("000002.jpg"), "{}", run.stderr);
    assert!(!dir.join("out/000002.jpg").exists(), "a skipped frame is never written");
    // Tracking went on across the gap.
    assert!(run.lines[2]["tracks"].as_array().unwrap().iter().any(|t| t["id"] == 1), "{}", run.lines[2]);
}

#[test]
fn unusable_inputs_fail_before_any_work() {
    let dir = scratch("unusable");
    let out_dir = dir.join("out");
    let garbage = dir.join("garbage.mjpeg");
    std::fs::write(&garbage, (0..5000u32).map(|i| (i * 7919 % 251) as u8).collect::<Vec<u8>>()).unwrap();
    let err = mask_fails(&dir, &[&garbage], &[]);
    assert!(err.contains("garbage.mjpeg") && err.contains("not a JPEG or PNG image, nor an MJPEG stream"), "{err}");

    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = mask_fails(&dir, &[&empty], &[]);
    assert!(err.contains("empty") && err.contains("no JPEG or PNG frames"), "{err}");

    let err = mask_fails(&dir, &[&clip().frames], &["--sequence"]);
    assert!(err.contains("--sequence takes image files"), "{err}");
    let err = mask_fails(&dir, &[&clip().concat], &["--fps", "0"]);
    assert!(err.contains("--fps"), "{err}");
    let err = mask_fails(&dir, &[&dir.join("missing.mjpeg")], &[]);
    assert!(err.contains("missing.mjpeg"), "{err}");
    assert!(!out_dir.exists(), "nothing is written for unusable inputs");

    let frames = &clip().frames;
    let json = dir.join("x.jsonl");
    let args = ["mask", "--model", s(&clip().model), s(frames), "--out", s(frames), "--json", s(&json)];
    let out = respectful(&args);
    let err = text(&out.stderr);
    assert!(!out.status.success() && err.contains("refusing to overwrite"), "{err}");
}

/// A respectful.toml with one camera `yard` (never contacted) using the
/// clip's model, with `extra` appended to its table.
fn yard_config(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("respectful.toml");
    let text = format!(
        "[[camera]]\nid = \"yard\"\nurl = \"http://127.0.0.1:9/nphMotionJpeg\"\nmodel = {:?}\n{extra}",
        s(&clip().model)
    );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn config_gives_the_cameras_face_mapping_color_seed_and_parameters() {
    let dir = scratch("config");
    let config = yard_config(
        &dir,
        "marker = \"custom\"\n[camera.face]\noffset_x = 0.0\noffset_y = 2.0\nradius_x = 1.0\nradius_y = 1.5\n\
         [camera.pipeline]\nmask_color = \"#ff00ff\"\nseed = 7\n",
    );
    let (out_dir, json) = (dir.join("out"), dir.join("frames.jsonl"));
    let run = |extra: &[&str]| {
        let mut args = vec!["mask", "--config", s(&config), s(&clip().frames), "--out", s(&out_dir)];
        args.extend(["--json", s(&json)]);
        args.extend(extra);
        let out = respectful(&args);
        assert!(out.status.success(), "{extra:?}: {}", text(&out.stderr));
        let lines: Vec<Value> =
            std::fs::read_to_string(&json).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let _ = std::fs::remove_dir_all(&out_dir);
        lines
    };
    // No --model: the camera's. Its custom face mapping places every ellipse.
    let lines = run(&[]);
    assert_eq!(lines.len(), FRAMES);
    let mut painted = 0;
    for line in &lines {
        let tracks = line["tracks"].as_array().unwrap();
        let ell = ellipses(line);
        assert_eq!(ell.len(), tracks.len(), "{line}");
        for (e, t) in ell.iter().zip(tracks) {
            let f = |k: &str| t[k].as_f64().unwrap() as f32;
            let (x, y, w, h) = (f("x"), f("y"), f("w"), f("h"));
            assert!((e.x - x).abs() < 1e-3 && (e.y - (y + 2.0 * h)).abs() < 1e-2, "{e:?} from {t}");
            assert!((e.rx - w).abs() < 1e-3 && (e.ry - 1.5 * h).abs() < 1e-2, "{e:?} from {t}");
        }
        painted += ell.len();
    }
    assert!(painted > FRAMES, "the wearers were found: {painted} ellipses");
    // The camera's seed: the same output as `--model M --seed 7` with that mapping.
    let seeded_tracks: Vec<&Value> = seeded().lines.iter().map(|l| &l["tracks"]).collect();
    let config_tracks: Vec<&Value> = lines.iter().map(|l| &l["tracks"]).collect();
    assert_eq!(config_tracks, seeded_tracks, "tracks follow the camera's seed 7");

    // The camera's mask color, in the written images at the ellipses' centers.
    let mut args = vec!["mask", "--config", s(&config), s(&clip().frames), "--out", s(&out_dir)];
    args.extend(["--json", s(&json), "--static"]);
    let out = respectful(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let mut checked = 0;
    for l in std::fs::read_to_string(&json).unwrap().lines() {
        let line: Value = serde_json::from_str(l).unwrap();
        let img = image::open(out_dir.join(line["frame"].as_str().unwrap())).unwrap().to_rgb8();
        for e in ellipses(&line) {
            if e.x >= 0.0 && e.y >= 0.0 && (e.x as u32) < img.width() && (e.y as u32) < img.height() {
                let px = img.get_pixel(e.x as u32, e.y as u32).0;
                assert!(px[0] > 200 && px[1] < 60 && px[2] > 200, "magenta at {e:?}, got {px:?}");
                checked += 1;
            }
        }
    }
    assert!(checked > 0);
    let _ = std::fs::remove_dir_all(&out_dir);

    // Flags given explicitly win over the camera's.
    let lines = run(&["--marker", "hat", "--seed", "3"]);
    for line in &lines {
        let got = ellipses(line);
        let want = hat_covers(&line["tracks"]);
        assert_eq!(got.len(), want.len(), "{line}");
        for (e, want) in got.iter().zip(&want) {
            assert!((e.y - want.y).abs() < 1e-2 && (e.ry - want.ry).abs() < 1e-2, "{e:?}, want {want:?}: {line}");
        }
    }

    // The camera's detector parameters: a larger zeta_1 finds fewer markers.
    let markers = |lines: &[Value]| lines.iter().map(|l| l["markers"].as_array().unwrap().len()).sum::<usize>();
    let strict = yard_config(&dir, "[camera.detector]\nmin_marker_pixels = 1500.0\n");
    let mut args = vec!["mask", "--config", s(&strict), s(&clip().frames), "--out", s(&out_dir)];
    args.extend(["--json", s(&json)]);
    let out = respectful(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines: Vec<Value> =
        std::fs::read_to_string(&json).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(markers(&lines) < markers(&seeded().lines) / 2, "{} vs {}", markers(&lines), markers(&seeded().lines));
}

#[test]
fn config_errors_name_the_file_and_camera() {
    let dir = scratch("config-errors");
    let config = yard_config(&dir, "");
    let out_dir = dir.join("out");
    let fails = |args: &[&str]| {
        let out = respectful(args);
        let err = text(&out.stderr);
        assert!(!out.status.success() && !err.contains("panicked"), "{args:?}: {err}");
        err
    };
    let err = fails(&["mask", "--config", s(&config), "--camera", "gate", s(&clip().frames), "--out", s(&out_dir)]);
    assert!(err.contains("respectful.toml") && err.contains("\"gate\"") && err.contains("yard"), "{err}");
    let bad = yard_config(&dir, "[camera.tracker]\nparticels = 10\n");
    let err = fails(&["mask", "--config", s(&bad), s(&clip().frames), "--out", s(&out_dir)]);
    assert!(err.contains("respectful.toml") && err.contains("particels"), "{err}");
    let err = fails(&["mask", s(&clip().frames), "--out", s(&out_dir)]);
    assert!(err.contains("--model"), "{err}");
    assert!(!out_dir.exists());
}

#[test]
fn stills_are_masked_one_by_one_in_natural_order() {
    // Sampled stills named without zero padding: natural order puts 2 before 10.
    let dir = scratch("stills");
    let stills = dir.join("stills");
    std::fs::create_dir_all(&stills).unwrap();
    let picks = [0usize, 15, 29, 7, 22, 3, 11, 1, 18, 9, 25];
    for (n, &k) in picks.iter().enumerate() {
        std::fs::write(stills.join(format!("still_{}.jpg", n + 1)), &clip().jpegs[k]).unwrap();
    }
    let run = mask_ok(&dir, &[&stills], &["--stills"]);
    let names: Vec<&str> = run.lines.iter().map(|l| l["frame"].as_str().unwrap()).collect();
    let want: Vec<String> = (1..=picks.len()).map(|n| format!("still_{n}.jpg")).collect();
    assert_eq!(names, want, "natural order");
    assert!(run.lines.iter().all(|l| l.get("tracks").is_none()), "stills are not tracked");
    // Each still is masked as if it were alone: as the single image.
    for (n, &k) in picks.iter().enumerate().step_by(4) {
        let one = scratch(&format!("still-alone-{n}"));
        let image = one.join(format!("still_{}.jpg", n + 1));
        std::fs::write(&image, &clip().jpegs[k]).unwrap();
        let alone = mask_ok(&one, &[&image], &[]);
        assert_eq!(without_name(&alone.lines[0])["ellipses"], without_name(&run.lines[n])["ellipses"]);
        let a = std::fs::read(one.join("out").join(format!("still_{}.jpg", n + 1))).unwrap();
        let b = std::fs::read(dir.join("out").join(format!("still_{}.jpg", n + 1))).unwrap();
        assert_eq!(a, b, "still {n}: the same bytes alone and among the stills");
    }
    // The same directory as a sequence is tracked, in the same order.
    let tracked = mask_ok(&scratch("stills-tracked"), &[&stills], &[]);
    assert!(tracked.lines.iter().all(|l| l.get("tracks").is_some()));
    assert!(mask_fails(&scratch("stills-seq"), &[&stills], &["--stills", "--sequence"]).contains("--sequence"));
}

#[test]
fn parameters_can_be_set_without_a_config_file() {
    let frames = &clip().frames;
    // A ζ₁ no marker reaches: nothing is found, so nothing is painted.
    let none =
        mask_ok(&scratch("param-huge"), &[frames], &["--static", "--param", "detector.min_marker_pixels=300000"]);
    assert!(none.lines.iter().all(|l| l["markers"].as_array().unwrap().is_empty()));
    let default = mask_ok(&scratch("param-default"), &[frames], &["--static"]);
    assert!(default.lines.iter().any(|l| !l["markers"].as_array().unwrap().is_empty()));
    // The paper's hold off and weights unsharpened: other tracks than the default's.
    let changed = mask_ok(
        &scratch("param-tracker"),
        &[frames],
        &["--seed", "7", "--param", "tracker.hold_ms=0", "--param", "tracker.weight_exponent=1"],
    );
    let tracks = |r: &Run| r.lines.iter().map(|l| l["tracks"].clone()).collect::<Vec<_>>();
    assert_ne!(tracks(&changed), tracks(seeded()));
    let cases = [
        ("detector.min_marker_pixel=3", "unknown field `min_marker_pixel`"),
        ("detector.min_marker_pixels=inf", "finite"),
        ("detector.min_fill=2", "0..=1"),
        ("camera.min_fill=0.5", "detector or tracker"),
        ("min_fill", "KEY=VALUE"),
        ("tracker.hold_ms=soon", "not a number"),
    ];
    for (param, why) in cases {
        let err = mask_fails(&scratch("param-bad"), &[frames], &["--param", param]);
        assert!(err.contains(why), "--param {param}: {err}");
    }
}
