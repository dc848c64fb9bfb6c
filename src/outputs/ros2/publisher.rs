//! The DDS publisher thread (RustDDS): one participant, one writer per topic, created as
//! the topics appear (a board's first sample, a gyro's first valid sample).
//!
//! Discovery: RustDDS announces itself by SPDP multicast on the interfaces it may use and,
//! for participants on the same host, by unicast to the well-known SPDP ports of
//! 127.0.0.1 (its `same_host_loopback`, on by default), so a subscriber on this host is
//! found even where `lo` has no multicast. `[ros2] interfaces` restricts the interfaces
//! (e.g. `["127.0.0.1"]`: nothing leaves the host).
//!
//! The messages are encoded by [`crate::outputs::ros2_msgs`] into one reused buffer; the
//! writer gets them as bytes ([`Encoded`]), so DDS and MCAP carry the same CDR.

use super::{Reliability, Ros2Consumer, Ros2Context, Ros2Sample, Ros2Settings, Ros2Summary};
use crate::outputs::ros2_msgs::{self as msgs, HealthExtra, MsgType, StampClock};
use crate::outputs::telemetry::HealthTracker;
use crossbeam_channel::TryRecvError;
use rustdds::bytes::Bytes;
use rustdds::no_key::{DataWriter, SerializerAdapter};
use rustdds::{
    policy, DomainParticipant, DomainParticipantBuilder, Publisher, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use std::collections::btree_map::Entry;
use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// A message already in CDR, without its 4-byte encapsulation header (RustDDS writes it
/// from [`SerializerAdapter::output_encoding`]).
struct Encoded(Bytes);

struct AsIs;

impl SerializerAdapter<Encoded> for AsIs {
    type Error = std::convert::Infallible;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &Encoded) -> Result<Bytes, Self::Error> {
        Ok(value.0.clone())
    }
}

type Writer = DataWriter<Encoded, AsIs>;

/// The topics of one board.
struct Board {
    clock: StampClock,
    imu: Writer,
    gyros: BTreeMap<usize, Writer>,
}

struct Dds {
    participant: DomainParticipant,
    publisher: Publisher,
    qos: QosPolicies,
    settings: Ros2Settings,
    n_sources: usize,
    buf: Vec<u8>,
    summary: Ros2Summary,
}

impl Dds {
    fn open(settings: Ros2Settings, n_sources: usize) -> Result<Dds, String> {
        let mut b = DomainParticipantBuilder::new(settings.domain_id);
        if !settings.interfaces.is_empty() {
            b = b.with_only_networks(settings.interfaces.iter().copied());
        }
        let participant = b.build().map_err(|e| {
            format!(
                "[ros2] domain_id {}: DDS participant: {e}",
                settings.domain_id
            )
        })?;
        let reliability = match settings.reliability {
            Reliability::BestEffort => policy::Reliability::BestEffort,
            Reliability::Reliable => policy::Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(100),
            },
        };
        let qos = QosPolicyBuilder::new()
            .reliability(reliability)
            .history(policy::History::KeepLast {
                depth: settings.history_depth,
            })
            .durability(policy::Durability::Volatile)
            .build();
        let publisher = participant
            .create_publisher(&qos)
            .map_err(|e| format!("[ros2]: DDS publisher: {e}"))?;
        Ok(Dds {
            participant,
            publisher,
            qos,
            settings,
            n_sources,
            buf: Vec::with_capacity(1024),
            summary: Ros2Summary::default(),
        })
    }

    /// A writer of `ty` on the ROS name `name` (`rt` + name in DDS).
    fn writer(&self, name: &str, ty: &MsgType) -> Result<Writer, String> {
        let topic = self
            .participant
            .create_topic(
                format!("rt{name}"),
                ty.dds.to_string(),
                &self.qos,
                TopicKind::NoKey,
            )
            .map_err(|e| format!("[ros2] topic {name}: {e}"))?;
        self.publisher
            .create_datawriter_no_key::<Encoded, AsIs>(&topic, None)
            .map_err(|e| format!("[ros2] writer of {name}: {e}"))
    }

    fn name(&self, source: u8, leaf: &str) -> String {
        msgs::topic(&self.settings.topic_prefix, self.n_sources, source, leaf)
    }

    /// Writes what `self.buf` holds.
    fn write(summary: &mut Ros2Summary, buf: &[u8], w: &Writer) {
        // The source timestamp (RTPS INFO_TS) lets a subscriber see when it was written.
        let now = Some(rustdds::Timestamp::now());
        match w.write(Encoded(Bytes::copy_from_slice(&buf[4..])), now) {
            Ok(()) => summary.samples_written += 1,
            Err(e) => {
                if summary.write_errors == 0 {
                    tracing::warn!(error = %e, "ROS 2 publisher: a DDS write failed (counted; logged once)");
                    summary.first_write_error = Some(e.to_string());
                }
                summary.write_errors += 1;
            }
        }
    }
}

/// Starts the thread; returns once its DDS entities exist (or failed to).
pub(super) fn spawn(
    settings: Ros2Settings,
    ctx: Ros2Context,
    queue: Ros2Consumer,
) -> Result<std::thread::JoinHandle<Ros2Summary>, String> {
    let (ready_tx, ready_rx) = crossbeam_channel::bounded::<Result<(), String>>(1);
    let h = std::thread::Builder::new()
        .name("vgyro-ros2".into())
        .spawn(move || {
            let opened = Dds::open(settings, ctx.n_sources).and_then(|d| {
                let health = d.writer(
                    &format!("{}/health", d.settings.topic_prefix),
                    &msgs::DIAGNOSTIC_ARRAY,
                )?;
                Ok((d, health))
            });
            match opened {
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    Ros2Summary::default()
                }
                Ok((d, health)) => {
                    let _ = ready_tx.send(Ok(()));
                    run(d, health, ctx, queue)
                }
            }
        })
        .map_err(|e| format!("[ros2]: cannot start its thread: {e}"))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(h),
        Ok(Err(e)) => {
            let _ = h.join();
            Err(e)
        }
        Err(_) => Err("[ros2]: the publisher thread ended during its start".into()),
    }
}

fn run(mut d: Dds, health_writer: Writer, ctx: Ros2Context, queue: Ros2Consumer) -> Ros2Summary {
    let period = Duration::from_secs_f64(d.settings.health_period_s);
    let mut tracker = HealthTracker::new(
        ctx.sources.clone(),
        ctx.filter.clone(),
        crate::daemon::frame::host_now_ns(),
    );
    let mut next_health = Instant::now() + period;
    let mut boards: BTreeMap<u8, Board> = BTreeMap::new();
    let mut attitude_estimating = false;
    let health = |d: &mut Dds, tracker: &mut HealthTracker, estimating: bool| {
        let now = crate::daemon::frame::host_now_ns();
        let snap = tracker.snapshot(now, 0);
        let drops = queue.dropped.load(Ordering::Relaxed);
        let extra = HealthExtra {
            outputs: &[("ros2_queue_drops", drops)],
            attitude: ctx.attitude.then_some(estimating),
            no_visual: true,
        };
        let stamp = crate::outputs::udp::host_unix_ns(now);
        msgs::diagnostic_array(&mut d.buf, &snap, &extra, stamp, &d.settings.frame_id);
        Dds::write(&mut d.summary, &d.buf, &health_writer);
    };
    // Woken by the filter thread once per pass, not per sample (see the module doc).
    queue.register();
    'run: loop {
        loop {
            match queue.rx.try_recv() {
                Ok(s) => {
                    if let Err(e) = publish(&mut d, &mut boards, &s) {
                        tracing::error!(error = %e, "ROS 2 publisher stopped; the daemon goes on without it");
                        break 'run;
                    }
                    attitude_estimating = s.row.est.att.q.iter().all(|v| v.is_finite());
                    tracker.record_lag(
                        crate::daemon::frame::host_now_ns().saturating_sub(s.row.host_ns),
                    );
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => break 'run,
            }
        }
        let now = Instant::now();
        if now >= next_health {
            health(&mut d, &mut tracker, attitude_estimating);
            next_health = (next_health + period).max(now);
        }
        std::thread::park_timeout(
            next_health
                .saturating_duration_since(Instant::now())
                .min(super::PARK_MAX),
        );
    }
    health(&mut d, &mut tracker, attitude_estimating);
    // What is left in the queue after a stop is lost, and counted.
    let left = queue.rx.try_iter().count() as u64;
    d.summary.queue_drops = queue.dropped.load(Ordering::Relaxed) + left;
    d.summary.clone()
}

/// The Imu and the gyros of one sample.
fn publish(d: &mut Dds, boards: &mut BTreeMap<u8, Board>, s: &Ros2Sample) -> Result<(), String> {
    let r = &s.row;
    let b = match boards.entry(r.source) {
        Entry::Occupied(e) => e.into_mut(),
        Entry::Vacant(v) => v.insert(Board {
            clock: StampClock::default(),
            imu: d.writer(&d.name(r.source, "imu"), &msgs::IMU)?,
            gyros: BTreeMap::new(),
        }),
    };
    let stamp = b.clock.stamp(r.t_board_us, r.host_ns);
    let rate = d.settings.angular_velocity;
    msgs::imu_message(&mut d.buf, r, stamp, &d.settings.frame_id, rate);
    Dds::write(&mut d.summary, &d.buf, &b.imu);
    if d.settings.raw_gyros {
        for (i, g) in msgs::valid_gyros(&s.gyros) {
            let w = match b.gyros.entry(i) {
                Entry::Occupied(e) => e.into_mut(),
                Entry::Vacant(v) => v.insert(d.writer(
                    &d.name(r.source, &format!("gyro{i}")),
                    &msgs::VECTOR3_STAMPED,
                )?),
            };
            msgs::vector3_stamped(&mut d.buf, g, stamp, &d.settings.frame_id);
            Dds::write(&mut d.summary, &d.buf, w);
        }
    }
    Ok(())
}
