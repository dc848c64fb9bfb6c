//! The `[udp]` table: [`UdpConfigRaw`] (serde, unknown keys are errors) validated into
//! [`UdpConfig`]; every error names its key (`udp.destinations[1]`, ...).
//!
//! ```toml
//! [udp]
//! destinations = ["127.0.0.1:9870", "[ff02::1%lo]:9870", "255.255.255.255:9870"]
//! format = "binary"          # binary | json (default binary)
//! samples_per_datagram = 1   # 1..=64 (default 1); binary: 10 fit a 1500-byte MTU
//! json_batch = false         # json: a top-level array per datagram (default false)
//! max_delay_ms = 50          # a partial batch goes out after this long (default 50)
//! multicast_ttl = 1          # IPv4 TTL / IPv6 hop limit of multicast (default 1)
//! multicast_loop = true      # multicast also to this host's listeners (default true)
//! broadcast = false          # allow broadcast destinations (SO_BROADCAST; default false)
//! ```
//!
//! Destinations are IP literals (no DNS lookups at load or reload), `ADDR:PORT` or
//! `[ADDR%IFACE]:PORT` for IPv6, where `IFACE` is an interface name (looked up in
//! `/sys/class/net/IFACE/ifindex`) or index; a link-local or multicast IPv6 address needs one.

use crate::config::key::KeyError;
use serde::Deserialize;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6};
use std::time::Duration;

/// The `[udp]` table as written.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UdpConfigRaw {
    #[serde(default)]
    pub destinations: Vec<String>,
    #[serde(default)]
    pub format: Option<UdpFormat>,
    #[serde(default)]
    pub samples_per_datagram: Option<i64>,
    #[serde(default)]
    pub json_batch: Option<bool>,
    #[serde(default)]
    pub max_delay_ms: Option<f64>,
    #[serde(default)]
    pub multicast_ttl: Option<i64>,
    #[serde(default)]
    pub multicast_loop: Option<bool>,
    #[serde(default)]
    pub broadcast: Option<bool>,
}

/// Payload format.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UdpFormat {
    #[default]
    Binary,
    Json,
}

/// What kind of address a destination is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DestinationKind {
    Unicast,
    /// IPv4 limited broadcast 255.255.255.255 (directed broadcasts such as
    /// 192.168.1.255 look like unicast here and need `broadcast = true` too).
    Broadcast,
    Multicast,
}

/// One validated destination.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Destination {
    pub addr: SocketAddr,
    pub kind: DestinationKind,
    /// As written in the config (for logs).
    pub text: String,
}

impl Destination {
    /// A unicast/multicast destination from an address (tests and the API).
    pub fn new(addr: SocketAddr) -> Self {
        Destination {
            addr,
            kind: kind_of(addr.ip()),
            text: addr.to_string(),
        }
    }
}

impl std::fmt::Display for Destination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// Validated `[udp]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct UdpConfig {
    pub destinations: Vec<Destination>,
    pub format: UdpFormat,
    pub samples_per_datagram: usize,
    pub json_batch: bool,
    pub max_delay: Duration,
    pub multicast_ttl: u32,
    pub multicast_loop: bool,
    pub broadcast: bool,
}

impl UdpConfig {
    /// Defaults with these destinations.
    pub fn with_destinations(destinations: Vec<Destination>) -> Self {
        UdpConfig {
            destinations,
            format: UdpFormat::Binary,
            samples_per_datagram: 1,
            json_batch: false,
            max_delay: Duration::from_millis(50),
            multicast_ttl: 1,
            multicast_loop: true,
            broadcast: false,
        }
    }
}

fn err(key: impl Into<String>, message: impl Into<String>) -> KeyError {
    KeyError {
        key: key.into(),
        message: message.into(),
    }
}

/// Most samples per datagram.
pub const MAX_SAMPLES_PER_DATAGRAM: usize = 64;

fn kind_of(ip: IpAddr) -> DestinationKind {
    match ip {
        IpAddr::V4(a) if a == Ipv4Addr::BROADCAST => DestinationKind::Broadcast,
        IpAddr::V4(a) if a.is_multicast() => DestinationKind::Multicast,
        IpAddr::V6(a) if a.is_multicast() => DestinationKind::Multicast,
        _ => DestinationKind::Unicast,
    }
}

fn interface_index(name: &str) -> Result<u32, String> {
    if let Ok(i) = name.parse::<u32>() {
        return Ok(i);
    }
    if name.is_empty() || name.contains('/') || name.contains("..") {
        return Err(format!("bad interface name `{name}`"));
    }
    let p = format!("/sys/class/net/{name}/ifindex");
    let s = std::fs::read_to_string(&p).map_err(|e| format!("interface `{name}`: {p}: {e}"))?;
    s.trim()
        .parse()
        .map_err(|_| format!("interface `{name}`: {p}: not a number"))
}

/// Parses `ADDR:PORT` or `[ADDR6(%IFACE)]:PORT`.
pub fn parse_socket_addr(s: &str) -> Result<SocketAddr, String> {
    let s = s.trim();
    if let Some(rest) = s.strip_prefix('[') {
        let (inside, port) = rest
            .split_once("]:")
            .ok_or_else(|| format!("`{s}`: expected [IPV6]:PORT"))?;
        let (ip, scope) = match inside.split_once('%') {
            Some((ip, iface)) => (ip, interface_index(iface)?),
            None => (inside, 0),
        };
        let ip: Ipv6Addr = ip
            .parse()
            .map_err(|_| format!("`{s}`: `{ip}` is not an IPv6 address"))?;
        let port: u16 = port
            .parse()
            .map_err(|_| format!("`{s}`: `{port}` is not a port"))?;
        return Ok(SocketAddr::V6(SocketAddrV6::new(ip, port, 0, scope)));
    }
    let (ip, port) = s
        .rsplit_once(':')
        .ok_or_else(|| format!("`{s}`: expected IPV4:PORT or [IPV6]:PORT"))?;
    let ip: Ipv4Addr = ip.parse().map_err(|_| {
        format!("`{s}`: `{ip}` is not an IPv4 address (host names are not looked up)")
    })?;
    let port: u16 = port
        .parse()
        .map_err(|_| format!("`{s}`: `{port}` is not a port"))?;
    Ok(SocketAddr::V4(SocketAddrV4::new(ip, port)))
}

fn parse_destination(s: &str, broadcast: bool) -> Result<Destination, String> {
    let addr = parse_socket_addr(s)?;
    if addr.port() == 0 {
        return Err(format!("`{s}`: port 0"));
    }
    if addr.ip().is_unspecified() {
        return Err(format!("`{s}`: unspecified address"));
    }
    let kind = kind_of(addr.ip());
    if kind == DestinationKind::Broadcast && !broadcast {
        return Err(format!(
            "`{s}` is a broadcast address: set `broadcast = true`"
        ));
    }
    if let SocketAddr::V6(a) = addr {
        let link_local = (a.ip().segments()[0] & 0xffc0) == 0xfe80;
        let mc_link = a.ip().is_multicast() && (a.ip().octets()[1] & 0x0f) <= 2;
        if (link_local || mc_link) && a.scope_id() == 0 {
            return Err(format!(
                "`{s}`: a link-local IPv6 address needs an interface, e.g. [{}%eth0]:{}",
                a.ip(),
                a.port()
            ));
        }
    }
    Ok(Destination {
        addr,
        kind,
        text: s.trim().to_string(),
    })
}

impl UdpConfigRaw {
    /// Validates into typed settings; `prefix` is the table's key path (`udp`).
    pub fn validate(&self, prefix: &str) -> Result<UdpConfig, KeyError> {
        let key = |k: &str| format!("{prefix}.{k}");
        let mut c = UdpConfig::with_destinations(Vec::new());
        c.broadcast = self.broadcast.unwrap_or(false);
        if self.destinations.is_empty() {
            return Err(err(key("destinations"), "at least one destination"));
        }
        for (i, d) in self.destinations.iter().enumerate() {
            let dest = parse_destination(d, c.broadcast)
                .map_err(|m| err(format!("{prefix}.destinations[{i}]"), m))?;
            if c.destinations.iter().any(|o| o.addr == dest.addr) {
                return Err(err(
                    format!("{prefix}.destinations[{i}]"),
                    format!("`{d}` is listed twice"),
                ));
            }
            c.destinations.push(dest);
        }
        c.format = self.format.unwrap_or_default();
        c.json_batch = self.json_batch.unwrap_or(false);
        if self.json_batch.is_some() && c.format != UdpFormat::Json {
            return Err(err(key("json_batch"), "only with format = \"json\""));
        }
        if let Some(n) = self.samples_per_datagram {
            if !(1..=MAX_SAMPLES_PER_DATAGRAM as i64).contains(&n) {
                return Err(err(
                    key("samples_per_datagram"),
                    format!("{n}: must be 1..={MAX_SAMPLES_PER_DATAGRAM}"),
                ));
            }
            if n > 1 && c.format == UdpFormat::Json && !c.json_batch {
                return Err(err(
                    key("samples_per_datagram"),
                    "more than one JSON sample per datagram needs json_batch = true",
                ));
            }
            c.samples_per_datagram = n as usize;
        }
        if let Some(ms) = self.max_delay_ms {
            if !(ms.is_finite() && (0.0..=10_000.0).contains(&ms)) {
                return Err(err(key("max_delay_ms"), format!("{ms}: must be 0..=10000")));
            }
            c.max_delay = Duration::from_secs_f64(ms * 1e-3);
        }
        if let Some(t) = self.multicast_ttl {
            if !(0..=255).contains(&t) {
                return Err(err(key("multicast_ttl"), format!("{t}: must be 0..=255")));
            }
            c.multicast_ttl = t as u32;
        }
        c.multicast_loop = self.multicast_loop.unwrap_or(true);
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(t: &str) -> UdpConfigRaw {
        toml::from_str(t).unwrap()
    }

    #[test]
    fn destinations_of_every_kind() {
        let c = raw(r#"destinations = ["127.0.0.1:9870", "[::1]:9871", "[ff02::1%1]:9872", "239.1.2.3:9873", "255.255.255.255:9874"]
            broadcast = true"#)
        .validate("udp")
        .unwrap();
        let kinds: Vec<_> = c.destinations.iter().map(|d| d.kind).collect();
        use DestinationKind::*;
        assert_eq!(kinds, [Unicast, Unicast, Multicast, Multicast, Broadcast]);
        assert_eq!(c.destinations[2].addr, "[ff02::1%1]:9872".parse().unwrap());
        assert_eq!(c.samples_per_datagram, 1);
        assert_eq!(c.format, UdpFormat::Binary);
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (r#"destinations = []"#, "udp.destinations"),
            (r#"destinations = ["localhost:1"]"#, "udp.destinations[0]"),
            (
                r#"destinations = ["1.2.3.4:1", "1.2.3.4:0"]"#,
                "udp.destinations[1]",
            ),
            (
                r#"destinations = ["255.255.255.255:1"]"#,
                "udp.destinations[0]",
            ),
            (r#"destinations = ["[ff02::1]:1"]"#, "udp.destinations[0]"),
            (
                r#"destinations = ["[ff02::1%no-such-if]:1"]"#,
                "udp.destinations[0]",
            ),
            (
                r#"destinations = ["1.2.3.4:1", "1.2.3.4:1"]"#,
                "udp.destinations[1]",
            ),
            (
                r#"destinations = ["1.2.3.4:1"]
                samples_per_datagram = 65"#,
                "udp.samples_per_datagram",
            ),
            (
                r#"destinations = ["1.2.3.4:1"]
                format = "json"
                samples_per_datagram = 4"#,
                "udp.samples_per_datagram",
            ),
            (
                r#"destinations = ["1.2.3.4:1"]
                json_batch = true"#,
                "udp.json_batch",
            ),
            (
                r#"destinations = ["1.2.3.4:1"]
                multicast_ttl = 256"#,
                "udp.multicast_ttl",
            ),
            (
                r#"destinations = ["1.2.3.4:1"]
                max_delay_ms = -1.0"#,
                "udp.max_delay_ms",
            ),
        ];
        for (t, k) in cases {
            let e = raw(t).validate("udp").unwrap_err();
            assert_eq!(e.key, k, "{t}: {e}");
        }
    }

    #[test]
    fn unknown_keys_are_rejected() {
        assert!(toml::from_str::<UdpConfigRaw>("destination = []").is_err());
        assert!(toml::from_str::<UdpConfigRaw>("format = \"cbor\"").is_err());
    }
}
