#!/usr/bin/env python3
"""How far behind the board a browser that joins late shows the live view.

Starts `vgyro run` on the demo's simulated board (N = 3 at 200 Hz) serving the web
viewer, waits --join-after-s (the serve sink's history grows meanwhile), then opens the
page in headless Chromium (tests/integration/web_viewer/browser.py) and takes two
screenshots, --settle-s after the canvas shows and --interval-s after that. Prints, for
each screenshot, the board time the daemon had reached at that moment (from its
one-line-per-board-second log); the board time the viewer shows is the time panel's
cursor (`board_time +N.NNNs`, bottom left of the screenshot), read off the image.

    python3 docs/rerun/web_viewer_lag.py --bin $CARGO_TARGET_DIR/release/vgyro \
        --out-dir /tmp/lag [--join-after-s 60] [--settle-s 20] [--interval-s 10] \
        [--serve-memory-mib 16] [--visual-rate-hz 50] [--flush-period-ms 500]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BROWSER = os.path.join(ROOT, "tests/integration/web_viewer/browser.py")
sys.path.insert(0, HERE)
from web_viewer_cost import free_port  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--join-after-s", type=float, default=60.0)
    ap.add_argument("--settle-s", type=float, default=20.0)
    ap.add_argument("--interval-s", type=float, default=10.0)
    ap.add_argument("--serve-memory-mib", type=float, default=16.0)
    ap.add_argument("--visual-rate-hz", type=float, default=50.0)
    ap.add_argument("--flush-period-ms", type=float, default=500.0)
    ap.add_argument("--chromium", default="chromium")
    a = ap.parse_args()
    os.makedirs(a.out_dir, exist_ok=True)
    web, grpc = free_port(), free_port()
    cfg = os.path.join(tempfile.mkdtemp(prefix="vgyro-weblag-"), "demo.toml")
    with open(os.path.join(ROOT, "config/demo.toml")) as f:
        text = f.read()
    with open(cfg, "w") as f:
        f.write(text + f"\n[rerun]\nserve_port = {grpc}\nweb_viewer_port = {web}\n"
                f"serve_memory_limit_mib = {a.serve_memory_mib}\n"
                f"visual_rate_hz = {a.visual_rate_hz}\n"
                f"flush_period_ms = {a.flush_period_ms}\n")
    daemon = subprocess.Popen([a.bin, "run", "--config", cfg], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, env=dict(os.environ, NO_COLOR="1"),
                              text=True)
    seconds = []  # (unix time the line arrived, board second)

    def read():
        for line in daemon.stderr:
            m = re.search(r"second=(\d+) ", line)
            if m:
                seconds.append((time.time(), int(m.group(1))))

    threading.Thread(target=read, daemon=True).start()
    time.sleep(a.join_after_s)
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
    shots = [os.path.join(a.out_dir, n) for n in ("first.png", "second.png")]
    r = subprocess.run([sys.executable, BROWSER, "--url", url, "--out", shots[1],
                        "--first-out", shots[0], "--chromium", a.chromium,
                        "--settle-s", str(a.settle_s), "--interval-s", str(a.interval_s)],
                       capture_output=True, text=True)
    daemon.terminate()
    daemon.wait(timeout=20)
    if r.returncode != 0:
        sys.exit(f"browser.py failed: {r.stderr[-2000:]}")
    res = json.loads(r.stdout)
    out = {"join_after_s": a.join_after_s,
           "canvas_visible_s": res["timing"]["canvas_visible_s"], "shots": []}
    for path, t in zip(shots, res["timing"]["shots_unix_s"]):
        # The daemon's board second at t: the last second line logged before it.
        board = max((s for (u, s) in seconds if u <= t), default=None)
        out["shots"].append({"png": path, "daemon_board_second": board})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
