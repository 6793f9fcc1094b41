"""Reference preview in the MPC FMU under fmpy: the reference table (`reference_file`)
with preview off equals the same references fed through the q*_ref inputs; with preview
the controller moves before a previewed step and not before without; the swing-up from
the hanging pose reaches q* and holds it within 1e-3 rad with the torque and rate bounds
held, in a plain fmpy loop; bad tables fail initialisation with the file named; an FMU
state taken mid-run continues identically."""

import math
import os
import subprocess

import numpy as np
import pytest

from cosim_loop import Unit
from fmi_harness import FMICallException, Slave

TS = 0.05
HALF_PI = math.pi / 2
BOUNDS = {"tau1_min": -3000.0, "tau1_max": 3000.0, "tau2_min": -3000.0, "tau2_max": 3000.0,
          "dtau1_max": 250.0, "dtau2_max": 250.0}
# The pipeline's tracking tuning (MpcSettings::tracking).
TRACKING = {"Nu": 40, "measurement_noise_var": 1e-4, "disturbance_noise_var": 100.0,
            "disturbance_model": "input"}


def write_reference(twolink_bin, tmp_path, task, seconds=25.0, *extra):
    path = tmp_path / f"{task}.csv"
    subprocess.run([twolink_bin, "reference", task, "--out", str(path), "--seconds", str(seconds), *extra],
                   check=True, capture_output=True)
    return str(path)


def closed_loop(plant_fmu, mpc_fmu, steps, plant_params, mpc_params, reference_inputs=None):
    """The textbook sampled-data loop at h = Ts (read q, set the MPC's inputs, read the
    torque, set it on the plant, step both). `reference_inputs(t)` gives the q*_ref
    inputs per point. Rows (t, q1, q2, tau1, tau2, q1_ref_active, q2_ref_active)."""
    plant, mpc = Unit(plant_fmu, "plant"), Unit(mpc_fmu, "mpc")
    for unit, params in ((plant, plant_params), (mpc, mpc_params)):
        unit.slave.setupExperiment(startTime=0.0)
        for k, v in params.items():
            unit.set_param(k, v if isinstance(v, str) else repr(v).lower() if isinstance(v, bool) else repr(v))
        unit.slave.enterInitializationMode()
    for unit in (plant, mpc):
        unit.slave.exitInitializationMode()
    get = lambda u, *n: u.slave.getReal([u.vr[x] for x in n])
    rows = []
    try:
        for k in range(steps + 1):
            t = k * TS
            q = get(plant, "q1", "q2")
            mpc.slave.setReal([mpc.vr["q1_meas"], mpc.vr["q2_meas"]], q)
            if reference_inputs is not None:
                mpc.slave.setReal([mpc.vr["q1_ref"], mpc.vr["q2_ref"]], list(reference_inputs(t)))
            tau = get(mpc, "tau1", "tau2")
            active = get(mpc, "q1_ref_active", "q2_ref_active")
            rows.append((t, *q, *tau, *active))
            if k == steps:
                break
            plant.slave.setReal([plant.vr["tau1"], plant.vr["tau2"]], tau)
            mpc.slave.doStep(t, TS)
            plant.slave.doStep(t, TS)
    finally:
        plant.free()
        mpc.free()
    return np.array(rows)


def test_a_table_without_preview_equals_the_same_references_as_inputs(plant_fmu, mpc_fmu, twolink_bin, tmp_path):
    table = write_reference(twolink_bin, tmp_path, "circle")
    rows = np.genfromtxt(table, delimiter=",", names=True)
    plant = {"q1_0": -HALF_PI, "q2_0": HALF_PI}
    by_table = closed_loop(plant_fmu, mpc_fmu, 200, plant, {**BOUNDS, "reference_file": table, "preview": False})
    by_inputs = closed_loop(plant_fmu, mpc_fmu, 200, plant, BOUNDS,
                            reference_inputs=lambda t: (np.interp(t, rows["time"], rows["q1_ref"]),
                                                        np.interp(t, rows["time"], rows["q2_ref"])))
    assert np.array_equal(by_table, by_inputs), np.abs(by_table - by_inputs).max()
    # The active reference is the table's row at each sample.
    np.testing.assert_array_equal(by_table[:, 5], rows["q1_ref"][:201])


def test_preview_moves_before_a_previewed_step_and_held_does_not(plant_fmu, mpc_fmu, tmp_path):
    """At rest at q* (the packaged model's operating point), a table stepping q2 by 0.05 rad
    at t = 2 s: with preview the torque changes from the sample at which the step enters
    the horizon (t = 2 − Np·Ts = −3 s: at once), without preview only from t = 2 s."""
    table = tmp_path / "step.csv"
    table.write_text("time,q1_ref,q2_ref\n0,%r,%r\n1.999,%r,%r\n2.0,%r,%r\n30,%r,%r\n"
                     % ((-HALF_PI, HALF_PI) * 2 + (-HALF_PI, HALF_PI + 0.05) * 2))
    plant = {"q1_0": -HALF_PI, "q2_0": HALF_PI}
    runs = {}
    for preview in (False, True):
        runs[preview] = closed_loop(plant_fmu, mpc_fmu, 60, plant,
                                    {**BOUNDS, "reference_file": str(table), "preview": preview,
                                     "start_at_rest": True, "tau1_start": 1177.2, "tau2_start": 1177.2})
    held, previewed = runs[False], runs[True]
    before = held[:, 0] < 2.0 - 1e-9
    # Held: before the step the loop only regulates around q* (tiny moves); it reacts at 2 s.
    drift = np.abs(held[before, 4] - held[0, 4]).max()
    jump_held = np.abs(held[~before, 4] - held[0, 4]).max()
    assert jump_held > 50 * max(drift, 1e-3), (drift, jump_held)
    # Preview: the joint-2 torque departs long before 2 s, and q2 is on its way by then.
    assert np.abs(previewed[before, 4] - previewed[0, 4]).max() > 10 * max(drift, 1e-3)
    assert previewed[before, 2][-1] - HALF_PI > 0.01 > held[before, 2][-1] - HALF_PI


def test_swing_up_from_hanging_reaches_and_holds_q_star_within_bounds(plant_fmu, mpc_fmu, twolink_bin, tmp_path):
    table = write_reference(twolink_bin, tmp_path, "swing-up", 25.0, "--duration", "5")
    plant = {"q1_0": -HALF_PI, "q2_0": 0.0}
    mpc = {**BOUNDS, **TRACKING, "reference_file": table, "preview": True,
           "start_at_rest": True, "tau1_start": 0.0, "tau2_start": 0.0}
    rows = closed_loop(plant_fmu, mpc_fmu, 300, plant, mpc)
    t, q, tau = rows[:, 0], rows[:, 1:3], rows[:, 3:5]
    last = t >= t[-1] - 2.0
    hold = np.abs(q[last] - np.array([-HALF_PI, HALF_PI])).max()
    assert hold < 1e-3, hold
    assert np.abs(tau).max() <= 3000.0 + 1e-9
    assert np.abs(np.diff(tau, axis=0)).max() <= 250.0 + 1e-9
    # And tracks the path on the way (not only at the end): within 0.2 rad throughout.
    assert np.abs(q - rows[:, 5:7]).max() < 0.2


def test_fmu_state_taken_mid_run_with_a_table_continues_identically(mpc_fmu, twolink_bin, tmp_path):
    table = write_reference(twolink_bin, tmp_path, "circle")
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.setString([slave.vr["reference_file"]], [table])
    slave.raw.enterInitializationMode()
    slave.raw.exitInitializationMode()

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            slave.set(q1_meas=-HALF_PI + 0.001 * math.sin(k), q2_meas=HALF_PI - 0.3 + 0.002 * k)
            out.append(slave.get("tau1", "tau2", "q1_ref_active", "q2_ref_active"))
            slave.raw.doStep(k * TS, TS)
        return out

    run(0, 15)
    saved = slave.raw.getFMUstate()
    blob = slave.raw.serializeFMUstate(saved)
    first = run(15, 15)
    slave.raw.setFMUstate(slave.raw.deSerializeFMUstate(blob))
    second = run(15, 15)
    assert first == second
    slave.free()


@pytest.mark.parametrize(
    "content, words",
    [
        (None, "cannot read"),
        ("time,q1,q2\n0,1,2\n", "no column `q1_ref`"),
        ("time,q1_ref,q2_ref\n0,1,2\n0,1,2\n", "increase strictly"),
        ("time,q1_ref,q2_ref\n0,1,x\n", "line 2, column `q2_ref`"),
        ("", "empty"),
        ("dir", "not a regular file"),
        ("fifo", "not a regular file"),
    ],
)
def test_bad_reference_tables_fail_initialisation_naming_the_file(mpc_fmu, tmp_path, content, words):
    path = tmp_path / "reference.csv"
    if content == "dir":
        path.mkdir()
    elif content == "fifo":
        os.mkfifo(path)
    elif content is not None:
        path.write_text(content)
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["reference_file"]], [str(path)])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    log = slave.log_text()
    assert "reference_file" in log and str(path) in log and words in log, log
    slave.free()


def test_bad_disturbance_model_is_refused(mpc_fmu):
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["disturbance_model"]], ["sideways"])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    assert "disturbance_model `sideways`" in slave.log_text()
    slave.free()
