"""Replica of the online estimator's rho_b (pair fit ratio) in numpy, and the prediction of
its spread with and without the Allan points' correlation across tau.

Two gyros of the RRW-dominated Monte Carlo family of tests/integration/online_retune.rs
(ARW 0.3 deg/sqrt(h), BI 2 deg/h as a bank of Gauss-Markov processes, RRW 30 deg/h/sqrt(h),
rho_n 0.3, rho_b -0.2, scales 1 and 1.4), three independent axes pooled, 1 Hz samples,
overlapping Allan covariance on the 10 per decade grid up to --max-tau, and the matched
weighted fits [1/tau, tau/3, 2 ln2/pi] with one gain for the three curves (weights from
the true model, as the estimator's from its fitted one). Prints the spread of rho_b over
the seeds, the independent-point fit sigma, and the first-order propagation with the
covariance of the points (Isserlis): white and random walk only, and with flicker as
the same bank of Gauss-Markov processes (covariances of 1 s means), as
src/estimation/allan/estimator_cov.rs computes it.

    python3 bench/rho_b_replica.py --hours 8 --seeds 200 --max-tau 1000   # numpy, scipy; 35 s

2026-12-25, this VM: 28 taus up to 1000 s; rho_b mean -0.2008, spread 0.0647; propagated
with the points independent 0.0218, correlated 0.0603, with flicker 0.0634.
"""
import argparse

import numpy as np
from scipy.signal import fftconvolve, lfilter

ap = argparse.ArgumentParser()
ap.add_argument("--hours", type=float, default=8.0)
ap.add_argument("--seeds", type=int, default=200)
ap.add_argument("--max-tau", type=float, default=1000.0)
ap.add_argument("--seed", type=int, default=1)
a = ap.parse_args()
rng = np.random.default_rng(a.seed)
T = int(a.hours * 3600)
N, K, B = 0.3 / 60, 30 / 3600 / 60, 2 / 3600  # deg/sqrt(s), deg/s/sqrt(s), deg/s
scale = np.array([1.0, 1.4])
rn, rb = 0.3, -0.2
Ln = np.linalg.cholesky(np.array([[1, rn], [rn, 1]]))
Lb = np.linalg.cholesky(np.array([[1, rb], [rb, 1]]))
taus = sorted(set(int(round(10 ** (k / 10))) for k in range(0, 70)))
taus = [m for m in taus if T + 1 - 2 * m > 2 * m and m <= a.max_tau]
ct = 0.01 * 10 ** (np.arange(35) / 4)
gm_std = B * np.sqrt(np.log(10) / 4 / np.pi)
phi = np.exp(-1 / ct)
C2 = 2 * np.log(2) / np.pi


def draw():
    out = np.zeros((len(taus), 2, 2))
    for _ in range(3):
        y = (Ln @ rng.standard_normal((2, T))) * N
        y += np.cumsum((Lb @ rng.standard_normal((2, T))) * K, axis=1)
        for p in phi:
            e = (Lb @ rng.standard_normal((2, T))) * gm_std * np.sqrt(1 - p * p)
            x0 = (Lb @ rng.standard_normal(2)) * gm_std
            y += lfilter([1], [1, -p], e, axis=1, zi=(p * x0)[:, None])[0]
        y *= scale[:, None]
        x = np.concatenate([np.zeros((2, 1)), np.cumsum(y, axis=1)], axis=1)
        for k, m in enumerate(taus):
            d = x[:, 2 * m:] - 2 * x[:, m:-m] + x[:, : -2 * m]
            out[k] += d @ d.T / d.shape[1] / (2 * m * m) / 3
    return out


tv = np.array(taus, float)
X = np.stack([1 / tv, tv / 3, np.full_like(tv, C2)], 1)
model = lambda s2, r_n, r_b: s2 * (r_n * N**2 / tv + r_b * K**2 * tv / 3 + r_b * C2 * B**2)
si, sj = model(scale[0] ** 2, 1, 1), model(scale[1] ** 2, 1, 1)
sij = model(scale[0] * scale[1], rn, rb)
M = tv
n_angle = T + 1
edf = 3 * (n_angle - 2) / M * ((n_angle - 1) ** 2 - 3 * M * (n_angle - 1) + 4 * M * M) / (n_angle - 3) ** 2
w = edf / (si * sj + sij**2)
G = np.linalg.solve(X.T @ (w[:, None] * X), (X * w[:, None]).T)

rbs = []
for _ in range(a.seeds):
    A = draw()
    b = [G @ A[:, 0, 0], G @ A[:, 1, 1], G @ A[:, 0, 1]]
    rbs.append(b[2][1] / np.sqrt(b[0][1] * b[1][1]))
rbs = np.array(rbs)

# Isserlis covariance of the points (white and random walk), per pair of sizes.
L = len(taus)
S = np.zeros((6, L, L))
# The flicker bank's covariance of 1 s means per unit B^2, every lag of the run.
x = 1.0 / ct
c0 = 2 * (np.log(10) / 4 / np.pi) * (x - 1 + np.exp(-x)) / x**2
b1 = (np.log(10) / 4 / np.pi) * (1 - np.exp(-x)) ** 2 / x**2
lagK = np.arange(-(T - 1), T)
Kf = np.zeros(len(lagK))
for p_, b_, c_ in zip(phi, b1, c0):
    Kf += np.where(lagK == 0, c_, b_ * p_ ** np.maximum(np.abs(lagK) - 1, 0))
for p, mk in enumerate(taus):
    for q, ml in enumerate(taus):
        hk = np.r_[-np.ones(mk), np.ones(mk)]
        hl = np.r_[-np.ones(ml), np.ones(ml)]
        W = np.correlate(hl, hk, "full")
        lag = np.arange(len(W)) - (len(hk) - 1)
        gk, gl = np.cumsum(hk[::-1])[::-1][1:], np.cumsum(hl[::-1])[::-1][1:]
        R = np.zeros(len(W))
        R[np.arange(2 * ml + 2 * mk - 3) + 1] = np.correlate(gl, gk, "full")
        Tk, Tl = T + 1 - 2 * mk, T + 1 - 2 * ml
        cnt = np.maximum(0, np.minimum(Tk, lag + Tl) - np.maximum(0, lag))
        norm = 4.0 * mk * mk * ml * ml * Tk * Tl
        Fl = fftconvolve(W, Kf)
        lagF = np.arange(len(Fl)) + lag[0] + lagK[0]
        cntF = np.maximum(0, np.minimum(Tk, lagF + Tl) - np.maximum(0, lagF))
        Fin = Fl[lag[0] - lagF[0]:][: len(W)]
        S[:, p, q] = [
            np.sum(cnt * W * W) / norm,
            np.sum(cnt * W * R) / norm,
            np.sum(cnt * R * R) / norm,
            np.sum(cnt * W * Fin) / norm,
            np.sum(cnt * R * Fin) / norm,
            np.sum(cntF * Fl * Fl) / norm,
        ]
n = {(0, 0): scale[0] ** 2 * N**2, (1, 1): scale[1] ** 2 * N**2, (0, 1): scale[0] * scale[1] * rn * N**2}
q = {(0, 0): scale[0] ** 2 * K**2, (1, 1): scale[1] ** 2 * K**2, (0, 1): scale[0] * scale[1] * rb * K**2}
fg = {(0, 0): scale[0] ** 2 * B**2, (1, 1): scale[1] ** 2 * B**2, (0, 1): scale[0] * scale[1] * rb * B**2}
f = lambda d, i, j: d[(min(i, j), max(i, j))]
curves = [(0, 0), (1, 1), (0, 1)]
kii, kjj = q[(0, 0)], q[(1, 1)]
grad = [-rb / (2 * kii), -rb / (2 * kjj), 1 / np.sqrt(kii * kjj)]
g = G[1]
quad = [g @ S[t] @ g for t in range(6)]
var = 0.0
var_diag = 0.0
var_flicker = 0.0
for x, (i, j) in enumerate(curves):
    for y, (c, d) in enumerate(curves):
        ww = f(n, i, c) * f(n, j, d) + f(n, i, d) * f(n, j, c)
        wr = f(n, i, c) * f(q, j, d) + f(q, i, c) * f(n, j, d) + f(n, i, d) * f(q, j, c) + f(q, i, d) * f(n, j, c)
        rr = f(q, i, c) * f(q, j, d) + f(q, i, d) * f(q, j, c)
        var += grad[x] * grad[y] * (ww * quad[0] + wr * quad[1] + rr * quad[2]) / 3
        wf = f(n, i, c) * f(fg, j, d) + f(fg, i, c) * f(n, j, d) + f(n, i, d) * f(fg, j, c) + f(fg, i, d) * f(n, j, c)
        rf = f(q, i, c) * f(fg, j, d) + f(fg, i, c) * f(q, j, d) + f(q, i, d) * f(fg, j, c) + f(fg, i, d) * f(q, j, c)
        ff = f(fg, i, c) * f(fg, j, d) + f(fg, i, d) * f(fg, j, c)
        var_flicker += grad[x] * grad[y] * (ww * quad[0] + wr * quad[1] + rr * quad[2] + wf * quad[3] + rf * quad[4] + ff * quad[5]) / 3
        dq = [np.sum(g * g * np.diag(S[t])) for t in range(3)]
        var_diag += grad[x] * grad[y] * (ww * dq[0] + wr * dq[1] + rr * dq[2]) / 3
print(f"{a.hours} h, {a.seeds} seeds, {L} taus up to {taus[-1]} s")
print(f"rho_b mean {rbs.mean():+.4f}, spread {rbs.std(ddof=1):.4f}")
print(f"propagated, points independent: {np.sqrt(var_diag):.4f}")
print(f"propagated, points correlated:  {np.sqrt(var):.4f}")
print(f"  and flicker in the covariance:  {np.sqrt(var_flicker):.4f}")
