//! Range checks of every value of the pipeline config, each error naming the file, the table, the
//! key and the value (`config/pipeline.toml: [detect] objectness_threshold = 2.0: must be in [0, 1]`).
//!
//! The detector's own `validate` (velofcn-detector) runs after these as a backstop, its message
//! given the file and table too; the ranges here are the same or tighter.

use std::fmt::Debug;
use std::path::Path;

use velofcn_ipc::TopicQos;

use crate::{ConfigError, PipelineConfig};

/// One table of one file.
struct Table<'a> {
    file: &'a Path,
    table: &'a str,
}

type Checked = Result<(), ConfigError>;

impl Table<'_> {
    fn fail(&self, key: &str, value: impl Debug, reason: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.file.into(),
            setting: format!("[{}] {key} = {value:?}", self.table),
            reason: reason.into(),
        }
    }

    /// `lo <= v <= hi`, finite.
    fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Checked {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(key, v, format!("must be in [{lo}, {hi}]")))
        }
    }

    /// `v >= lo`, finite.
    fn at_least(&self, key: &str, v: f64, lo: f64) -> Checked {
        if v.is_finite() && v >= lo {
            Ok(())
        } else {
            Err(self.fail(key, v, format!("must be a finite number >= {lo}")))
        }
    }

    /// `v > 0`, finite.
    fn positive(&self, key: &str, v: f64) -> Checked {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "must be a finite number > 0"))
        }
    }

    /// An integer `>= lo`.
    fn count(&self, key: &str, v: u64, lo: u64) -> Checked {
        if v >= lo {
            Ok(())
        } else {
            Err(self.fail(key, v, format!("must be >= {lo}")))
        }
    }

    /// An integer in `[lo, hi]`.
    fn count_within(&self, key: &str, v: u64, lo: u64, hi: u64) -> Checked {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(key, v, format!("must be in [{lo}, {hi}]")))
        }
    }

    /// `[min, max]` with `lo <= min < max <= hi`.
    fn span(&self, key: &str, v: [f64; 2], lo: f64, hi: f64) -> Checked {
        let [a, b] = v;
        if a.is_finite() && b.is_finite() && lo <= a && a < b && b <= hi {
            Ok(())
        } else {
            Err(self.fail(
                key,
                v,
                format!("must be [min, max] with {lo} <= min < max <= {hi}"),
            ))
        }
    }

    /// `min_key <= max_key`, both finite and >= 0.
    fn bounds(&self, min_key: &str, min: f64, max_key: &str, max: f64) -> Checked {
        self.at_least(min_key, min, 0.0)?;
        self.at_least(max_key, max, 0.0)?;
        if min > max {
            return Err(self.fail(max_key, max, format!("must be >= {min_key} = {min:?}")));
        }
        Ok(())
    }

    fn qos(&self, q: &TopicQos) -> Checked {
        for (key, v) in [
            ("max_subscribers", q.max_subscribers),
            ("max_publishers", q.max_publishers),
            ("buffer_size", q.buffer_size),
            ("max_borrowed", q.max_borrowed),
            ("max_loaned", q.max_loaned),
        ] {
            self.count_within(key, v as u64, 1, 1024)?;
        }
        self.count_within("history_size", q.history_size as u64, 0, 1024)
    }
}

/// Checks every value's range; `file` names the config in the message.
pub(crate) fn validate(c: &PipelineConfig, file: &Path) -> Checked {
    let t = |table| Table { file, table };

    let s = t("source");
    s.at_least("rate_hz", c.source.rate_hz, 0.0)?;

    let p = t("projection");
    let pr = &c.projection;
    p.within("delta_theta_deg", pr.delta_theta_deg, 1e-3, 90.0)?;
    p.within("delta_phi_deg", pr.delta_phi_deg, 1e-3, 90.0)?;
    p.span("azimuth_fov_deg", pr.azimuth_fov_deg, -180.0, 180.0)?;
    p.span("elevation_range_deg", pr.elevation_range_deg, -90.0, 90.0)?;
    p.count_within("rows", pr.rows as u64, 1, 4096)?;
    p.count_within("cols", pr.cols as u64, 1, 16384)?;
    // rows and cols must span the ranges at the steps: the projector's own check
    if let Err(e) = velofcn_geom::Projector::new(*pr) {
        return Err(p.fail("rows, cols", (pr.rows, pr.cols), e.to_string()));
    }

    let i = t("infer");
    i.count_within("prewarm_ms", u64::from(c.infer.prewarm_ms), 0, 50)?;
    if c.infer.precision == crate::Precision::Int8 {
        for v in c.infer.int8_act_max {
            i.positive("int8_act_max", f64::from(v))?;
        }
    }

    let d = t("detect");
    let dc = &c.detect;
    d.within(
        "objectness_threshold",
        f64::from(dc.objectness_threshold),
        0.0,
        1.0,
    )?;
    d.within("delta", dc.delta, 1e-3, 1e3)?;
    d.count("min_score", u64::from(dc.min_score), 1)?;
    d.within("inside_margin", dc.inside_margin, -0.49, 10.0)?;
    if !(dc.max_coordinate.is_finite() && dc.max_coordinate > 0.0 && dc.max_coordinate <= 1e6) {
        return Err(d.fail("max_coordinate", dc.max_coordinate, "must be in (0, 1e6]"));
    }
    d.within("min_extent", dc.min_extent, 0.0, 100.0)?;
    d.within("centre_reach", dc.centre_reach, 0.0, 100.0)?;

    let f = t("detect.fit");
    let fc = &dc.fit;
    f.within("margin", fc.margin, 0.0, 10.0)?;
    f.within("clearance", fc.clearance, 0.0, 3.0)?;
    f.count("min_points", fc.min_points as u64, 3)?;
    f.within("yaw_range_deg", fc.yaw_range_deg, 0.0, 90.0)?;
    f.within("yaw_step_deg", fc.yaw_step_deg, 0.05, 45.0)?;
    f.within("trim", fc.trim, 0.0, 0.25)?;
    f.within("max_shift", fc.max_shift, 0.0, 10.0)?;
    f.within("full_span", fc.full_span, 0.5, 1.0)?;
    f.count_within("passes", u64::from(fc.passes), 1, 5)?;
    f.within("min_span", fc.min_span, 0.0, 1.0)?;
    f.count("search_points", fc.search_points as u64, 16)?;
    f.within("face_band", fc.face_band, 0.0, 2.0)?;
    f.within("gap", fc.gap, 0.0, 2.0)?;

    let g = t("detect.size_gate");
    let gc = &dc.size_gate;
    g.bounds("min_length", gc.min_length, "max_length", gc.max_length)?;
    g.bounds("min_width", gc.min_width, "max_width", gc.max_width)?;

    let r = t("detect.rank");
    let rc = &dc.rank;
    r.within("count_exp", rc.count_exp, 0.0, 8.0)?;
    r.within("support_exp", rc.support_exp, 0.0, 8.0)?;
    r.within("purity_exp", rc.purity_exp, 0.0, 8.0)?;
    r.within("max_bev_iou", rc.max_bev_iou, 0.0, 1.0)?;
    r.within("overlap_factor", rc.overlap_factor, 0.0, 1.0)?;
    confidence(&t("detect.confidence"), &dc.confidence)?;

    let k = t("tracker");
    let kc = &c.tracker;
    k.count("min_hits", u64::from(kc.min_hits), 1)?;
    k.within("min_iou", kc.min_iou, 0.0, 1.0)?;
    k.positive("max_distance", kc.max_distance)?;
    k.positive("max_dt", kc.max_dt)?;
    k.at_least("accel_noise", kc.accel_noise, 0.0)?;
    k.at_least("yaw_noise", kc.yaw_noise, 0.0)?;
    k.positive("position_std", kc.position_std)?;
    k.positive("yaw_std", kc.yaw_std)?;
    k.positive("size_std", kc.size_std)?;
    k.positive("init_velocity_std", kc.init_velocity_std)?;

    t("ipc.point_map").qos(&c.ipc.point_map)?;
    t("ipc.box_map").qos(&c.ipc.box_map)?;
    t("ipc.detections").qos(&c.ipc.detections)?;
    t("ipc.tracks").qos(&c.ipc.tracks)?;

    let cpus = std::thread::available_parallelism().map_or(1024, |n| n.get().max(1024));
    for (table, pc) in [
        ("process.ingest", &c.process.ingest),
        ("process.infer", &c.process.infer),
        ("process.detect", &c.process.detect),
    ] {
        let pt = t(table);
        if let Some(&cpu) = pc.cpus.iter().find(|&&cpu| cpu >= cpus) {
            return Err(pt.fail(
                "cpus",
                &pc.cpus,
                format!("CPU {cpu} is not a CPU number (< {cpus})"),
            ));
        }
        pt.count_within("threads", pc.threads as u64, 0, 1024)?;
    }

    let l = t("launch");
    let lc = &c.launch;
    l.count_within("max_restarts", u64::from(lc.max_restarts), 0, 1_000_000)?;
    // at least 10 ms: a process that dies at once must not be restarted in a busy loop
    l.count_within("restart_delay_ms", lc.restart_delay_ms, 10, 60_000)?;
    if !(lc.restart_delay_ms..=600_000).contains(&lc.restart_delay_max_ms) {
        return Err(l.fail(
            "restart_delay_max_ms",
            lc.restart_delay_max_ms,
            format!(
                "must be in [restart_delay_ms = {}, 600000]",
                lc.restart_delay_ms
            ),
        ));
    }
    l.count_within(
        "max_failed_starts",
        u64::from(lc.max_failed_starts),
        1,
        1000,
    )?;
    l.count_within("healthy_after_ms", lc.healthy_after_ms, 0, 3_600_000)?;
    l.count_within("stop_timeout_ms", lc.stop_timeout_ms, 0, 600_000)?;

    bridge(&t("bridge"), &c.bridge)?;

    // The detector's own checks, as a backstop for a field added there and not here.
    if let Err(e) = dc.validate() {
        return Err(d.fail_detector(e));
    }
    if let Err(e) = kc.validate() {
        return Err(k.fail_detector(e));
    }
    Ok(())
}

/// Whether `e` is `tcp/HOST:PORT` (HOST a name, an IPv4 address or a bracketed IPv6 one).
fn tcp_endpoint(e: &str) -> bool {
    let Some((host, port)) = e.strip_prefix("tcp/").and_then(|a| a.rsplit_once(':')) else {
        return false;
    };
    let host_ok = !host.is_empty()
        && host
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || "-._[]:".contains(ch));
    host_ok && port.parse::<u16>().is_ok_and(|p| p > 0)
}

/// `[bridge]`: endpoints are `tcp/HOST:PORT`; a peer listens somewhere (an empty list would let
/// Zenoh pick its default, every interface), a client connects somewhere and listens nowhere.
fn bridge(b: &Table<'_>, c: &crate::BridgeConfig) -> Checked {
    for (key, list) in [("listen", &c.listen), ("connect", &c.connect)] {
        if list.len() > 16 {
            return Err(b.fail(key, list, "at most 16 endpoints"));
        }
        if let Some(e) = list.iter().find(|e| !tcp_endpoint(e)) {
            return Err(b.fail(key, e, "must be tcp/HOST:PORT"));
        }
    }
    match c.mode {
        crate::ZenohMode::Peer if c.listen.is_empty() => {
            return Err(b.fail("listen", &c.listen, "a peer needs at least one endpoint"));
        }
        crate::ZenohMode::Client if c.connect.is_empty() => {
            return Err(b.fail(
                "connect",
                &c.connect,
                "a client needs a router to connect to",
            ));
        }
        crate::ZenohMode::Client if !c.listen.is_empty() => {
            return Err(b.fail("listen", &c.listen, "must be [] in client mode"));
        }
        _ => {}
    }
    b.count_within("points_stride", u64::from(c.points_stride), 1, 1024)?;
    b.count_within("stats_interval_ms", c.stats_interval_ms, 100, 3_600_000)
}

/// `[detect.confidence]`: no knot (uncalibrated) or 2 to 16; one confidence per score; scores finite, > 0 and
/// strictly increasing; confidences in [0, 1] and non-decreasing (the calibration is monotone).
fn confidence(q: &Table<'_>, c: &velofcn_detector::ConfidenceConfig) -> Checked {
    q.within("bev_iou", c.bev_iou(), 1e-3, 1.0)?;
    let (s, p) = (c.scores(), c.confidences());
    if s.len() != p.len() {
        let why = format!("needs one value per score ({} scores)", s.len());
        return Err(q.fail("confidence", p, why));
    }
    if s.len() == 1 {
        return Err(q.fail("score", s, "needs no knot (uncalibrated) or at least 2"));
    }
    if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
        return Err(q.fail("score", s, "must be finite and > 0"));
    }
    if s.windows(2).any(|w| w[1] <= w[0]) {
        return Err(q.fail("score", s, "must be strictly increasing"));
    }
    if !p.iter().all(|v| (0.0..=1.0).contains(v)) {
        return Err(q.fail("confidence", p, "must be in [0, 1]"));
    }
    if p.windows(2).any(|w| w[1] < w[0]) {
        let why = "must be non-decreasing (the calibration is monotone)";
        return Err(q.fail("confidence", p, why));
    }
    Ok(())
}

impl Table<'_> {
    /// A `velofcn_detector` range error, with the file and table (a dotted field names a sub-table).
    fn fail_detector(&self, e: velofcn_detector::DetectError) -> ConfigError {
        match e {
            velofcn_detector::DetectError::InvalidConfig { field, reason } => {
                let (sub, key) = field.rsplit_once('.').unwrap_or(("", field));
                let table = if sub.is_empty() {
                    self.table.to_string()
                } else {
                    format!("{}.{sub}", self.table)
                };
                ConfigError::Invalid {
                    path: self.file.into(),
                    setting: format!("[{table}] {key}"),
                    reason,
                }
            }
            other => ConfigError::Parse {
                path: self.file.into(),
                message: format!("[{}]: {other}", self.table),
            },
        }
    }
}
