"""The plant as FMI 3.0 (`target/fmu/fmi3/twolink_plant.fmu`: the same binary as the FMI
2.0 archive, its fmi3* functions, a modelDescription.xml generated from the same
variable table): XSD-valid, arrays `q[2]`, `dq[2]`, `tau[2]`, and under fmpy equal to the
FMI 2.0 plant over the default experiment, Co-Simulation and Model Exchange; FMU state
round trip and misuse answered with fmi3Error and a message."""

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from unpack import unpacked

FMI3_ERROR = 3


def test_the_fmi3_description_is_schema_valid_and_declares_arrays(plant3_fmu, tmp_path):
    assert validate_fmu(plant3_fmu) == []
    # The validation reads the FMI 3.0 XSD: a broken copy is refused.
    with zipfile.ZipFile(plant3_fmu) as z:
        xml = z.read("modelDescription.xml").decode()
        broken = tmp_path / "broken.fmu"
        with zipfile.ZipFile(broken, "w") as out:
            for name in z.namelist():
                data = z.read(name)
                if name == "modelDescription.xml":
                    data = xml.replace('<Dimension start="2"/>', '<Dimension size="2"/>', 1).encode()
                out.writestr(name, data)
        assert "binaries/x86_64-linux/twolink_plant.so" in z.namelist()
    assert any("Dimension" in e for e in validate_fmu(str(broken)))
    md = read_model_description(plant3_fmu)
    assert md.fmiVersion == "3.0"
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == "twolink_plant"
    shapes = {v.name: [d.start for d in v.dimensions] for v in md.modelVariables}
    for array in ("tau", "q", "dq", "der(q)", "der(dq)"):
        assert shapes[array] == [2], array
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].causality == "independent"
    assert by_name["tau"].causality == "input" and by_name["q"].causality == "output"
    assert [d.variable.name for d in md.derivatives] == ["der(q)", "der(dq)"]
    assert [d.variable.derivative.name for d in md.derivatives] == ["q", "dq"]


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_the_fmi3_plant_equals_the_fmi2_plant(plant_fmu, plant3_fmu, interface):
    """The default experiment (10 s; Co-Simulation: the FMU's DOP853 at 0.01 s; Model
    Exchange: fmpy's CVode at the DefaultExperiment tolerance) through each version's
    functions: the angles agree within 1e-12 rad at every output point."""
    two = simulate_fmu(plant_fmu, fmi_type=interface)
    three = simulate_fmu(plant3_fmu, fmi_type=interface, output=["q", "dq"])
    np.testing.assert_array_equal(two["time"], three["time"])
    assert three["time"][-1] == 10.0
    q3 = np.asarray(three["q"])
    assert q3.shape == (len(three), 2)
    # The run is not trivial: the arm swings by more than a radian.
    assert max(np.ptp(two["q1"]), np.ptp(two["q2"])) > 1.0
    for i, name in enumerate(("q1", "q2")):
        assert np.max(np.abs(two[name] - q3[:, i])) <= 1e-12, name
    for i, name in enumerate(("dq1", "dq2")):
        assert np.max(np.abs(two[name] - np.asarray(three["dq"])[:, i])) <= 1e-12, name


def slave3(fmu: str, messages: list) -> tuple:
    md, unzipdir = unpacked(str(fmu))
    slave = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p3")

    def log(env, status, category, message):
        messages.append((int(status), message.decode()))

    slave.instantiate(logMessage=log)
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def test_fmu_state_round_trip_and_misuse(plant3_fmu):
    messages = []
    slave, vr = slave3(plant3_fmu, messages)
    # A step before initialisation is refused, with a message naming the call.
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 0.01)
    assert messages[-1][0] == FMI3_ERROR and "fmi3DoStep is not allowed" in messages[-1][1]
    slave.reset()
    slave.enterInitializationMode(startTime=0.0)
    slave.setFloat64([vr["q1_0"], vr["q2_0"]], [-1.0, 0.5])
    slave.exitInitializationMode()
    assert slave.getFloat64([vr["q"]], 2) == [-1.0, 0.5]
    assert slave.getFloat64([vr["time"]]) == [0.0]
    slave.setFloat64([vr["tau"]], [100.0, -50.0])
    for k in range(50):
        slave.doStep(k * 0.01, 0.01)
    state = slave.getFMUState()
    serialized = slave.serializeFMUState(state)
    for k in range(50, 100):
        slave.doStep(k * 0.01, 0.01)
    at_one_second = slave.getFloat64([vr["q"], vr["dq"]], 4)
    assert slave.getFloat64([vr["time"]]) == pytest.approx([1.0], abs=1e-12)
    restored = slave.deserializeFMUState(serialized)
    slave.setFMUState(restored)
    assert slave.getFloat64([vr["time"]]) == pytest.approx([0.5], abs=1e-12)
    for k in range(50, 100):
        slave.doStep(k * 0.01, 0.01)
    assert slave.getFloat64([vr["q"], vr["dq"]], 4) == at_one_second
    # Misuse: an output set, a wrong count of values, a NaN, an unknown value reference.
    for call, expected in [
        (lambda: slave.setFloat64([vr["q"]], [0.0, 0.0]), "cannot set `q[1]` (vr 3): it is an output"),
        (lambda: slave.getFloat64([vr["q"]], 1), "nValues = 1, but the value references name 2"),
        (lambda: slave.setFloat64([vr["tau"]], [float("nan"), 0.0]), "must be a finite number"),
        (lambda: slave.getFloat64([9999]), "no Float64 variable with value reference 9999"),
        (lambda: slave.setFloat64([vr["time"]], [1.0]), "independent variable"),
    ]:
        with pytest.raises(FMICallException):
            call()
        assert messages[-1][0] == FMI3_ERROR and expected in messages[-1][1], messages[-1]
        # An error leaves the instance in the Error state; a restored state leaves it.
        slave.setFMUState(state)
    slave.freeFMUState(state)
    slave.freeFMUState(restored)
    slave.terminate()
    slave.freeInstance()
