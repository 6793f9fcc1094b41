"""The MPC as FMI 3.0 (`target/fmu/fmi3/twolink_mpc.fmu`: the same binary and resources
as the FMI 2.0 archive, a modelDescription.xml generated from the same variable table):
XSD-valid, the per-signal variables as arrays (`q_meas[2]`, `q_ref[2]`, `tau[2]`, …)
and the reference preview as the array input `r_preview[100, 2]`. The FMI 3.0 pair
(plant and MPC) at defaults equals the FMI 2.0 pair; the circle task with `r_preview` set
every sample equals the FMI 2.0 MPC with the same table as `reference_file`; one
fmi3SetFloat64 per array parameter sets what the FMI 2.0 scalars set; the model matrices
`A`, `B`, `C`, `D` set by fmi3SetFloat64 give the torques of the same model as a
`model_path` file bit for bit, a model the checks refuse and a matrix beside `model_path`
fail initialisation with the reason, a matrix after initialisation is refused, and the
matrices travel in the FMU state; `package --mpc-model` writes the FMI 3.0 copy with
arrays named by the rule; misuse of the FMI 3.0 entry points is fmi3Error with a
message."""

import bisect
import contextlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmi_harness import Slave
from unpack import unpacked
from test_preview import BOUNDS, TRACKING, TS, closed_loop, write_reference

FMI3_ERROR = 3
HALF_PI = math.pi / 2
NP = 100
#: test_preview's BOUNDS as the FMI 3.0 arrays (one fmi3SetFloat64 per array).
BOUNDS3 = {"tau_min": [-3000.0] * 2, "tau_max": [3000.0] * 2, "dtau_max": [250.0] * 2}


class Unit3:
    """One FMI 3.0 Co-Simulation instance with name-based access; log messages kept."""

    def __init__(self, path: str, name: str):
        md, unzipdir = unpacked(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.vars.items()}
        self.messages = []
        self.slave = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

        def log(env, status, category, message):
            self.messages.append((int(status), message.decode()))

        self.slave.instantiate(logMessage=log)

    def set(self, name, value):
        kind = self.vars[name].type
        values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
        setter = {"Float64": self.slave.setFloat64, "Int32": self.slave.setInt32,
                  "Boolean": self.slave.setBoolean, "String": self.slave.setString}[kind]
        setter([self.vr[name]], values)

    def get(self, name, n=2):
        return self.slave.getFloat64([self.vr[name]], n)

    def free(self):
        # An instance in the Error state may only be freed (the error is the test's).
        with contextlib.suppress(FMICallException):
            self.slave.terminate()
        self.slave.freeInstance()


def table_preview(table):
    """`references(k)` for sample k: what the MPC with `table` as `reference_file` and
    preview tracks at t_k = k·Ts, as the FMI 3.0 inputs carry it: (the table at t_k for
    `q_ref`, the table at t_(k+i), i = 1..Np, row-major, for `r_preview`)."""
    rows = np.genfromtxt(table, delimiter=",", names=True)
    times, values = list(rows["time"]), np.column_stack([rows["q1_ref"], rows["q2_ref"]])

    def at(t):
        # The table's documented interpolation, a + (b − a)·(t − t0)/(t1 − t0), held
        # outside the table, in the same floating-point operations as the FMU's.
        j = bisect.bisect_right(times, t)
        if j == 0 or j == len(times):
            return list(values[0 if j == 0 else -1])
        w = (t - times[j - 1]) / (times[j] - times[j - 1])
        return [a + (b - a) * w for a, b in zip(values[j - 1], values[j])]

    def references(k):
        return at(k * TS), [r for i in range(1, NP + 1) for r in at((k + i) * TS)]

    return references


def closed_loop3(plant3_fmu, mpc3_fmu, steps, plant_params, mpc_params, references=None):
    """The loop of `test_preview.closed_loop` through the FMI 3.0 functions and arrays:
    read q, set `q_meas` (and, given `references(k)` → (now, rows) for sample k, `q_ref`
    and `r_preview`), read `tau`, set it on the plant, step both. Same rows."""
    plant, mpc = Unit3(plant3_fmu, "plant"), Unit3(mpc3_fmu, "mpc")
    rows = []
    try:
        for unit, params in ((plant, plant_params), (mpc, mpc_params)):
            unit.slave.enterInitializationMode(startTime=0.0)
            for k, v in params.items():
                unit.set(k, v)
        for unit in (plant, mpc):
            unit.slave.exitInitializationMode()
        for k in range(steps + 1):
            t = k * TS
            q = plant.get("q")
            mpc.set("q_meas", q)
            if references is not None:
                now, preview = references(k)
                mpc.set("q_ref", now)
                mpc.set("r_preview", preview)
            tau = mpc.get("tau")
            rows.append((t, *q, *tau, *mpc.get("q_ref_active")))
            if k == steps:
                break
            plant.set("tau", tau)
            mpc.slave.doStep(t, TS)
            plant.slave.doStep(t, TS)
    finally:
        plant.free()
        mpc.free()
    return np.array(rows)


def test_the_fmi3_mpc_is_schema_valid_and_declares_arrays(mpc3_fmu, mpc_fmu):
    assert validate_fmu(mpc3_fmu) == []
    md = read_model_description(mpc3_fmu)
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "twolink_mpc"
    shapes = {v.name: [d.start for d in v.dimensions] for v in md.modelVariables}
    for array in ("q_meas", "q_ref", "q_ref_active", "q_min", "q_max", "q_scale", "wy",
                  "tau", "tau_min", "tau_max", "dtau_max", "tau_scale", "tau_start", "wu", "wdu"):
        assert shapes[array] == [2], array
    assert shapes["r_preview"] == [NP, 2]
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["r_preview"].causality == "input" and by_name["tau"].causality == "output"
    assert by_name["preview_input"].type == "Boolean" and by_name["preview_input"].start == "false"
    # The preview starts at the default set-point q* in every row.
    starts = np.array(by_name["r_preview"].start.split(), dtype=float).reshape(NP, 2)
    np.testing.assert_array_equal(starts, np.tile([-HALF_PI, HALF_PI], (NP, 1)))
    # The torque depends directly on the preview as on the measurements.
    deps = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert {"q_meas", "q_ref", "r_preview"} <= deps["tau"]
    # The FMI 2.0 archive has the same variables as scalars, and no preview input.
    names2 = {v.name for v in read_model_description(mpc_fmu).modelVariables}
    assert {"q1_meas", "q2_meas", "tau1", "tau2", "wy1"} <= names2
    assert not names2 & {"r_preview", "preview_input", "q_meas", "tau"}


def test_the_fmi3_pair_at_defaults_holds_q_star_as_the_fmi2_pair(plant_fmu, mpc_fmu, plant3_fmu, mpc3_fmu):
    """Both pairs at their defaults (the plant 0.3 rad from q* on joint 2) in the same
    loop for 20 s: the same trajectory, and the arm within 1e-3 rad of q* from 15 s."""
    two = closed_loop(plant_fmu, mpc_fmu, 400, {}, {})
    three = closed_loop3(plant3_fmu, mpc3_fmu, 400, {}, {})
    assert np.abs(three - two).max() <= 1e-9, np.abs(three - two).max()
    late = two[:, 0] >= 15.0
    assert np.abs(two[late, 1:3] - [-HALF_PI, HALF_PI]).max() < 1e-3
    # Not trivially at rest: the loop moved joint 2 by the 0.3 rad of the task.
    assert np.ptp(two[:, 2]) > 0.25


def test_the_circle_with_r_preview_equals_the_table_preview(plant_fmu, mpc_fmu, plant3_fmu, mpc3_fmu,
                                                           twolink_bin, tmp_path):
    """The circle task: FMI 2.0 with the table as `reference_file` (preview on) against
    FMI 3.0 with `preview_input` and the same table's values at t_(k+i) = (k + i)·Ts,
    i = 1..Np, set as `r_preview` at each sample k (and its value at t_k as `q_ref`)."""
    table = write_reference(twolink_bin, tmp_path, "circle")
    plant = {"q1_0": -HALF_PI, "q2_0": HALF_PI}
    by_table = closed_loop(plant_fmu, mpc_fmu, 200, plant,
                           {**BOUNDS, **TRACKING, "reference_file": table, "preview": True})
    # The same bounds through the FMI 3.0 arrays (one call per array).
    mpc = {**TRACKING, **BOUNDS3}
    assert {f"tau{i}_{b}" for i in (1, 2) for b in ("min", "max")} | {"dtau1_max", "dtau2_max"} == set(BOUNDS)
    references = table_preview(table)
    by_input = closed_loop3(plant3_fmu, mpc3_fmu, 200, plant, {**mpc, "preview_input": True},
                            references=references)
    assert np.abs(by_input[:, 3:5] - by_table[:, 3:5]).max() <= 1e-9
    assert np.abs(by_input - by_table).max() <= 1e-9
    # The task is a real tracking run: the reference moves and the torques work.
    assert np.ptp(by_table[:, 5]) > 0.1 and np.abs(np.diff(by_table[:, 3])).max() > 10.0
    # Without its preview input the FMI 3.0 MPC holds q_ref: another trajectory.
    held = closed_loop3(plant3_fmu, mpc3_fmu, 200, plant, mpc, references=references)
    assert np.abs(held[:, 3:5] - by_table[:, 3:5]).max() > 1.0


def expect_error(unit, call, words):
    with pytest.raises(FMICallException):
        call()
    status, message = unit.messages[-1]
    assert status == FMI3_ERROR and words in message, unit.messages[-1]


def test_misuse_of_the_fmi3_entry_points_is_an_error_with_a_message(mpc3_fmu, tmp_path):
    mpc = Unit3(mpc3_fmu, "misuse")
    try:
        mpc.slave.enterInitializationMode(startTime=0.0)
        mpc.set("preview_input", True)
        mpc.slave.exitInitializationMode()
        good = np.tile([-HALF_PI, HALF_PI], NP)  # the start values: q* in every row
        tau0 = mpc.get("tau")
        for call, words in [
            (lambda: mpc.slave.setFloat64([mpc.vr["r_preview"]], list(good[:-1])),
             "nValues = 199, but the value references name 200 values"),
            (lambda: mpc.slave.setFloat64([mpc.vr["r_preview"]], [*good[:5], math.nan, *good[6:]]),
             "`r_preview[3,2]` (vr 3000)"),
            (lambda: mpc.slave.setFloat64([mpc.vr["r_preview"]], [*good[:-1], math.inf]),
             "must be a finite number"),
            (lambda: mpc.slave.setFloat64([mpc.vr["q_meas"]], [0.0]),
             "nValues = 1, but the value references name 2"),
            (lambda: mpc.slave.getFloat64([mpc.vr["tau"]], 3), "nValues = 3"),
            (lambda: mpc.slave.setFloat64([mpc.vr["tau"]], [0.0, 0.0]), "cannot set `tau[1]` (vr 2000): it is an output"),
            (lambda: mpc.slave.setBoolean([mpc.vr["preview_input"]], [False]), "preview_input"),
        ]:
            state = mpc.slave.getFMUState()
            expect_error(mpc, call, words)
            # The error left the instance in the Error state; its state restored, it works.
            mpc.slave.setFMUState(state)
            mpc.slave.freeFMUState(state)
            assert mpc.get("tau") == tau0
        # A rejected preview changed nothing: setting the start values again gives the
        # same move, and a preview one row off moves the torque.
        mpc.slave.setFloat64([mpc.vr["r_preview"]], list(good))
        assert mpc.get("tau") == tau0
        mpc.slave.setFloat64([mpc.vr["r_preview"]], [*good[:-1], HALF_PI + 0.1])
        assert mpc.get("tau") != tau0
    finally:
        mpc.free()
    # The preview input needs the Np its rows are sized for, and excludes a reference file.
    for params, words in [({"Np": 50}, "preview_input = true needs Np = 100"),
                          ({"reference_file": str(tmp_path / "r.csv")}, "are two reference previews")]:
        mpc = Unit3(mpc3_fmu, "bad preview")
        try:
            mpc.slave.enterInitializationMode(startTime=0.0)
            mpc.set("preview_input", True)
            for k, v in params.items():
                mpc.set(k, v)
            expect_error(mpc, mpc.slave.exitInitializationMode, words)
        finally:
            mpc.slave.freeInstance()


def test_package_mpc_model_writes_the_fmi3_copy_with_the_naming_rule(twolink_bin, tmp_path):
    """`twolink package --mpc-model M --out-fmu C.fmu` also writes `fmi3/C.fmu`: a single
    output not named `<stem>1` gives the role's arrays of one element, indexed signals
    `y1 … y16`, `u1 … u16` their stems; both validate, and the 1 × 1 controller's moves
    on a measured lag are those of its FMI 2.0 archive."""
    from test_generic_mpc_fmu import THERMAL, package, random_stable

    shapes = {}
    for name, model in (("thermal", THERMAL), ("big", random_stable(20, 16, 16, 7))):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(model))
        done = package(twolink_bin, path, tmp_path / f"{name}.fmu")
        assert done.returncode == 0, done.stderr
        fmu3 = tmp_path / "fmi3" / f"{name}.fmu"
        assert f"wrote {fmu3} (FMI 3.0)" in done.stdout
        assert validate_fmu(str(fmu3)) == []
        md = read_model_description(str(fmu3))
        shapes[name] = {v.name: [d.start for d in v.dimensions] for v in md.modelVariables}
    thermal, big = shapes["thermal"], shapes["big"]
    assert thermal["y_meas"] == thermal["y_ref"] == thermal["u"] == [1]
    assert thermal["r_preview"] == [NP, 1] and thermal["du_max"] == [1]
    assert big["y_meas"] == big["u"] == big["wdu"] == [16] and big["r_preview"] == [NP, 16]
    # The model matrices in the model's dimensions (THERMAL: one state, one input, one
    # output; the big one 20 states, 16 inputs, 16 outputs).
    assert [thermal[m] for m in "ABCD"] == [[1, 1]] * 4
    assert [big[m] for m in "ABCD"] == [[20, 20], [20, 16], [16, 20], [16, 16]]
    # The thermal controller on a first-order lag (gain 5 K per unit), both versions.
    two = Slave(str(tmp_path / "thermal.fmu"))
    three = Unit3(str(tmp_path / "fmi3" / "thermal.fmu"), "thermal")
    try:
        two.raw.setupExperiment(startTime=0.0)
        two.raw.enterInitializationMode()
        two.raw.exitInitializationMode()
        three.slave.enterInitializationMode(startTime=0.0)
        three.set("y_ref", [25.0])
        two.raw.setReal([two.vr["temperature_ref"]], [25.0])
        three.slave.exitInitializationMode()
        temperature, moves = 20.0, []
        for k in range(30):
            two.raw.setReal([two.vr["temperature_meas"]], [temperature])
            three.set("y_meas", [temperature])
            u2, u3 = two.raw.getReal([two.vr["heater"]])[0], three.get("u", 1)[0]
            moves.append((u2, u3))
            temperature = 0.9 * temperature + 0.5 * (u2 - 10.0) + 2.0
            two.raw.doStep(float(k), 1.0)
            three.slave.doStep(float(k), 1.0)
    finally:
        two.free()
        three.free()
    moves = np.array(moves)
    np.testing.assert_array_equal(moves[:, 0], moves[:, 1])
    assert abs(temperature - 25.0) < 0.5 and np.ptp(moves[:, 0]) > 1.0


def test_array_parameters_set_their_fmi2_elements(mpc_fmu, mpc3_fmu):
    """One fmi3SetFloat64 per array sets the weights of every signal: the first move
    equals the FMI 2.0 MPC's with the same scalars, and differs from the defaults'."""
    scalars = {"wy1": 2.0, "wy2": 3.0, "wdu1": 0.5, "wdu2": 0.05, "tau1_max": 1200.0, "tau2_max": 1200.0}
    arrays = {"wy": [2.0, 3.0], "wdu": [0.5, 0.05], "tau_max": [1200.0, 1200.0]}
    moves = {}
    for label, params in (("fmi2", scalars), ("fmi3", arrays), ("default", {})):
        if label == "fmi2":
            two = Slave(mpc_fmu)
            try:
                two.initialize(**params)
                moves[label] = two.get("tau1", "tau2")
            finally:
                two.free()
            continue
        three = Unit3(mpc3_fmu, label)
        try:
            three.slave.enterInitializationMode(startTime=0.0)
            for name, value in params.items():
                three.set(name, value)
                assert three.get(name) == value
            three.slave.exitInitializationMode()
            moves[label] = three.get("tau")
        finally:
            three.free()
    assert moves["fmi3"] == moves["fmi2"]
    assert max(moves["fmi3"]) <= 1200.0 < max(moves["default"])


# What the MPC leaves out of its resources model when the matrices are set: the fields
# that describe the model file's own matrices (state basis, identification).
OWN_MATRICES_FIELDS = ("x0", "k", "noise_cov", "metrics", "provenance")


def resources_model(mpc3_fmu):
    with open(Path(unpacked(str(mpc3_fmu))[1]) / "resources" / "model.json") as f:
        return json.load(f)


def model_file(model, A, B, C, D):
    """The model file of the resources model with other matrices: its ts, u0, y0,
    signals and spans, the matrices given, nothing of the old matrices' own."""
    m = {k: v for k, v in model.items() if k not in OWN_MATRICES_FIELDS}
    m.update(a=A.tolist(), b=B.tolist(), c=C.tolist(), d=D.tolist())
    return m


def matrices(A, B, C, D):
    """The four array parameters, row-major (FMI 3.0's order)."""
    return {"A": A.flatten(), "B": B.flatten(), "C": C.flatten(), "D": D.flatten()}


def another_system(model):
    """A known system of the arm model's size that is not the arm model: its poles
    pulled in by 1 %, its input gain 20 % higher, in another state basis (x' = T x, so
    every entry of A, B and C changes)."""
    A, B, C, D = (np.array(model[k]) for k in "abcd")
    T = np.array([[1.0, 0.5, 0.0, 0.0], [0.0, 1.0, 0.25, 0.0], [0.0, 0.0, 2.0, 0.0], [0.1, 0.0, 0.0, 1.0]])
    T_inv = np.linalg.inv(T)
    return T @ (0.99 * A) @ T_inv, T @ (1.2 * B), C @ T_inv, D


def test_model_matrices_set_by_fmi3_equal_the_same_model_file(plant3_fmu, mpc3_fmu, tmp_path):
    """The default task over 10 s with the MPC's A, B, C, D set to another system
    through fmi3SetFloat64: the same trajectory, bit for bit, as the MPC loading that
    system's model file through `model_path`; not the default model's trajectory; and
    matrices set to their start values change nothing."""
    model = resources_model(mpc3_fmu)
    md = read_model_description(mpc3_fmu)
    by_name = {v.name: v for v in md.modelVariables}
    for name, shape in (("A", [4, 4]), ("B", [4, 2]), ("C", [2, 4]), ("D", [2, 2])):
        v = by_name[name]
        assert (v.causality, v.variability, v.type) == ("parameter", "fixed", "Float64"), name
        assert [d.start for d in v.dimensions] == shape, name
        # The start: the resources model's matrix, row-major.
        np.testing.assert_array_equal(np.array(v.start.split(), dtype=float),
                                      np.array(model[name.lower()]).flatten())
    other = another_system(model)
    path = tmp_path / "other.json"
    path.write_text(json.dumps(model_file(model, *other)))
    steps = 200
    default = closed_loop3(plant3_fmu, mpc3_fmu, steps, {}, {})
    by_arrays = closed_loop3(plant3_fmu, mpc3_fmu, steps, {}, matrices(*other))
    by_file = closed_loop3(plant3_fmu, mpc3_fmu, steps, {}, {"model_path": str(path)})
    assert np.array_equal(by_arrays.view(np.uint64), by_file.view(np.uint64)), \
        np.abs(by_arrays - by_file).max()
    # Another model, other torques (measured: up to 49 N·m apart), and it still holds the
    # arm near q*.
    assert np.abs(by_arrays[:, 3:5] - default[:, 3:5]).max() > 10.0
    assert np.abs(by_arrays[-1, 1:3] - [-HALF_PI, HALF_PI]).max() < 2e-3
    # Setting a matrix to its start value is no change: the resources model, bit for bit.
    start_valued = closed_loop3(plant3_fmu, mpc3_fmu, steps, {}, {"A": np.array(model["a"]).flatten()})
    assert np.array_equal(start_valued.view(np.uint64), default.view(np.uint64))


def exit_initialization_fails(mpc3_fmu, params, words):
    mpc = Unit3(mpc3_fmu, "refused")
    try:
        mpc.slave.enterInitializationMode(startTime=0.0)
        for k, v in params.items():
            mpc.set(k, v)
        expect_error(mpc, mpc.slave.exitInitializationMode, words)
        return mpc.messages[-1][1]
    finally:
        mpc.slave.freeInstance()


def test_a_refused_or_conflicting_model_matrix_fails_with_the_reason(mpc3_fmu, tmp_path):
    model = resources_model(mpc3_fmu)
    A, B, C, D = (np.array(model[k]) for k in "abcd")
    # A NaN or infinite entry: refused by the set itself, naming the element.
    mpc = Unit3(mpc3_fmu, "nan")
    try:
        bad = A.flatten()
        bad[1] = math.nan
        expect_error(mpc, lambda: mpc.set("A", bad), "`A[1,2]` (vr 10000)")
        message = mpc.messages[-1][1]
        assert "must be a finite number" in message
        # Once, in the array's terms (no element-internal value reference).
        assert message.count("A[1,2]") == 1 and "10001" not in message, message
    finally:
        mpc.slave.freeInstance()
    # An unstable mode (pole 1.5) the outputs do not see: no estimator exists, and the
    # model the parameters make is refused at initialisation, naming them.
    unseen = np.diag([1.5, 0.5, 0.5, 0.5])
    blind = C.copy()
    blind[:, 0] = 0.0
    message = exit_initialization_fails(mpc3_fmu, {"A": unseen.flatten(), "C": blind.flatten()},
                                        "model parameters A, C (set on resources/model.json's model)")
    assert "not detectable" in message and "\n" not in message, message
    # model_path beside a changed matrix: two models, refused naming both.
    path = tmp_path / "same.json"
    path.write_text(json.dumps(model))
    message = exit_initialization_fails(mpc3_fmu, {"model_path": str(path), "B": 1.1 * B.flatten()},
                                        f"model_path `{path}` and the model matrices B")
    assert "set model_path or the matrices, not both" in message
    # ... but the matrices at their start values beside model_path are no second model.
    mpc = Unit3(mpc3_fmu, "path and starts")
    try:
        mpc.slave.enterInitializationMode(startTime=0.0)
        mpc.set("model_path", str(path))
        for name, value in matrices(A, B, C, D).items():
            mpc.set(name, value)
        mpc.slave.exitInitializationMode()
        assert all(np.isfinite(mpc.get("tau")))
    finally:
        mpc.free()


def test_model_matrices_are_fixed_and_travel_in_the_fmu_state(mpc3_fmu):
    """Set in Instantiated mode, the matrices are the controller's model; after
    initialisation a set is fmi3Error (a fixed parameter); a serialized FMU state carries
    them: restored into an instance of the default model, it reads them back and
    continues with their torques, bit for bit."""
    model = resources_model(mpc3_fmu)
    other = matrices(*another_system(model))
    measured = [-HALF_PI + 0.02, HALF_PI - 0.3]

    def sample(unit, k):
        unit.set("q_meas", measured)
        tau = unit.get("tau")
        unit.slave.doStep(k * TS, TS)
        return tau

    first = Unit3(mpc3_fmu, "first")
    second = Unit3(mpc3_fmu, "second")
    try:
        for name, value in other.items():  # Instantiated mode
            first.set(name, value)
        first.slave.enterInitializationMode(startTime=0.0)
        first.slave.exitInitializationMode()
        second.slave.enterInitializationMode(startTime=0.0)
        second.slave.exitInitializationMode()
        for k in range(5):
            sample(first, k)
        default_moves = [sample(second, k) for k in range(10)]
        state = first.slave.getFMUState()
        serialized = first.slave.serializeFMUState(state)
        first.slave.freeFMUState(state)
        moves = [sample(first, k) for k in range(5, 10)]
        assert np.abs(np.array(moves) - default_moves[5:]).max() > 1.0
        # After initialisation the matrices are fixed: refused, naming the element.
        state = first.slave.getFMUState()
        expect_error(first, lambda: first.set("B", other["B"]), "`B[1,1]` (vr 50000)")
        message = first.messages[-1][1]
        assert "it is a fixed parameter" in message and message.count("B[1,1]") == 1, message
        first.slave.setFMUState(state)
        first.slave.freeFMUState(state)
        np.testing.assert_array_equal(first.get("B", 8), other["B"])
        # The default model's instance restores the state: the set matrices, their moves.
        restored = second.slave.deserializeFMUState(serialized)
        second.slave.setFMUState(restored)
        second.slave.freeFMUState(restored)
        for name, value in other.items():
            assert np.array_equal(np.array(second.get(name, value.size)).view(np.uint64),
                                  value.view(np.uint64)), name
        again = [sample(second, k) for k in range(5, 10)]
        assert np.array_equal(np.array(again).view(np.uint64), np.array(moves).view(np.uint64))
    finally:
        first.free()
        second.free()
