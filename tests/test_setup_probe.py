"""The libclang probe of tests/setup.sh, on fake library folders.

bindgen (through clang-sys) loads libclang's C API: libclang.so, libclang.so.N or
libclang-N.so*. Debian's libclang-cpp.so.N is the C++ interface and does not count; a
machine holding only that one must be reported as missing libclang, so that setup.sh
installs libclang-dev. Sourcing setup.sh defines the functions without running
anything. The fake libraries are empty files: the probe looks at names only.
"""

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _bash(script, *args, env=None):
    return subprocess.run(
        ["bash", "-c", "source tests/setup.sh; " + script, "_", *map(str, args)],
        cwd=REPO, capture_output=True, text=True, env=env, timeout=60,
    )


def _probe(*dirs):
    return _bash('has_loadable_libclang "$@"', *dirs).returncode


def _folder(tmp_path, name, files):
    d = tmp_path / name
    d.mkdir()
    for f in files:
        (d / f).write_bytes(b"")
    return d


def test_sourcing_runs_nothing():
    r = _bash("echo sourced")
    assert (r.returncode, r.stdout, r.stderr) == (0, "sourced\n", "")


@pytest.mark.parametrize(
    "files",
    [["libclang.so"], ["libclang.so.1"], ["libclang-14.so.1"], ["libclang-14.so"],
     ["libclang-cpp.so.14", "libclang-14.so.1"]],
    ids=lambda f: "+".join(f),
)
def test_loadable_libclang_is_found(tmp_path, files):
    assert _probe(_folder(tmp_path, "lib", files)) == 0


@pytest.mark.parametrize(
    "files",
    [[], ["libclang-cpp.so.14"], ["libclang-cpp.so"], ["libclangBasic.a", "libLLVM-14.so.1"]],
    ids=lambda f: "+".join(f) or "empty",
)
def test_missing_libclang_is_reported(tmp_path, files):
    assert _probe(_folder(tmp_path, "lib", files)) == 1


def test_no_folder_at_all_is_missing():
    assert _probe() == 1


def test_nonexistent_folder_is_missing(tmp_path):
    assert _probe(tmp_path / "nowhere") == 1


def test_dangling_symlink_is_missing(tmp_path):
    d = _folder(tmp_path, "lib", [])
    (d / "libclang.so").symlink_to(d / "libclang.so.1")  # the target does not exist
    assert _probe(d) == 1


def test_any_of_several_folders_counts(tmp_path):
    empty = _folder(tmp_path, "empty", [])
    cpp = _folder(tmp_path, "cpp only", ["libclang-cpp.so.14"])  # a space in the name
    good = _folder(tmp_path, "with c api", ["libclang-14.so.1"])
    assert _probe(empty, cpp) == 1
    assert _probe(empty, cpp, good) == 0


def test_libclang_found_honours_libclang_path(tmp_path):
    d = _folder(tmp_path, "custom llvm", ["libclang.so.1"])
    env = dict(os.environ, LIBCLANG_PATH=str(d))
    r = _bash("libclang_found", env=env)
    assert r.returncode == 0, r.stderr
    dirs = _bash("libclang_dirs", env=env).stdout.splitlines()
    assert dirs[0] == str(d)
