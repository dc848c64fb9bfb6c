#!/usr/bin/env python3
"""Roll and pitch on the seven ANSFL quadrotor flights: vgyro against Madgwick, Mahony and
Fusion on the same inputs, scored against the Xsens DOTs' on-board attitude and against the
aircraft's own (docs/real/RESULTS.md, "Attitude on the quadrotor flights").

Data: Hurwitz & Klein, "Quadrotor Dead Reckoning with Multiple Inertial Sensors",
arXiv:2310.13452 (github.com/ansfl/Quadrotor-Dead-Reckoning-with-Multiple-Inertial-Sensors,
CC-BY-4.0): four Xsens DOTs at 120 Hz on a DJI Phantom 4, no magnetometer; GT.csv.gz is the
aircraft's RTK GNSS + INS at 10 Hz. Read in place: give the folder holding the flights
(`ansfl_quadrotor_mimu/`) or its parent with --data, or set VGYRO_GYRO_DATA_DIR.

Per flight:
- vgyro: `vgyro import` (the four IMU files as one N = 4 board, unit 1's accelerometer),
  then `vgyro replay` with config/real/ansfl_quadrotor.toml (board, [fusion] noise of the
  sensor, an empty [attitude]: every attitude setting at its default);
- Madgwick and Mahony: the PyPI `ahrs` package at its default gains (Madgwick gain 0.033,
  Mahony k_P = 1, k_I = 0.3), Fusion: PyPI `imufusion` at its default settings (gain 0.5),
  each with the sample rate 120 Hz; all three on the plain average of the four gyros and
  unit 1's accelerometer, started as each package starts by itself.
- error: roll and pitch (ZYX, from the gravity direction each estimate implies) minus the
  reference, a constant offset removed (the mean error), RMS over t >= 2 s. References:
  unit 1's `Euler_X`, `Euler_Y` (the DOT's on-board filter, 120 Hz); the aircraft's
  `roll`, `-pitch` (its pitch is nose-up positive about a right-hand y to starboard, the
  DOT's about y to port: the sign found on the data, see RESULTS.md), the estimates
  interpolated onto its 10 Hz times.

Usage:
    python3 bench/real_attitude.py [--data DIR] [--vgyro target/release/vgyro]
        [--markdown OUT.md] [--json OUT.json]
"""

import argparse
import gzip
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

FLIGHTS = [
    "horizontal_path_1",
    "horizontal_path_2",
    "horizontal_path_3",
    "horizontal_path_5",
    "horizontal_path_6",
    "vertical_path_7",
    "vertical_path_8",
]
RATE_HZ = 120.0
SKIP_S = 2.0
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "config", "real", "ansfl_quadrotor.toml")


def flights_dir(arg):
    root = arg or os.environ.get("VGYRO_GYRO_DATA_DIR")
    if not root:
        sys.exit("give --data DIR or set VGYRO_GYRO_DATA_DIR (shared/data/gyro)")
    nested = os.path.join(root, "ansfl_quadrotor_mimu")
    d = nested if os.path.isdir(nested) else root
    if not os.path.isdir(os.path.join(d, FLIGHTS[0])):
        sys.exit(f"{d}: no {FLIGHTS[0]}/")
    return d


def load_csv(path):
    with gzip.open(path, "rt") as f:
        header = [h.strip() for h in f.readline().strip().split(",")]
        data = np.loadtxt(f, delimiter=",")
    return {h: data[:, i] for i, h in enumerate(header) if h}


def tilt_from_gravity(g):
    """Roll, pitch (deg) from the body-frame up vector g (N x 3), ZYX."""
    g = g / np.linalg.norm(g, axis=1, keepdims=True)
    roll = np.degrees(np.arctan2(g[:, 1], g[:, 2]))
    pitch = np.degrees(np.arctan2(-g[:, 0], np.hypot(g[:, 1], g[:, 2])))
    return roll, pitch


def up_in_body(q):
    """Body-frame up vector of body -> earth quaternions q = [w, x, y, z] (N x 4), the
    third row of the rotation matrix C(q) (earth z up: ENU or NWU alike)."""
    w, x, y, z = q.T
    return np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)


def baselines(gyr_rad_s, acc):
    from ahrs.filters import Madgwick, Mahony
    import imufusion

    out = {}
    q = Madgwick(gyr=gyr_rad_s, acc=acc, frequency=RATE_HZ).Q
    out["madgwick"] = tilt_from_gravity(up_in_body(q))
    q = Mahony(gyr=gyr_rad_s, acc=acc, frequency=RATE_HZ).Q
    out["mahony"] = tilt_from_gravity(up_in_body(q))
    ahrs = imufusion.Ahrs()
    s = imufusion.AhrsSettings()
    s.sample_rate = RATE_HZ
    ahrs.set_settings(s)
    gd = np.degrees(gyr_rad_s)
    ag = acc / 9.80665
    qs = np.empty((len(gd), 4))
    for k in range(len(gd)):
        ahrs.update_no_magnetometer(gd[k], ag[k])
        qs[k] = ahrs.get_quaternion()
    out["fusion"] = tilt_from_gravity(up_in_body(qs))
    return out


def run_vgyro(exe, folder, work):
    dump = os.path.join(work, "flight.bin")
    files = [os.path.join(folder, f"IMU_{i}.csv.gz") for i in range(1, 5)]
    cmd = [
        exe, "import", "--out", dump, "--force",
        "--time-col", "time", "--time-unit", "s",
        "--gyro-cols", "Gyr_X,Gyr_Y,Gyr_Z", "--gyro-unit", "deg/s",
        "--accel-cols", "Acc_X,Acc_Y,Acc_Z", "--accel-unit", "m/s2", "--accel-from", "1",
    ] + files
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    csv = os.path.join(work, "replay.csv")
    subprocess.run(
        [exe, "replay", dump, "--config", CONFIG, "--output-csv", csv],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    with open(csv) as f:
        header = f.readline().strip().split(",")
        data = np.genfromtxt(f, delimiter=",")
    col = {h: data[:, i] for i, h in enumerate(header)}
    # The reported attitude std about the body x and y axes (deg): near level, roll's and
    # pitch's.
    std = np.degrees(np.sqrt(np.stack([col["att_var_x_rad2"], col["att_var_y_rad2"]], 1)))
    return col["t_s"], np.degrees(col["roll_rad"]), np.degrees(col["pitch_rad"]), std


def rms_offset(err):
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean((err - err.mean()) ** 2)))


def wrap(d):
    return (d + 180.0) % 360.0 - 180.0


def vs_aircraft(t, roll, pitch, gt, lag_s):
    """Roll / pitch RMS (offset removed) against the aircraft, its clock moved by lag_s."""
    tg = gt["time"] + lag_s
    mg = (tg >= SKIP_S) & (tg <= t[-1])
    r = np.interp(tg[mg], t, roll)
    p = np.interp(tg[mg], t, pitch)
    return (rms_offset(wrap(r - gt["roll(degrees)"][mg])), rms_offset(wrap(p + gt["pitch(degrees)"][mg])))


def aircraft_lag(t, imu1, gt):
    """The shift of the aircraft's clock (s, 10 ms steps within +-3 s) that best aligns the
    DOT's own on-board roll and pitch with the aircraft's: fitted on the reference, not on
    any estimator, and then applied to every row."""
    lags = np.round(np.arange(-3.0, 3.0 + 1e-9, 0.01), 2)
    cost = [sum(vs_aircraft(t, imu1["Euler_X"], imu1["Euler_Y"], gt, lag)) for lag in lags]
    return float(lags[int(np.argmin(cost))])


def score(t, roll, pitch, imu1, gt, lag_s):
    """RMS after a constant offset, t >= SKIP_S: vs the DOT's Euler, and vs the aircraft
    (raw clocks, and the aircraft's clock moved by lag_s)."""
    m = t >= SKIP_S
    dot = (rms_offset(wrap(roll[m] - imu1["Euler_X"][m])), rms_offset(wrap(pitch[m] - imu1["Euler_Y"][m])))
    return {
        "dot": dot,
        "aircraft_raw": vs_aircraft(t, roll, pitch, gt, 0.0),
        "aircraft": vs_aircraft(t, roll, pitch, gt, lag_s),
    }


def consistency(t, roll, pitch, std, tv, imu1):
    """RMS of the error against the DOT's on-board attitude (constant offset removed,
    t >= SKIP_S) over vgyro's reported std, roll and pitch, and the mean reported std (deg).
    The reference has errors of its own, so a value below 1 is the covariance being
    cautious or the reference agreeing, above 1 the covariance too small."""
    s_on = np.stack([np.interp(t, tv, std[:, i], left=np.nan, right=np.nan) for i in range(2)], 1)
    m = (t >= SKIP_S) & np.isfinite(roll) & np.isfinite(pitch) & np.all(np.isfinite(s_on), 1)
    out = []
    for i, (est, ref) in enumerate(((roll, imu1["Euler_X"]), (pitch, imu1["Euler_Y"]))):
        e = wrap(est[m] - ref[m])
        e = e - e.mean()
        out.append(float(np.sqrt(np.mean((e / s_on[m, i]) ** 2))))
    return {"rms_z": out, "mean_std_deg": [float(np.mean(s_on[m, i])) for i in range(2)]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data")
    ap.add_argument("--vgyro", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "vgyro"))
    ap.add_argument("--markdown")
    ap.add_argument("--json")
    a = ap.parse_args()
    d = flights_dir(a.data)
    results = {}
    with tempfile.TemporaryDirectory() as work:
        for fl in FLIGHTS:
            folder = os.path.join(d, fl)
            imus = [load_csv(os.path.join(folder, f"IMU_{i}.csv.gz")) for i in range(1, 5)]
            gt = load_csv(os.path.join(folder, "GT.csv.gz"))
            imu1 = imus[0]
            t = imu1["time"] - imu1["time"][0]
            gyr = np.radians(np.mean([np.stack([u["Gyr_X"], u["Gyr_Y"], u["Gyr_Z"]], 1) for u in imus], axis=0))
            acc = np.stack([imu1["Acc_X"], imu1["Acc_Y"], imu1["Acc_Z"]], 1)
            gt_shift = dict(gt)
            gt_shift["time"] = gt["time"] - imu1["time"][0]
            lag = aircraft_lag(t, imu1, gt_shift)
            row = {"aircraft_lag_s": lag}
            row["dot_onboard"] = score(t, imu1["Euler_X"], imu1["Euler_Y"], imu1, gt_shift, lag)
            tv, rv, pv, sv = run_vgyro(a.vgyro, folder, work)
            # The replay's board time starts at the import grid's first sample, the files'
            # common first time: put the references on the same origin.
            ref = dict(imu1)
            ref_t = t
            rv_on = np.interp(ref_t, tv, rv, left=np.nan, right=np.nan)
            pv_on = np.interp(ref_t, tv, pv, left=np.nan, right=np.nan)
            ok = np.isfinite(rv_on) & np.isfinite(pv_on)
            row["vgyro"] = score(ref_t[ok], rv_on[ok], pv_on[ok], {k: v[ok] for k, v in ref.items()}, gt_shift, lag)
            row["vgyro_z"] = consistency(ref_t, rv_on, pv_on, sv, tv, imu1)
            for name, (r, p) in baselines(gyr, acc).items():
                row[name] = score(t, r, p, imu1, gt_shift, lag)
            results[fl] = row
            print(fl, json.dumps(row), flush=True)
    names = ["vgyro", "madgwick", "mahony", "fusion", "dot_onboard"]
    refs = ("dot", "aircraft", "aircraft_raw")
    mean = {n: {k: [float(np.mean([results[f][n][k][i] for f in FLIGHTS])) for i in range(2)] for k in refs} for n in names}
    worst = {n: {k: [float(np.max([results[f][n][k][i] for f in FLIGHTS])) for i in range(2)] for k in refs} for n in names}
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"flights": results, "mean": mean, "max": worst}, f, indent=1)
    lines = []
    heads = {"vgyro": "vgyro", "madgwick": "Madgwick", "mahony": "Mahony", "fusion": "Fusion", "dot_onboard": "DOT on-board"}
    for ref, title, cols in (
        ("dot", "against the DOT's on-board attitude (unit 1 `Euler_X`, `Euler_Y`, 120 Hz)", names[:4]),
        ("aircraft", "against the aircraft's attitude (`GT.csv.gz` `roll`, `-pitch`, 10 Hz), its clock "
         "moved by the lag that best aligns the DOT's own attitude with it", names),
        ("aircraft_raw", "against the aircraft's attitude on the files' own clocks (no lag)", names),
    ):
        lines.append(f"Roll / pitch RMS (deg, constant offset removed, t >= 2 s) {title}:\n")
        lag_col = ref == "aircraft"
        lines.append("| flight | " + ("lag s | " if lag_col else "") + " | ".join(heads[n] for n in cols) + " |")
        lines.append("| --- | " + ("--- | " if lag_col else "") + " | ".join("---" for _ in cols) + " |")
        for fl in FLIGHTS + ["mean", "max"]:
            src = mean if fl == "mean" else worst if fl == "max" else None
            cells = []
            for n in cols:
                v = src[n][ref] if src else results[fl][n][ref]
                cells.append(f"{v[0]:.2f} / {v[1]:.2f}")
            label = f"**{fl}**" if src else fl
            lag_cell = ""
            if lag_col:
                lag_cell = (f"{results[fl]['aircraft_lag_s']:+.2f} | " if not src else " | ")
            lines.append(f"| {label} | " + lag_cell + " | ".join(cells) + " |")
        lines.append("")
    lines.append(
        "Consistency of vgyro's reported covariance (t >= 2 s): RMS of the roll / pitch error "
        "against the DOT's on-board attitude (constant offset removed) over the reported std "
        "(`att_var_x`, `att_var_y`), and the mean reported std (deg). The reference has errors "
        "of its own (1 is a consistent covariance with a perfect reference):\n"
    )
    lines.append("| flight | RMS error / std, roll / pitch | mean std (deg), roll / pitch |")
    lines.append("| --- | --- | --- |")
    for fl in FLIGHTS:
        z = results[fl]["vgyro_z"]
        lines.append(f"| {fl} | {z['rms_z'][0]:.2f} / {z['rms_z'][1]:.2f} | "
                     f"{z['mean_std_deg'][0]:.2f} / {z['mean_std_deg'][1]:.2f} |")
    zs = np.array([results[f]["vgyro_z"]["rms_z"] for f in FLIGHTS])
    lines.append(f"| **mean** | {zs[:, 0].mean():.2f} / {zs[:, 1].mean():.2f} | |")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
