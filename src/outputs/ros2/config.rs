//! `[ros2]`: the DDS publisher's settings (raw as written, validated; errors name the key).

use crate::config::key::KeyError;
use crate::outputs::ros2_msgs::{check_topic_prefix, ImuRate};
use std::net::IpAddr;

/// `[ros2]` as written in the file.
#[derive(Clone, Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2ConfigRaw {
    enabled: Option<bool>,
    domain_id: Option<i64>,
    topic_prefix: Option<String>,
    frame_id: Option<String>,
    angular_velocity: Option<String>,
    reliability: Option<String>,
    history_depth: Option<i64>,
    queue_capacity: Option<i64>,
    raw_gyros: Option<bool>,
    health_period_s: Option<f64>,
    interfaces: Option<Vec<String>>,
}

/// DDS reliability of the writers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reliability {
    /// The sensor-data profile (`rmw_qos_profile_sensor_data`): a late sample is worth
    /// nothing, so none is resent.
    BestEffort,
    /// Resent until acknowledged (bounded by the history depth; the writer never blocks
    /// the publisher thread for longer than a write's own time, see `publisher.rs`).
    Reliable,
}

/// Validated `[ros2]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Ros2Settings {
    /// DDS domain (ROS_DOMAIN_ID), 0..=232.
    pub domain_id: u16,
    pub topic_prefix: String,
    pub frame_id: String,
    pub angular_velocity: ImuRate,
    pub reliability: Reliability,
    /// KEEP_LAST depth of every writer, samples.
    pub history_depth: i32,
    /// Filter thread -> publisher queue, samples (full: the sample is dropped and counted).
    pub queue_capacity: usize,
    /// Publish `<prefix>/gyro<i>` per gyro.
    pub raw_gyros: bool,
    /// Host time between health messages, s.
    pub health_period_s: f64,
    /// Local addresses DDS uses (discovery, multicast, the locators it advertises); empty:
    /// every interface.
    pub interfaces: Vec<IpAddr>,
}

impl Default for Ros2Settings {
    fn default() -> Self {
        Ros2Settings {
            domain_id: 0,
            topic_prefix: "/vgyro".into(),
            frame_id: "vgyro".into(),
            angular_velocity: ImuRate::Corrected,
            reliability: Reliability::BestEffort,
            history_depth: 5,
            queue_capacity: 1024,
            raw_gyros: true,
            health_period_s: 1.0,
            interfaces: Vec::new(),
        }
    }
}

impl Ros2ConfigRaw {
    /// The validated settings (`None`: `enabled = false`); errors name the key under
    /// `prefix.`.
    pub fn validate(&self, prefix: &str) -> Result<Option<Ros2Settings>, KeyError> {
        let d = Ros2Settings::default();
        let key = |k: &str| format!("{prefix}.{k}");
        if self.enabled == Some(false) {
            return Ok(None);
        }
        let domain_id = self.domain_id.unwrap_or(0);
        // The RTPS port mapping (DDSI-RTPS 2.5, 9.6.1.1) fits domains 0..=232.
        if !(0..=232).contains(&domain_id) {
            return Err(KeyError::new(
                key("domain_id"),
                format!("{domain_id} is outside 0..=232"),
            ));
        }
        let topic_prefix = check_topic_prefix(&key("topic_prefix"), self.topic_prefix.as_deref())?;
        let frame_id = self.frame_id.clone().unwrap_or(d.frame_id);
        if frame_id.is_empty() || frame_id.contains('\0') {
            return Err(KeyError::new(key("frame_id"), "must be a non-empty name"));
        }
        let angular_velocity = match self.angular_velocity.as_deref() {
            None | Some("corrected") => ImuRate::Corrected,
            Some("fused") => ImuRate::Fused,
            Some(o) => {
                return Err(KeyError::new(
                    key("angular_velocity"),
                    format!("`{o}`: one of \"corrected\", \"fused\""),
                ))
            }
        };
        let reliability = match self.reliability.as_deref() {
            None | Some("best_effort") => Reliability::BestEffort,
            Some("reliable") => Reliability::Reliable,
            Some(o) => {
                return Err(KeyError::new(
                    key("reliability"),
                    format!("`{o}`: one of \"best_effort\", \"reliable\""),
                ))
            }
        };
        let history_depth = self.history_depth.unwrap_or(i64::from(d.history_depth));
        if !(1..=10_000).contains(&history_depth) {
            return Err(KeyError::new(
                key("history_depth"),
                format!("{history_depth} samples is outside 1..=10000"),
            ));
        }
        let queue_capacity = self.queue_capacity.unwrap_or(d.queue_capacity as i64);
        if !(16..=1 << 20).contains(&queue_capacity) {
            return Err(KeyError::new(
                key("queue_capacity"),
                format!("{queue_capacity} samples is outside 16..=1048576"),
            ));
        }
        let health_period_s = self.health_period_s.unwrap_or(d.health_period_s);
        if !(health_period_s.is_finite() && (0.1..=3600.0).contains(&health_period_s)) {
            return Err(KeyError::new(
                key("health_period_s"),
                format!("{health_period_s} s is outside [0.1, 3600]"),
            ));
        }
        let mut interfaces = Vec::new();
        for (i, a) in self.interfaces.iter().flatten().enumerate() {
            let ip: IpAddr = a.parse().map_err(|_| {
                KeyError::new(
                    format!("{prefix}.interfaces[{i}]"),
                    format!("`{a}`: an IP address of this host, such as 127.0.0.1"),
                )
            })?;
            interfaces.push(ip);
        }
        Ok(Some(Ros2Settings {
            domain_id: domain_id as u16,
            topic_prefix,
            frame_id,
            angular_velocity,
            reliability,
            history_depth: history_depth as i32,
            queue_capacity: queue_capacity as usize,
            raw_gyros: self.raw_gyros.unwrap_or(d.raw_gyros),
            health_period_s,
            interfaces,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        let raw: Ros2ConfigRaw = toml::from_str(text).expect("toml");
        raw.validate("ros2").expect_err(text).key
    }

    #[test]
    fn bad_keys_name_themselves() {
        assert_eq!(err("domain_id = 233"), "ros2.domain_id");
        assert_eq!(err("domain_id = -1"), "ros2.domain_id");
        assert_eq!(err("topic_prefix = \"vgyro\""), "ros2.topic_prefix");
        assert_eq!(err("frame_id = \"\""), "ros2.frame_id");
        assert_eq!(err("angular_velocity = \"raw\""), "ros2.angular_velocity");
        assert_eq!(err("reliability = \"keep\""), "ros2.reliability");
        assert_eq!(err("history_depth = 0"), "ros2.history_depth");
        assert_eq!(err("queue_capacity = 2"), "ros2.queue_capacity");
        assert_eq!(err("health_period_s = 0.0"), "ros2.health_period_s");
        assert_eq!(
            err("interfaces = [\"127.0.0.1\", \"lo\"]"),
            "ros2.interfaces[1]"
        );
    }

    #[test]
    fn an_empty_table_is_the_defaults_and_enabled_false_is_off() {
        let raw: Ros2ConfigRaw = toml::from_str("").expect("toml");
        assert_eq!(raw.validate("ros2"), Ok(Some(Ros2Settings::default())));
        let raw: Ros2ConfigRaw = toml::from_str("enabled = false").expect("toml");
        assert_eq!(raw.validate("ros2"), Ok(None));
    }
}
