"""`twolink simulate` and `twolink ssp` with the FMI 3.0 plant (`fmi3/twolink_plant.fmu`,
arrays `q[2]`, `dq[2]`, `tau[2]`) and the FMI 2.0 MPC: the project's importer runs the
mixed pair, wired by names element by element (plant `q[1]` -> MPC `q1_meas`, MPC `tau1` ->
plant `tau[1]`), and its trajectory is the FMI 2.0 pair's (the same arm behind both
versions' functions); what the importer does not run is refused in one line."""

import subprocess
import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

STEPS = 200  # 10 s at the MPC's sample time
# The FMI 2.0 plant's columns and the FMI 3.0 plant's array elements they are.
ELEMENTS = {"tau1": "tau[1]", "tau2": "tau[2]", "q1": "q[1]", "q2": "q[2]", "dq1": "dq[1]", "dq2": "dq[2]",
            "x_tip": "x_tip", "y_tip": "y_tip"}


@pytest.fixture(scope="session")
def plant3_fmu(packaged):
    path = packaged / "fmi3" / "twolink_plant.fmu"
    assert path.exists(), f"{path} missing after packaging"
    return str(path)


def run(twolink_bin, *args):
    return subprocess.run([twolink_bin, *args], capture_output=True, text=True)


def simulate(twolink_bin, out, *args):
    r = run(twolink_bin, "simulate", "--out", str(out), "--steps", str(STEPS), *args)
    assert r.returncode == 0, r.stderr
    with open(out) as f:
        header = [h.strip('"') for h in f.readline().strip().split(",")]
    return header, np.loadtxt(out, delimiter=",", skiprows=1)


def column(table, name):
    header, data = table
    return data[:, header.index(name)]


def test_the_mixed_pair_runs_as_the_fmi2_pair(twolink_bin, plant_fmu, plant3_fmu, mpc_fmu, tmp_path):
    """FMI 3.0 plant + FMI 2.0 MPC at defaults, wired by names: every plant column (its
    array elements named q[1] …) and the MPC's diagnostics equal the FMI 2.0 pair's
    within 1e-12 (rad, rad/s, N.m), and the loop holds q* as the FMI 2.0 pair does."""
    two = simulate(twolink_bin, tmp_path / "two.csv", "--plant", plant_fmu, "--mpc", mpc_fmu)
    mixed = simulate(twolink_bin, tmp_path / "mixed.csv", "--plant", plant3_fmu, "--mpc", mpc_fmu)
    assert len(mixed[1]) == STEPS + 1
    np.testing.assert_array_equal(column(two, "time"), column(mixed, "time"))
    for flat, element in ELEMENTS.items():
        assert np.max(np.abs(column(two, flat) - column(mixed, element))) <= 1e-12, element
    for diagnostic in ("q1_ref", "q2_ref", "slack", "qp_status"):
        np.testing.assert_array_equal(column(two, diagnostic), column(mixed, diagnostic))
    # A working loop, not two equal failures: q* = (-pi/2, pi/2) within 1e-3 rad from 6 s on.
    late = column(mixed, "time") >= 6.0
    assert np.max(np.abs(column(mixed, "q[1]")[late] + np.pi / 2)) < 1e-3
    assert np.max(np.abs(column(mixed, "q[2]")[late] - np.pi / 2)) < 1e-3
    assert np.ptp(column(mixed, "q[2]")) > 0.2


def test_the_fmi3_pair_and_the_fmi3_mpc_on_the_fmi2_plant_run_as_the_fmi2_pair(
        twolink_bin, plant_fmu, plant3_fmu, mpc_fmu, mpc3_fmu, tmp_path):
    """Both FMUs as FMI 3.0, and the FMI 2.0 plant under the FMI 3.0 MPC, wired by the
    FMI 3.0 MPC's signal map (its description names its own elements: q1 measured by
    `q_meas[1]`, tau1 commanded by `tau[1]`): the torques and angles equal the FMI 2.0
    pair's within 1e-12 N.m / rad over 10 s."""
    two = simulate(twolink_bin, tmp_path / "two.csv", "--plant", plant_fmu, "--mpc", mpc_fmu)
    three = simulate(twolink_bin, tmp_path / "three.csv", "--plant", plant3_fmu, "--mpc", mpc3_fmu)
    mixed = simulate(twolink_bin, tmp_path / "mixed.csv", "--plant", plant_fmu, "--mpc", mpc3_fmu)
    for flat in ("tau1", "tau2", "q1", "q2"):
        assert np.max(np.abs(column(two, flat) - column(three, ELEMENTS[flat]))) <= 1e-12, flat
        assert np.max(np.abs(column(two, flat) - column(mixed, flat))) <= 1e-12, flat
    assert np.ptp(column(three, "q[2]")) > 0.2
    with zipfile.ZipFile(mpc3_fmu) as z:
        description = z.read("modelDescription.xml").decode()
    assert 'measurement="q_meas[1]"' in description and 'command="tau[2]"' in description
    assert 'signal="tau1"' in description


def test_explicit_element_connections_and_the_plant_alone(twolink_bin, plant_fmu, plant3_fmu, mpc_fmu, tmp_path):
    """`--connect plant.q[1]=mpc.q1_meas …` wires what the names wire; the plant alone
    (the arm's excitation on tau[1], tau[2]) equals the FMI 2.0 plant alone."""
    by_names = simulate(twolink_bin, tmp_path / "names.csv", "--plant", plant3_fmu, "--mpc", mpc_fmu)
    connect = ["plant.q[1]=mpc.q1_meas", "plant.q[2]=mpc.q2_meas", "mpc.tau1=plant.tau[1]", "mpc.tau2=plant.tau[2]"]
    explicit = simulate(twolink_bin, tmp_path / "explicit.csv", "--plant", plant3_fmu, "--mpc", mpc_fmu,
                        *[a for c in connect for a in ("--connect", c)])
    assert by_names[0] == explicit[0]
    np.testing.assert_array_equal(by_names[1], explicit[1])
    alone2 = simulate(twolink_bin, tmp_path / "alone2.csv", "--plant", plant_fmu, "--set", "plant.b1=250")
    alone3 = simulate(twolink_bin, tmp_path / "alone3.csv", "--plant", plant3_fmu, "--set", "plant.b1=250")
    assert alone3[0] == ["time"] + list(ELEMENTS.values())
    for flat, element in ELEMENTS.items():
        assert np.max(np.abs(column(alone2, flat) - column(alone3, element))) <= 1e-12, element
    assert np.ptp(column(alone3, "q[1]")) > 1e-3  # the excitation moved the arm


@pytest.mark.parametrize("extra, words", [
    (["--set", "plant.tau=1"], "plant.tau: an array of 2 Float64; name its elements, tau[1] … tau[2]"),
    (["--connect", "plant.q=mpc.q1_meas", "--connect", "mpc.tau1=plant.tau[1]"],
     "plant.q → mpc.q1_meas joins an array of 2 to a scalar: connect arrays of one length, or their elements"),
    (["--set", "plant.time=1"], "plant.time has causality independent"),
    (["--connect", "plant.q[3]=mpc.q1_meas", "--connect", "mpc.tau1=plant.tau[1]"],
     "plant has no variable named `q[3]`"),
])
def test_what_cannot_be_named_is_refused_in_one_line(twolink_bin, plant3_fmu, mpc_fmu, tmp_path, extra, words):
    r = run(twolink_bin, "simulate", "--plant", plant3_fmu, "--mpc", mpc_fmu, "--steps", "2",
            "--out", str(tmp_path / "x.csv"), *extra)
    assert r.returncode != 0 and words in r.stderr, r.stderr
    assert "panicked" not in r.stderr
    assert not (tmp_path / "x.csv").exists()


def rewritten(plant3_fmu, path, edit):
    """The FMI 3.0 plant with its modelDescription.xml edited."""
    with zipfile.ZipFile(plant3_fmu) as z, zipfile.ZipFile(path, "w") as out:
        for name in z.namelist():
            data = z.read(name)
            if name == "modelDescription.xml":
                data = edit(data.decode()).encode()
            out.writestr(name, data)
    return str(path)


def drop_cosimulation(xml):
    start = xml.index("<CoSimulation")
    return xml[:start] + xml[xml.index("/>", start) + 2:]


def add_clock(xml):
    return xml.replace("<ModelVariables>", '<ModelVariables>\n    <Clock name="tick" valueReference="99" '
                       'causality="input" intervalVariability="constant" intervalDecimal="0.05"/>', 1)


def scheduled_only(xml):
    xml = drop_cosimulation(xml)
    start = xml.index("<ModelExchange")
    end = xml.index("/>", start) + 2
    return xml[:start] + '<ScheduledExecution modelIdentifier="twolink_plant"/>' + xml[end:]


@pytest.mark.parametrize("edit, words", [
    (drop_cosimulation, "the FMU has no CoSimulation interface (it offers Model Exchange only); "
                        "this importer runs Co-Simulation FMUs"),
    (scheduled_only, "(it offers Scheduled Execution only)"),
    (add_clock, "variable `tick` is a Clock; this importer runs FMI 3.0 Co-Simulation without event mode "
                "and drives no clocks"),
])
def test_fmi3_features_the_importer_does_not_run_are_one_line_errors(twolink_bin, plant3_fmu, mpc_fmu, tmp_path,
                                                                     edit, words):
    plant = rewritten(plant3_fmu, tmp_path / "edited.fmu", edit)
    for command in (["simulate", "--steps", "2", "--out", str(tmp_path / "x.csv")],
                    ["ssp", "--out", str(tmp_path / "x.ssp")]):
        r = run(twolink_bin, *command, "--plant", plant, "--mpc", mpc_fmu)
        assert r.returncode != 0 and words in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.ssp").exists()


def test_ssp_with_an_fmi3_component(twolink_bin, plant3_fmu, mpc_fmu, tmp_path):
    """`twolink ssp` writes the mixed pair: SSP 1.0 (schema-valid for fmpy), the FMI 3.0
    plant's connectors named as its array elements, the bindings checked as simulate
    checks them, the FMU itself unchanged in the archive."""
    out = tmp_path / "mixed.ssp"
    r = run(twolink_bin, "ssp", "--plant", plant3_fmu, "--mpc", mpc_fmu, "--out", str(out), "--set", "plant.m2=140")
    assert r.returncode == 0, r.stderr
    ssd = read_ssd(str(out))
    links = sorted((c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections)
    assert links == [("mpc", "tau1", "plant", "tau[1]"), ("mpc", "tau2", "plant", "tau[2]"),
                     ("plant", "q[1]", "mpc", "q1_meas"), ("plant", "q[2]", "mpc", "q2_meas")]
    plant = next(e for e in ssd.system.elements if e.name == "plant")
    kinds = {c.name: c.kind for c in plant.connectors}
    assert kinds == {"q[1]": "output", "q[2]": "output", "tau[1]": "input", "tau[2]": "input", "m2": "parameter"}
    with zipfile.ZipFile(out) as z, open(plant3_fmu, "rb") as f:
        entry = next(n for n in z.namelist() if n.endswith("twolink_plant.fmu"))
        assert z.read(entry) == f.read()
    r = run(twolink_bin, "ssp", "--plant", plant3_fmu, "--mpc", mpc_fmu, "--out", str(tmp_path / "bad.ssp"),
            "--set", "plant.tau=1")
    assert r.returncode != 0 and "name its elements, tau[1] … tau[2]" in r.stderr, r.stderr
