"""Plant FMUs of other shapes, built in the tests with PythonFMU (pip `pythonfmu`) from
`tests/fmus/*.py`, and `twolink` run on them as a user runs it.

A PythonFMU binary runs Python inside the process that loads it. fmpy (a Python
process) runs it as is; `twolink` loads the interpreter of `$TWOLINK_PYTHON` (else
`$VIRTUAL_ENV/bin/python`, else `python3` on PATH) and its module path itself
(`twolink_fmi_import::python_runtime`), so `run_twolink` points TWOLINK_PYTHON at this
interpreter, whose environment has numpy and pythonfmu.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCES = HERE / "fmus"
# The interpreter's shared library, for the LD_PRELOAD recipe (and to skip where a
# Python has none: a static build cannot be loaded into another program).
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("LDLIBRARY") or "")


def build(source: str, directory) -> Path:
    """`pythonfmu build -f tests/fmus/<source>.py` into `directory`; the .fmu path."""
    pythonfmu = Path(sys.executable).parent / "pythonfmu"
    subprocess.run([str(pythonfmu), "build", "-f", str(SOURCES / f"{source}.py"), "-d", str(directory)],
                   check=True, capture_output=True)
    return Path(directory) / f"{source}.fmu"


def run_twolink(twolink_bin, *args, env=None, check=True):
    """`twolink ARGS` with this interpreter as the plants' Python (see the module docs)."""
    environment = {**os.environ, "TWOLINK_PYTHON": sys.executable, **(env or {})}
    r = subprocess.run([twolink_bin, *map(str, args)], capture_output=True, text=True, env=environment)
    if check:
        assert r.returncode == 0, f"twolink {' '.join(map(str, args))}:\n{r.stderr}"
    return r


def read_columns(path) -> dict:
    """An fmpy-format CSV as {column name: array}, the names exactly as in the header
    (structured names such as `'der(x)'.ref` included)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}
