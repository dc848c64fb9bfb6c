#!/usr/bin/env python3
"""The virtual gyro (first level: Kalman, OLC, plain average) on real arrays
(docs/real/RESULTS.md, "The virtual gyro on the static array" and "The fused rate on the
quadrotor flights").

Data, read in place (--data DIR or VGYRO_GYRO_DATA_DIR, the folder holding both sets):
- `ansfl_xsens_dot_array/x_stat_{1..10}.csv.gz`: ten Xsens DOT units at rest, 120 Hz,
  ~120 s on one clock (Engelsman, Stolero & Klein, "Parametric and State Estimation of Stationary MEMS-IMUs:
  A Tutorial", arXiv:2206.05937, github.com/ansfl/Multiple-MEMS-IMU-Estimation, commit 56ef771a);
- `ansfl_quadrotor_mimu/<flight>/IMU_{1..4}.csv.gz`: four Xsens DOTs on a DJI Phantom 4
  (Hurwitz & Klein, arXiv:2310.13452, CC-BY-4.0).

Static array, for N = 1, 2, 5, 10 (units 1..N): `vgyro import` (one N-unit board), `vgyro
analyze` and `vgyro replay` with config/real/ansfl_static.toml (`n_gyros` set to N), `vgyro
allan --json` on the dump (each unit, full band) and on the replay's outputs: the fused
rate (Kalman, low-passed at its 10 Hz bandwidth), the plain average and the OLC (full band,
60 Hz Nyquist), and the average and OLC passed through the Kalman's own steady-state
low-pass (see `kalman_lowpass`), so that all three are compared at one bandwidth.

Flights: `vgyro import` (the four units as one N = 4 board, unit 1's accelerometer, as
bench/real_attitude.py), `vgyro replay` with config/real/ansfl_quadrotor.toml, and the
fused rate against the average and against each unit: Welch cross-spectral transfer
H = S_xy / S_xx (x the reference, y the fused rate) at 1, 5, 10 Hz, the lag from its phase
slope over 0.25-2 Hz and from the cross-correlation peak (parabolic, sub-sample), and the
least-squares gain of the fused rate on the reference; beside them the prediction from
`vgyro analyze` on the same config.

Usage:
    python3 bench/real_gyro.py [--data DIR] [--vgyro target/release/vgyro]
        [--markdown OUT.md] [--json OUT.json] [--plot docs/real/static_allan.png]
(--plot needs matplotlib.)
"""

import argparse
import json
import math
import re
import os
import subprocess
import sys
import tempfile
import tomllib

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from real_attitude import FLIGHTS, RATE_HZ, load_csv  # noqa: E402  (the same flights and reader)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STATIC_CONFIG = os.path.join(ROOT, "config", "real", "ansfl_static.toml")
FLIGHT_CONFIG = os.path.join(ROOT, "config", "real", "ansfl_quadrotor.toml")
SUBSETS = [1, 2, 5, 10]
AXES = "xyz"
# The first second of every replay is left out of every statistic (the Kalman's
# covariance starts from the configured initial standard deviations and settles in a
# few tens of samples).
SETTLE_S = 1.0
# ARW at the common bandwidth: the slope -1/2 line through the octave OADEV points in this
# tau range (s). Its lower end is 16x the Kalman's time constant 1/(2 pi 10 Hz) = 16 ms, so
# the low-pass lowers a white sigma(tau) there by under 5 % (measured below: full-band
# average against the low-passed average); its upper end stays below the ~2 s where the
# units' bias instability lifts the curve.
BAND_TAUS = (0.25, 1.1)
FREQS_HZ = [1.0, 5.0, 10.0]
WELCH_SEG = 512
LAG_FIT_HZ = (0.25, 2.0)
RAD_TO_DEG = 180.0 / math.pi
# rad/sqrt(s) -> deg/sqrt(h)
ARW_UNIT = RAD_TO_DEG * 60.0
# rad/s -> deg/h
RATE_UNIT = RAD_TO_DEG * 3600.0
BI_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)


def data_root(arg):
    root = arg or os.environ.get("VGYRO_GYRO_DATA_DIR")
    if not root:
        sys.exit("give --data DIR or set VGYRO_GYRO_DATA_DIR (the folder of the gyro data sets)")
    for sub in ("ansfl_xsens_dot_array", "ansfl_quadrotor_mimu"):
        if not os.path.isdir(os.path.join(root, sub)):
            sys.exit(f"{root}: no {sub}/")
    return root


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


def config_with_n(src, n, work):
    """A copy of `src` with `[board] n_gyros = n` (the subsets of the static array)."""
    with open(src) as f:
        text = f.read()
    key = "n_gyros = 10\n"
    if key not in text:
        sys.exit(f"{src}: expected `{key.strip()}`")
    path = os.path.join(work, f"static_n{n}.toml")
    with open(path, "w") as f:
        f.write(text.replace(key, f"n_gyros = {n}\n"))
    return path


def analyze(exe, config):
    return json.loads(run([exe, "analyze", "--config", config, "--json"]))


def kalman_lowpass(an):
    """The Kalman's fused rate in steady state, as a filter of the plain average.

    With every gyro aligned and the same noise, the steady-state rate gains are equal,
    K_w,i = alpha / N, and the bias gains of every gyro sum to zero over the gyros (the
    common-mode bias is unobservable), so the mean bias estimate stays constant and
    w_k = (1 - alpha) w_(k-1) + alpha (mean_i y_i - const): a first-order low-pass with
    alpha = sum_i K_w,i (`gain_rate_row` of `vgyro analyze --json`). Returns alpha."""
    return float(sum(an["gain_rate_row"]))


def iir(x, alpha):
    """The first-order low-pass; a NaN input (a sample with no valid gyro: the N = 1
    subset's flagged row) holds the state, as the Kalman's prediction does."""
    y = np.empty_like(x)
    acc = x[np.isfinite(x)][0]
    for k in range(len(x)):
        if np.isfinite(x[k]):
            acc += alpha * (x[k] - acc)
        y[k] = acc
    return y


def iir_response(alpha, f_hz, rate=RATE_HZ):
    z1 = np.exp(-2j * np.pi * np.asarray(f_hz) / rate)
    return alpha / (1.0 - (1.0 - alpha) * z1)


def iir_facts(alpha, rate=RATE_HZ):
    """-3 dB frequency, DC group delay (s), white-noise variance ratio of the low-pass."""
    f = np.linspace(0.0, rate / 2, 600001)
    mag = np.abs(iir_response(alpha, f, rate))
    f3 = float(f[np.argmax(mag < 1 / math.sqrt(2))])
    return {
        "alpha": alpha,
        "f_3db_hz": f3,
        "group_delay_s": (1.0 - alpha) / alpha / rate,
        "noise_ratio": alpha / (2.0 - alpha),
        "noise_bandwidth_hz": alpha / (2.0 - alpha) * rate / 2.0,
    }


def read_replay(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",")
    return {h: data[:, i] for i, h in enumerate(header)}


def allan_json(exe, args):
    return json.loads(run([exe, "allan", "--json"] + args))


def band_arw(ch):
    """ARW (deg/sqrt(h)) from the slope -1/2 line through the OADEV points in BAND_TAUS."""
    pts = [(t, d) for t, d in zip(ch["taus_s"], ch["deviation"]) if BAND_TAUS[0] <= t <= BAND_TAUS[1]]
    if len(pts) < 2:
        sys.exit(f"{ch['name']}: fewer than 2 OADEV points in {BAND_TAUS} s")
    return float(np.exp(np.mean([math.log(d * math.sqrt(t)) for t, d in pts])) * ARW_UNIT)


def estimate(e):
    """A fit term as (value, is_upper_bound)."""
    return (float(e["value"]), bool(e["upper_bound"]))


def summarise(ch):
    fit = ch["fit"]
    imin = int(np.argmin(ch["deviation"]))
    return {
        "name": ch["name"],
        "samples": ch["samples"],
        "fit_arw": estimate(fit["arw"]["deg_per_sqrt_h"]),
        "fit_bi": estimate(fit["bias_instability"]["deg_per_h"]),
        "band_arw": band_arw(ch),
        # IEEE 952 read-off: the curve's minimum / 0.664; an upper bound when the minimum
        # is the last (or first) point, i.e. the record ends before the floor.
        "bi_readoff": (
            float(ch["deviation"][imin]) / BI_FLOOR * RATE_UNIT,
            imin in (0, len(ch["deviation"]) - 1),
        ),
        "tau_min_s": float(ch["taus_s"][imin]),
        "taus_s": ch["taus_s"],
        "oadev_rad_s": ch["deviation"],
    }


def static_subset(exe, d, n, work):
    files = [os.path.join(d, f"x_stat_{i}.csv.gz") for i in range(1, n + 1)]
    dump = os.path.join(work, f"static_n{n}.bin")
    # --skip-rows 1: the all-zero placeholder row after each file's header.
    imp = json.loads(run([
        exe, "import", "--out", dump, "--force", "--json",
        "--time-col", "Time", "--time-unit", "s", "--skip-rows", "1",
        "--gyro-cols", "w_x,w_y,w_z", "--gyro-unit", "deg/s",
    ] + files))
    cfg = config_with_n(STATIC_CONFIG, n, work)
    an = analyze(exe, cfg)
    units = allan_json(exe, [dump, "--config", cfg])["channels"]
    csv = os.path.join(work, f"static_n{n}.csv")
    run([exe, "replay", dump, "--config", cfg, "--output-csv", csv])
    col = read_replay(csv)
    keep = col["t_s"] >= SETTLE_S
    alpha = kalman_lowpass(an)
    series = {}
    for a in AXES:
        series[f"fused_{a}"] = col[f"fused_{a}_rad_s"][keep]
        for est in ("average", "olc"):
            x = col[f"{est}_{a}_rad_s"]
            series[f"{est}_{a}"] = x[keep]
            # The low-pass runs over the whole record, as the Kalman does; then the same
            # settling cut.
            series[f"{est}_lp_{a}"] = iir(x, alpha)[keep]
    names = list(series)
    table = os.path.join(work, f"static_n{n}_series.csv")
    np.savetxt(table, np.stack([series[k] for k in names], 1), delimiter=",", header=",".join(names), comments="")
    chans = allan_json(exe, [
        "--input", table, "--column", ",".join(str(i + 1) for i in range(len(names))),
        "--rate", str(RATE_HZ), "--skip-rows", "1",
    ])["channels"]
    est = {}
    for k, ch in zip(names, chans):
        s = summarise(ch)
        v = series[k]
        v = v[np.isfinite(v)]
        s["rms_rad_s"] = float(np.sqrt(np.mean((v - v.mean()) ** 2)))
        est[k] = s
    return {
        "n": n,
        "import": {"samples": imp["dump"]["samples"], "flagged": imp["dump"]["samples_with_flagged_gyro"]},
        "analyze": {
            "arw_deg_per_sqrt_h": an["arw_rad_per_sqrt_s"] * ARW_UNIT,
            "rate_error_std_white_rad_s": an["rate_error_std_white_rad_per_s"],
            "bandwidth_hz": an["bandwidth_hz"],
            "dc_gain": an["dc_gain"],
            "improvement": an["improvement"],
        },
        "lowpass": iir_facts(alpha),
        "units": [summarise(ch) for ch in units],
        "estimates": est,
    }


def static_section(exe, root, work):
    d = os.path.join(root, "ansfl_xsens_dot_array")
    return {str(n): static_subset(exe, d, n, work) for n in SUBSETS}


def welch_transfer(x, y, seg=WELCH_SEG, rate=RATE_HZ):
    """H1 = S_xy / S_xx and the coherence, Hann windows, 50 % overlap, mean removed per
    segment."""
    w = np.hanning(seg)
    sxx = np.zeros(seg // 2 + 1)
    syy = np.zeros(seg // 2 + 1)
    sxy = np.zeros(seg // 2 + 1, complex)
    for s in range(0, len(x) - seg + 1, seg // 2):
        xs = x[s:s + seg]
        ys = y[s:s + seg]
        fx = np.fft.rfft((xs - xs.mean()) * w)
        fy = np.fft.rfft((ys - ys.mean()) * w)
        sxx += np.abs(fx) ** 2
        syy += np.abs(fy) ** 2
        sxy += np.conj(fx) * fy
    f = np.fft.rfftfreq(seg, 1.0 / rate)
    with np.errstate(invalid="ignore", divide="ignore"):
        return f, sxy / sxx, np.abs(sxy) ** 2 / (sxx * syy)


def xcorr_lag(x, y, rate=RATE_HZ, max_lag=24):
    """The lag (s) of y behind x at the peak of their cross-correlation, parabolic
    sub-sample interpolation."""
    x = x - x.mean()
    y = y - y.mean()
    lags = np.arange(-max_lag, max_lag + 1)
    c = np.array([np.dot(x[max(0, -k):len(x) - max(0, k)], y[max(0, k):len(y) - max(0, -k)]) for k in lags])
    i = int(np.argmax(c))
    off = 0.0
    if 0 < i < len(c) - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den != 0:
            off = 0.5 * (c[i - 1] - c[i + 1]) / den
    return float((lags[i] + off) / rate)


def compare(x, y, alpha):
    f, h, coh = welch_transfer(x, y)
    band = (f >= LAG_FIT_HZ[0]) & (f <= LAG_FIT_HZ[1])
    phase = np.unwrap(np.angle(h[band]))
    wts = coh[band]
    om = 2 * np.pi * f[band]
    # phase = -omega lag, weighted by the coherence, through the origin
    lag_phase = float(-np.sum(wts * om * phase) / np.sum(wts * om * om))
    at = {}
    for fr in FREQS_HZ:
        hr = np.interp(fr, f, h.real) + 1j * np.interp(fr, f, h.imag)
        at[f"{fr:g}"] = {
            "gain": float(abs(hr)),
            "phase_deg": float(np.degrees(np.angle(hr))),
            "coherence": float(np.interp(fr, f, coh)),
        }
    # The reference through the model's low-pass (the Kalman's own, `kalman_lowpass`),
    # then the least-squares gain of the fused rate on it and what that leaves.
    lp = iir(x, alpha)
    xm, ym = lp - lp.mean(), y - y.mean()
    g = float(np.dot(xm, ym) / np.dot(xm, xm))
    return {
        "lag_phase_s": lag_phase,
        "lag_xcorr_s": xcorr_lag(x, y),
        "lp_gain": g,
        "lp_residual": float(np.sqrt(np.mean((ym - g * xm) ** 2) / np.mean(ym ** 2))),
        "at": at,
    }


def flight(exe, folder, work, alpha):
    dump = os.path.join(work, "flight.bin")
    files = [os.path.join(folder, f"IMU_{i}.csv.gz") for i in range(1, 5)]
    run([
        exe, "import", "--out", dump, "--force",
        "--time-col", "time", "--time-unit", "s",
        "--gyro-cols", "Gyr_X,Gyr_Y,Gyr_Z", "--gyro-unit", "deg/s",
        "--accel-cols", "Acc_X,Acc_Y,Acc_Z", "--accel-unit", "m/s2", "--accel-from", "1",
    ] + files)
    with open(dump[:-4] + ".meta.toml", "rb") as f:
        t0 = tomllib.load(f)["grid"]["t0_s"]
    csv = os.path.join(work, "flight.csv")
    run([exe, "replay", dump, "--config", FLIGHT_CONFIG, "--output-csv", csv])
    col = read_replay(csv)
    keep = col["t_s"] >= SETTLE_S
    tg = col["t_s"][keep] + t0
    units = [load_csv(p) for p in files]
    out = {}
    for a in AXES:
        y = col[f"fused_{a}_rad_s"][keep]
        refs = {"average": col[f"average_{a}_rad_s"][keep]}
        for i, u in enumerate(units):
            refs[f"unit {i + 1}"] = np.interp(tg, u["time"], np.radians(u[f"Gyr_{a.upper()}"]))
        out[a] = {k: compare(x, y, alpha) for k, x in refs.items()}
    return out


def flight_section(exe, root, work):
    d = os.path.join(root, "ansfl_quadrotor_mimu")
    an = analyze(exe, FLIGHT_CONFIG)
    if abs(an["dt_s"] - 1.0 / RATE_HZ) > 1e-9:
        sys.exit(f"{FLIGHT_CONFIG}: `vgyro analyze` works at dt = {an['dt_s']} s, not 1/{RATE_HZ}")
    alpha = kalman_lowpass(an)
    model = iir_facts(alpha)
    resp = iir_response(alpha, FREQS_HZ)
    model["at"] = {f"{f:g}": {"gain": float(abs(r)), "phase_deg": float(np.degrees(np.angle(r)))} for f, r in zip(FREQS_HZ, resp)}
    model["analyze_bandwidth_hz"] = an["bandwidth_hz"]
    model["analyze_dc_gain"] = an["dc_gain"]
    flights = {}
    for fl in FLIGHTS:
        flights[fl] = flight(exe, os.path.join(d, fl), work, alpha)
        print(fl, "done", file=sys.stderr, flush=True)
    return {"model": model, "flights": flights}


def table(lines, head):
    """A markdown table's header row and its separator."""
    lines.append(head)
    cols = len(re.split(r"(?<!\\)\|", head)) - 2
    lines.append("|" + " --- |" * cols)


def fmt_est(v):
    val, ub = v
    return f"<= {val:.3g}" if ub else f"{val:.3g}"


def static_markdown(st):
    L = []
    n10 = st["10"]
    L.append("Per unit (N = 10 dump, full band: 60 Hz Nyquist), `vgyro allan` OADEV noise-model fit "
             "(octave taus 8.3 ms - 34 s); ARW deg/sqrt(h), bias instability deg/h (`<=`: the fit "
             "only bounds it):\n")
    table(L, "| unit | ARW x | ARW y | ARW z | BI x | BI y | BI z |")
    for u in range(10):
        c = n10["units"][3 * u:3 * u + 3]
        L.append(f"| {u + 1} | " + " | ".join(f"{ch['fit_arw'][0]:.3f}" for ch in c) + " | "
                 + " | ".join(fmt_est(ch["fit_bi"]) for ch in c) + " |")
    for lab, fn in (("mean", np.mean), ("min", np.min), ("max", np.max)):
        cells = [f"{fn([n10['units'][3 * u + a]['fit_arw'][0] for u in range(10)]):.3f}" for a in range(3)]
        L.append(f"| **{lab}** | " + " | ".join(cells) + " | | | |")
    L.append("")
    L.append("The array against the sqrt(N) limit, per axis, units 1..N. ARW in deg/sqrt(h): "
             "**at 10 Hz** = the slope -1/2 line through the OADEV at tau = 0.27, 0.53, 1.07 s of "
             "the fused rate and of the average and OLC after the Kalman's own low-pass (all "
             "three at the fused rate's 10 Hz bandwidth); *full band* = the `vgyro allan` fit of "
             "the average and the OLC as they leave the pipeline (60 Hz). Limits: the mean "
             "per-unit fit ARW / sqrt(N), and the Riccati limit of `vgyro analyze` (the model's "
             "ARW 0.31 / sqrt(N)):\n")
    table(L, "| N | axis | mean unit / sqrt(N) | same, units' band ARW | Riccati | Kalman at 10 Hz | average at 10 Hz | OLC at 10 Hz | average full band | OLC full band | best unit |")
    for n in SUBSETS:
        s = st[str(n)]
        for i, a in enumerate(AXES):
            unit_arw = [s["units"][3 * u + i]["fit_arw"][0] for u in range(n)]
            e = s["estimates"]
            unit_band = [s["units"][3 * u + i]["band_arw"] for u in range(n)]
            L.append(f"| {n} | {a} | {np.mean(unit_arw) / math.sqrt(n):.4f} | {np.mean(unit_band) / math.sqrt(n):.4f} | "
                     f"{s['analyze']['arw_deg_per_sqrt_h']:.4f} | "
                     f"{e[f'fused_{a}']['band_arw']:.4f} | {e[f'average_lp_{a}']['band_arw']:.4f} | "
                     f"{e[f'olc_lp_{a}']['band_arw']:.4f} | {e[f'average_{a}']['fit_arw'][0]:.4f} | "
                     f"{e[f'olc_{a}']['fit_arw'][0]:.4f} | {min(unit_arw):.4f} |")
    L.append("")
    L.append("RMS about the mean (deg/h, t >= 1 s, 119 s) at one bandwidth: the fused rate as it "
             "is, the average and the OLC through the Kalman's low-pass (alpha = sum of the "
             "steady-state rate gains; -3 dB and noise bandwidth below), against `vgyro "
             "analyze`'s white fused-rate error std; and the average full band:\n")
    table(L, "| N | alpha | -3 dB Hz | noise bw Hz | axis | analyze | Kalman | average (LP) | OLC (LP) | average full band |")
    for n in SUBSETS:
        s = st[str(n)]
        lp = s["lowpass"]
        for i, a in enumerate(AXES):
            e = s["estimates"]
            pre = f"| {n} | {lp['alpha']:.4f} | {lp['f_3db_hz']:.2f} | {lp['noise_bandwidth_hz']:.2f} |" if i == 0 else "| | | | |"
            L.append(pre + f" {a} | {s['analyze']['rate_error_std_white_rad_s'] * RATE_UNIT:.1f} | "
                     f"{e[f'fused_{a}']['rms_rad_s'] * RATE_UNIT:.1f} | {e[f'average_lp_{a}']['rms_rad_s'] * RATE_UNIT:.1f} | "
                     f"{e[f'olc_lp_{a}']['rms_rad_s'] * RATE_UNIT:.1f} | {e[f'average_{a}']['rms_rad_s'] * RATE_UNIT:.1f} |")
    L.append("")
    L.append("Bias instability (deg/h), IEEE 952 read-off: the OADEV minimum / 0.664, `<=` where "
             "the minimum is the curve's last point (34 s: the record ends before the floor), "
             "with the tau of the minimum; the units' fit column is the range over the N units "
             "(per axis, `<=` counted):\n")
    table(L, "| N | axis | units (fit) | units (read-off) | Kalman | average | OLC |")
    for n in SUBSETS:
        s = st[str(n)]
        for i, a in enumerate(AXES):
            us = [s["units"][3 * u + i] for u in range(n)]
            fits = [u["fit_bi"][0] for u in us]
            nub = sum(u["fit_bi"][1] for u in us)
            ro = [u["bi_readoff"][0] for u in us]
            nro = sum(u["bi_readoff"][1] for u in us)
            e = s["estimates"]

            def ro_cell(k):
                v, ub = e[k]["bi_readoff"]
                return f"{'<= ' if ub else ''}{v:.2f} ({e[k]['tau_min_s']:.1f} s)"

            L.append(f"| {n} | {a} | {min(fits):.1f}-{max(fits):.1f} ({nub} of {n} `<=`) | "
                     f"{min(ro):.1f}-{max(ro):.1f} ({nro} of {n} `<=`) | {ro_cell(f'fused_{a}')} | "
                     f"{ro_cell(f'average_{a}')} | {ro_cell(f'olc_{a}')} |")
    L.append("")
    return "\n".join(L)


def flight_markdown(fs):
    m = fs["model"]
    L = []
    L.append(f"Model (`vgyro analyze --config config/real/ansfl_quadrotor.toml`): -3 dB bandwidth "
             f"{m['analyze_bandwidth_hz']:.2f} Hz, DC gain {m['analyze_dc_gain']:.6f}; the steady-state "
             f"Kalman as a first-order low-pass of the average, alpha = {m['alpha']:.4f} (-3 dB "
             f"{m['f_3db_hz']:.2f} Hz), DC group delay {m['group_delay_s'] * 1e3:.2f} ms, "
             + ", ".join(f"|H| {v['gain']:.3f} / {v['phase_deg']:.1f} deg at {k} Hz" for k, v in m["at"].items())
             + ".\n")
    L.append("Fused rate against the plain average, per flight and axis (t >= 1 s): lag (ms) from "
             "the phase slope over 0.25-2 Hz; |H| and phase (deg) at 1, 5, 10 Hz; the least-squares "
             "gain of the fused rate on the average passed through the model's low-pass, and the "
             "rms of what that leaves relative to the fused rate's rms:\n")
    table(L, "| flight | axis | lag ms | 1 Hz | 5 Hz | 10 Hz | gain on LP(average) | residual |")
    L.append(f"| **model** | | {m['group_delay_s'] * 1e3:.2f} | " + " | ".join(
        f"{v['gain']:.3f} / {v['phase_deg']:.1f}" for v in m["at"].values()) + " | 1 | 0 |")
    for fl in FLIGHTS:
        for a in AXES:
            c = fs["flights"][fl][a]["average"]
            L.append(f"| {fl if a == 'x' else ''} | {a} | {c['lag_phase_s'] * 1e3:.2f} | "
                     + " | ".join(f"{v['gain']:.3f} / {v['phase_deg']:.1f}" for v in c["at"].values())
                     + f" | {c['lp_gain']:.5f} | {c['lp_residual']:.1e} |")
    L.append("")
    L.append("Fused rate against each unit and the average, over the seven flights and three axes "
             "(min - max of each figure over the 21 flight-axes; after |H| the lowest coherence "
             "at that frequency, in brackets):\n")
    table(L, "| reference | lag ms | \\|H\\| 1 Hz | \\|H\\| 5 Hz | \\|H\\| 10 Hz | phase 10 Hz deg | gain on LP(reference) | residual |")
    for ref in ["average"] + [f"unit {i}" for i in range(1, 5)]:
        cs = [fs["flights"][fl][a][ref] for fl in FLIGHTS for a in AXES]

        def rng(vals, scale=1.0, p=2):
            return f"{min(vals) * scale:.{p}f} - {max(vals) * scale:.{p}f}"

        cells = [rng([c["lag_phase_s"] for c in cs], 1e3)]
        for fr in FREQS_HZ:
            k = f"{fr:g}"
            cells.append(rng([c["at"][k]["gain"] for c in cs], p=3) + f" ({min(c['at'][k]['coherence'] for c in cs):.2f})")
        cells.append(rng([c["at"]["10"]["phase_deg"] for c in cs], p=1))
        cells.append(rng([c["lp_gain"] for c in cs], p=3))
        cells.append(rng([c["lp_residual"] for c in cs], p=3))
        L.append(f"| {ref} | " + " | ".join(cells) + " |")
    xc = [fs["flights"][fl][a]["average"]["lag_xcorr_s"] for fl in FLIGHTS for a in AXES]
    L.append("")
    L.append(f"(The cross-correlation peak against the average, sub-sample, lies at {min(xc) * 1e3:.2f} - "
             f"{max(xc) * 1e3:.2f} ms: see the text for why it is not the lag.)\n")
    return "\n".join(L)


def plot(st, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = st["10"]
    fig, axs = plt.subplots(1, 3, figsize=(15, 5), sharey=True)
    for i, a in enumerate(AXES):
        ax = axs[i]
        for u in range(10):
            ch = s["units"][3 * u + i]
            ax.loglog(ch["taus_s"], np.array(ch["oadev_rad_s"]) * RATE_UNIT, color="0.7", lw=0.8,
                      label="units 1-10 (full band)" if u == 0 else None)
        e = s["estimates"]
        for k, lab, sty in ((f"average_{a}", "average (full band)", "b-"),
                            (f"average_lp_{a}", "average through the Kalman's low-pass", "c--"),
                            (f"olc_{a}", "OLC (full band)", "g:"),
                            (f"fused_{a}", "Kalman (10 Hz)", "r-")):
            ax.loglog(e[k]["taus_s"], np.array(e[k]["oadev_rad_s"]) * RATE_UNIT, sty, lw=1.4, label=lab)
        mean_arw = np.mean([s["units"][3 * u + i]["fit_arw"][0] for u in range(10)])
        tau = np.array([s["units"][0]["taus_s"][0], s["units"][0]["taus_s"][-1]])
        # ARW N deg/sqrt(h): sigma(tau) = N / sqrt(tau) in deg/sqrt(h)/sqrt(s) -> deg/h
        ax.loglog(tau, mean_arw / math.sqrt(10) * 60.0 / np.sqrt(tau), "k--", lw=1.0,
                  label="mean unit ARW / sqrt(10)")
        ax.axvspan(*BAND_TAUS, color="y", alpha=0.15, label="ARW read-off band")
        ax.set_title(f"{a} axis, N = 10")
        ax.set_xlabel("tau (s)")
        ax.grid(True, which="both", alpha=0.3)
    axs[0].set_ylabel("OADEV (deg/h)")
    axs[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("ANSFL Xsens DOT array at rest (arXiv:2206.05937): units, average, OLC and the Kalman virtual gyro")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data")
    ap.add_argument("--vgyro", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "vgyro"))
    ap.add_argument("--markdown")
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--part", choices=["all", "static", "flights"], default="all")
    a = ap.parse_args()
    root = data_root(a.data)
    out = {}
    with tempfile.TemporaryDirectory() as work:
        if a.part in ("all", "static"):
            out["static"] = static_section(a.vgyro, root, work)
        if a.part in ("all", "flights"):
            out["flights"] = flight_section(a.vgyro, root, work)
    text = []
    if "static" in out:
        text.append(static_markdown(out["static"]))
        if a.plot:
            plot(out["static"], a.plot)
    if "flights" in out:
        text.append(flight_markdown(out["flights"]))
    text = "\n".join(text)
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(text)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
