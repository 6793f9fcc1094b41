"""Closed loop of a plant and a controller FMU as an SSP 1.0 archive, run by fmpy's SSP
runner (`fmpy.ssp.simulation.simulate_ssp`, fmpy 0.3.32).

The archive is written by `twolink ssp` (the project's one SSP writer,
`twolink_cosim::ssp`): `SystemStructure.ssd` (validated by fmpy against the SSP 1.0
schema), both FMUs under `resources/`, the connections by names (or `--connect`) and the
`--set` values as parameter bindings; every other parameter and the unconnected MPC
references keep their start values.

How the runner steps (read from its source): connector values start at 0.0 (not the
FMUs' start values or initial outputs); each FMU gets setupExperiment(start) and
enter/exitInitializationMode with no inputs set. Then, while t < stop (t += h, summed),
for each component in SSD order: set its input connectors, doStep(t, h), read its
output connectors; only after all have stepped are the connections copied. So it is
Jacobi, both links one macro step late: the plant steps over [t_k, t_k+1] with the
torque the MPC output at t_k while it still held q(t_k-1), and the very first step runs
the plant at tau = 0 and the MPC on q_meas = (0, 0). The step size is the
`step_size` argument only (no SSD `DefaultExperiment`/step is read).

What it records: one row per macro step, after the connections are copied, with every
connector (inputs too), labelled with the step's *start* time t_k but holding the
outputs at t_k+1; no row for t0. The plant's input connectors are recorded, so tau here
is `plant.tau1/tau2`, the torque the plant applies over the next step. This module
relabels each row to t_k+1, giving rows (t, q1(t), q2(t), tau applied from t) for
t = h, 2h, ..., like the other masters in tests/ (without their t0 row).

Consequence here: the first MPC move, computed from q_meas = (0, 0), saturates at
+-4000 N.m and the loop settles to 1e-3 rad at ~7 s instead of ~4.8 s; with the
connectors pre-set to the plant's initial q and the MPC's t0 torque the rows equal
`masters.plain_loop(order="jacobi")`. Since t is summed, the number of steps can
overshoot: h = 0.02 to 20 runs 1001 steps (last row t = 20.02).

`twolink simulate --coupling jacobi-from-zero` steps the same way (tests/test_ssp.py:
equal bit for bit at h = Ts).

Limitations found: connection `LinearTransformation`s are parsed but not applied; SSD
parameter bindings are parsed but ignored (only the `parameter_set` argument is
applied, so `parameter_set_of` turns the archive's bindings into that argument), and
applied with `value != 0.0` for Booleans (the text "false" becomes True, so the harness
passes a bool) and not at all for Strings (`set_value` raises "Unsupported type:
String"); an input connector must be connected (an unconnected one reuses the previous
connection's source or fails), hence only the connected variables are declared, and a
bound input (a controller's reference) is a binding, not a connector; FMI 3.0 FMUs are
not supported.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

_REPO = Path(__file__).resolve().parent.parent
TWOLINK = Path(os.environ.get("CARGO_TARGET_DIR", _REPO / "target")) / "release" / "twolink"


def build_ssp(plant_fmu: str, mpc_fmu: str, directory, stop: float = 20.0, settings=(), connect=()) -> str:
    """Write `closed_loop.ssp` into `directory` with `twolink ssp` and return its path.
    `settings`: `INSTANCE.NAME=VALUE` parameter bindings; `connect`: `A.x=B.y` wiring."""
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(str(directory), "closed_loop.ssp")
    args = [str(TWOLINK), "ssp", "--plant", plant_fmu, "--mpc", mpc_fmu, "--out", path, "--stop", repr(stop)]
    for s in settings:
        args += ["--set", s]
    for c in connect:
        args += ["--connect", c]
    subprocess.run(args, check=True, capture_output=True, text=True)
    return path


def parameter_set_of(ssp: str) -> ParameterSet:
    """The archive's inline parameter bindings as the `parameter_set` fmpy's runner
    applies (names prefixed with the component, as it expects). A Boolean's SSV text is
    given as a Python bool: the runner sets `value != 0.0`, which is True for the text
    "false" too."""
    parameters = ParameterSet(name="bindings")
    for component in read_ssd(ssp).system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    value = p.value in ("true", "1") if p.type == "Boolean" else p.value
                    parameters.parameters.append(
                        Parameter(name=f"{component.name}.{p.name}", type=p.type, value=value))
    return parameters


def run_ssp(ssp: str, step: float, stop: float) -> np.ndarray:
    """fmpy's runner on the archive with its bindings; its structured result."""
    return simulate_ssp(ssp, start_time=0.0, stop_time=stop, step_size=step, parameter_set=parameter_set_of(ssp))


def run_closed_loop(plant_fmu: str, mpc_fmu: str, step: float, stop: float, directory, settings=()) -> np.ndarray:
    """Rows (t, q1, q2, tau1, tau2) for t = step, 2*step, ... (see the module docstring)."""
    result = run_ssp(build_ssp(plant_fmu, mpc_fmu, directory, stop, settings), step, stop)
    return np.column_stack([result["time"] + step] +
                           [result[c] for c in ("plant.q1", "plant.q2", "plant.tau1", "plant.tau2")])
