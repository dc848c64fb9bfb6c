#!/usr/bin/env python3
"""Scaling of the daemon: many boards, many gyros, high rates, every output on, on this
machine's cores.

For each configuration (N gyros per board, sample rate, number of boards) the script
1. writes a simulated board's byte stream once per board (`vgyro simulate --out`, seeds
   1..B, before the measurement, so the simulator's CPU is not in it);
2. opens one pseudo-terminal per board and plays its dump into it in real time, one
   pacing process per board (frames are split on the wire format of protocol/SPEC.md; sample frames
   leave at the board's rate, in bursts of at most --tick-ms);
3. runs `vgyro run` on the B ports through the serial path (one reader task per port),
   with both levels, online identification, and every output: the per-board CSV
   (`{source}` in its path), UDP (binary, to a socket this script drains), Rerun (save to
   an .rrd file and serve on a port nobody visits), MCAP (with the raw gyros) and ROS 2
   over DDS (loopback, no subscriber: the writers still encode and send) — each can be
   left out with --outputs;
4. after --warmup-s, measures for --seconds: the daemon's CPU (the scheduler's own
   nanosecond count of every thread, /proc/PID/task/*/schedstat), CPU per sample, VmRSS
   at the end and VmHWM, and from the daemon's health lines (every second) the worst
   per-second p99 of host receive -> outputs sent (`output_lag_p99_ms`), the filter step
   p99 and the drop counters (ring, output, viewer).

Prints one Markdown row per configuration and, with --json, writes them all; --plot draws
CPU per second against samples per second (the work), one line per N.

    python3 bench/scale.py --bin target/release/vgyro [--matrix quick|full]
        [--configs 16x1000x8,3x200x1] [--seconds 30] [--warmup-s 10]
        [--outputs csv,udp,rerun,mcap,ros2] [--realtime-priority P]
        [--json out.json] [--plot out.png]
"""

import argparse
import json
import multiprocessing
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

HEALTH_KEYS = ("output_lag_p99_ms", "step_p99_us", "ring_drops", "output_drops",
               "viewer_drops", "frames_per_s")


def task_cpu_s(path):
    with open(f"{path}/schedstat") as f:
        return int(f.read().split()[0]) * 1e-9


def threads_cpu(pid):
    """{thread name: CPU s} of every thread of the process (names summed)."""
    out = {}
    for t in os.listdir(f"/proc/{pid}/task"):
        try:
            name = open(f"/proc/{pid}/task/{t}/comm").read().strip()
            out[name] = out.get(name, 0.0) + task_cpu_s(f"/proc/{pid}/task/{t}")
        except OSError:
            pass
    return out


def status_kib(pid, key):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def split_frames(data):
    """Frames of a dump (sync A5 5A, u16 LE payload length at offset 4, CRC after the
    payload): list of (is_sample, bytes). Bytes between frames are dropped."""
    frames, i, n = [], 0, len(data)
    while i + 6 <= n:
        if data[i] != 0xA5 or data[i + 1] != 0x5A:
            i += 1
            continue
        length = 6 + (data[i + 4] | data[i + 5] << 8) + 4
        if i + length > n:
            break
        frames.append((data[i + 3] == 0x01, data[i:i + length]))
        i += length
    return frames


def pace(fd, frames, rate, tick_s, stop, behind_us, start_at):
    """Plays one board's frames into its pty master `fd` at `rate` sample frames per
    second, in bursts of one tick (a process of its own per board, so that no board waits
    for another or for this script's interpreter lock). Records the worst lag behind the
    schedule, us."""
    pos, samples, worst = 0, 0, 0.0
    while time.monotonic() < start_at:
        time.sleep(0.001)
    t0 = time.monotonic()
    while not stop.is_set() and pos < len(frames):
        due = int((time.monotonic() - t0) * rate)
        chunk = []
        while pos < len(frames) and (samples < due or not frames[pos][0]):
            is_sample, raw = frames[pos]
            chunk.append(raw)
            samples += is_sample
            pos += 1
        buf = b"".join(chunk)
        while buf:
            try:
                k = os.write(fd, buf)
            except BlockingIOError:
                time.sleep(0.0005)
                continue
            buf = buf[k:]
        worst = max(worst, (due - samples) / rate)
        behind_us.value = int(worst * 1e6)
        time.sleep(tick_s)


def drain(sock, stop, count):
    """Counts the datagrams the daemon sends (a process of its own)."""
    sock.settimeout(0.2)
    n = 0
    while not stop.is_set():
        try:
            sock.recv(65536)
            n += 1
            if n % 256 == 0:
                count.value = n
        except (socket.timeout, OSError):
            count.value = n


def board_toml(n, rate, seed):
    return (f"[board]\nn_gyros = {n}\nnominal_rate_hz = {rate}\n\n"
            f"[simulator]\nseed = {seed}\nsample_rate_hz = {rate}\n"
            "arw_deg_per_sqrt_h = 0.3\nbias_instability_deg_per_h = 10.0\n"
            "rrw_deg_per_h_per_sqrt_h = 3.0\nrho_n = 0.5\nrho_b = 0.5\n")


def daemon_toml(n, rate, ports, d, outputs, udp_port, serve_port, domain, rt_prio,
                read_interval_ms=0):
    t = f"[board]\nn_gyros = {n}\nnominal_rate_hz = {rate}\n\n"
    if rt_prio:
        t += f"[filter_thread]\nrealtime_priority = {rt_prio}\n\n"
    for p in ports:
        t += f"[[serial]]\nport = \"{p}\"\n"
        if read_interval_ms:
            t += f"min_read_interval_ms = {read_interval_ms}\n"
        t += "\n"
    t += ("[run]\nsource = \"serial\"\nhealth_period_s = 1.0\nreport_period_s = 10.0\n\n"
          "[fusion]\narw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = 3.0\n"
          "rho_n = 0.5\nrho_b = 0.5\nbandwidth_hz = 10.0\n\n"
          "[attitude]\ntriad_averaging_s = 1.0\n\n"
          "[online]\nmin_stationary_s = 120\nretune_period_s = 60\n\n")
    if "udp" in outputs:
        t += f"[udp]\ndestinations = [\"127.0.0.1:{udp_port}\"]\nformat = \"binary\"\n\n"
    if "rerun" in outputs:
        t += (f"[rerun]\nsave = \"{os.path.join(d, 'scale.rrd')}\"\n"
              f"serve_port = {serve_port}\n\n")
    if "mcap" in outputs:
        t += f"[mcap]\npath = \"{os.path.join(d, 'scale.mcap')}\"\n\n"
    if "ros2" in outputs or "ros2imu" in outputs:
        t += f"[ros2]\ndomain_id = {domain}\ninterfaces = [\"127.0.0.1\"]\n"
        # ros2imu: the Imu topic only, no gyro<i> topics.
        t += "raw_gyros = false\n\n" if "ros2imu" in outputs else "\n"
    return t


def free_port(kind=socket.SOCK_STREAM):
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def parse_health(line):
    """The numeric fields of a health log line (key=value pairs)."""
    if "health" not in line:
        return None
    vals = {}
    for k in HEALTH_KEYS:
        m = re.search(rf"\b{k}=([-+0-9.eE]+|NaN|nan|inf)", line)
        if m:
            vals[k] = float(m.group(1))
    return vals if "ring_drops" in vals else None


def measure(a, n, rate, boards, root):
    d = tempfile.mkdtemp(prefix=f"vgyro-scale-{n}x{rate}x{boards}-")
    total_s = a.warmup_s + a.seconds + 5.0
    frames = []
    for b in range(boards):
        cfg = os.path.join(d, f"board{b}.toml")
        open(cfg, "w").write(board_toml(n, rate, b + 1))
        dump = os.path.join(d, f"board{b}.bin")
        subprocess.run([a.bin, "simulate", "--config", cfg, "--duration-s", str(total_s + 5),
                        "--out", dump], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        frames.append(split_frames(open(dump, "rb").read()))
        os.unlink(dump)
    masters, ports, slaves = [], [], []
    for b in range(boards):
        m, s = os.openpty()
        os.set_blocking(m, False)
        masters.append(m)
        slaves.append(s)
        ports.append(os.ttyname(s))
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    outputs = a.outputs.split(",") if a.outputs else []
    text = daemon_toml(n, rate, ports, d, outputs, udp.getsockname()[1], free_port(),
                       100 + (os.getpid() + n + rate + boards) % 120, a.realtime_priority,
                       a.read_interval_ms)
    cfg = os.path.join(d, "daemon.toml")
    open(cfg, "w").write(text)
    cmd = [a.bin, "run", "--config", cfg, "--duration-s", str(total_s + 30), "--json"]
    if "csv" in outputs:
        cmd += ["--output-csv", os.path.join(d, "out-{source}.csv")]
    log_path = os.path.join(d, "daemon.log")
    log = open(log_path, "w")
    summary_path = os.path.join(d, "summary.json")
    daemon = subprocess.Popen(cmd, stdout=open(summary_path, "w"), stderr=log)
    time.sleep(1.0)
    stop = mp.Event()
    behind = [mp.Value("q", 0) for _ in range(boards)]
    start_at = time.monotonic() + 0.2
    # --idle: the ports stay open and silent (what the daemon costs with no data).
    pacers = [mp.Process(target=pace, args=(masters[b], frames[b], rate, a.tick_ms * 1e-3,
                                            stop, behind[b], start_at), daemon=True)
              for b in range(boards)] if not a.idle else []
    received = mp.Value("q", 0)
    drainer = mp.Process(target=drain, args=(udp, stop, received), daemon=True)
    for p in pacers + [drainer]:
        p.start()
    time.sleep(a.warmup_s)
    if daemon.poll() is not None:
        sys.exit(f"daemon exited early ({daemon.returncode}); log: {log_path}")
    log_mark = os.path.getsize(log_path)
    harness = [p.pid for p in pacers + [drainer]]

    def harness_cpu():
        return sum(sum(threads_cpu(pid).values()) for pid in harness)

    t0, th0, h0 = time.monotonic(), threads_cpu(daemon.pid), harness_cpu()
    udp0 = received.value
    time.sleep(a.seconds)
    t1, th1, h1 = time.monotonic(), threads_cpu(daemon.pid), harness_cpu()
    rss = status_kib(daemon.pid, "VmRSS") / 1024.0
    hwm = status_kib(daemon.pid, "VmHWM") / 1024.0
    udp1 = received.value
    stop.set()
    for p in pacers + [drainer]:
        p.join(timeout=5)
    daemon.send_signal(signal.SIGTERM)
    try:
        daemon.wait(timeout=30)
    except subprocess.TimeoutExpired:
        daemon.kill()
        daemon.wait()
    for fd in masters + slaves:
        os.close(fd)
    el = t1 - t0
    cpu = sum(th1.values()) - sum(th0.values())
    per_thread = sorted(((th1[k] - th0.get(k, 0.0)) / el * 100.0, k) for k in th1)
    per_thread = [(p, k) for p, k in reversed(per_thread) if p >= 0.5]
    health = []
    with open(log_path) as f:
        f.seek(log_mark)
        for line in f:
            h = parse_health(line)
            if h:
                health.append(h)
    samples = (0 if a.idle else rate) * boards * el
    try:
        out = json.load(open(summary_path)).get("output", {})
    except (OSError, ValueError):
        out = {}
    run_lag = {k: round(out[f"latency_us_{k}"] / 1e3, 3) if f"latency_us_{k}" in out else None
               for k in ("p99", "p999", "max")}
    lag = [h["output_lag_p99_ms"] for h in health
           if h.get("output_lag_p99_ms") == h.get("output_lag_p99_ms")]
    step = [h["step_p99_us"] for h in health if "step_p99_us" in h]
    first, last = (health[0], health[-1]) if health else ({}, {})
    drops = {k: int(last.get(k, 0) - first.get(k, 0)) for k in ("ring_drops", "output_drops",
                                                                 "viewer_drops")}
    row = dict(n=n, rate_hz=rate, boards=boards, seconds=round(el, 1),
               samples_per_s=0 if a.idle else rate * boards, cpu_pct=round(100.0 * cpu / el, 2),
               cpu_us_per_sample=round(cpu / samples * 1e6, 2) if samples else None,
               rss_mib=round(rss, 1),
               hwm_mib=round(hwm, 1), harness_cpu_pct=round(100.0 * (h1 - h0) / el, 1),
               lag_p99_ms_worst=round(max(lag), 3) if lag else None,
               lag_p99_ms_median=round(sorted(lag)[len(lag) // 2], 3) if lag else None,
               # Over every row of the run (start-up and warm-up included).
               run_lag_ms_p99=run_lag["p99"], run_lag_ms_p999=run_lag["p999"],
               run_lag_ms_max=run_lag["max"],
               step_p99_us_worst=round(max(step), 1) if step else None,
               udp_per_s=round((udp1 - udp0) / el, 1), health_lines=len(health),
               pacer_behind_max_ms=round(max(v.value for v in behind) * 1e-3, 2), threads=per_thread[:6],
               read_interval_ms=a.read_interval_ms, exit=daemon.returncode, **drops)
    if not a.keep:
        shutil.rmtree(d, ignore_errors=True)
    else:
        row["dir"] = d
    return row


MATRICES = {
    # One axis at a time from the demo board: N at 1 kHz, the rate at N = 16, the boards
    # at N = 16 and 1 kHz, and past the target (2 kHz, 4 and 8 boards).
    "quick": [(3, 200, 1), (1, 1000, 1), (3, 1000, 1), (8, 1000, 1), (16, 1000, 1),
              (16, 200, 1), (16, 2000, 1), (16, 1000, 2), (16, 1000, 4), (16, 1000, 8),
              (16, 2000, 4), (16, 2000, 8)],
    "full": [(n, r, b) for n in (1, 3, 8, 16) for r in (200, 1000, 2000) for b in (1, 2, 4, 8)],
}


# Fork: the pacers inherit the pty masters and the UDP socket as they are.
mp = multiprocessing.get_context("fork")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"),
                                                  "release", "vgyro"))
    ap.add_argument("--matrix", choices=sorted(MATRICES), default="quick")
    ap.add_argument("--configs", help="NxRATExBOARDS,... (overrides --matrix)")
    ap.add_argument("--seconds", type=float, default=30.0, help="measured seconds per config")
    ap.add_argument("--warmup-s", type=float, default=10.0)
    ap.add_argument("--tick-ms", type=float, default=2.0, help="pacing period of the pty writer")
    ap.add_argument("--outputs", default="csv,udp,rerun,mcap,ros2",
                    help="comma-separated: csv, udp, rerun, mcap, ros2 (ros2imu: ROS 2 "
                    "with raw_gyros = false)")
    ap.add_argument("--realtime-priority", type=int, default=0,
                    help="run the filter thread SCHED_FIFO at this priority (needs root or "
                    "CAP_SYS_NICE; [filter_thread] realtime_priority)")
    ap.add_argument("--read-interval-ms", type=int, default=0,
                    help="[[serial]] min_read_interval_ms of every port (batching on "
                    "wake-up; 0 = read as the bytes come)")
    ap.add_argument("--idle", action="store_true",
                    help="open the ports but send nothing: the daemon's cost with no data "
                    "(its own timers)")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 unless every run exited cleanly, logged its health every "
                    "second and delivered its datagrams (CI's brief run)")
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--keep", action="store_true", help="keep each run's directory")
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if a.configs:
        configs = [tuple(int(v) for v in c.split("x")) for c in a.configs.split(",")]
    else:
        configs = MATRICES[a.matrix]
    print("| N | rate, Hz | boards | samples/s | CPU, % of a core | CPU per sample, us "
          "| p99 lag, ms (worst s / median s) | whole run lag p99 / p99.9 / max, ms "
          "| filter step p99, us | ring / output / "
          "viewer drops | VmRSS / peak, MiB | busiest threads, % | pacers + UDP drain, % |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows = []
    for n, rate, boards in configs:
        r = measure(a, n, rate, boards, root)
        rows.append(r)
        th = ", ".join(f"{k} {p:.0f}" for p, k in r["threads"][:4])
        print(f"| {n} | {rate} | {boards} | {r['samples_per_s']} | {r['cpu_pct']} | "
              f"{r['cpu_us_per_sample']} | {r['lag_p99_ms_worst']} / {r['lag_p99_ms_median']} | "
              f"{r['run_lag_ms_p99']} / {r['run_lag_ms_p999']} / {r['run_lag_ms_max']} | "
              f"{r['step_p99_us_worst']} | {r['ring_drops']} / {r['output_drops']} / "
              f"{r['viewer_drops']} | {r['rss_mib']} / {r['hwm_mib']} | {th} | "
              f"{r['harness_cpu_pct']} |", flush=True)
        if a.json:
            json.dump(rows, open(a.json, "w"), indent=1)
    if a.check:
        bad = [r for r in rows
               if r["exit"] != 0 or r["health_lines"] < a.seconds * 0.5
               or ("udp" in a.outputs and r["udp_per_s"] < 0.5 * r["samples_per_s"])]
        if bad:
            sys.exit(f"scale: runs failed the check: {bad}")
    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for n in sorted({r["n"] for r in rows}):
            pts = sorted((r["samples_per_s"] * n, r["cpu_pct"]) for r in rows if r["n"] == n)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=f"N = {n}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("gyro triads per second (N x rate x boards)")
        ax.set_ylabel("daemon CPU, % of one core")
        ax.axhline(200, color="k", lw=0.8, ls="--")
        ax.text(ax.get_xlim()[0], 210, "2 cores", fontsize=8)
        ax.grid(True, which="both", lw=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)


if __name__ == "__main__":
    main()
