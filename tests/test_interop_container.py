"""Interoperability with a second, independent FMI tool chain: fmu-manipulation-toolbox.

Its *container* builder wraps the plant and MPC FMUs into one FMI 2.0 Co-Simulation FMU
whose C runtime (shipped in the wheel, `resources/linux64/container.so`) loads and steps
the inner FMUs; fmpy then simulates that container like any other FMU. Its checker
(`fmutool -check`: XSD schema + FMI 2.0 semantic rules) validates our model descriptions.

Container stepping semantics (read from the runtime's disassembly, `objdump -d
container.so`, functions `container_do_one_step_parallel` / `_sequential` /
`container_exit_initialization_mode`, and confirmed bit for bit by the replicas below):

* initialisation, in the builder's order (`container.txt`: a topological sort of the
  links; our loop plant -> MPC -> plant is cut before the first FMU declared, the plant):
  per FMU `setReal(linked inputs from the link buffer)`, `exitInitializationMode`,
  `getReal(linked outputs into the buffer)`; then the outputs of every FMU again;
* one container step, default ("parallel", MT off) mode = Jacobi: set the linked inputs
  of every FMU from the buffer, then `doStep` every FMU, then read every FMU's outputs;
* `-sequential` mode = Gauss-Seidel: per FMU in declaration order, set inputs, `doStep`,
  read outputs.

The runtime reads outputs only *after* `doStep`, never between setting an FMU's inputs
and stepping it. The MPC FMU's move at a sample instant depends directly on its inputs:
read at t_{k+1} right after its step, it is a provisional move computed from the
measurement of t_k; the MPC recomputes (and commits) the move when it gets q(t_{k+1})
before its next `doStep`, but the plant was already given the provisional one: the
applied torque sees the measurement one sample late. (`cosim_loop.run_loop` also reads
outputs only after `doStep`, so it is not the direct-feedthrough loop below either.)
The tests therefore compare the container with:

1. a replica of the container's exact FMI call sequence on fmpy's `FMU2Slave`: the same
   binaries get the same calls with the same values, so the trajectories must be equal;
   the stated bound is 1e-9 (rad, N.m), as for the Rust master, and in practice they
   agree bit for bit;
2. the direct-feedthrough loop (at each t_k: q(t_k) to the MPC, its move read and
   applied to the plant, then both step: the textbook sampled-data loop),
   qualitatively: both settle on the references; the one-sample delay makes them differ
   by up to a few 1e-2 rad in the transients (bound 0.05 rad, observed 0.031 rad) and
   by < 1e-3 rad at the end (observed 1.5e-4 rad).

Set-up (as in `test_paper_pipeline.py`): damped plant (b = 200, 100 N.m.s/rad, the
damping the packaged linear model was made with), started 0.3 rad below the elbow
set-point; references (-pi/2, pi/2) are container *inputs* driven by fmpy, stepping to
(-pi/2 + 0.15, pi/2 - 0.15) at t = 2 s; torque bounds tight enough to be reached in the
transients; weights at their defaults. 10 s at the controller's sample time Ts = 0.05 s.
"""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

import masters
from fmu_manipulation_toolbox.checker import OperationGenericCheck, OperationSemanticCheck
from fmu_manipulation_toolbox.operations import FMU

import reference_arm
from cosim_loop import Unit
from fmi_harness import capture_all

HALF_PI = math.pi / 2
TS = 0.05
N_STEPS = 200  # 10 s
T_REF_STEP = 2.0
REF0 = (-HALF_PI, HALF_PI)
REF1 = (-HALF_PI + 0.15, HALF_PI - 0.15)
PLANT_PARAMS = {"b1": 200.0, "b2": 100.0, "q1_0": -HALF_PI, "q2_0": HALF_PI - 0.3}
# Holding torques at REF1 are about (1434, 1177) N.m; the transients go beyond these
# bounds (they are met on several samples), the steady state is inside them.
MPC_PARAMS = {
    "tau1_min": 1100.0, "tau1_max": 1500.0,
    "tau2_min": 1100.0, "tau2_max": 1300.0,
}
PLANT, MPC = masters.PLANT, masters.MPC
OUTPUTS = masters.CONTAINER_OUTPUTS
LINKS = masters.LINKS
EXACT = 1e-9
needs_runtime = masters.needs_container_runtime


# --- fmpy's log routing ------------------------------------------------------------------
# fmpy's native logger proxy has one global callback; `fmi_harness` owns it for the whole
# session (see there) and `capture_all()` collects what every FMU logs inside a block.
fmu_log = capture_all


# --- building the container ----------------------------------------------------------------


def build_container(directory: Path, plant_fmu: str, mpc_fmu: str, name: str, sequential: bool) -> Path:
    """Container of plant + MPC with the closed-loop links, the references as inputs and
    the tuning used here as container parameters; internal step Ts."""
    return masters.build_container(directory, plant_fmu, mpc_fmu, name, sequential, TS,
                                   plant_params=PLANT_PARAMS, mpc_params=MPC_PARAMS,
                                   reference_inputs=True)


def reference_signal():
    """fmpy input table: REF0, stepping to REF1 at T_REF_STEP. The step sits on a
    communication point, so fmpy does not split the step there (an input event between
    points would make it call doStep with a shorter step) and applies REF1 from
    T_REF_STEP on (`after_event=True`)."""
    rows = [(0.0, *REF0), (T_REF_STEP, *REF0), (T_REF_STEP, *REF1), (N_STEPS * TS, *REF1)]
    return np.array(rows, dtype=[("time", float), ("q1_ref", float), ("q2_ref", float)])


def reference_at(k: int):
    return REF0 if k * TS < T_REF_STEP - 1e-9 else REF1


def simulate_container(path: Path):
    start_values = {**{f"plant.{k}": v for k, v in PLANT_PARAMS.items()},
                    **{f"mpc.{k}": v for k, v in MPC_PARAMS.items()}}
    with fmu_log() as messages:
        result = simulate_fmu(str(path), stop_time=N_STEPS * TS, step_size=TS, output_interval=TS,
                              start_values=start_values, input=reference_signal(),
                              output=list(OUTPUTS))
        log = list(messages)
    rows = np.column_stack([result[n] for n in ["time", *OUTPUTS]])
    return rows, log


# --- the fmpy loops ------------------------------------------------------------------------


def _units(plant_fmu, mpc_fmu):
    units = {PLANT: Unit(plant_fmu, "plant"), MPC: Unit(mpc_fmu, "mpc")}
    for u in units.values():
        u.slave.setupExperiment(startTime=0.0, stopTime=N_STEPS * TS)
    for k, v in PLANT_PARAMS.items():
        units[PLANT].set_param(k, repr(v))
    for k, v in MPC_PARAMS.items():
        units[MPC].set_param(k, repr(v))
    for u in units.values():
        u.slave.enterInitializationMode()
    return units


def _get(unit, *names):
    return unit.slave.getReal([unit.vr[n] for n in names])


def _set(unit, **values):
    unit.slave.setReal([unit.vr[n] for n in values], [float(v) for v in values.values()])


def _free(units):
    for u in units.values():
        u.free()


def container_replica(plant_fmu, mpc_fmu, sequential: bool):
    """The container runtime's call sequence (module docstring) on FMU2Slave. The link
    buffer starts at 0 (what the plant gets before its exitInitializationMode does not
    matter: its initial outputs do not depend on its torque inputs); the references reach
    the MPC before its doStep, as fmpy sets the container inputs before each step."""
    units = _units(plant_fmu, mpc_fmu)
    order = [PLANT, MPC]
    buffer = {(fmu, port): 0.0 for fmu, port, _, _ in LINKS}

    def set_inputs(fmu):
        _set(units[fmu], **{dst: buffer[(src, out)] for src, out, to, dst in LINKS if to == fmu})

    def get_outputs(fmu):
        names = [out for src, out, _, _ in LINKS if src == fmu]
        buffer.update({(fmu, n): v for n, v in zip(names, _get(units[fmu], *names))})

    _set(units[MPC], q1_ref=REF0[0], q2_ref=REF0[1])
    for fmu in order:
        set_inputs(fmu)
        units[fmu].slave.exitInitializationMode()
        get_outputs(fmu)
    for fmu in order:
        get_outputs(fmu)

    def row(k):
        return [k * TS, *(buffer[OUTPUTS[n]] for n in OUTPUTS)]

    rows = [row(0)]
    for k in range(N_STEPS):
        r = reference_at(k)
        _set(units[MPC], q1_ref=r[0], q2_ref=r[1])
        if sequential:
            for fmu in order:
                set_inputs(fmu)
                units[fmu].slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
                get_outputs(fmu)
        else:
            for fmu in order:
                set_inputs(fmu)
            for fmu in order:
                units[fmu].slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
            for fmu in order:
                get_outputs(fmu)
        rows.append(row(k + 1))
    _free(units)
    return np.array(rows)


def feedthrough_loop(plant_fmu, mpc_fmu):
    """Direct feedthrough: at each t_k the MPC gets q(t_k) and its move is read and
    applied to the plant before either FMU steps (the move applied is the one the MPC
    commits)."""
    units = _units(plant_fmu, mpc_fmu)
    plant, mpc = units[PLANT], units[MPC]
    for u in units.values():
        u.slave.exitInitializationMode()
    rows = []
    for k in range(N_STEPS + 1):
        q = _get(plant, "q1", "q2")
        r = reference_at(k)
        _set(mpc, q1_meas=q[0], q2_meas=q[1], q1_ref=r[0], q2_ref=r[1])
        tau = _get(mpc, "tau1", "tau2")
        rows.append([k * TS, *q, *tau])
        if k < N_STEPS:
            _set(plant, tau1=tau[0], tau2=tau[1])
            plant.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
            mpc.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    _free(units)
    return np.array(rows)


# --- tests ---------------------------------------------------------------------------------

# A diagnostic the runtime logs with status fmi2Error while configuring its (unused here)
# Model-Exchange solver; every call still returns fmi2OK (fmpy would raise otherwise).
RUNTIME_NOISE = masters.CONTAINER_RUNTIME_NOISE


@needs_runtime
@pytest.mark.parametrize("sequential", [False, True], ids=["parallel", "sequential"])
def test_container_closed_loop_matches_replica_and_tracks(plant_fmu, mpc_fmu, tmp_path, sequential):
    mode = "sequential" if sequential else "parallel"
    container = build_container(tmp_path, plant_fmu, mpc_fmu, f"loop_{mode}.fmu", sequential)
    with zipfile.ZipFile(container) as z:
        names = set(z.namelist())
        txt = z.read("resources/container.txt").decode()
    assert {f"binaries/linux64/loop_{mode}.so", "resources/00/binaries/linux64/twolink_plant.so",
            "resources/01/binaries/linux64/twolink_mpc.so", "resources/01/resources/model.json"} <= names
    flags, step = txt.splitlines()[2], float(txt.splitlines()[4])
    assert flags == ("0 0 1" if sequential else "0 0 0") and step == TS

    got, log = simulate_container(container)
    errors = [m for s, _, m in log if s >= 3 and m not in RUNTIME_NOISE]
    assert errors == [], errors
    assert any(f"Container use {mode.upper()} mode" in m for _, _, m in log), log

    assert got.shape == (N_STEPS + 1, 5)
    assert np.allclose(got[:, 0], TS * np.arange(N_STEPS + 1), rtol=0, atol=1e-12)
    assert np.all(np.isfinite(got))

    # Torque bounds hold on every sample (the MPC projects onto them; 1e-9 N.m) and are
    # reached in the transients (so the check is not vacuous).
    tau = got[:, 3:5]
    lo = np.array([MPC_PARAMS["tau1_min"], MPC_PARAMS["tau2_min"]])
    hi = np.array([MPC_PARAMS["tau1_max"], MPC_PARAMS["tau2_max"]])
    assert np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9), (tau.min(axis=0), tau.max(axis=0))
    at_bound = np.sum((tau <= lo + 1e-6) | (tau >= hi - 1e-6))
    assert at_bound >= 3, at_bound

    # Same FMI calls on the same binaries from Python: equal to round-off.
    replica = container_replica(plant_fmu, mpc_fmu, sequential)
    err = np.max(np.abs(replica - got), axis=0)
    assert np.all(err <= EXACT), f"max |container - replica| per column (t, q1, q2, tau1, tau2): {err}"

    # The arm moves to the references: 0.3 rad initial elbow error, shrinking before
    # the reference step; after it, within 5e-3 rad (mean of the last second; observed
    # 3.0e-3 with the packaged identified model) of REF1, 0.15 rad away from REF0 on each
    # joint. The last few mrad go slowly (time constant ~2 min): the identified model has
    # a pole next to z = 1 (joint 2 has no gravity stiffness at q*), which the default
    # output-disturbance estimator can hardly tell from the disturbance itself; the
    # estimator's noise variances do not change that (checked: 1 … 1e-6).
    k_step = int(round(T_REF_STEP / TS))
    assert abs(got[0, 2] - REF0[1]) == pytest.approx(0.3, abs=1e-12)
    # Before the reference step the elbow has crossed q* and overshot (observed 0.134 rad
    # above it: the bounds leave 123 N.m above the holding torque to brake link 2).
    assert abs(got[k_step, 2] - REF0[1]) < 0.2
    last = int(round(1.0 / TS))
    for j in (0, 1):
        e = abs(np.mean(got[-last:, 1 + j]) - REF1[j])
        assert e < 5e-3, f"joint {j + 1}: error {e:g} rad over the last second"
    # At (near) rest the torque is the holding torque G(q) of the plant's dynamics
    # (independent Python model; observed within 0.1 N.m; bound 1 N.m).
    arm = reference_arm.ArmParams(b1=PLANT_PARAMS["b1"], b2=PLANT_PARAMS["b2"])
    g_end = reference_arm.holding_torque(arm, got[-1, 1:3])
    assert np.max(np.abs(got[-1, 3:5] - g_end)) < 1.0, (got[-1, 3:5], g_end)

    # Against the direct-feedthrough loop: same end point, transients apart by the
    # container's one-sample measurement delay (a real difference, not round-off).
    direct = feedthrough_loop(plant_fmu, mpc_fmu)
    dq = np.max(np.abs(direct[:, 1:3] - got[:, 1:3]))
    assert 1e-4 < dq < 0.05, dq
    assert np.max(np.abs(np.mean(direct[-last:, 1:3], axis=0) - np.mean(got[-last:, 1:3], axis=0))) < 1e-3
    for j in (0, 1):
        assert abs(np.mean(direct[-last:, 1 + j]) - REF1[j]) < 5e-3


def _check(fmu_path: str):
    """Run the toolbox's two checkers; returns (FMI version it validates against the XSD
    schema or None, semantic errors, ERROR records the checkers logged)."""
    records = []

    class Grab(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.ERROR:
                records.append(record.getMessage())

    handler = Grab()
    toolbox_logger = logging.getLogger("fmu_manipulation_toolbox")
    toolbox_logger.addHandler(handler)
    try:
        generic, semantic = OperationGenericCheck(), OperationSemanticCheck()
        with FMU(fmu_path) as fmu:
            fmu.apply_operation(generic)
            fmu.apply_operation(semantic)
    finally:
        toolbox_logger.removeHandler(handler)
    return generic.compliant_with_version, semantic.errors, records


def _fmutool_check(fmu_path: str) -> subprocess.CompletedProcess:
    """The toolbox's command line: `fmutool -input X -check` (exit status 0: compliant,
    7: the checkers logged errors)."""
    fmutool = Path(sys.executable).parent / "fmutool"
    return subprocess.run([str(fmutool), "-input", fmu_path, "-check"],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("which", ["plant", "mpc"])
def test_toolbox_checker_accepts_our_fmus(plant_fmu, mpc_fmu, which):
    path = plant_fmu if which == "plant" else mpc_fmu
    version, semantic_errors, logged = _check(path)
    assert version == "2.0"
    assert semantic_errors == []
    assert logged == []
    cli = _fmutool_check(path)
    assert cli.returncode == 0, cli.stdout + cli.stderr
    assert "No semantic error against the FMI-2 standard." in cli.stdout + cli.stderr


def test_toolbox_checker_catches_a_broken_copy(plant_fmu, tmp_path):
    """Negative control: the same plant FMU with two FMI 2.0 violations in its
    modelDescription.xml (a duplicated variable name; an input with initial="exact",
    which §2.2.7 forbids) must be rejected, so the passing checks above mean something."""
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(plant_fmu) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                xml = data.decode()
                assert xml.count('name="q2_0"') == 1 and 'name="tau1"' in xml
                xml = xml.replace('name="q2_0"', 'name="q1_0"')
                xml = xml.replace('causality="input" variability="continuous"',
                                  'causality="input" variability="continuous" initial="exact"', 1)
                data = xml.encode()
            zout.writestr(item, data)
    version, semantic_errors, logged = _check(str(broken))
    text = "\n".join(semantic_errors)
    assert "q1_0" in text, text
    assert "tau1" in text, text
    assert len(semantic_errors) >= 2 and logged
    cli = _fmutool_check(str(broken))
    assert cli.returncode == 7, cli.stdout + cli.stderr
