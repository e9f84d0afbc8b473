//! Synthetic camera scenes with exact ground truth, for evaluation (paper
//! section 10's per-frame categories, measured in seconds instead of hand
//! labelling) and for the demo camera.
//!
//! ```text
//! SceneScript ──Scene::new(seed)──► Scene ──render(index)──► SimFrame
//! (what moves    (validates, renders       (random access,       image, FrameTruth,
//!  when; plain    the background world)     deterministic)        labels, FaceIdMap)
//!  data)
//! ```
//!
//! * [`scenarios`]: the named suite (`lab-lighting`, `crossing`, ...), each
//!   with a fixed seed and a training clip of another seed.
//! * [`truth`]: the JSON Lines truth format, shared with users' own
//!   annotated footage (docs/truth-format.md).
//! * [`camera`]: the demo camera, an MJPEG HTTP server in the style of a
//!   Panasonic or Axis camera serving a scene in real time.
//!
//! Determinism: a scene renders to the same bytes for a seed on any machine
//! and thread count. Seeds drive ChaCha8 (stable across platforms); pixels
//! use only IEEE basic arithmetic (see `det`).

mod background;
pub mod camera;
mod det;
mod frame;
mod labels;
pub mod palette;
mod person;
mod raster;
pub mod scenarios;
mod scene;
pub mod script;
mod surface;
pub mod training;
pub mod truth;

pub use frame::{CAMERA_JPEG_QUALITY, SimFrame, camera_jpeg};
pub use labels::{FaceIdMap, LABEL_BACKGROUND, LABEL_MARKER, LABEL_UNLABELED};
pub use scenarios::{Scenario, ScenarioInfo, scenario, scenario_infos, scenario_names, scenario_with_seed};
pub use scene::Scene;
pub use script::SceneScript;
pub use truth::{FaceTruth, FrameTruth, MarkerTruth, RegionTruth, TruthError, read_truth_jsonl, write_truth_line};
