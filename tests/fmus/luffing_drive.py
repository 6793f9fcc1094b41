"""A 2 x 2 crane drive named as a Modelica tool would export it (a plant this project did
not shape, with FMI 2.0 structured names): two motor voltages drive the boom's luffing
rate and the hoist drum's speed through coupled first-order lags,

    tau_i d w_i/dt = -w_i + sum_j drive.gain[i,j] * motor.v[j],

outputs `der(boom.angle[1])` (the luffing rate, rad/s) and `drum.speed[1,2]` (drum 2 of
winch 1, rad/s), inputs `motor.v[1]`, `motor.v[2]` (V), parameters `drive.gain[i,j]` and
`drive.tau[i]`. Solved exactly over each communication step with the voltages held
(zero-order hold): w_i(t + h) = s_i + (w_i(t) - s_i) exp(-h / tau_i), s = G v (numpy).
At rest at zero speed under zero voltage. Built in the tests with `pythonfmu build`.
"""

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

INPUTS = ("motor.v[1]", "motor.v[2]")
OUTPUTS = ("der(boom.angle[1])", "drum.speed[1,2]")
GAIN = {"drive.gain[1,1]": 0.8, "drive.gain[1,2]": 0.2, "drive.gain[2,1]": -0.3, "drive.gain[2,2]": 1.0}
TAU = {"drive.tau[1]": 4.0, "drive.tau[2]": 2.5}


class luffing_drive(Fmi2Slave):
    author = "twolink tests"
    description = "Coupled 2 x 2 crane drive with structured variable names, exact ZOH"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values = {name: 0.0 for name in INPUTS + OUTPUTS}
        self.values.update(GAIN)
        self.values.update(TAU)

        def access(name):
            return dict(getter=lambda: self.values[name],
                        setter=lambda v: self.values.__setitem__(name, float(v)))

        for name in INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input, **access(name)))
        for name in OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output, **access(name)))
        for name in (*GAIN, *TAU):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, **access(name)))

    def do_step(self, current_time, step_size):
        v = self.values
        gain = np.array([[v["drive.gain[1,1]"], v["drive.gain[1,2]"]],
                         [v["drive.gain[2,1]"], v["drive.gain[2,2]"]]])
        tau = np.array([v["drive.tau[1]"], v["drive.tau[2]"]])
        steady = gain @ np.array([v[u] for u in INPUTS])
        w = np.array([v[y] for y in OUTPUTS])
        w = steady + (w - steady) * np.exp(-step_size / tau)
        for y, value in zip(OUTPUTS, w):
            v[y] = float(value)
        return True
