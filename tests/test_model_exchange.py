"""The plant FMU's Model Exchange interface (one archive, one binary, with
Co-Simulation): fmpy's CVode run against the RK4 Co-Simulation run, the derivatives
against the independent Python equations of motion, and the Model Exchange call
sequence (misuse returns fmi2Error with a message, never a crash)."""

import ctypes
import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu

import reference_arm as ref
from fmi_harness import FMICallException, Slave, capture_all, logging_callbacks, unpacked

STATES = ["q1", "q2", "dq1", "dq2"]
FMI2_ERROR = 3


def model_exchange_instance(fmu: str, name: str = "me") -> FMU2Model:
    md, unzipdir = unpacked(fmu)
    model = FMU2Model(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.modelExchange.modelIdentifier, instanceName=name)
    model.instantiate(callbacks=logging_callbacks())
    return model


def initialise(model: FMU2Model, vr, **parameters):
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    if parameters:
        model.setReal([vr[n] for n in parameters], list(parameters.values()))
    model.exitInitializationMode()


def test_model_description_declares_both_interfaces_and_the_states(plant_fmu):
    md = read_model_description(plant_fmu)
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "twolink_plant"
    assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in STATES]
    assert [d.variable.derivative.name for d in md.derivatives] == STATES
    assert md.numberOfEventIndicators == 0
    assert validate_fmu(plant_fmu) == []


def test_cvode_run_equals_the_co_simulation_run(plant_fmu):
    """The default experiment (10 s, tau = 0: the damped arm falls from its start pose)
    under fmpy's CVode (Model Exchange, tolerance from the DefaultExperiment) and under the
    FMU's own RK4 (Co-Simulation): the angles agree within 1e-6 rad at every output point."""
    cs = simulate_fmu(plant_fmu, fmi_type="CoSimulation")
    me = simulate_fmu(plant_fmu, fmi_type="ModelExchange")
    np.testing.assert_array_equal(cs["time"], me["time"])
    assert cs["time"][-1] == 10.0
    # The run is not trivial: the arm swings by more than a radian.
    assert np.ptp(cs["q1"]) > 1.0 or np.ptp(cs["q2"]) > 1.0
    for q in ("q1", "q2"):
        assert np.max(np.abs(cs[q] - me[q])) < 1e-6, q


def test_derivatives_are_the_equations_of_motion(plant_fmu):
    md, _ = unpacked(plant_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    model = model_exchange_instance(plant_fmu)
    initialise(model, vr)
    assert model.newDiscreteStates() == (False, False, False, False, False, 0.0)
    model.enterContinuousTimeMode()
    x = np.array([-1.2, 0.7, 0.3, -0.8])
    model.setTime(1.5)
    model.setContinuousStates((ctypes.c_double * 4)(*x), 4)
    model.setReal([vr["tau1"], vr["tau2"]], [300.0, -150.0])
    dx = (ctypes.c_double * 4)()
    model.getDerivatives(dx, 4)
    p = ref.ArmParams(b1=200.0, b2=100.0)  # the FMU's default damping
    ddq = ref.acceleration(p, x[:2], x[2:], np.array([300.0, -150.0]))
    np.testing.assert_allclose(list(dx), [x[2], x[3], ddq[0], ddq[1]], rtol=1e-12, atol=1e-12)
    got = (ctypes.c_double * 4)()
    model.getContinuousStates(got, 4)
    np.testing.assert_array_equal(list(got), x)
    np.testing.assert_array_equal(model.getReal([vr[s] for s in STATES]), x)
    model.getNominalsOfContinuousStates(got, 4)
    assert list(got) == [1.0] * 4
    assert model.completedIntegratorStep() == (False, False)
    model.enterEventMode()
    model.terminate()
    model.freeInstance()


def status_of(call) -> int:
    """The status a call returned (fmpy raises on fmi2Error; ctypes calls return it)."""
    try:
        return call()
    except FMICallException as e:
        return e.status


def _misuse(model, vr):
    """(description, call, words the log must contain) for calls the standard forbids
    or arguments it does not allow, each from a freshly initialised instance in Event Mode."""
    four = (ctypes.c_double * 4)()
    do_step = model.dll.fmi2DoStep  # exported (one binary), not bound by FMU2Model
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    return [
        ("states in Event Mode", lambda: model.fmi2SetContinuousStates(model.component, four, 4),
         "fmi2SetContinuousStates is not allowed in state EventMode"),
        ("integrator step in Event Mode", lambda: model.fmi2CompletedIntegratorStep(
            model.component, 1, ctypes.byref(ctypes.c_int()), ctypes.byref(ctypes.c_int())),
         "fmi2CompletedIntegratorStep is not allowed"),
        ("a co-simulation step", lambda: do_step(model.component, 0.0, 0.01, 1),
         "fmi2DoStep is not allowed in state EventMode"),
        ("wrong state count", lambda: model.fmi2GetDerivatives(model.component, four, 3),
         "3 elements, but the FMU has 4 continuous states"),
        ("NULL derivatives", lambda: model.fmi2GetDerivatives(model.component, None, 4),
         "derivatives is NULL"),
        ("event indicators", lambda: model.fmi2GetEventIndicators(model.component, four, 1),
         "no event indicators"),
        ("non-finite time", lambda: model.fmi2SetTime(model.component, math.nan),
         "must be finite"),
    ]


def test_model_exchange_misuse_returns_error_and_reset_recovers(plant_fmu):
    md, _ = unpacked(plant_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    model = model_exchange_instance(plant_fmu, "misuse")
    # Before initialisation.
    with capture_all() as log:
        with pytest.raises(FMICallException) as e:
            model.getDerivatives((ctypes.c_double * 4)(), 4)
    assert e.value.status == FMI2_ERROR
    assert any("fmi2GetDerivatives is not allowed in state Instantiated" in m for _, _, m in log)
    model.fmi2Reset(model.component)
    for description, call, words in _misuse(model, vr):
        initialise(model, vr)
        with capture_all() as log:
            status = status_of(call)
        assert status == FMI2_ERROR, description
        assert any(words in m for _, _, m in log), (description, log)
        # The instance is in the Error state until reset.
        assert status_of(lambda: model.fmi2EnterContinuousTimeMode(model.component)) == FMI2_ERROR
        assert model.fmi2Reset(model.component) == 0
    # A NaN state is refused, naming the state.
    initialise(model, vr)
    model.enterContinuousTimeMode()
    bad = (ctypes.c_double * 4)(0.0, math.nan, 0.0, 0.0)
    with capture_all() as log:
        assert status_of(lambda: model.fmi2SetContinuousStates(model.component, bad, 4)) == FMI2_ERROR
    assert any("state `q2`" in m for _, _, m in log), log
    # After all that, a reset gives a working instance.
    assert model.fmi2Reset(model.component) == 0
    initialise(model, vr, q1_0=-1.0)
    model.enterContinuousTimeMode()
    x = (ctypes.c_double * 4)()
    model.getContinuousStates(x, 4)
    assert list(x) == [-1.0, math.pi / 2 - 0.3, 0.0, 0.0]
    model.terminate()
    model.freeInstance()


def test_model_exchange_calls_on_a_co_simulation_instance_are_refused(plant_fmu):
    slave = Slave(plant_fmu, "cs")
    four = (ctypes.c_double * 4)()
    nominals = slave.raw.dll.fmi2GetNominalsOfContinuousStates
    nominals.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    assert nominals(slave.raw.component, four, 4) == FMI2_ERROR
    assert "instance was created for Co-Simulation" in slave.log_text()
    slave.free()


def test_the_mpc_fmu_stays_co_simulation_only(mpc_fmu):
    md = read_model_description(mpc_fmu)
    assert md.modelExchange is None and md.derivatives == []


def test_random_model_exchange_call_sequences_never_crash_the_host(plant_fmu):
    """Thousands of random Model Exchange calls, legal or not, with wrong lengths and NULL
    pointers: every call returns a valid status, and a reset always brings the instance back."""
    import random

    rng = random.Random(20261216)
    md, _ = unpacked(plant_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    model = model_exchange_instance(plant_fmu, "fuzz")
    c = model.component
    buf = (ctypes.c_double * 4)()
    flag = ctypes.c_int()
    do_step = model.dll.fmi2DoStep
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    n = lambda: rng.choice([0, 3, 4, 5])  # noqa: E731
    ptr = lambda: rng.choice([buf, None])  # noqa: E731
    calls = [
        lambda: model.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
        lambda: model.fmi2EnterInitializationMode(c),
        lambda: model.fmi2ExitInitializationMode(c),
        lambda: model.fmi2EnterEventMode(c),
        lambda: model.fmi2NewDiscreteStates(c, None),
        lambda: model.fmi2EnterContinuousTimeMode(c),
        lambda: model.fmi2CompletedIntegratorStep(c, 1, ctypes.byref(flag), rng.choice([ctypes.byref(flag), None])),
        lambda: model.fmi2SetTime(c, rng.choice([0.0, 1.0, math.inf])),
        lambda: model.fmi2SetContinuousStates(c, ptr(), n()),
        lambda: model.fmi2GetContinuousStates(c, ptr(), n()),
        lambda: model.fmi2GetDerivatives(c, ptr(), n()),
        lambda: model.fmi2GetNominalsOfContinuousStates(c, ptr(), n()),
        lambda: model.fmi2GetEventIndicators(c, ptr(), rng.choice([0, 1])),
        lambda: model.fmi2Terminate(c),
        lambda: do_step(c, 0.0, 0.01, 0),
    ]
    statuses = set()
    for i in range(3000):
        if rng.random() < 0.2:
            for k in range(4):
                buf[k] = rng.choice([0.0, 1.0, math.nan, -5.0, 1e300])
        statuses.add(status_of(rng.choice(calls)))
        if i % 500 == 499:
            model.fmi2Reset(c)
    assert statuses <= {0, 1, 2, 3}
    assert {0, 3} <= statuses  # plenty of legal calls worked, plenty of illegal ones were refused
    assert model.fmi2Reset(c) == 0
    initialise(model, vr)
    model.enterContinuousTimeMode()
    model.getContinuousStates(buf, 4)
    assert list(buf) == [-math.pi / 2, math.pi / 2 - 0.3, 0.0, 0.0]
    model.freeInstance()
