"""The scheduled (LTV) MPC sample against the QP solvers a user would pick instead, on the
same QP sequence, in one run.

Scenario: the synthetic scheduled bench `src/mpc/benches/scheduled_sample.rs` (9 local
models of the arm on a 3 × 3 grid, the previewed reference sweeping across it so that the
schedule changes and the QP is recondensed at every sample; Np = 100, Nu = 40, input
disturbances, torque and rate bounds: 80 variables, 320 rows). The bench runs twice:

* `SCHEDULED_QP_DUMP=dir` writes every sample's QP (`src/mpc/benches/scheduled_qp/dump.rs`):
  the stage-wise LTV data (each step's Aₜ, Bₜ, Cₜ, offsets eₜ, hₜ, the initial state, the
  weights and bounds) and the condensed QP rebuilt from its definition, with its
  minimiser from our dual active-set solver (the run stops unless its first move equals
  the controller's within 1e-10 of the largest move);
* a plain run times each `Mpc::step_with_preview` (estimator, schedule, condensing,
  refactorisation, QP) and its QP solve; both runs must apply the same moves bit for bit.

Here the stage-wise QP is built from the stage data the way a user of a sparse solver
writes it (variables stage by stage: Δuₜ, then sₜ₊₁ = [ξₜ₊₁; uₜ − u0]; dynamics as
equalities; torque and rate bounds as variable bounds; held input after Nu), and before
anything is timed its minimiser is checked against ours: the KKT system of the
stage-wise QP with our active bounds fixed is solved by a sparse direct solve, its
multipliers must have the right signs, and its moves must equal ours within 1e-8
relative. Every solver then solves every sample's QP once, updated in place and warm
started where its interface allows, as a user would run it in a loop; Python times
include the call overhead. Solvers that do not import are listed as such.

Usage: .venv/bin/python benches/mpc/bench_ltv.py [--samples N] [--write] [--check]
(--write replaces the "LTV MPC sample against other QP solvers" section of BENCHMARKS.md;
--check runs only the checks, about 20 s, and exits non-zero on a mismatch; the dump,
about 45 MB for 400 samples, goes to a temporary directory and is removed). About 2.5 min
on 2 cores, most of it OSQP. Python packages: benches/requirements.txt.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
import bench_md  # noqa: E402
from bench_mpc import optional, stats  # noqa: E402

import clarabel  # noqa: E402

osqp = optional("osqp")
quadprog = optional("quadprog")
daqp = optional("daqp")
piqp = optional("piqp")
proxsuite = optional("proxsuite")

SECTION = "## LTV MPC sample against other QP solvers"
# Stage-wise minimiser against ours, relative to the largest move.
MINIMISER_TOLERANCE = 1e-8
# A peer agrees with ours when it reports every QP solved and its moves are within this
# (N·m; moves are up to hundreds of N·m): beyond it, the table says it disagrees.
AGREEMENT_NM = 1e-4
# DAQP's infinite bound (as in bench_mpc.py); the other solvers take ±inf.
DAQP_INF = 1e30


def version(module):
    from importlib.metadata import version as dist_version
    return dist_version(module.__name__.split(".")[0])


def bench_executable():
    """Build the scheduled bench (release profile) and return its executable."""
    out = subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "twolink-controller",
                          "--bench", "scheduled_sample", "--message-format=json"],
                         cwd=bench_md.ROOT, check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") \
                and msg["target"]["name"] == "scheduled_sample":
            return msg["executable"]
    raise SystemExit("bench_ltv: cargo did not report the scheduled_sample executable")


def run_bench(exe, samples, env):
    full = dict(os.environ, SCHEDULED_SAMPLES=str(samples), **env)
    full.pop("SCHEDULED_DU_MAX", None)
    full.update(RUN_ENV)
    return subprocess.run([exe], env=full, check=True, capture_output=True, text=True).stdout


def load_dump(folder):
    header = json.loads((folder / "qp_sequence.json").read_text())
    sizes = [int(np.prod(shape)) for _, shape in header["fields"]]
    raw = np.fromfile(folder / "qp_sequence.f64", dtype="<f8").reshape(header["samples"], sum(sizes))
    samples = []
    for row in raw:
        record, offset = {}, 0
        for (name, shape), size in zip(header["fields"], sizes):
            record[name] = row[offset:offset + size].reshape(shape)
            offset += size
        samples.append(record)
    return header, samples


class StageWiseQp:
    """The uncondensed QP of one sample, `min ½xᵀPx + cᵀx, A x = b, x_l ≤ x ≤ x_u`, over
    x = [Δu₀, s₁, Δu₁, s₂, …, Δu_(Nu−1), s_Nu, s_(Nu+1), …, s_Np], sₜ = [ξₜ; uₜ₋₁ − u0]
    (the state and the input held during the step before): sₜ₊₁ = Ãₜ sₜ + B̃ₜ Δuₜ + ẽₜ with
    Ãₜ = [Aₜ Bₜ; 0 I], B̃ₜ = [Bₜ; I] (no move after Nu), ẽₜ = [eₜ; 0]. The cost is the
    controller's (C1) over 1/σ, σ the condensed Hessian's largest diagonal entry (the
    condensed solvers get P = 2H/σ): output error (Cₜ₋₁ξₜ + hₜ₋₁ + y0 − rₜ) weighted by
    Q_y on s₁…s_Np, input weight Q_u on the held input, Q_Δu + δ on the moves. The
    sparsity pattern is the same for every sample (explicit zeros kept), so solvers can
    update values in place."""

    def __init__(self, header):
        self.n, self.nu, self.ny = header["n"], header["nu"], header["ny"]
        self.np, self.nc = header["np"], header["nc"]
        n, nu, np_, nc = self.n, self.nu, self.np, self.nc
        ns = n + nu
        self.du_at, self.s_at, k = [], [], 0
        for t in range(np_):
            if t < nc:
                self.du_at.append(k)
                k += nu
            self.s_at.append(k)  # s_(t+1)
            k += ns
        self.nvar, self.neq = k, np_ * ns
        self.header = header
        # The pattern: every entry of every block, in a fixed order.
        p_rows, p_cols, a_rows, a_cols = [], [], [], []
        for t in range(np_):
            s = self.s_at[t]
            for i in range(ns):
                for j in range(ns):
                    p_rows.append(s + i)
                    p_cols.append(s + j)
            if t < nc:
                d = self.du_at[t]
                p_rows += [d + i for i in range(nu)]
                p_cols += [d + i for i in range(nu)]
        for t in range(np_):
            r = t * ns
            a_rows += [r + i for i in range(ns)]
            a_cols += [self.s_at[t] + i for i in range(ns)]
            if t > 0:
                for i in range(ns):
                    for j in range(ns):
                        a_rows.append(r + i)
                        a_cols.append(self.s_at[t - 1] + j)
            if t < nc:
                for i in range(ns):
                    for j in range(nu):
                        a_rows.append(r + i)
                        a_cols.append(self.du_at[t] + j)
        self.p_pattern = self._pattern(p_rows, p_cols, self.nvar, self.nvar)
        self.a_pattern = self._pattern(a_rows, a_cols, self.neq, self.nvar)

    @staticmethod
    def _pattern(rows, cols, nrows, ncols):
        rows, cols = np.asarray(rows), np.asarray(cols)
        order = np.lexsort((rows, cols))
        indptr = np.searchsorted(cols[order], np.arange(ncols + 1))
        return rows, cols, order, rows[order], indptr, (nrows, ncols)

    @staticmethod
    def _csc(pattern, values):
        _rows, _cols, order, indices, indptr, shape = pattern
        return sp.csc_matrix((np.asarray(values)[order], indices, indptr), shape=shape)

    def data(self, d):
        """(P, c, A, b, x_l, x_u) of sample record `d`; P full (both triangles)."""
        h = self.header
        n, nu, ny, np_, nc = self.n, self.nu, self.ny, self.np, self.nc
        ns = n + nu
        scale = 2.0 / d["sigma"][0]
        qy, qu = np.asarray(h["qy"]), np.asarray(h["qu"])
        qdu = np.asarray(h["qdu"]) + d["regularization"][0]
        v_target = d["u_target"] - d["u0"]
        p_vals, c = [], np.zeros(self.nvar)
        for t in range(np_):
            ct = d["c_steps"][t]
            block = np.zeros((ns, ns))
            block[:n, :n] = ct.T @ (qy[:, None] * ct)
            block[n:, n:] = np.diag(qu)
            p_vals.append(scale * block.ravel())
            offset = d["h_steps"][t] + d["y0"] - d["reference"][t]
            s = self.s_at[t]
            c[s:s + n] = scale * ct.T @ (qy * offset)
            c[s + n:s + ns] = -scale * qu * v_target
            if t < nc:
                p_vals.append(scale * qdu)
        p = self._csc(self.p_pattern, np.concatenate(p_vals))
        a_vals, b = [], np.zeros(self.neq)
        s0 = np.r_[d["x0"], d["u_last"] - d["u0"]]
        for t in range(np_):
            at, bt = d["a_steps"][t], d["b_steps"][t]
            a_tilde = np.block([[at, bt], [np.zeros((nu, n)), np.eye(nu)]])
            b_tilde = np.vstack([bt, np.eye(nu)])
            a_vals.append(np.ones(ns))  # sₜ₊₁ …
            rhs = np.r_[d["e_steps"][t], np.zeros(nu)]
            if t > 0:
                a_vals.append(-a_tilde.ravel())  # … − Ãₜ sₜ …
            else:
                rhs = rhs + a_tilde @ s0
            if t < nc:
                a_vals.append(-b_tilde.ravel())  # … − B̃ₜ Δuₜ = ẽₜ
            b[t * ns:(t + 1) * ns] = rhs
        a = self._csc(self.a_pattern, np.concatenate(a_vals))
        x_l, x_u = np.full(self.nvar, -np.inf), np.full(self.nvar, np.inf)
        for t in range(nc):
            dt, st = self.du_at[t], self.s_at[t] + n
            x_l[dt:dt + nu] = h["du_min"]
            x_u[dt:dt + nu] = h["du_max"]
            x_l[st:st + nu] = np.asarray(h["u_min"]) - d["u0"]
            x_u[st:st + nu] = np.asarray(h["u_max"]) - d["u0"]
        return p, c, a, b, x_l, x_u

    def moves(self, x):
        return np.concatenate([x[i:i + self.nu] for i in self.du_at])

    def active_bounds(self, d):
        """Variables at a bound from our solver's active condensed rows: index → +1 (upper)
        or −1 (lower). Rows per move j and input i: u_max, u_min, Δu_max, Δu_min."""
        h, nu, n = self.header, self.nu, self.n
        fixed, row = {}, 0
        for j in range(self.nc):
            for i in range(nu):
                for name in ("u_max", "u_min", "du_max", "du_min"):
                    if not np.isfinite(h[name][i]):
                        continue
                    if d["active"][row] > 0.5:
                        var = (self.s_at[j] + n + i) if name in ("u_max", "u_min") else self.du_at[j] + i
                        fixed[var] = 1 if name.endswith("max") else -1
                    row += 1
        return fixed


def check_stage_wise(qp, d, data):
    """The stage-wise minimiser from the KKT system with our active bounds fixed (sparse
    direct solve); returns its largest move difference from ours relative to our largest
    move. Raises when a multiplier has the wrong sign or a free variable leaves its
    bounds."""
    p, c, a, b, x_l, x_u = data
    fixed = qp.active_bounds(d)
    fix = np.array(sorted(fixed), dtype=int)
    free = np.setdiff1d(np.arange(qp.nvar), fix)
    x = np.zeros(qp.nvar)
    x[fix] = [x_u[i] if fixed[i] > 0 else x_l[i] for i in fix]
    pf, af = p[free][:, free], a[:, free]
    kkt = sp.bmat([[pf, af.T], [af, None]], format="csc")
    rhs = np.r_[-c[free] - p[free][:, fix] @ x[fix], b - a[:, fix] @ x[fix]]
    sol = spla.spsolve(kkt, rhs)
    x[free] = sol[:len(free)]
    lam = sol[len(free):]
    grad = p @ x + c + a.T @ lam
    scale = max(1.0, np.abs(grad).max())
    for i in fix:  # an upper bound needs ∂L/∂xᵢ ≤ 0, a lower one ≥ 0
        if fixed[i] * grad[i] > 1e-9 * scale:
            raise SystemExit(f"bench_ltv: stage-wise multiplier of variable {i} has the wrong sign")
    span = np.maximum(1.0, np.abs(x))
    if np.any(x[free] < x_l[free] - 1e-9 * span[free]) or np.any(x[free] > x_u[free] + 1e-9 * span[free]):
        raise SystemExit("bench_ltv: a free variable of the stage-wise KKT point leaves its bounds")
    z = d["z"]
    return np.abs(qp.moves(x) - z).max() / max(1.0, np.abs(z).max())


def condensed_data(header, d):
    return d["p"], d["q"], np.asarray(header["a"]), d["b"]


def time_solvers(header, samples, qp, stage_data):
    """Rows (solver, formulation, times, statuses, first moves, notes) of every solver."""
    rows = []
    nu, nz = header["nu"], header["nu"] * header["nc"]
    a_cond = np.asarray(header["a"])
    m = a_cond.shape[0]

    def add(name, formulation, times, statuses, moves, note=""):
        rows.append({"name": name, "formulation": formulation, "times": times,
                     "statuses": statuses, "moves": moves, "note": note})

    def missing(name, formulation):
        rows.append({"name": name, "formulation": formulation, "times": None,
                     "note": "not installed"})

    # PIQP, stage-wise (sparse; two KKT back ends) and condensed (dense).
    if piqp is None:
        missing("PIQP", "stage-wise, sparse")
    else:
        for kkt, label in ((piqp.KKTSolver.sparse_ldlt, "sparse LDLᵀ"),
                           (piqp.KKTSolver.sparse_multistage, "multistage")):
            solver = piqp.SparseSolver()
            solver.settings.kkt_solver = kkt
            times, statuses, moves = [], {}, []
            for k, data in enumerate(stage_data):
                p, c, a, b, x_l, x_u = data
                t0 = time.perf_counter()
                if k == 0:
                    solver.setup(sp.triu(p, format="csc"), c, a, b, x_l=x_l, x_u=x_u)
                else:
                    solver.update(P=sp.triu(p, format="csc"), c=c, A=a, b=b, x_l=x_l, x_u=x_u)
                status = solver.solve()
                times.append(time.perf_counter() - t0)
                statuses[str(status).split(".")[-1]] = statuses.get(str(status).split(".")[-1], 0) + 1
                moves.append(qp.moves(np.asarray(solver.result.x)))
            add(f"PIQP {version(piqp)}", f"stage-wise, sparse ({label}, update + solve)",
                times, statuses, moves, "eps_abs 1e-8, eps_rel 1e-9 (defaults); the first "
                "sample includes setup")
        solver = piqp.DenseSolver()
        times, statuses, moves = [], {}, []
        for k, d in enumerate(samples):
            p, q, _a, b = condensed_data(header, d)
            t0 = time.perf_counter()
            if k == 0:
                solver.setup(np.asfortranarray(p), q, G=np.asfortranarray(a_cond), h_u=b)
            else:
                solver.update(P=np.asfortranarray(p), c=q, h_u=b)
            status = solver.solve()
            times.append(time.perf_counter() - t0)
            statuses[str(status).split(".")[-1]] = statuses.get(str(status).split(".")[-1], 0) + 1
            moves.append(np.array(solver.result.x))  # a copy: the result is the solver's memory
        add(f"PIQP {version(piqp)}", "condensed, dense (update + solve)", times, statuses, moves,
            "eps_abs 1e-8, eps_rel 1e-9 (defaults)")

    # DAQP, condensed: one workspace, updated, warm started from the last active set.
    if daqp is None:
        missing("DAQP", "condensed")
    else:
        model = daqp.Model()
        lower = np.full(m, -DAQP_INF)
        times, statuses, moves = [], {}, []
        for k, d in enumerate(samples):
            p, q, _a, b = condensed_data(header, d)
            t0 = time.perf_counter()
            if k == 0:
                model.setup(p, q, a_cond, b, lower)
            else:
                model.update(H=p, f=q, bupper=b)
            x, _f, flag, _info = model.solve()
            times.append(time.perf_counter() - t0)
            statuses[str(flag)] = statuses.get(str(flag), 0) + 1
            moves.append(np.array(x))
        add(f"DAQP {version(daqp)}", "condensed, dense (`daqp.Model` update + solve, warm)",
            times, statuses, moves, "exit flag 1 = solved")

    # quadprog, condensed, cold (the same Goldfarb–Idnani method as ours, no reuse).
    if quadprog is None:
        missing("quadprog", "condensed")
    else:
        times, statuses, moves = [], {"solved": 0}, []
        cmat = -a_cond.T.copy()
        for d in samples:
            p, q, _a, b = condensed_data(header, d)
            t0 = time.perf_counter()
            x = quadprog.solve_qp(p, -q, cmat, -b, 0)[0]
            times.append(time.perf_counter() - t0)
            statuses["solved"] += 1
            moves.append(x)
        add(f"quadprog {version(quadprog)}", "condensed, dense (cold: factorises P per call)",
            times, statuses, moves)

    # proxsuite, condensed (dense), warm started from the previous result.
    if proxsuite is None:
        missing("proxsuite", "condensed")
    else:
        solver = proxsuite.proxqp.dense.QP(nz, 0, m)
        solver.settings.eps_abs = 1e-8
        solver.settings.eps_rel = 0.0
        solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        lower = np.full(m, -np.inf)
        times, statuses, moves = [], {}, []
        for k, d in enumerate(samples):
            p, q, _a, b = condensed_data(header, d)
            t0 = time.perf_counter()
            if k == 0:
                solver.init(p, q, None, None, a_cond, lower, b)
            else:
                solver.update(H=p, g=q, u=b)
            solver.solve()
            times.append(time.perf_counter() - t0)
            status = str(solver.results.info.status).split(".")[-1]
            statuses[status] = statuses.get(status, 0) + 1
            moves.append(np.asarray(solver.results.x).copy())
        add(f"proxsuite {version(proxsuite)}", "condensed, dense (update + solve, warm)", times,
            statuses, moves, "eps_abs 1e-8")

    # OSQP, stage-wise (sparse): equalities and bounds as rows l ≤ [A; I] x ≤ u.
    if osqp is None:
        missing("OSQP", "stage-wise, sparse")
    else:
        bounded = np.flatnonzero(np.isfinite(stage_data[0][4]) | np.isfinite(stage_data[0][5]))
        select = sp.csc_matrix((np.ones(len(bounded)), (np.arange(len(bounded)), bounded)),
                               shape=(len(bounded), qp.nvar))
        solver = osqp.OSQP()
        times, statuses, moves = [], {}, []
        for k, (p, c, a, b, x_l, x_u) in enumerate(stage_data):
            rows_a = sp.vstack([a, select], format="csc")
            lo, hi = np.r_[b, x_l[bounded]], np.r_[b, x_u[bounded]]
            p_upper = sp.triu(p, format="csc")
            t0 = time.perf_counter()
            if k == 0:
                solver.setup(p_upper, c, rows_a, lo, hi, verbose=False, eps_abs=1e-6, eps_rel=1e-6,
                             polishing=True, warm_starting=True)
            else:
                solver.update(Px=p_upper.data, q=c, Ax=rows_a.data, l=lo, u=hi)
            res = solver.solve()
            times.append(time.perf_counter() - t0)
            statuses[res.info.status] = statuses.get(res.info.status, 0) + 1
            moves.append(qp.moves(np.array(res.x)))
        add(f"OSQP {version(osqp)}", "stage-wise, sparse (update + solve, warm)", times, statuses,
            moves, "eps 1e-6, polish (as in the single-model MPC benchmark)")

    # Clarabel, stage-wise (sparse): equalities as the zero cone, bounds as rows.
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False
    st.input_sparse_dropzeros = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-10
    bounded_hi = np.flatnonzero(np.isfinite(stage_data[0][5]))
    bounded_lo = np.flatnonzero(np.isfinite(stage_data[0][4]))
    sel_hi = sp.csc_matrix((np.ones(len(bounded_hi)), (np.arange(len(bounded_hi)), bounded_hi)),
                           shape=(len(bounded_hi), qp.nvar))
    sel_lo = sp.csc_matrix((-np.ones(len(bounded_lo)), (np.arange(len(bounded_lo)), bounded_lo)),
                           shape=(len(bounded_lo), qp.nvar))
    cones = [clarabel.ZeroConeT(qp.neq), clarabel.NonnegativeConeT(len(bounded_hi) + len(bounded_lo))]
    times, statuses, moves = [], {}, []
    solver = None
    for k, (p, c, a, b, x_l, x_u) in enumerate(stage_data):
        rows_a = sp.vstack([a, sel_hi, sel_lo], format="csc")
        rhs = np.r_[b, x_u[bounded_hi], -x_l[bounded_lo]]
        p_upper = sp.triu(p, format="csc")
        t0 = time.perf_counter()
        if k == 0:
            solver = clarabel.DefaultSolver(p_upper, c, rows_a, rhs, cones, st)
        else:
            solver.update(P=p_upper.data, q=c, A=rows_a.data, b=rhs)
        sol = solver.solve()
        times.append(time.perf_counter() - t0)
        statuses[str(sol.status)] = statuses.get(str(sol.status), 0) + 1
        moves.append(qp.moves(np.asarray(sol.x)))
    add(f"Clarabel {clarabel.__version__}", "stage-wise, sparse (update + solve)", times, statuses,
        moves, "tolerances 1e-10 (as the controller's fallback)")
    return rows


def measure(samples, check_only=False):
    exe = bench_executable()
    with tempfile.TemporaryDirectory(prefix="twolink-ltv-qp-") as tmp:
        tmp = Path(tmp)
        dump_line = run_bench(exe, samples, {"SCHEDULED_QP_DUMP": str(tmp),
                                             "SCHEDULED_MOVES": str(tmp / "moves_dump.txt")})
        timing_line = run_bench(exe, samples, {"SCHEDULED_TIMES": str(tmp / "times.txt"),
                                               "SCHEDULED_MOVES": str(tmp / "moves_timed.txt")})
        if (tmp / "moves_dump.txt").read_bytes() != (tmp / "moves_timed.txt").read_bytes():
            raise SystemExit("bench_ltv: the timed run applied other moves than the dumped one")
        ours = np.loadtxt(tmp / "times.txt", ndmin=2)
        header, records = load_dump(tmp)
    qp = StageWiseQp(header)
    stage_data = [qp.data(d) for d in records]
    agreement = max(check_stage_wise(qp, d, data) for d, data in zip(records, stage_data))
    if agreement > MINIMISER_TOLERANCE:
        raise SystemExit(f"bench_ltv: stage-wise minimiser differs from ours by {agreement:.1e} "
                         "relative")
    if check_only:
        return {"samples": len(records), "agreement": agreement, "dump_line": dump_line.strip()}
    peers = time_solvers(header, records, qp, stage_data)
    our_du = [d["du"] for d in records]
    for row in peers:
        if row["times"] is not None:
            row["max_du"] = max(np.abs(mv[:header["nu"]] - du).max()
                                for mv, du in zip(row["moves"], our_du))
            row["max_z"] = max(np.abs(mv - d["z"]).max() for mv, d in zip(row["moves"], records))
    return {
        "header": header, "samples": len(records), "dump_line": dump_line.strip(),
        "timing_line": timing_line.strip(), "agreement": agreement,
        "ours_sample": stats(ours[:, 0]), "ours_solve": stats(ours[:, 1]),
        "ours_cold": stats([d["active_set_cold_time"][0] for d in records]),
        "constrained": header["constrained_samples"], "peers": peers,
        "nvar": qp.nvar, "neq": qp.neq, "machine": bench_md.machine(),
    }


# Extra environment of the bench runs (--check: a tighter rate bound for active sets).
RUN_ENV = {}

SOLVED = {"PIQP_SOLVED", "1", "solved", "PROXQP_SOLVED", "Solved"}


def agrees(row):
    return set(row["statuses"]) <= SOLVED and row["max_z"] <= AGREEMENT_NM


def section(res):
    h = res["header"]
    base = res["ours_sample"][0]
    nz, m = h["nu"] * h["nc"], len(h["a"])
    lines = [
        SECTION,
        "",
        f"The {res['samples']} QPs of the synthetic scheduled bench (`src/mpc/benches/scheduled_sample.rs`:",
        f"Np = {h['np']}, Nu = {h['nc']}, {h['n']} augmented states, schedule changed at every sample) in",
        f"two forms: condensed ({nz} variables, {m} rows, as our controller solves it) and",
        f"stage-wise ({res['nvar']} variables, {res['neq']} equalities, the bounds on variables; states",
        "and held inputs kept), both built by `benches/mpc/bench_ltv.py` from the dump of",
        "`SCHEDULED_QP_DUMP` and checked before timing: the condensed QP's first move equals",
        "the controller's within 1e-10 of the largest move (max "
        f"{h['max_move_difference']:.1e} N·m), the stage-wise KKT point with our active",
        f"bounds fixed gives our moves within {res['agreement']:.1e} relative. A peer \"disagrees\" when",
        f"it does not report every QP solved or a move differs from ours by more than {AGREEMENT_NM:g} N·m.",
        f"Bounds active in {res['constrained']} of the {res['samples']} samples (|u| stays far inside ±3000 N·m and",
        "the moves inside ±250 N·m on this reference): the sequence measures the cost of a",
        "changing Hessian and dynamics, not of active-set changes. Ours: `Instant` around",
        "`Mpc::step_with_preview` in the bench (the whole sample from the stage data: estimator,",
        "schedule, condensing, refactorisation, warm-started solve); Python rows: update + solve",
        "per QP, warm started where the interface allows, Python call overhead included;",
        "condensed peers are given the condensed QP, so their time excludes the condensing",
        "that ours includes. Command: `.venv/bin/python benches/mpc/bench_ltv.py --write` (after",
        "`.venv/bin/pip install -r benches/requirements.txt`; `--check` reruns only the checks, also",
        "on a sequence with rate bounds of ±20 N·m active in every sample, in about 10 s).",
        "Machine: " + res["machine"] + " at the end of the run (a shared virtual machine:",
        "compare rows of this run only).",
        "",
        "| solver | formulation | median (µs) | p99 (µs) | ratio to our sample (median) | max abs(Δu₀ − ours) (N·m) | statuses, note |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- |",
        f"| ours, `Mpc::step_with_preview` | whole LTV sample: stage data → condensed → dual active set "
        f"| {res['ours_sample'][0]:.1f} | {res['ours_sample'][1]:.1f} | 1.00× | — | |",
        f"| ours, its QP solve only | condensed, factor from the condensing, warm | "
        f"{res['ours_solve'][0]:.1f} | {res['ours_solve'][1]:.1f} | "
        f"{res['ours_solve'][0] / base:.2f}× | — | |",
        f"| ours, `DualActiveSetQp::new` + `solve` | condensed, dense, cold (factorises P) | "
        f"{res['ours_cold'][0]:.1f} | {res['ours_cold'][1]:.1f} | {res['ours_cold'][0] / base:.2f}× "
        f"| ≤ {h['max_move_difference']:.1e} | timed in the dump run |",
    ]
    for row in res["peers"]:
        if row["times"] is None:
            lines.append(f"| {row['name']} | {row['formulation']} | | | | | {row['note']} |")
            continue
        med, p99 = stats(row["times"])
        notes = [", ".join(f"{k}: {v}" for k, v in row["statuses"].items()), row["note"],
                 f"all {nz} moves within {row['max_z']:.1e} N·m of ours"]
        verdict = "" if agrees(row) else " (**disagrees**)"
        lines.append(f"| {row['name']} | {row['formulation']} | {med:.1f} | {p99:.1f} | "
                     f"{med / base:.2f}× | {row['max_du']:.1e}{verdict} | "
                     f"{'; '.join(n for n in notes if n)} |")
    lines += [
        "",
        "Not run: HPIPM (no package for Python 3.11 on the package index: `pip download hpipm`",
        "and `pip download hpipm_python` find no distribution); acados, whose current",
        "`comma-deps-acados` releases need Python 3.12, which this machine's registries cannot",
        "install (its older 0.2.2.post92 wheel, py3-none, Requires-Python ≥ 3.8, does download",
        "for 3.11 and carries libhpipm.so and libacados.so: not tried here).",
    ]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--write", action="store_true",
                    help="replace the LTV solver section of BENCHMARKS.md")
    ap.add_argument("--check", action="store_true",
                    help="only the checks (dump against the controller, stage-wise against "
                         "condensed), no timing: a quick rerun after a change")
    args = ap.parse_args()
    if args.check:
        # The bench's sequence (no bound active), then one with rate bounds of ±20 N·m
        # (active in most samples): the KKT check then covers fixed bounds.
        for env in ({}, {"SCHEDULED_DU_MAX": "20"}):
            RUN_ENV.clear()
            RUN_ENV.update(env)
            res = measure(args.samples, check_only=True)
            print(f"{env or 'the bench as it is'}: {res['dump_line']}\nstage-wise minimisers within "
                  f"{res['agreement']:.1e} of ours (relative, limit {MINIMISER_TOLERANCE:g}) on "
                  f"{res['samples']} samples: ok")
        return
    text = section(measure(args.samples))
    print(text)
    if args.write:
        bench_md.replace_section(text)


if __name__ == "__main__":
    main()
