"""A pure integrator: the level of a tank filled by a pump against a constant draw-off
(a plant this project did not shape),

    area * d level/dt = inflow - demand,

input `inflow` (m3/s), output `level` (m), parameters `area` (2 m2), `demand` (0.2 m3/s)
and `initial_level` (2 m). No outflow depends on the level: every level is an
equilibrium under inflow = demand, and any other inflow makes the level ramp. Solved
exactly over each communication step with the inflow held. Built in the tests with
`pythonfmu build`.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class level_tank(Fmi2Slave):
    author = "twolink tests"
    description = "Tank level under a pump and a constant draw-off (pure integrator)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.inflow = 0.2
        self.level = 2.0
        self.area = 2.0
        self.demand = 0.2
        self.initial_level = 2.0
        self.register_variable(Real("inflow", causality=Fmi2Causality.input))
        self.register_variable(Real("level", causality=Fmi2Causality.output))
        for name in ("area", "demand", "initial_level"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.level = self.initial_level

    def do_step(self, current_time, step_size):
        self.level += step_size * (self.inflow - self.demand) / self.area
        return True
