"""The plant FMU under fmpy: validation, physics against an independent reference,
start values, FMU state, and bad input."""

import math
import random
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

import reference_arm as ref
from conftest import TARGET
from fmi_harness import FMICallException, Slave

STATE = ["q1", "q2", "dq1", "dq2"]
#: The reference model's defaults (Table 1, no damping) and its hanging start, for the
#: tests of the undamped physics; the FMU's own defaults add damping (200, 100) and start
#: 0.3 rad below q* (test_default_experiment_matches_the_reference).
UNDAMPED_HANGING = dict(b1=0.0, b2=0.0, q1_0=-math.pi / 2, q2_0=0.0)


def run_zoh(slave, t_grid, tau):
    """Drive the FMU on a grid with torques held per interval; returns (N+1, 4) states."""
    out = [slave.get(*STATE)]
    for k in range(len(t_grid) - 1):
        slave.set(tau1=tau[k][0], tau2=tau[k][1])
        slave.raw.doStep(t_grid[k], t_grid[k + 1] - t_grid[k])
        out.append(slave.get(*STATE))
    return np.array(out)


def test_validate_fmu_reports_no_problems(plant_fmu):
    assert validate_fmu(plant_fmu) == []


def test_binaries_are_stored_uncompressed_and_extract_bit_exact(plant_fmu, mpc_fmu):
    """`twolink package` stores the shared libraries (zip method Stored: an importer copies
    instead of inflating 1-3 MB at every load) and deflates the rest; both FMUs still pass
    fmpy's validation (the plant's above, the MPC's in test_mpc_fmu.py) and zipfile's CRC
    check, and the archived library is byte for byte the one the build script of
    src/bundle built (target/embedded-fmus/<host>/release) and the tool carries."""
    release_dirs = sorted(TARGET.glob("embedded-fmus/*/release"))
    assert len(release_dirs) == 1, release_dirs
    release_dir = release_dirs[0]
    for fmu in (plant_fmu, mpc_fmu):
        with zipfile.ZipFile(fmu) as z:
            assert z.testzip() is None, fmu  # every entry's CRC-32 matches
            infos = {i.filename: i for i in z.infolist()}
            binaries = [n for n in infos if n.startswith("binaries/")]
            assert binaries, fmu
            for name, info in infos.items():
                want = zipfile.ZIP_STORED if name in binaries else zipfile.ZIP_DEFLATED
                assert info.compress_type == want, (fmu, name, info.compress_type)
            for name in binaries:
                built = release_dir / ("lib" + Path(name).name)
                assert z.read(name) == built.read_bytes(), (fmu, name)
    assert validate_fmu(mpc_fmu) == []


def test_default_experiment_matches_the_reference(plant_fmu):
    """`fmpy simulate` with nothing set: the damped arm (b = 200, 100) released at rest
    from its default pose (link 2 0.3 rad below horizontal) under zero torque falls and
    settles hanging; DOP853 reference within 1e-8 rad."""
    result = simulate_fmu(plant_fmu)  # DefaultExperiment: 0..10 s, step 0.01 s
    assert result["time"][-1] == pytest.approx(10.0)
    assert len(result) == 1001
    p = ref.ArmParams(b1=200.0, b2=100.0)
    x0 = np.array([-math.pi / 2, math.pi / 2 - 0.3, 0.0, 0.0])
    expected = ref.simulate_zoh(p, x0, result["time"], np.zeros((len(result) - 1, 2)))
    got = np.column_stack([result[n] for n in STATE])
    assert np.max(np.abs(got[:, :2] - expected[:, :2])) < 1e-8
    # It fell towards hanging (link 2 swings down by more than a radian).
    assert result["q2"][0] - np.min(result["q2"]) > 1.0


def test_multisine_run_matches_dop853_reference(plant_fmu):
    """10 s open loop under a multisine, communication step 0.01 s: the FMU's RK4 agrees
    with scipy's DOP853 at rtol = atol = 1e-12 within 1e-8 rad."""
    p = ref.ArmParams()
    t = np.linspace(0.0, 10.0, 1001)
    tau = np.array([ref.multisine_torque(p, tk) for tk in t])
    expected = ref.simulate_zoh(p, ref.HANGING, t, tau)
    slave = Slave(plant_fmu)
    slave.initialize(**UNDAMPED_HANGING)
    got = run_zoh(slave, t, tau)
    slave.free()
    assert np.max(np.abs(got[:, :2] - expected[:, :2])) < 1e-8
    assert np.max(np.abs(got[:, 2:] - expected[:, 2:])) < 1e-7
    # The run is not trivial: the arm swings far from the start pose.
    assert np.max(np.abs(got[:, 0] - got[0, 0])) > 0.5


@pytest.mark.parametrize("h, t_end", [(1e-4, 0.05), (0.1, 5.0), (1.0, 10.0)])
def test_any_communication_step_matches_reference(plant_fmu, h, t_end):
    p = ref.ArmParams(b1=20.0, b2=10.0)
    n = int(round(t_end / h))
    t = np.linspace(0.0, t_end, n + 1)
    tau = np.array([ref.multisine_torque(p, tk) for tk in t])
    x0 = np.array([-1.2, 0.4, 0.3, -0.2])
    expected = ref.simulate_zoh(p, x0, t, tau)
    slave = Slave(plant_fmu)
    slave.initialize(b1=20.0, b2=10.0, q1_0=x0[0], q2_0=x0[1], dq1_0=x0[2], dq2_0=x0[3])
    got = run_zoh(slave, t, tau)
    slave.free()
    assert np.max(np.abs(got[:, :2] - expected[:, :2])) < 1e-8


def test_energy_is_conserved_without_damping_or_torque(plant_fmu):
    p = ref.ArmParams()
    slave = Slave(plant_fmu)
    slave.initialize(b1=0.0, b2=0.0, q1_0=-math.pi / 4, q2_0=math.pi / 3)
    t = np.linspace(0.0, 10.0, 1001)
    states = run_zoh(slave, t, np.zeros((len(t), 2)))
    slave.free()
    energy = np.array([ref.total_energy(p, x) for x in states])
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-9
    assert np.ptp(states[:, 0]) > 0.5  # it really swings


def test_start_values_and_tip_position(plant_fmu):
    slave = Slave(plant_fmu)
    md = slave.md
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    assert starts["m1"] == 50.0 and starts["m2"] == 150.0
    assert starts["lc2"] == 0.8 and starts["I2"] == 50.0 and starts["g"] == 9.81
    assert starts["q1_0"] == pytest.approx(-math.pi / 2)
    slave.raw.setupExperiment(startTime=0.0)
    slave.raw.enterInitializationMode()
    slave.set(q1_0=0.0, q2_0=math.pi / 2)
    # During initialisation the outputs already show the start pose.
    q1, q2, x, y = slave.get("q1", "q2", "x_tip", "y_tip")
    assert (q1, q2) == (0.0, pytest.approx(math.pi / 2))
    assert x == pytest.approx(1.0) and y == pytest.approx(1.0)
    slave.raw.exitInitializationMode()
    slave.free()


def test_fmu_state_round_trip_is_bit_exact(plant_fmu):
    p = ref.ArmParams()
    slave = Slave(plant_fmu)
    slave.initialize()
    h = 0.01
    t = 0.0
    for k in range(100):
        slave.set(tau1=ref.multisine_torque(p, t)[0], tau2=ref.multisine_torque(p, t)[1])
        slave.raw.doStep(t, h)
        t = (k + 1) * h
    saved = slave.raw.getFMUstate()
    blob = slave.raw.serializeFMUstate(saved)

    def continue_run(t0):
        rows = []
        for k in range(100):
            tk = t0 + k * h
            tau = ref.multisine_torque(p, tk)
            slave.set(tau1=tau[0], tau2=tau[1])
            slave.raw.doStep(tk, h)
            rows.append(slave.get(*STATE))
        return rows

    first = continue_run(t)
    slave.raw.setFMUstate(saved)
    assert slave.raw.getRealStatus(2) == pytest.approx(t)  # fmi2LastSuccessfulTime
    second = continue_run(t)
    assert first == second  # bit for bit
    restored = slave.raw.deSerializeFMUstate(blob)
    slave.raw.setFMUstate(restored)
    third = continue_run(t)
    assert first == third
    slave.raw.freeFMUstate(saved)
    slave.raw.freeFMUstate(restored)
    slave.free()


def test_nan_torque_is_refused_with_a_message_naming_it(plant_fmu):
    slave = Slave(plant_fmu)
    slave.initialize()
    before = slave.get(*STATE)
    with pytest.raises(FMICallException):
        slave.set(tau2=float("nan"))
    assert "tau2" in slave.log_text() and "finite" in slave.log_text()
    # Nothing was applied; the instance is in the Error state until reset.
    assert slave.get(*STATE) == before
    with pytest.raises(FMICallException):
        slave.raw.doStep(0.0, 0.01)
    slave.raw.reset()
    slave.initialize()
    slave.raw.doStep(0.0, 0.01)
    slave.free()


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("m1", 0.0, "m1"),
        ("m2", -1.0, "m2"),
        ("I1", -0.1, "I1"),
        ("lc1", 1.5, "lc1"),
        ("lc2", 1.2, "lc2"),  # > l2 = 1.0
    ],
)
def test_non_physical_parameter_fails_at_exit_initialization(plant_fmu, name, value, words):
    slave = Slave(plant_fmu)
    slave.raw.setupExperiment(startTime=0.0)
    slave.set(**{name: value})
    slave.raw.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.raw.exitInitializationMode()
    assert words in slave.log_text() and "fmi2ExitInitializationMode" in slave.log_text()
    slave.free()


def test_outputs_and_fixed_parameters_cannot_be_set_after_initialization(plant_fmu):
    slave = Slave(plant_fmu)
    slave.initialize()
    with pytest.raises(FMICallException):
        slave.set(q1=0.3)
    assert "q1" in slave.log_text() and "output" in slave.log_text()
    slave.raw.reset()
    slave.initialize()
    with pytest.raises(FMICallException):
        slave.set(m2=10.0)
    assert "m2" in slave.log_text() and "fixed parameter" in slave.log_text()
    slave.free()


def test_illegal_calls_are_refused_and_named(plant_fmu):
    slave = Slave(plant_fmu)
    with pytest.raises(FMICallException):
        slave.raw.doStep(0.0, 0.01)  # before initialisation
    assert "fmi2DoStep is not allowed in state Instantiated" in slave.log_text()
    slave.raw.reset()
    slave.initialize()
    with pytest.raises(FMICallException):
        slave.raw.doStep(0.5, 0.01)  # wrong communication point
    assert "currentCommunicationPoint" in slave.log_text()
    slave.raw.reset()
    slave.initialize()
    with pytest.raises(FMICallException):
        slave.raw.doStep(0.0, -0.01)
    assert "communicationStepSize" in slave.log_text()
    slave.free()


def test_random_call_sequences_never_crash_the_host(plant_fmu):
    """Thousands of random calls, legal or not, with bad arguments and NULL pointers:
    every call returns a valid status and a reset always brings the instance back."""
    rng = random.Random(20261213)
    slave = Slave(plant_fmu)
    raw = slave.raw
    c = raw.component
    vrs = list(slave.vr.values()) + [999, 0]
    calls = [
        lambda: raw.fmi2SetupExperiment(c, 0, 0.0, rng.choice([0.0, 1.0, float("nan")]), 0, 0.0),
        lambda: raw.fmi2EnterInitializationMode(c),
        lambda: raw.fmi2ExitInitializationMode(c),
        lambda: raw.fmi2DoStep(c, rng.choice([0.0, 0.01, 1.0]), rng.choice([0.01, -1.0, 0.0, 1e-4]), 0),
        lambda: raw.fmi2Terminate(c),
        lambda: raw.fmi2CancelStep(c),
        lambda: raw.fmi2GetReal(c, None, 2, None),
        lambda: raw.fmi2SetReal(c, None, 1, None),
        lambda: raw.fmi2GetFMUstate(c, None),
        lambda: raw.fmi2SetFMUstate(c, None),
        lambda: raw.fmi2SerializedFMUstateSize(c, None, None),
        lambda: raw.fmi2GetDirectionalDerivative(c, None, 0, None, 0, None, None),
        lambda: raw.fmi2GetRealStatus(c, 2, None),
        lambda: raw.fmi2GetBooleanStatus(c, rng.randrange(0, 6), None),
        lambda: raw.fmi2SetDebugLogging(c, 1, 0, None),
    ]
    statuses = set()
    for i in range(3000):
        if rng.random() < 0.3:
            vr = rng.choice(vrs)
            value = rng.choice([0.0, 1.0, float("nan"), float("inf"), -5.0, 1e300])
            try:
                slave.raw.setReal([vr], [value])
                statuses.add(0)
            except FMICallException as e:
                statuses.add(e.status)
            try:
                slave.raw.getReal([vr])
            except FMICallException as e:
                statuses.add(e.status)
        else:
            try:
                status = rng.choice(calls)()
                statuses.add(status)
            except FMICallException as e:
                statuses.add(e.status)
        if i % 500 == 499:
            raw.fmi2Reset(c)
    assert statuses <= {0, 1, 2, 3}
    assert 3 in statuses  # plenty of illegal calls were refused
    # After all that, a reset gives a working instance with correct physics.
    assert raw.fmi2Reset(c) == 0
    slave.initialize(**{**UNDAMPED_HANGING, "q1_0": -1.0})
    slave.raw.doStep(0.0, 0.01)
    q1 = slave.get("q1")[0]
    p = ref.ArmParams()
    expected = ref.simulate_zoh(p, np.array([-1.0, 0.0, 0.0, 0.0]), [0.0, 0.01], np.zeros((1, 2)))
    assert q1 == pytest.approx(expected[1, 0], abs=1e-12)
    slave.free()


def test_wrong_guid_is_refused(plant_fmu):
    from fmi_harness import unpacked
    from fmpy.fmi2 import FMU2Slave

    md, unzipdir = unpacked(plant_fmu)
    slave = FMU2Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bad",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()
