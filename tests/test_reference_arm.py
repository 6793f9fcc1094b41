"""Checks of the Python reference arm itself (tests/reference_arm.py).

The reference derives M, c and G from centre-of-mass Jacobians and Christoffel
symbols; here it is checked against the closed forms printed in docs/paper.md (a second,
separate derivation), against conservation laws, and against the linearised modes
documented in data/README.md. Tolerances are stated per assertion.
"""

import math

import numpy as np
import pytest

import reference_arm as ra

# Non-default parameters with all terms distinct, so that no Table 1 coincidence hides
# a wrong term.
ODD = ra.ArmParams(m1=7.0, m2=3.0, l1=1.3, lc1=0.4, lc2=0.55, I1=0.7, I2=0.2, g=9.7, b1=1.5, b2=0.8, l2=0.9)


def closed_form(p, q, dq):
    """M, c, G exactly as printed in docs/paper.md (corrected paper eqs. 10-14)."""
    q1, q2 = q
    m11 = p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2 * math.cos(q2)) + p.I1 + p.I2
    m12 = p.m2 * (p.lc2**2 + p.l1 * p.lc2 * math.cos(q2)) + p.I2
    m22 = p.m2 * p.lc2**2 + p.I2
    h = p.m2 * p.l1 * p.lc2 * math.sin(q2)
    c = np.array([-h * (2 * dq[0] * dq[1] + dq[1] ** 2), h * dq[0] ** 2])
    g = np.array(
        [
            p.g * (p.m1 * p.lc1 + p.m2 * p.l1) * math.cos(q1) + p.g * p.m2 * p.lc2 * math.cos(q1 + q2),
            p.g * p.m2 * p.lc2 * math.cos(q1 + q2),
        ]
    )
    return np.array([[m11, m12], [m12, m22]]), c, g


@pytest.mark.parametrize("params", [ra.ArmParams(), ODD], ids=["table1", "odd"])
def test_jacobian_derivation_matches_closed_form(params):
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 2)
        dq = rng.uniform(-5.0, 5.0, 2)
        m, c, g = closed_form(params, q, dq)
        scale = 1.0 + np.abs(m).max()
        assert np.allclose(ra.mass_matrix(params, q), m, rtol=0, atol=1e-12 * scale)
        # c is quadratic in |dq| <= 5: scale its tolerance by 5**2.
        assert np.allclose(ra.coriolis(params, q, dq), c, rtol=0, atol=1e-12 * scale * 25)
        assert np.allclose(ra.gravity(params, q), g, rtol=0, atol=1e-12 * (1.0 + np.abs(g).max()))


def test_table1_closed_form_values():
    p = ra.ArmParams()
    # q2 = 0: m22 = 150*0.64 + 50 = 146, m12 = 146 + 120 = 266, m11 = 12.5 + 150 + 5 + 146 + 240.
    assert np.allclose(ra.mass_matrix(p, [0.3, 0.0]), [[553.5, 266.0], [266.0, 146.0]], rtol=0, atol=1e-12)
    # docs/paper.md: holding torque at (-pi/2, pi/2) is g*m2*lc2 = 1177.2 N.m at both joints.
    assert np.allclose(ra.holding_torque(p, [-math.pi / 2, math.pi / 2]), [1177.2, 1177.2], rtol=0, atol=1e-9)
    assert np.allclose(ra.gravity(p, ra.HANGING[:2]), 0.0, rtol=0, atol=1e-12)


def test_power_balance_with_damping():
    # dE/dt = q'^T (tau - b q') along the exact flow: ties c to M and G to P.
    p = ODD
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        dq = rng.uniform(-3.0, 3.0, 2)
        tau = rng.uniform(-10.0, 10.0, 2)
        ddq = ra.acceleration(p, q, dq, tau)
        e = 1e-6
        de = (
            ra.total_energy(p, np.concatenate([q + e * dq, dq + e * ddq]))
            - ra.total_energy(p, np.concatenate([q - e * dq, dq - e * ddq]))
        ) / (2 * e)
        power = dq @ (tau - np.array([p.b1, p.b2]) * dq)
        assert abs(de - power) < 1e-6 * (1.0 + abs(power))


def test_energy_is_conserved_without_torque_and_damping():
    # Released at rest from (-pi/4, pi/3): E0 ~ -909 J, ~2000 J exchanged with K.
    p = ra.ArmParams()
    x0 = np.array([-math.pi / 4, math.pi / 3, 0.0, 0.0])
    t = np.linspace(0.0, 10.0, 101)
    x = ra.simulate_zoh(p, x0, t, np.zeros((100, 2)))
    e = np.array([ra.total_energy(p, xi) for xi in x])
    k_max = max(ra.kinetic_energy(p, xi[:2], xi[2:]) for xi in x)
    assert k_max > 1000.0
    drift = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drift < 1e-9, drift


@pytest.mark.parametrize(
    "q_eq, t_end",
    [((-1.0, -0.3), 10.0), ((0.0, math.pi / 2), 1.0), ((-math.pi / 2, math.pi / 2), 1.0)],
    ids=["stable-pose-10s", "paper-linearisation-point-1s", "mpc-set-point-1s"],
)
def test_static_equilibrium_under_gravity_compensation(q_eq, t_end):
    p = ra.ArmParams()
    n = int(round(t_end / 0.1))
    t = np.linspace(0.0, t_end, n + 1)
    tau = np.tile(ra.holding_torque(p, q_eq), (n, 1))
    x = ra.simulate_zoh(p, [*q_eq, 0.0, 0.0], t, tau)
    assert np.max(np.abs(x[:, :2] - np.array(q_eq))) < 1e-12
    assert np.max(np.abs(x[:, 2:])) < 1e-12


def test_hanging_linearisation_has_documented_modes():
    # data/README.md: the true linearisation at (-pi/2, 0) has modes near 0.36 Hz
    # and 1.0 Hz. Undamped, omega^2 are the eigenvalues of -d(qdd)/dq at rest.
    p = ra.ArmParams()
    q0 = ra.HANGING[:2]
    e = 1e-6
    k = np.column_stack(
        [
            (ra.acceleration(p, q0 + e * d, [0, 0], [0, 0]) - ra.acceleration(p, q0 - e * d, [0, 0], [0, 0])) / (2 * e)
            for d in np.eye(2)
        ]
    )
    f = np.sort(np.sqrt(np.linalg.eigvals(-k).real)) / (2 * math.pi)
    assert abs(f[0] - 0.36) < 0.01, f
    assert abs(f[1] - 1.0) < 0.05, f


def test_zero_order_hold_grid_independence_and_shape_check():
    # A constant torque gives the same trajectory on any grid (DOP853 at 1e-12).
    p = ra.ArmParams(b1=5.0)
    x0 = [-1.2, 0.4, 0.0, 0.0]
    u = np.array([300.0, -150.0])
    one = ra.simulate_zoh(p, x0, [0.0, 1.0], u[None, :])
    many = ra.simulate_zoh(p, x0, np.linspace(0.0, 1.0, 41), np.tile(u, (41, 1)))
    assert np.max(np.abs(one[-1] - many[-1])) < 1e-9
    assert np.max(np.abs(one[-1][:2] - x0[:2])) > 0.1
    with pytest.raises(ValueError, match="shape"):
        ra.simulate_zoh(p, x0, [0.0, 0.5, 1.0], np.zeros((5, 2)))


def test_tip_position_simple_poses():
    p = ra.ArmParams(l1=1.0, l2=0.6, lc2=0.5)
    cases = {
        (0.0, 0.0): (1.6, 0.0),
        (math.pi / 2, 0.0): (0.0, 1.6),
        (-math.pi / 2, 0.0): (0.0, -1.6),
        (0.0, math.pi / 2): (1.0, 0.6),
        (math.pi / 2, math.pi / 2): (-0.6, 1.0),
        (0.0, math.pi): (0.4, 0.0),
    }
    for q, xy in cases.items():
        assert np.allclose(ra.tip_position(p, q), xy, rtol=0, atol=1e-15), q


def test_multisine_definition():
    p = ra.ArmParams()
    tau0 = ra.multisine_torque(p, 0.0)
    expect = [80 * math.sin(1.0) + 40 * math.sin(2.0), 100 * math.sin(0.5) + 50 * math.sin(1.5) + 20 * math.sin(2.5)]
    assert np.allclose(tau0, expect, rtol=0, atol=1e-9)
    amps = [sum(a for a, _, _ in joint) for joint in ra.MULTISINE]
    tau = np.array([ra.multisine_torque(p, t) for t in np.arange(0.0, 20.0, 1e-3)])
    assert np.all(np.abs(tau).max(axis=0) <= amps)
    assert np.allclose(tau.mean(axis=0), 0.0, atol=1e-9)
