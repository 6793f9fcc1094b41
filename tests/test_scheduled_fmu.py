"""The scheduled (LTV) MPC through the MPC FMU under fmpy: `model_path` names a
model-set file (`"format": "twolink-model-set"`) instead of a model file, nothing else
changes. A set of identical local models gives bit for bit the single-model FMU's
moves; the campaign's model set (`twolink campaign`) swings the arm up from hanging to q*
in 2 s with the report's §5b accuracy and the torque bounds held; an FMU state taken
mid-run continues identically; bad model-set files fail initialisation naming the file."""

import json
import math

import numpy as np
import pytest

from fmi_harness import FMICallException, Slave, unpacked
from test_preview import BOUNDS, TRACKING, TS, closed_loop, write_reference

HALF_PI = math.pi / 2
# The plant's Table 1 values (gravity at the start pose: the torque the loop starts under).
M1, M2, L1, LC1, LC2, G = 50.0, 150.0, 1.0, 0.5, 0.8, 9.81


def gravity(q1, q2):
    return ((M1 * LC1 + M2 * L1) * G * math.cos(q1) + M2 * LC2 * G * math.cos(q1 + q2),
            M2 * LC2 * G * math.cos(q1 + q2))


def packaged_model(mpc_fmu):
    _, unzipdir = unpacked(mpc_fmu)
    with open(f"{unzipdir}/resources/model.json") as f:
        return json.load(f)


def model_set(models):
    """A model-set file's JSON for `(q, tau, state_offset, model)` entries."""
    return {"format": "twolink-model-set", "version": 1,
            "models": [{"q": q, "tau": tau, "state_offset": x, "model": m} for q, tau, x, m in models]}


def write_json(path, value):
    path.write_text(json.dumps(value))
    return str(path)


@pytest.fixture(scope="module")
def campaign_set(twolink_bin, tmp_path_factory):
    """The identification campaign's model set (24 poses, seed 1, ~4 s), by the CLI."""
    import subprocess
    path = tmp_path_factory.mktemp("campaign") / "model_set.json"
    subprocess.run([twolink_bin, "campaign", "--out", str(path)], check=True, capture_output=True)
    return path


def test_a_set_of_identical_local_models_is_bit_identical_to_the_model_file(plant_fmu, mpc_fmu, twolink_bin, tmp_path):
    """Four copies of the packaged model on a 2 × 2 grid of poses around the circle's
    path: every step's prediction interpolates between bit-identical models, so the
    scheduled controller must do exactly what the single model does (moves, slack,
    plant trajectory) over 200 samples of the moving circle reference with preview."""
    model = packaged_model(mpc_fmu)
    nx = len(model["a"])
    poses = [[-HALF_PI - 0.3, HALF_PI - 0.3], [-HALF_PI - 0.3, HALF_PI + 0.3],
             [-HALF_PI + 0.3, HALF_PI - 0.3], [-HALF_PI + 0.3, HALF_PI + 0.3]]
    copies = model_set([(q, list(model["u0"]), [0.0] * nx, model) for q in poses])
    set_path = write_json(tmp_path / "copies.json", copies)
    table = write_reference(twolink_bin, tmp_path, "circle")
    plant = {"q1_0": -HALF_PI, "q2_0": HALF_PI}
    mpc = {**BOUNDS, "reference_file": table, "preview": True}
    single = closed_loop(plant_fmu, mpc_fmu, 200, plant, mpc)
    scheduled = closed_loop(plant_fmu, mpc_fmu, 200, plant, {**mpc, "model_path": set_path})
    # The reference moves (the circle), and the loop follows it.
    assert np.ptp(single[:, 5]) > 0.1 and np.ptp(single[:, 6]) > 0.1
    assert np.array_equal(single.view(np.uint64), scheduled.view(np.uint64)), \
        np.abs(single - scheduled).max()


def swing_up_settings(set_path, table):
    """The pipeline's §5b controller (`src/pipeline/src/scheduling.rs`): the tracking
    tuning, the torque and rate bounds, the scale factors of the campaign's local model
    at q* (the pipeline's rule; the FMU's default would be the set's first model's), the
    reference previewed, started at rest under the hanging pose's gravity torque."""
    models = json.loads(set_path.read_text())["models"]
    at_q_star = min(models, key=lambda m: (m["q"][0] + HALF_PI) ** 2 + (m["q"][1] - HALF_PI) ** 2)["model"]
    tau_start = gravity(-HALF_PI, 0.0)
    return {**BOUNDS, **TRACKING, "model_path": str(set_path), "reference_file": table, "preview": True,
            "tau1_scale": at_q_star["input_span"][0], "tau2_scale": at_q_star["input_span"][1],
            "q1_scale": at_q_star["output_span"][0], "q2_scale": at_q_star["output_span"][1],
            "start_at_rest": True, "tau1_start": tau_start[0], "tau2_start": tau_start[1]}


def test_the_campaign_set_swings_the_arm_up_in_2_s_with_the_reports_accuracy(plant_fmu, mpc_fmu, twolink_bin,
                                                                             campaign_set, tmp_path):
    """Hanging (−π/2, 0) to q* = (−π/2, π/2) on the 2 s minimum-jerk path, 6 s in all
    (the §5b task), plant FMU and MPC FMU in a plain fmpy loop at h = Ts."""
    table = write_reference(twolink_bin, tmp_path, "swing-up", 12.0, "--duration", "2")
    rows = closed_loop(plant_fmu, mpc_fmu, 120, {"q1_0": -HALF_PI, "q2_0": 0.0},
                       swing_up_settings(campaign_set, table))
    q, tau, r = rows[:, 1:3], rows[:, 3:5], rows[:, 5:7]
    rms = np.sqrt(np.mean((q - r) ** 2, axis=0))
    # Report §5b / BENCHMARKS (gain-scheduled MPC) (twolink paper, seed 1): data-based scheduled
    # 3.45e-3 / 2.15e-3 rad, single model at q* 1.79e-2 / 3.36e-2 rad. The FMU runs the
    # same controller on the same plant code, so its RMS is the pipeline's; the bound
    # (1.2× the report's figures) leaves room for a campaign that identifies slightly
    # differently and still fails a loop that falls back to single-model accuracy.
    assert rms[0] < 1.2 * 3.45e-3 and rms[1] < 1.2 * 2.15e-3, rms
    # It arrives and holds: within 1e-3 rad of q* over the last second.
    assert np.abs(q[rows[:, 0] >= 5.0] - [-HALF_PI, HALF_PI]).max() < 1e-3
    assert np.abs(tau).max() <= 3000.0 + 1e-9
    steps = np.diff(np.vstack([gravity(-HALF_PI, 0.0), tau]), axis=0)
    assert np.abs(steps).max() <= 250.0 + 1e-9


def test_fmu_state_of_a_scheduled_run_set_back_continues_identically(mpc_fmu, twolink_bin, campaign_set, tmp_path):
    """The MPC alone on measurements along the swing-up (the estimator's local model
    changes from the hanging end of the grid towards q*): state taken at sample 15 (got,
    and serialized), 25 samples run, the state set back (both ways) and the same 25
    samples run again give the same outputs bit for bit."""
    table = write_reference(twolink_bin, tmp_path, "swing-up", 12.0, "--duration", "2")
    ref = np.genfromtxt(table, delimiter=",", names=True)
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setupExperiment(startTime=0.0)
    for name, value in swing_up_settings(campaign_set, table).items():
        if isinstance(value, str):
            slave.raw.setString([slave.vr[name]], [value])
        elif isinstance(value, bool):
            slave.raw.setBoolean([slave.vr[name]], [value])
        elif name in ("Np", "Nu"):
            slave.raw.setInteger([slave.vr[name]], [value])
        else:
            slave.set(**{name: value})
    slave.raw.enterInitializationMode()
    slave.raw.exitInitializationMode()

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            slave.set(q1_meas=ref["q1_ref"][k] + 0.002 * math.sin(k), q2_meas=ref["q2_ref"][k] - 0.01)
            out.append(slave.get("tau1", "tau2", "slack", "q1_ref_active", "q2_ref_active"))
            slave.raw.doStep(k * TS, TS)
        return out

    run(0, 15)
    saved = slave.raw.getFMUstate()
    blob = slave.raw.serializeFMUstate(saved)
    first = run(15, 25)
    slave.raw.setFMUstate(saved)
    second = run(15, 25)
    slave.raw.setFMUstate(slave.raw.deSerializeFMUstate(blob))
    third = run(15, 25)
    assert first == second == third
    # The run went somewhere: q2's reference rose by more than one grid cell (0.5 rad).
    assert first[-1][4] - first[0][4] > 0.5
    slave.raw.freeFMUstate(saved)
    slave.free()


def one_by_one_model():
    return {"ts": TS, "a": [[0.9]], "b": [[0.1]], "c": [[1.0]], "d": [[0.0]], "u0": [0.0], "y0": [0.0],
            "inputs": ["u"], "outputs": ["y"]}


@pytest.mark.parametrize(
    "content, words",
    [
        # Two 1 × 1 local models: the FMU's variables are the arm's 2 × 2.
        (model_set([([q], [0.0], [0.0], one_by_one_model()) for q in (0.0, 1.0)]),
         "model set {path} has 1 inputs and 1 outputs; this FMU's variables are for 2 and 2"),
        ({"format": "twolink-model-set", "version": 1, "models": []}, "no local models"),
        ({"format": "twolink-model-set", "version": 2, "models": []}, "version 2"),
        ('{"format": "twolink-model-set", "version": 1, "models": [', "not valid model JSON"),
        # A pose with one coordinate for two outputs.
        ("packaged-short-q", "`q` has 1 entries, expected 2"),
    ],
)
def test_bad_model_set_files_fail_initialisation_naming_the_file(mpc_fmu, tmp_path, content, words):
    path = tmp_path / "set.json"
    if content == "packaged-short-q":
        model = packaged_model(mpc_fmu)
        content = model_set([([0.0], [0.0, 0.0], [0.0] * len(model["a"]), model)])
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    slave = Slave(mpc_fmu, "mpc")
    slave.raw.setString([slave.vr["model_path"]], [str(path)])
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    log = slave.log_text()
    assert str(path) in log and words.format(path=path) in log, log
    slave.free()


def test_a_model_set_shares_the_memory_budget_among_its_local_controllers(mpc_fmu, campaign_set):
    """Np = 1000 fits the 256 MiB budget with the packaged model (docs/fmus.md); 24 local
    controllers of that size do not, and initialisation says so before allocating."""
    for model_path, fits in (("", True), (str(campaign_set), False)):
        slave = Slave(mpc_fmu, "mpc")
        slave.raw.setString([slave.vr["model_path"]], [model_path])
        slave.raw.setInteger([slave.vr["Np"]], [1000])
        slave.raw.setupExperiment(startTime=0.0)
        slave.raw.enterInitializationMode()
        if fits:
            slave.raw.exitInitializationMode()
        else:
            with pytest.raises(FMICallException):
                slave.raw.exitInitializationMode()
            log = slave.log_text()
            assert str(campaign_set) in log and "each of the set's 24 local controllers" in log, log
        slave.free()
