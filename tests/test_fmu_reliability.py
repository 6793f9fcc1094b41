"""Stiff damping against an independent stiff reference: the plant FMU with
b1 = 1e6 N·m·s/rad (plain RK4 at the default max_substep blows up to q1 = 119 rad with
every step fmi2OK) must agree with scipy's implicit Radau integrator."""

import math

import numpy as np
from scipy.integrate import solve_ivp

import reference_arm as ref
from fmi_harness import Slave

STATE = ["q1", "q2", "dq1", "dq2"]


def test_stiff_damping_matches_a_radau_reference(plant_fmu):
    b1, b2 = 1e6, 100.0
    x0 = np.array([-math.pi / 2, math.pi / 2 - 0.3, 0.0, 0.0])  # the FMU's default pose
    h, n = 0.01, 100
    slave = Slave(plant_fmu)
    slave.initialize(b1=b1)
    got = [slave.get(*STATE)]
    for k in range(n):
        slave.raw.doStep(k * h, h)
        got.append(slave.get(*STATE))
    slave.free()
    got = np.array(got)

    p = ref.ArmParams(b1=b1, b2=b2)
    rhs = lambda _t, s: np.concatenate([s[2:], ref.acceleration(p, s[:2], s[2:], np.zeros(2))])
    t = np.arange(n + 1) * h
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="Radau", t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success, sol.message
    expected = sol.y.T
    error = np.max(np.abs(got[:, :2] - expected[:, :2]))
    print(f"max |q - q_Radau| = {error:.2e} rad")
    assert error < 1e-9, error
    # Physically: joint 1 is locked by its damping while link 2 falls.
    assert np.max(np.abs(got[:, 0] - x0[0])) < 1e-3
    assert got[-1, 1] < x0[1] - 0.2, got[-1, 1]
