#!/usr/bin/env python3
"""Independent reference for src/estimation/online/selective.rs (SciPy, not vgyro's code).

The selection-adjusted 68.27 % interval of a coefficient reported as measured because its
read-off z = c / s exceeded T = 2: z ~ N(theta, 1) truncated to z > T, theta >= 0, and the
Feldman-Cousins likelihood-ratio ordering (Phys. Rev. D 57, 3873, 1998) applied to that
truncated density. Unlike the Rust code, which parametrises the belt by the maximum-
likelihood theta in closed form, this one finds theta_hat(z) by root-finding at every z
and the belt's ends by nested brentq, on a theta grid of 0.02.

    python3 bench/selective_reference.py            # the intervals the unit test holds
    python3 bench/selective_reference.py --coverage # and a coverage check by simulation
    python3 bench/selective_reference.py --belt     # belt ends z1, z2 at a few theta, both
                                                    # levels, 16 digits (the unit test's)
"""
import argparse

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm

T = 2.0
LEVEL = 0.682689492137


def cumulant(th):
    return th * th / 2 + norm.logcdf(th - T)


def cumulant_prime(th):
    return th + np.exp(norm.logpdf(th - T) - norm.logcdf(th - T))


def theta_hat(z):
    if z <= cumulant_prime(0.0):
        return 0.0
    return brentq(lambda th: cumulant_prime(th) - z, 0.0, z + 5)


def log_r(z, th):
    h = theta_hat(z)
    return (z * th - cumulant(th)) - (z * h - cumulant(h))


def belt(th):
    mode = max(cumulant_prime(th), T)

    def ends(lk):
        z1 = T if log_r(T, th) >= lk else brentq(lambda z: log_r(z, th) - lk, T, mode)
        z2 = brentq(lambda z: log_r(z, th) - lk, mode, mode + 20)
        return z1, z2

    def prob(lk):
        z1, z2 = ends(lk)
        return (norm.cdf(z2 - th) - norm.cdf(z1 - th)) / norm.cdf(th - T)

    return ends(brentq(lambda lk: prob(lk) - LEVEL, -30, -1e-9))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--coverage", action="store_true")
    ap.add_argument("--belt", action="store_true")
    a = ap.parse_args()
    if a.belt:
        global LEVEL
        for level, thetas in ((0.682689492137, [0.0, 0.5, 1.0, 2.0, 3.5]),
                              (0.9973002039367398, [0.0, 1.0, 3.0])):
            LEVEL = level
            for th in thetas:
                z1, z2 = belt(th)
                print(f"level {level} theta {th}: z1 {z1!r} z2 {z2!r}")
        return
    thetas = np.arange(0, 10.001, 0.02)
    b = np.array([belt(t) for t in thetas])

    def interval(z):
        idx = np.nonzero((b[:, 0] <= z) & (b[:, 1] >= z))[0]
        return thetas[idx[0]], thetas[idx[-1]]

    for z in [2.1, 2.3, 2.6, 3.0, 3.5, 4.0, 5.0]:
        lo, hi = interval(z)
        print(f"z {z}: [{lo:.2f}, {hi:.2f}]")
    if a.coverage:
        rng = np.random.default_rng(3)
        for th in [0, 0.5, 1, 2, 3, 5]:
            z = rng.normal(th, 1, 400000)
            z = z[z > T][:3000]
            cov = np.mean([lo <= th <= hi for lo, hi in map(interval, z)])
            print(f"theta {th}: coverage {cov:.3f}")


if __name__ == "__main__":
    main()
