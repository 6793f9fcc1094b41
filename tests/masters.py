"""Third-party co-simulation masters for the plant + MPC closed loop, as a user runs them.

- a plain fmpy `FMU2Slave` loop (`plain_loop`), in two call orders a hand-written
  master may use;
- fmu-manipulation-toolbox's container FMU (`build_container`, simulated by fmpy), in
  its parallel (Jacobi) and sequential (Gauss-Seidel) modes;
- Ecos (`ecos_master.run_closed_loop`).

Each returns or yields rows of (t, q1, q2, tau1, tau2), tau being the torque the plant
applies over the step from t.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import fmu_manipulation_toolbox
from fmu_manipulation_toolbox.assembly import AssemblyNode

from cosim_loop import Unit

PLANT, MPC = "twolink_plant.fmu", "twolink_mpc.fmu"
# Container outputs, and which inner FMU variable each one is.
CONTAINER_OUTPUTS = {"q1": (PLANT, "q1"), "q2": (PLANT, "q2"), "tau1": (MPC, "tau1"), "tau2": (MPC, "tau2")}
LINKS = [(PLANT, "q1", MPC, "q1_meas"), (PLANT, "q2", MPC, "q2_meas"),
         (MPC, "tau1", PLANT, "tau1"), (MPC, "tau2", PLANT, "tau2")]
# A diagnostic the container runtime logs with status fmi2Error while configuring its
# (unused here) Model-Exchange solver; every call still returns fmi2OK.
CONTAINER_RUNTIME_NOISE = {"Solver configure...."}

CONTAINER_RUNTIME = Path(fmu_manipulation_toolbox.__file__).parent / "resources" / "linux64" / "container.so"
needs_container_runtime = pytest.mark.skipif(
    not CONTAINER_RUNTIME.is_file(),
    reason=f"fmu-manipulation-toolbox ships no linux64 container runtime ({CONTAINER_RUNTIME} missing)",
)


def build_container(directory: Path, plant_fmu: str, mpc_fmu: str, name: str, sequential: bool,
                    step: float, plant_params=(), mpc_params=(), reference_inputs=False) -> Path:
    """Container of plant + MPC (declared in that order) with the closed-loop links and
    q1, q2, tau1, tau2 as outputs; the named parameters become container inputs
    (`plant.NAME`, `mpc.NAME`), and so do the references with `reference_inputs`.
    Built with the toolbox's Python API (the `fmucontainer` CLI builds the same
    `AssemblyNode` from a CSV/JSON description); internal step `step`."""
    directory.mkdir(parents=True, exist_ok=True)
    shutil.copy(plant_fmu, directory / PLANT)
    shutil.copy(mpc_fmu, directory / MPC)
    node = AssemblyNode(name, step_size=step, sequential=sequential,
                        auto_link=False, auto_input=False, auto_output=False)
    node.add_fmu(PLANT)
    node.add_fmu(MPC)
    for link in LINKS:
        node.add_link(*link)
    for exposed, (fmu, port) in CONTAINER_OUTPUTS.items():
        node.add_output(fmu, port, exposed)
    if reference_inputs:
        node.add_input("q1_ref", MPC, "q1_ref")
        node.add_input("q2_ref", MPC, "q2_ref")
    for p in mpc_params:
        node.add_input(f"mpc.{p}", MPC, p)
    for p in plant_params:
        node.add_input(f"plant.{p}", PLANT, p)
    node.make_fmu(directory)
    return directory / name


def plain_loop(plant_fmu: str, mpc_fmu: str, step: float, stop: float, order: str,
               plant_params=None, mpc_params=None, skip_unchanged=False) -> np.ndarray:
    """A hand-written fmpy loop, all parameters at their defaults unless given.

    order "feedthrough": at each t_k read the plant, set the MPC's measurements, read its
    torques, set them on the plant, then step both (the textbook sampled-data loop);
    order "jacobi": read every output first, then set every input, then step both (a
    master that ignores direct feed-through: the torque sees the measurement one
    communication step late). `skip_unchanged` sets an input only when its value changed,
    as some masters do. Rows (t, q1, q2, tau1, tau2)."""
    plant, mpc = Unit(plant_fmu, "plant"), Unit(mpc_fmu, "mpc")
    for unit, params in ((plant, plant_params), (mpc, mpc_params)):
        unit.slave.setupExperiment(startTime=0.0)
        for k, v in (params or {}).items():
            unit.set_param(k, repr(v))
        unit.slave.enterInitializationMode()
    for unit in (plant, mpc):
        unit.slave.exitInitializationMode()
    last_set: dict = {}

    def set_inputs(unit, names, values):
        if skip_unchanged:
            pairs = [(n, v) for n, v in zip(names, values) if last_set.get((unit.name, n)) != v]
        else:
            pairs = list(zip(names, values))
        if pairs:
            unit.slave.setReal([unit.vr[n] for n, _ in pairs], [v for _, v in pairs])
            last_set.update({(unit.name, n): v for n, v in pairs})

    def get(unit, *names):
        return unit.slave.getReal([unit.vr[n] for n in names])

    n = int(round(stop / step))
    rows = []
    try:
        for k in range(n + 1):
            t = k * step
            q = get(plant, "q1", "q2")
            if order == "feedthrough":
                set_inputs(mpc, ["q1_meas", "q2_meas"], q)
                tau = get(mpc, "tau1", "tau2")
            elif order == "jacobi":
                tau = get(mpc, "tau1", "tau2")
                set_inputs(mpc, ["q1_meas", "q2_meas"], q)
            else:
                raise ValueError(order)
            set_inputs(plant, ["tau1", "tau2"], tau)
            rows.append((t, *q, *tau))
            if k < n:
                plant.slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
                mpc.slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
    finally:
        plant.free()
        mpc.free()
    return np.array(rows)
