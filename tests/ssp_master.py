"""Closed loop of the plant and MPC FMUs as an SSP 1.0 archive, run by fmpy's SSP runner
(`fmpy.ssp.simulation.simulate_ssp`, fmpy 0.3.32).

The archive holds `SystemStructure.ssd` (validated by fmpy against the SSP 1.0 schema)
and both FMUs under `resources/`; no parameter bindings, so every parameter and the
unconnected MPC references keep their start values.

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

Limitations found: connection `LinearTransformation`s are parsed but not applied; SSD
parameter bindings are parsed but ignored (only the `parameter_set` argument is
applied); an input connector must be connected (an unconnected one reuses the previous
connection's source or fails), hence only the connected variables are declared; FMI 3.0
FMUs are not supported.
"""

from __future__ import annotations

import os
import zipfile

import numpy as np
from fmpy.ssp.simulation import simulate_ssp

_SSD, _SSC = ("http://ssp-standard.org/SSP1/SystemStructureDescription",
              "http://ssp-standard.org/SSP1/SystemStructureCommon")
# (component, FMU file in resources/, [(connector, kind, unit)])
_COMPONENTS = [
    ("plant", "twolink_plant.fmu", [("tau1", "input", "N.m"), ("tau2", "input", "N.m"),
                                    ("q1", "output", "rad"), ("q2", "output", "rad")]),
    ("mpc", "twolink_mpc.fmu", [("q1_meas", "input", "rad"), ("q2_meas", "input", "rad"),
                                ("tau1", "output", "N.m"), ("tau2", "output", "N.m")]),
]
_CONNECTIONS = [("plant", "q1", "mpc", "q1_meas"), ("plant", "q2", "mpc", "q2_meas"),
                ("mpc", "tau1", "plant", "tau1"), ("mpc", "tau2", "plant", "tau2")]


def system_structure(stop: float) -> str:
    """The SSD text (SSP 1.0)."""
    comps = []
    for name, fmu, connectors in _COMPONENTS:
        cons = "".join(f'\n          <ssd:Connector name="{c}" kind="{k}"><ssc:Real unit="{u}"/></ssd:Connector>'
                       for c, k, u in connectors)
        comps.append(f'\n      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu}">\n        <ssd:Connectors>{cons}\n        </ssd:Connectors>'
                     f'\n      </ssd:Component>')
    links = "".join(f'\n      <ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" endConnector="{d}"/>'
                    for a, b, c, d in _CONNECTIONS)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="{_SSD}" xmlns:ssc="{_SSC}" version="1.0" name="twolink_closed_loop">
  <ssd:System name="closed_loop">
    <ssd:Elements>{"".join(comps)}
    </ssd:Elements>
    <ssd:Connections>{links}
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="rad"><ssc:BaseUnit rad="1"/></ssc:Unit>
    <ssc:Unit name="N.m"><ssc:BaseUnit kg="1" m="2" s="-2"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}"/>
</ssd:SystemStructureDescription>
"""


def build_ssp(plant_fmu: str, mpc_fmu: str, directory, stop: float = 20.0) -> str:
    """Write `twolink_closed_loop.ssp` into `directory` and return its path."""
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(str(directory), "twolink_closed_loop.ssp")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", system_structure(stop))
        zf.write(plant_fmu, "resources/twolink_plant.fmu")
        zf.write(mpc_fmu, "resources/twolink_mpc.fmu")
    return path


def run_closed_loop(plant_fmu: str, mpc_fmu: str, step: float, stop: float, directory) -> np.ndarray:
    """Rows (t, q1, q2, tau1, tau2) for t = step, 2*step, ... (see the module docstring)."""
    result = simulate_ssp(build_ssp(plant_fmu, mpc_fmu, directory, stop),
                          start_time=0.0, stop_time=stop, step_size=step)
    return np.column_stack([result["time"] + step] +
                           [result[c] for c in ("plant.q1", "plant.q2", "plant.tau1", "plant.tau2")])
