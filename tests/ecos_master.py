"""Closed-loop co-simulation of the plant and MPC FMUs with Ecos (a third-party master).

Install: Debian `libtbb12` (libecosc.so links libtbb.so.12), then `pip install ecospy==0.7.2`.

Stepping scheme (Ecos 0.7.2, `fixed_step_algorithm`, the only one the Python/C API
creates): Jacobi, with the instances stepped in parallel on TBB threads. At each
macro step from t to t+h every instance, independently, flushes its pending inputs
(fmi2SetReal), calls fmi2DoStep(t, h) and reads its outputs (fmi2GetReal); only after
all have stepped are the connections copied (source output -> sink input) and set, so
both FMUs step over [t, t+h] with the other's outputs at t. Initialisation: setup-
experiment (no stop time) + enterInitializationMode for each instance, then the
parameter set, then set/get/transfer passes, then exitInitializationMode, a final
transfer and set. Ecos ignores every fmi2Status: an FMU error surfaces only as a
`[instance] fmi2Error ...` line at log level debug on native stdout, so this module
captures file descriptor 1 and raises `EcosFmuError` when such a line appears.

The MPC's torques feed through from q*_meas at a sample instant, so under this Jacobi
scheme the plant applies over [t_k, t_k+1] the torque the MPC outputs at t_k while
it still holds q(t_k-1); "tau1"/"tau2" returned here are that applied plant input (as
in the Rust master's CSV), not mpc.tau* read after q(t_k) was set.
"""

from __future__ import annotations

import ctypes
import os
import re
import tempfile
from contextlib import contextmanager

import numpy as np

# Ecos logs an FMU message as "[<instance name the FMU got: its .fmu path>] <status> <text>".
_FMU_ERROR = re.compile(r"\[([^\]]+)\] (fmi2Error|fmi2Fatal|fmi2Discard) (.*)")
_SIGNALS = {"q1": "plant::q1", "q2": "plant::q2", "tau1": "plant::tau1", "tau2": "plant::tau2"}
_CONNECTIONS = [
    ("plant::q1", "mpc::q1_meas"),
    ("plant::q2", "mpc::q2_meas"),
    ("mpc::tau1", "plant::tau1"),
    ("mpc::tau2", "plant::tau2"),
]


class EcosFmuError(RuntimeError):
    """An FMU returned fmi2Error/fmi2Fatal/fmi2Discard under Ecos."""


@contextmanager
def _native_stdout_to(path: str):
    """Send file descriptor 1 (where Ecos' spdlog logger writes) to `path`."""
    libc = ctypes.CDLL(None)
    libc.fflush(None)
    saved = os.dup(1)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.dup2(fd, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(fd)


def _parameter_set(instance: str, params: dict) -> dict:
    # Ecos maps Python float -> Real, int -> Integer (falling back to Real), bool, str.
    return {f"{instance}::{k}": v for k, v in params.items()}


def _check_applied(sim, name: str, value) -> None:
    """Read a parameter back: Ecos only logs a warning for an unknown name or type."""
    getters = {bool: [sim.get_bool], str: [sim.get_string], int: [sim.get_integer, sim.get_real]}
    got = None
    for get in getters.get(type(value), [sim.get_real]):
        try:
            got = get(name)
            break
        except Exception:  # "No <type> property <name> found!"
            pass
    if got != value:
        raise ValueError(f"parameter {name} = {value!r} was not applied (reads {got!r})")


def run_closed_loop(
    plant_fmu: str,
    mpc_fmu: str,
    step: float,
    stop: float,
    plant_params: dict,
    mpc_params: dict,
) -> dict[str, np.ndarray]:
    """Run plant <-> MPC from t = 0 to `stop` with a fixed step; one row per
    communication point, t = 0 included. Raises EcosFmuError on an FMU error."""
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    n_steps = int(round(stop / step))
    params = {**_parameter_set("plant", plant_params), **_parameter_set("mpc", mpc_params)}
    rows: list[list[float]] = []

    with tempfile.TemporaryDirectory() as tmp:
        log_path = os.path.join(tmp, "ecos.log")
        with _native_stdout_to(log_path), open(log_path, errors="replace") as log:

            def check(where: str) -> None:
                errors = [m.group(0) for m in map(_FMU_ERROR.search, log.read().splitlines()) if m]
                if errors:
                    raise EcosFmuError(f"{where}: " + "; ".join(errors))

            EcosLib.set_log_level("debug")  # FMU log messages are logged at debug
            try:
                with EcosSimulationStructure() as ss:
                    # Ecos resolves relative paths against the working directory.
                    ss.add_model("plant", os.path.abspath(plant_fmu))
                    ss.add_model("mpc", os.path.abspath(mpc_fmu))
                    for source, sink in _CONNECTIONS:
                        ss.make_real_connection(source, sink)
                    if params:
                        ss.add_parameter_set("initial", params)
                    with EcosSimulation(structure=ss, step_size=step) as sim:
                        if not sim.init(0.0, "initial" if params else None):
                            raise RuntimeError(EcosLib.get_last_error())
                        check("initialisation")
                        for name, value in params.items():
                            _check_applied(sim, name, value)
                        ids = list(_SIGNALS.values())
                        rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
                        for _ in range(n_steps):
                            t = sim.step(1)
                            check(f"step to t = {t:g}")
                            rows.append([t, *(sim.get_real(i) for i in ids)])
                        sim.terminate()
                        check("terminate")
            finally:
                EcosLib.set_log_level("info")  # spdlog's default

    data = np.asarray(rows, dtype=float)
    return {"time": data[:, 0], **{k: data[:, j + 1] for j, k in enumerate(_SIGNALS)}}


if __name__ == "__main__":
    import math
    import sys

    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "fmu")
    h = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
    res = run_closed_loop(
        os.path.join(root, "twolink_plant.fmu"),
        os.path.join(root, "twolink_mpc.fmu"),
        h,
        15.0,
        {"b1": 200.0, "b2": 100.0, "q1_0": -math.pi / 2, "q2_0": math.pi / 2 - 0.3},
        {"wdu1": 1e-3, "wdu2": 1e-3},
    )
    print(f"rows {len(res['time'])}, t_end {res['time'][-1]:.6g}")
    print(f"q1 err {res['q1'][-1] + math.pi / 2:.3e}, q2 err {res['q2'][-1] - math.pi / 2:.3e}")
    print(f"max|tau1| {np.abs(res['tau1']).max():.4g}, max|tau2| {np.abs(res['tau2']).max():.4g}")
