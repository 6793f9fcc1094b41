"""The packaged MPC FMU on the nonlinear plant under fmpy, and a shortened
`twolink paper` run.

Closed-loop tolerances: steady-state error < 1e-3 rad on both joints over
the last second, and the torque bounds given to the MPC hold on every step (to 1e-9 N·m:
the controller projects its move onto the bounds).
"""

import math
import re
import subprocess

import numpy as np

from cosim_loop import Unit, read_csv, run_loop

HALF_PI = math.pi / 2
U_MAX = 3000.0


def _bound_names(mpc):
    """Names of the MPC FMU's torque-bound parameters (lower and upper, per joint)."""
    names = set(mpc.vr)
    lo = [n for n in names if re.fullmatch(r"(u_min|tau_min|tau1_min|tau2_min|u_min_?\d)", n)]
    hi = [n for n in names if re.fullmatch(r"(u_max|tau_max|tau1_max|tau2_max|u_max_?\d)", n)]
    return sorted(lo), sorted(hi)


def test_packaged_mpc_tracks_the_paper_setpoint_under_fmpy(plant_fmu, mpc_fmu):
    mpc = Unit(mpc_fmu, "mpc")
    lo, hi = _bound_names(mpc)
    assert lo and hi, f"no torque-bound parameters among {sorted(mpc.vr)}"
    for n in lo:
        mpc.set_param(n, repr(-U_MAX))
    for n in hi:
        mpc.set_param(n, repr(U_MAX))
    # Weights, scale factors and estimator at their defaults (MATLAB's, on scaled variables).
    plant = Unit(plant_fmu, "plant")
    # Start 0.3 rad below the set-point on joint 2, damped plant (as in `twolink paper`).
    for k, v in {"q1_0": -HALF_PI, "q2_0": HALF_PI - 0.3, "b1": 200.0, "b2": 100.0}.items():
        plant.set_param(k, repr(v))
    n, h = 300, 0.05
    py = run_loop(
        [mpc, plant],
        {("mpc", "q1_meas"): ("plant", "q1"), ("mpc", "q2_meas"): ("plant", "q2"),
         ("plant", "tau1"): ("mpc", "tau1"), ("plant", "tau2"): ("mpc", "tau2")},
        {("mpc", "q1_ref"): lambda k, t: -HALF_PI, ("mpc", "q2_ref"): lambda k, t: HALF_PI},
        0.0, h, n,
        [(v, "plant", v) for v in ["tau1", "tau2", "q1", "q2"]],
    )
    mpc.free()
    plant.free()
    last = int(round(1.0 / h))
    for j, ref in [(1, -HALF_PI), (2, HALF_PI)]:
        e = np.abs(np.mean(py[f"q{j}"][-last:]) - ref)
        assert e < 1e-3, f"joint {j}: steady-state error {e:g} rad"
        tau = py[f"tau{j}"]
        assert np.all(np.isfinite(tau))
        assert np.max(np.abs(tau)) <= U_MAX + 1e-9, f"joint {j}: |tau| {np.max(np.abs(tau))}"
    # Holding torque at the set-point is about 1177 N·m per joint (docs/paper.md): the
    # controller ends near it (damping adds nothing at rest).
    assert abs(py["tau2"][-1] - 9.81 * 150 * 0.8) < 20


def test_short_paper_run_writes_report_figures_and_numbers(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    out = tmp_path / "paper"
    args = [twolink_bin, "paper", "--out", str(out), "--samples", "2001", "--seed", "3",
            "--plant", plant_fmu, "--mpc", mpc_fmu, "--scheduling", "swing-up"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "6/6" in r.stderr  # progress was shown
    report = (out / "report.md").read_text()
    pngs = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert len(pngs) >= 10, pngs
    for fig in ["fig4_link1_angle.png", "fig5_link2_angle.png", "fig6_joint1_torque.png", "fig7_joint2_torque.png"]:
        assert fig in pngs
    for p in pngs:
        data = (out / p).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, p
    for section in ["## 1.", "## 2.", "## 4.", "## 5. Trajectory tracking", "## 6. Paper vs this implementation"]:
        assert section in report
    # Identification table: three rows, each with numeric order, horizon, fits, MSE, FPE.
    id_rows = [l for l in report.splitlines() if re.match(r"\| (order1|order2|auto) \| \d+ \| \d+ \|", l)]
    assert len(id_rows) == 3, id_rows
    # The validation fits (paper split, q1 / q2, %) of this run: the low orders cannot hold
    # the arm's dynamics, the automatic order 4 can (to 0.05 points, for CPU-dependent
    # rounding; tests/paper_pipeline.rs checks the same run in process).
    expected = {"order1": (1, [14.42, 5.69]), "order2": (2, [17.77, 36.70]), "auto": (4, [97.20, 80.42])}
    for row in id_rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        order, fits = expected[cells[0]]
        assert int(cells[1]) == order, row
        assert np.allclose([float(x) for x in cells[3].split("/")], fits, rtol=0, atol=0.05), row
        assert float(cells[4]) > 0 and float(cells[5]) > 0  # MSE, FPE
    # Metrics table: 2 tasks x 4 controllers (physics, order1, order2, auto) x 2 joints,
    # numbers in every numeric column.
    section4 = report.split("## 4.")[1].split("## 5.")[0]
    m_rows = [l for l in section4.splitlines() if re.match(r"\| (set-point|circle) \| ", l)]
    assert len(m_rows) == 16, m_rows
    assert {r.split("|")[2].strip() for r in m_rows} == {"physics", "order1", "order2", "auto"}
    for row in m_rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        for c in cells[5:9]:  # ss error, RMS, peak torque, peak deviation
            assert math.isfinite(float(c)), row
    # Tracking table: 3 tasks x 4 controllers x (held, preview); the swing-up target met.
    section5 = report.split("## 5.")[1].split("## 6.")[0]
    t_rows = [l for l in section5.splitlines() if re.match(r"\| (circle|swing-up|line) \| \w+ \| (held|preview) \|", l)]
    assert len(t_rows) == 24, t_rows
    assert re.search(r"\| swing-up from hanging with preview.*\| reached \|", section5), section5
    for task in ["circle", "swing-up", "line"]:
        assert f"fig_tracking_{task}_tip.png" in pngs and f"fig_tracking_{task}_errors.png" in pngs
    assert "TODO" not in report and not re.search(r"\b(nan|NaN|inf)\b", report)
    # Markdown tables stay well-formed: every row of a table has as many cells as its header.
    lines = report.splitlines()
    for i, l in enumerate(lines):
        if l.startswith("|---"):
            n = lines[i - 1].count("|")
            j = i + 1
            while j < len(lines) and lines[j].startswith("|"):
                assert lines[j].count("|") == n, lines[j]
                j += 1
    # CSVs are byte-identical on a re-run with the same seed.
    first = {p.name: p.read_bytes() for p in out.glob("*.csv")}
    assert {"identification.csv", "closed_loop_setpoint_order2.csv", "closed_loop_circle_auto.csv"} <= set(first)
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert {p.name: p.read_bytes() for p in out.glob("*.csv")} == first
    ident = read_csv(out / "identification.csv")
    assert len(ident["time"]) == 2001


def test_packaged_default_model_is_reproduced_by_the_pipeline(twolink_bin, plant_fmu, mpc_fmu, tmp_path):
    """The MPC FMU's default resources/model.json is the order-4 model of the full
    `twolink paper` run (seed 1): rerunning the pipeline gives the same matrices."""
    import json
    import zipfile

    out = tmp_path / "full"
    r = subprocess.run([twolink_bin, "paper", "--out", str(out), "--plant", plant_fmu, "--mpc", mpc_fmu],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rerun = json.loads((out / "model_auto.json").read_text())
    with zipfile.ZipFile(mpc_fmu) as z:
        packaged = json.loads(z.read("resources/model.json"))
    assert packaged["inputs"] == rerun["inputs"] and packaged["outputs"] == rerun["outputs"]
    # Equal to round-off (the linear algebra may pick other SIMD kernels on another CPU).
    for key in ("ts", "a", "b", "c", "d", "u0", "y0"):
        np.testing.assert_allclose(packaged[key], rerun[key], rtol=1e-9, atol=1e-12, err_msg=key)
