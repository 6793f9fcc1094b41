"""Shared pytest fixtures: build and package the FMUs once per test session.

`cargo run --release -- package` writes target/fmu/*.fmu; set TWOLINK_SKIP_PACKAGE=1 to
use what is already there (CI packages once before running pytest).
"""

import os
import subprocess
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
def twolink_bin(packaged):
    """The release build of the command-line tool (built by the packaging step)."""
    assert TWOLINK.exists(), f"{TWOLINK} missing"
    return str(TWOLINK)
