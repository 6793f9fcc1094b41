"""The two FMUs at their defaults are a working pair, under every master a user may pick.

Connect tau1,tau2 -> tau1,tau2 and q1,q2 -> q1_meas,q2_meas, change no parameter: the
plant starts at rest 0.3 rad below the MPC's default set-point q* = (-pi/2, pi/2) on
joint 2 (its default pose), and the MPC (its packaged model, MATLAB's default weights
on scaled variables) must bring it to q* and hold it within 1e-3 rad from 15 s on, with
the torques inside the default bounds (+-4000 N.m), at h = Ts under
fmu-manipulation-toolbox's container (parallel and sequential), Ecos, fmpy's SSP runner
and plain fmpy loops, and at other step sizes. (PyFMI, the other master tried, does not
install here: PyPI has only a source release that needs the FMI Library.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

import ecos_master
import masters
import ssp_master
from fmi_harness import capture_all

Q_STAR = np.array([-math.pi / 2, math.pi / 2])
TS = 0.05
STOP = 20.0
HOLD_FROM = 15.0
HOLD_TOL = 1e-3
TAU_BOUND = 4000.0  # the MPC's default torque bounds


def check_holds_q_star(rows: np.ndarray, master: str, step: float = TS, first_row_t0=True):
    """rows: (t, q1, q2, tau1, tau2) at every communication point from 0 (or, for a
    master that records no t0 row, from `step`) to STOP."""
    t, q, tau = rows[:, 0], rows[:, 1:3], rows[:, 3:5]
    assert np.all(np.isfinite(rows)), master
    assert len(t) == int(round(STOP / step)) + int(first_row_t0), (master, len(t))
    if first_row_t0:
        # A real set-point task: the default start is 0.3 rad from q* on joint 2.
        assert np.abs(q[0] - Q_STAR) == pytest.approx([0.0, 0.3], abs=1e-12), master
    err = np.max(np.abs(q - Q_STAR), axis=1)
    late = t >= HOLD_FROM - 1e-9
    assert np.max(err[late]) < HOLD_TOL, f"{master}: max error after {HOLD_FROM} s {np.max(err[late]):.3g} rad"
    assert np.max(np.abs(tau)) <= TAU_BOUND + 1e-9, f"{master}: |tau| {np.max(np.abs(tau))}"
    # At rest at q* the torques are the holding torque g*m2*lc2 at both joints.
    assert np.max(np.abs(tau[-1] - 9.81 * 150 * 0.8)) < 1.0, (master, tau[-1])
    return err


@pytest.mark.parametrize("order", ["feedthrough", "jacobi"])
def test_plain_fmpy_loop_at_defaults_holds_q_star(plant_fmu, mpc_fmu, order):
    rows = masters.plain_loop(plant_fmu, mpc_fmu, TS, STOP, order)
    err = check_holds_q_star(rows, f"fmpy loop ({order})")
    # Settles in seconds (observed: within 1e-3 rad from 4.8 s on).
    assert np.max(err[rows[:, 0] >= 8.0 - 1e-9]) < HOLD_TOL


@pytest.mark.parametrize("step", [0.01, 0.02, 0.025, 0.07, 0.1])
@pytest.mark.parametrize("order", ["feedthrough", "jacobi"])
def test_plain_fmpy_loop_at_defaults_holds_q_star_at_other_steps(plant_fmu, mpc_fmu, order, step):
    """Steps that divide Ts, cross sample instants (0.02, 0.07) or span two samples (0.1)."""
    rows = masters.plain_loop(plant_fmu, mpc_fmu, step, STOP, order)
    check_holds_q_star(rows, f"fmpy loop ({order}, h = {step})", step)


@masters.needs_container_runtime
@pytest.mark.parametrize("sequential", [False, True], ids=["parallel", "sequential"])
def test_container_at_defaults_holds_q_star(plant_fmu, mpc_fmu, tmp_path, sequential):
    container = masters.build_container(tmp_path, plant_fmu, mpc_fmu, "pair.fmu", sequential, TS)
    with capture_all() as messages:
        result = simulate_fmu(str(container), stop_time=STOP, step_size=TS, output_interval=TS,
                              output=list(masters.CONTAINER_OUTPUTS))
        log = list(messages)
    errors = [m for s, _, m in log if s >= 3 and m not in masters.CONTAINER_RUNTIME_NOISE]
    assert errors == [], errors
    rows = np.column_stack([result[n] for n in ["time", *masters.CONTAINER_OUTPUTS]])
    check_holds_q_star(rows, "container " + ("sequential" if sequential else "parallel"))


def test_ecos_at_defaults_holds_q_star(plant_fmu, mpc_fmu):
    got = ecos_master.run_closed_loop(plant_fmu, mpc_fmu, TS, STOP, {}, {})
    rows = np.column_stack([got[n] for n in ["time", "q1", "q2", "tau1", "tau2"]])
    check_holds_q_star(rows, "Ecos")


@pytest.mark.parametrize("step", [0.02, 0.1])
def test_ecos_at_defaults_other_steps(plant_fmu, mpc_fmu, step):
    got = ecos_master.run_closed_loop(plant_fmu, mpc_fmu, step, STOP, {}, {})
    rows = np.column_stack([got[n] for n in ["time", "q1", "q2", "tau1", "tau2"]])
    check_holds_q_star(rows, f"Ecos h = {step}", step)


@pytest.mark.parametrize("step", [TS, 0.1])
def test_fmpy_ssp_runner_at_defaults_holds_q_star(plant_fmu, mpc_fmu, tmp_path, step):
    """An SSP 1.0 archive of the pair with no parameter bindings, run by fmpy's SSP
    runner (Jacobi; its connectors start at 0, so the first move is computed from
    q_meas = (0, 0) and saturates at the torque bound: a harder start than the others)."""
    rows = ssp_master.run_closed_loop(plant_fmu, mpc_fmu, step, STOP, tmp_path)
    check_holds_q_star(rows, f"fmpy SSP runner h = {step}", step, first_row_t0=False)


def test_masters_that_skip_unchanged_inputs_get_the_same_loop(plant_fmu, mpc_fmu):
    """Outputs are functions of the inputs' values, not of which were set: a master that
    sets only changed inputs runs bit for bit the same loop."""
    for order in ("feedthrough", "jacobi"):
        every = masters.plain_loop(plant_fmu, mpc_fmu, TS, 5.0, order)
        changed = masters.plain_loop(plant_fmu, mpc_fmu, TS, 5.0, order, skip_unchanged=True)
        assert np.array_equal(every, changed), order
