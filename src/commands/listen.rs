//! `vgyro listen ADDR`: binds a UDP socket (joining the group when ADDR is a multicast
//! address), decodes every datagram of either UDP output format (binary or JSON, told
//! apart by the binary magic) and prints one line per sample: text by default, JSON with
//! `--json`. The user's first check that the daemon's output arrives, and the reference
//! client of `protocol/SPEC.md` "UDP output format". A datagram that does not decode is
//! reported on stderr and skipped; lost binary datagrams are reported from the sequence.

use anyhow::Context;
use std::io::Write;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};
use vgyro::outputs::udp::config::parse_socket_addr;
use vgyro::outputs::udp::format::{decode_any, Decoded, JsonSample};
use vgyro::outputs::udp::UdpSample;

/// Arguments of `vgyro listen`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Address to listen on: `0.0.0.0:9870`, `[::]:9870`, a multicast group
    /// (`239.1.2.3:9870`, `[ff02::1%eth0]:9870`). Port 0 picks a free port (printed on
    /// stderr).
    pub addr: String,
    /// Print one JSON object per sample (the JSON format's object) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Exit after this many samples.
    #[arg(long)]
    pub count: Option<u64>,
    /// Exit after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// IPv4 multicast: the local interface address to join on (default: any).
    #[arg(long)]
    pub interface_v4: Option<Ipv4Addr>,
}

fn bind(addr: SocketAddr, iface_v4: Option<Ipv4Addr>) -> anyhow::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let s = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    match addr.ip() {
        IpAddr::V4(g) if g.is_multicast() => {
            s.set_reuse_address(true)?;
            let any: SocketAddr = (Ipv4Addr::UNSPECIFIED, addr.port()).into();
            s.bind(&any.into()).with_context(|| format!("bind {any}"))?;
            s.join_multicast_v4(&g, &iface_v4.unwrap_or(Ipv4Addr::UNSPECIFIED))
                .with_context(|| format!("join {g}"))?;
        }
        IpAddr::V6(g) if g.is_multicast() => {
            s.set_reuse_address(true)?;
            s.set_only_v6(true)?;
            let scope = match addr {
                SocketAddr::V6(a) => a.scope_id(),
                SocketAddr::V4(_) => 0,
            };
            let any: SocketAddr = (Ipv6Addr::UNSPECIFIED, addr.port()).into();
            s.bind(&any.into()).with_context(|| format!("bind {any}"))?;
            s.join_multicast_v6(&g, scope)
                .with_context(|| format!("join {g} on interface {scope}"))?;
        }
        _ => {
            if addr.is_ipv6() {
                s.set_only_v6(false).ok();
            }
            s.bind(&addr.into())
                .with_context(|| format!("bind {addr}"))?;
        }
    }
    Ok(s.into())
}

fn text_line(s: &UdpSample) -> String {
    let v = |a: &[f64]| {
        let parts: Vec<String> = a.iter().map(|x| format!("{x:+.6e}")).collect();
        format!("[{}]", parts.join(" "))
    };
    let mut line = format!(
        "src {} seq {:5} t {:.6} s n {} fused {} rad/s var {} avg {}",
        s.source,
        s.board_seq,
        s.t_board_us as f64 * 1e-6,
        s.n_valid,
        v(&s.fused),
        v(&s.fused_var),
        v(&s.average)
    );
    if s.quat.iter().all(|x| x.is_finite()) {
        line.push_str(&format!(
            " q {} bias {} cov {}",
            v(&s.quat),
            v(&s.bias),
            v(&s.att_cov)
        ));
    }
    line.push_str(&format!(
        " status {:#06x} flags {:#x}",
        s.status.0, s.attitude_flags
    ));
    line
}

/// Runs `vgyro listen`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let addr = parse_socket_addr(&args.addr).map_err(|e| anyhow::anyhow!("ADDR {e}"))?;
    let sock = bind(addr, args.interface_v4)?;
    sock.set_read_timeout(Some(Duration::from_millis(200)))?;
    eprintln!("vgyro listen: listening on {}", sock.local_addr()?);
    let deadline = match args.duration_s {
        Some(d) if d.is_finite() && d >= 0.0 => Some(Instant::now() + Duration::from_secs_f64(d)),
        Some(d) => anyhow::bail!("--duration-s {d}: must be >= 0"),
        None => None,
    };
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut buf = vec![0u8; 65_536];
    let mut samples = 0u64;
    let mut next_seq: Option<u32> = None;
    loop {
        if args.count.is_some_and(|n| samples >= n) || deadline.is_some_and(|d| Instant::now() >= d)
        {
            return Ok(());
        }
        let (n, from) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => return Err(e).context("recv"),
        };
        let decoded = match decode_any(&buf[..n]) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("vgyro listen: {n} bytes from {from}: {e}");
                continue;
            }
        };
        let list = match decoded {
            Decoded::Binary(h, list) => {
                if let Some(want) = next_seq {
                    if h.seq != want {
                        eprintln!(
                            "vgyro listen: datagram seq {} (expected {want}): {} lost",
                            h.seq,
                            h.seq.wrapping_sub(want)
                        );
                    }
                }
                next_seq = Some(h.seq.wrapping_add(1));
                list
            }
            Decoded::Json(list) => list,
        };
        for s in &list {
            if args.count.is_some_and(|n| samples >= n) {
                break;
            }
            samples += 1;
            if args.json {
                serde_json::to_writer(&mut out, &JsonSample::from_sample(s))?;
                writeln!(out)?;
            } else {
                writeln!(out, "{}", text_line(s))?;
            }
        }
        out.flush()?;
    }
}
