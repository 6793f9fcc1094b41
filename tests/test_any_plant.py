"""Any plant, as its authors named it: the whole chain on three PythonFMU plants of other
shapes, with their own names untouched (no renaming, no --connect):

    twolink experiment -> identify -> package --mpc-model -> simulate / ssp (fmpy's runner)

- `luffing_drive`: a 2 x 2 crane drive with FMI 2.0 structured names — inputs
  `motor.v[1]`, `motor.v[2]`, outputs `der(boom.angle[1])`, `drum.speed[1,2]` (commas in
  names on the command line, a parameter `drive.gain[1,2]` set with --set); its Python
  imports numpy (the plant's packages come from TWOLINK_PYTHON's environment);
- `level_tank`: a pure integrator (a tank level against a constant draw-off), identified
  from a record that drifts;
- `wood_berry`: the Wood-Berry distillation column, 2 x 2 with dead times 1, 3, 7, 3 s,
  minimal order 14 (above a fixed search bound of 10).

Each is identified exactly (noise-free data), its MPC FMU packaged with the default
naming, and each tracks a set-point change offset-free with its inputs within their
hard bounds (one bound active during the transient) under twolink's master
(feed-through) and under fmpy's SSP runner on the archive `twolink ssp` writes, which
equals `twolink simulate --coupling jacobi-from-zero` bit for bit (the runner is
Jacobi with every connection 0 before the first step, see tests/ssp_master.py). The
set-point is a binding: the plant starts at rest where the experiment started and the
reference is the new value from t = 0.
"""

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import ssp_master
from pythonfmu_plants import LIBPYTHON, build, read_columns, run_twolink


@dataclass
class Plant:
    source: str
    inputs: list
    outputs: list
    step: float
    experiment: list
    order: int
    naming: str  # the MPC FMU's variableNamingConvention
    references: dict  # controller reference variable -> value (the set-point change)
    bounds: dict  # plant input -> (min variable, min, max variable, max)
    mpc: dict  # other controller settings
    steps: int
    settled_after: float  # s
    error_max: float  # max |y - r| after settled_after, as a fraction of the step
    plant: dict = field(default_factory=dict)  # plant parameters (experiment and loops)
    warnings: tuple = ()  # words the identification must warn with
    signals: dict = None  # a signal table for the packager


PLANTS = {
    "structured_names": Plant(
        source="luffing_drive", inputs=["motor.v[1]", "motor.v[2]"],
        outputs=["der(boom.angle[1])", "drum.speed[1,2]"], step=0.5,
        experiment=["--excitation", "prbs", "--clock", "3", "--amplitude", "1", "--duration", "300",
                    "--seed", "5"],
        plant={"drive.gain[1,2]": 0.25}, order=2, naming="structured",
        references={"'der(boom.angle[1])'.ref": 0.05, "drum.speed[1,2].ref": 2.0},
        bounds={"motor.v[1]": ("motor.v[1].min", -3.0, "motor.v[1].max", 3.0),
                "motor.v[2]": ("motor.v[2].min", -3.0, "motor.v[2].max", 3.0)},
        mpc={"Np": 30}, steps=120, settled_after=45.0, error_max=1e-4,
    ),
    "pure_integrator": Plant(
        source="level_tank", inputs=["inflow"], outputs=["level"], step=1.0,
        # An open-loop record around 0.21 m3/s against a 0.2 m3/s draw-off: the level
        # drifts by 3 m, so its mean (and the input's) is no operating point.
        experiment=["--excitation", "prbs", "--clock", "5", "--amplitude", "0.05", "--input-op", "0.21",
                    "--duration", "600", "--seed", "6"],
        order=1, naming="flat", references={"level_ref": 3.0},
        bounds={"inflow": ("inflow_min", 0.0, "inflow_max", 0.5)}, mpc={}, steps=200,
        settled_after=150.0, error_max=1e-4,
        warnings=("the data look like an integrator", "the input that holds the plant was estimated"),
    ),
    "dead_times_order_14": Plant(
        source="wood_berry", inputs=["R", "S"], outputs=["xD", "xB"], step=1.0,
        experiment=["--excitation", "prbs", "--clock", "5", "--amplitude", "0.1", "--duration", "1500",
                    "--seed", "4"],
        order=14, naming="flat", references={"xD_ref": 1.0, "xB_ref": -1.0},
        bounds={"R": ("R_min", -0.5, "R_max", 0.4), "S": ("S_min", -0.5, "S_max", 0.5)},
        mpc={"Np": 40}, steps=200, settled_after=150.0, error_max=2e-5,
        signals={"signals": {"xD": {"unit": "mol%"}, "xB": {"unit": "mol%"},
                             "R": {"unit": "lb/min"}, "S": {"unit": "lb/min"}}},
    ),
}


def names(values):
    return ",".join(values)


@pytest.fixture(scope="module")
def chains(twolink_bin, tmp_path_factory):
    """name -> the chain of that plant, built once per module on first use."""
    if not LIBPYTHON.is_file():
        pytest.skip(f"the interpreter has no shared libpython ({LIBPYTHON}) for a non-Python host")
    built = {}

    def get(name):
        if name not in built:
            built[name] = build_chain(name, twolink_bin, tmp_path_factory.mktemp(name))
        return built[name]

    return get


@pytest.fixture(params=list(PLANTS))
def chain(request, chains):
    return chains(request.param)


def build_chain(name, twolink_bin, out):
    """Build the plant, run the experiment, identify (defaults: automatic order) and
    package its MPC FMU; the files and the case."""
    case = PLANTS[name]
    plant = build(case.source, out)
    plant_sets = [a for k, v in case.plant.items() for a in ("--set", f"{k}={v!r}")]
    data = out / "id.csv"
    run_twolink(twolink_bin, "experiment", "--fmu", plant, "--inputs", names(case.inputs),
                "--outputs", names(case.outputs), "--step", case.step, *case.experiment, *plant_sets,
                "--out", data)
    model = out / "model.json"
    identified = run_twolink(twolink_bin, "identify", "--data", data, "--inputs", names(case.inputs),
                             "--outputs", names(case.outputs), "--out", model)
    mpc = out / "mpc.fmu"
    extra = []
    if case.signals:
        table = out / "signals.json"
        table.write_text(json.dumps(case.signals))
        extra = ["--signals", table]
    run_twolink(twolink_bin, "package", "--mpc-model", model, "--out-fmu", mpc, *extra)
    settings = {**{f"plant.{k}": v for k, v in case.plant.items()},
                **{f"mpc.{k}": v for k, v in {**case.references, **case.mpc}.items()}}
    for lo_name, lo, hi_name, hi in case.bounds.values():
        settings[f"mpc.{lo_name}"], settings[f"mpc.{hi_name}"] = lo, hi
    sets = [a for k, v in settings.items() for a in ("--set", f"{k}={v!r}")]
    return dict(case=case, dir=out, plant=plant, model=model, mpc=mpc, sets=sets,
                identify_stderr=identified.stderr)


def test_identified_with_the_plants_names_and_order(chain):
    case, m = chain["case"], json.loads(chain["model"].read_text())
    assert m["inputs"] == case.inputs and m["outputs"] == case.outputs
    assert len(m["a"]) == case.order, m["provenance"]["order"]
    assert min(m["metrics"]["validation"]["fit_percent"]) > 99.99
    warned = "\n".join(m["provenance"]["warnings"])
    for words in case.warnings:
        assert words in warned and words in chain["identify_stderr"], warned
    if not case.warnings:
        assert warned == "" and "warning" not in chain["identify_stderr"], warned
    if case.source == "level_tank":
        # The draw-off is the input that holds the tank; the model starts at the level
        # the experiment started from.
        assert abs(m["u0"][0] - 0.2) < 1e-9 and abs(m["a"][0][0] - 1.0) < 1e-9
        start = np.array(m["c"]) @ np.array(m["x0"]) + np.array(m["y0"])
        assert abs(start[0] - 2.0) < 1e-9


def test_mpc_fmu_is_named_after_the_signals_and_valid(chain):
    """The variables derive from the plant's names (structured members for structured
    names), the naming convention is declared, the signal map says which variable is
    which, every unit is declared, and fmpy's validator finds nothing."""
    case, mpc = chain["case"], str(chain["mpc"])
    assert validate_fmu(mpc) == []
    md = read_model_description(mpc)
    assert md.variableNamingConvention == case.naming
    variables = {v.name: v for v in md.modelVariables}
    for u in case.inputs:
        assert variables[u].causality == "output"
    for ref in case.references:
        assert variables[ref].causality == "input"
    if case.signals:
        assert variables["xD_meas"].unit == "mol%" and variables["R"].unit == "lb/min"
        assert {u.name for u in md.unitDefinitions} >= {"mol%", "lb/min"}


def _check_tracking(case, columns, time, what):
    for u, (_, lo, _, hi) in case.bounds.items():
        v = columns[u]
        assert np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9), (what, u, v.min(), v.max())
    assert any(np.any(np.abs(columns[u] - hi) < 1e-9) or np.any(np.abs(columns[u] - lo) < 1e-9)
               for u, (_, lo, _, hi) in case.bounds.items()), f"{what}: no bound is active"
    late = time >= case.settled_after
    for y, r in zip(case.outputs, case.references.values()):
        step = abs(r - columns[y][0])
        err = np.max(np.abs(columns[y][late] - r))
        assert err <= case.error_max * step, f"{what}: {y}: max |y - r| after {case.settled_after} s = {err:g}"


def test_tracks_offset_free_within_bounds_under_both_masters(chain, twolink_bin):
    case, out = chain["case"], chain["dir"]
    run = [chain["plant"], "--mpc", chain["mpc"], "--step", case.step, "--steps", case.steps, *chain["sets"]]
    # twolink's master, wired by the controller's signal map (feed-through).
    run_twolink(twolink_bin, "simulate", "--plant", *run, "--out", out / "loop.csv")
    ours = read_columns(out / "loop.csv")
    assert set(case.inputs + case.outputs + list(case.references)) <= set(ours)
    _check_tracking(case, ours, ours["time"], "twolink simulate")
    # fmpy's SSP runner on the archive, and our master stepping as it does.
    ssp = out / "loop.ssp"
    run_twolink(twolink_bin, "ssp", "--plant", chain["plant"], "--mpc", chain["mpc"], *chain["sets"],
                "--out", ssp)
    theirs = ssp_master.run_ssp(str(ssp), case.step, case.steps * case.step)
    run_twolink(twolink_bin, "simulate", "--plant", *run, "--coupling", "jacobi-from-zero",
                "--out", out / "jacobi.csv")
    jacobi = read_columns(out / "jacobi.csv")
    n = case.steps
    for s in case.inputs + case.outputs:
        np.testing.assert_array_equal(theirs[f"plant.{s}"][:n], jacobi[s][1:], err_msg=s)
    fmpy_columns = {s: theirs[f"plant.{s}"][:n] for s in case.inputs + case.outputs}
    # The runner's first row is after the first step (its time + h); the check starts
    # from the plant's initial output, which that row lacks: take it from ours.
    fmpy_columns = {s: np.concatenate([[jacobi[s][0]], v]) for s, v in fmpy_columns.items()}
    _check_tracking(case, fmpy_columns, jacobi["time"], "fmpy's SSP runner")


def test_an_integrating_plant_at_the_defaults_stays_where_it_is(chains, twolink_bin):
    """The integrator's MPC at its defaults: no reference set, the default is the initial
    measurement (2 m, where the plant starts), the estimate starts from it, and the tank
    is held there with the draw-off's inflow — no run towards the record's mean level."""
    chain = chains("pure_integrator")
    out = chain["dir"] / "defaults.csv"
    run_twolink(twolink_bin, "simulate", "--plant", chain["plant"], "--mpc", chain["mpc"], "--step", 1,
                "--steps", 60, "--out", out)
    c = read_columns(out)
    assert np.max(np.abs(c["level"] - 2.0)) < 1e-9, c["level"]
    assert np.max(np.abs(c["inflow"] - 0.2)) < 1e-9, c["inflow"]
    assert np.max(np.abs(c["level_ref"] - 2.0)) < 1e-9


def test_a_plant_needing_python_gets_it_or_the_recipe(chains, twolink_bin, tmp_path):
    """The crane drive imports numpy. Without LD_PRELOAD: an activated environment
    (VIRTUAL_ENV) is enough; an interpreter that cannot be run is named with the recipe."""
    chain = chains("structured_names")
    case = chain["case"]
    args = ["experiment", "--fmu", chain["plant"], "--inputs", names(case.inputs), "--outputs",
            names(case.outputs), "--step", case.step, "--duration", 5, "--amplitude", 1]
    venv = Path(sys.executable).parent.parent
    r = run_twolink(twolink_bin, *args, "--out", tmp_path / "a.csv",
                    env={"TWOLINK_PYTHON": "", "VIRTUAL_ENV": str(venv)})
    assert (tmp_path / "a.csv").is_file()
    r = run_twolink(twolink_bin, *args, "--out", tmp_path / "b.csv", env={"TWOLINK_PYTHON": "/nonexistent/python"},
                    check=False)
    assert r.returncode != 0
    assert "cannot run /nonexistent/python (TWOLINK_PYTHON)" in r.stderr, r.stderr
    assert "LD_PRELOAD" in r.stderr and "PYTHONPATH" in r.stderr
    assert not (tmp_path / "b.csv").exists()
