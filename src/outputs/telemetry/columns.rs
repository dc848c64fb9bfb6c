//! Column buffers: rows of each entity gathered between two flushes and sent with one
//! `send_columns` (two time columns, one component column) per entity.

use super::entities as ent;
use super::VisualSample;
use crate::estimation::attitude::AttitudeFlags;
use crate::estimation::units::DEG_PER_H;
use rerun::log::TimeColumn;
use rerun::RecordingStream;

/// One entity's column buffer.
pub(super) struct Series {
    pub(super) path: String,
    pub(super) width: usize,
    pub(super) t: Vec<f64>,
    pub(super) host: Vec<i64>,
    pub(super) v: Vec<f64>,
}

impl Series {
    pub(super) fn new(path: String, width: usize) -> Self {
        Series {
            path,
            width,
            t: Vec::new(),
            host: Vec::new(),
            v: Vec::new(),
        }
    }

    pub(super) fn push(&mut self, t: f64, host: i64, vals: &[f64]) {
        if vals.len() == self.width && vals.iter().all(|v| v.is_finite()) {
            self.t.push(t);
            self.host.push(host);
            self.v.extend_from_slice(vals);
        }
    }

    pub(super) fn send(&mut self, rec: &RecordingStream) -> u64 {
        let n = self.t.len();
        if n == 0 {
            return 0;
        }
        let cols =
            rerun::Scalars::new(self.v.drain(..)).columns(std::iter::repeat_n(self.width, n));
        let times = times(&mut self.t, &mut self.host);
        match cols {
            Ok(c) => log_err(rec.send_columns(self.path.as_str(), times, c)),
            Err(e) => tracing::warn!(path = %self.path, error = %e, "rerun: cannot serialise"),
        }
        1
    }
}

fn times(t: &mut Vec<f64>, host: &mut Vec<i64>) -> [TimeColumn; 2] {
    [
        TimeColumn::new_duration_secs("board_time", t.drain(..)),
        TimeColumn::new_timestamp_nanos_since_epoch("host_time", host.drain(..)),
    ]
}

pub(super) fn log_err<E: std::fmt::Display>(r: Result<(), E>) {
    if let Err(e) = r {
        tracing::warn!(error = %e, "rerun: send failed");
    }
}

/// Column buffers of one source.
pub(super) struct SourceBufs {
    pub(super) prefix: String,
    pub(super) scalars: Vec<Series>,
    pub(super) gyros: Vec<Series>,
    pub(super) quat_t: Vec<f64>,
    pub(super) quat_host: Vec<i64>,
    pub(super) quats: Vec<[f32; 4]>,
    pub(super) vec_t: Vec<f64>,
    pub(super) vec_host: Vec<i64>,
    pub(super) accel: Vec<[f32; 3]>,
    pub(super) mag: Vec<[f32; 3]>,
    pub(super) statics: bool,
}

/// Indices into `SourceBufs::scalars`, with their paths and widths.
const SCALARS: [(&str, usize); 13] = [
    (ent::AVERAGE, 3),
    (ent::OLC, 3),
    (ent::KALMAN, 3),
    (ent::KALMAN_STD, 3),
    (ent::CORRECTED, 3),
    (ent::RPY, 3),
    (ent::RPY_STD, 3),
    (ent::BIAS, 3),
    (ent::BIAS_STD, 3),
    (ent::REJECTED, 2),
    (ent::ACCEL, 3),
    (ent::MAG, 3),
    (ent::FRAMES_PER_S, 1),
];
pub(super) const HEALTH_COUNTERS: usize = SCALARS.len();
pub(super) const HEALTH_STEP: usize = SCALARS.len() + 1;
pub(super) const HEALTH_LAG: usize = SCALARS.len() + 2;

impl SourceBufs {
    pub(super) fn new(source: u8) -> Self {
        let prefix = ent::prefix(source);
        let mut scalars: Vec<Series> = SCALARS
            .iter()
            .map(|(p, w)| Series::new(format!("{prefix}{p}"), *w))
            .collect();
        scalars.push(Series::new(
            format!("{prefix}{}", ent::COUNTERS),
            ent::COUNTER_NAMES.len(),
        ));
        scalars.push(Series::new(format!("{prefix}{}", ent::STEP_P99), 1));
        scalars.push(Series::new(format!("{prefix}{}", ent::OUTPUT_LAG), 1));
        SourceBufs {
            prefix,
            scalars,
            gyros: Vec::new(),
            quat_t: Vec::new(),
            quat_host: Vec::new(),
            quats: Vec::new(),
            vec_t: Vec::new(),
            vec_host: Vec::new(),
            accel: Vec::new(),
            mag: Vec::new(),
            statics: false,
        }
    }

    pub(super) fn rows(&self) -> usize {
        self.scalars[0].t.len().max(self.quats.len())
    }

    pub(super) fn push(&mut self, s: &VisualSample, host: i64) {
        let r = &s.row;
        let t = r.t_s;
        let deg = |v: [f64; 3]| v.map(f64::to_degrees);
        let a = &r.est.att;
        // Rejected or invalid this sample (recovery bits excluded).
        let accel_bad = AttitudeFlags::ACCEL_REJECTED_NORM.0
            | AttitudeFlags::ACCEL_REJECTED_CHI2.0
            | AttitudeFlags::ACCEL_INVALID.0;
        let mag_bad = AttitudeFlags::MAG_REJECTED_NORM.0
            | AttitudeFlags::MAG_REJECTED_DIP.0
            | AttitudeFlags::MAG_REJECTED_CHI2.0
            | AttitudeFlags::MAG_INVALID.0;
        let rejected = [
            f64::from(u8::from(a.flags & accel_bad != 0)),
            f64::from(u8::from(a.flags & mag_bad != 0)),
        ];
        let std3 = |v: &[f64]| [v[0].sqrt(), v[1].sqrt(), v[2].sqrt()];
        let rows: [[f64; 3]; 9] = [
            deg(r.average),
            deg(r.est.olc),
            deg(r.est.fused),
            deg(r.est.fused_std),
            deg(a.corrected),
            deg(a.rpy),
            deg(std3(&a.cov_diag[..3])),
            a.bias.map(|v| v / DEG_PER_H),
            std3(&a.cov_diag[3..]).map(|v| v / DEG_PER_H),
        ];
        for (i, v) in rows.iter().enumerate() {
            self.scalars[i].push(t, host, v);
        }
        if a.q.iter().all(|v| v.is_finite()) {
            self.scalars[9].push(t, host, &rejected);
            let [w, x, y, z] = a.q;
            self.quat_t.push(t);
            self.quat_host.push(host);
            self.quats.push([x as f32, y as f32, z as f32, w as f32]);
        }
        self.scalars[10].push(t, host, &r.accel);
        self.scalars[11].push(t, host, &s.mag_ut);
        if r.accel.iter().chain(&s.mag_ut).all(|v| v.is_finite()) {
            self.vec_t.push(t);
            self.vec_host.push(host);
            self.accel.push(r.accel.map(|v| (v / 10.0) as f32));
            self.mag.push(s.mag_ut.map(|v| (v / 50.0) as f32));
        }
        let n = usize::from(s.n_gyros);
        while self.gyros.len() < n {
            let i = self.gyros.len();
            self.gyros
                .push(Series::new(format!("{}{}", self.prefix, ent::gyro(i)), 3));
            self.statics = false;
        }
        for (i, g) in self.gyros.iter_mut().enumerate().take(n) {
            if s.valid_mask & (1 << i) != 0 {
                g.push(t, host, &deg(s.gyro_body[i]));
            }
        }
    }

    pub(super) fn send(&mut self, rec: &RecordingStream) -> u64 {
        let mut sends = 0;
        for s in self.scalars.iter_mut().chain(self.gyros.iter_mut()) {
            sends += s.send(rec);
        }
        if !self.quats.is_empty() {
            let tf = rerun::Transform3D::update_fields()
                .with_many_quaternion(self.quats.drain(..).map(rerun::Quaternion::from_xyzw))
                .columns_of_unit_batches();
            let times = times(&mut self.quat_t, &mut self.quat_host);
            match tf {
                Ok(c) => {
                    log_err(rec.send_columns(format!("{}{}", self.prefix, ent::BODY), times, c))
                }
                Err(e) => tracing::warn!(error = %e, "rerun: cannot serialise the attitude"),
            }
            sends += 1;
        }
        if !self.accel.is_empty() {
            for (path, v) in [
                (ent::BODY_ACCEL, &mut self.accel),
                (ent::BODY_MAG, &mut self.mag),
            ] {
                let cols = rerun::Arrows3D::update_fields()
                    .with_vectors(v.drain(..))
                    .columns_of_unit_batches();
                let mut t = self.vec_t.clone();
                let mut h = self.vec_host.clone();
                match cols {
                    Ok(c) => log_err(rec.send_columns(
                        format!("{}{path}", self.prefix),
                        times(&mut t, &mut h),
                        c,
                    )),
                    Err(e) => tracing::warn!(error = %e, "rerun: cannot serialise a vector"),
                }
                sends += 1;
            }
            self.vec_t.clear();
            self.vec_host.clear();
        }
        sends
    }

    /// Series names and colours, the body model: static, sent once per connection.
    pub(super) fn log_statics(&mut self, rec: &RecordingStream) {
        let xyz = rerun::SeriesLines::new()
            .with_names(["x", "y", "z"])
            .with_colors([[230, 60, 60], [60, 180, 75], [70, 110, 230]]);
        for (i, s) in self.scalars.iter().enumerate() {
            let names: Vec<String> = match i {
                9 => vec!["accel rejected".into(), "mag rejected".into()],
                12 => vec!["frames/s".into()],
                HEALTH_COUNTERS => ent::COUNTER_NAMES.iter().map(|s| s.to_string()).collect(),
                HEALTH_STEP => vec!["filter step p99 us".into()],
                HEALTH_LAG => vec!["output lag p99 ms".into()],
                _ => {
                    log_err(rec.log_static(s.path.as_str(), &xyz));
                    continue;
                }
            };
            log_err(rec.log_static(
                s.path.as_str(),
                &rerun::SeriesLines::new().with_names(names),
            ));
        }
        for g in &self.gyros {
            log_err(rec.log_static(g.path.as_str(), &xyz));
        }
        let p = &self.prefix;
        log_err(rec.log_static(
            format!("{p}/world"),
            &rerun::ViewCoordinates::RIGHT_HAND_Z_UP(),
        ));
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_BOX),
                &rerun::Boxes3D::from_half_sizes([[1.0, 0.6, 0.15]])
                    .with_colors([[200, 200, 200]])
                    .with_labels(["body"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_AXES),
                &rerun::Arrows3D::from_vectors([[1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 1.5]])
                    .with_colors([[230, 60, 60], [60, 180, 75], [70, 110, 230]])
                    .with_labels(["x", "y", "z"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_ACCEL),
                &rerun::Arrows3D::update_fields()
                    .with_colors([[240, 200, 40]])
                    .with_labels(["accel"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_MAG),
                &rerun::Arrows3D::update_fields()
                    .with_colors([[200, 60, 220]])
                    .with_labels(["mag"]),
            ),
        );
        self.statics = true;
    }
}
