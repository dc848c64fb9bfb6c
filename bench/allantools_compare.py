#!/usr/bin/env python3
"""vgyro allan vs AllanTools on the same 10^7 rate samples: wall and compute time, peak memory, and
the largest relative difference of the OADEV curves (octave taus).

Data: white rate noise (ARW N = 1e-3 rad/sqrt(s) at 100 Hz, per-sample std N/sqrt(dt))
plus a rate random walk (K = 1e-5 rad/s/sqrt(s), steps K sqrt(dt)), numpy seed 20240601,
written as raw little-endian f64 so that neither side's time is dominated by text parsing
(`--text` also times vgyro on a text file of the same numbers).

Each tool runs as a child process; its wall time is measured around the child and its
peak resident memory is the child's own ru_maxrss from os.wait4. AllanTools' wall time
includes starting Python and importing numpy (~0.2 s). Engine against engine, the
compute time is AllanTools' `oadev` call and vgyro's deviation engine (its `--timing`
line on stderr: load / compute / fit / output). Each tool runs `--repeat` times
alternately and the fastest run of each is reported (a shared machine is noisy).

Usage (from the repository root, after `cargo build --release`):
    python3 bench/allantools_compare.py [--n 10000000] [--bin target/release/vgyro] [--text]
        [--repeat 3] [--threads 0] [--stream]
Needs: pip install numpy allantools
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


RATE_HZ = 100.0
ARW = 1e-3  # rad/sqrt(s)
RRW = 1e-5  # rad/s/sqrt(s)

GENERATE_CHILD = r"""
import sys
import numpy as np
n, raw, txt = int(sys.argv[1]), sys.argv[2], sys.argv[3]
rng = np.random.default_rng(20240601)
dt = 1.0 / %r
y = %r / np.sqrt(dt) * rng.standard_normal(n)
y += np.cumsum(%r * np.sqrt(dt) * rng.standard_normal(n))
y.astype("<f8").tofile(raw)
if txt:
    np.savetxt(txt, y, fmt="%%.17g")
""" % (RATE_HZ, ARW, RRW)

ALLANTOOLS_CHILD = r"""
import json, sys, time
import numpy as np
import allantools
t0 = time.perf_counter()
y = np.fromfile(sys.argv[1], dtype="<f8")
t1 = time.perf_counter()
taus, dev, err, ns = allantools.oadev(y, rate=float(sys.argv[2]), data_type="freq", taus="octave")
t2 = time.perf_counter()
with open(sys.argv[3], "w") as f:
    json.dump({"taus_s": list(map(float, taus)), "deviation": list(map(float, dev)),
               "n_terms": list(map(int, ns)), "load_s": t1 - t0, "compute_s": t2 - t1}, f)
"""


def run_child(argv, stdout_path):
    """Runs argv, stdout to a file; returns (wall s, peak RSS MiB, stderr text)."""
    with open(stdout_path, "wb") as out:
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, stdout=out, stderr=subprocess.PIPE)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode(errors="replace") if p.stderr else ""
    if p.returncode != 0:
        sys.exit(f"{argv[0]} failed ({p.returncode}):\n{err}")
    return wall, ru.ru_maxrss / 1024.0, err  # Linux: KiB


def vgyro_timing(stderr):
    """The seconds of vgyro's `--timing` line: {'load': .., 'compute': .., ...}."""
    for line in stderr.splitlines():
        if line.startswith("timing:"):
            out = {}
            for part in line[len("timing:"):].split("(")[0].split(","):
                name, value, _unit = part.split()
                out[name] = float(value)
            return out
    sys.exit(f"vgyro printed no timing line:\n{stderr}")


def max_rel_diff(a, b):
    """Largest |a/b - 1| over the taus both curves have; also the count compared."""
    bt = {round(t, 9): d for t, d in zip(b["taus_s"], b["deviation"])}
    worst, n = 0.0, 0
    for t, d in zip(a["taus_s"], a["deviation"]):
        ref = bt.get(round(t, 9))
        if ref is None or ref == 0:
            continue
        worst = max(worst, abs(d / ref - 1.0))
        n += 1
    return worst, n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000_000, help="rate samples")
    ap.add_argument("--bin", default="target/release/vgyro", help="vgyro binary")
    ap.add_argument("--text", action="store_true", help="also time vgyro on a text file")
    ap.add_argument("--repeat", type=int, default=3, help="runs per tool (fastest kept)")
    ap.add_argument("--threads", type=int, default=0, help="vgyro --threads (0: all cores)")
    ap.add_argument("--stream", action="store_true",
                    help="also time vgyro allan --stream (bounded memory) on the same file")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="vgyro-bench-") as d:
        raw = os.path.join(d, "rate.f64")
        txt = os.path.join(d, "rate.txt")
        # The samples are made in a child: a child's ru_maxrss starts from this process's
        # size at fork, so this process must stay small.
        subprocess.run([sys.executable, "-c", GENERATE_CHILD, str(args.n), raw,
                        txt if args.text else ""], check=True)
        rows = []
        vg_out = os.path.join(d, "vgyro.json")
        at_res = os.path.join(d, "allantools.json")
        vg_argv = [args.bin, "allan", "--input", raw, "--input-format", "f64le", "--rate",
                   str(RATE_HZ), "--json", "--taus", "octave", "--timing",
                   "--threads", str(args.threads)]
        at_argv = [sys.executable, "-c", ALLANTOOLS_CHILD, raw, str(RATE_HZ), at_res]
        st_out = os.path.join(d, "vgyro_stream.json")
        vg_runs, at_runs, st_runs = [], [], []
        for _ in range(max(1, args.repeat)):
            wall, rss, err = run_child(vg_argv, vg_out)
            vg_runs.append((wall, rss, vgyro_timing(err)))
            if args.stream:
                wall, rss, err = run_child(vg_argv + ["--stream"], st_out)
                st_runs.append((wall, rss, vgyro_timing(err)))
            wall, rss, _ = run_child(at_argv, os.path.join(d, "at.stdout"))
            with open(at_res) as f:
                at = json.load(f)
            at_runs.append((wall, rss, {"load": at["load_s"], "compute": at["compute_s"]}))
        with open(vg_out) as f:
            vg = json.load(f)

        def best(runs):
            return (min(r[0] for r in runs), max(r[1] for r in runs),
                    min(r[2]["compute"] for r in runs), min(r[2]["load"] for r in runs))

        vg_wall, vg_rss, vg_comp, vg_load = best(vg_runs)
        at_wall, at_rss, at_comp, at_load = best(at_runs)
        rows.append(("vgyro allan (f64le)", vg_wall, vg_comp, vg_rss,
                     f"load {vg_load:.3f} s, --threads {args.threads}"))
        rows.append(("AllanTools oadev", at_wall, at_comp, at_rss, f"load {at_load:.3f} s"))
        if args.stream:
            with open(st_out) as f:
                st = json.load(f)
            st_wall, st_rss, st_comp, st_load = best(st_runs)
            rows.append(("vgyro allan --stream", st_wall, st_comp, st_rss,
                         f"load {st_load:.3f} s, max rel diff vs in memory "
                         f"{max_rel_diff(st, vg)[0]:.1e}, {len(st['taus_s'])} taus; "
                         f"vs AllanTools wall {at_wall / st_wall:.1f}x, "
                         f"compute {at_comp / st_comp:.1f}x"))

        if args.text:
            out = os.path.join(d, "vgyro_text.json")
            wall_t, rss_t, err = run_child(
                [args.bin, "allan", "--input", txt, "--rate", str(RATE_HZ), "--json",
                 "--taus", "octave", "--timing", "--threads", str(args.threads)], out)
            with open(out) as f:
                vgt = json.load(f)
            tt = vgyro_timing(err)
            rows.append(("vgyro allan (text)", wall_t, tt["compute"], rss_t,
                         f"load {tt['load']:.3f} s, max rel diff vs f64le "
                         f"{max_rel_diff(vgt, vg)[0]:.1e}"))

    worst, n = max_rel_diff(vg, at)
    terms_equal = all(
        a == b for t, a in zip(vg["taus_s"], vg["n_terms"])
        for u, b in zip(at["taus_s"], at["n_terms"]) if abs(t - u) < 1e-9 * t)
    print(f"{args.n} rate samples at {RATE_HZ} Hz, OADEV octave taus, "
          f"best of {max(1, args.repeat)} runs each")
    print(f"{'tool':<24} {'wall [s]':>9} {'compute [s]':>12} {'peak RSS [MiB]':>15}  notes")
    for name, wall, comp, rss, note in rows:
        print(f"{name:<24} {wall:>9.3f} {comp:>12.3f} {rss:>15.1f}  {note}")
    print(f"speed-up vs AllanTools: wall {at_wall / vg_wall:.1f}x, "
          f"compute {at_comp / vg_comp:.1f}x")
    print(f"taus compared: {n} (vgyro {len(vg['taus_s'])}, AllanTools {len(at['taus_s'])}); "
          f"term counts equal: {terms_equal}")
    print(f"largest relative difference of the deviations: {worst:.2e}")
    fit = vg.get("fit", {})
    n_fit = fit.get("arw", {}).get("rad_per_sqrt_s", {}).get("value")
    k_fit = fit.get("rrw", {}).get("rad_per_s_per_sqrt_s", {}).get("value")
    print(f"vgyro fit: N = {n_fit} rad/sqrt(s) (true {ARW}), K = {k_fit} rad/s/sqrt(s) (true {RRW})")


if __name__ == "__main__":
    main()
