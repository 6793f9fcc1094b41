"""Print the default-pair closed loop (both FMUs at their defaults) under every master
the tests use, as a markdown table: when the arm is within 1e-3 rad of q* for good, the
largest error after 15 s, the error at 20 s and the largest torque.

    .venv/bin/python tests/default_pair_table.py      # after `cargo run --release -- package`

`test_default_pair.py` asserts on the same runs; this script only reports them.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ecos_master  # noqa: E402
import masters  # noqa: E402
import ssp_master  # noqa: E402

FMU_DIR = Path(__file__).resolve().parent.parent / "target" / "fmu"
PLANT, MPC = str(FMU_DIR / "twolink_plant.fmu"), str(FMU_DIR / "twolink_mpc.fmu")
Q_STAR = np.array([-math.pi / 2, math.pi / 2])
STOP = 20.0


def row(name: str, rows: np.ndarray) -> str:
    t = rows[:, 0]
    err = np.max(np.abs(rows[:, 1:3] - Q_STAR), axis=1)
    settled = next(t[i] for i in range(len(t)) if np.all(err[i:] < 1e-3))
    return (f"| {name} | {settled:.2f} | {np.max(err[t >= 15 - 1e-9]):.1e} | {err[-1]:.1e} | "
            f"{np.max(np.abs(rows[:, 3:])):.0f} |")


def main():
    print("| master | within 1e-3 rad of q* from (s) | max error after 15 s (rad) | error at 20 s (rad) | max abs torque (N.m) |")
    print("|---|---|---|---|---|")
    for order in ("feedthrough", "jacobi"):
        for h in (0.05, 0.02, 0.1):
            print(row(f"fmpy loop, {order}, h = {h}", masters.plain_loop(PLANT, MPC, h, STOP, order)))
    for sequential in (False, True):
        path = masters.build_container(Path(tempfile.mkdtemp()), PLANT, MPC, "pair.fmu", sequential, 0.05)
        r = simulate_fmu(str(path), stop_time=STOP, step_size=0.05, output_interval=0.05,
                         output=list(masters.CONTAINER_OUTPUTS))
        rows = np.column_stack([r[n] for n in ["time", *masters.CONTAINER_OUTPUTS]])
        print(row("container " + ("sequential" if sequential else "parallel") + ", h = 0.05", rows))
    for h in (0.05, 0.02, 0.1):
        g = ecos_master.run_closed_loop(PLANT, MPC, h, STOP, {}, {})
        print(row(f"Ecos, h = {h}", np.column_stack([g[n] for n in ["time", "q1", "q2", "tau1", "tau2"]])))
    for h in (0.05, 0.1):
        print(row(f"fmpy SSP runner, h = {h}", ssp_master.run_closed_loop(PLANT, MPC, h, STOP, Path(tempfile.mkdtemp()))))


if __name__ == "__main__":
    main()
