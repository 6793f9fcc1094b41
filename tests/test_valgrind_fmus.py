"""Both FMU binaries under valgrind: a plain C host
(tests/valgrind/fmu_host.c) dlopens each library, runs a short simulation with FMU
states (intact and corrupted), NaN input, a wrong communication point and a foreign
instance pointer (freed heap memory), frees the instance and dlcloses the library —
a few dozen times (`CASES`). valgrind must report 0 bytes definitely lost and 0 errors (no invalid
read or write): `--error-exitcode` fails the run on either.

Run alone: `.venv/bin/pytest tests/test_valgrind_fmus.py -q -s` (prints the figures).
"""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fmi_harness import unpacked

HOST_SOURCE = Path(__file__).parent / "valgrind" / "fmu_host.c"
# (fmu fixture, input, output, input value, steps per cycle, dlopen/dlclose cycles,
# Integer parameters): valgrind runs some 50 times slower, so the MPC runs short
# horizons (the code paths are the same) to keep the whole file near a minute.
CASES = {
    "plant": ("plant_fmu", "tau1", "q1", 500.0, 20, 24, {}),
    "mpc": ("mpc_fmu", "q1_meas", "tau1", -1.5, 6, 12, {"Np": 10, "Nu": 2}),
}


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    assert shutil.which("valgrind"), "valgrind is missing: run tests/setup.sh"
    exe = tmp_path_factory.mktemp("valgrind") / "fmu_host"
    subprocess.run(
        ["gcc", "-O1", "-g", "-Wall", "-Wno-use-after-free", "-o", str(exe), str(HOST_SOURCE), "-ldl"],
        check=True,
    )
    return str(exe)


def run_under_valgrind(host, fmu, input_name, output_name, value, steps, cycles, integers):
    md, unzipdir = unpacked(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    library = Path(unzipdir) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    resources = (Path(unzipdir) / "resources").as_uri()
    done = subprocess.run(
        [
            "valgrind",
            "--leak-check=full",
            "--show-leak-kinds=definite",
            "--errors-for-leak-kinds=definite",
            "--error-exitcode=99",
            "--keep-debuginfo=yes",  # name the frames of a library already dlclosed
            host,
            str(library),
            resources,
            md.guid,
            str(cycles),
            str(steps),
            str(vr[input_name]),
            str(vr[output_name]),
            str(value),
            *[str(x) for name, v in integers.items() for x in (vr[name], v)],
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return done


def figures(stderr):
    lost = re.search(r"definitely lost: ([\d,]+) bytes in ([\d,]+) blocks", stderr)
    errors = re.search(r"ERROR SUMMARY: ([\d,]+) errors", stderr)
    assert errors, stderr[-2000:]
    number = lambda m, i: int(m.group(i).replace(",", "")) if m else 0
    # With nothing lost at all valgrind prints "All heap blocks were freed" instead.
    return number(lost, 1), number(errors, 1)


@pytest.mark.parametrize("name", list(CASES))
def test_dlopen_dlclose_cycles_lose_nothing_and_read_nothing_invalid(request, host, name):
    fixture, input_name, output_name, value, steps, cycles, integers = CASES[name]
    fmu = request.getfixturevalue(fixture)
    done = run_under_valgrind(host, fmu, input_name, output_name, value, steps, cycles, integers)
    lost, errors = figures(done.stderr)
    print(f"\n{name}: {cycles} dlopen/dlclose cycles: {done.stdout.strip()}; "
          f"definitely lost {lost} bytes, {errors} valgrind errors")
    assert done.returncode == 0, done.stdout + done.stderr[-4000:]
    assert lost == 0 and errors == 0, done.stderr[-4000:]
