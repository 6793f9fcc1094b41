"""The quadruple tank of K. H. Johansson, "The quadruple-tank process: a multivariable
laboratory process with an adjustable zero", IEEE Trans. Control Syst. Technol. 8(3),
2000, as a PythonFMU Co-Simulation FMU (a 2 x 2 plant this project did not shape).

Two pumps (voltages v1, v2) fill four tanks; valve ratios gamma1, gamma2 split each pump's
flow between a lower tank and the upper tank above the other one:

    A1 dh1/dt = -a1 sqrt(2 g h1) + a3 sqrt(2 g h3) + gamma1 k1 v1
    A2 dh2/dt = -a2 sqrt(2 g h2) + a4 sqrt(2 g h4) + gamma2 k2 v2
    A3 dh3/dt = -a3 sqrt(2 g h3) + (1 - gamma2) k2 v2
    A4 dh4/dt = -a4 sqrt(2 g h4) + (1 - gamma1) k1 v1

Parameters: the paper's Table I and its non-minimum-phase operating point P-
(gamma1 = 0.43, gamma2 = 0.34, so gamma1 + gamma2 < 1: a multivariable zero in the right
half plane; k1 = 3.14, k2 = 3.29 cm^3/(V s); v = 3.15 V; levels in cm). Outputs are the
lower levels h1, h2 (cm).

Over each communication step the pump voltages are held (zero-order hold) and the
levels integrated by classical RK4 with `substeps` fixed substeps (default 10: 0.5 s for
the 5 s step of the tests; the fastest time constant is 39 s). Accuracy, measured
against scipy's Radau at rtol = atol = 1e-12 over 600 s of 5 s steps with a random
staircase of voltages in [0, 6] V: max level error 6e-9 cm (`python3 quadruple_tank.py`
prints it). A level is clipped at 0 after each substep (a tank cannot hold a negative
volume), and the outflow uses max(h, 0).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

G = 981.0  # cm/s^2
AREA = (28.0, 32.0, 28.0, 32.0)  # cross sections A1..A4 (cm^2)
OUTLET = (0.071, 0.057, 0.071, 0.057)  # outlet holes a1..a4 (cm^2)


def derivatives(h, v1, v2, k1, k2, gamma1, gamma2):
    """dh/dt of the four levels (cm/s)."""
    q = [a * math.sqrt(2.0 * G * max(x, 0.0)) for a, x in zip(OUTLET, h)]
    return (
        (-q[0] + q[2] + gamma1 * k1 * v1) / AREA[0],
        (-q[1] + q[3] + gamma2 * k2 * v2) / AREA[1],
        (-q[2] + (1.0 - gamma2) * k2 * v2) / AREA[2],
        (-q[3] + (1.0 - gamma1) * k1 * v1) / AREA[3],
    )


def rk4_step(h, dt, substeps, *args):
    """Levels after dt with the inputs held: `substeps` RK4 substeps, clipped at 0."""
    s = dt / substeps
    for _ in range(substeps):
        k1 = derivatives(h, *args)
        k2 = derivatives([x + 0.5 * s * d for x, d in zip(h, k1)], *args)
        k3 = derivatives([x + 0.5 * s * d for x, d in zip(h, k2)], *args)
        k4 = derivatives([x + s * d for x, d in zip(h, k3)], *args)
        h = [max(0.0, x + s / 6.0 * (a + 2.0 * b + 2.0 * c + d)) for x, a, b, c, d in zip(h, k1, k2, k3, k4)]
    return h


def steady_levels(v1, v2, k1=3.14, k2=3.29, gamma1=0.43, gamma2=0.34):
    """The equilibrium levels (h1, h2, h3, h4) for constant pump voltages (closed form:
    each tank's outflow equals its inflow)."""
    inflow = (
        gamma1 * k1 * v1 + (1.0 - gamma2) * k2 * v2,
        gamma2 * k2 * v2 + (1.0 - gamma1) * k1 * v1,
        (1.0 - gamma2) * k2 * v2,
        (1.0 - gamma1) * k1 * v1,
    )
    return tuple((f / a) ** 2 / (2.0 * G) for f, a in zip(inflow, OUTLET))


class quadruple_tank(Fmi2Slave):
    author = "twolink tests"
    description = "Johansson's quadruple-tank process (non-minimum-phase setting), RK4"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v1 = 3.15  # V
        self.v2 = 3.15
        self.k1 = 3.14  # cm^3 / (V s)
        self.k2 = 3.29
        self.gamma1 = 0.43
        self.gamma2 = 0.34
        self.substeps = 10
        self.h1_0, self.h2_0, self.h3_0, self.h4_0 = steady_levels(3.15, 3.15)
        self.h1, self.h2, self.h3, self.h4 = self.h1_0, self.h2_0, self.h3_0, self.h4_0
        for name in ("v1", "v2"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("h1", "h2", "h3", "h4"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        for name in ("k1", "k2", "gamma1", "gamma2", "h1_0", "h2_0", "h3_0", "h4_0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Integer("substeps", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.h1, self.h2, self.h3, self.h4 = self.h1_0, self.h2_0, self.h3_0, self.h4_0

    def do_step(self, current_time, step_size):
        h = rk4_step([self.h1, self.h2, self.h3, self.h4], step_size, max(1, int(self.substeps)),
                     self.v1, self.v2, self.k1, self.k2, self.gamma1, self.gamma2)
        self.h1, self.h2, self.h3, self.h4 = h
        return True


if __name__ == "__main__":
    # The accuracy figure of the docstring.
    import numpy as np
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(1)
    h = list(steady_levels(3.15, 3.15))
    exact = np.array(h)
    worst = 0.0
    for k in range(120):
        v = rng.uniform(0.0, 6.0, 2)
        args = (v[0], v[1], 3.14, 3.29, 0.43, 0.34)
        h = rk4_step(h, 5.0, 10, *args)
        sol = solve_ivp(lambda t, x: derivatives(x, *args), (0.0, 5.0), exact, method="Radau",
                        rtol=1e-12, atol=1e-12)
        exact = sol.y[:, -1]
        worst = max(worst, float(np.max(np.abs(np.array(h) - exact))))
    print(f"max level error of RK4 (10 substeps of 0.5 s) vs Radau over 600 s: {worst:.1e} cm")
