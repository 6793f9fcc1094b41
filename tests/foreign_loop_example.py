"""The README's "Use it on your own FMU" example, run as written: five twolink commands
from a plant FMU we did not shape (tests/fmus/thermal_process.py with a 3 s dead time,
built with PythonFMU) to a tracking loop and its plot. Prints each command, then the
numbers the README quotes, and writes the plot to docs/foreign_loop.png.

    .venv/bin/python tests/foreign_loop_example.py        # after `cargo run --release -- package`
"""

import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from pythonfmu_plants import build

REPO = Path(__file__).resolve().parent.parent
TWOLINK = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release" / "twolink"

# The five commands of the README (`twolink` = the release binary), in a scratch directory
# holding thermal_process.fmu.
COMMANDS = [
    "twolink experiment --fmu thermal_process.fmu --inputs heater --outputs temperature"
    " --set dead_time=3 --set initial_temperature=30"
    " --excitation prbs --clock 10 --amplitude 10 --input-op 20 --step 1 --duration 600 -o id.csv",
    "twolink identify --data id.csv --inputs heater --outputs temperature --out model.json",
    "twolink package --mpc-model model.json --out-fmu mpc_thermal.fmu",
    "twolink simulate --plant thermal_process.fmu --mpc mpc_thermal.fmu --step 1 --steps 240"
    " --set plant.dead_time=3 --set plant.initial_temperature=30"
    " --set mpc.start_at_rest=true --set mpc.heater_start=20"
    " --set mpc.temperature_ref=50 --set mpc.heater_min=0 --set mpc.heater_max=100"
    " --set mpc.Np=40 --set mpc.Nu=5 -o loop.csv",
    "twolink plot --data loop.csv --panel temperature,temperature_ref --panel heater"
    " --title 'thermal process with 3 s dead time, MPC from twolink identify' -o loop.png",
]


def main():
    work = Path(tempfile.mkdtemp(prefix="foreign_loop_"))
    build("thermal_process", work)
    # The plant's Python: this interpreter (as an activated environment would give).
    env = dict(os.environ, TWOLINK_PYTHON=sys.executable)
    for cmd in COMMANDS:
        print("$", cmd)
        args = shlex.split(cmd)
        r = subprocess.run([str(TWOLINK), *args[1:]], cwd=work, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(r.stderr)
        print(r.stdout.strip())
    model = json.loads((work / "model.json").read_text())
    a, b, c = (np.array(model[k]) for k in ("a", "b", "c"))
    gain = (c @ np.linalg.solve(np.eye(len(a)) - a, b))[0, 0]
    loop = np.genfromtxt(work / "loop.csv", delimiter=",", names=True)
    t, temp, heater = loop["time"], loop["temperature"], loop["heater"]
    late = t >= 160
    outside = np.flatnonzero(np.abs(temp - 50) > 0.1)
    within = t[outside[-1] + 1] if len(outside) else t[0]  # within 0.1 degC from then on
    print()
    print(f"model order {len(a)}, validation fit {model['metrics']['validation']['fit_percent'][0]:.4f} %, "
          f"steady-state gain {gain:.6f} degC/W (plant: 0.5)")
    print(f"heater in [{heater.min():.3f}, {heater.max():.3f}] W, at 100 W for {np.sum(heater > 100 - 1e-6)} samples")
    print(f"temperature within 0.1 degC of 50 degC from t = {within:g} s; "
          f"max |error| from 160 s: {np.max(np.abs(temp[late] - 50)):.2e} degC")
    docs = REPO / "docs" / "foreign_loop.png"
    shutil.copy(work / "loop.png", docs)
    print(f"wrote {docs.relative_to(REPO)}")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
