"""The Wood-Berry binary distillation column (R. K. Wood, M. W. Berry, "Terminal
composition control of a binary distillation column", Chem. Eng. Sci. 28, 1973), a 2 x 2
plant with four dead times (a plant this project did not shape):

    xD = 12.8 e^{-1 s}/(16.7 s + 1) R - 18.9 e^{-3 s}/(21.0 s + 1) S
    xB =  6.6 e^{-7 s}/(10.9 s + 1) R - 19.4 e^{-3 s}/(14.4 s + 1) S

inputs reflux `R` and steam `S` (deviations, lb/min), outputs the top and bottom
compositions `xD`, `xB` (deviations, mol%); the paper's minutes are seconds here. Each
channel is a first-order lag solved exactly over the communication step with its input
delayed by the dead time (a FIFO of the held inputs: exact when each dead time is a
multiple of the step, which do_step checks). At rest at zero. Sampled at 1 s the
minimal state-space order is 14 (delay lines of 7 and 3 samples on the inputs shared by
the channels, and four lags). Built in the tests with `pythonfmu build`.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status

# (output, input): (gain, time constant, dead time)
CHANNELS = {
    ("xD", "R"): (12.8, 16.7, 1.0),
    ("xD", "S"): (-18.9, 21.0, 3.0),
    ("xB", "R"): (6.6, 10.9, 7.0),
    ("xB", "S"): (-19.4, 14.4, 3.0),
}


class wood_berry(Fmi2Slave):
    author = "twolink tests"
    description = "Wood-Berry distillation column (2 x 2, dead times 1, 3, 7, 3 s), exact ZOH"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.R = 0.0
        self.S = 0.0
        self.xD = 0.0
        self.xB = 0.0
        self._lag = {}
        self._held = {}
        for name in ("R", "S"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("xD", "xB"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._lag = {key: 0.0 for key in CHANNELS}
        self._held = {}

    def do_step(self, current_time, step_size):
        inputs = {"R": self.R, "S": self.S}
        out = {"xD": 0.0, "xB": 0.0}
        for (y, u), (gain, tau, dead) in CHANNELS.items():
            steps = round(dead / step_size)
            if abs(steps * step_size - dead) > 1e-9:
                self.log(f"dead time {dead} s is not a multiple of the step {step_size} s", Fmi2Status.error)
                return False
            fifo = self._held.setdefault((y, u), [0.0] * steps)
            fifo.append(inputs[u])
            applied = fifo.pop(0)
            steady = gain * applied
            self._lag[(y, u)] = steady + (self._lag[(y, u)] - steady) * math.exp(-step_size / tau)
            out[y] += self._lag[(y, u)]
        self.xD, self.xB = out["xD"], out["xB"]
        return True
