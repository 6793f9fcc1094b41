"""Independent reference implementation of the two-link arm (numpy + scipy).

This module deliberately does NOT transcribe the closed-form entries of M, c and G
used by the Rust crate `twolink-arm`. It derives them from the kinematics instead:

* positions of the two centres of mass, p_c1(q) and p_c2(q), and their Jacobians
  J1 = dp_c1/dq, J2 = dp_c2/dq (angles from the horizontal, y up, q2 relative);
* mass matrix  M(q) = sum_i m_i J_i^T J_i + I_i a_i a_i^T, with the angular-velocity
  maps a_1 = (1, 0), a_2 = (1, 1) (link 2 turns at q1' + q2');
* Coriolis/centrifugal vector from the Christoffel symbols of the first kind,
  c_i = sum_jk Gamma_ijk q'_j q'_k, Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)/2,
  with dM/dq_k from the analytic derivatives of the Jacobians;
* gravity G(q) = dP/dq = sum_i m_i J_i^T (0, g)  since P = sum_i m_i g y_ci.

The equation of motion M q'' + c + G + diag(b) q' = tau is solved with
numpy.linalg.solve and integrated with scipy's DOP853 at rtol = atol = 1e-12, one
solve_ivp call per communication interval so that the zero-order-hold torque jump at
each grid point is never smoothed over.

Run as a script to compare a trajectory written by the Rust example
`cargo run -p twolink-arm --release --example multisine_csv > rust.csv`:

    python tests/reference_arm.py --compare rust.csv
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np
from scipy.integrate import solve_ivp

RTOL = 1e-12
ATOL = 1e-12

#: Hanging at rest, the plant FMU's default initial state.
HANGING = np.array([-math.pi / 2.0, 0.0, 0.0, 0.0])

#: Reference multisine, (amplitude N.m, frequency Hz, phase rad) per joint; the same
#: definition as `twolink_arm::reference_run::MULTISINE`.
MULTISINE = (
    ((200.0, 0.15, 0.0), (80.0, 0.55, 1.0), (40.0, 1.7, 2.0)),
    ((100.0, 0.25, 0.5), (50.0, 0.8, 1.5), (20.0, 2.3, 2.5)),
)


@dataclasses.dataclass(frozen=True)
class ArmParams:
    """Table 1 of the paper (inertia in kg m^2), g = 9.81, no damping, l2 = 1 m."""

    m1: float = 50.0
    m2: float = 150.0
    l1: float = 1.0
    lc1: float = 0.5
    lc2: float = 0.8
    I1: float = 5.0
    I2: float = 50.0
    g: float = 9.81
    b1: float = 0.0
    b2: float = 0.0
    l2: float = 1.0


# --- kinematics -------------------------------------------------------------------


def com_positions(p: ArmParams, q) -> tuple[np.ndarray, np.ndarray]:
    """Centres of mass of link 1 and link 2, (x, y) each."""
    q1, q2 = q[0], q[1]
    c1 = p.lc1 * np.array([math.cos(q1), math.sin(q1)])
    elbow = p.l1 * np.array([math.cos(q1), math.sin(q1)])
    c2 = elbow + p.lc2 * np.array([math.cos(q1 + q2), math.sin(q1 + q2)])
    return c1, c2


def com_jacobians(p: ArmParams, q) -> tuple[np.ndarray, np.ndarray]:
    """J_i = d p_ci / dq (2x2, rows x and y, columns q1 and q2)."""
    q1, q2 = q[0], q[1]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    j1 = np.array([[-p.lc1 * s1, 0.0], [p.lc1 * c1, 0.0]])
    j2 = np.array(
        [
            [-p.l1 * s1 - p.lc2 * s12, -p.lc2 * s12],
            [p.l1 * c1 + p.lc2 * c12, p.lc2 * c12],
        ]
    )
    return j1, j2


def com_jacobian_derivatives(p: ArmParams, q) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """[dJ1/dq1, dJ1/dq2] and [dJ2/dq1, dJ2/dq2] (second derivatives of positions)."""
    q1, q2 = q[0], q[1]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    dj1 = [np.array([[-p.lc1 * c1, 0.0], [-p.lc1 * s1, 0.0]]), np.zeros((2, 2))]
    d12 = np.array([[-p.lc2 * c12, -p.lc2 * c12], [-p.lc2 * s12, -p.lc2 * s12]])
    dj2 = [
        d12 + np.array([[-p.l1 * c1, 0.0], [-p.l1 * s1, 0.0]]),
        d12,
    ]
    return dj1, dj2


def tip_position(p: ArmParams, q) -> tuple[float, float]:
    """End-effector (x, y) with link length l2."""
    q1, q2 = q[0], q[1]
    x = p.l1 * math.cos(q1) + p.l2 * math.cos(q1 + q2)
    y = p.l1 * math.sin(q1) + p.l2 * math.sin(q1 + q2)
    return x, y


# --- dynamics ---------------------------------------------------------------------

_A1 = np.array([1.0, 0.0])
_A2 = np.array([1.0, 1.0])


def mass_matrix(p: ArmParams, q) -> np.ndarray:
    j1, j2 = com_jacobians(p, q)
    return (
        p.m1 * j1.T @ j1
        + p.I1 * np.outer(_A1, _A1)
        + p.m2 * j2.T @ j2
        + p.I2 * np.outer(_A2, _A2)
    )


def mass_matrix_derivatives(p: ArmParams, q) -> np.ndarray:
    """dM/dq_k stacked as shape (2, 2, 2) with index [k, i, j]."""
    j1, j2 = com_jacobians(p, q)
    dj1, dj2 = com_jacobian_derivatives(p, q)
    out = np.empty((2, 2, 2))
    for k in range(2):
        out[k] = p.m1 * (dj1[k].T @ j1 + j1.T @ dj1[k]) + p.m2 * (dj2[k].T @ j2 + j2.T @ dj2[k])
    return out


def coriolis(p: ArmParams, q, dq) -> np.ndarray:
    """c(q, q') from Christoffel symbols of the first kind."""
    dm = mass_matrix_derivatives(p, q)  # dm[k, i, j] = dM_ij / dq_k
    dq = np.asarray(dq, dtype=float)
    c = np.zeros(2)
    for i in range(2):
        for j in range(2):
            for k in range(2):
                gamma = 0.5 * (dm[k, i, j] + dm[j, i, k] - dm[i, j, k])
                c[i] += gamma * dq[j] * dq[k]
    return c


def gravity(p: ArmParams, q) -> np.ndarray:
    """G(q) = dP/dq = sum_i m_i J_i^T (0, g)."""
    j1, j2 = com_jacobians(p, q)
    up = np.array([0.0, p.g])
    return p.m1 * j1.T @ up + p.m2 * j2.T @ up


def holding_torque(p: ArmParams, q) -> np.ndarray:
    """Torque that keeps the arm at rest at q."""
    return gravity(p, q)


def acceleration(p: ArmParams, q, dq, tau) -> np.ndarray:
    dq = np.asarray(dq, dtype=float)
    rhs = np.asarray(tau, dtype=float) - coriolis(p, q, dq) - gravity(p, q) - np.array([p.b1, p.b2]) * dq
    return np.linalg.solve(mass_matrix(p, q), rhs)


def kinetic_energy(p: ArmParams, q, dq) -> float:
    dq = np.asarray(dq, dtype=float)
    return 0.5 * float(dq @ mass_matrix(p, q) @ dq)


def potential_energy(p: ArmParams, q) -> float:
    c1, c2 = com_positions(p, q)
    return p.g * (p.m1 * c1[1] + p.m2 * c2[1])


def total_energy(p: ArmParams, x) -> float:
    """K + P of a state x = (q1, q2, dq1, dq2)."""
    return kinetic_energy(p, x[:2], x[2:]) + potential_energy(p, x[:2])


# --- simulation -------------------------------------------------------------------


def multisine_torque(p: ArmParams, t: float) -> np.ndarray:
    """G(hanging pose) + sum of sines of MULTISINE, at time t."""
    tau = holding_torque(p, HANGING[:2]).copy()
    for j, comps in enumerate(MULTISINE):
        for a, f, phi in comps:
            tau[j] += a * math.sin(2.0 * math.pi * f * t + phi)
    return tau


def simulate_zoh(p: ArmParams, x0, t_grid, tau) -> np.ndarray:
    """Integrates from x0 over the communication grid t_grid (length N + 1).

    tau has one row (tau1, tau2) per interval: row k is held constant on
    [t_grid[k], t_grid[k+1]) (zero-order hold). A trailing (N+1)-th row, as in an
    input table sampled at every grid point, is accepted and ignored.

    Returns an (N + 1, 4) array of (q1, q2, dq1, dq2) at the grid points.
    """
    t_grid = np.asarray(t_grid, dtype=float)
    tau = np.asarray(tau, dtype=float)
    n = len(t_grid) - 1
    if tau.shape not in ((n, 2), (n + 1, 2)):
        raise ValueError(f"tau must have shape ({n}, 2) or ({n + 1}, 2), got {tau.shape}")
    out = np.empty((n + 1, 4))
    x = np.asarray(x0, dtype=float).copy()
    out[0] = x
    for k in range(n):
        u = tau[k]

        def rhs(_t, s, u=u):
            return np.concatenate([s[2:], acceleration(p, s[:2], s[2:], u)])

        sol = solve_ivp(rhs, (t_grid[k], t_grid[k + 1]), x, method="DOP853", rtol=RTOL, atol=ATOL)
        if not sol.success:
            raise RuntimeError(f"DOP853 failed on [{t_grid[k]}, {t_grid[k + 1]}]: {sol.message}")
        x = sol.y[:, -1]
        out[k + 1] = x
    return out


def multisine_reference(p: ArmParams, ts: float = 0.01, t_end: float = 10.0):
    """The reference open-loop run: hanging start, multisine sampled at t_k = k ts.

    Returns (t, tau, x) with tau of shape (N + 1, 2) (last row unused) and x (N + 1, 4).
    """
    n = int(round(t_end / ts))
    t = np.arange(n + 1) * ts
    tau = np.array([multisine_torque(p, tk) for tk in t])
    return t, tau, simulate_zoh(p, HANGING, t, tau)


def _compare(path: str) -> int:
    data = np.genfromtxt(path, delimiter=",", names=True)
    t = data["t"]
    ts = float(t[1] - t[0])
    p = ArmParams()
    t_ref, tau, x = multisine_reference(p, ts=ts, t_end=float(t[-1]))
    if len(t_ref) != len(t) or np.max(np.abs(t_ref - t)) > 1e-9:
        print("time grids differ", file=sys.stderr)
        return 2
    tau_err = max(np.max(np.abs(data["tau1"] - tau[:, 0])), np.max(np.abs(data["tau2"] - tau[:, 1])))
    dq_err = max(np.max(np.abs(data[name] - x[:, i])) for i, name in enumerate(["q1", "q2"]))
    dv_err = max(np.max(np.abs(data[name] - x[:, i + 2])) for i, name in enumerate(["dq1", "dq2"]))
    print(f"samples {len(t)}, ts {ts}, t_end {t[-1]}")
    print(f"max |tau_rust - tau_py| = {tau_err:.3e} N.m")
    print(f"max |q_rust - q_py|     = {dq_err:.3e} rad")
    print(f"max |dq_rust - dq_py|   = {dv_err:.3e} rad/s")
    return 0 if dq_err < 1e-8 else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--compare", metavar="CSV", required=True, help="CSV with columns t,tau1,tau2,q1,q2,dq1,dq2")
    sys.exit(_compare(parser.parse_args().compare))
