//! `respectful eval` through the real binary: a short scenario run with JSON
//! and plot, and external footage written by `respectful sim`.
#![allow(clippy::unwrap_used)]

use respectful::codec::{DecodeLimits, read_image_file};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn respectful(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_respectful")).args(args).output().expect("the binary runs")
}

/// Runs a command that must succeed; returns its stdout.
fn ok(args: &[&str]) -> String {
    let out = respectful(args);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?} failed:\n{stdout}\n{stderr}");
    stdout.into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("it-eval").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not an unsigned integer: {v}"))
}

/// Every row's category agrees with its pixel counts, and the summary with the rows.
fn check_run(run: &Value, frames: u64) {
    let sum = &run["summary"];
    let rows = run["rows"].as_array().unwrap();
    assert_eq!(rows.len() as u64, frames);
    assert_eq!(u(&sum["frames"]), frames);
    let cats = ["correct", "fp_only", "fn_only", "fp_fn"].map(|k| u(&sum[k]));
    assert_eq!(cats.iter().sum::<u64>(), frames, "categories must sum to the frame count: {sum}");
    let mut counted = [0u64; 4];
    let (mut visible, mut uncovered) = (0, 0);
    for r in rows {
        let fp = u(&r["stray_ellipses"]) > 0;
        let fneg = u(&r["face_uncovered_px"]) > 0;
        let want = match (fp, fneg) {
            (false, false) => "correct",
            (true, false) => "fp-only",
            (false, true) => "fn-only",
            (true, true) => "fp-fn",
        };
        assert_eq!(r["outcome"], want, "{r}");
        counted[["correct", "fp-only", "fn-only", "fp-fn"].iter().position(|c| *c == want).unwrap()] += 1;
        assert!(u(&r["face_uncovered_px"]) <= u(&r["face_visible_px"]));
        assert!(u(&r["stray_ellipses"]) <= u(&r["ellipses"]));
        visible += u(&r["face_visible_px"]);
        uncovered += u(&r["face_uncovered_px"]);
    }
    assert_eq!(counted, cats);
    assert_eq!((u(&sum["face_visible_px"]), u(&sum["face_uncovered_px"])), (visible, uncovered));
    let pct: f64 =
        ["correct_pct", "fp_only_pct", "fn_only_pct", "fp_fn_pct"].iter().map(|k| sum[k].as_f64().unwrap()).sum();
    assert!((pct - 100.0).abs() < 1e-6, "{pct}");
}

#[test]
fn eval_scenario_writes_table_json_and_plot() {
    let dir = scratch("scenario");
    let (json, png) = (dir.join("out.json"), dir.join("out.png"));
    let stdout = ok(&[
        "eval",
        "--scenario",
        "crossing",
        "--frames-limit",
        "40",
        "--training-frames",
        "30",
        "--json",
        s(&json),
        "--plot",
        s(&png),
    ]);
    assert!(stdout.contains("correct") && stdout.contains("FP only") && stdout.contains("FP+FN"), "{stdout}");
    assert!(stdout.contains("crossing tracker/all"), "{stdout}");

    let v = read_json(&json);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1);
    let run = &runs[0];
    assert_eq!(
        (run["source"].as_str(), run["mode"].as_str(), run["features"].as_str()),
        (Some("crossing"), Some("tracker"), Some("all"))
    );
    assert_eq!((u(&run["width"]), u(&run["height"]), run["jpeg_quality"].as_u64()), (640, 480, Some(75)));
    assert_eq!(run["model"]["source"], "trained");
    assert_eq!(u(&run["model"]["training_frames"]), 30);
    check_run(run, 40);
    // Two hat wearers are in view from the start of the crossing scene.
    assert!(u(&run["summary"]["frames_with_faces"]) >= 30, "{}", run["summary"]);
    assert!(run["summary"]["face_uncovered_fraction"].as_f64().unwrap() < 0.1, "{}", run["summary"]);

    let img = read_image_file(&png, &DecodeLimits::default()).unwrap();
    assert!(img.width() >= 40 && img.height() >= 60, "{}x{}", img.width(), img.height());
    // The strip's colors are in the image: the correct green at least.
    assert!(img.pixels().any(|p| p.0 == [70, 170, 90]));
}

#[test]
fn eval_external_footage_written_by_sim_agrees_with_the_scenario_run() {
    let dir = scratch("footage");
    let out = dir.join("sim");
    ok(&["sim", "--scenario", "crossing", "--frames", "20", "--train-frames", "6", "--out", s(&out)]);

    // A model from the training clip, through `respectful train`.
    let mut args: Vec<String> = vec!["train".into()];
    let mut pairs = 0;
    // In the set's (natural) order, as a user would list them.
    let mut masks: Vec<_> = std::fs::read_dir(out.join("train/labels")).unwrap().map(|e| e.unwrap().path()).collect();
    masks.sort();
    for mask in masks {
        let image = out.join("train/frames").join(mask.file_name().unwrap()).with_extension("jpg");
        args.extend(["--image".into(), s(&image).into(), "--mask".into(), s(&mask).into()]);
        pairs += 1;
    }
    assert_eq!(pairs, 6);
    let model = dir.join("model.json");
    // No held-out split: the model written is the same either way (it is
    // trained again on every label), and a split of six short frames holds
    // one marker, whose recall decides "usable" alone (88.8% with the
    // libjpeg-turbo decode, against the 90% bar).
    args.extend(["--validation".into(), "0".into(), "--out".into(), s(&model).into()]);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());

    let footage_json = dir.join("footage.json");
    let stdout = ok(&[
        "eval",
        "--frames",
        s(&out.join("frames")),
        "--truth",
        s(&out.join("truth.jsonl")),
        "--model",
        s(&model),
        "--fps",
        "10",
        "--json",
        s(&footage_json),
    ]);
    assert!(stdout.contains("tracker/all"), "{stdout}");
    let footage = read_json(&footage_json);
    let f = &footage["runs"][0];
    check_run(f, 20);
    assert_eq!(f["model"]["source"], "file");
    assert_eq!(f["rows"][3]["frame"], "000003.jpg");
    assert!(f["jpeg_quality"].is_null(), "footage is used as it is");
    assert_eq!((&f["marker"], &f["params"]["tracker"]["particles"]), (&Value::from("hat"), &Value::from(2000)));

    // With --config the camera's model, face mapping and parameters (no --model).
    let config = dir.join("respectful.toml");
    let toml = format!(
        "[[camera]]\nid = \"yard\"\nurl = \"http://127.0.0.1:9/video.cgi\"\nmodel = {:?}\nmarker = \"custom\"\n\
         [camera.face]\noffset_x = 0.0\noffset_y = 2.0\nradius_x = 1.0\nradius_y = 2.0\n\
         [camera.tracker]\nparticles = 500\n",
        s(&model)
    );
    std::fs::write(&config, toml).unwrap();
    let configured_json = dir.join("configured.json");
    let frames = s(&out.join("frames")).to_string();
    let truth = out.join("truth.jsonl");
    ok(&["eval", "--frames", &frames, "--truth", s(&truth), "--config", s(&config), "--json", s(&configured_json)]);
    let c = &read_json(&configured_json)["runs"][0];
    check_run(c, 20);
    assert_eq!(c["model"]["path"].as_str(), Some(s(&model)));
    assert!(c["marker"].is_null(), "a custom mapping is no preset");
    assert_eq!((&c["face"]["offset_y"], &c["face"]["radius_y"]), (&Value::from(2.0), &Value::from(2.0)));
    assert_eq!(c["params"]["tracker"]["particles"], 500);
    let painted = |r: &Value| r["rows"].as_array().unwrap().iter().map(|x| u(&x["painted_px"])).sum::<u64>();
    assert_ne!(painted(c), painted(f), "the wider mapping paints other pixels");
    // The paper's tracker stays section 9.2 exactly.
    ok(&[
        "eval",
        "--frames",
        &frames,
        "--truth",
        s(&truth),
        "--config",
        s(&config),
        "--paper",
        "--json",
        s(&configured_json),
    ]);
    let p = &read_json(&configured_json)["runs"][0];
    assert_eq!(
        (&p["params"]["tracker"]["particles"], &p["params"]["tracker"]["hold_ms"]),
        (&Value::from(2000), &Value::from(0))
    );

    // The same frames as a scenario run: the sim's JPEGs are the camera
    // round trip the scenario run applies, so the detector sees the same
    // pixels and paints the same ellipses. The truths differ only in what
    // counts as a face pixel: the boxes' inscribed ellipses (footage) or
    // the exactly visible pixels (sim).
    let sim_json = dir.join("sim.json");
    ok(&["eval", "--scenario", "crossing", "--model", s(&model), "--frames-limit", "20", "--json", s(&sim_json)]);
    let sim = read_json(&sim_json);
    let r = &sim["runs"][0];
    check_run(r, 20);
    for (a, b) in f["rows"].as_array().unwrap().iter().zip(r["rows"].as_array().unwrap()) {
        assert_eq!(a["painted_px"], b["painted_px"], "frame {}: same pixels, same ellipses", a["frame"]);
        assert_eq!((&a["detections"], &a["tracks"]), (&b["detections"], &b["tracks"]));
        assert_eq!(a["face_area_px"], b["face_area_px"]);
        assert!(u(&a["face_visible_px"]) >= u(&b["face_visible_px"]));
        assert!(u(&a["face_uncovered_px"]) >= u(&b["face_uncovered_px"]));
    }
}

#[test]
fn eval_runs_a_footage_set_with_its_own_training_frames() {
    // A set laid out as docs/evaluation.md says: frames/, truth.jsonl, train/NAME.png + NAME.mask.png.
    let dir = scratch("footage-set");
    let out = dir.join("sim");
    ok(&["sim", "--scenario", "crossing", "--frames", "16", "--train-frames", "4", "--out", s(&out)]);
    let set = dir.join("crossing-set");
    std::fs::create_dir_all(set.join("train")).unwrap();
    std::fs::rename(out.join("frames"), set.join("frames")).unwrap();
    std::fs::copy(out.join("truth.jsonl"), set.join("truth.jsonl")).unwrap();
    let mut train_args: Vec<String> = vec!["train".into()];
    // In the set's (natural) order: the validation split depends on it.
    let mut masks: Vec<_> = std::fs::read_dir(out.join("train/labels")).unwrap().map(|e| e.unwrap().path()).collect();
    masks.sort();
    for mask in masks {
        let stem = mask.file_stem().unwrap().to_str().unwrap().to_string();
        let image = out.join("train/frames").join(format!("{stem}.jpg"));
        std::fs::copy(&image, set.join("train").join(format!("t{stem}.jpg"))).unwrap();
        std::fs::copy(&mask, set.join("train").join(format!("t{stem}.mask.png"))).unwrap();
        train_args.extend(["--image".into(), s(&image).into(), "--mask".into(), s(&mask).into()]);
    }
    // The documented workflow by hand: train, then eval --frames.
    let model = dir.join("model.json");
    train_args.extend(["--out".into(), s(&model).into()]);
    // Four synthetic frames make a model near the usable bar (the verdict
    // differs between codec backends); `train` writes it either way and
    // says so in its exit status, which is not what this test is about.
    let out = respectful(&train_args.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() || stderr.contains("is not usable"), "train failed:\n{stderr}");
    assert!(model.is_file(), "train wrote the model");
    let by_hand = dir.join("by-hand.json");
    let (frames, truth) = (set.join("frames"), set.join("truth.jsonl"));
    ok(&["eval", "--frames", s(&frames), "--truth", s(&truth), "--model", s(&model), "--json", s(&by_hand)]);
    // And in one command.
    let one = dir.join("one.json");
    let stdout = ok(&["eval", "--footage", s(&set), "--json", s(&one)]);
    assert!(stdout.contains("crossing-set tracker/all"), "{stdout}");
    let (a, b) = (&read_json(&by_hand)["runs"][0], &read_json(&one)["runs"][0]);
    check_run(b, 16);
    assert_eq!(b["model"]["source"], "footage train/");
    assert_eq!(
        a["rows"],
        b["rows"]
            .clone()
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let mut r = r.clone();
                // Timings differ run to run.
                for k in ["detect_ms", "track_ms"] {
                    r[k] = a["rows"][u(&r["index"]) as usize][k].clone();
                }
                r
            })
            .collect::<Value>(),
        "the same model and frames: the same outcomes"
    );
    // Stills: every frame on its own, so the tracker never carries a box over.
    let stills = dir.join("stills.json");
    ok(&["eval", "--footage", s(&set), "--stills", "--json", s(&stills)]);
    let st = &read_json(&stills)["runs"][0];
    check_run(st, 16);
    assert_ne!(st["rows"], b["rows"], "a tracker that restarts every frame paints differently");
    // A set without training pairs, and no --model: a clear error.
    let bare = dir.join("bare");
    std::fs::create_dir_all(bare.join("train")).unwrap();
    std::fs::rename(set.join("frames"), bare.join("frames")).unwrap();
    std::fs::copy(&truth, bare.join("truth.jsonl")).unwrap();
    let out = respectful(&["eval", "--footage", s(&bare)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no training image with a label mask"), "{err}");
}

#[test]
fn eval_refuses_bad_requests_cleanly() {
    let dir = scratch("errors");
    let cases: [(&[&str], &str); 6] = [
        (&["eval"], "choose what to evaluate"),
        (&["eval", "--frames", "x", "--truth", "y.jsonl"], "--frames needs --model"),
        (&["eval", "--suite", "--config", "missing.toml"], "missing.toml"),
        (&["eval", "--scenario", "nope"], "unknown scenario \"nope\""),
        (&["eval", "--frames", "x", "--truth", "y.jsonl", "--model", "m.json"], "m.json"),
        (&["eval", "--static", "--paper", "--scenario", "crossing"], "cannot be used with"),
    ];
    for (args, want) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_respectful")).args(args).current_dir(&dir).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(want) && !stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    // A truth line naming a missing frame names the frame.
    let csv = dir.join("samples.csv");
    std::fs::write(&csv, "r,g,b,count,label\n235,195,35,100,marker\n40,40,40,100,background\n").unwrap();
    let model = dir.join("m.json");
    ok(&["train", "--samples", s(&csv), "--rounds", "2", "--out", s(&model)]);
    let truth = dir.join("truth.jsonl");
    std::fs::write(&truth, "{\"frame\": \"000000.jpg\", \"faces\": []}\n").unwrap();
    let out = respectful(&["eval", "--frames", s(&dir), "--truth", s(&truth), "--model", s(&model)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("frame 000000.jpg"), "{stderr}");
    std::fs::write(&truth, "{\"frame\": \"../000000.jpg\", \"faces\": []}\n").unwrap();
    let out = respectful(&["eval", "--frames", s(&dir), "--truth", s(&truth), "--model", s(&model)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("line 1") && stderr.contains("relative"), "{stderr}");
}
