"""The MPC FMU for any identified model: `twolink package --mpc-model`.

Packages a 1 × 1 model (a thermal process: input `heater`, output `temperature`), a
3-output × 2-input model and a random stable model of order 100 with 16 inputs and 16
outputs, and checks under fmpy: the archive validates, the variables follow the model's
signal names as the contract says, closed loops on known LTI plants (written here as
plain Python loops) track set-points with zero steady-state offset and hold `u_max`, the
large model instantiates and steps, a stale modelDescription.xml (GUID) is refused, bad
models and names are refused at packaging, and the arm's `twolink_mpc` is the same
function of its model and signal table (the committed modelDescription.xml).
"""

import json
import re
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from fmi_harness import FMICallException, Slave, capture_all

REPO = Path(__file__).resolve().parent.parent

# The 1 × 1 model: a first-order lag, static gain 0.5 / (1 − 0.9) = 5 K per unit.
THERMAL = {
    "ts": 1.0,
    "a": [[0.9]],
    "b": [[0.5]],
    "c": [[1.0]],
    "d": [[0.0]],
    "u0": [10.0],
    "y0": [20.0],
    "inputs": ["heater"],
    "outputs": ["temperature"],
}


def three_by_two():
    """A stable 4-state model with 3 outputs and 2 inputs (rank-2 gain)."""
    a = np.diag([0.8, 0.7, 0.9, 0.5])
    a[0, 1] = 0.1
    b = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.3], [0.2, 0.8]])
    c = np.array([[1.0, 0.0, 0.5, 0.0], [0.0, 1.0, 0.0, 0.4], [0.3, 0.2, 1.0, 1.0]])
    return {
        "ts": 0.1,
        "a": a.tolist(),
        "b": b.tolist(),
        "c": c.tolist(),
        "d": np.zeros((3, 2)).tolist(),
        "u0": [1.0, -2.0],
        "y0": [0.5, 1.5, -1.0],
        "inputs": ["pump_a", "pump_b"],
        "outputs": ["level_1", "level_2", "flow"],
        "input_span": [2.0, 2.0],
        "output_span": [1.0, 1.0, 1.0],
    }


def random_stable(n, nu, ny, seed):
    """A random stable model: A with spectral radius 0.9."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    a *= 0.9 / max(abs(np.linalg.eigvals(a)))
    return {
        "ts": 0.1,
        "a": a.tolist(),
        "b": rng.standard_normal((n, nu)).tolist(),
        "c": rng.standard_normal((ny, n)).tolist(),
        "d": np.zeros((ny, nu)).tolist(),
        "u0": np.zeros(nu).tolist(),
        "y0": np.zeros(ny).tolist(),
        "inputs": [f"u{j}" for j in range(1, nu + 1)],
        "outputs": [f"y{i}" for i in range(1, ny + 1)],
    }


def package(twolink_bin, model_path, out, *extra):
    return subprocess.run(
        [twolink_bin, "package", "--mpc-model", str(model_path),
         "--out-fmu", str(out), *extra],
        capture_output=True, text=True, timeout=120,
    )


@pytest.fixture(scope="module")
def generic(twolink_bin, tmp_path_factory):
    """name -> (model dict, packaged .fmu path)."""
    d = tmp_path_factory.mktemp("generic_mpc")
    models = {"thermal": THERMAL, "tank3x2": three_by_two(), "big": random_stable(100, 16, 16, 7)}
    out = {}
    for name, model in models.items():
        path = d / f"{name}.json"
        path.write_text(json.dumps(model))
        fmu = d / f"{name}.fmu"
        done = package(twolink_bin, path, fmu)
        assert done.returncode == 0, done.stderr
        out[name] = (model, str(fmu))
    return out


def contract_names(model):
    """The variable names the contract gives a model."""
    names = {"Np", "Nu", "Ts", "ecr_weight", "input_noise_var", "disturbance_noise_var",
             "measurement_noise_var", "reference_file", "preview", "disturbance_model",
             "start_at_rest", "model_path", "solve_time", "slack", "qp_status", "qp_iterations"}
    for i, y in enumerate(model["outputs"], 1):
        names |= {f"{y}_meas", f"{y}_ref", f"{y}_ref_active", f"{y}_min", f"{y}_max",
                  f"{y}_scale", f"wy{i}"}
    for j, u in enumerate(model["inputs"], 1):
        names |= {u, f"{u}_min", f"{u}_max", f"d{u}_max", f"{u}_scale", f"{u}_start",
                  f"wu{j}", f"wdu{j}"}
    return names


@pytest.mark.parametrize("name", ["thermal", "tank3x2"])
def test_the_variables_follow_the_model_and_validate(generic, name):
    model, fmu = generic[name]
    assert validate_fmu(fmu) == []
    md = read_model_description(fmu)
    assert md.coSimulation.modelIdentifier == f"mpc_{name}"
    v = {x.name: x for x in md.modelVariables}
    assert set(v) == contract_names(model)
    for i, y in enumerate(model["outputs"]):
        assert v[f"{y}_meas"].causality == v[f"{y}_ref"].causality == "input"
        assert float(v[f"{y}_meas"].start) == float(v[f"{y}_ref"].start) == model["y0"][i]
        assert v[f"{y}_ref_active"].causality == "output"
        assert float(v[f"{y}_min"].start) == -np.inf and float(v[f"{y}_max"].start) == np.inf
        assert float(v[f"wy{i + 1}"].start) == 1.0
    for j, u in enumerate(model["inputs"]):
        assert (v[u].causality, v[u].variability) == ("output", "discrete")
        assert float(v[f"d{u}_max"].start) == np.inf
        assert float(v[f"wu{j + 1}"].start) == 0.0 and float(v[f"wdu{j + 1}"].start) == 0.1
        assert float(v[f"{u}_start"].start) == model["u0"][j]
    assert float(v["Ts"].start) == model["ts"]
    # Every move depends directly on the measurements and references only.
    inputs = {x.name for x in md.modelVariables if x.causality == "input"}
    for out in md.outputs:
        assert {d.name for d in out.dependencies} == inputs


def start(fmu, **params):
    slave = Slave(fmu, "generic")
    slave.raw.setupExperiment(startTime=0.0)
    if params:
        slave.set(**params)
    slave.raw.enterInitializationMode()
    slave.raw.exitInitializationMode()
    return slave


def closed_loop(slave, model, refs, steps, b_scale=1.0, measure=None):
    """The model itself (B scaled by `b_scale`: a gain error) as the plant, deviation
    state from 0; the MPC sampled at every communication point. Returns y, u per step."""
    a, b, c = (np.array(model[k]) for k in ("a", "b", "c"))
    u0, y0, ts = np.array(model["u0"]), np.array(model["y0"]), model["ts"]
    x = np.zeros(a.shape[0])
    ys, us = [], []
    outputs, inputs = model["outputs"], model["inputs"]
    slave.set(**{f"{y}_ref": r for y, r in zip(outputs, refs)})
    for k in range(steps):
        y = c @ x + y0
        slave.set(**{f"{name}_meas": value for name, value in zip(outputs, y)})
        u = np.array(slave.get(*inputs))
        ys.append(y)
        us.append(u)
        x = a @ x + b_scale * b @ (u - u0)
        slave.raw.doStep(k * ts, ts)
    return np.array(ys), np.array(us)


def test_thermal_loop_is_offset_free_under_a_gain_error_and_holds_u_max(generic):
    model, fmu = generic["thermal"]
    # +5 K needs +1 unit of heat on the model, +1/1.3 on the plant (30 % more gain).
    slave = start(fmu, heater_max=11.5)
    y, u = closed_loop(slave, model, [25.0], 150, b_scale=1.3)
    assert abs(y[-1, 0] - 25.0) < 1e-6
    assert abs(u[-1, 0] - (10.0 + 1.0 / 1.3)) < 1e-6
    assert u.max() <= 11.5
    slave.free()
    # +20 K needs 14 units: the bound holds it at 11.5, i.e. 20 + 5·1.5 = 27.5 K.
    slave = start(fmu, heater_max=11.5)
    y, u = closed_loop(slave, model, [40.0], 250)
    assert u.max() <= 11.5 and abs(u[-1, 0] - 11.5) < 1e-12
    assert abs(y[-1, 0] - 27.5) < 1e-6
    slave.free()


def test_three_by_two_loop_tracks_a_reachable_set_point_and_holds_u_max(generic):
    model, fmu = generic["tank3x2"]
    a, b, c = (np.array(model[k]) for k in ("a", "b", "c"))
    gain = c @ np.linalg.solve(np.eye(4) - a, b)
    du = np.array([0.4, -0.3])
    refs = np.array(model["y0"]) + gain @ du  # three outputs, two inputs: a reachable point
    slave = start(fmu, pump_a_max=1.45)
    y, u = closed_loop(slave, model, refs, 400)
    assert np.max(np.abs(y[-1] - refs)) < 1e-6, y[-1] - refs
    assert np.max(np.abs(u[-1] - (np.array(model["u0"]) + du))) < 1e-5
    assert u[:, 0].max() <= 1.45
    # The move towards it runs into u_max (1.4 is the steady value, 1.45 the bound).
    assert u[:, 0].max() == 1.45
    slave.free()


def test_order_100_with_16_inputs_and_outputs_instantiates_and_steps(generic):
    model, fmu = generic["big"]
    md = read_model_description(fmu)
    assert len(md.modelVariables) == 16 + 16 * 7 + 16 * 8
    slave = Slave(fmu, "big")
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.setInteger([slave.vr["Np"], slave.vr["Nu"]], [20, 2])
    slave.raw.enterInitializationMode()
    slave.raw.exitInitializationMode()
    slave.set(y3_ref=1.0)
    u = slave.get(*model["inputs"])
    assert slave.raw.getInteger([slave.vr["qp_status"]])[0] == 1
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) > 0
    slave.raw.doStep(0.0, 0.1)
    slave.free()


def test_a_stale_model_description_is_refused_naming_both_guids(generic, tmp_path):
    model, fmu = generic["thermal"]
    md = read_model_description(fmu)
    unzipdir = extract(fmu, unzipdir=str(tmp_path / "unzipped"))
    # Another model in the resources: the table the binary builds is another one.
    changed = dict(model, y0=[21.0])
    (Path(unzipdir) / "resources" / "model.json").write_text(json.dumps(changed))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="stale")
    with capture_all() as log:
        with pytest.raises(Exception):
            slave.instantiate()
    text = "\n".join(m for _, _, m in log)
    assert "GUID mismatch" in text and md.guid in text, text
    # The binary's GUID with these resources is the one packaging gives that model.
    other = tmp_path / "changed.json"
    other.write_text(json.dumps(changed))
    repackaged = tmp_path / "changed.fmu"
    assert package(str(REPO / "target/release/twolink"), other, repackaged,
                   "--model-identifier", "mpc_thermal").returncode == 0
    assert read_model_description(str(repackaged)).guid in text


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda m: m.update(outputs=["temp\n1"]), "is not valid: it holds a control character"),
        (lambda m: m.update(inputs=["temperature_meas"]), "would be declared twice"),
        (lambda m: m.update(a=[[float("nan")]]), "not valid model JSON"),
        (lambda m: m.update(b=[[0.5, 1.0]]), "`b` has 1 rows × 2 columns, expected 1 × 1"),
    ],
)
def test_packaging_refuses_bad_models_and_names(twolink_bin, tmp_path, change, words):
    model = json.loads(json.dumps(THERMAL))
    change(model)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(model).replace("NaN", "1e999"))
    done = package(twolink_bin, path, tmp_path / "bad.fmu")
    assert done.returncode != 0
    assert words in done.stderr, done.stderr
    assert not (tmp_path / "bad.fmu").exists()


@pytest.mark.parametrize(
    "model, words",
    [
        # An unstable mode (1.2) the output does not see: no estimator converges.
        ({"ts": 1.0, "a": [[1.2, 0.0], [0.0, 0.5]], "b": [[1.0], [1.0]], "c": [[0.0, 1.0]],
          "d": [[0.0]], "u0": [0.0], "y0": [0.0], "inputs": ["u"], "outputs": ["y"]},
         "not detectable"),
        # The second input reaches no state (B's column is round-off).
        ({"ts": 1.0, "a": [[0.5]], "b": [[1.0, 1e-15]], "c": [[1.0]], "d": [[0.0, 0.0]],
          "u0": [0.0, 0.0], "y0": [0.0], "inputs": ["u", "v"], "outputs": ["y"]},
         "input `v` has no measurable effect on the outputs"),
    ],
)
def test_packaging_refuses_a_model_no_mpc_can_be_designed_for(twolink_bin, tmp_path, model, words):
    """The packager designs the controller (initialises the FMU at its defaults) before
    it writes the archive: such a model is refused with the reason, nothing is left."""
    path = tmp_path / "m.json"
    path.write_text(json.dumps(model))
    done = package(twolink_bin, path, tmp_path / "m.fmu")
    assert done.returncode != 0
    assert words in done.stderr, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]


def test_packaging_refuses_a_model_beyond_the_limits(twolink_bin, tmp_path):
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(random_stable(2, 33, 1, 1)))
    done = package(twolink_bin, path, tmp_path / "huge.fmu")
    assert done.returncode != 0 and "at most 200 states" in done.stderr, done.stderr


def test_the_arm_mpc_is_the_same_function_of_its_model_and_signal_table(twolink_bin, tmp_path):
    out = tmp_path / "arm.fmu"
    resources = REPO / "fmu" / "mpc" / "resources"
    done = package(twolink_bin, resources / "model.json", out, "--signals",
                   str(resources / "interface.json"))
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(out) as z:
        xml = z.read("modelDescription.xml").decode()
    # The committed copy names the release; a build from a checkout adds its commit.
    xml = re.sub(r'generationTool="twolink ([^" ]+) \(git [0-9a-f]+\)"', r'generationTool="twolink \1"', xml)
    assert xml == (REPO / "modelDescription" / "twolink_mpc.xml").read_text()
