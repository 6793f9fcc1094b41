"""Synthetic identification data like the two-link arm's (data/README.md), of any
length, for the benchmark: a 2-input 2-output 4th-order system with two lightly damped
modes (0.36 Hz, zeta 0.06 and 1.0 Hz, zeta 0.3), sampled at 0.01 s, driven by a PRBS
(clock 10 samples, +-300 / +-100) plus white input noise, with output noise.

Written in fmpy's CSV format (quoted header, first column `time`).
"""
import sys

import numpy as np
from scipy.linalg import expm


def system(ts=0.01):
    modes = [(0.36, 0.06), (1.0, 0.3)]
    a = np.zeros((4, 4))
    for k, (f, z) in enumerate(modes):
        w = 2 * np.pi * f
        a[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
    b = np.array([[0, 0], [2e-3, -1e-3], [0, 0], [1e-3, 4e-3]])
    c = np.array([[1.0, 0, 0.6, 0], [0.5, 0, -1.0, 0]])
    m = np.zeros((6, 6))
    m[:4, :4] = a * ts
    m[:4, 4:] = b * ts
    e = expm(m)
    return e[:4, :4], e[:4, 4:], c


def generate(n, seed=1, ts=0.01):
    rng = np.random.default_rng(seed)
    ad, bd, c = system(ts)
    clocks = (n + 9) // 10
    prbs = np.sign(rng.standard_normal((clocks, 2))).repeat(10, axis=0)[:n]
    u = prbs * np.array([300.0, 100.0]) + rng.standard_normal((n, 2)) * np.array([10.0, 5.0])
    x = np.zeros(4)
    y = np.empty((n, 2))
    for k in range(n):
        y[k] = c @ x
        x = ad @ x + bd @ u[k]
    y += rng.standard_normal((n, 2)) * 1e-3
    t = np.arange(n) * ts
    return t, u, y


def write_csv(path, t, u, y):
    data = np.column_stack([t, u, y])
    header = ",".join('"%s"' % s for s in ["time", "tau1", "tau2", "q1", "q2"])
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.12g")


if __name__ == "__main__":
    n = int(sys.argv[1])
    t, u, y = generate(n)
    write_csv(sys.argv[2], t, u, y)
