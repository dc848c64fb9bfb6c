//! UDP output: the filter's per-sample estimates as datagrams to one or more destinations
//! (unicast, broadcast, multicast; IPv4 and IPv6), for PlotJuggler, ROS bridges and the
//! reference clients (`vgyro listen`, `examples/udp_listen.py`).
//!
//! - [`UdpSample`]: the wire content of one sample, SI units (rad/s, (rad/s)^2, rad^2,
//!   m/s^2); NaN where a field is absent.
//! - [`format`]: the binary datagram (`protocol/SPEC.md`, "UDP output format") and the
//!   JSON object/array; pure.
//! - [`config`]: the `[udp]` table, raw serde struct and its validation.
//! - [`sender`]: [`UdpOutput`], run by the filter thread right after each sample's
//!   estimates: the sockets (non-blocking, so a send never waits for the network),
//!   batching, counters, reload. Send errors are counted and logged once per burst.
//!
//! ```text
//!  filter thread: estimates -> UdpOutput::send -> batch, encode, send to each socket
//!  SIGHUP --UdpControl::reconfigure--> control channel --> taken by the filter thread
//!                                                          between two samples
//! ```

pub mod config;
pub mod format;
pub mod sender;

pub use config::{Destination, DestinationKind, UdpConfig, UdpConfigRaw, UdpFormat};
pub use sender::{udp_output, UdpControl, UdpCountersSnapshot, UdpOutput, UdpSummary};

/// Which fields of a sample are present (bit set) or absent (NaN on the wire).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Present(pub u16);

impl Present {
    pub const NONE: Self = Self(0);
    pub const FUSED_RATE: Self = Self(1 << 0);
    pub const FUSED_VAR: Self = Self(1 << 1);
    pub const AVERAGE_RATE: Self = Self(1 << 2);
    pub const CORRECTED_RATE: Self = Self(1 << 3);
    pub const QUATERNION: Self = Self(1 << 4);
    pub const BIAS: Self = Self(1 << 5);
    pub const ATTITUDE_COVARIANCE: Self = Self(1 << 6);
    pub const LINEAR_ACCELERATION: Self = Self(1 << 7);
    pub const HOST_TIME: Self = Self(1 << 8);

    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }
}

impl std::ops::BitOr for Present {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

/// Per-sample status bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Status(pub u16);

impl Status {
    pub const NONE: Self = Self(0);
    /// Samples were missing before this one (board sequence gap).
    pub const GAP: Self = Self(1 << 0);
    /// The attitude filter has an attitude.
    pub const ATTITUDE_INITIALISED: Self = Self(1 << 1);
    // Bit 2 is reserved: the datagrams leave from the filter thread, so nothing is
    // dropped between the filter and the network; frames lost before the filter (a full
    // ring, the wire) show as `GAP`.

    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }
}

impl std::ops::BitOr for Status {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

/// One sample as it goes on the wire. Units SI; frames: rates and bias in the body frame,
/// the quaternion body -> ENU (Hamilton `[w, x, y, z]`). NaN marks an absent field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UdpSample {
    /// Index of the source (serial port) it came from.
    pub source: u8,
    /// The board's 16-bit sample sequence number.
    pub board_seq: u16,
    /// Gyros that were valid for this sample.
    pub n_valid: u8,
    /// Board time (unwrapped), microseconds.
    pub t_board_us: u64,
    /// Host receive time, ns since the UNIX epoch ([`host_unix_ns`]).
    pub host_unix_ns: Option<u64>,
    pub status: Status,
    /// `AttitudeFlags` bits of this step (`crate::estimation::attitude::AttitudeFlags`).
    pub attitude_flags: u32,
    /// Virtual gyro (Kalman) rate, rad/s.
    pub fused: [f64; 3],
    /// Variance of the fused rate's error, (rad/s)^2 (the square of `fused_std`).
    pub fused_var: [f64; 3],
    /// Plain average of the valid gyros, rad/s.
    pub average: [f64; 3],
    /// Attitude level: corrected rate `omega_vg - b_hat`, rad/s.
    pub corrected: [f64; 3],
    /// Attitude body -> ENU, `[w, x, y, z]`.
    pub quat: [f64; 4],
    /// Attitude level: residual bias estimate `b_hat`, rad/s.
    pub bias: [f64; 3],
    /// Diagonal of the attitude filter's 6x6 error covariance: `dtheta` rad^2, then `db`
    /// (rad/s)^2.
    pub att_cov: [f64; 6],
    /// Specific force, m/s^2, body (absent until the pipeline carries it).
    pub accel: [f64; 3],
}

impl UdpSample {
    /// A sample with every optional field absent.
    pub const EMPTY: UdpSample = UdpSample {
        source: 0,
        board_seq: 0,
        n_valid: 0,
        t_board_us: 0,
        host_unix_ns: None,
        status: Status::NONE,
        attitude_flags: 0,
        fused: [f64::NAN; 3],
        fused_var: [f64::NAN; 3],
        average: [f64::NAN; 3],
        corrected: [f64::NAN; 3],
        quat: [f64::NAN; 4],
        bias: [f64::NAN; 3],
        att_cov: [f64::NAN; 6],
        accel: [f64::NAN; 3],
    };

    /// The rate level of an [`EstimateRow`](crate::daemon::rows::EstimateRow): times, sequence,
    /// average, fused rate and its variance; the attitude fields stay absent (the caller
    /// fills `corrected`, `quat`, `bias`, `att_cov`, `attitude_flags` and the
    /// `ATTITUDE_INITIALISED` bit from the attitude output).
    pub fn from_rate_row(r: &crate::daemon::rows::EstimateRow) -> Self {
        let mut status = Status::NONE;
        if r.gap {
            status = status | Status::GAP;
        }
        UdpSample {
            source: r.source,
            board_seq: r.seq,
            n_valid: r.n_valid,
            t_board_us: r.t_board_us,
            host_unix_ns: Some(host_unix_ns(r.host_ns)),
            status,
            fused: r.est.fused,
            fused_var: r.est.fused_std.map(|s| s * s),
            average: r.average,
            accel: r.accel,
            ..Self::EMPTY
        }
        .with_attitude(&r.est.att)
    }

    /// Fills the second level's fields (left absent until it is initialised).
    fn with_attitude(mut self, a: &crate::daemon::estimators::AttitudeEstimate) -> Self {
        self.attitude_flags = a.flags;
        if a.q.iter().all(|v| v.is_finite()) {
            self.status = self.status | Status::ATTITUDE_INITIALISED;
            self.corrected = a.corrected;
            self.quat = a.q;
            self.bias = a.bias;
            self.att_cov = a.cov_diag;
        }
        self
    }
}

/// Maps a host monotonic time ([`crate::daemon::frame::host_now_ns`]) to ns since the UNIX epoch,
/// with one offset taken at the first call (so the mapping is monotonic for the process's
/// lifetime; a later wall-clock step does not move it).
pub fn host_unix_ns(host_ns: u64) -> u64 {
    use std::sync::OnceLock;
    static OFFSET: OnceLock<i128> = OnceLock::new();
    let off = *OFFSET.get_or_init(|| {
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        wall - i128::from(crate::daemon::frame::host_now_ns())
    });
    (i128::from(host_ns) + off).clamp(0, i128::from(u64::MAX)) as u64
}
