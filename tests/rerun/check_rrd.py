#!/usr/bin/env python3
"""Opens a vgyro recording (.rrd) with the real Rerun SDK and checks it against the replay
CSV written in the same run: entity paths, row counts, values, timelines, blueprint.

Usage: check_rrd.py RRD CSV --gyros N [--visual-rate-hz 50] [--attitude] [--noise]
       [--arw-truth DEG_PER_SQRT_H]
Needs: pip install "rerun-sdk[datafusion]==0.36.3" (the version the crate pins).
Exit status 0 when every check passes; otherwise the failed checks are printed.

The expected rows are computed here from the CSV, independently of the daemon's code:
the feed keeps a sample when its board time reaches the next slot (slots every
1 / visual_rate_hz, the first at the first sample), and an entity leaves out the rows
whose values are not finite. Rates are stored in deg/s.
"""

import argparse
import csv
import math
import sys

from rerun.experimental import RrdReader

FAILED = []


def check(ok, what):
    if not ok:
        FAILED.append(what)
    return ok


def decimated_rows(rows, rate_hz):
    """The CSV rows the viewer feed keeps (see the module doc)."""
    period = 1.0 / rate_hz
    nxt = -math.inf
    kept = []
    for r in rows:
        t = float(r["t_s"])
        if t + 1e-9 >= nxt:
            kept.append(r)
            nxt = nxt + period if math.isfinite(nxt) and nxt + period > t else t + period
    return kept


def finite(vals):
    return all(math.isfinite(v) for v in vals)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("csv")
    ap.add_argument("--gyros", type=int, required=True)
    ap.add_argument("--visual-rate-hz", type=float, default=50.0)
    ap.add_argument("--attitude", action="store_true")
    ap.add_argument("--noise", action="store_true")
    ap.add_argument("--arw-truth", type=float, help="simulated ARW, deg/sqrt(h): the last "
                    "online estimate must be within 25 %% of it")
    a = ap.parse_args()

    with open(a.csv) as f:
        rows = list(csv.DictReader(f))
    kept = decimated_rows(rows, a.visual_rate_hz)
    check(len(kept) > 10, f"too few decimated rows: {len(kept)}")

    reader = RrdReader(a.rrd)
    recs = reader.recordings()
    check(len(recs) == 1 and recs[0].application_id == "vgyro",
          f"one recording of application vgyro expected, got {recs}")
    bps = reader.blueprints()
    check(len(bps) >= 1 and all(b.application_id == "vgyro" for b in bps),
          f"a vgyro blueprint expected in the file, got {bps}")

    store = reader.stream().collect()
    paths = set(store.schema().entity_paths())
    expected = {"/rates/average", "/rates/olc", "/rates/kalman", "/rates/kalman_std",
                "/sensors/accel", "/sensors/mag", "/world/body/box", "/world/body/axes",
                "/world/body/accel", "/world/body/mag", "/health/counters",
                "/health/frames_per_s", "/health/step_p99_us", "/allan/grid"}
    expected |= {f"/rates/gyro/g{i + 1}" for i in range(a.gyros)}
    if a.attitude:
        expected |= {"/rates/corrected", "/attitude/rpy", "/attitude/rpy_std",
                     "/attitude/bias", "/attitude/bias_std", "/attitude/rejected",
                     "/world/body"}
    if a.noise:
        expected |= {"/noise/arw", "/noise/bias_instability", "/noise/rrw", "/allan/g1"}
        if a.gyros > 1:
            expected |= {"/noise/rho_n", "/noise/rho_b"}
    missing = sorted(expected - paths)
    check(not missing, f"entities missing: {missing}")

    # Temporal rows per entity, from the chunks themselves.
    n_rows = {}
    for ch in store.stream():
        if not ch.is_static:
            n_rows[ch.entity_path] = n_rows.get(ch.entity_path, 0) + ch.num_rows

    def want(cols):
        return [r for r in kept if finite([float(r[c]) for c in cols])]

    axes = ("x", "y", "z")
    deg = math.degrees
    deg_h = lambda v: math.degrees(v) * 3600.0  # rad/s -> deg/h
    # entity: (CSV columns, conversion of a CSV value to the recording's unit, tolerance)
    series = {
        "/rates/average": ([f"average_{x}_rad_s" for x in axes], deg, 1e-12),
        "/rates/olc": ([f"olc_{x}_rad_s" for x in axes], deg, 1e-12),
        "/rates/kalman": ([f"fused_{x}_rad_s" for x in axes], deg, 1e-12),
        "/rates/kalman_std": ([f"fused_{x}_std_rad_s" for x in axes], deg, 1e-12),
    }
    if a.attitude:
        series["/rates/corrected"] = ([f"corrected_{x}_rad_s" for x in axes], deg, 1e-12)
        series["/attitude/rpy"] = (["roll_rad", "pitch_rad", "yaw_rad"], deg, 1e-12)
        series["/attitude/bias"] = ([f"bias_{x}_rad_s" for x in axes], deg_h, 1e-12)
        series["/attitude/bias_std"] = ([f"bias_var_{x}_rad2_s2" for x in axes],
                                        lambda v: deg_h(math.sqrt(v)), 1e-12)
        series["/attitude/rpy_std"] = ([f"att_var_{x}_rad2" for x in axes],
                                       lambda v: deg(math.sqrt(v)), 1e-12)
    for path, (cols, conv, tol) in series.items():
        exp = want(cols)
        check(n_rows.get(path) == len(exp),
              f"{path}: {n_rows.get(path)} rows, expected {len(exp)}")
        df = store.reader(index="board_time", contents=path).to_pandas()
        col = f"{path}:Scalars:scalars"
        if not check(col in df.columns, f"{path}: no {col} column in {list(df.columns)}"):
            continue
        df = df[df[col].notna()]
        got_t = [td.total_seconds() for td in df["board_time"]]
        check(len(got_t) == len(exp), f"{path}: {len(got_t)} distinct times, expected {len(exp)}")
        worst_t, worst_v = 0.0, 0.0
        for (t, v), r in zip(zip(got_t, df[col]), exp):
            worst_t = max(worst_t, abs(t - float(r["t_s"])))
            for g, c in zip(v, cols):
                ref = conv(float(r[c]))
                worst_v = max(worst_v, abs(g - ref) / max(abs(ref), 1e-12))
        check(worst_t < 1e-6, f"{path}: board_time off by {worst_t} s")
        check(worst_v < tol, f"{path}: values off by {worst_v} relative (CSV converted)")
        if path == "/rates/kalman":
            check("host_time" in store.reader(index="host_time", contents=path).to_pandas().columns,
                  f"{path}: no host_time timeline")
    if a.attitude:
        # The attitude transform: Rerun stores [x, y, z, w] as f32; the CSV has qw..qz.
        df = store.reader(index="board_time", contents="/world/body").to_pandas()
        qcol = [c for c in df.columns if c.endswith(":quaternion")]
        if check(len(qcol) == 1, f"/world/body: no quaternion column in {list(df.columns)}"):
            df = df[df[qcol[0]].notna()]
            exp = want(["qw", "qx", "qy", "qz"])
            worst = 0.0
            for cell, r in zip(df[qcol[0]], exp):
                q = list(cell[0]) if len(cell) == 1 else list(cell)
                ref = [float(r[k]) for k in ("qx", "qy", "qz", "qw")]
                worst = max(worst, max(abs(x - y) for x, y in zip(q, ref)))
            check(len(df) == len(exp) and worst < 1e-6,
                  f"/world/body: {len(df)} quaternions (expected {len(exp)}), off by {worst}")

    # Every raw gyro has a row per kept sample in which it was valid (at most len(kept)).
    for i in range(a.gyros):
        p = f"/rates/gyro/g{i + 1}"
        got = n_rows.get(p, 0)
        check(0 < got <= len(kept), f"{p}: {got} rows for {len(kept)} kept samples")
    if a.attitude:
        q = n_rows.get("/world/body", 0)
        fin = len(want(["qw", "qx", "qy", "qz"]))
        check(q == fin, f"/world/body: {q} transforms, expected {fin}")
    check(n_rows.get("/health/counters", 0) >= 1, "no health row")
    if a.noise and check(n_rows.get("/noise/arw", 0) >= 1, "no noise estimate row"):
        df = store.reader(index="board_time", contents="/noise/arw").to_pandas()
        vals = [v for cell in df["/noise/arw:Scalars:scalars"].dropna() for v in cell]
        check(len(vals) >= a.gyros and all(0 < v < 100 for v in vals),
              f"/noise/arw: implausible ARW values {vals[:6]} deg/sqrt(h)")
        if a.arw_truth:
            last = list(df["/noise/arw:Scalars:scalars"].dropna())[-1]
            check(len(last) == a.gyros and all(abs(v / a.arw_truth - 1) < 0.25 for v in last),
                  f"/noise/arw: last estimate {list(last)} vs truth {a.arw_truth} deg/sqrt(h)")

    if FAILED:
        print("check_rrd: FAILED", file=sys.stderr)
        for f in FAILED:
            print("  -", f, file=sys.stderr)
        return 1
    print(f"check_rrd: ok ({len(paths)} entities, {len(kept)} decimated samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
