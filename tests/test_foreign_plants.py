"""Proof on plants this project did not shape: two PythonFMU plants of other
shapes — a 1 x 1 thermal process with a 3 s dead time and Johansson's 2 x 2
non-minimum-phase quadruple tank — go through the whole tool chain a user runs:

    twolink experiment -> twolink identify -> twolink package --mpc-model -> closed loop

The closed loop of a set-point change runs under a plain fmpy FMU2Slave loop
(`cosim_loop.run_loop`) and under `twolink simulate --plant --mpc`; both must track
offset-free, keep the inputs within their hard bounds at every sample (one bound binds
during the transient), and agree with each other.
"""

import json
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg

import ssp_master
from cosim_loop import Unit, read_csv, run_loop
from pythonfmu_plants import LIBPYTHON, SOURCES, build
from pythonfmu_plants import run_twolink as twolink

sys.path.insert(0, str(SOURCES))
import quadruple_tank  # noqa: E402  (the plant's own equations: its known gain)


def tank_gain(v1=3.15, v2=3.15, eps=1e-6):
    """d(h1, h2)/d(v1, v2) at the operating point, from the closed-form equilibrium."""
    h0 = np.array(quadruple_tank.steady_levels(v1, v2)[:2])
    d1 = (np.array(quadruple_tank.steady_levels(v1 + eps, v2)[:2]) - h0) / eps
    d2 = (np.array(quadruple_tank.steady_levels(v1, v2 + eps)[:2]) - h0) / eps
    return np.column_stack([d1, d2])


def tank_rhp_zero(v1=3.15, v2=3.15, gamma1=0.43, gamma2=0.34):
    """The right-half-plane transmission zero (1/s) of the linearised tank (Johansson
    2000, eq. 6: det G(s) = 0 <=> gamma1 gamma2 (1 + s T3)(1 + s T4) = (1 - gamma1)(1 - gamma2),
    with T_i = (A_i / a_i) sqrt(2 h_i / g))."""
    h = quadruple_tank.steady_levels(v1, v2)
    t = [quadruple_tank.AREA[i] / quadruple_tank.OUTLET[i] * np.sqrt(2 * h[i] / quadruple_tank.G) for i in range(4)]
    poly = gamma1 * gamma2 * np.polymul([t[2], 1.0], [t[3], 1.0])
    poly[-1] -= (1 - gamma1) * (1 - gamma2)
    return float(max(np.roots(poly).real))


def transmission_zeros(a, b, c, d):
    """Finite z with [[A - zI, B], [C, D]] singular (square systems)."""
    n, m = b.shape
    pencil = np.block([[np.eye(n), np.zeros((n, m))], [np.zeros((c.shape[0], n + m))]])
    z = scipy.linalg.eigvals(np.block([[a, b], [c, d]]), pencil)
    return z[np.isfinite(z)]


@dataclass
class Case:
    """One plant and what the tool chain is asked to do with it."""
    source: str  # tests/fmus/<source>.py
    inputs: list
    outputs: list
    step: float  # communication step = sample time of the model and of the MPC (s)
    plant_params: dict
    experiment: list  # `twolink experiment` excitation arguments
    order: int  # the order `identify --order auto` must find
    fit_min: float  # validation fit (%) the identified model must reach on every output
    known_gain: np.ndarray  # the plant's steady-state gain at the operating point
    gain_rtol: float
    bounds: dict  # input -> (min, max), hard bounds of the MPC
    at_rest: list  # the inputs holding the plant at rest at its initial state
    mpc_params: dict
    reference: tuple  # (time of the set-point change, outputs before, outputs after)
    loop_steps: int
    settled_after: float  # time from which the tracking error is checked (s)
    error_max: float  # max |y - r| after settled_after, as a fraction of the step
    rhp_zero: float = None  # the plant's right-half-plane zero (1/s), if it has one


T0_THERMAL = 30.0  # the thermal process at rest at 20 W: 20 degC ambient + 0.5 degC/W * 20 W
H_OP = quadruple_tank.steady_levels(3.15, 3.15)
CASES = {
    # Dead time 3 s = 3 samples: a first-order lag plus three delay states, order 4.
    # Identification data are exact (noise free), so the model is exact: fit ~100 %.
    # Set-point +20 degC needs 60 W in steady state; the MPC asks more than the
    # heater's 100 W during the rise, so the upper bound binds.
    "thermal_dead_time": Case(
        source="thermal_process", inputs=["heater"], outputs=["temperature"], step=1.0,
        plant_params={"dead_time": 3.0, "initial_temperature": T0_THERMAL},
        experiment=["--excitation", "prbs", "--clock", "10", "--amplitude", "10", "--input-op", "20",
                    "--duration", "600", "--seed", "3"],
        order=4, fit_min=99.999, known_gain=np.array([[0.5]]), gain_rtol=1e-6,
        bounds={"heater": (0.0, 100.0)}, at_rest=[20.0],
        mpc_params={"Np": 40, "Nu": 5},
        reference=(20.0, [T0_THERMAL], [T0_THERMAL + 20.0]),
        loop_steps=240, settled_after=160.0, error_max=1e-9,
    ),
    # Non-minimum phase (gamma1 + gamma2 = 0.77 < 1): slow, with an inverse response.
    # The plant is nonlinear (outflow ~ sqrt(h)); +/-0.6 V PRBS around 3.15 V gives a
    # linear model within a few % of the linearised gain. Set-point +2.5 cm on both
    # levels; the pumps are limited to [0, 5] V, which binds during the transient.
    "quadruple_tank": Case(
        source="quadruple_tank", inputs=["v1", "v2"], outputs=["h1", "h2"], step=5.0,
        plant_params={},
        experiment=["--excitation", "prbs", "--clock", "6", "--amplitude", "0.6,0.6",
                    "--input-op", "3.15,3.15", "--duration", "3000", "--seed", "2"],
        order=4, fit_min=95.0, known_gain=tank_gain(), gain_rtol=0.05,
        bounds={"v1": (0.0, 5.0), "v2": (0.0, 5.0)}, at_rest=[3.15, 3.15],
        mpc_params={"Np": 40, "Nu": 5},
        reference=(50.0, list(H_OP[:2]), [H_OP[0] + 2.5, H_OP[1] + 2.5]),
        loop_steps=160, settled_after=600.0, error_max=0.002, rhp_zero=tank_rhp_zero(),
    ),
}


@pytest.fixture(scope="module", params=list(CASES))
def chain(request, twolink_bin, tmp_path_factory):
    """Build the plant with `pythonfmu build`, then experiment, identify and package its
    MPC FMU with twolink: the files and the case."""
    if not LIBPYTHON.is_file():
        pytest.skip(f"the interpreter has no shared libpython ({LIBPYTHON}) for a non-Python host")
    name = request.param
    case = CASES[name]
    out = tmp_path_factory.mktemp(name)
    plant = build(case.source, out)
    sets = [a for k, v in case.plant_params.items() for a in ("--set", f"{k}={v!r}")]
    data = out / "id.csv"
    twolink(twolink_bin, "experiment", "--fmu", plant, "--inputs", ",".join(case.inputs),
            "--outputs", ",".join(case.outputs), "--step", case.step, *case.experiment, *sets, "--out", data)
    model = out / "model.json"
    twolink(twolink_bin, "identify", "--data", data, "--inputs", ",".join(case.inputs),
            "--outputs", ",".join(case.outputs), "--order", "auto", "--out", model)
    mpc = out / "mpc.fmu"
    twolink(twolink_bin, "package", "--mpc-model", model, "--out-fmu", mpc)
    # The set-point change as the MPC's reference table (held, no preview): the
    # reference before at t_change - h, after from t_change on (linear interpolation
    # between the two rows falls on no sample instant).
    t_change, before, after = case.reference
    ref = out / "reference.csv"
    rows = [(0.0, before), (t_change - case.step, before), (t_change, after), (case.loop_steps * case.step, after)]
    ref.write_text("time," + ",".join(f"{y}_ref" for y in case.outputs) + "\n"
                   + "".join(f"{t!r}," + ",".join(repr(v) for v in vals) + "\n" for t, vals in rows))
    mpc_params = {"Ts": case.step, "reference_file": str(ref), "preview": "false", **case.mpc_params}
    # The estimator starts at the plant's rest state (the record's means, the model's
    # operating point, are not where the plant starts).
    mpc_params["start_at_rest"] = "true"
    for u, v in zip(case.inputs, case.at_rest):
        mpc_params[f"{u}_start"] = v
    for u, (lo, hi) in case.bounds.items():
        mpc_params[f"{u}_min"], mpc_params[f"{u}_max"] = lo, hi
    return dict(name=name, case=case, plant=plant, mpc=mpc, model=model, data=data,
                mpc_params={k: str(v) for k, v in mpc_params.items()})


def test_identified_model_fits_and_has_the_plants_gain(chain):
    case = chain["case"]
    m = json.loads(chain["model"].read_text())
    assert m["inputs"] == case.inputs and m["outputs"] == case.outputs and m["ts"] == case.step
    assert len(m["a"]) == case.order, f"order {len(m['a'])}"
    fit = m["metrics"]["validation"]["fit_percent"]
    assert min(fit) >= case.fit_min, fit
    a, b, c = (np.array(m[k]) for k in ("a", "b", "c"))
    gain = c @ np.linalg.solve(np.eye(len(a)) - a, b)
    np.testing.assert_allclose(gain, case.known_gain, rtol=case.gain_rtol, atol=0)
    if case.rhp_zero is not None:
        # The non-minimum-phase zero is identified where the linearised plant has it
        # (sampled: exp(s0 h); measured 1.0674 for 1.0659).
        zeros = transmission_zeros(a, b, c, np.array(m["d"]))
        expected = np.exp(case.rhp_zero * case.step)
        outside = zeros[np.abs(zeros) > 1]
        assert len(outside) == 1 and abs(outside[0] - expected) < 0.005, (zeros, expected)


def reference_at(case, t):
    t_change, before, after = case.reference
    return np.array(after if t >= t_change else before)


def test_closed_loop_tracks_offset_free_within_bounds_under_both_masters(chain, twolink_bin, tmp_path):
    case = chain["case"]
    h, n = case.step, case.loop_steps
    # 1. A plain fmpy loop of both FMUs (cosim_loop: at each sample the MPC gets the
    # latest measurement and its move is read, then the plant gets the move; both step),
    # the feed-through order of twolink's master.
    plant, mpc = Unit(str(chain["plant"]), "plant"), Unit(str(chain["mpc"]), "mpc")
    try:
        for k, v in case.plant_params.items():
            plant.set_param(k, repr(v))
        for k, v in chain["mpc_params"].items():
            mpc.set_param(k, v)
        connections = {("mpc", f"{y}_meas"): ("plant", y) for y in case.outputs}
        connections.update({("plant", u): ("mpc", u) for u in case.inputs})
        py = run_loop([mpc, plant], connections, {}, 0.0, h, n,
                      [(s, "plant", s) for s in case.inputs + case.outputs])
    finally:
        plant.free()
        mpc.free()
    # 2. twolink's master, wiring by names.
    out = tmp_path / "loop.csv"
    sets = [a for k, v in case.plant_params.items() for a in ("--set", f"plant.{k}={v!r}")]
    sets += [a for k, v in chain["mpc_params"].items() for a in ("--set", f"mpc.{k}={v}")]
    twolink(twolink_bin, "simulate", "--plant", chain["plant"], "--mpc", chain["mpc"],
            "--step", h, "--steps", n, *sets, "--out", out)
    rust = read_csv(out)

    t = rust["time"]
    np.testing.assert_allclose(py["time"], t, rtol=0, atol=1e-12)
    for s in case.inputs + case.outputs:
        # Same FMUs, same algorithm: the masters agree to rounding.
        err = np.max(np.abs(py[s] - rust[s]))
        assert err <= 1e-9 * max(1.0, np.max(np.abs(rust[s]))), f"{s}: max |fmpy - twolink| = {err:g}"
    for run in (py, rust):
        # Hard bounds at every sample; and one of them binds during the transient.
        for u, (lo, hi) in case.bounds.items():
            assert np.all(run[u] >= lo - 1e-9) and np.all(run[u] <= hi + 1e-9), (u, run[u].min(), run[u].max())
        assert any(np.any(np.abs(run[u] - hi) < 1e-6) or np.any(np.abs(run[u] - lo) < 1e-6)
                   for u, (lo, hi) in case.bounds.items()), "no bound is active during the transient"
        # Offset-free tracking of the new set-point.
        t_change, before, after = case.reference
        step = np.abs(np.array(after) - np.array(before))
        late = t >= case.settled_after
        for j, y in enumerate(case.outputs):
            r = np.array([reference_at(case, tk)[j] for tk in t])
            err = np.max(np.abs(run[y][late] - r[late]))
            assert err <= case.error_max * step[j], f"{y}: max |y - r| after {case.settled_after} s = {err:g}"
            # It moved: the output left its old value by most of the step.
            assert abs(run[y][-1] - before[j]) > 0.9 * step[j]


def test_fmpy_ssp_runner_equals_our_master_on_the_loop(chain, twolink_bin, tmp_path):
    """The loop as `twolink ssp` writes it (docs/own-fmu.md, "The same loop as an SSP 1.0
    archive"), its set-point and bounds as bindings (fmpy's runner sets no String, so the
    reference is the new constant, not the table): fmpy's SSP runner and `twolink simulate
    --coupling jacobi-from-zero` give the same trajectory bit for bit at h = Ts."""
    case = chain["case"]
    h, n = case.step, case.loop_steps
    params = {k: v for k, v in chain["mpc_params"].items() if k not in ("reference_file", "preview")}
    params.update({f"{y}_ref": repr(r) for y, r in zip(case.outputs, case.reference[2])})
    sets = [a for k, v in case.plant_params.items() for a in ("--set", f"plant.{k}={v!r}")]
    sets += [a for k, v in params.items() for a in ("--set", f"mpc.{k}={v}")]
    ssp = tmp_path / "loop.ssp"
    twolink(twolink_bin, "ssp", "--plant", chain["plant"], "--mpc", chain["mpc"], *sets, "--out", ssp)
    theirs = ssp_master.run_ssp(str(ssp), h, n * h)
    out = tmp_path / "jacobi.csv"
    twolink(twolink_bin, "simulate", "--plant", chain["plant"], "--mpc", chain["mpc"], "--step", h, "--steps", n,
            "--coupling", "jacobi-from-zero", *sets, "--out", out)
    ours = read_csv(out)
    for s in case.inputs + case.outputs:
        np.testing.assert_array_equal(theirs[f"plant.{s}"][:n], ours[s][1:], err_msg=s)
    # And the runner's loop reached the set-point.
    _, before, after = case.reference
    for y, r0, r in zip(case.outputs, before, after):
        assert abs(theirs[f"plant.{y}"][n - 1] - r) < 0.01 * abs(r - r0), y


def test_plot_of_the_loop(twolink_bin, tmp_path):
    """`twolink plot` (the README's fifth command): a PNG of the requested size, and a
    column the CSV does not have is refused by name."""
    csv = tmp_path / "loop.csv"
    csv.write_text("time,y,u\n" + "".join(f"{k * 0.5},{np.sin(k / 5)},{k % 3}\n" for k in range(100)))
    png = tmp_path / "loop.png"
    twolink(twolink_bin, "plot", "--data", csv, "--panel", "y", "--panel", "u,y", "--size", "640,480", "-o", png)
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    assert int.from_bytes(head[16:20], "big") == 640 and int.from_bytes(head[20:24], "big") == 480
    r = subprocess.run([twolink_bin, "plot", "--data", str(csv), "--panel", "nope", "-o", str(png)],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "nope" in r.stderr, r.stderr
