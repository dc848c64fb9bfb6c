#!/usr/bin/env python3
"""CPU and resident memory of the daemon over a long run, with every output on and no
viewer connected.

A simulated board (`vgyro simulate --pty`, a separate process, so its CPU is not counted)
streams N = 3 at 200 Hz into a pseudo-terminal; `vgyro run` reads it through the serial
path with the first level, the attitude filter and online identification, forwards every
sample over UDP (to a socket this script drains), and feeds Rerun with three sinks at
once: connect (to a port where no viewer listens), serve (no client ever joins) and save
(an .rrd file). Every --every seconds the daemon's CPU time (utime + stime from
/proc/PID/stat) and VmRSS are sampled.

Prints a table (minute, CPU % of one core over the last interval, RSS MiB) and a summary:
CPU over the whole run and over its last 10 minutes, RSS at the end and its peak.

With --ros2 the daemon also publishes over DDS (`[ros2]`, loopback only) to a Cyclone DDS
subscriber (tests/integration/ros2_dds/subscribe.py, a separate process whose CPU is not
counted), and the latency of the Imu samples is printed at the end in its two parts, each
on one host clock: board frame received -> DDS write done (the publisher's own health
message, `output_lag_p99_ms` of its `vgyro: outputs` status, p99 per second; the worst
second is printed) and DDS write -> sample received by the subscriber (its RTPS source
timestamp against its receive time, every sample: p50, p99, max).

    python3 bench/soak.py [--minutes 60] [--every 60] [--bin target/release/vgyro] [--ros2]
"""

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time



def task_cpu_s(path):
    """Time on CPU of one task, s: the scheduler's own nanosecond count (schedstat).
    (utime/stime are sampled at the timer tick.)"""
    with open(f"{path}/schedstat") as f:
        return int(f.read().split()[0]) * 1e-9


def cpu_s(pid):
    """All threads of the process (threads are long-lived here)."""
    total = 0.0
    for t in os.listdir(f"/proc/{pid}/task"):
        try:
            total += task_cpu_s(f"/proc/{pid}/task/{t}")
        except OSError:
            pass
    return total


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--every", type=float, default=60.0, help="sampling period, s")
    ap.add_argument("--no-rerun", action="store_true", help="without the [rerun] table")
    ap.add_argument("--sinks", default="connect,serve,save",
                    help="Rerun sinks, comma-separated (connect, serve, save)")
    ap.add_argument("--threads", action="store_true", help="print CPU per thread at the end")
    ap.add_argument("--ros2", action="store_true",
                    help="[ros2] on, with a Cyclone DDS subscriber; prints the latency")
    ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"),
                                                  "release", "vgyro"))
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    d = tempfile.mkdtemp(prefix="vgyro-soak-")
    link = os.path.join(d, "board")
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp_port = udp.getsockname()[1]
    nobody = socket.socket()
    nobody.bind(("127.0.0.1", 0))
    dead_port = nobody.getsockname()[1]
    nobody.close()
    serve = socket.socket()
    serve.bind(("127.0.0.1", 0))
    serve_port = serve.getsockname()[1]
    serve.close()
    demo = open(os.path.join(root, "config", "demo.toml")).read()
    board_cfg = os.path.join(d, "board.toml")
    open(board_cfg, "w").write(demo)
    daemon_cfg = os.path.join(d, "daemon.toml")
    text = demo.replace('source = "simulator"', 'source = "serial"')
    text = text.replace("[run]", f'[[serial]]\nport = "{link}"\n\n[run]')
    text += (f"\n[online]\nmin_stationary_s = 120\nretune_period_s = 60\n"
             f"\n[udp]\ndestinations = [\"127.0.0.1:{udp_port}\"]\nformat = \"binary\"\n"
             )
    if not a.no_rerun:
        sinks = a.sinks.split(",")
        text += "\n[rerun]\n"
        if "connect" in sinks:
            text += f"connect = \"rerun+http://127.0.0.1:{dead_port}/proxy\"\n"
        if "serve" in sinks:
            text += f"serve_port = {serve_port}\n"
        if "save" in sinks:
            text += f"save = \"{os.path.join(d, 'soak.rrd')}\"\n"
    duration = a.minutes * 60.0
    sub = None
    if a.ros2:
        domain = 100 + os.getpid() % 120
        text += f"\n[ros2]\ndomain_id = {domain}\ninterfaces = [\"127.0.0.1\"]\n"
        here = os.path.join(root, "tests", "integration", "ros2_dds")
        env = dict(os.environ, CYCLONEDDS_URI="file://" + os.path.join(here, "cyclonedds.xml"))
        sub = subprocess.Popen([sys.executable, os.path.join(here, "subscribe.py"),
                                "--domain", str(domain), "--gyros", "3", "--idle-s", "5",
                                "--timeout-s", str(duration + 120)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
        if sub.stderr.readline().strip() != "ready":
            sys.exit("the Cyclone DDS subscriber did not start")
    open(daemon_cfg, "w").write(text)
    board = subprocess.Popen([a.bin, "simulate", "--config", board_cfg, "--duration-s",
                              str(duration + 120), "--pty", "--pty-link", link],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        if os.path.exists(link):
            break
        time.sleep(0.05)
    log = open(os.path.join(d, "daemon.log"), "w")
    daemon = subprocess.Popen([a.bin, "run", "--config", daemon_cfg, "--duration-s",
                               str(duration + 30)], stdout=subprocess.DEVNULL, stderr=log)
    received = [0]

    def drain():
        udp.settimeout(1.0)
        while daemon.poll() is None:
            try:
                udp.recv(65536)
                received[0] += 1
            except socket.timeout:
                pass

    threading.Thread(target=drain, daemon=True).start()
    t0 = time.monotonic()
    c0 = cpu_s(daemon.pid)
    rows = []
    last_t, last_c = t0, c0
    print("minute  cpu_%  rss_MiB  datagrams")
    try:
        while time.monotonic() - t0 < duration:
            time.sleep(a.every)
            if daemon.poll() is not None:
                sys.exit(f"daemon exited early ({daemon.returncode}); log: {log.name}")
            now, c = time.monotonic(), cpu_s(daemon.pid)
            rss = rss_mib(daemon.pid)
            pct = 100.0 * (c - last_c) / (now - last_t)
            rows.append((now - t0, pct, rss, c))
            print(f"{(now - t0) / 60:6.1f}  {pct:5.2f}  {rss:7.1f}  {received[0]}", flush=True)
            last_t, last_c = now, c
    finally:
        if a.threads and daemon.poll() is None:
            per = []
            for t in os.listdir(f"/proc/{daemon.pid}/task"):
                try:
                    name = open(f"/proc/{daemon.pid}/task/{t}/comm").read().strip()
                    per.append((task_cpu_s(f"/proc/{daemon.pid}/task/{t}"), name))
                except OSError:
                    pass
            el = time.monotonic() - t0
            print("per thread, % of one core since start:",
                  ", ".join(f"{n} {100 * c / el:.2f}" for c, n in sorted(per, reverse=True) if c > 0))
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(timeout=10)
        board.send_signal(signal.SIGTERM)
        board.wait(timeout=10)
    total = rows[-1]
    tail = [r for r in rows if r[0] >= total[0] - 600] or rows
    cpu_all = 100.0 * (total[3] - c0) / total[0]
    cpu_tail = sum(r[1] for r in tail) / len(tail)
    print(f"summary: {total[0] / 60:.1f} min, CPU {cpu_all:.2f} % of one core "
          f"(last 10 min {cpu_tail:.2f} %), RSS at end {total[2]:.1f} MiB, "
          f"peak {max(r[2] for r in rows):.1f} MiB, {received[0]} datagrams; daemon "
          f"exit {daemon.returncode}; files in {d}")
    if sub is not None:
        import json
        got = json.loads(sub.communicate(timeout=120)[0])
        lat = sorted((m["recv"] - m["sent"]) / 1e6 for m in got["imu"])
        pick = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))]
        lags = [float(s["values"]["output_lag_p99_ms"]) for h in got["health"]
                for s in h["status"] if s["name"] == "vgyro: outputs"
                and s["values"]["output_lag_p99_ms"] != "nan"]
        lags.sort()
        print(f"ros2: {len(lat)} Imu received, {sum(len(got[f'gyro{i}']) for i in range(3))} "
              f"gyro samples, {len(got['health'])} health; frame received -> DDS write p99 "
              f"per second: median {lags[len(lags) // 2]:.3f} ms, worst {lags[-1]:.3f} ms; "
              f"DDS write -> sample received p50 {pick(0.5):.3f} ms, p99 {pick(0.99):.3f} ms, "
              f"max {lat[-1]:.3f} ms")


if __name__ == "__main__":
    main()
