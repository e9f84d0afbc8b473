//! The admin area over real HTTP: who may reach it (a table of every route
//! and method), that it does not exist without `[[admin]]`, and the whole
//! labelling loop through its API (grab, upload, labels, train, overlay,
//! mistakes, save and apply) while a viewer's masked stream is checked
//! frame by frame for raw pixels.

use super::scene::{HEIGHT, WIDTH, check_served, decode, fixture, read_code, uncovered_face_pixels};
use super::{CAMERA_INTERVAL, LIMIT, TestProxy, camera, config};
use crate::support::fake_camera::FakeCamera;
use crate::support::mjpeg::MjpegReader;
use image::{GrayImage, Luma, RgbImage};
use respectful::config::Config;
use respectful::serve::admin::{AdminLogin, AdminLogins};
use respectful::serve::auth::{MAX_LOGIN_FAILURES, ViewerLogin, ViewerLogins};
use respectful::vision::Model;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

pub const ADMIN: (&str, &str) = ("ann", "calibrate-me");
pub const VIEWER: (&str, &str) = ("vic", "just-watching");

pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("it-admin").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One camera `cam` with its model file in `dir`, admin logins (and viewer
/// logins with `viewers`), admin data in `dir/admin-data`.
pub fn admin_config(cam: &FakeCamera, dir: &std::path::Path, admins: bool, viewers: bool) -> Config {
    let mut c = camera("cam", cam.url("/nphMotionJpeg"));
    c.model_path = dir.join("cam-model.json");
    let mut config = config(vec![c]);
    if admins {
        config.server.admins = AdminLogins::new(vec![AdminLogin::new(ADMIN.0, ADMIN.1)]);
    }
    if viewers {
        config.server.viewers = ViewerLogins::new(vec![ViewerLogin::new(VIEWER.0, VIEWER.1)]);
    }
    config.server.admin_data_dir = dir.join("admin-data");
    config
}

/// Hat pixels of a frame of the test scene: its yellow (the scene has no
/// other yellow; the corner code is black and white).
pub fn is_hat(p: &image::Rgb<u8>) -> bool {
    let [r, g, b] = p.0;
    r > 170 && g > 130 && b < 100 && r as i32 - b as i32 > 110
}

/// The bounding boxes `(x0, y0, x1, y1)` of the hats (yellow blobs of at
/// least 40 pixels), left to right.
pub fn hat_boxes(img: &RgbImage) -> Vec<(u32, u32, u32, u32)> {
    let (w, h) = img.dimensions();
    let mut seen = vec![false; (w * h) as usize];
    let mut boxes = Vec::new();
    for start in 0..(w * h) {
        if seen[start as usize] || !is_hat(img.get_pixel(start % w, start / w)) {
            continue;
        }
        let mut stack = vec![start];
        seen[start as usize] = true;
        let (mut b, mut n) = ((u32::MAX, u32::MAX, 0, 0), 0);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            n += 1;
            b = (b.0.min(x), b.1.min(y), b.2.max(x + 1), b.3.max(y + 1));
            for (dx, dy) in [(-1i32, 0i32), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                if nx >= 0 && ny >= 0 && (nx as u32) < w && (ny as u32) < h {
                    let j = ny as u32 * w + nx as u32;
                    if !seen[j as usize] && is_hat(img.get_pixel(nx as u32, ny as u32)) {
                        seen[j as usize] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if n >= 40 {
            boxes.push(b);
        }
    }
    boxes.sort();
    boxes
}

/// Good labels for a frame of the scene: every hat pixel marker, a grid
/// of background pixels everywhere at least 12 px from a hat.
pub fn good_labels(img: &RgbImage) -> GrayImage {
    let boxes = hat_boxes(img);
    GrayImage::from_fn(img.width(), img.height(), |x, y| {
        if is_hat(img.get_pixel(x, y)) {
            Luma([255])
        } else if x % 3 == 0
            && y % 3 == 0
            && boxes.iter().all(|b| x + 12 < b.0 || x >= b.2 + 12 || y + 12 < b.1 || y >= b.3 + 12)
        {
            Luma([0])
        } else {
            Luma([128])
        }
    })
}

fn png_of(labels: &GrayImage) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(labels.as_raw(), labels.width(), labels.height(), image::ExtendedColorType::L8)
        .unwrap();
    out
}

use image::ImageEncoder as _;

/// Requests as one login (or none).
#[derive(Clone)]
pub struct As {
    pub base: String,
    pub client: reqwest::Client,
    pub login: Option<(&'static str, &'static str)>,
}

impl As {
    pub fn new(proxy: &TestProxy, login: Option<(&'static str, &'static str)>) -> Self {
        Self { base: proxy.base.clone(), client: proxy.client.clone(), login }
    }

    pub fn request(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        let r = self.client.request(method, format!("{}{path}", self.base)).header("x-respectful-admin", "1");
        match self.login {
            Some((u, p)) => r.basic_auth(u, Some(p)),
            None => r,
        }
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.request(reqwest::Method::GET, path).send().await.unwrap()
    }

    pub async fn post(&self, path: &str, body: impl Into<reqwest::Body>) -> reqwest::Response {
        self.request(reqwest::Method::POST, path).body(body).send().await.unwrap()
    }

    pub async fn json(&self, method: reqwest::Method, path: &str, body: &str) -> (u16, serde_json::Value) {
        let r = self.request(method, path).body(body.to_string()).send().await.unwrap();
        let status = r.status().as_u16();
        let text = r.text().await.unwrap();
        (status, serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text)))
    }

    pub async fn metric(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        let text = self.get("/metrics").await.text().await.unwrap();
        super::Scrape::parse(&text).value(name, labels)
    }
}

const API: &str = "/admin/api/cameras/cam";

/// Every admin route and method.
fn routes() -> Vec<(reqwest::Method, String)> {
    use reqwest::Method as M;
    let f = format!("{API}/frames/1");
    vec![
        (M::GET, "/admin".into()),
        (M::GET, "/admin/".into()),
        (M::GET, "/admin/cameras/cam/".into()),
        (M::GET, API.into()),
        (M::POST, format!("{API}/grab")),
        (M::POST, format!("{API}/upload?max_frames=2")),
        (M::GET, format!("{f}/image.png")),
        (M::GET, format!("{f}/labels.png")),
        (M::PUT, format!("{f}/labels.png")),
        (M::DELETE, f.clone()),
        (M::GET, format!("{f}/overlay.json")),
        (M::POST, format!("{API}/train")),
        (M::POST, format!("{API}/mistakes")),
        (M::POST, format!("{API}/apply")),
        (M::GET, format!("{API}/masked.jpg")),
        (M::HEAD, format!("{f}/image.png")),
        (M::GET, "/admin/no/such/page".into()),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_admin_logins_there_is_no_admin_area() {
    let cam = FakeCamera::builder().frames(fixture().camera_jpegs()).interval(CAMERA_INTERVAL).start().await;
    for viewers in [false, true] {
        let dir = scratch(&format!("absent-{viewers}"));
        fixture().model().save(&dir.join("cam-model.json")).unwrap();
        let proxy = TestProxy::start(&admin_config(&cam, &dir, false, viewers)).await;
        for login in [None, Some(VIEWER), Some(ADMIN)] {
            let who = As::new(&proxy, login);
            for (method, path) in routes() {
                let r = who.request(method.clone(), &path).send().await.unwrap();
                assert_eq!(r.status(), 404, "{method} {path} as {login:?} (viewers: {viewers})");
            }
        }
        // The rest of the proxy is as before.
        let home = As::new(&proxy, viewers.then_some(VIEWER)).get("/").await;
        assert_eq!(home.status(), 200);
        assert!(!dir.join("admin-data").exists(), "nothing is written without an admin area");
        proxy.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anonymous_clients_and_viewers_reach_no_admin_route() {
    let cam = FakeCamera::builder().frames(fixture().camera_jpegs()).interval(CAMERA_INTERVAL).start().await;
    let dir = scratch("access");
    fixture().model().save(&dir.join("cam-model.json")).unwrap();
    let proxy = TestProxy::start(&admin_config(&cam, &dir, true, true)).await;
    let (anonymous, viewer, admin) =
        (As::new(&proxy, None), As::new(&proxy, Some(VIEWER)), As::new(&proxy, Some(ADMIN)));
    // The viewer side still asks viewers (and not admins) for their login.
    assert_eq!(anonymous.get("/").await.status(), 401);
    assert_eq!(viewer.get("/").await.status(), 200);
    for (method, path) in routes() {
        let r = anonymous.request(method.clone(), &path).send().await.unwrap();
        assert_eq!(r.status(), 401, "{method} {path} anonymous");
        let challenge = r.headers()["www-authenticate"].to_str().unwrap().to_string();
        assert!(challenge.contains("realm=\"respectful admin\""), "{method} {path}: {challenge}");
        let r = viewer.request(method.clone(), &path).send().await.unwrap();
        assert_eq!(r.status(), 403, "{method} {path} as a viewer");
        assert!(r.headers().get("www-authenticate").is_none());
        let r = admin.request(method.clone(), &path).send().await.unwrap();
        assert!(![401, 403, 429].contains(&r.status().as_u16()), "{method} {path} as admin: {}", r.status());
    }
    // A refused request with a body (maybe unread) closes its connection;
    // one without a body keeps it.
    let connection = |r: &reqwest::Response| r.headers().get("connection").map(|v| v.as_bytes().to_vec());
    let r = anonymous.request(reqwest::Method::PUT, &format!("{API}/frames/1/labels.png")).body(vec![0u8; 4096]);
    let r = r.send().await.unwrap();
    assert_eq!((r.status().as_u16(), connection(&r)), (401, Some(b"close".to_vec())));
    let r = anonymous.get(&format!("{API}/frames/1/labels.png")).await;
    assert_eq!((r.status().as_u16(), connection(&r)), (401, None));
    // An admin request that changes something without the CSRF header.
    let r =
        proxy.client.post(proxy.url(&format!("{API}/grab"))).basic_auth(ADMIN.0, Some(ADMIN.1)).send().await.unwrap();
    assert_eq!(r.status(), 403);
    assert!(r.text().await.unwrap().contains("x-respectful-admin"));

    // Wrong admin passwords count, in the viewers' per-address limiter too.
    let wrong = As::new(&proxy, Some((ADMIN.0, "guess")));
    for i in 0..MAX_LOGIN_FAILURES - 1 {
        assert_eq!(wrong.get("/admin/").await.status(), 401, "failure {i}");
    }
    let failures = viewer.metric("respectful_admin_login_failures_total", &[]).await;
    assert_eq!(failures, (MAX_LOGIN_FAILURES - 1) as f64);
    assert_eq!(wrong.get(&format!("{API}/frames/1/image.png")).await.status(), 401);
    assert_eq!(admin.get("/admin/").await.status(), 429, "the address waits, even with the right password");
    assert_eq!(viewer.get("/").await.status(), 429, "and on the viewer side");
    proxy.stop().await;
}

/// A viewer that checks every masked frame it gets until stopped.
struct Watcher {
    stop: Arc<AtomicBool>,
    seen: Arc<AtomicUsize>,
    task: tokio::task::JoinHandle<()>,
}

impl Watcher {
    async fn start(proxy: &TestProxy) -> Watcher {
        let resp = proxy
            .client
            .get(proxy.url("/cameras/cam/stream.mjpg"))
            .basic_auth(VIEWER.0, Some(VIEWER.1))
            .send()
            .await
            .unwrap();
        let mut reader = MjpegReader::new(resp);
        let (stop, seen) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicUsize::new(0)));
        let (s, n) = (Arc::clone(&stop), Arc::clone(&seen));
        let task = tokio::spawn(async move {
            while !s.load(Ordering::SeqCst) {
                let part = reader.next_within(LIMIT).await.expect("the masked stream goes on");
                let k = n.fetch_add(1, Ordering::SeqCst);
                // Panics (failing the test) on a raw or uncovered frame.
                check_served(fixture(), &part.body, &format!("masked part {k} while labelling"));
            }
        });
        Watcher { stop, seen, task }
    }

    async fn finish(self) -> usize {
        self.stop.store(true, Ordering::SeqCst);
        self.task.await.expect("every masked frame passed the checks");
        self.seen.load(Ordering::SeqCst)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_labelling_loop_through_the_api_never_leaks_a_raw_pixel_to_viewers() {
    let cam = FakeCamera::builder().frames(fixture().camera_jpegs()).interval(CAMERA_INTERVAL).start().await;
    let dir = scratch("loop");
    let model_path = dir.join("cam-model.json");
    fixture().model().save(&model_path).unwrap();
    let proxy = TestProxy::start(&admin_config(&cam, &dir, true, true)).await;
    let (admin, viewer) = (As::new(&proxy, Some(ADMIN)), As::new(&proxy, Some(VIEWER)));
    let watcher = Watcher::start(&proxy).await;

    // Grab two live frames (the tap fills once the camera sends).
    let mut frames = Vec::new();
    while frames.len() < 2 {
        let (status, body) = admin.json(reqwest::Method::POST, &format!("{API}/grab"), "").await;
        if status == 503 {
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            continue;
        }
        assert_eq!(status, 200, "{body}");
        frames.push(body["frames"][0]["id"].as_u64().unwrap() as u32);
        tokio::time::sleep(std::time::Duration::from_millis(700)).await;
    }
    // A stored frame: PNG of the camera's pixels, not its JPEG; never cached; counted.
    let before = viewer.metric("respectful_admin_raw_frames_total", &[("camera", "cam")]).await;
    let r = admin.get(&format!("{API}/frames/{}/image.png", frames[0])).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/png");
    assert_eq!(r.headers()["cache-control"], "no-store");
    let png = r.bytes().await.unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
    assert!(read_code(&img).is_some(), "the camera's frame");
    assert_eq!(viewer.metric("respectful_admin_raw_frames_total", &[("camera", "cam")]).await, before + 1.0);
    assert!(!hat_boxes(&img).is_empty());

    // Upload: a capture file of concatenated JPEGs; two of its five frames are kept.
    let capture: Vec<u8> = fixture().camera_jpegs()[..5].concat();
    let (status, body) = admin.json(reqwest::Method::POST, &format!("{API}/upload?max_frames=2"), "").await;
    assert_eq!(status, 422, "an empty file: {body}");
    let r = admin.post(&format!("{API}/upload?max_frames=2"), capture).await;
    assert_eq!(r.status(), 200);
    let up: serde_json::Value = serde_json::from_slice(&r.bytes().await.unwrap()).unwrap();
    assert_eq!((up["found"].as_u64(), up["frames"].as_array().unwrap().len()), (Some(5), 2), "{up}");
    // The uploaded frames (clip frames 0 and 4) are labelled: the same every run.
    let labelled: Vec<u32> =
        up["frames"].as_array().unwrap().iter().map(|f| f["id"].as_u64().unwrap() as u32).collect();
    let r = admin.post(&format!("{API}/upload"), b"GIF89a not a capture".to_vec()).await;
    assert_eq!(r.status(), 422);
    assert!(r.text().await.unwrap().contains("not a JPEG, PNG or MJPEG"));
    let r = admin.post(&format!("{API}/upload?max_frames=99"), vec![0xFF, 0xD8]).await;
    assert_eq!(r.status(), 400);

    // Labels: bad ones are refused with a reason, good ones stored.
    let labels_url = |n: u32| format!("{API}/frames/{n}/labels.png");
    let r = admin
        .request(reqwest::Method::PUT, &labels_url(frames[0]))
        .body(png_of(&GrayImage::new(10, 10)))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert!(r.text().await.unwrap().contains("must be the same size"));
    let jpeg = respectful::codec::encode_jpeg(&img, 90).unwrap();
    let r = admin.request(reqwest::Method::PUT, &labels_url(frames[0])).body(jpeg).send().await.unwrap();
    assert_eq!(r.status(), 422, "labels must be lossless");
    // Over the cap: the server stops reading at the cap and answers 413. A
    // client still writing the rest may see the connection closed under it
    // instead (a broken pipe while sending the body), which is the same
    // refusal; either way nothing is stored. The answer closes the
    // connection, so the client does not send its next request on it.
    match admin.request(reqwest::Method::PUT, &labels_url(frames[0])).body(vec![0u8; 17 << 20]).send().await {
        Ok(r) => {
            assert_eq!(r.status(), 413, "over the label size cap");
            assert_eq!(r.headers().get("connection").map(|v| v.as_bytes()), Some(&b"close"[..]));
        }
        Err(e) => assert!(e.is_request() && !e.is_connect() && !e.is_timeout(), "over the label size cap: {e:?}"),
    }
    let stored = admin.get(&labels_url(frames[0])).await.bytes().await.unwrap();
    let stored = image::load_from_memory(&stored).unwrap().to_luma8();
    assert!(stored.pixels().all(|p| p.0[0] == 128), "no refused upload left labels behind");
    let r =
        admin.request(reqwest::Method::PUT, &labels_url(999)).body(png_of(&good_labels(&img))).send().await.unwrap();
    assert_eq!(r.status(), 404);

    // Training before any label says what to do.
    let (status, body) = admin.json(reqwest::Method::POST, &format!("{API}/train"), "").await;
    assert_eq!(status, 422);
    assert!(body["error"].as_str().unwrap().contains("paint marker and background"), "{body}");
    let (status, _) = admin.json(reqwest::Method::POST, &format!("{API}/train"), "{\"passes\": 999}").await;
    assert_eq!(status, 400);

    for &n in &labelled {
        let img =
            image::load_from_memory(&admin.get(&format!("{API}/frames/{n}/image.png")).await.bytes().await.unwrap())
                .unwrap()
                .to_rgb8();
        let labels = good_labels(&img);
        let r = admin.request(reqwest::Method::PUT, &labels_url(n)).body(png_of(&labels)).send().await.unwrap();
        assert_eq!(r.status(), 200);
        let counts: serde_json::Value = serde_json::from_slice(&r.bytes().await.unwrap()).unwrap();
        assert!(counts["marker_px"].as_u64().unwrap() > 100, "{counts}");
        let back = admin.get(&labels_url(n)).await.bytes().await.unwrap();
        assert_eq!(image::load_from_memory(&back).unwrap().to_luma8(), labels);
    }

    let (status, report) = admin.json(reqwest::Method::POST, &format!("{API}/train"), "{\"passes\": 0}").await;
    assert_eq!(status, 200, "{report}");
    assert_eq!(report["usable"], true, "{report}");
    assert_eq!(report["frames"].as_array().unwrap().len(), 2);
    let figures = &report["figures"];
    assert!(figures["training"]["marker_recall"].as_f64().unwrap() > 0.9, "{report}");
    let count = |k: &str| figures["training"][k].as_u64().unwrap() + figures["validation"][k].as_u64().unwrap_or(0);
    assert_eq!((count("markers"), count("markers_found")), (4, 4), "two hats on each frame: {report}");

    // On a frame it was not trained on, what the proxy would paint.
    let (status, overlay) =
        admin.json(reqwest::Method::GET, &format!("{API}/frames/{}/overlay.json", frames[0]), "").await;
    assert_eq!(status, 200, "{overlay}");
    let covers = overlay["ellipses"].as_array().unwrap().len();
    assert_eq!(covers, 4, "a face ellipse per hat, and each hat's box: {overlay}");
    assert_eq!(overlay["markers"].as_array().unwrap().len(), 2, "{overlay}");
    assert!(overlay["eta_png"].as_str().unwrap().starts_with("data:image/png;base64,"));

    let (status, m) = admin.json(reqwest::Method::POST, &format!("{API}/mistakes"), "").await;
    assert_eq!(status, 200, "{m}");
    assert!(m["candidate"]["passes"].as_u64().unwrap() <= 1, "one calibration pass at most: {m}");
    assert_eq!(m["candidate"]["mistakes_added_px"], m["added_px"]);
    assert!(m["added_px"].as_u64().is_some());

    // Every masked frame until now was checked: labelling showed viewers nothing raw.
    let seen = watcher.finish().await;
    assert!(seen >= 10, "{seen} masked frames checked");

    // Saving and applying.
    let ok_before = viewer.metric("respectful_model_reloads_total", &[("camera", "cam"), ("result", "ok")]).await;
    let (status, applied) = admin.json(reqwest::Method::POST, &format!("{API}/apply"), "{}").await;
    assert_eq!(status, 200, "{applied}");
    assert_eq!((applied["version"].as_u64(), applied["applied"].as_bool()), (Some(1), Some(true)), "{applied}");
    let ok_after = viewer.metric("respectful_model_reloads_total", &[("camera", "cam"), ("result", "ok")]).await;
    assert!(ok_after > ok_before, "the camera reloaded its model file");
    assert_eq!(
        viewer.metric("respectful_admin_models_applied_total", &[("camera", "cam"), ("result", "ok")]).await,
        1.0
    );
    let version = dir.join("admin-data/cam/models/0001");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(version.join("manifest.json")).unwrap()).unwrap();
    assert_eq!((manifest["login"].as_str(), manifest["camera"].as_str()), (Some(ADMIN.0), Some("cam")));
    assert!(manifest["created_utc"].as_str().unwrap().ends_with('Z'));
    assert_eq!(manifest["frames"].as_array().unwrap().len(), 2);
    for n in &labelled {
        assert!(
            version.join(format!("frames/{n:04}.png")).is_file()
                && version.join(format!("labels/{n:04}.png")).is_file()
        );
    }
    let applied_model = Model::load(&model_path).unwrap();
    assert_eq!(applied_model.to_json(), Model::load(&version.join("model.json")).unwrap().to_json());

    // The camera goes on with the new model: faces covered.
    let resp = proxy
        .client
        .get(proxy.url("/cameras/cam/stream.mjpg"))
        .basic_auth(VIEWER.0, Some(VIEWER.1))
        .send()
        .await
        .unwrap();
    let mut stream = MjpegReader::new(resp);
    let mut covered = 0;
    for _ in 0..100 {
        let part = stream.next_within(LIMIT).await.unwrap();
        assert_eq!(respectful::codec::find_metadata_segment(&part.body), None);
        let img = decode(&part.body);
        let p = read_code(&img).expect("a camera frame, masked") as usize;
        covered = if uncovered_face_pixels(&img, &fixture().clip[p].faces) == 0 { covered + 1 } else { 0 };
        if covered == 5 {
            break;
        }
    }
    assert_eq!(covered, 5, "the applied model covers the faces");
    drop(stream);

    // A frame can be deleted; its labels go with it; nothing was kept as JPEG.
    let r = admin.request(reqwest::Method::DELETE, &format!("{API}/frames/{}", frames[1])).send().await.unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(admin.get(&labels_url(frames[1])).await.status(), 404);
    for entry in std::fs::read_dir(dir.join("admin-data/cam/frames")).unwrap() {
        let bytes = std::fs::read(entry.unwrap().path()).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "frames are stored as PNG of pixels");
    }
    let (_, state) = admin.json(reqwest::Method::GET, API, "").await;
    assert_eq!(state["versions"][0]["version"], 1, "{state}");
    let masked = admin.get(&format!("{API}/masked.jpg")).await.bytes().await.unwrap();
    assert_eq!(respectful::codec::find_metadata_segment(&masked), None);
    assert!(fixture().clip.iter().all(|f| f.jpeg != masked), "the admin's live view is the masked frame");
    proxy.stop().await;
}
