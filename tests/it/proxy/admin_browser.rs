//! The admin page in a real browser: Debian's headless Chromium driven
//! through WebDriver (chromedriver), with real pointer actions on the
//! canvas. A camera with no model serves privacy holds; the test grabs and
//! uploads frames, paints a poor labelling, trains, paints a good one,
//! retrains, adds the mistakes, saves and applies, and then the camera's
//! masked stream covers the faces with the model made in the browser.
//!
//! Skipped when Chromium or chromedriver is missing, unless
//! `RESPECTFUL_REQUIRE_BROWSER` is set (CI sets it).

use super::admin::{ADMIN, As, admin_config, hat_boxes, is_hat, scratch};
use super::scene::{Shown, check_served, decode, fixture, read_code, uncovered_face_pixels};
use super::{CAMERA_INTERVAL, LIMIT, TestProxy};
use crate::support::fake_camera::FakeCamera;
use crate::support::mjpeg::MjpegReader;
use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MOUSE_BUTTON_RIGHT, MouseActions, PointerAction};
use fantoccini::elements::Element;
use fantoccini::{Client, ClientBuilder, Locator};
use image::RgbImage;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CHROMIUM: [&str; 2] = ["/usr/bin/chromium", "/usr/bin/chromium-browser"];
const CHROMEDRIVER: [&str; 2] = ["/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver"];

/// Chromium and chromedriver, or `None` (a panic under RESPECTFUL_REQUIRE_BROWSER).
fn browser() -> Option<(PathBuf, PathBuf)> {
    let find = |paths: &[&str]| paths.iter().map(PathBuf::from).find(|p| p.exists());
    let found = find(&CHROMIUM).zip(find(&CHROMEDRIVER));
    if found.is_none() && std::env::var_os("RESPECTFUL_REQUIRE_BROWSER").is_some() {
        panic!(
            "RESPECTFUL_REQUIRE_BROWSER is set but chromium or chromedriver is not installed (apt-get install chromium chromium-driver)"
        );
    }
    found
}

/// A chromedriver process, killed when dropped.
struct Driver {
    child: Child,
    url: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Driver {
    async fn start(bin: &Path) -> Driver {
        // A free port (chromedriver has no "pick one and tell me").
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let child = Command::new(bin)
            .arg(format!("--port={port}"))
            .arg("--allowed-ips=127.0.0.1")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let driver = Driver { child, url: format!("http://127.0.0.1:{port}") };
        let client = reqwest::Client::builder().no_proxy().build().unwrap();
        let t = Instant::now();
        loop {
            if let Ok(r) = client.get(format!("{}/status", driver.url)).send().await {
                let status: Value = serde_json::from_slice(&r.bytes().await.unwrap_or_default()).unwrap_or_default();
                if status["value"]["ready"] == true {
                    return driver;
                }
            }
            assert!(t.elapsed() < LIMIT, "chromedriver did not become ready");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    async fn session(&self, chromium: &Path, profile: &Path) -> Client {
        let args = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1480,980",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([format!("--user-data-dir={}", profile.display())])
        .collect::<Vec<_>>();
        let mut caps = serde_json::Map::new();
        caps.insert("browserName".into(), json!("chrome"));
        caps.insert("goog:chromeOptions".into(), json!({"binary": chromium.display().to_string(), "args": args}));
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        ClientBuilder::new(connector).capabilities(caps).connect(&self.url).await.expect("a WebDriver session")
    }
}

/// Polls `script` (a function body returning a value) until `done` holds.
async fn wait_js(c: &Client, what: &str, script: &str, done: impl Fn(&Value) -> bool) -> Value {
    let t = Instant::now();
    loop {
        let v = c.execute(script, vec![]).await.unwrap_or(Value::Null);
        if done(&v) {
            return v;
        }
        let status = c.execute("return document.getElementById('status').textContent", vec![]).await;
        assert!(t.elapsed() < LIMIT, "timed out waiting for {what}; page status: {status:?}; last value {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn idle(c: &Client) {
    wait_js(c, "the page to be idle", "return document.body.dataset.busy", |v| *v == "0").await;
}

async fn click(c: &Client, id: &str) {
    idle(c).await;
    c.find(Locator::Id(id)).await.unwrap().click().await.unwrap();
}

async fn click_css(c: &Client, css: &str) {
    idle(c).await;
    c.find(Locator::Css(css)).await.unwrap().click().await.unwrap();
}

async fn trainings(c: &Client) -> u64 {
    let v = c.execute("return document.getElementById('figures').dataset.trainings", vec![]).await.unwrap();
    v.as_str().and_then(|s| s.parse().ok()).unwrap_or(0)
}

/// Clicks `button` and waits for the training it starts to be shown.
async fn train_with(c: &Client, button: &str) -> String {
    let before = trainings(c).await;
    click(c, button).await;
    let want = before + 1;
    wait_js(c, "the training's figures", "return document.getElementById('figures').dataset.trainings", |v| {
        v.as_str().and_then(|s| s.parse::<u64>().ok()) == Some(want)
    })
    .await;
    wait_js(c, "the overlay of the new model", "return document.getElementById('view').dataset.overlay || ''", |v| {
        v.as_str().is_some_and(|s| s.ends_with(&format!(":{want}")))
    })
    .await;
    idle(c).await;
    c.find(Locator::Id("figures")).await.unwrap().text().await.unwrap()
}

/// Opens frame `n` in the page at 100% zoom; returns the frame's pixels
/// (fetched as the admin, to know where the hats are).
async fn open_frame(c: &Client, admin: &As, n: u64) -> RgbImage {
    click_css(c, &format!("#frames li[data-frame=\"{n}\"] span")).await;
    wait_js(c, "the frame to open", "return document.getElementById('view').dataset.frame", |v| {
        *v == json!(n.to_string())
    })
    .await;
    idle(c).await;
    click(c, "zoom-1").await;
    let png = admin.get(&format!("/admin/api/cameras/cam/frames/{n}/image.png")).await.bytes().await.unwrap();
    image::load_from_memory(&png).unwrap().to_rgb8()
}

/// Paints strokes on the canvas with real pointer actions: each stroke is
/// `(button, [(x, y) in image pixels])`.
async fn paint(c: &Client, canvas: &Element, strokes: &[(u64, Vec<(f64, f64)>)]) {
    let view = c.execute("const s = window.respectfulAdmin; return [s.zoom, s.panX, s.panY]", vec![]).await.unwrap();
    let (zoom, pan_x, pan_y) = (view[0].as_f64().unwrap(), view[1].as_f64().unwrap(), view[2].as_f64().unwrap());
    // Offsets from the canvas's center (W3C actions), canvas 800x600.
    let at = |(x, y): (f64, f64)| ((pan_x + x * zoom - 400.0).round(), (pan_y + y * zoom - 300.0).round());
    let mut mouse = MouseActions::new("mouse".into());
    for (button, points) in strokes {
        let (x, y) = at(points[0]);
        mouse = mouse
            .then(PointerAction::MoveToElement { element: canvas.clone(), duration: None, x, y })
            .then(PointerAction::Down { button: *button });
        for &p in &points[1..] {
            let (x, y) = at(p);
            mouse = mouse.then(PointerAction::MoveToElement {
                element: canvas.clone(),
                duration: Some(Duration::from_millis(20)),
                x,
                y,
            });
        }
        mouse = mouse.then(PointerAction::Up { button: *button });
    }
    c.perform_actions(mouse).await.expect("pointer actions");
    c.release_actions().await.unwrap();
    // The labels are saved on pointer up; wait for the last save.
    idle(c).await;
    wait_js(
        c,
        "the labels to be saved",
        "return window.respectfulAdmin.dirty || !!window.respectfulAdmin.saving",
        |v| *v == json!(false),
    )
    .await;
}

async fn set_brush(c: &Client, px: u32) {
    c.execute(
        "const b = document.getElementById('brush'); b.value = arguments[0]; b.dispatchEvent(new Event('input'));",
        vec![json!(px)],
    )
    .await
    .unwrap();
}

/// Strokes along the rows of each hat in `boxes` (every `step` rows), from
/// its first to its last yellow pixel.
fn hat_strokes(img: &RgbImage, boxes: &[(u32, u32, u32, u32)], step: usize) -> Vec<(u64, Vec<(f64, f64)>)> {
    let mut strokes = Vec::new();
    for b in boxes {
        for y in (b.1 + 1..b.3.saturating_sub(1)).step_by(step) {
            let xs: Vec<u32> = (b.0..b.2).filter(|&x| is_hat(img.get_pixel(x, y))).collect();
            if let (Some(&l), Some(&r)) = (xs.first(), xs.last()) {
                if r > l + 3 {
                    strokes.push((
                        MOUSE_BUTTON_LEFT,
                        vec![(l as f64 + 1.5, y as f64 + 0.5), (r as f64 - 1.0, y as f64 + 0.5)],
                    ));
                }
            }
        }
    }
    strokes
}

/// Background strokes across the frame at the given rows, broken around
/// the hats (at least `margin` px away), with `button`.
fn background_strokes(
    img: &RgbImage,
    boxes: &[(u32, u32, u32, u32)],
    rows: &[u32],
    margin: u32,
    button: u64,
) -> Vec<(u64, Vec<(f64, f64)>)> {
    let w = img.width();
    let mut strokes = Vec::new();
    for &y in rows {
        let mut x = 8;
        while x < w - 8 {
            let blocked = |x: u32| {
                boxes.iter().any(|b| x + margin >= b.0 && x < b.2 + margin && y + margin >= b.1 && y < b.3 + margin)
            };
            if blocked(x) {
                x += 1;
                continue;
            }
            let start = x;
            while x < w - 8 && !blocked(x) {
                x += 1;
            }
            if x - start > 10 {
                strokes.push((
                    button,
                    vec![(start as f64, y as f64), (((start + x) / 2) as f64, y as f64), ((x - 1) as f64, y as f64)],
                ));
            }
        }
    }
    strokes
}

/// What a served frame shows: a hold, or a camera frame and whether every face is covered.
fn covered(jpeg: &[u8]) -> Option<bool> {
    assert_eq!(respectful::codec::find_metadata_segment(jpeg), None);
    assert!(fixture().clip.iter().all(|f| f.jpeg != jpeg), "a camera frame was served byte for byte");
    let img = decode(jpeg);
    if super::scene::is_blank(&img) {
        return None;
    }
    let p = read_code(&img).expect("a hold or a coded camera frame") as usize;
    Some(uncovered_face_pixels(&img, &fixture().clip[p].faces) == 0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_model_made_in_the_browser_masks_the_running_camera() {
    let Some((chromium, chromedriver)) = browser() else {
        eprintln!(
            "skipping: chromium or chromedriver is not installed (set RESPECTFUL_REQUIRE_BROWSER=1 to require them)"
        );
        return;
    };
    let cam = FakeCamera::builder().frames(fixture().camera_jpegs()).interval(CAMERA_INTERVAL).start().await;
    let dir = scratch("browser");
    // No model yet: the camera serves privacy holds until one is applied.
    let proxy = TestProxy::start_with(&admin_config(&cam, &dir, true, false), HashMap::new()).await;
    let admin = As::new(&proxy, Some(ADMIN));
    let anyone = As::new(&proxy, None);
    let mut stream = MjpegReader::new(anyone.get("/cameras/cam/stream.mjpg").await);
    for i in 0..3 {
        let part = stream.next_within(LIMIT).await.unwrap();
        assert_eq!(check_served(fixture(), &part.body, &format!("before any model, part {i}")), Shown::Hold);
    }
    // A viewer that reads nothing while the browser works would be
    // disconnected as stalled; a new one watches after the model is applied.
    drop(stream);
    // A capture file for the upload: clip frames 0..10, concatenated.
    let capture = dir.join("capture.mjpeg");
    std::fs::write(&capture, fixture().camera_jpegs()[..10].concat()).unwrap();

    let driver = Driver::start(&chromedriver).await;
    let c = driver.session(&chromium, &dir.join("profile")).await;
    let base = proxy.base.trim_start_matches("http://");
    // The Basic credentials ride on the first navigation; the page's own
    // requests reuse them (same realm).
    c.goto(&format!("http://{}:{}@{base}/admin/cameras/cam/", ADMIN.0, ADMIN.1)).await.unwrap();
    wait_js(&c, "the page", "return document.body.dataset.camera", |v| *v == "cam").await;
    idle(&c).await;

    // Frames: one grabbed from the live camera, two from the capture file.
    click(&c, "grab").await;
    wait_js(&c, "the grabbed frame", "return document.getElementById('view').dataset.frame", |v| *v == "1").await;
    let count = c.find(Locator::Id("upload-frames")).await.unwrap();
    count.clear().await.unwrap();
    count.send_keys("2").await.unwrap();
    // A file over the upload cap is refused by the page with the reason,
    // not sent (the server would refuse it unread, and the browser could
    // see only a reset connection). Sparse: no 65 MiB is written.
    let huge = dir.join("huge.mjpeg");
    std::fs::File::create(&huge).unwrap().set_len(65 << 20).unwrap();
    c.find(Locator::Id("file")).await.unwrap().send_keys(&huge.display().to_string()).await.unwrap();
    let said = wait_js(&c, "the refusal", "return document.getElementById('status').textContent", |v| {
        v.as_str().is_some_and(|t| t.contains("over the limit"))
    })
    .await;
    assert!(said.as_str().is_some_and(|t| t.contains("huge.mjpeg is 65.0 MiB, over the limit of 64.0 MiB")), "{said}");
    assert_eq!(c.execute("return document.querySelectorAll('#frames li').length", vec![]).await.unwrap(), 1);
    c.find(Locator::Id("file")).await.unwrap().send_keys(&capture.display().to_string()).await.unwrap();
    wait_js(&c, "the uploaded frames", "return document.querySelectorAll('#frames li').length", |v| *v == 3).await;
    idle(&c).await;
    let canvas = c.find(Locator::Id("view")).await.unwrap();

    // A poor first labelling: a few strokes on one hat, one background stroke.
    let img = open_frame(&c, &admin, 2).await;
    let boxes = hat_boxes(&img);
    assert_eq!(boxes.len(), 2, "two hats in clip frame 0");
    set_brush(&c, 3).await;
    let mut strokes = hat_strokes(&img, &boxes[..1], 6);
    strokes.truncate(2);
    strokes.extend(background_strokes(&img, &boxes, &[460], 20, MOUSE_BUTTON_RIGHT));
    paint(&c, &canvas, &strokes).await;
    let labelled: Value = admin.json(reqwest::Method::GET, "/admin/api/cameras/cam", "").await.1;
    let f2 = labelled["frames"].as_array().unwrap().iter().find(|f| f["id"] == 2).unwrap().clone();
    assert!(f2["marker_px"].as_u64().unwrap() > 10 && f2["background_px"].as_u64().unwrap() > 100, "{f2}");
    let poor = train_with(&c, "train").await;
    assert!(poor.contains("marker recall"), "{poor}");
    let overlay_markers = c.execute("return document.getElementById('view').dataset.markers", vec![]).await.unwrap();
    assert!(overlay_markers.is_string(), "the overlay of the first model is drawn");

    // A good labelling on both uploaded frames: every hat row, background
    // all over (the Background tool and the right button).
    for n in [2u64, 3] {
        let img = open_frame(&c, &admin, n).await;
        let boxes = hat_boxes(&img);
        assert_eq!(boxes.len(), 2, "two hats in frame {n}");
        set_brush(&c, 3).await;
        click(&c, "tool-marker").await;
        paint(&c, &canvas, &hat_strokes(&img, &boxes, 2)).await;
        set_brush(&c, 5).await;
        click(&c, "tool-background").await;
        let rows: Vec<u32> = (30..470).step_by(28).collect();
        let (left, right): (Vec<u32>, Vec<u32>) = rows.iter().partition(|y| *y % 56 == 30);
        paint(&c, &canvas, &background_strokes(&img, &boxes, &left, 14, MOUSE_BUTTON_LEFT)).await;
        paint(&c, &canvas, &background_strokes(&img, &boxes, &right, 14, MOUSE_BUTTON_RIGHT)).await;
    }
    let good = train_with(&c, "train").await;
    assert_ne!(good, poor, "the figures change with the labels");
    let ellipses = c.execute("return document.getElementById('view').dataset.ellipses", vec![]).await.unwrap();
    assert_eq!(ellipses, "4", "the page shows the ellipses the proxy would paint: each hat's face and box");

    // Add the model's mistakes (every hat is labelled) and retrain.
    let retrained = train_with(&c, "mistakes").await;
    assert!(retrained.contains("mistake pixels labelled background"), "{retrained}");
    wait_js(&c, "the mistakes report", "return document.getElementById('status').textContent", |v| {
        v.as_str().is_some_and(|s| s.contains("pixels the model called marker are now background labels"))
    })
    .await;

    // Save and apply: the running camera now masks with this model.
    let reloads =
        |a: As| async move { a.metric("respectful_model_reloads_total", &[("camera", "cam"), ("result", "ok")]).await };
    assert_eq!(reloads(admin.clone()).await, 0.0);
    let usable = c.execute("return document.getElementById('figures').dataset.usable", vec![]).await.unwrap();
    click(&c, "apply").await;
    if usable != "1" {
        c.accept_alert().await.expect("the page asks before applying a model it calls unusable");
    }
    wait_js(&c, "the applied version", "return document.getElementById('apply-result').dataset.version", |v| *v == "1")
        .await;
    assert!(reloads(admin.clone()).await >= 1.0, "the camera reloaded its model file");
    assert_eq!(
        admin.metric("respectful_admin_models_applied_total", &[("camera", "cam"), ("result", "ok")]).await,
        1.0
    );
    assert!(dir.join("admin-data/cam/models/0001/manifest.json").is_file());

    let mut stream = MjpegReader::new(anyone.get("/cameras/cam/stream.mjpg").await);
    let mut in_a_row = 0;
    let t = Instant::now();
    while in_a_row < 5 {
        let part = stream.next_within(LIMIT).await.unwrap();
        in_a_row = if covered(&part.body) == Some(true) { in_a_row + 1 } else { 0 };
        assert!(t.elapsed() < LIMIT, "the camera's faces are not covered by the applied model");
    }

    // The page as the README shows it: the labelled frame with the overlay.
    open_frame(&c, &admin, 2).await;
    click(&c, "zoom-fit").await;
    wait_js(&c, "the overlay", "return document.getElementById('view').dataset.overlay || ''", |v| {
        v.as_str().is_some_and(|s| s.starts_with("2:"))
    })
    .await;
    let shot = c.screenshot().await.unwrap();
    let png = image::load_from_memory(&shot).unwrap();
    assert!(png.width() >= 1200 && png.height() >= 800, "{}x{}", png.width(), png.height());
    std::fs::write(PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("admin-page.png"), &shot).unwrap();
    c.close().await.unwrap();
    drop(stream);
    proxy.stop().await;
}
