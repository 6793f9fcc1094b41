"""An independent Python co-simulation master on fmpy's FMU2Slave, for comparing with
the Rust master (`twolink simulate`).

It implements the algorithm documented in `src/cosim/src/master.rs` from its
description, not from its code: instances are initialised in the given order
(setupExperiment with the stop time, enterInitializationMode for all, then
exitInitializationMode for all), and at every communication point t_k = t0 + k*h each
instance, in order, gets its inputs (connected inputs from the latest outputs, others
from sources) and its outputs are read (so a direct feed-through output is up to date
for the instances after it); then every instance steps from t_k with h and its outputs
are read again. One row per communication point including t0.
"""

from __future__ import annotations

import csv

import numpy as np
from fmpy.fmi2 import FMU2Slave

from unpack import unpacked


class Unit:
    """One FMU instance with name-based Real access."""

    def __init__(self, path: str, name: str):
        md, unzipdir = unpacked(path)
        self.name = name
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate()
        self.values: dict[str, float] = {}

    def set_param(self, name: str, text: str):
        t = self.types[name]
        vr = [self.vr[name]]
        if t == "Real":
            self.slave.setReal(vr, [float(text)])
        elif t in ("Integer", "Enumeration"):
            self.slave.setInteger(vr, [int(text)])
        elif t == "Boolean":
            self.slave.setBoolean(vr, [text in ("true", "1")])
        else:
            self.slave.setString(vr, [text])

    def read_outputs(self):
        vals = self.slave.getReal([self.vr[n] for n in self.outputs])
        self.values.update(zip(self.outputs, vals))

    def free(self):
        try:
            self.slave.terminate()
        finally:
            self.slave.freeInstance()


def run_loop(units, connections, sources, t0, h, n, record):
    """connections: {(unit, input): (unit, output)}; sources: {(unit, input): f(k, t)};
    record: [(label, unit, variable)]. Returns {label: np.array} plus 'time'."""
    by_name = {u.name: u for u in units}
    stop = t0 + n * h
    for u in units:
        u.slave.setupExperiment(startTime=t0, stopTime=stop)
        u.slave.enterInitializationMode()
    for u in units:
        u.slave.exitInitializationMode()
    for u in units:
        u.read_outputs()
    rows = {label: [] for label, _, _ in record}
    rows["time"] = []
    applied: dict[tuple[str, str], float] = {}
    for k in range(n + 1):
        t = t0 + k * h
        for u in units:
            names, vals = [], []
            for (un, inp), (src, out) in connections.items():
                if un == u.name:
                    names.append(inp)
                    vals.append(by_name[src].values[out])
            for (un, inp), fn in sources.items():
                if un == u.name:
                    names.append(inp)
                    vals.append(fn(k, t))
            if names:
                u.slave.setReal([u.vr[x] for x in names], vals)
                applied.update({(u.name, x): v for x, v in zip(names, vals)})
            u.read_outputs()
            for label, un, var in record:
                if un == u.name:
                    if var in u.values:
                        rows[label].append(u.values[var])
                    else:
                        rows[label].append(applied[(un, var)])
        for u in units:
            if k < n:
                u.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                u.read_outputs()
        rows["time"].append(t)
    return {k: np.array(v) for k, v in rows.items()}


def read_csv(path):
    """An fmpy-format CSV as {name: np.array}."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        data = np.array([[float(x) for x in row] for row in reader])
    return {name: data[:, i] for i, name in enumerate(header)}
