"""Shared pytest fixtures: build and package the FMUs once per test session.

`cargo run --release -- package` writes target/fmu/*.fmu; set TWOLINK_SKIP_PACKAGE=1 to
use what is already there (CI packages once before running pytest).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
FMU_DIR = TARGET / "fmu"
TWOLINK = TARGET / "release" / "twolink"


def _package():
    if os.environ.get("TWOLINK_SKIP_PACKAGE") == "1":
        return
    subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--", "package"],
        cwd=REPO,
        check=True,
    )


@pytest.fixture(scope="session")
def packaged():
    """Package all FMUs once; returns the directory holding the .fmu files."""
    _package()
    return FMU_DIR


@pytest.fixture(scope="session")
def plant_fmu(packaged):
    path = packaged / "twolink_plant.fmu"
    assert path.exists(), f"{path} missing after packaging"
    return str(path)


@pytest.fixture(scope="session")
def mpc_fmu(packaged):
    path = packaged / "twolink_mpc.fmu"
    assert path.exists(), f"{path} missing after packaging"
    return str(path)


@pytest.fixture(scope="session")
def plant3_fmu(packaged):
    """The plant as FMI 3.0 (`fmi3/`: the same binary as the FMI 2.0 archive)."""
    path = packaged / "fmi3" / "twolink_plant.fmu"
    assert path.exists(), f"{path} missing after packaging"
    return str(path)


@pytest.fixture(scope="session")
def mpc3_fmu(packaged):
    """The MPC as FMI 3.0 (`fmi3/`)."""
    path = packaged / "fmi3" / "twolink_mpc.fmu"
    assert path.exists(), f"{path} missing after packaging"
    return str(path)


@pytest.fixture(scope="session")
def twolink_bin(packaged):
    """The release build of the command-line tool (built by the packaging step)."""
    assert TWOLINK.exists(), f"{TWOLINK} missing"
    return str(TWOLINK)


def pytest_sessionfinish(session, exitstatus):
    session.config.twolink_exitstatus = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the process with pytest's exit status, skipping the interpreter's teardown,
    when a PythonFMU plant ran inside this interpreter (fmpy loads it in process:
    tests/test_foreign_plants.py). PythonFMU's own teardown at interpreter exit can
    corrupt the heap after every test has passed (its library destructor reads memory an
    earlier exit handler freed: "free(): corrupted unsorted chunks; Aborted", or
    "corrupted double-linked list", exit 134, after every test passed). Our FMUs' unloading is checked
    separately, under valgrind in a C host (tests/test_valgrind_fmus.py)."""
    status = getattr(config, "twolink_exitstatus", None)
    if status is not None and "pythonfmu" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
