"""The installed tool, as a user gets it: the wheel installed into a fresh venv, run
from a directory outside the checkout with no cargo or rustc on PATH. Every result must
equal, byte for byte, the same command run with the checkout's own build.

The wheel comes from `TWOLINK_WHEEL` (tests/run_all.sh builds it once into
target/wheels/); without it this module builds one with maturin (a few minutes)."""

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from conftest import REPO, TARGET, TWOLINK

HERE = Path(__file__).resolve().parent
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("LDLIBRARY") or "")


def _build_wheel(out_dir):
    maturin = Path(sys.executable).parent / "maturin"
    subprocess.run([str(maturin), "build", "--release", "--quiet", "--out", str(out_dir)],
                   cwd=REPO, check=True)
    wheels = sorted(out_dir.glob("twolink-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    given = os.environ.get("TWOLINK_WHEEL")
    if given:
        path = Path(given)
        assert path.is_file(), f"TWOLINK_WHEEL={given}: no such file"
        return path
    return _build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """`pip install` of the wheel into a fresh venv; returns the installed `twolink` and
    the environment to run it in (PATH: the venv and the system, no Rust toolchain)."""
    root = tmp_path_factory.mktemp("user")
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    subprocess.run([str(env_dir / "bin" / "pip"), "install", "--quiet", "--no-index", "--no-deps",
                    str(wheel)], check=True)
    exe = env_dir / "bin" / "twolink"
    assert exe.is_file()
    path = os.pathsep.join([str(env_dir / "bin"), "/usr/local/bin", "/usr/bin", "/bin"])
    for tool in ("cargo", "rustc"):
        assert shutil.which(tool, path=path) is None, f"{tool} on the user's PATH"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("CARGO", "RUST"))}
    env["PATH"] = path
    env.pop("LD_PRELOAD", None)
    return exe, env


def _run(exe, env, cwd, *args, preload_python=False):
    env = dict(env)
    if preload_python:
        env["LD_PRELOAD"] = str(LIBPYTHON)
    r = subprocess.run([str(exe), *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True)
    assert r.returncode == 0, f"twolink {' '.join(map(str, args))}: {r.stderr}"
    return r


def _both(installed, tmp_path, *args, preload_python=False):
    """Run `twolink ARGS` installed (in tmp/user) and from the checkout (in tmp/checkout),
    each in its own directory with the same relative paths."""
    exe, env = installed
    runs = {}
    for who, twolink in (("user", exe), ("checkout", TWOLINK)):
        cwd = tmp_path / who
        cwd.mkdir(exist_ok=True)
        runs[who] = _run(twolink, env, cwd, *args, preload_python=preload_python)
    return runs


def _same_file(tmp_path, name):
    user, checkout = (tmp_path / who / name for who in ("user", "checkout"))
    assert user.is_file() and checkout.is_file(), name
    assert user.read_bytes() == checkout.read_bytes(), f"{name} differs"


def test_installed_version_is_the_checkouts(installed, tmp_path):
    runs = _both(installed, tmp_path, "--version")
    assert runs["user"].stdout == runs["checkout"].stdout
    assert runs["user"].stdout.startswith("twolink 0.")


def test_installed_package_writes_valid_fmus(installed, tmp_path):
    from fmpy.validation import validate_fmu
    exe, env = installed
    cwd = tmp_path / "user"
    cwd.mkdir()
    r = _run(exe, env, cwd, "package")
    assert "wrote ./twolink_plant.fmu" in r.stdout, r.stdout
    for name in ("twolink_plant.fmu", "twolink_mpc.fmu"):
        assert validate_fmu(str(cwd / name)) == []
    assert not (cwd / "target").exists()


def test_installed_arm_pair_and_generated_mpc_equal_the_checkout(installed, tmp_path):
    """The arm pair at its defaults; then the chain identify → package --mpc-model →
    closed loop on an identified model: the same bytes from both builds."""
    _both(installed, tmp_path, "simulate", "--mpc", _packaged_mpc(installed, tmp_path), "--steps", "100",
          "-o", "pair.csv")
    _same_file(tmp_path, "pair.csv")
    _both(installed, tmp_path, "simulate", "--steps", "400", "--seed", "3", "-o", "id.csv")
    _same_file(tmp_path, "id.csv")
    _both(installed, tmp_path, "identify", "--data", "id.csv", "--inputs", "tau1,tau2", "--outputs", "q1,q2",
          "--order", "4", "--out", "model.json")
    _same_file(tmp_path, "model.json")
    _both(installed, tmp_path, "package", "--mpc-model", "model.json", "--out-fmu", "mpc_model.fmu")
    _both(installed, tmp_path, "simulate", "--mpc", "mpc_model.fmu", "--steps", "100", "-o", "loop.csv")
    _same_file(tmp_path, "loop.csv")


def _packaged_mpc(installed, tmp_path):
    """Each side's own `twolink package` output (the arm MPC), by a relative path."""
    _both(installed, tmp_path, "package", "--fmu", "mpc", "--out-dir", "fmus")
    return "fmus/twolink_mpc.fmu"


@pytest.mark.skipif(not LIBPYTHON.is_file(), reason="no shared libpython for a PythonFMU plant")
def test_installed_own_fmu_chain_equals_the_checkout(installed, tmp_path):
    """README "Use it on your own FMU": a PythonFMU thermal process through experiment →
    identify → package --mpc-model → simulate, by the installed tool and the checkout's."""
    pythonfmu = Path(sys.executable).parent / "pythonfmu"
    subprocess.run([str(pythonfmu), "build", "-f", str(HERE / "fmus" / "thermal_process.py"), "-d",
                    str(tmp_path)], check=True, capture_output=True)
    for who in ("user", "checkout"):
        (tmp_path / who).mkdir()
        shutil.copy(tmp_path / "thermal_process.fmu", tmp_path / who)
    _both(installed, tmp_path, "experiment", "--fmu", "thermal_process.fmu", "--inputs", "heater",
          "--outputs", "temperature", "--set", "dead_time=3", "--set", "initial_temperature=30",
          "--excitation", "prbs", "--clock", "10", "--amplitude", "10", "--input-op", "20", "--step", "1",
          "--duration", "600", "-o", "id.csv", preload_python=True)
    _same_file(tmp_path, "id.csv")
    _both(installed, tmp_path, "identify", "--data", "id.csv", "--inputs", "heater", "--outputs",
          "temperature", "--out", "model.json")
    _same_file(tmp_path, "model.json")
    _both(installed, tmp_path, "package", "--mpc-model", "model.json", "--out-fmu", "mpc_thermal.fmu")
    _both(installed, tmp_path, "simulate", "--plant", "thermal_process.fmu", "--mpc", "mpc_thermal.fmu",
          "--step", "1", "--steps", "240", "--set", "plant.dead_time=3", "--set",
          "plant.initial_temperature=30", "--set", "mpc.start_at_rest=true", "--set", "mpc.heater_start=20",
          "--set", "mpc.temperature_ref=50", "--set", "mpc.heater_min=0", "--set", "mpc.heater_max=100",
          "--set", "mpc.Np=40", "--set", "mpc.Nu=5", "-o", "loop.csv", preload_python=True)
    _same_file(tmp_path, "loop.csv")


def test_installed_sweep_and_its_python_package(installed, tmp_path):
    """README "Robustness sweeps": the example spec (20 of its samples) gives the same
    table from both builds; the wheel's Python package finds its own executable and says
    what `python -m twolink.sweep` lacks without dask."""
    spec = tmp_path / "spec.toml"
    text = (REPO / "examples" / "sweep_payload.toml").read_text()
    spec.write_text(text.replace("samples = 200", "samples = 20"))
    _both(installed, tmp_path, "sweep", spec, "--out", "sweep.csv", "-q")
    _same_file(tmp_path, "sweep.csv")
    exe, env = installed
    python = exe.parent / "python"
    env = {k: v for k, v in env.items() if k not in ("TWOLINK", "PYTHONPATH")}
    r = subprocess.run([str(python), "-c", "import twolink; print(twolink.executable())"], cwd=tmp_path,
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()) == exe
    r = subprocess.run([str(python), "-m", "twolink.sweep", str(spec), "--out", "x.csv"], cwd=tmp_path,
                       env=env, capture_output=True, text=True)
    assert r.returncode == 1
    assert "needs dask.distributed: pip install 'twolink[dask]'" in r.stderr, r.stderr
