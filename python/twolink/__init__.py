"""The twolink wheel's Python side: the ``twolink`` command-line tool is the product
(installed as a script next to this package); :mod:`twolink.sweep` runs its robustness
sweeps on a dask.distributed cluster."""

import os
import shutil
import sys
import sysconfig

__all__ = ["executable"]


def executable():
    """The ``twolink`` executable to run: ``$TWOLINK`` if set, else the one this wheel
    installed (the scripts directory of this interpreter's environment), else the first
    on ``PATH``."""
    given = os.environ.get("TWOLINK")
    if given:
        return given
    name = "twolink.exe" if sys.platform == "win32" else "twolink"
    for scheme_dir in (sysconfig.get_path("scripts"), os.path.dirname(sys.executable)):
        candidate = os.path.join(scheme_dir, name)
        if os.path.isfile(candidate) and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which("twolink")
    if found:
        return found
    raise FileNotFoundError(
        "twolink: no executable found (not in this environment's scripts directory nor "
        "on PATH); install the twolink wheel or set TWOLINK to its path"
    )
