"""A small FMI 2.0 harness over fmpy's FMU2Slave that records the FMU's log messages.

Used by the pytest files; each call goes through fmpy, so an error status raises
fmpy's FMICallException and the message the FMU logged is in `slave.messages`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy import calloc, free
from fmpy.logging import addLoggerProxy
from ctypes import byref
import itertools
from contextlib import contextmanager

from unpack import unpacked

__all__ = ["Slave", "FMICallException", "unpacked", "capture_all", "logging_callbacks"]


# fmpy's native logging proxy keeps one global pointer to the *last registered* Python
# logger, and every FMU instantiated through fmpy logs through that proxy. A per-instance
# callback would dangle (and crash the interpreter) once its owner is garbage-collected,
# so this module owns the proxy for the whole session: one callback, alive as long as the
# interpreter, dispatching by instance name (and to `capture_all()` blocks).
_SINKS: dict = {}
_CAPTURE_ALL: list = []
_KEEP_ALIVE: list = []


def _dispatch(env, name, status, category, message):
    entry = (int(status), category.decode(errors="replace"), message.decode(errors="replace"))
    sink = _SINKS.get(name.decode(errors="replace"))
    if sink is not None:
        sink.append(entry)
    for collected in _CAPTURE_ALL:
        collected.append(entry)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


def _callbacks():
    """A callback struct routed to `_dispatch`. `addLoggerProxy` leaves a struct that
    already holds the proxy alone, so each (re-)registration takes a fresh struct; this
    also reclaims the proxy if other code re-routed it."""
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    _KEEP_ALIVE.append(callbacks)
    return callbacks


_callbacks()
_COUNTER = itertools.count()


def logging_callbacks():
    """Callbacks for an fmpy instance made outside `Slave` (e.g. an `FMU2Model`): its
    messages reach `capture_all()` blocks (and the sink of its instance name, if any)."""
    return _callbacks()


@contextmanager
def capture_all():
    """Collect (status, category, message) of every FMU logging through fmpy (e.g. inside
    `simulate_fmu`) while the block runs."""
    collected: list = []
    _callbacks()
    _CAPTURE_ALL.append(collected)
    try:
        yield collected
    finally:
        _CAPTURE_ALL.remove(collected)


@dataclass
class Slave:
    """One instance of an FMU with name-based access and captured log messages."""

    fmu: str
    instance_name: str = "instance"
    logging_on: bool = False
    messages: list = field(default_factory=list)

    def __post_init__(self):
        md, unzipdir = unpacked(self.fmu)
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.variables = {v.name: v for v in md.modelVariables}
        # A unique name per instance routes its messages to its own list.
        self.instance_name = f"{self.instance_name}-{next(_COUNTER)}"
        _SINKS[self.instance_name] = self.messages
        self.raw = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=self.instance_name,
        )
        self._callbacks = _callbacks()
        self.raw.instantiate(callbacks=self._callbacks, loggingOn=self.logging_on)

    def log_text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)

    # --- convenience -------------------------------------------------------------------
    def set(self, **values):
        names = list(values)
        self.raw.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def get(self, *names):
        return self.raw.getReal([self.vr[n] for n in names])

    def initialize(self, start_time=0.0, stop_time=None, **parameters):
        self.raw.setupExperiment(startTime=start_time, stopTime=stop_time)
        if parameters:
            self.set(**parameters)
        self.raw.enterInitializationMode()
        self.raw.exitInitializationMode()

    def free(self):
        self.raw.freeInstance()
