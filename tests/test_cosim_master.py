"""The Rust co-simulation master (`twolink simulate`) against an independent fmpy
master loop (`cosim_loop.py`), and its CLI behaviour.

Tolerance: the two masters call the same FMU binaries with the same values in the same
order, so the trajectories must agree to round-off; 1e-9 (rad, N·m) is the stated bound,
and in practice they agree bit for bit.
"""

import math
import subprocess

import numpy as np
import pytest

from cosim_loop import Unit, read_csv, run_loop

HALF_PI = math.pi / 2
TOL = 1e-9


def simulate(twolink_bin, *args):
    return subprocess.run([twolink_bin, "simulate", *args], capture_output=True, text=True)


def test_plant_alone_matches_fmpy_loop(twolink_bin, plant_fmu, tmp_path):
    out = tmp_path / "plant.csv"
    # Hanging pose (stable), undamped: PRBS ±300 / ±100 N·m about G(q_op), 20 s.
    r = simulate(
        twolink_bin, "--plant", plant_fmu, "--out", str(out), "--steps", "400",
        "--step", "0.05", "--operating-point", f"{-HALF_PI!r},0", "--excitation", "prbs",
        "--amplitude", "300,100", "--clock", "5", "--seed", "11",
    )
    assert r.returncode == 0, r.stderr
    rust = read_csv(out)
    assert list(rust) == ["time", "tau1", "tau2", "q1", "q2", "dq1", "dq2", "x_tip", "y_tip"]
    assert len(rust["time"]) == 401
    # t_k = t0 + k h exactly (not accumulated).
    assert np.array_equal(rust["time"], np.array([k * 0.05 for k in range(401)]))
    # Holding torque at the hanging pose: G1 = g (m1 lc1 + m2 l1) cos q1 + g m2 lc2 cos(q1+q2) = 0
    # up to cos(-pi/2) round-off, G2 = 0 likewise; PRBS levels are exactly ±A about it.
    g = 9.81 * (50 * 0.5 + 150 * 1.0) * math.cos(-HALF_PI) + 9.81 * 150 * 0.8 * math.cos(-HALF_PI)
    assert set(np.round(rust["tau1"] - g, 9)) == {-300.0, 300.0}
    # Bits change only on the 5-sample clock.
    for k in range(0, 400, 5):
        assert len(set(rust["tau1"][k:k + 5])) == 1

    plant = Unit(plant_fmu, "plant")
    plant.set_param("q1_0", repr(-HALF_PI))
    plant.set_param("q2_0", "0.0")
    tau1, tau2 = rust["tau1"], rust["tau2"]
    py = run_loop(
        [plant], {}, {("plant", "tau1"): lambda k, t: tau1[k], ("plant", "tau2"): lambda k, t: tau2[k]},
        0.0, 0.05, 400,
        [(n, "plant", n) for n in ["q1", "q2", "dq1", "dq2", "x_tip", "y_tip"]],
    )
    plant.free()
    for n in ["q1", "q2", "dq1", "dq2", "x_tip", "y_tip"]:
        err = np.max(np.abs(py[n] - rust[n]))
        assert err <= TOL, f"{n}: max |fmpy - rust| = {err:g}"
    # The arm actually moved (the comparison is not between two constant traces).
    assert np.ptp(rust["q1"]) > 0.05 and np.ptp(rust["q2"]) > 0.05


def test_same_seed_is_byte_identical_other_seed_differs(twolink_bin, plant_fmu, tmp_path):
    common = ["--plant", plant_fmu, "--steps", "300", "--excitation", "multisine",
              "--amplitude", "40,10", "--f-min", "0.05", "--f-max", "2", "--lines", "12",
              "--operating-point", f"{-HALF_PI!r},0"]
    paths = []
    for name, seed in [("a", "5"), ("b", "5"), ("c", "6")]:
        p = tmp_path / f"{name}.csv"
        r = simulate(twolink_bin, *common, "--seed", seed, "--out", str(p))
        assert r.returncode == 0, r.stderr
        paths.append(p.read_bytes())
    assert paths[0] == paths[1]
    assert paths[0] != paths[2]
    a = read_csv(tmp_path / "a.csv")
    # Multisine peak is exactly the amplitude (scaled on the sample grid).
    assert abs(np.max(np.abs(a["tau1"] - a["tau1"].mean())) - 40) < 1.0


def test_fmu_error_stops_cleanly_with_the_fmus_log(twolink_bin, plant_fmu, tmp_path):
    out = tmp_path / "never.csv"
    r = simulate(twolink_bin, "--plant", plant_fmu, "--out", str(out), "--set", "plant.m1=-5")
    assert r.returncode != 0
    assert "fmi2ExitInitializationMode" in r.stderr and "m1" in r.stderr, r.stderr
    assert not out.exists() and not any(".twolink-" in p.name for p in tmp_path.iterdir())

    # A step the FMU refuses (fmi2Discard: more substeps than its limit) stops the run at
    # that point, with the FMU's reason and the last successful time.
    r = simulate(twolink_bin, "--plant", plant_fmu, "--out", str(out), "--step", "2",
                 "--steps", "3", "--set", "plant.max_substep=1e-7")
    assert r.returncode != 0
    assert "fmi2DoStep of plant from t = 0 (h = 2) returned fmi2Discard, last successful time 0" in r.stderr, r.stderr
    assert "substeps" in r.stderr, r.stderr  # the FMU's own message
    assert not out.exists()

    r = simulate(twolink_bin, "--plant", plant_fmu, "--out", str(out), "--set", "plant.nope=1")
    assert r.returncode != 0 and "no variable named `nope`" in r.stderr, r.stderr

    r = simulate(twolink_bin, "--plant", str(tmp_path / "missing.fmu"), "--out", str(out))
    assert r.returncode != 0 and "missing.fmu" in r.stderr, r.stderr


# The paper's horizons; input-rate weight 1e-3 on raw N·m (MATLAB's 0.1 on a 10 N·m
# torque scale).
MPC_PARAMS = {"Np": "100", "Nu": "5", "wdu1": "0.001", "wdu2": "0.001"}


def test_closed_loop_matches_fmpy_loop(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    """Plant + packaged MPC: the Rust master and the fmpy loop agree within 1e-9."""
    out = tmp_path / "loop.csv"
    n, h = 120, 0.05
    q0 = (-HALF_PI, HALF_PI - 0.3)
    ref = (-HALF_PI, HALF_PI)
    args = ["--plant", plant_fmu, "--mpc", mpc_fmu, "--out", str(out), "--steps", str(n),
            "--step", str(h), "--operating-point", f"{q0[0]!r},{q0[1]!r}",
            "--reference", f"{ref[0]!r},{ref[1]!r}",
            "--set", "plant.b1=200", "--set", "plant.b2=100"]
    for k, v in MPC_PARAMS.items():
        args += ["--set", f"mpc.{k}={v}"]
    r = simulate(twolink_bin, *args)
    assert r.returncode == 0, r.stderr
    rust = read_csv(out)

    mpc = Unit(mpc_fmu, "mpc")
    for k, v in MPC_PARAMS.items():
        mpc.set_param(k, v)
    plant = Unit(plant_fmu, "plant")
    plant.set_param("q1_0", repr(q0[0]))
    plant.set_param("q2_0", repr(q0[1]))
    plant.set_param("b1", "200")
    plant.set_param("b2", "100")
    py = run_loop(
        [mpc, plant],
        {("mpc", "q1_meas"): ("plant", "q1"), ("mpc", "q2_meas"): ("plant", "q2"),
         ("plant", "tau1"): ("mpc", "tau1"), ("plant", "tau2"): ("mpc", "tau2")},
        {("mpc", "q1_ref"): lambda k, t: ref[0], ("mpc", "q2_ref"): lambda k, t: ref[1]},
        0.0, h, n,
        [(v, "plant", v) for v in ["tau1", "tau2", "q1", "q2", "dq1", "dq2"]],
    )
    mpc.free()
    plant.free()
    for v in ["tau1", "tau2", "q1", "q2", "dq1", "dq2"]:
        err = np.max(np.abs(py[v] - rust[v]))
        assert err <= TOL, f"{v}: max |fmpy - rust| = {err:g}"
    # The compared trajectories are not trivial: the controller moved the arm.
    assert np.ptp(rust["q2"]) > 0.05 and np.ptp(rust["tau2"]) > 1.0
