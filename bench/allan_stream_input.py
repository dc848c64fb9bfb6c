#!/usr/bin/env python3
"""Writes the input of the `vgyro allan --stream` measurements in README.md: N raw
little-endian f64 rate samples (rad/s) of one gyro axis, a bias plus white noise plus a rate
random walk, in chunks of 2^22 samples so that memory stays small whatever N is.

    python3 bench/allan_stream_input.py 1e9 allan-1e9.f64

(8 bytes a sample: 10^9 samples are 8 GB; the file is not part of the repository.)
"""
import sys

import numpy as np


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    n = int(float(sys.argv[1]))
    rng = np.random.default_rng(20261224)
    walk = 0.0
    chunk = 1 << 22
    with open(sys.argv[2], "wb") as f:
        left = n
        while left > 0:
            k = min(chunk, left)
            rrw = walk + np.cumsum(rng.standard_normal(k) * 1e-6)
            walk = float(rrw[-1])
            y = 0.01 + 0.02 * rng.standard_normal(k) + rrw
            f.write(y.astype("<f8").tobytes())
            left -= k


if __name__ == "__main__":
    main()
