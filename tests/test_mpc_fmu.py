"""The MPC FMU under fmpy: validation, model loading errors, timing (ZOH between
samples), offset-free tracking on a linear plant with mismatch, bounds on every step,
FMU state, bad measurements."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmi_harness import FMICallException, Slave, unpacked

TS = 0.05
HALF_PI = math.pi / 2


def default_model(mpc_fmu):
    _, unzipdir = unpacked(mpc_fmu)
    with open(f"{unzipdir}/resources/model.json") as f:
        return json.load(f)


def write_model(tmp_path, model, name="model.json"):
    path = tmp_path / name
    path.write_text(json.dumps(model))
    return str(path)


def start(mpc_fmu, model_path=None, **params):
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setupExperiment(startTime=0.0)
    if model_path is not None:
        slave.raw.setString([slave.vr["model_path"]], [model_path])
    ints = {k: params.pop(k) for k in ("Np", "Nu") if k in params}
    if ints:
        slave.raw.setInteger([slave.vr[k] for k in ints], list(ints.values()))
    if params:
        slave.set(**params)
    slave.raw.enterInitializationMode()
    slave.raw.exitInitializationMode()
    return slave


def run_linear_loop(slave, model, steps, ref, plant_b_scale=1.0, input_disturbance=(0.0, 0.0)):
    """Closed loop on the linear model (optionally with gain error and a constant input
    disturbance), MPC sampled every TS; returns outputs and inputs per sample."""
    A, B, C = (np.array(model[k]) for k in ("a", "b", "c"))
    u0, y0 = np.array(model["u0"]), np.array(model["y0"])
    Bp = B * plant_b_scale
    x = np.zeros(A.shape[0])
    ys, us = [], []
    slave.set(q1_ref=ref[0], q2_ref=ref[1])
    for k in range(steps):
        y = C @ x + y0
        slave.set(q1_meas=y[0], q2_meas=y[1])
        u = np.array(slave.get("tau1", "tau2"))
        ys.append(y)
        us.append(u)
        x = A @ x + Bp @ (u - u0 + np.array(input_disturbance))
        slave.raw.doStep(k * TS, TS)
    return np.array(ys), np.array(us)


def test_validate_fmu_reports_no_problems(mpc_fmu):
    assert validate_fmu(mpc_fmu) == []


def test_default_model_is_packaged_and_loads(mpc_fmu):
    model = default_model(mpc_fmu)
    assert model["ts"] == pytest.approx(TS)
    assert model["inputs"] == ["tau1", "tau2"] and model["outputs"] == ["q1", "q2"]
    slave = start(mpc_fmu)
    # Right after initialisation, at the first sample, the move depends on the inputs.
    tau = slave.get("tau1", "tau2")
    assert all(math.isfinite(t) for t in tau)
    assert slave.raw.getInteger([slave.vr["qp_status"]])[0] == 1  # solved
    slave.free()


def stable_model(mpc_fmu):
    """The packaged model with its poles pulled inside the unit circle. (An integrating
    plant cannot reject a constant input disturbance with MATLAB's default output
    disturbance model; that is a property of the estimator design, not a defect.)"""
    model = default_model(mpc_fmu)
    model["a"] = (0.995 * np.array(model["a"])).tolist()
    return model


def test_offset_free_tracking_with_gain_error_and_disturbance(mpc_fmu, tmp_path):
    model = stable_model(mpc_fmu)
    slave = start(mpc_fmu, model_path=write_model(tmp_path, model))
    ref = (model["y0"][0] + 0.2, model["y0"][1] - 0.3)
    # MATLAB's default estimator models an input disturbance as an output disturbance:
    # through the model's slow modes (poles near 0.995) it is removed with a time constant
    # of ~50 s (observed errors 1e-3 rad at 150 s, 5e-5 at 300 s, 8e-8 at 600 s); a larger
    # disturbance_noise_var removes it faster.
    ys, us = run_linear_loop(
        slave, model, 12000, ref, plant_b_scale=1.25, input_disturbance=(40.0, -15.0)
    )
    slave.free()
    assert np.max(np.abs(ys[-1] - np.array(ref))) < 1e-6
    assert np.max(np.abs(us[-1] - us[-2])) < 1e-3  # settled


def permuted(model):
    """The model with its signals listed in the other order (same system)."""
    m = json.loads(json.dumps(model))
    for key in ("b", "d"):
        m[key] = [row[::-1] for row in m[key]]
    for key in ("c",):
        m[key] = m[key][::-1]
    m["d"] = m["d"][::-1]
    for key in ("u0", "input_span", "inputs"):
        m[key] = m[key][::-1]
    for key in ("y0", "output_span", "outputs"):
        m[key] = m[key][::-1]
    m.pop("metrics", None)
    return m


def test_a_model_path_model_is_read_by_signal_name(mpc_fmu, tmp_path):
    """A model listing inputs [tau2, tau1] and outputs [q2, q1] is the same controller:
    the FMU matches signals by name, so the moves are those of the model in the FMU's
    order, to round-off. One whose names are other signals is refused, naming both."""
    model = stable_model(mpc_fmu)
    reordered = permuted(model)
    assert reordered["inputs"] == ["tau2", "tau1"] and reordered["outputs"] == ["q2", "q1"]
    ref = (model["y0"][0] + 0.05, model["y0"][1] - 0.05)
    moves = []
    for m, name in ((model, "a.json"), (reordered, "b.json")):
        slave = start(mpc_fmu, model_path=write_model(tmp_path, m, name))
        ys, us = run_linear_loop(slave, model, 60, ref)
        slave.free()
        moves.append(us)
    np.testing.assert_allclose(moves[1], moves[0], rtol=1e-9, atol=1e-9)
    assert np.ptp(moves[0][:, 0]) > 1.0  # the loop did move
    renamed = json.loads(json.dumps(model))
    renamed["inputs"] = ["force1", "force2"]
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["model_path"]], [write_model(tmp_path, renamed, "c.json")])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    log = slave.log_text()
    assert "lists inputs [\"force1\", \"force2\"]" in log and "this FMU's are [\"tau1\", \"tau2\"]" in log, log
    slave.free()


def test_torque_and_rate_bounds_hold_on_every_step(mpc_fmu):
    model = default_model(mpc_fmu)
    u0 = np.array(model["u0"])
    lo, hi = u0 - 60.0, u0 + 60.0
    slave = start(
        mpc_fmu,
        wdu1=1e-3,
        wdu2=1e-3,
        tau1_min=lo[0],
        tau1_max=hi[0],
        tau2_min=lo[1],
        tau2_max=hi[1],
        dtau1_max=15.0,
        dtau2_max=15.0,
    )
    ref = (model["y0"][0] + 0.5, model["y0"][1] - 0.5)
    _, us = run_linear_loop(slave, model, 200, ref)
    slave.free()
    eps = 1e-9
    assert np.all(us >= lo - eps) and np.all(us <= hi + eps)
    du = np.diff(np.vstack([u0, us]), axis=0)
    assert np.all(np.abs(du) <= 15.0 + eps)
    # The bounds were active (otherwise the test proves nothing).
    assert np.max(np.abs(du)) > 15.0 - 1e-6 or np.max(np.abs(us - u0)) > 60.0 - 1e-6


def test_moves_are_held_between_samples(mpc_fmu):
    model = default_model(mpc_fmu)
    slave = start(mpc_fmu)
    y0 = model["y0"]
    slave.set(q1_meas=y0[0] + 0.1, q2_meas=y0[1])
    first = slave.get("tau1", "tau2")
    h = TS / 5
    for k in range(5):  # five sub-steps inside one sample: the move is held
        slave.raw.doStep(k * h, h)
        slave.set(q1_meas=y0[0] + 0.1 + 0.01 * k)
        if k < 4:
            assert slave.get("tau1", "tau2") == first
    # At the next sample instant the inputs act again.
    assert slave.get("tau1", "tau2") != first
    slave.free()


def _measure(slave, k):
    """A measurement that changes every sample (deterministic)."""
    slave.set(q1_meas=-HALF_PI + 0.02 * math.sin(0.7 * k), q2_meas=HALF_PI - 0.3 * math.exp(-0.1 * k))


def test_a_sample_inside_a_step_runs_on_the_inputs_held_over_it(mpc_fmu):
    """Step 0.04 -> 0.06 crosses the sample at 0.05: the move computed there from the
    inputs held over the step is the output at 0.06, bit for bit what an instance
    stepping to 0.05 and reading there with the same inputs gets."""
    crossing, aligned = start(mpc_fmu), start(mpc_fmu)
    for slave in (crossing, aligned):
        _measure(slave, 0)
        slave.get("tau1", "tau2")
        slave.raw.doStep(0.0, 0.04)
        _measure(slave, 1)  # held over [0.04, 0.06]
    crossing.raw.doStep(0.04, 0.02)
    aligned.raw.doStep(0.04, 0.01)
    expected = aligned.get("tau1", "tau2")
    aligned.raw.doStep(0.05, 0.01)
    assert crossing.get("tau1", "tau2") == expected == aligned.get("tau1", "tau2")
    # Both continue identically from t = 0.06 on.
    t = 0.06
    for k in range(2, 12):
        for slave in (crossing, aligned):
            _measure(slave, k)
        a, b = crossing.get("tau1", "tau2"), aligned.get("tau1", "tau2")
        assert a == b, (k, a, b)
        for slave in (crossing, aligned):
            slave.raw.doStep(t, 0.02)
        t += 0.02
    crossing.free()
    aligned.free()


@pytest.mark.parametrize("step", [0.02, 0.03, 0.07, 0.1, 0.25, 1.0])
def test_every_positive_step_is_accepted(mpc_fmu, step):
    slave = start(mpc_fmu)
    t = 0.0
    for k in range(40):
        _measure(slave, k)
        tau = slave.get("tau1", "tau2")
        assert all(math.isfinite(v) and abs(v) <= 4000.0 for v in tau), (k, tau)
        slave.raw.doStep(t, step)
        t += step
    assert "error" not in slave.log_text().lower(), slave.log_text()
    slave.free()


def test_outputs_do_not_depend_on_whether_an_input_was_set(mpc_fmu):
    """Three instances get the same input values: one sets every input every step, one
    only those that changed, one sets nothing when the values repeat and reads before
    setting. The measurements repeat for runs of samples, so the three call patterns
    differ; the outputs must be bit-identical."""
    every, changed, lazy = start(mpc_fmu), start(mpc_fmu), start(mpc_fmu)
    names = ["q1_meas", "q2_meas", "q1_ref", "q2_ref"]
    last = {}
    for k in range(60):
        held = k // 4  # each value is held for 4 samples
        values = dict(zip(names, [-HALF_PI + 0.03 * math.sin(held), HALF_PI - 0.2 / (1 + held),
                                  -HALF_PI, HALF_PI if held < 8 else HALF_PI - 0.1]))
        lazy_before = lazy.get("tau1", "tau2")
        every.set(**values)
        changed.set(**{n: v for n, v in values.items() if last.get(n) != v} or {})
        if values != last:
            lazy.set(**values)
        elif k > 0:
            # Nothing was set: what was read before is what the inputs give now.
            assert lazy.get("tau1", "tau2") == lazy_before
        last = dict(values)
        outs = [s.get("tau1", "tau2", "slack") for s in (every, changed, lazy)]
        assert outs[0] == outs[1] == outs[2], (k, outs)
        # Setting the same values again changes nothing.
        every.set(**values)
        assert every.get("tau1", "tau2", "slack") == outs[0]
        for s in (every, changed, lazy):
            s.raw.doStep(k * TS, TS)
    for s in (every, changed, lazy):
        s.free()


def test_an_instance_never_set_equals_one_set_to_its_start_values(mpc_fmu):
    never, always = start(mpc_fmu), start(mpc_fmu)
    starts = dict(q1_meas=-HALF_PI, q2_meas=HALF_PI - 0.3, q1_ref=-HALF_PI, q2_ref=HALF_PI)
    for k in range(40):
        always.set(**starts)
        assert never.get("tau1", "tau2") == always.get("tau1", "tau2"), k
        never.raw.doStep(k * TS, TS)
        always.raw.doStep(k * TS, TS)
    never.free()
    always.free()


def test_fmpy_simulate_at_an_output_interval_that_crosses_samples(mpc_fmu, tmp_path):
    """What `fmpy simulate twolink_mpc.fmu --output-interval 0.02` runs (and the FMU
    Compliance Checker's default step of 0.02 s)."""
    from fmpy import simulate_fmu

    result = simulate_fmu(mpc_fmu, output_interval=0.02)
    assert result["time"][-1] == pytest.approx(5.0)
    assert np.all(np.isfinite(result["tau1"])) and np.all(np.isfinite(result["tau2"]))
    # The command line, as a user types it.
    out = tmp_path / "mpc.csv"
    fmpy_cli = Path(sys.executable).parent / "fmpy"
    done = subprocess.run([str(fmpy_cli), "simulate", mpc_fmu, "--output-interval", "0.02",
                           "--output-file", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = out.read_text().splitlines()
    assert len(rows) == 1 + 251 and rows[-1].startswith("5.0,"), rows[-1]


def test_fmu_state_round_trip_continues_identically(mpc_fmu):
    model = default_model(mpc_fmu)
    slave = start(mpc_fmu, wdu1=1e-3, wdu2=1e-3)
    ref = (model["y0"][0] + 0.2, model["y0"][1] - 0.3)
    A, B, C = (np.array(model[k]) for k in ("a", "b", "c"))
    u0, y0 = np.array(model["u0"]), np.array(model["y0"])
    slave.set(q1_ref=ref[0], q2_ref=ref[1])
    x = np.zeros(4)

    def loop(x, k0, n):
        out = []
        for k in range(k0, k0 + n):
            y = C @ x + y0
            slave.set(q1_meas=y[0], q2_meas=y[1])
            u = np.array(slave.get("tau1", "tau2"))
            out.append(u)
            x = A @ x + B @ (u - u0)
            slave.raw.doStep(k * TS, TS)
        return x, out

    x, _ = loop(x, 0, 20)
    saved = slave.raw.getFMUstate()
    blob = slave.raw.serializeFMUstate(saved)
    _, first = loop(x.copy(), 20, 20)
    slave.raw.setFMUstate(saved)
    _, second = loop(x.copy(), 20, 20)
    restored = slave.raw.deSerializeFMUstate(blob)
    slave.raw.setFMUstate(restored)
    _, third = loop(x.copy(), 20, 20)
    np.testing.assert_allclose(second, first, rtol=0, atol=1e-9)
    np.testing.assert_allclose(third, first, rtol=0, atol=1e-9)
    slave.free()


def test_nan_measurement_is_refused(mpc_fmu):
    slave = start(mpc_fmu)
    with pytest.raises(FMICallException):
        slave.set(q1_meas=float("nan"))
    vr = slave.vr["q1_meas"]
    assert f"`q1_meas` (vr {vr}) was set to NaN; it must be a finite number" in slave.log_text(), slave.log_text()
    slave.free()


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda m: m.update(ts=0.1), "differs from the model's ts"),
        (lambda m: m["a"][0].append(1.0), "`a`"),
        (lambda m: m["b"][1].__setitem__(0, None), "not valid model JSON"),
        (lambda m: m.update(y0=[0.0, 0.0, 0.0], outputs=["a", "b", "c"]), "`c`"),
        (lambda m: m.pop("c"), "not valid model JSON"),
    ],
)
def test_bad_model_files_fail_initialisation_with_a_reason(mpc_fmu, tmp_path, mutate, words):
    model = default_model(mpc_fmu)
    mutate(model)
    path = write_model(tmp_path, model)
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["model_path"]], [path])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    assert words in slave.log_text(), slave.log_text()
    slave.free()


def test_missing_model_file_is_named(mpc_fmu, tmp_path):
    slave = Slave(mpc_fmu, "mpc")
    missing = str(tmp_path / "nowhere.json")
    slave.raw.setString([slave.vr["model_path"]], [missing])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    assert "nowhere.json" in slave.log_text() and "cannot read" in slave.log_text()
    slave.free()


def test_bad_model_reason_is_logged(mpc_fmu, tmp_path):
    """JSON has no infinity: an a[1][1] of 1e999 is refused by the parser, and the log says
    where (file, line, column of the number), not merely that the model is bad."""
    model = default_model(mpc_fmu)
    model["a"][1][1] = float("inf")
    path = tmp_path / "inf.json"
    text = json.dumps(model).replace("Infinity", "1e999")
    path.write_text(text)
    column = text.index("1e999") + len("1e999")  # serde_json points at the number's end
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["model_path"]], [str(path)])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    expected = f"model file {path} is not valid model JSON: number out of range at line 1 column {column}"
    assert expected in slave.log_text(), slave.log_text()
    slave.free()
