"""The Rust MPC's first move agrees with an independent Python solution of the same QP.

The reference is built here from the model matrices alone, in a different formulation
from the Rust code: a sparse (non-condensed) QP over absolute inputs u_0..u_{Np-1},
plant states x_1..x_Np and the slack, with the dynamics, MATLAB's move blocking
(u_j = u_{Nu-1} for j >= Nu) and the bounds on *every* step of the horizon as explicit
constraints, solved by clarabel's Python package. The Rust side is driven through the
example binary `first_move` (JSON in, JSON out). Also checks the estimator's DARE
solution against scipy.

Tolerance: |u_rust - u_ref| <= 1e-6 * max(1, |u|) (torques are O(10..1000) N·m; both
solvers stop at a 1e-10 gap on a QP whose cost is ~1e-5 per N·m²).
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

clarabel = pytest.importorskip("clarabel")

ROOT = Path(__file__).resolve().parents[1]
TS = 0.05


def arm_model():
    """Arm linearised at the hanging equilibrium (docs/paper.md, Table 1, damping 200/100)."""
    m1, m2, l1, lc1, lc2, i1, i2, g = 50.0, 150.0, 1.0, 0.5, 0.8, 5.0, 50.0, 9.81
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2) + i2
    m22 = m2 * lc2**2 + i2
    M = np.array([[m11, m12], [m12, m22]])
    K = g * np.array([[m1 * lc1 + m2 * l1 + m2 * lc2, m2 * lc2], [m2 * lc2, m2 * lc2]])
    D = np.diag([200.0, 100.0])
    Mi = np.linalg.inv(M)
    Ac = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ D]])
    Bc = np.vstack([np.zeros((2, 2)), Mi])
    E = sla.expm(np.block([[Ac, Bc], [np.zeros((2, 6))]]) * TS)
    A, B = E[:4, :4], E[:4, 4:]
    C = np.hstack([np.eye(2), np.zeros((2, 2))])
    return dict(ts=TS, a=A, b=B, c=C, d=np.zeros((2, 2)), u0=np.array([15.0, -4.0]),
                y0=np.array([-np.pi / 2, 0.0]), inputs=["tau1", "tau2"], outputs=["q1", "q2"])


def model_json(m):
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in m.items()}


def defaults(nu, ny):
    inf = np.inf
    return dict(prediction_horizon=100, control_horizon=5, output_weights=[1.0] * ny,
                input_weights=[0.0] * nu, input_rate_weights=[0.1] * nu,
                u_min=[-inf] * nu, u_max=[inf] * nu, du_min=[-inf] * nu, du_max=[inf] * nu,
                y_min=[-inf] * ny, y_max=[inf] * ny, ecr_weight=1e5, input_target=None)


def reference_first_move(m, s, x_filtered, u_last, r):
    """Sparse QP, variables v = [u_0..u_{Np-1}, x_1..x_Np, eps]; returns u_0 and cost.
    Weights and the slack act on variables divided by the scale factors (MATLAB's
    ScaleFactor; the model's spans, 1 without)."""
    A, B, C, u0, y0 = m["a"], m["b"], m["c"], m["u0"], m["y0"]
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    su = np.asarray(m.get("input_span", np.ones(nu)), dtype=float)
    sy = np.asarray(m.get("output_span", np.ones(ny)), dtype=float)
    Np, Nu = s["prediction_horizon"], s["control_horizon"]
    x0 = np.asarray(x_filtered[:nx])
    d = np.asarray(x_filtered[nx:])
    u_last, r = np.asarray(u_last), np.asarray(r)
    ut = u0 if s["input_target"] is None else np.asarray(s["input_target"])
    nU, nX = nu * Np, nx * Np
    n = nU + nX + 1
    iu = lambda j: slice(j * nu, (j + 1) * nu)
    ix = lambda i: slice(nU + (i - 1) * nx, nU + i * nx)  # x_i, i = 1..Np
    ie = n - 1
    Wy = np.diag(np.square(np.asarray(s["output_weights"]) / sy))
    Wu = np.diag(np.square(np.asarray(s["input_weights"]) / su))
    Wd = np.diag(np.square(np.asarray(s["input_rate_weights"]) / su))
    P = np.zeros((n, n))
    q = np.zeros(n)
    const = 0.0
    for i in range(1, Np + 1):  # (C x_i + d + y0 - r)' Wy (...)
        e0 = d + y0 - r
        P[ix(i), ix(i)] += C.T @ Wy @ C
        q[ix(i)] += C.T @ Wy @ e0
        const += e0 @ Wy @ e0
    for j in range(Np):
        P[iu(j), iu(j)] += Wu + Wd
        q[iu(j)] += -Wu @ ut
        const += ut @ Wu @ ut
        if j == 0:
            q[iu(0)] += -Wd @ u_last
            const += u_last @ Wd @ u_last
        else:
            P[iu(j), iu(j - 1)] -= Wd
            P[iu(j - 1), iu(j)] -= Wd
            P[iu(j - 1), iu(j - 1)] += Wd
    P[ie, ie] = s["ecr_weight"]
    # Equalities: dynamics and blocking.
    Aeq, beq = [], []
    for i in range(1, Np + 1):
        row = np.zeros((nx, n))
        row[:, ix(i)] = np.eye(nx)
        row[:, iu(i - 1)] = -B
        rhs = -B @ u0
        if i == 1:
            rhs = rhs + A @ x0
        else:
            row[:, ix(i - 1)] = -A
        Aeq.append(row)
        beq.append(rhs)
    for j in range(Nu, Np):
        row = np.zeros((nu, n))
        row[:, iu(j)] = np.eye(nu)
        row[:, iu(Nu - 1)] = -np.eye(nu)
        Aeq.append(row)
        beq.append(np.zeros(nu))
    # Inequalities G v <= h on every step of the horizon.
    G, h = [], []

    def add(row, rhs):
        G.append(row)
        h.append(rhs)

    for j in range(Np):
        for k in range(nu):
            e = np.zeros(n)
            e[j * nu + k] = 1.0
            if np.isfinite(s["u_max"][k]):
                add(e, s["u_max"][k])
            if np.isfinite(s["u_min"][k]):
                add(-e, -s["u_min"][k])
            du = e.copy()
            prev = u_last[k]
            if j > 0:
                du[(j - 1) * nu + k] = -1.0
                prev = 0.0
            if np.isfinite(s["du_max"][k]):
                add(du, s["du_max"][k] + prev)
            if np.isfinite(s["du_min"][k]):
                add(-du, -s["du_min"][k] - prev)
    for i in range(1, Np + 1):
        for k in range(ny):
            row = np.zeros(n)
            row[ix(i)] = C[k]
            row[ie] = -sy[k]  # y <= y_max + eps * s_y: the slack is in scaled units
            if np.isfinite(s["y_max"][k]):
                add(row, s["y_max"][k] - d[k] - y0[k])
            if np.isfinite(s["y_min"][k]):
                add(-row * np.r_[np.ones(n - 1), -1.0], -(s["y_min"][k] - d[k] - y0[k]))
    e = np.zeros(n)
    e[ie] = -1.0
    add(e, 0.0)
    Aeq, beq = np.vstack(Aeq), np.concatenate(beq)
    G, h = np.vstack(G), np.array(h)
    Acl = sp.csc_matrix(np.vstack([Aeq, G]))
    bcl = np.concatenate([beq, h])
    cones = [clarabel.ZeroConeT(len(beq)), clarabel.NonnegativeConeT(len(h))]
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-12
    st.max_iter = 500
    solver = clarabel.DefaultSolver(sp.triu(sp.csc_matrix(2 * P)).tocsc(), 2 * q, Acl, bcl,
                                    cones, st)
    sol = solver.solve()
    assert str(sol.status) in ("Solved", "AlmostSolved"), sol.status
    v = np.array(sol.x)
    cost = v @ P @ v + 2 * q @ v + const
    return v[:nu], cost, str(sol.status)


def rust_binary():
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    subprocess.run(["cargo", "build", "--release", "-p", "twolink-controller", "--example",
                    "first_move"], cwd=ROOT, check=True, capture_output=True)
    exe = target / "release" / "examples" / "first_move"
    assert exe.exists(), exe
    return exe


@pytest.fixture(scope="module")
def exe():
    return rust_binary()


def run_rust(exe, problem):
    out = subprocess.run([str(exe)], input=json.dumps(problem), capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


CASES = [
    # (x_filtered (4 plant + 2 disturbance), u_last, reference)
    ([0.02, -0.01, 0.1, -0.3, 0.004, -0.002], [20.0, -7.0], [-1.4, 0.25]),
    ([0.0] * 6, [15.0, -4.0], [-1.3, 0.4]),
    ([-0.05, 0.08, -0.2, 0.4, -0.01, 0.03], [600.0, 300.0], [-1.9, -0.2]),
]


def settings_variants():
    inf = np.inf
    base = defaults(2, 2)
    yield "defaults", base
    s = dict(base, input_rate_weights=[1e-3, 2e-3], u_min=[-100.0, -50.0],
             u_max=[700.0, 320.0], du_min=[-40.0, -20.0], du_max=[60.0, 25.0])
    yield "input and rate bounds", s
    s = dict(s, y_max=[inf, 0.3], y_min=[-1.6, -inf], prediction_horizon=60,
             control_horizon=3)
    yield "soft output bounds", s
    s = dict(base, output_weights=[2.0, 0.5], input_weights=[0.01, 0.02],
             input_target=[30.0, 10.0], control_horizon=1, prediction_horizon=40)
    yield "weights, target, Nu=1", s
    # Scale factors from the model's spans, bounds and soft bounds active.
    s = dict(base, u_min=[-100.0, -50.0], u_max=[700.0, 320.0], du_min=[-40.0, -20.0],
             du_max=[60.0, 25.0], y_max=[inf, 0.3], y_min=[-1.6, -inf], input_weights=[0.05, 0.0],
             prediction_horizon=60, control_horizon=3,
             _spans=dict(input_span=[173.0, 83.2], output_span=[0.0513, 0.0795]))
    yield "scaled: bounds and soft bounds", s


def to_json_settings(s):
    return {k: ([None if not np.isfinite(x) else x for x in v] if isinstance(v, list) else v)
            for k, v in s.items() if not k.startswith("_")}


@pytest.mark.parametrize("label,s", list(settings_variants()), ids=lambda x: x if isinstance(x, str) else "")
def test_first_move_matches_python_qp(exe, label, s):
    m = {**arm_model(), **s.get("_spans", {})}
    problem = {"model": model_json(m), "settings": to_json_settings(s),
               "cases": [{"x_filtered": x, "u_last": u, "reference": r} for x, u, r in CASES]}
    out = run_rust(exe, problem)
    active = False
    for (x, u, r), mv in zip(CASES, out["moves"]):
        assert mv["status"] in ("Solved", "AlmostSolved"), (label, mv["status"])
        u_ref, cost_ref, _ = reference_first_move(m, s, x, u, r)
        u_rs = np.array(mv["u"])
        tol = 1e-6 * np.maximum(1.0, np.abs(u_ref))
        assert np.all(np.abs(u_rs - u_ref) <= tol), (label, u_rs, u_ref, u_rs - u_ref)
        assert abs(mv["cost"] - cost_ref) <= 1e-6 * max(1.0, abs(cost_ref)), (label, mv["cost"], cost_ref)
        du = u_rs - np.array(u)
        active |= bool(np.any(np.isclose(du, s["du_max"], atol=1e-6)) or
                       np.any(np.isclose(du, s["du_min"], atol=1e-6)) or
                       np.any(np.isclose(u_rs, s["u_max"], atol=1e-6)) or
                       np.any(np.isclose(u_rs, s["u_min"], atol=1e-6)))
    if "bounds" in label and "soft" not in label or "scaled" in label:
        assert active, "no bound active in the bounded variant: comparison would be weak"


@pytest.mark.parametrize("spans", [None, dict(input_span=[173.0, 83.2], output_span=[0.0513, 0.0795])],
                         ids=["unscaled", "scaled"])
def test_estimator_dare_matches_scipy(exe, spans):
    m = {**arm_model(), **(spans or {})}
    out = run_rust(exe, {"model": model_json(m), "settings": {}})
    est = out["estimator"]
    A, C, Q, R = (np.array(est[k]) for k in ("a", "c", "q", "r"))
    # Augmented model and MATLAB's default noise model, rebuilt here: unit noise in
    # scaled units (scale factors: the model's spans, 1 without), the disturbance
    # integrator 1/s discretised at Ts (noise gain Ts).
    nx, ny = 4, 2
    ts = m["ts"]
    su = np.asarray(m.get("input_span", [1.0, 1.0]))
    sy = np.asarray(m.get("output_span", [1.0, 1.0]))
    Aa = sla.block_diag(m["a"], np.eye(ny))
    Ca = np.hstack([m["c"], np.eye(ny)])
    Qa = sla.block_diag(m["b"] @ np.diag(su**2) @ m["b"].T, ts**2 * np.diag(sy**2))
    Ra = np.diag(sy**2)
    np.testing.assert_allclose(A, Aa, atol=1e-15)
    np.testing.assert_allclose(C, Ca, atol=0)
    np.testing.assert_allclose(Q, Qa, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(R, Ra, rtol=1e-15, atol=0)
    P = sla.solve_discrete_are(Aa.T, Ca.T, Qa, Ra)
    scale = np.max(np.abs(P))
    np.testing.assert_allclose(np.array(est["p"]), P, rtol=1e-8, atol=1e-10 * scale)
    M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + Ra)
    np.testing.assert_allclose(np.array(est["m"]), M, rtol=1e-8, atol=1e-10)
    assert est["dare_relative_residual"] < 1e-9
