"""The FMI 3.0 FMUs under `fmusim`, the Reference FMUs' C importer: an FMI 3.0 host
written independently of fmpy and of this project (its build: README, "FMI 3.0").
Optional: runs when the environment variable FMUSIM names the executable, skipped
otherwise (CI cannot build it: its source is not on a package registry).

The plant (Co-Simulation, and Model Exchange under fmusim's CVODE and explicit Euler)
against the FMI 2.0 plant under fmpy and the independent reference of reference_arm.py;
the MPC at its defaults against the FMI 2.0 MPC under fmpy, and fed from a CSV (the
measurements of a closed-loop circle run, the references and the 100 × 2 `r_preview`
array) against the FMI 2.0 MPC that tracked the same circle from its table; FMU states
saved by fmusim continue both runs. Every run has the FMU's logging on and must print
no warning and no error."""

import csv
import math
import os
import shutil
import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu

import reference_arm as ref
from test_fmi3_mpc import BOUNDS3, table_preview
from test_preview import BOUNDS, TRACKING, TS, closed_loop, write_reference

FMUSIM = os.environ.get("FMUSIM")
pytestmark = pytest.mark.skipif(
    not FMUSIM,
    reason="FMUSIM is not set: set it to the Reference FMUs' fmusim executable "
           "(README, \"FMI 3.0\", says how to build it)")

HALF_PI = math.pi / 2
#: The plant's default pose (link 2 0.3 rad below horizontal), at rest.
PLANT_START = np.array([-HALF_PI, HALF_PI - 0.3, 0.0, 0.0])
#: Constant joint torques for the plant runs (N·m): the arm swings by more than a radian.
TORQUES = (150.0, -60.0)
PROBLEM_TAGS = ("[Warning]", "[Discard]", "[Error]", "[Fatal]")


@pytest.fixture(scope="module")
def fmusim():
    path = shutil.which(FMUSIM)
    if path is None:
        pytest.fail(f"FMUSIM={FMUSIM!r} is not an executable file")
    return path


def literal(value) -> str:
    """A start value or input cell as fmusim parses it: an array's elements separated by
    single spaces, Booleans as true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple, np.ndarray)):
        return " ".join(repr(float(v)) for v in value)
    return repr(value)


def write_inputs(path, times, columns: dict) -> str:
    """fmusim's input file: a time column, then one column per (array) variable."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["time", *columns])
        for k, t in enumerate(times):
            out.writerow([repr(float(t)), *(literal(v[k]) for v in columns.values())])
    return str(path)


def read_output(path) -> dict:
    """fmusim's output file: each column as an array, (n,) per scalar, (n, size) per
    array variable (its elements in one cell)."""
    with open(path, newline="") as f:
        names, *rows = list(csv.reader(f))
    out = {}
    for j, name in enumerate(names):
        values = np.array([row[j].split() for row in rows], dtype=float)
        out[name] = values[:, 0] if values.shape[1] == 1 else values
    return out


def simulate(fmusim, fmu, out_dir, name, *options, start_values=None, inputs=None):
    """One fmusim run with the FMU's logging on, `inputs` (a path) as its input file;
    returns the output as `read_output` reads it. A non-zero exit status or a warning
    or error in the log fails the test."""
    output = out_dir / f"{name}.csv"
    command = [fmusim, "--logging-on", "--output-file", str(output), *options]
    for variable, value in (start_values or {}).items():
        command += ["--start-value", variable, literal(value)]
    if inputs is not None:
        command += ["--input-file", inputs]
    run = subprocess.run([*command, fmu], capture_output=True, text=True, timeout=300)
    log = run.stdout + run.stderr
    assert run.returncode == 0, f"{' '.join(command)} exited with {run.returncode}:\n{log}"
    problems = [line for line in log.splitlines() if line.startswith(PROBLEM_TAGS)]
    assert not problems, "\n".join(problems)
    return read_output(output)


# --- the plant --------------------------------------------------------------------


@pytest.fixture(scope="module")
def torque_inputs(tmp_path_factory):
    """The constant torques as an fmusim input file (one row at each end of 10 s) and as
    fmpy's input signals for the FMI 2.0 plant."""
    path = write_inputs(tmp_path_factory.mktemp("fmusim") / "torques.csv", [0.0, 10.0],
                        {"tau": [TORQUES, TORQUES]})
    signals = np.array([(0.0, *TORQUES), (10.0, *TORQUES)],
                       dtype=[("time", float), ("tau1", float), ("tau2", float)])
    return path, signals


@pytest.fixture(scope="module")
def reference_run():
    """The damped arm (the plant's defaults) under the constant torques, by scipy's DOP853
    at rtol = atol = 1e-12 on the 0.01 s grid of the default experiment: (t, x)."""
    t = np.linspace(0.0, 10.0, 1001)
    p = ref.ArmParams(b1=200.0, b2=100.0)
    return t, ref.simulate_zoh(p, PLANT_START, t, np.tile(TORQUES, (len(t) - 1, 1)))


def test_the_plant_co_simulation_equals_the_fmi2_plant_and_the_reference(
        fmusim, plant_fmu, plant3_fmu, torque_inputs, reference_run, tmp_path):
    """The default experiment (10 s, 0.01 s) under constant torques: fmusim on the FMI
    3.0 archive's Co-Simulation equals fmpy on the FMI 2.0 archive within 1e-12 rad
    (the same DOP853 at the same steps; the two importers' time grids differ in the last
    bit), and the reference within 1e-8 rad."""
    inputs, signals = torque_inputs
    three = simulate(fmusim, plant3_fmu, tmp_path, "cs", "--interface-type", "cs", inputs=inputs)
    two = simulate_fmu(plant_fmu, input=signals)
    assert len(three["time"]) == len(two) == 1001 and three["time"][-1] == 10.0
    assert np.abs(three["time"] - two["time"]).max() <= 1e-12
    assert three["q"].shape == three["dq"].shape == (1001, 2)
    for name in ("q", "dq"):
        fmi2 = np.column_stack([two[f"{name}1"], two[f"{name}2"]])
        assert np.abs(three[name] - fmi2).max() <= 1e-12, name
    t, x = reference_run
    assert np.abs(three["q"] - x[:, :2]).max() <= 1e-8
    assert np.abs(three["dq"] - x[:, 2:]).max() <= 1e-7
    # Not trivial: link 2 swings by more than a radian.
    assert np.ptp(three["q"][:, 1]) > 1.0


def test_the_plant_model_exchange_under_cvode_converges_with_its_tolerance(
        fmusim, plant3_fmu, torque_inputs, reference_run, tmp_path):
    """fmusim's CVODE (BDF, relative tolerance rtol, absolute rtol × the states' nominal
    1) integrates the FMU's derivatives. It controls the local error per internal step;
    the global error over the 10 s is a multiple of rtol that grows with the number of
    steps: 17, 22 and 47 × rtol at rtol = 1e-6, 1e-8 (the DefaultExperiment's), 1e-10
    (measured), bounded here by 100 × rtol. That the error falls with rtol (by more than
    10 per two decades) says it is the solver's: the ME equations are the plant's."""
    inputs, _ = torque_inputs
    _, x = reference_run
    deviations = []
    for rtol in (1e-6, 1e-8, 1e-10):
        me = simulate(fmusim, plant3_fmu, tmp_path, f"cvode-{rtol}", "--interface-type", "me",
                      "--solver", "cvode", "--tolerance", repr(rtol), inputs=inputs)
        assert len(me["time"]) == 1001
        deviation = np.abs(me["q"] - x[:, :2]).max()
        assert deviation <= 100 * rtol, (rtol, deviation)
        deviations.append(deviation)
    assert deviations[1] < deviations[0] / 10 and deviations[2] < deviations[1] / 10, deviations


def test_the_plant_model_exchange_under_euler_is_first_order(
        fmusim, plant3_fmu, torque_inputs, reference_run, tmp_path):
    """fmusim's explicit Euler takes one step per output interval h: its error on the
    0.01 s grid (0.033 rad at h = 0.01 s) halves with h, as a first-order method's."""
    inputs, _ = torque_inputs
    _, x = reference_run
    errors = []
    for every, h in ((1, "0.01"), (2, "0.005"), (4, "0.0025")):
        me = simulate(fmusim, plant3_fmu, tmp_path, f"euler-{h}", "--interface-type", "me",
                      "--solver", "euler", "--output-interval", h, inputs=inputs)
        assert len(me["time"]) == 1000 * every + 1
        errors.append(np.abs(me["q"][::every] - x[:, :2]).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert 0.01 < errors[0] < 0.1, errors
    assert all(1.8 < r < 2.4 for r in ratios), (errors, ratios)


def test_a_plant_state_saved_by_fmusim_continues_the_run(fmusim, plant3_fmu, torque_inputs, tmp_path):
    """fmusim saves the serialized FMU state at 5 s (fmi3SerializeFMUState) and starts
    a second run from it (fmi3DeserializeFMUState, no initialisation): its 5–10 s are
    the single run's within 1e-12 rad (the second run's grid is 5 s + k·h)."""
    inputs, _ = torque_inputs
    state = tmp_path / "plant-5s.bin"
    whole = simulate(fmusim, plant3_fmu, tmp_path, "whole", "--interface-type", "cs", inputs=inputs)
    simulate(fmusim, plant3_fmu, tmp_path, "first", "--interface-type", "cs", "--stop-time", "5",
             "--final-fmu-state-file", str(state), inputs=inputs)
    second = simulate(fmusim, plant3_fmu, tmp_path, "second", "--interface-type", "cs",
                      "--start-time", "5", "--initial-fmu-state-file", str(state), inputs=inputs)
    later = whole["time"] >= 5.0 - 1e-9
    assert len(second["time"]) == later.sum() == 501
    assert np.abs(second["time"] - whole["time"][later]).max() <= 1e-12
    assert np.abs(second["q"] - whole["q"][later]).max() <= 1e-12
    assert np.abs(second["q"][-1] - second["q"][0]).max() > 0.1


def test_event_mode_is_refused_in_one_line(fmusim, plant3_fmu, tmp_path):
    """The plant declares hasEventMode="false"; fmusim's --event-mode-used instantiates
    with eventModeUsed = true, which the standard has the FMU refuse."""
    run = subprocess.run([fmusim, "--interface-type", "cs", "--event-mode-used", "--output-file",
                          str(tmp_path / "events.csv"), plant3_fmu],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
    assert ('[Error] fmi3InstantiateCoSimulation: eventModeUsed is true, but the FMU declares '
            'hasEventMode="false"') in run.stdout.splitlines()


# --- the MPC ----------------------------------------------------------------------


def test_the_mpc_at_its_defaults_gives_the_fmi2_mpc_torques(fmusim, mpc_fmu, mpc3_fmu, tmp_path):
    """Both MPCs alone at their defaults (5 s at Ts = 0.05 s; the inputs at their start
    values: the measurement 0.3 rad below q* on joint 2, the references q*): the same
    torques within 1e-9 N·m at every output point, every QP solved."""
    three = simulate(fmusim, mpc3_fmu, tmp_path, "mpc")
    two = simulate_fmu(mpc_fmu, output=["tau1", "tau2", "qp_status"])
    assert len(three["time"]) == len(two) == 101
    assert np.abs(three["time"] - two["time"]).max() <= 1e-12
    fmi2 = np.column_stack([two["tau1"], two["tau2"]])
    assert np.abs(three["tau"] - fmi2).max() <= 1e-9
    assert set(three["qp_status"]) == {1.0} and set(two["qp_status"]) == {1}
    # Not trivial: with the measurement held off q*, the torques keep rising.
    assert np.ptp(three["tau"][:, 0]) > 100.0


@pytest.fixture(scope="module")
def circle(plant_fmu, mpc_fmu, twolink_bin, tmp_path_factory):
    """The circle task of test_fmi3_mpc in closed loop with the FMI 2.0 pair (the MPC's
    preview from the table), 10 s; and its measurements with the table's references as
    the FMI 3.0 MPC's inputs `q_meas`, `q_ref`, `r_preview` at every sample, as an
    fmusim input file. Returns (the loop's rows, the input file, fmusim's start values)."""
    tmp = tmp_path_factory.mktemp("circle")
    table = write_reference(twolink_bin, tmp, "circle")
    rows = closed_loop(plant_fmu, mpc_fmu, 200, {"q1_0": -HALF_PI, "q2_0": HALF_PI},
                       {**BOUNDS, **TRACKING, "reference_file": table, "preview": True})
    references = [table_preview(table)(k) for k in range(len(rows))]
    inputs = write_inputs(tmp / "inputs.csv", rows[:, 0], {
        "q_meas": rows[:, 1:3],
        "q_ref": [now for now, _ in references],
        "r_preview": [preview for _, preview in references],
    })
    return rows, inputs, {**TRACKING, **BOUNDS3, "preview_input": True}


def moves_at_samples(out):
    """The committed moves in a run with output interval Ts/2: at t_k + Ts/2 the MPC
    holds the move it committed at t_k, from the inputs fmusim set at t_k. (At t_k
    itself fmusim records before setting t_k's inputs: the move the MPC would make on
    the inputs of t_k − Ts/2, which it recomputes once the new inputs are set.)"""
    return out["time"][1::2] - TS / 2, out["tau"][1::2], out["q_ref_active"][1::2]


def test_the_mpc_fed_from_a_csv_tracks_the_circle_as_the_fmi2_mpc_with_its_table(
        fmusim, mpc3_fmu, circle, tmp_path):
    """The FMI 3.0 MPC with `preview_input` under fmusim, its inputs from the CSV (the
    references as the 200 values of `r_preview` in one cell), commits at every sample the
    move the FMI 2.0 MPC committed in the closed loop with the same table as
    `reference_file`, within 1e-9 N·m: the controller sees the same measurements and
    references, through another importer and the FMI 3.0 arrays."""
    rows, inputs, start_values = circle
    out = simulate(fmusim, mpc3_fmu, tmp_path, "circle", "--stop-time", "10", "--output-interval",
                   repr(TS / 2), start_values=start_values, inputs=inputs)
    times, tau, active = moves_at_samples(out)
    assert len(times) == 200
    np.testing.assert_allclose(times, rows[:200, 0], rtol=0, atol=1e-12)
    assert np.abs(tau - rows[:200, 3:5]).max() <= 1e-9
    assert np.abs(active - rows[:200, 5:7]).max() <= 1e-12
    assert set(out["qp_status"]) == {1.0}
    # A real tracking run: the reference moves, the torques work within their bounds.
    assert np.ptp(rows[:, 5]) > 0.1 and np.abs(np.diff(tau[:, 0])).max() > 10.0
    assert np.abs(tau).max() <= 3000.0 + 1e-9


def test_an_mpc_state_saved_by_fmusim_continues_the_run(fmusim, mpc3_fmu, circle, tmp_path):
    """fmusim saves the MPC's state at 5 s, after recording the output there (a move
    computed on the last inputs, not yet committed); the second run from that state (no
    initialisation: the state carries the parameters) commits the single run's moves
    over 5–10 s within 1e-7 N·m. Not bit for bit: the second run's instants, 5 s + k·Ts/2,
    differ from k·Ts/2 in the last bit, so fmusim interpolates the inputs a rounding off
    the rows, and the moves answer a 1-ulp change of one measurement with up to 8e-9 N·m
    (measured by perturbing q_meas[1] so), while the moves change by several N·m
    from one sample to the next."""
    _, inputs, start_values = circle
    options = ("--output-interval", repr(TS / 2), "--stop-time", "10")
    state = tmp_path / "mpc-5s.bin"
    whole = simulate(fmusim, mpc3_fmu, tmp_path, "whole", *options,
                     start_values=start_values, inputs=inputs)
    simulate(fmusim, mpc3_fmu, tmp_path, "first", "--output-interval", repr(TS / 2), "--stop-time", "5",
             "--final-fmu-state-file", str(state), start_values=start_values, inputs=inputs)
    second = simulate(fmusim, mpc3_fmu, tmp_path, "second", *options, "--start-time", "5",
                      "--initial-fmu-state-file", str(state), inputs=inputs)
    later = whole["time"] >= 5.0 - 1e-9
    _, expected, _ = moves_at_samples({k: v[later] for k, v in whole.items()})
    times, restored, _ = moves_at_samples(second)
    assert len(times) == 100 and abs(times[0] - 5.0) <= 1e-12
    assert np.abs(restored - expected).max() <= 1e-7
    assert np.abs(np.diff(restored[:, 0])).max() > 1.0
