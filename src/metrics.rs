//! Prometheus metrics (`GET /metrics`, text exposition format).
//!
//! Labels are camera ids from the config, reasons and stage names: never
//! URLs, hosts or anything a camera sent. [`CameraMetrics`] holds the
//! per-camera handles so the hot path does not look labels up per frame.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use std::sync::Arc;

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct CameraLabel {
    camera: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ReasonLabel {
    camera: String,
    reason: &'static str,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StageLabel {
    camera: String,
    stage: &'static str,
}

/// A pipeline stage whose latency is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Waiting in the queue between ingest and CPU work.
    Queue,
    Decode,
    Detect,
    Track,
    Mask,
    Encode,
    /// From the camera frame's arrival to the masked frame's publication.
    EndToEnd,
}

impl Stage {
    pub const ALL: [Stage; 7] =
        [Stage::Queue, Stage::Decode, Stage::Detect, Stage::Track, Stage::Mask, Stage::Encode, Stage::EndToEnd];

    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Queue => "queue",
            Stage::Decode => "decode",
            Stage::Detect => "detect",
            Stage::Track => "track",
            Stage::Mask => "mask",
            Stage::Encode => "encode",
            Stage::EndToEnd => "end_to_end",
        }
    }
}

fn stage_histogram() -> Histogram {
    // 0.25 ms .. ~4 s.
    Histogram::new(exponential_buckets(0.000_25, 2.0, 15))
}

/// All metrics of the process.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    frames_received: Family<CameraLabel, Counter>,
    frames_masked: Family<CameraLabel, Counter>,
    frames_sent: Family<CameraLabel, Counter>,
    frames_dropped: Family<ReasonLabel, Counter>,
    privacy_holds: Family<ReasonLabel, Counter>,
    stage_seconds: Family<StageLabel, Histogram, fn() -> Histogram>,
    tracks_active: Family<CameraLabel, Gauge>,
    markers_detected: Family<CameraLabel, Gauge>,
    viewers: Family<CameraLabel, Gauge>,
    viewers_rejected: Family<CameraLabel, Counter>,
    viewer_disconnects: Family<ReasonLabel, Counter>,
    upstream_up: Family<CameraLabel, Gauge>,
    upstream_reconnects: Family<CameraLabel, Counter>,
    upstream_bytes: Family<CameraLabel, Counter>,
    upstream_errors: Family<ReasonLabel, Counter>,
    bytes_sent: Family<CameraLabel, Counter>,
    viewer_login_failures: Counter,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("respectful");
        let m = Metrics {
            frames_received: Family::default(),
            frames_masked: Family::default(),
            frames_sent: Family::default(),
            frames_dropped: Family::default(),
            privacy_holds: Family::default(),
            stage_seconds: Family::new_with_constructor(stage_histogram as fn() -> Histogram),
            tracks_active: Family::default(),
            markers_detected: Family::default(),
            viewers: Family::default(),
            viewers_rejected: Family::default(),
            viewer_disconnects: Family::default(),
            upstream_up: Family::default(),
            upstream_reconnects: Family::default(),
            upstream_bytes: Family::default(),
            upstream_errors: Family::default(),
            bytes_sent: Family::default(),
            viewer_login_failures: Counter::default(),
            registry: Registry::default(),
        };
        registry.register("frames_received", "Camera frames received", m.frames_received.clone());
        registry.register("frames_masked", "Masked frames published to viewers", m.frames_masked.clone());
        registry.register("frames_sent", "Frames written to viewers (summed over viewers)", m.frames_sent.clone());
        registry.register(
            "frames_dropped",
            "Frames not shown, by reason (queue_full, viewer_lag, skip, upstream part drops)",
            m.frames_dropped.clone(),
        );
        registry.register(
            "privacy_holds",
            "Camera frames replaced by a blank privacy hold frame, by reason",
            m.privacy_holds.clone(),
        );
        registry.register("stage_seconds", "Latency of each pipeline stage", m.stage_seconds.clone());
        registry.register(
            "tracks_active",
            "Marker tracks (particle filters and holds) in the last frame",
            m.tracks_active.clone(),
        );
        registry.register(
            "markers_detected",
            "Markers found by the static detector in the last frame",
            m.markers_detected.clone(),
        );
        registry.register("viewers", "Connected stream viewers", m.viewers.clone());
        registry.register(
            "viewers_rejected",
            "Stream requests refused because a viewer cap was reached",
            m.viewers_rejected.clone(),
        );
        registry.register("viewer_disconnects", "Stream viewers that left, by reason", m.viewer_disconnects.clone());
        registry.register("upstream_up", "1 while the camera connection delivers data", m.upstream_up.clone());
        registry.register(
            "upstream_reconnects",
            "Camera connection attempts after the first",
            m.upstream_reconnects.clone(),
        );
        registry.register("upstream_bytes", "Bytes received from the camera", m.upstream_bytes.clone());
        registry.register("upstream_errors", "Camera connection failures, by reason", m.upstream_errors.clone());
        registry.register("bytes_sent", "Bytes sent to viewers", m.bytes_sent.clone());
        registry.register(
            "viewer_login_failures",
            "Requests with credentials that match no viewer login",
            m.viewer_login_failures.clone(),
        );
        Metrics { registry, ..m }
    }

    /// A request carried credentials that match no viewer login.
    pub fn viewer_login_failed(&self) {
        self.viewer_login_failures.inc();
    }

    /// Handles for one camera; creates its series so they show up as zero.
    pub fn camera(self: &Arc<Self>, id: &str) -> CameraMetrics {
        let c = CameraLabel { camera: id.to_string() };
        let cm = CameraMetrics { id: id.into(), metrics: Arc::clone(self), label: c.clone() };
        for reason in crate::masking::HoldReason::ALL {
            let _ = self.privacy_holds.get_or_create(&ReasonLabel { camera: id.into(), reason: reason.as_str() });
        }
        for reason in ["queue_full", "viewer_lag"] {
            let _ = self.frames_dropped.get_or_create(&ReasonLabel { camera: id.into(), reason });
        }
        for stage in Stage::ALL {
            let _ = self.stage_seconds.get_or_create(&StageLabel { camera: id.into(), stage: stage.as_str() });
        }
        let _ = self.frames_received.get_or_create(&c);
        let _ = self.frames_masked.get_or_create(&c);
        let _ = self.frames_sent.get_or_create(&c);
        let _ = self.viewers.get_or_create(&c);
        let _ = self.upstream_up.get_or_create(&c);
        let _ = self.upstream_reconnects.get_or_create(&c);
        let _ = self.bytes_sent.get_or_create(&c);
        cm
    }

    /// The text exposition of every metric.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }
}

/// One camera's metric handles. Cheap to clone.
#[derive(Debug, Clone)]
pub struct CameraMetrics {
    id: Arc<str>,
    metrics: Arc<Metrics>,
    label: CameraLabel,
}

impl CameraMetrics {
    pub fn camera_id(&self) -> &str {
        &self.id
    }
    fn reason(&self, reason: &'static str) -> ReasonLabel {
        ReasonLabel { camera: self.label.camera.clone(), reason }
    }
    pub fn frame_received(&self) {
        self.metrics.frames_received.get_or_create(&self.label).inc();
    }
    pub fn frame_masked(&self) {
        self.metrics.frames_masked.get_or_create(&self.label).inc();
    }
    pub fn frame_dropped(&self, reason: &'static str) {
        self.frames_dropped(reason, 1);
    }
    pub fn frames_dropped(&self, reason: &'static str, n: u64) {
        if n > 0 {
            self.metrics.frames_dropped.get_or_create(&self.reason(reason)).inc_by(n);
        }
    }
    pub fn privacy_hold(&self, reason: crate::masking::HoldReason) {
        self.metrics.privacy_holds.get_or_create(&self.reason(reason.as_str())).inc();
    }
    pub fn stage(&self, stage: Stage, seconds: f64) {
        let label = StageLabel { camera: self.label.camera.clone(), stage: stage.as_str() };
        self.metrics.stage_seconds.get_or_create(&label).observe(seconds);
    }
    pub fn set_tracks(&self, n: usize) {
        self.metrics.tracks_active.get_or_create(&self.label).set(n as i64);
    }
    pub fn set_markers(&self, n: usize) {
        self.metrics.markers_detected.get_or_create(&self.label).set(n as i64);
    }
    pub fn viewer_joined(&self) {
        self.metrics.viewers.get_or_create(&self.label).inc();
    }
    pub fn viewer_left(&self, reason: &'static str) {
        self.metrics.viewers.get_or_create(&self.label).dec();
        self.metrics.viewer_disconnects.get_or_create(&self.reason(reason)).inc();
    }
    pub fn viewer_rejected(&self) {
        self.metrics.viewers_rejected.get_or_create(&self.label).inc();
    }
    pub fn frame_sent(&self, bytes: usize) {
        self.metrics.frames_sent.get_or_create(&self.label).inc();
        self.metrics.bytes_sent.get_or_create(&self.label).inc_by(bytes as u64);
    }
    pub fn set_upstream_up(&self, up: bool) {
        self.metrics.upstream_up.get_or_create(&self.label).set(up as i64);
    }
    pub fn upstream_reconnect(&self) {
        self.metrics.upstream_reconnects.get_or_create(&self.label).inc();
    }
    pub fn upstream_bytes(&self, n: u64) {
        self.metrics.upstream_bytes.get_or_create(&self.label).inc_by(n);
    }
    pub fn upstream_error(&self, reason: &'static str) {
        self.metrics.upstream_errors.get_or_create(&self.reason(reason)).inc();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_show_up_with_camera_labels() {
        let m = Arc::new(Metrics::new());
        let cam = m.camera("dock");
        cam.frame_received();
        cam.frame_received();
        cam.privacy_hold(crate::masking::HoldReason::Decode);
        cam.stage(Stage::Decode, 0.002);
        let text = m.encode();
        assert!(text.contains("respectful_frames_received_total{camera=\"dock\"} 2"), "{text}");
        assert!(text.contains("respectful_privacy_holds_total{camera=\"dock\",reason=\"decode\"} 1"), "{text}");
        assert!(text.contains("respectful_privacy_holds_total{camera=\"dock\",reason=\"deadline\"} 0"), "{text}");
        assert!(text.contains("respectful_stage_seconds_count{camera=\"dock\",stage=\"decode\"} 1"), "{text}");
    }
}
