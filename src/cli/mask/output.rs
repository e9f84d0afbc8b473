//! What `mask` writes: the masked frames and one JSON line per frame.

use crate::codec::write_image_file;
use crate::geometry::Ellipse;
use crate::masking::{MaskedFrame, MaskedImage};
use crate::tracking::{Track, TrackKind};
use crate::vision::Detection;
use anyhow::{Context, bail};
use serde::Serialize;
use std::collections::HashSet;
use std::ffi::{OsStr, OsString};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// One frame's JSON line.
#[derive(Debug, Serialize)]
pub struct FrameRecord<'a> {
    /// Output file name.
    pub frame: &'a str,
    /// Position among all frames of the run, from 0 (skipped frames count).
    pub index: usize,
    pub width: u32,
    pub height: u32,
    /// Phase B's markers.
    pub markers: Vec<MarkerRecord>,
    pub ellipses: &'a [Ellipse],
    /// Phase C's boxes; present for sequences only (empty with `--static`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracks: Option<Vec<TrackRecord>>,
    /// Present (true) when the frame size changed and the tracker started afresh.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub tracker_reset: bool,
}

#[derive(Debug, Serialize)]
pub struct MarkerRecord {
    x: f32,
    y: f32,
    w: f32,
    h: f32,
    confidence: f32,
}

impl From<&Detection> for MarkerRecord {
    fn from(d: &Detection) -> Self {
        Self { x: d.bbox.x, y: d.bbox.y, w: d.bbox.w, h: d.bbox.h, confidence: d.confidence }
    }
}

#[derive(Debug, Serialize)]
pub struct TrackRecord {
    /// The filter's id; 0 for `detection` and `bridge` boxes.
    id: u64,
    x: f32,
    y: f32,
    w: f32,
    h: f32,
    confidence: f32,
    kind: &'static str,
}

impl From<&Track> for TrackRecord {
    fn from(t: &Track) -> Self {
        let kind = match t.kind {
            TrackKind::Filter => "filter",
            TrackKind::Held => "held",
            TrackKind::Detection => "detection",
            TrackKind::Bridge => "bridge",
            TrackKind::MergedTop => "merged-top",
            TrackKind::MergedSide => "merged-side",
        };
        let b = t.bbox;
        Self { id: t.id, x: b.x, y: b.y, w: b.w, h: b.h, confidence: t.confidence, kind }
    }
}

/// The output directory and the JSON file.
#[derive(Debug)]
pub struct Sink {
    out_dir: PathBuf,
    json: Option<(PathBuf, BufWriter<File>)>,
    written: HashSet<OsString>,
}

impl Sink {
    /// Creates the output directory and the JSON file.
    pub fn create(out_dir: &Path, json: Option<&Path>) -> anyhow::Result<Self> {
        std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
        let json = match json {
            Some(p) => {
                let file = File::create(p).with_context(|| format!("creating {}", p.display()))?;
                Some((p.to_path_buf(), BufWriter::new(file)))
            }
            None => None,
        };
        Ok(Self { out_dir: out_dir.to_path_buf(), json, written: HashSet::new() })
    }

    /// Writes a masked frame (the only kind there is) as `file_name` in
    /// the output directory: `encoded` when given (the JPEG the proxy would
    /// serve), else the pixels in the format of the name. Two frames of one
    /// run never share a name.
    pub fn write_frame(
        &mut self,
        file_name: &OsStr,
        origin: &str,
        masked: &MaskedImage,
        encoded: Option<&MaskedFrame>,
    ) -> anyhow::Result<PathBuf> {
        if !self.written.insert(file_name.to_os_string()) {
            bail!("{origin}: another frame was already written as {:?}; outputs would collide", file_name);
        }
        let path = self.out_dir.join(file_name);
        match encoded {
            Some(frame) => {
                std::fs::write(&path, frame.jpeg()).with_context(|| format!("writing {}", path.display()))?
            }
            None => write_image_file(&path, &masked.to_rgb())?,
        }
        Ok(path)
    }

    pub fn write_record(&mut self, record: &FrameRecord<'_>) -> anyhow::Result<()> {
        if let Some((path, w)) = self.json.as_mut() {
            let line = serde_json::to_string(record).context("formatting a JSON record")?;
            writeln!(w, "{line}").with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }

    pub fn finish(mut self) -> anyhow::Result<()> {
        if let Some((path, w)) = self.json.as_mut() {
            w.flush().with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }
}
