"""FMUs unpacked once per process, into one temporary directory removed at exit (fmpy's
`extract` alone leaves a directory behind for every call)."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from functools import lru_cache

from fmpy import extract, read_model_description

__all__ = ["unpacked"]


@lru_cache(maxsize=None)
def _session_dir() -> str:
    root = tempfile.mkdtemp(prefix="twolink-fmus-")
    atexit.register(shutil.rmtree, root, True)
    return root


@lru_cache(maxsize=None)
def unpacked(fmu: str):
    """(model description, unzip directory) of an FMU, extracted once per process."""
    target = tempfile.mkdtemp(dir=_session_dir())
    return read_model_description(fmu), extract(fmu, unzipdir=target)
