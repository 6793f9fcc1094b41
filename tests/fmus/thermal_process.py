"""A 1 x 1 first-order thermal process as a PythonFMU Co-Simulation FMU (a plant this
project did not shape): a heated body losing heat to its surroundings,

    time_constant * dT/dt = ambient + gain * heater - T,

solved exactly over each communication step with the heater held (zero-order hold):
T(t + h) = T_ss + (T(t) - T_ss) exp(-h / time_constant), T_ss = ambient + gain * u_eff,
where u_eff is the heater delayed by `dead_time` (default 0): a FIFO of the inputs held
over the last dead_time / h steps, exact when dead_time is a multiple of the step h
(do_step refuses other steps). Before t = 0 the process is at rest at
initial_temperature: the FIFO starts full of the heater that holds it there,
(initial_temperature - ambient) / gain.

`mode` is an Integer input (to test that experiments refuse non-Real variables);
`fail_after` makes do_step fail from that time on, logging why (to test that a failing
plant's log reaches the user). Built in the tests with `pythonfmu build -f thermal_process.py`.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class thermal_process(Fmi2Slave):
    author = "twolink tests"
    description = "First-order thermal process, exact zero-order-hold solution"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.heater = 0.0  # W
        self.mode = 0
        self.temperature = 20.0  # degC
        self.gain = 0.5  # degC / W
        self.time_constant = 30.0  # s
        self.ambient = 20.0  # degC
        self.initial_temperature = 20.0
        self.fail_after = 1e9  # s
        self.dead_time = 0.0  # s, a multiple of the communication step
        self._held = None  # FIFO of the heater values of the last dead_time / h steps
        self.register_variable(Real("heater", causality=Fmi2Causality.input))
        self.register_variable(Integer("mode", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("temperature", causality=Fmi2Causality.output))
        for name in ("gain", "time_constant", "ambient", "initial_temperature", "fail_after", "dead_time"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.temperature = self.initial_temperature
        self._held = None

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_after:
            self.log(f"heater element burnt out at t = {current_time}", Fmi2Status.error)
            return False
        delay_steps = round(self.dead_time / step_size)
        if abs(delay_steps * step_size - self.dead_time) > 1e-9 * max(1.0, self.dead_time):
            self.log(f"dead_time {self.dead_time} s is not a multiple of the step {step_size} s", Fmi2Status.error)
            return False
        if self._held is None:  # at rest at initial_temperature before t = 0
            self._held = [(self.initial_temperature - self.ambient) / self.gain] * delay_steps
        self._held.append(self.heater)
        applied = self._held.pop(0)  # the heater of delay_steps steps ago
        steady = self.ambient + self.gain * applied
        self.temperature = steady + (self.temperature - steady) * math.exp(-step_size / self.time_constant)
        return True
