#!/usr/bin/env python3
"""CPU and resident memory of `vgyro run` serving the web viewer, with no browser and
with one headless Chromium connected (tests/integration/web_viewer/browser.py), on the
demo's simulated board (N = 3 at 200 Hz, in the daemon's own process).

Phases, each --phase-s long, one daemon throughout:
  none      the web viewer served, nobody connected;
  one       one browser connected for the whole phase;
  churn     browsers that connect, load the viewer, and leave, one after the other;
  after     nobody again (memory returns or stays bounded).
Prints per phase: the daemon's CPU (% of one core, schedstat of every thread), VmRSS
(MiB) at its end and its peak, and RssAnon at its end (VmRSS also counts the binary's
file-backed pages, among them the Wasm once served); Chromium's own CPU is not counted.
With --series-s T, also RssAnon and the visits so far every T seconds of every phase
(whether memory stays bounded while browsers come and go).

    python3 docs/rerun/web_viewer_cost.py --bin $CARGO_TARGET_DIR/release/vgyro [--phase-s 120]
        [--phases none,one,churn,after] [--churn-s S] [--warmup-s 10] [--series-s 30]
        [--serve-memory-mib 16]
"""

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BROWSER = os.path.join(ROOT, "tests/integration/web_viewer/browser.py")
sys.path.insert(0, os.path.join(ROOT, "bench"))
from soak import cpu_s, rss_mib  # noqa: E402  (the soak's schedstat and VmRSS readers)


def rss_anon_mib(pid):
    """The anonymous part of VmRSS (heap, stacks; not the binary's file-backed pages such
    as the served Wasm), MiB."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--phase-s", type=float, default=120.0)
    ap.add_argument("--churn-s", type=float, help="length of the churn phase (default --phase-s)")
    ap.add_argument("--phases", default="none,one,churn,after")
    ap.add_argument("--warmup-s", type=float, default=10.0,
                    help="before the first phase (start-up; the serve history filling)")
    ap.add_argument("--series-s", type=float, default=0.0)
    ap.add_argument("--serve-memory-mib", type=float, default=16.0)
    ap.add_argument("--chromium", default="chromium")
    a = ap.parse_args()
    web, grpc = free_port(), free_port()
    d = tempfile.mkdtemp(prefix="vgyro-webcost-")
    cfg = os.path.join(d, "demo.toml")
    with open(os.path.join(ROOT, "config/demo.toml")) as f:
        text = f.read()
    with open(cfg, "w") as f:
        f.write(text + f"\n[rerun]\nserve_port = {grpc}\nweb_viewer_port = {web}\n"
                f"serve_memory_limit_mib = {a.serve_memory_mib}\n")
    daemon = subprocess.Popen([a.bin, "run", "--config", cfg], stdout=subprocess.DEVNULL,
                              stderr=open(os.path.join(d, "daemon.log"), "w"))
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
    time.sleep(a.warmup_s)

    def browser(hold_s):
        return subprocess.Popen(
            [sys.executable, BROWSER, "--url", url, "--out", os.path.join(d, "shot.png"),
             "--chromium", a.chromium, "--hold-s", str(hold_s), "--settle-s", "1",
             "--interval-s", "1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    rows = []
    start = time.monotonic()
    for phase in a.phases.split(","):
        length = a.churn_s if phase == "churn" and a.churn_s else a.phase_s
        c0, t0 = cpu_s(daemon.pid), time.monotonic()
        peak = 0.0
        b = browser(length) if phase == "one" else None
        visits = 0
        next_series = t0
        while time.monotonic() - t0 < length:
            if phase == "churn" and (b is None or b.poll() is not None):
                b = browser(0)
                visits += 1
            peak = max(peak, rss_mib(daemon.pid))
            if a.series_s > 0 and time.monotonic() >= next_series:
                print(f"series phase={phase} t_s={time.monotonic() - start:.0f} visits={visits}"
                      f" rss_anon_mib={rss_anon_mib(daemon.pid):.1f}"
                      f" rss_mib={rss_mib(daemon.pid):.1f}", flush=True)
                next_series += a.series_s
            time.sleep(1.0)
        c1, t1 = cpu_s(daemon.pid), time.monotonic()
        if b is not None:
            b.kill()
            b.wait()
        rows.append((phase, 100.0 * (c1 - c0) / (t1 - t0), rss_mib(daemon.pid), peak,
                     rss_anon_mib(daemon.pid), visits))
    daemon.terminate()
    daemon.wait(timeout=20)
    print(f"{'phase':<8}{'cpu_%':>8}{'rss_mib':>10}{'peak_mib':>10}{'anon_mib':>10}{'visits':>8}")
    for p, cpu, rss, peak, anon, v in rows:
        print(f"{p:<8}{cpu:>8.1f}{rss:>10.1f}{peak:>10.1f}{anon:>10.1f}{v:>8}")


if __name__ == "__main__":
    main()
