"""`twolink experiment` on any Co-Simulation FMU: our plant (against the arm-specific
stabilised experiment of `twolink simulate`), a PythonFMU thermal process we did not
shape (against its exact solution, then through `twolink identify`), and the errors a
user meets (unknown names, non-Real variables, a plant that fails, with its log)."""

import json
import math
import os
import subprocess

import numpy as np
import pytest

import reference_arm as ref
from pythonfmu_plants import LIBPYTHON, build

Q_SET = (-math.pi / 2, math.pi / 2)


def twolink(twolink_bin, *args, preload_python=False):
    """`twolink ARGS`; with `preload_python`, by the manual recipe for a PythonFMU plant
    (the interpreter's library preloaded; twolink then supplies its module path), which
    still works beside twolink's own loading of Python (tests/test_any_plant.py)."""
    env = dict(os.environ)
    if preload_python:
        env["LD_PRELOAD"] = str(LIBPYTHON)
    return subprocess.run([twolink_bin, *map(str, args)], capture_output=True, text=True, env=env)


def read_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


@pytest.fixture(scope="module")
def thermal_fmu(tmp_path_factory):
    """Build tests/fmus/thermal_process.py with `pythonfmu build` (offline)."""
    if not LIBPYTHON.is_file():
        pytest.skip(f"the interpreter has no shared libpython ({LIBPYTHON}) for a non-Python host")
    return build("thermal_process", tmp_path_factory.mktemp("pythonfmu"))


def test_plant_experiment_equals_the_arm_specific_stabilised_run(twolink_bin, plant_fmu, tmp_path):
    """The PD-stabilised PRBS experiment of `twolink simulate` (plant alone, the pipeline's
    law tau = G(q*) + e + Kp (q* - q) - Kd dq) written as a generic output feedback over
    q1, q2, dq1, dq2 with a full 2 x 4 gain: the same trajectory."""
    kp, kd = (1000.0, 500.0), (400.0, 200.0)
    common = ["--step", "0.05", "--seed", "7", "--excitation", "prbs", "--amplitude", "40,10"]
    arm = tmp_path / "arm.csv"
    r = twolink(twolink_bin, "simulate", "--plant", plant_fmu, "--steps", "200", "--out", arm,
                "--stabilize", f"{kp[0]},{kp[1]},{kd[0]},{kd[1]}", *common)
    assert r.returncode == 0, r.stderr
    g = ref.gravity(ref.ArmParams(), np.array(Q_SET))
    generic = tmp_path / "generic.csv"
    gain = [kp[0], 0, kd[0], 0, 0, kp[1], 0, kd[1]]
    r = twolink(twolink_bin, "experiment", "--fmu", plant_fmu, "--inputs", "tau1,tau2",
                "--outputs", "q1,q2,dq1,dq2", "--input-op", f"{float(g[0])!r},{float(g[1])!r}",
                "--output-op", f"{Q_SET[0]!r},{Q_SET[1]!r},0,0", "--feedback-gain", ",".join(map(str, gain)),
                "--set", f"q1_0={Q_SET[0]!r}", "--set", f"q2_0={Q_SET[1]!r}", "--duration", "10",
                "--out", generic, *common)
    assert r.returncode == 0, r.stderr
    a, b = read_csv(arm), read_csv(generic)
    assert list(b.dtype.names) == ["time", "tau1", "tau2", "q1", "q2", "dq1", "dq2"]
    assert len(a) == len(b) == 201
    np.testing.assert_array_equal(a["time"], b["time"])
    for c in ("q1", "q2", "dq1", "dq2"):
        np.testing.assert_allclose(b[c], a[c], rtol=0, atol=1e-9, err_msg=c)
    for c in ("tau1", "tau2"):
        np.testing.assert_allclose(b[c], a[c], rtol=0, atol=1e-6, err_msg=c)
    # The experiment is not trivial: the excitation moves the arm.
    assert np.ptp(b["q2"]) > 1e-3


def test_foreign_thermal_process_experiment_is_exact_and_identifiable(twolink_bin, thermal_fmu, tmp_path):
    h, tau_s, gain, ambient, u_op = 1.0, 30.0, 0.5, 20.0, 20.0
    data = tmp_path / "thermal.csv"
    r = twolink(twolink_bin, "experiment", "--fmu", thermal_fmu, "--inputs", "heater",
                "--outputs", "temperature", "--excitation", "prbs", "--clock", "20", "--amplitude", "10",
                "--input-op", u_op, "--set", f"initial_temperature={ambient + gain * u_op}",
                "--step", h, "--duration", "600", "--seed", "3", "--out", data, preload_python=True)
    assert r.returncode == 0, r.stderr
    d = read_csv(data)
    u, y = d["heater"], d["temperature"]
    assert len(d) == 601 and set(np.round(u, 9)) == {u_op - 10, u_op + 10}
    # The exact zero-order-hold solution of the process, step by step.
    a = math.exp(-h / tau_s)
    steady = ambient + gain * u[:-1]
    np.testing.assert_allclose(y[1:], steady + (y[:-1] - steady) * a, rtol=0, atol=1e-12)
    # And the tool chain goes on: identify a first-order model from the CSV.
    model = tmp_path / "thermal.json"
    r = twolink(twolink_bin, "identify", "--data", data, "--inputs", "heater", "--outputs", "temperature",
                "--order", "1", "--horizon", "10", "--out", model)
    assert r.returncode == 0, r.stderr
    m = json.loads(model.read_text())
    assert m["inputs"] == ["heater"] and m["outputs"] == ["temperature"] and m["ts"] == h
    pole = m["a"][0][0]
    dc_gain = m["c"][0][0] * m["b"][0][0] / (1 - pole)
    assert abs(pole - a) < 1e-3, pole
    assert abs(dc_gain - gain) < 0.02 * gain, dc_gain


@pytest.mark.parametrize("inputs, outputs, words", [
    ("heatr", "temperature", "has no variable `heatr`; its Real inputs are: heater"),
    ("mode", "temperature", "`mode` is of type Integer; experiments drive and record Real variables only"),
    ("heater", "gain", "`gain` has causality parameter, not output (Real outputs: temperature)"),
    ("temperature", "temperature", "`temperature` has causality output, not input"),
])
def test_bad_names_are_refused_before_anything_runs(twolink_bin, thermal_fmu, tmp_path, inputs, outputs, words):
    out = tmp_path / "x.csv"
    r = twolink(twolink_bin, "experiment", "--fmu", thermal_fmu, "--inputs", inputs, "--outputs", outputs,
                "--amplitude", "1", "--step", "1", "--duration", "10", "--out", out, preload_python=True)
    assert r.returncode != 0
    assert words in r.stderr, r.stderr
    assert not out.exists()


def test_a_failing_plant_stops_the_experiment_with_its_log(twolink_bin, thermal_fmu, tmp_path):
    out = tmp_path / "x.csv"
    r = twolink(twolink_bin, "experiment", "--fmu", thermal_fmu, "--inputs", "heater", "--outputs", "temperature",
                "--amplitude", "1", "--step", "1", "--duration", "100", "--set", "fail_after=50", "--out", out,
                preload_python=True)
    assert r.returncode != 0
    assert "fmi2DoStep of plant from t = 50" in r.stderr and "returned fmi2Discard" in r.stderr, r.stderr
    assert "heater element burnt out at t = 50.0" in r.stderr, r.stderr
    assert not out.exists()


def test_a_failing_plant_stops_the_closed_loop_with_its_log(twolink_bin, thermal_fmu, tmp_path):
    """In `twolink simulate` too: the plant's own reason is in the error."""
    model = {"ts": 1.0, "a": [[math.exp(-1 / 30)]], "b": [[1.0]], "c": [[0.5 * (1 - math.exp(-1 / 30))]],
             "d": [[0.0]], "u0": [20.0], "y0": [30.0], "inputs": ["heater"], "outputs": ["temperature"]}
    (tmp_path / "m.json").write_text(json.dumps(model))
    mpc = tmp_path / "mpc.fmu"
    r = twolink(twolink_bin, "package", "--mpc-model", tmp_path / "m.json", "--out-fmu", mpc)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "loop.csv"
    r = twolink(twolink_bin, "simulate", "--plant", thermal_fmu, "--mpc", mpc, "--step", "1", "--steps", "20",
                "--set", "plant.fail_after=10", "--out", out, preload_python=True)
    assert r.returncode != 0
    assert "fmi2DoStep of plant from t = 10" in r.stderr and "heater element burnt out at t = 10.0" in r.stderr, r.stderr
    assert not out.exists()


def test_our_plant_refuses_a_bad_parameter_with_its_message(twolink_bin, plant_fmu, tmp_path):
    r = twolink(twolink_bin, "experiment", "--fmu", plant_fmu, "--inputs", "tau1", "--outputs", "q1",
                "--amplitude", "1", "--set", "m1=-5", "--out", tmp_path / "x.csv")
    assert r.returncode != 0
    assert "fmi2ExitInitializationMode" in r.stderr and "m1" in r.stderr, r.stderr
