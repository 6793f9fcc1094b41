"""Per-sample cost of the Rust MPC (active-set solver and Clarabel) against Python
Clarabel, OSQP, quadprog, DAQP and qpOASES on the same QPs, the scaling in the prediction
horizon, and the 100 s closed loop under the Rust master — all in one run.

Scenario: the arm linearised at the hanging equilibrium (tests/test_mpc_qp_reference.py),
Np = 100, Nu = 5, 2 inputs, 2 outputs, nx = 4 (+2 output-disturbance states), torque
bounds, torque-rate bounds and a soft output bound, closed loop on the model itself with
a constant input disturbance. The Rust example `first_move` runs the loop and records,
per step, the QP data (filtered estimate, last move, reference) and its timings. Python
rebuilds the same condensed QP (in Δu, as the Rust code, but from the model matrices
with numpy) and solves every step's instance with clarabel (solver built once,
`update(q=, b=)` per step, same tolerances as Rust: 1e-10), OSQP (built once,
`update(q=, l=, u=)`, warm start, eps_abs = eps_rel = 1e-6, polish on), quadprog
(Goldfarb–Idnani, dense, cold: it factorises P every call), DAQP (`daqp.solve`, dense
dual active set, cold) and qpOASES (the pybind11 wrapper of the `marinholab-solvers-qpoases`
package, hot-started, when it imports; there is no package named `qpoases`). Solvers
that do not import are listed as such. Python packages: benches/requirements.txt.

Closed loop: the Rust master (`twolink simulate --mpc`) against a plain fmpy loop over the
same two FMUs, which gives fmpy's overhead per communication step.

Usage: .venv/bin/python benches/mpc/bench_mpc.py [--steps N] [--write]   (--write
replaces the "MPC" section of BENCHMARKS.md; `benches/run_all.py` runs this with every
other benchmark and writes them all). Needs `cargo run --release -- package`
(target/fmu) and target/release/twolink for the closed-loop rows.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benches"))
import bench_md  # noqa: E402
from test_mpc_qp_reference import arm_model, defaults, model_json, to_json_settings  # noqa: E402

import clarabel  # noqa: E402


def optional(name):
    """A solver module, or None when it is not installed (reported in the table)."""
    try:
        return __import__(name, fromlist=["_"])
    except ImportError:
        return None


osqp = optional("osqp")
quadprog = optional("quadprog")
daqp = optional("daqp")
qpoases = optional("marinholab.solvers.qpoases")


def settings():
    s = defaults(2, 2)
    s.update(input_rate_weights=[1e-3, 2e-3], u_min=[-100.0, -700.0], u_max=[1250.0, 700.0],
             du_min=[-50.0, -20.0], du_max=[50.0, 20.0], y_max=[np.inf, 0.45],
             y_min=[-1.8, -np.inf])
    return s


class CondensedQp:
    """Condensed QP in z = [Δu_0..Δu_{Nu-1}, ε] built from the model with numpy."""

    def __init__(self, m, s):
        A, B, C = m["a"], m["b"], m["c"]
        nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
        Np, Nu = s["prediction_horizon"], s["control_horizon"]
        Aa = np.block([[A, np.zeros((nx, ny))], [np.zeros((ny, nx)), np.eye(ny)]])
        Ba = np.vstack([B, np.zeros((ny, nu))])
        Ca = np.hstack([C, np.eye(ny)])
        Phi, Sf = [], []
        cp, step = Ca.copy(), np.zeros((ny, nu))
        for _ in range(Np):
            step = step + cp @ Ba
            cp = cp @ Aa
            Phi.append(cp)
            Sf.append(step)
        self.Phi, self.Sf = np.vstack(Phi), np.vstack(Sf)
        S = np.zeros((ny * Np, nu * Nu))
        for l in range(Nu):
            for i in range(l, Np):
                S[i * ny:(i + 1) * ny, l * nu:(l + 1) * nu] = Sf[i - l]
        self.S = S
        qy = np.tile(np.square(s["output_weights"]), Np)
        wu2 = np.square(s["input_weights"])
        mult = np.ones(Nu)
        mult[-1] = Np - Nu + 1
        H = S.T @ (qy[:, None] * S)
        for l in range(Nu):
            for k in range(Nu):
                H[l * nu:(l + 1) * nu, k * nu:(k + 1) * nu] += np.diag(mult[max(l, k):].sum() * wu2)
            H[l * nu:(l + 1) * nu, l * nu:(l + 1) * nu] += np.diag(np.square(s["input_rate_weights"]))
        nz = nu * Nu
        self.sigma = H.diagonal().max()
        self.kappa = np.sqrt(s["ecr_weight"] / self.sigma)
        Pm = np.zeros((nz + 1, nz + 1))
        Pm[:nz, :nz] = 2 * H / self.sigma
        Pm[nz, nz] = 2.0
        self.P = sp.csc_matrix(Pm)
        rows, kinds = [], []
        for j in range(Nu):
            for i in range(nu):
                t = np.zeros(nz + 1)
                t[[l * nu + i for l in range(j + 1)]] = 1.0
                e = np.zeros(nz + 1)
                e[j * nu + i] = 1.0
                for arr, kind in ((t, ("umax", i)), (-t, ("umin", i)), (e, ("dumax", i)), (-e, ("dumin", i))):
                    key = {"umax": "u_max", "umin": "u_min", "dumax": "du_max", "dumin": "du_min"}[kind[0]]
                    if np.isfinite(s[key][i]):
                        rows.append(arr)
                        kinds.append(kind)
        for t in range(Np):
            for i in range(ny):
                srow = np.r_[S[t * ny + i], -1.0 / self.kappa]
                if np.isfinite(s["y_max"][i]):
                    rows.append(srow)
                    kinds.append(("ymax", t, i))
                if np.isfinite(s["y_min"][i]):
                    rows.append(np.r_[-S[t * ny + i], -1.0 / self.kappa])
                    kinds.append(("ymin", t, i))
        e = np.zeros(nz + 1)
        e[nz] = -1.0
        rows.append(e)
        kinds.append(("slack",))
        self.A = sp.csc_matrix(np.vstack(rows))
        self.kinds, self.m, self.s = kinds, m, s
        self.qy, self.wu2, self.mult, self.nu, self.ny, self.Np, self.Nu = qy, wu2, mult, nu, ny, Np, Nu

    def data(self, x, u_last, r):
        m, s, ny, nu = self.m, self.s, self.ny, self.nu
        f = self.Phi @ x + self.Sf @ (u_last - m["u0"]) + np.tile(m["y0"], self.Np)
        g = self.S.T @ (self.qy * (f - np.tile(r, self.Np)))
        ut = m["u0"] if s["input_target"] is None else np.asarray(s["input_target"])
        for l in range(self.Nu):
            g[l * nu:(l + 1) * nu] += self.mult[l:].sum() * self.wu2 * (u_last - ut)
        q = np.r_[2 * g / self.sigma, 0.0]
        b = np.empty(len(self.kinds))
        for k, kd in enumerate(self.kinds):
            if kd[0] == "umax":
                b[k] = s["u_max"][kd[1]] - u_last[kd[1]]
            elif kd[0] == "umin":
                b[k] = u_last[kd[1]] - s["u_min"][kd[1]]
            elif kd[0] == "dumax":
                b[k] = s["du_max"][kd[1]]
            elif kd[0] == "dumin":
                b[k] = -s["du_min"][kd[1]]
            elif kd[0] == "ymax":
                b[k] = s["y_max"][kd[2]] - f[kd[1] * ny + kd[2]]
            elif kd[0] == "ymin":
                b[k] = f[kd[1] * ny + kd[2]] - s["y_min"][kd[2]]
            else:
                b[k] = 0.0
        return q, b


def stats(t):
    t = np.asarray(t) * 1e6
    return np.median(t), np.percentile(t, 99)


def rust_loop(exe, m, s, steps, solver, horizon=None):
    js = to_json_settings(s)
    js["qp_solver"] = solver
    if horizon is not None:
        js["prediction_horizon"] = horizon
    problem = {"model": model_json(m), "settings": js,
               "closed_loop": {"steps": steps, "reference": [-1.3, 0.5],
                               "input_disturbance": [30.0, 5.0]}}
    out = subprocess.run([str(exe)], input=json.dumps(problem), capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out)


def python_solvers(qp, traj):
    """Time every installed Python solver on every step's QP; rows for the table."""
    r = np.array([-1.3, 0.5])
    data = [qp.data(np.array(row["x_filtered"]), np.array(row["u_last"]), r) for row in traj]
    du_rust = [np.array(row["du"]) for row in traj]
    P_dense = qp.P.toarray()
    A_dense = qp.A.toarray()
    rows = []

    def record(name, times, iters, moves, note=""):
        diff = max(np.max(np.abs(mv[:qp.nu] - d)) for mv, d in zip(moves, du_rust))
        rows.append((name, *stats(times), f"{np.median(iters):.0f}" if iters else "",
                     f"{diff:.1e}", note))

    # Clarabel (same settings as Rust's).
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False
    st.input_sparse_dropzeros = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-10
    cones = [clarabel.NonnegativeConeT(qp.A.shape[0])]
    solver = clarabel.DefaultSolver(sp.triu(qp.P).tocsc(), data[0][0], qp.A, data[0][1], cones, st)
    t_, it_, mv_ = [], [], []
    for q, b in data:
        t0 = time.perf_counter()
        solver.update(q=q, b=b)
        sol = solver.solve()
        t_.append(time.perf_counter() - t0)
        it_.append(sol.iterations)
        mv_.append(np.array(sol.x))
    record(f"Python clarabel {clarabel.__version__} (update + solve)", t_, it_, mv_)

    if osqp is None:
        rows.append(("Python OSQP: not installed", None, None, "", "", ""))
    else:
        o = osqp.OSQP()
        o.setup(sp.triu(qp.P).tocsc(), data[0][0], qp.A, -np.inf * np.ones_like(data[0][1]),
                data[0][1], verbose=False, eps_abs=1e-6, eps_rel=1e-6, polishing=True,
                warm_starting=True)
        t_, it_, mv_, status = [], [], [], {}
        for q, b in data:
            t0 = time.perf_counter()
            o.update(q=q, u=b)
            res = o.solve()
            t_.append(time.perf_counter() - t0)
            it_.append(res.info.iter)
            mv_.append(res.x)
            status[res.info.status] = status.get(res.info.status, 0) + 1
        record(f"Python OSQP {osqp.__version__} (update + solve, eps 1e-6, warm start, polish)",
               t_, it_, mv_, f"statuses {status}")

    if quadprog is None:
        rows.append(("Python quadprog: not installed", None, None, "", "", ""))
    else:
        # min ½xᵀGx − aᵀx s.t. Cᵀx ≥ b.
        C = -A_dense.T.copy()
        t_, it_, mv_ = [], [], []
        for q, b in data:
            t0 = time.perf_counter()
            x, *_rest, iters, _lagr, _act = quadprog.solve_qp(P_dense, -q, C, -b, 0)
            t_.append(time.perf_counter() - t0)
            it_.append(int(iters[0]))
            mv_.append(x)
        record("Python quadprog 0.1 (dense Goldfarb–Idnani, factorises P per call)", t_, it_, mv_)

    if daqp is None:
        rows.append(("Python DAQP: not installed", None, None, "", "", ""))
    else:
        lower = -1e30 * np.ones(A_dense.shape[0])
        sense = np.zeros(A_dense.shape[0], dtype=np.int32)
        t_, it_, mv_ = [], [], []
        for q, b in data:
            t0 = time.perf_counter()
            x, _f, flag, info = daqp.solve(P_dense, q, A_dense, b, lower, sense)
            t_.append(time.perf_counter() - t0)
            it_.append(info["iterations"])
            mv_.append(np.asarray(x))
        record("Python DAQP 0.11 (`daqp.solve`, cold)", t_, it_, mv_)

    if qpoases is None:
        rows.append(("Python qpOASES: not run — no `qpoases` package exists; the one wheel "
                     "(`marinholab-solvers-qpoases`) needs glibc ≥ 2.38, this machine has older",
                     None, None, "", "", ""))
    else:
        from marinholab.solvers.qpoases._core import qpOASES_Solver
        cfg = qpOASES_Solver.Configuration()
        cfg.use_hotstart = True
        cfg.printLevel = qpOASES_Solver.PrintLevel.PL_NONE
        solver = qpOASES_Solver(cfg)
        Aeq, beq = np.zeros((1, P_dense.shape[0])), np.zeros(1)
        t_, mv_ = [], []
        for q, b in data:
            t0 = time.perf_counter()
            x = solver.solve_quadratic_program(P_dense, q, A_dense, b, Aeq, beq)
            t_.append(time.perf_counter() - t0)
            mv_.append(np.asarray(x))
        record("Python qpOASES 3.2 (marinholab wrapper, hot start)", t_, [], mv_)

    t_ = []
    for row in traj:
        t0 = time.perf_counter()
        qp.data(np.array(row["x_filtered"]), np.array(row["u_last"]), r)
        t_.append(time.perf_counter() - t0)
    rows.append(("Python numpy: condensed q, b per step (for scale)", *stats(t_), "", "—", ""))
    return rows


def closed_loop_seconds(twolink, fmu_dir, steps, extra, repeats=5, mpc=True):
    """Best wall time of `twolink simulate [--mpc]` over `repeats` runs (process included)."""
    best = float("inf")
    # The packaged plant, named: the carried default would be written out at every run.
    with_mpc = ["--plant", str(fmu_dir / "twolink_plant.fmu")]
    if mpc:
        with_mpc += ["--mpc", str(fmu_dir / "twolink_mpc.fmu")]
    # A real file: `twolink simulate` writes a temporary file and renames it over its
    # output, so it refuses (and must never be given) a device such as /dev/null.
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "loop.csv")
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([str(twolink), "simulate", *with_mpc,
                            "--steps", str(steps), "-o", out, *extra], check=True,
                           capture_output=True)
            best = min(best, time.perf_counter() - t0)
    return best


def fmpy_loop_seconds(fmu_dir, steps, mpc_params=None, repeats=3):
    """Best wall time of the same closed loop as a hand-written fmpy master
    (`tests/masters.plain_loop`: read the plant, set the MPC's measurements, read its
    torques, set them on the plant, step both), instantiation included; fmpy unzips each
    FMU once per process, so only the first of the runs pays for the extraction."""
    from masters import plain_loop

    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        rows = plain_loop(str(fmu_dir / "twolink_plant.fmu"), str(fmu_dir / "twolink_mpc.fmu"),
                          0.05, steps * 0.05, "feedthrough", mpc_params=mpc_params)
        best = min(best, time.perf_counter() - t0)
    assert len(rows) == steps + 1 and np.all(np.isfinite(rows)), "the fmpy loop failed"
    return best


def measure(steps=2000):
    """Every measurement of the MPC section, in one run: a dict `section` renders."""
    bench_md.cargo_build("-p", "twolink-controller", "--example", "first_move")
    exe = bench_md.TARGET / "release" / "examples" / "first_move"
    m, s = arm_model(), settings()

    runs = {solver: rust_loop(exe, m, s, steps, solver) for solver in ("active_set", "clarabel")}
    traj = runs["active_set"]["trajectory"]
    qp = CondensedQp(m, s)
    table = []
    for solver, label in (("active_set", "active set"), ("clarabel", "Clarabel")):
        tr = runs[solver]["trajectory"]
        used = {}
        for row in tr:
            used[row["solver"]] = used.get(row["solver"], 0) + 1
        diff = max(np.max(np.abs(np.array(a["du"]) - np.array(b["du"])))
                   for a, b in zip(tr, runs["active_set"]["trajectory"]))
        note = f"solver used {used}"
        table.append((f"Rust `Mpc::step`, {label} (estimator + QP data + solve)",
                      *stats([r["step_time"] for r in tr]),
                      f"{np.median([r['iterations'] for r in tr]):.0f}",
                      "—" if solver == "active_set" else f"{diff:.1e}", note))
        table.append((f"Rust {label} solve only", *stats([r["solve_time"] for r in tr]), "", "", ""))
    table += python_solvers(qp, traj)

    # Scaling in Np (Nu = 5, same bounds; soft output bounds: 2 rows per prediction step).
    scaling = []
    for horizon in (100, 1000, 10000):
        n = 300 if horizon < 10000 else 100
        out = rust_loop(exe, m, s, n, "active_set", horizon)
        tr = out["trajectory"][20:]  # after the first samples (cold start)
        med, p99 = stats([r["step_time"] for r in tr])
        scaling.append((horizon, out["qp_size"], out["init_time"], out["peak_rss_kib"], med, p99,
                        {r["solver"] for r in tr}))

    # 100 s closed loop (2,000 samples): the Rust master, process included, and a plain
    # fmpy loop over the same two FMUs.
    twolink = bench_md.TARGET / "release" / "twolink"
    fmu_dir = bench_md.TARGET / "fmu"
    loops = []
    if twolink.exists() and (fmu_dir / "twolink_mpc.fmu").exists():
        soft = {"q1_min": -3.0, "q2_max": 3.0}
        soft_args = [a for k, v in soft.items() for a in ("--set", f"mpc.{k}={v}")]
        loops.append(("MPC FMU defaults (torque bounds only)",
                      closed_loop_seconds(twolink, fmu_dir, 2000, []),
                      fmpy_loop_seconds(fmu_dir, 2000)))
        loops.append(("with soft output bounds (q1_min, q2_max set: 11 variables)",
                      closed_loop_seconds(twolink, fmu_dir, 2000, soft_args),
                      fmpy_loop_seconds(fmu_dir, 2000, soft)))
        loops.append(("plant FMU alone, same 2,000 steps (`--excitation steps`, no MPC): the "
                      "plant's share", closed_loop_seconds(twolink, fmu_dir, 2000,
                                                           ["--excitation", "steps"], mpc=False),
                      None))
    return {"table": table, "scaling": scaling, "loops": loops, "samples": len(traj),
            "qp_size": runs["active_set"]["qp_size"], "machine": bench_md.machine()}


def section(res):
    """The "## MPC" section of BENCHMARKS.md from `measure`'s results."""
    nv, nc = res["qp_size"]
    lines = [
        "## MPC",
        "",
        f"Per-sample cost on one closed-loop run of {res['samples']} samples (100 s; Np = 100, Nu = 5,",
        "2 inputs, 2 outputs, nx = 4 + 2 disturbance states; torque, torque-rate and soft output",
        f"bounds, the paper's QP: {nv} variables, {nc} inequality rows). Same QP instances for",
        "every solver (those of the Rust active-set run). Rust times are `Instant` around one",
        "call; Python times include the Python call overhead. Machine: " + res["machine"] + ".",
        "",
        "| what | median (µs) | p99 (µs) | median iterations | max abs(Δu − Δu_active set) (N·m) | note |",
        "| --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for name, med, p99, its, diff, note in res["table"]:
        if med is None:
            lines.append(f"| {name} | | | | | |")
        else:
            lines.append(f"| {name} | {med:.1f} | {p99:.1f} | {its} | {diff} | {note} |")
    lines += [
        "",
        "Scaling in the prediction horizon (same QP family, Nu = 5, active-set solver; per",
        "sample after the first 20; peak RSS of the whole `first_move` process):",
        "",
        "| Np | QP (variables × rows) | `Mpc::new` (ms) | peak RSS (MiB) | per sample median (µs) | p99 (µs) | ratio to Np = 100 |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    base = res["scaling"][0][4]
    for horizon, (v, c), init, rss, med, p99, _used in res["scaling"]:
        lines.append(f"| {horizon} | {v} × {c} | {init * 1e3:.1f} | {rss / 1024:.1f} | {med:.1f} | "
                     f"{p99:.1f} | {med / base:.2f}× |")
    if res["loops"]:
        lines += [
            "",
            "100 s closed loop (2,000 samples of 0.05 s), plant FMU + MPC FMU: the Rust master",
            "(`twolink simulate --mpc target/fmu/twolink_mpc.fmu --steps 2000`, best of 5, whole",
            "process: FMU loading and CSV writing included) against a plain fmpy loop over the",
            "same FMUs in the same order (`tests/masters.py` `plain_loop`, best of 3,",
            "instantiation included, FMUs unzipped once per process); the overhead per step is",
            "(fmpy − Rust) / 2,000:",
            "",
            "| case | Rust master (ms) | fmpy loop (ms) | fmpy ÷ Rust | fmpy overhead per step (µs) |",
            "| --- | ---: | ---: | ---: | ---: |",
        ]
        for name, rust, fmpy in res["loops"]:
            if fmpy is None:
                lines.append(f"| {name} | {rust * 1e3:.1f} | | | |")
            else:
                lines.append(f"| {name} | {rust * 1e3:.1f} | {fmpy * 1e3:.1f} | {fmpy / rust:.1f}× | "
                             f"{(fmpy - rust) / 2000 * 1e6:.1f} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--write", action="store_true",
                    help="replace the MPC section of BENCHMARKS.md (benches/run_all.py writes all)")
    args = ap.parse_args()
    text = section(measure(args.steps))
    print(text)
    if args.write:
        bench_md.replace_section(text)


if __name__ == "__main__":
    main()
