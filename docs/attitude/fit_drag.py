#!/usr/bin/env python3
"""Thrust coupling and rotor drag of the ANSFL quadrotor flights (docs/attitude/PLATFORMS.md,
"The drag fit"): per flight, least squares of the horizontal acceleration on

    a = c a_T - k v + const      (North and East stacked, one constant per axis)

with `a_T = -g [z_N, z_E] / (cos(pitch) cos(roll))` the horizontal acceleration of a thrust
along body z that carries the weight (NED, `z` the body z axis from the aircraft's heading,
pitch and roll), `v`, `a` the first and second derivatives of the aircraft's RTK `North`,
`East`. Every series is smoothed by a 0.5 s moving average before each derivative (and
`a_T` twice, to the same bandwidth). Data: Hurwitz & Klein, "Quadrotor Dead Reckoning with
Multiple Inertial Sensors", arXiv:2310.13452,
github.com/ansfl/Quadrotor-Dead-Reckoning-with-Multiple-Inertial-Sensors (CC-BY-4.0),
`GT.csv.gz` of each flight, read in place.

Usage: python3 docs/attitude/fit_drag.py [DIR]   (DIR holds the flight folders; default
$VGYRO_GYRO_DATA_DIR/ansfl_quadrotor_mimu)
"""

import gzip
import os
import sys

import numpy as np

G = 9.81


def fit(path):
    with gzip.open(path, "rt") as f:
        a = np.genfromtxt(f, delimiter=",", skip_header=1)
    t = a[:, 0]
    psi, th, ph = np.radians(a[:, 3]), np.radians(a[:, 4]), np.radians(a[:, 5])
    north, east = a[:, 7], a[:, 8]
    dt = np.median(np.diff(t))
    ker = np.ones(5) / 5.0

    def sm(x):
        return np.convolve(x, ker, mode="same")

    vn, ve = np.gradient(sm(north), dt), np.gradient(sm(east), dt)
    an, ae = np.gradient(sm(vn), dt), np.gradient(sm(ve), dt)
    zn = np.cos(psi) * np.sin(th) * np.cos(ph) + np.sin(psi) * np.sin(ph)
    ze = np.sin(psi) * np.sin(th) * np.cos(ph) - np.cos(psi) * np.sin(ph)
    s = G / (np.cos(th) * np.cos(ph))
    tn, te = sm(sm(-s * zn)), sm(sm(-s * ze))
    keep = slice(10, -10)  # the moving averages' edges
    m = len(tn[keep])
    x = np.column_stack(
        [
            np.r_[tn[keep], te[keep]],
            np.r_[vn[keep], ve[keep]],
            np.r_[np.ones(m), np.zeros(m)],
            np.r_[np.zeros(m), np.ones(m)],
        ]
    )
    y = np.r_[an[keep], ae[keep]]
    coef, _, _, _ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ coef
    return coef[0], -coef[1], 1.0 - r.var() / y.var(), np.abs([an[keep].mean(), ae[keep].mean()]).max()


def main():
    base = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.environ.get("VGYRO_GYRO_DATA_DIR", "."), "ansfl_quadrotor_mimu"
    )
    print("| flight | c | k (1/s) | R^2 | max |mean a| (m/s^2) |")
    print("| --- | --- | --- | --- | --- |")
    for d in sorted(os.listdir(base)):
        p = os.path.join(base, d, "GT.csv.gz")
        if os.path.exists(p):
            c, k, r2, am = fit(p)
            print(f"| {d} | {c:.2f} | {k:.2f} | {r2:.2f} | {am:.3f} |")


if __name__ == "__main__":
    main()
