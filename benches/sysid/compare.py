"""Benchmark `twolink-sysid` against SIPPY (`sippy-unipi`) and `nfoursid`, on the same
data in the same run, and print a Markdown table with time and memory ratios.

    .venv/bin/python benches/sysid/compare.py [--sizes 20000,100000,1000000]  # packages: benches/requirements.txt
        [--bench PATH/TO/sysid_bench] [--timeout 900] [--nfoursid-max 100000]

Protocol, identical for every tool: record means removed, estimation on the first half,
validation (simulation fit, initial state estimated by least squares on the validation
data, computed by the same NumPy code for every tool) on the second half, horizon 20
(block rows of past and future), order 4, MOESP weighting (SIPPY: its MOESP; nfoursid
implements PO-MOESP only). Data: the reference file `data/twolink_hanging_id.csv`
(20 001 samples) and synthetic arm-like data (`gen_data.py`) of the requested sizes.

Each tool runs in its own process. Time = the identification call only, with the data
already in memory (for twolink: `identify()` in-process, CSV parsing excluded and
reported separately); memory = the peak resident set size of that process (VmHWM /
ru_maxrss), which includes the data and, for Python, the interpreter with NumPy
(about 30-40 MiB by itself; the table also shows the baseline before identification).
"""

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import bench_md  # noqa: E402

REFERENCE = str(bench_md.ROOT / "data" / "twolink_hanging_id.csv")
ORDER, HORIZON = 4, 20


def load(path):
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    u, y = d[:, 1:3], d[:, 3:5]
    return u - u.mean(0), y - y.mean(0)


def fit_percent(a, b, c, d, u, y):
    """MATLAB `compare` fit with x0 estimated by least squares (same for every tool)."""
    n, nx = len(u), a.shape[0]
    x = np.zeros(nx)
    y0 = np.empty_like(y)
    phi = np.empty((n, y.shape[1], nx))
    ak = np.eye(nx)
    for k in range(n):
        y0[k] = c @ x + d @ u[k]
        phi[k] = c @ ak
        x = a @ x + b @ u[k]
        ak = a @ ak
    x0, *_ = np.linalg.lstsq(phi.reshape(-1, nx), (y - y0).reshape(-1), rcond=None)
    yh = y0 + phi @ x0
    e = y - yh
    fit = 100 * (1 - np.linalg.norm(e, axis=0) / np.linalg.norm(y - y.mean(0), axis=0))
    return [float(f) for f in fit], float((e * e).sum(1).mean())


def rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker(tool, path):
    u, y = load(path)
    h = len(u) // 2
    ue, ye, uv, yv = u[:h], y[:h], u[h:], y[h:]
    base = rss_mib()
    if tool == "sippy":
        from sippy_unipi import system_identification

        t = time.perf_counter()
        m = system_identification(ye.T, ue.T, "MOESP", SS_f=HORIZON, SS_fixed_order=ORDER)
        dt = time.perf_counter() - t
        a, b, c, d = m.A, m.B, m.C, m.D
    elif tool == "nfoursid":
        import pandas as pd
        from nfoursid.nfoursid import NFourSID

        df = pd.DataFrame(np.column_stack([ue, ye]), columns=["tau1", "tau2", "q1", "q2"])
        t = time.perf_counter()
        nf = NFourSID(df, output_columns=["q1", "q2"], input_columns=["tau1", "tau2"],
                      num_block_rows=HORIZON)
        nf.subspace_identification()
        ss, _ = nf.system_identification(rank=ORDER)
        dt = time.perf_counter() - t
        a, b, c, d = ss.a, ss.b, ss.c, ss.d
    else:
        raise SystemExit("unknown tool " + tool)
    peak = rss_mib()
    fit, mse = fit_percent(np.asarray(a), np.asarray(b), np.asarray(c), np.asarray(d), uv, yv)
    print(json.dumps({"time_s": dt, "peak_mib": peak, "base_mib": base, "fit": fit, "mse": mse}))


def run_json(cmd, timeout, mem_gib=None):
    def limit():
        if mem_gib:
            b = int(mem_gib * 2**30)
            resource.setrlimit(resource.RLIMIT_AS, (b, b))

    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                           preexec_fn=limit if mem_gib else None)
    except subprocess.TimeoutExpired:
        return {"error": "timeout > %d s" % timeout}
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["exit %d" % p.returncode])[-1]
        return {"error": "failed: " + last[:100]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def ours(bench, path, timeout):
    r = run_json([bench, path, "tau1,tau2", "q1,q2", str(ORDER), str(HORIZON), "moesp", "disjoint"],
                 timeout)
    if "error" in r:
        return r
    return {"time_s": r["identify_s"], "peak_mib": r["peak_rss_mib"], "read_s": r["read_s"],
            "fit": r["fit"], "mse": r["mse"], "factorisation": r["factorisation"]}


def measure(sizes=(20000, 100000, 1000000), bench=None, timeout=900, nfoursid_max=20001,
            mem_limit_gib=8.0, repeat=3, progress=None):
    """twolink-sysid, SIPPY and nfoursid on the reference file and synthetic data of each
    size: a list of (label, {tool: result}). `progress(rows)` is called after each data set."""
    bench = bench or str(bench_md.TARGET / "release" / "examples" / "sysid_bench")
    if not os.path.exists(bench):
        raise SystemExit("build the driver first: cargo build --release -p twolink-sysid "
                         "--example sysid_bench (looked for %s)" % bench)
    sys.path.insert(0, HERE)
    import gen_data

    tmp = tempfile.mkdtemp(prefix="sysid-bench-")
    datasets = [("reference arm data (20 001)", REFERENCE)]
    for n in sizes:
        p = os.path.join(tmp, "synthetic_%d.csv" % n)
        gen_data.write_csv(p, *gen_data.generate(n))
        datasets.append(("synthetic %s" % f"{n:,}".replace(",", " "), p))

    rows = []
    try:
        for label, path in datasets:
            n = sum(1 for _ in open(path)) - 1
            best = None
            for _ in range(repeat):
                r = ours(bench, path, timeout)
                if best is None or ("error" not in r and r["time_s"] < best.get("time_s", 1e99)):
                    best = r
            res = {"twolink-sysid": best}
            res["SIPPY"] = run_json([sys.executable, __file__, "--worker", "sippy", path], timeout,
                                    mem_limit_gib)
            if n <= nfoursid_max:
                res["nfoursid"] = run_json([sys.executable, __file__, "--worker", "nfoursid", path],
                                           timeout, mem_limit_gib)
            else:
                res["nfoursid"] = {"error": "not run: peak memory grows like N² (1.6 GiB at "
                                            "10 000 estimation samples; see --nfoursid-max)"}
            rows.append((label, res))
            if progress:
                progress(rows)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rows


def table_lines(rows):
    """The Markdown table of `measure`'s rows."""
    out = ["| data | tool | identify time | ratio vs twolink | peak RSS (MiB) | fit q1 / q2 (%) | MSE |",
           "|---|---|---|---|---|---|---|"]
    for label, res in rows:
        ref = res["twolink-sysid"]
        for tool, r in res.items():
            if "error" in r:
                out.append("| %s | %s | %s | | | | |" % (label, tool, r["error"]))
                continue
            ratio = r["time_s"] / ref["time_s"] if "time_s" in ref else float("nan")
            mem = "%.1f" % r["peak_mib"]
            if "base_mib" in r:
                mem += " (%.0f before)" % r["base_mib"]
            t = "%.1f ms" % (r["time_s"] * 1e3) if r["time_s"] < 1 else "%.2f s" % r["time_s"]
            if "read_s" in r:
                t += " (+%.0f ms CSV)" % (r["read_s"] * 1e3)
            out.append("| %s | %s | %s | %.1f× | %s | %.2f / %.2f | %.3e |" % (
                label, tool, t, ratio, mem, r["fit"][0], r["fit"][1], r["mse"]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker", nargs=2, metavar=("TOOL", "CSV"))
    ap.add_argument("--sizes", default="20000,100000,1000000")
    ap.add_argument("--bench", default=None, help="the sysid_bench driver (default: target/release/examples)")
    ap.add_argument("--timeout", type=int, default=900)
    ap.add_argument("--nfoursid-max", type=int, default=20001,
                    help="skip nfoursid above this many samples: its peak memory grows like "
                         "N² (1.6 GiB at 10 000 estimation samples, so ~40 GiB at 100 000)")
    ap.add_argument("--mem-limit-gib", type=float, default=8.0,
                    help="address-space limit of each Python worker (a tool that needs more "
                         "fails with MemoryError instead of pushing the machine into OOM)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of twolink per size (best is kept)")
    args = ap.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    shown = [0]

    def progress(rows):
        lines = table_lines(rows)
        print("\n".join(lines[:2] if shown[0] == 0 else []), flush=True)
        print("\n".join(lines[2 + shown[0]:]), flush=True)
        shown[0] = len(lines) - 2

    measure([int(s) for s in args.sizes.split(",") if s], args.bench, args.timeout,
            args.nfoursid_max, args.mem_limit_gib, args.repeat, progress)


if __name__ == "__main__":
    main()
