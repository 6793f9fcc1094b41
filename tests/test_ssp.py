"""`twolink ssp` writes the closed loop as an SSP 1.0 archive; fmpy's SSP runner
simulates it and equals our master stepping the same way; `twolink simulate --mpc`
wires any pair by names or `--connect`."""

import subprocess
import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

import ssp_master

TS = 0.05  # the MPC's sample time
STOP = 10.0
SETTINGS = ("plant.b1=250", "mpc.wy1=2")


def simulate(twolink_bin, plant_fmu, mpc_fmu, out, *args):
    r = subprocess.run([twolink_bin, "simulate", "--plant", plant_fmu, "--mpc", mpc_fmu, "--out", str(out),
                        "--step", repr(TS), "--steps", str(int(round(STOP / TS))), *args],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return np.genfromtxt(out, delimiter=",", names=True)


def test_written_archive_declares_the_loop_and_its_bindings(plant_fmu, mpc_fmu, tmp_path):
    ssp = ssp_master.build_ssp(plant_fmu, mpc_fmu, tmp_path, STOP, SETTINGS)
    ssd = read_ssd(ssp)  # validated against the SSP 1.0 schema by fmpy
    links = sorted((c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections)
    assert links == [("mpc", "tau1", "plant", "tau1"), ("mpc", "tau2", "plant", "tau2"),
                     ("plant", "q1", "mpc", "q1_meas"), ("plant", "q2", "mpc", "q2_meas")]
    bound = [(p.name, p.type, p.value) for p in ssp_master.parameter_set_of(ssp).parameters]
    assert bound == [("plant.b1", "Real", "250"), ("mpc.wy1", "Real", "2")]
    with zipfile.ZipFile(ssp) as z, open(plant_fmu, "rb") as f:
        names = z.namelist()
        assert names[0] == "SystemStructure.ssd" and len(names) == 3
        plant_entry = [n for n in names if n.endswith("twolink_plant.fmu")]
        assert z.read(plant_entry[0]) == f.read()  # the FMU itself, unchanged


def test_fmpy_ssp_runner_equals_our_master_at_h_equal_ts(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    """fmpy's runner (Jacobi, connections 0 before the first step, bindings applied) on
    the written archive, and `twolink simulate --coupling jacobi-from-zero` with the same
    settings: the same trajectory bit for bit, row t_k+1 of ours = row k of fmpy's."""
    ssp = ssp_master.build_ssp(plant_fmu, mpc_fmu, tmp_path, STOP, SETTINGS)
    theirs = ssp_master.run_ssp(ssp, TS, STOP)
    settings = [a for s in SETTINGS for a in ("--set", s)]
    ours = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "ours.csv", "--coupling", "jacobi-from-zero",
                    *settings)
    n = int(round(STOP / TS))
    assert len(ours) == n + 1 and len(theirs) >= n
    np.testing.assert_allclose(theirs["time"][:n] + TS, ours["time"][1:], rtol=0, atol=1e-9)
    for c in ("q1", "q2", "tau1", "tau2"):
        np.testing.assert_array_equal(theirs[f"plant.{c}"][:n], ours[c][1:], err_msg=c)
    # The bindings took effect: without them the loop is different.
    plain = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "plain.csv", "--coupling", "jacobi-from-zero")
    assert np.max(np.abs(plain["q2"] - ours["q2"])) > 1e-4
    # And it still is a working loop: near q* at the end.
    assert abs(ours["q2"][-1] - np.pi / 2) < 1e-2


def test_explicit_wiring_runs_like_the_arm_loop_and_jacobi_differs(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    """`--connect` with the arm's four links (the generic loop of any pair) gives the
    arm-specific loop bit for bit; the Jacobi coupling (what fmpy's runner does, above)
    is a different loop: the move comes one step late."""
    by_name = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "a.csv", "--coupling", "feed-through",
                       "--connect", "plant.q1=mpc.q1_meas", "--connect", "plant.q2=mpc.q2_meas",
                       "--connect", "mpc.tau1=plant.tau1", "--connect", "mpc.tau2=plant.tau2")
    arm = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "b.csv")
    for c in ("q1", "q2", "tau1", "tau2"):
        np.testing.assert_array_equal(by_name[c], arm[c], err_msg=c)
    jacobi = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "c.csv", "--coupling", "jacobi")
    assert np.max(np.abs(jacobi["tau2"] - arm["tau2"])) > 1.0


def test_an_open_loop_is_refused_with_the_names_on_offer(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    r = subprocess.run([twolink_bin, "ssp", "--plant", plant_fmu, "--mpc", mpc_fmu, "--out", str(tmp_path / "x.ssp"),
                        "--connect", "plant.q1=mpc.q1_meas"], capture_output=True, text=True)
    assert r.returncode != 0
    assert "nothing goes from the controller to the plant" in r.stderr, r.stderr
    assert "controller outputs: tau1, tau2" in r.stderr, r.stderr
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("extra, words", [
    (["--set", "mpc.Np=1.5"], 'mpc.Np = "1.5": the variable is an Integer'),
    (["--set", "mpc.preview=maybe"], 'mpc.preview = "maybe": the variable is a Boolean: expected true or false'),
    (["--set", "mpc.q1_ref=nan"], 'mpc.q1_ref = "nan": NaN'),
    (["--set", "mpc.Np=0"], "below the variable's declared min 1"),
    (["--stop", "inf"], "stop time inf s"),
    (["--connect", "mpc.qp_status=plant.tau1", "--connect", "plant.q1=mpc.q1_meas"],
     "mpc.qp_status is an Integer variable; only Real variables can be connected"),
    (["--connect", "plant.q3=mpc.q1_meas", "--connect", "mpc.tau1=plant.tau1"],
     "plant has no variable named `q3`"),
])
def test_ssp_checks_values_types_and_names_as_simulate_does(twolink_bin, plant_fmu, mpc_fmu, tmp_path, extra, words):
    """Each refusal of `twolink ssp` is one line naming what is wrong, no archive is left;
    `twolink simulate` refuses the same bindings and connections with the same words."""
    out = tmp_path / "x.ssp"
    r = subprocess.run([twolink_bin, "ssp", "--plant", plant_fmu, "--mpc", mpc_fmu, "--out", str(out), *extra],
                       capture_output=True, text=True)
    assert r.returncode != 0 and words in r.stderr, r.stderr
    assert not out.exists()
    if "--stop" not in extra:
        r = subprocess.run([twolink_bin, "simulate", "--plant", plant_fmu, "--mpc", mpc_fmu, "--steps", "2",
                            "--out", str(tmp_path / "x.csv"), *extra], capture_output=True, text=True)
        assert r.returncode != 0 and words in r.stderr, r.stderr


def test_a_bound_reference_is_a_binding_every_runner_applies(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    """`--set mpc.q2_ref=…` (an input no connection drives) is a parameter binding, not
    an unconnected input connector that fmpy's runner would feed: the runner's loop goes
    to the new set-point, as our master's does, bit for bit."""
    settings = ("mpc.q2_ref=1.4",)
    ssp = ssp_master.build_ssp(plant_fmu, mpc_fmu, tmp_path, STOP, settings)
    ssd = read_ssd(ssp)
    mpc = next(e for e in ssd.system.elements if e.name == "mpc")
    assert "q2_ref" not in [c.name for c in mpc.connectors]
    theirs = ssp_master.run_ssp(ssp, TS, STOP)
    ours = simulate(twolink_bin, plant_fmu, mpc_fmu, tmp_path / "ours.csv", "--coupling", "jacobi-from-zero",
                    "--set", settings[0])
    n = int(round(STOP / TS))
    np.testing.assert_array_equal(theirs["plant.q2"][:n], ours["q2"][1:])
    assert abs(ours["q2"][-1] - 1.4) < 0.05 and abs(ours["q2"][-1] - np.pi / 2) > 0.1
